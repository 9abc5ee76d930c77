"""Heavy calls release the GIL: another Python thread runs while they work."""

import sys
import threading

import numpy as np

import frog_py


def ticks_during(call):
    """How often a busy Python thread ran while `call` was executing."""
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    t = threading.Thread(target=spin)
    t.start()
    try:
        while count[0] == 0:  # the spinner is running
            pass
        before = count[0]
        call()
        during = count[0] - before
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(old)
    return during


def big_case(scans=20000, seed=0):
    rng = np.random.default_rng(seed)
    gn = rng.integers(0, 5, scans)
    dn = rng.integers(0, 30, scans)
    gt = rng.uniform(-8, 8, (int(gn.sum()), 2)).astype(np.float32)
    det = np.column_stack([rng.uniform(0, 1, int(dn.sum())), rng.uniform(-8, 8, (int(dn.sum()), 2))]).astype(np.float32)
    return gt, np.cumsum(gn) - gn, gn, det, np.cumsum(dn) - dn, dn


# A thread switch around the call lets the spinner run a few thousand times
# even when the GIL is held throughout; a released GIL gives it millions.
RELEASED = 50_000


def test_the_probe_sees_a_held_gil():
    values = list(np.random.default_rng(2).uniform(size=1_000_000))
    assert ticks_during(lambda: sorted(values)) < RELEASED


def test_evaluate_releases_the_gil():
    args = big_case()
    assert ticks_during(lambda: frog_py.evaluate(*args)) > RELEASED


def test_decode_releases_the_gil():
    grid = frog_py.AnchorGrid()
    outputs = np.random.default_rng(1).uniform(0, 1, (256, 120, 30, 3)).astype(np.float32)
    assert ticks_during(lambda: grid.decode(outputs, 0.01)) > RELEASED


def test_simulate_releases_the_gil():
    assert ticks_during(lambda: frog_py.simulate(3000, seed=1)) > RELEASED


def test_segmentation_labels_release_the_gil():
    d = frog_py.simulate(3000, seed=2)
    assert ticks_during(lambda: frog_py.segmentation_labels(d["scans"], d["circles"], d["circle_idx"], d["circle_num"])) > RELEASED


def test_ctrl_c_during_long_work_is_a_keyboard_interrupt():
    """A SIGINT while the work runs without the GIL surfaces as
    KeyboardInterrupt when it returns, not as a panic (the first call that
    returned arrays once looked NumPy's C API up then, and the pending
    interrupt made the numpy crate panic)."""
    import signal
    import subprocess
    import sys
    import time

    script = (
        "import frog_py, sys\n"
        "import time\n"
        "g = frog_py.ScanGeometry(1, fov=0.01, near=0.1, far=10, person_radius=0.4)\n"
        # Long enough on any machine: about 3 s at this machine's speed.
        "t = time.perf_counter(); frog_py.simulate(20_000, geometry=g); t = time.perf_counter() - t\n"
        "n = min(10_000_000, max(20_000, int(20_000 * 3.0 / max(t, 1e-6))))\n"
        "print('ready', flush=True)\n"
        "try:\n"
        "    frog_py.simulate(n, geometry=g)\n"
        "    print('finished')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert "PanicException" not in err, err
    assert out.strip() in ("interrupted", "finished"), (out, err)
    assert out.strip() == "interrupted", "simulate ended before the signal: make the work longer"
