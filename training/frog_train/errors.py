"""How ``python -m frog_train`` refuses what it was given.

:class:`BadInput` is a :class:`SystemExit` (so a script calling ``fit`` or
``export`` stops with the message, as before) that the command line turns
into exit status 2, as argparse does for its own refusals and as the Rust
tools do for bad input; a failure of the work itself (a file that could
not be written, quantisation failing) stays a plain ``SystemExit``, exit 1.
"""


class BadInput(SystemExit):
    """A refusal of an argument or an input file: the message says which
    and what was expected (exit status 2 from the command line)."""
