"""The `.pyi` stubs describe the module that is really built."""

import ast
import inspect

import frog_py
from conftest import HERE

STUB = HERE.parent / "frog_py.pyi"
TYPING_ONLY = {"F32", "F64", "I64", "IntArray", "Ragged", "PeakProperties", "CurveDict", "MeanDict", "EvalResult", "RangeBinDict", "Dataset"}


def params(node):
    a = node.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    return [n for n in names if n != "self"]


def stub_items():
    tree = ast.parse(STUB.read_text())
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            yield node.name, None, params(node)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and not node.target.id.startswith("_"):
            # A module constant (`NAME: int`).
            yield node.target.id, None, None
        elif isinstance(node, ast.ClassDef) and node.name not in TYPING_ONLY:
            yield node.name, None, None
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    yield node.name, item.name, params(item)


def runtime_params(obj):
    return [p for p in inspect.signature(obj).parameters if p != "self"]


def test_every_stub_exists_with_the_same_parameters():
    checked = 0
    for name, member, names in stub_items():
        obj = getattr(frog_py, name)
        if member is not None:
            obj = getattr(obj, member)
            if isinstance(obj, property) or type(obj).__name__ == "getset_descriptor":
                continue
            if member == "__init__":
                obj = getattr(frog_py, name)
        if names is not None:
            assert runtime_params(obj) == names, f"{name}.{member}"
            checked += 1
    assert checked >= 20


def test_every_public_name_is_stubbed_and_documented():
    stubbed = {n for n, m, _ in stub_items() if m is None}
    public = {n for n in dir(frog_py) if not n.startswith("_") and n != "frog_py"}
    assert public == stubbed
    for name in public:
        assert (getattr(frog_py, name).__doc__ or "").strip(), f"{name} has no docstring"
