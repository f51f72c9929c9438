"""The typed stubs parse and cover the public API; every public call has a docstring for help()."""

import ast
import inspect
from pathlib import Path

import metaii
import metaii.rcwa
import metaii.sweep

PKG = Path(metaii.__file__).parent


def stub_names(path):
    tree = ast.parse(path.read_text())
    return {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))} | {
        t.id for n in tree.body if isinstance(n, (ast.Assign, ast.AnnAssign)) for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)
    }


def test_every_public_name_has_a_stub_and_a_docstring():
    names = stub_names(PKG / "__init__.pyi")
    for name in metaii.__all__:
        if inspect.ismodule(getattr(metaii, name)):
            continue
        assert name in names, f"{name} missing from __init__.pyi"
        obj = getattr(metaii, name)
        if callable(obj):
            assert inspect.getdoc(obj), f"{name} has no docstring"
    rcwa_names = stub_names(PKG / "rcwa.pyi")
    for name in metaii.rcwa.__all__:
        assert name in rcwa_names and inspect.getdoc(getattr(metaii.rcwa, name)), name
    sweep_names = stub_names(PKG / "sweep.pyi")
    for name in metaii.sweep.__all__:
        assert name in sweep_names and inspect.getdoc(getattr(metaii.sweep, name)), name
    assert (PKG / "py.typed").exists()


def test_the_native_stub_lists_the_native_functions():
    names = stub_names(PKG / "_native.pyi")
    native = {n for n in dir(metaii._native) if not n.startswith("__")}
    assert native <= names, native - names
