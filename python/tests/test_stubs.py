"""The type stubs shipped in the package name every function and class of
the extension, with the extension's own argument names and defaults."""

import ast
import inspect
from pathlib import Path

import uvo
import uvo._native as native


def stub_tree():
    path = Path(uvo.__file__).parent / "_native.pyi"
    assert path.is_file(), "the wheel ships uvo/_native.pyi"
    assert (Path(uvo.__file__).parent / "py.typed").is_file()
    return ast.parse(path.read_text())


def stub_signature(node):
    args = node.args.args
    defaults = [None] * (len(args) - len(node.args.defaults)) + node.args.defaults
    return [(a.arg, None if d is None else ast.literal_eval(d)) for a, d in zip(args, defaults)]


def parameters(obj):
    """(name, default) of each parameter, as the extension declares them."""
    return [(p.name, None if p.default is inspect.Parameter.empty else p.default)
            for p in inspect.signature(obj).parameters.values()]


def test_stubs_match_the_extension():
    tree = stub_tree()
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    public = [n for n in dir(native) if not n.startswith("_")]
    assert public, "the extension exports names"
    for name in public:
        obj = getattr(native, name)
        if inspect.isclass(obj):
            assert name in classes, f"{name} has no stub"
            continue
        assert name in functions, f"{name} has no stub"
        assert stub_signature(functions[name]) == parameters(obj), name
    init = {f.name: f for f in classes["Odometry"].body if isinstance(f, ast.FunctionDef)}["__init__"]
    assert stub_signature(init)[1:] == parameters(uvo.Odometry)


def test_docstrings_state_the_covariance_convention():
    for f in (uvo.propagate, uvo.compound, uvo.OdometryStep, uvo.calibration):
        doc = f.__doc__ or ""
        assert "LEFT perturbation" in doc and "[rho; phi]" in doc, f.__name__
