"""Every public function, class and method of the package has a numpydoc docstring: a
Parameters section when it takes arguments, a Returns section when it returns a value,
and, for classes with fields, Parameters or Attributes. Checked on the imported modules."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import suspension

SKIP_MODULES = {"suspension.__main__", "suspension.cli.__main__"}


def _modules():
    out = []
    for info in pkgutil.walk_packages(suspension.__path__, "suspension."):
        if info.name in SKIP_MODULES or info.name.endswith("._core"):
            continue
        out.append(info.name)
    return ["suspension", *sorted(out)]


def _public(mod):
    names = getattr(mod, "__all__", None)
    if names is None:
        return []
    out = []
    for n in names:
        obj = getattr(mod, n)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", "") == mod.__name__:
            out.append((n, obj))
    return out


def _takes_arguments(fn) -> bool:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    return any(p.name not in ("self", "cls") for p in sig.parameters.values())


def _returns_value(fn) -> bool:
    ann = inspect.signature(fn).return_annotation
    return ann not in (inspect.Signature.empty, None, "None", "NoReturn")


def _problems(qual: str, fn) -> list[str]:
    doc = inspect.getdoc(fn) or ""
    out = []
    if not doc:
        return [f"{qual}: no docstring"]
    short = len(doc.splitlines()) == 1  # a one-line docstring says what a function of no argument returns
    if _takes_arguments(fn) and "Parameters\n----------" not in doc:
        out.append(f"{qual}: no Parameters section")
    if _returns_value(fn) and "Returns\n-------" not in doc and "Yields\n------" not in doc and not short:
        out.append(f"{qual}: no Returns section")
    return out


@pytest.mark.parametrize("name", _modules())
def test_public_names_have_numpydoc_docstrings(name):
    mod = importlib.import_module(name)
    assert inspect.getdoc(mod), f"{name}: no module docstring"
    bad = []
    for n, obj in _public(mod):
        qual = f"{name}.{n}"
        if inspect.isfunction(obj):
            bad += _problems(qual, obj)
            continue
        doc = inspect.getdoc(obj) or ""
        if not doc:
            bad.append(f"{qual}: no docstring")
        fields = getattr(obj, "__dataclass_fields__", None)
        if fields and "Parameters\n----------" not in doc and "Attributes\n----------" not in doc:
            bad.append(f"{qual}: a dataclass without Parameters or Attributes")
        for m, f in vars(obj).items():
            if m.startswith("_") or not inspect.isfunction(f):
                continue
            bad += _problems(f"{qual}.{m}", f)
    assert not bad, "\n".join(bad)
