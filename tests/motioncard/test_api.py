"""motioncard.api, the names a user imports: each one exists, is documented, and so are its public
members (the manual's API reference is built from these docstrings)."""

from __future__ import annotations

import inspect
import re

import pytest

import motioncard.api as api
from tests.helpers import has_docstring, public_members

NAMES = [n for n in api.__all__ if n != "__version__"]


def _doc(obj) -> str:
    return inspect.getdoc(obj) or ""


def test_every_name_in_all_is_there_and_all_has_no_repeats():
    assert len(set(api.__all__)) == len(api.__all__)
    for name in api.__all__:
        assert hasattr(api, name), name


@pytest.mark.parametrize("name", NAMES)
def test_every_public_name_has_a_docstring(name):
    obj = getattr(api, name)
    doc = _doc(obj) if (inspect.isclass(obj) or inspect.isfunction(obj)) else _doc(type(obj))
    assert len(doc) >= 20, f"motioncard.api.{name} has no docstring worth the name: {doc!r}"
    assert has_docstring(obj if (inspect.isclass(obj) or inspect.isfunction(obj)) else type(obj)), \
        f"motioncard.api.{name}: only the signature a dataclass writes for itself: {doc[:60]!r}"


@pytest.mark.parametrize("name", [n for n in NAMES if inspect.isclass(getattr(api, n))])
def test_every_public_member_of_a_public_class_has_a_docstring(name):
    missing = [m for m, fn in public_members(getattr(api, name)) if not (fn.__doc__ or "").strip()]
    assert not missing, f"motioncard.api.{name}: no docstring on {', '.join(missing)}"


def _parameters(fn) -> list[str]:
    """The parameters a caller names: not self/cls, not *args/**kwargs."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _section_names(doc: str) -> list[str]:
    """The entries of the numpydoc sections that list parameters ("Parameters"; "Attributes" of a
    dataclass, whose fields are its parameters): ``name : type`` lines at the section's indentation."""
    names, section = [], None
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        if i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"} and line.strip():
            section = line.strip()
            continue
        if section in ("Parameters", "Attributes") and (m := re.match(r"^(\w+(?:, \w+)*)\s*:", line)):
            names.extend(m.group(1).split(", "))                     # "clock, sleep : callable" lists two
    return names


def _callables():
    """(label, function, docstring that documents its parameters) of every public callable of the API."""
    for name in NAMES:
        obj = getattr(api, name)
        if inspect.isfunction(obj):
            yield name, obj, _doc(obj)
        elif inspect.isclass(obj):
            init = vars(obj).get("__init__")
            if inspect.isfunction(init):                  # its own (or its dataclass's) constructor
                yield name, init, _doc(obj) + "\n" + (init.__doc__ and inspect.cleandoc(init.__doc__) or "")
            for member, fn in public_members(obj):
                if not isinstance(vars(obj)[member], property):
                    yield f"{name}.{member}", fn, _doc(fn)


CALLABLES = list(_callables())


@pytest.mark.parametrize("label, fn, doc", CALLABLES, ids=[c[0] for c in CALLABLES])
def test_every_parameter_is_documented_and_every_documented_one_exists(label, fn, doc):
    params = _parameters(fn)
    listed = _section_names(doc)
    undocumented = [p for p in params if p not in listed and not re.search(rf"``{p}(\W[^`]*)?``", doc)]
    assert not undocumented, f"motioncard.api.{label}: the docstring does not name {', '.join(undocumented)}"
    stale = [p for p in listed if p not in params]
    assert not stale, f"motioncard.api.{label}: the docstring lists {', '.join(stale)}, not in the signature"
