"""motioncard.api, the names a user imports: each one exists, is documented, and so are its public
members (the manual's API reference is built from these docstrings)."""

from __future__ import annotations

import inspect

import pytest

import motioncard.api as api

NAMES = [n for n in api.__all__ if n != "__version__"]


def _doc(obj) -> str:
    return inspect.getdoc(obj) or ""


def _members(cls) -> list[tuple[str, object]]:
    """The public methods and properties the class itself defines (not inherited, not dataclass fields)."""
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, property):
            out.append((name, value.fget))
        elif inspect.isfunction(value) or isinstance(value, (staticmethod, classmethod)):
            out.append((name, getattr(value, "__func__", value)))
    return out


def test_every_name_in_all_is_there_and_all_has_no_repeats():
    assert len(set(api.__all__)) == len(api.__all__)
    for name in api.__all__:
        assert hasattr(api, name), name


@pytest.mark.parametrize("name", NAMES)
def test_every_public_name_has_a_docstring(name):
    obj = getattr(api, name)
    doc = _doc(obj) if (inspect.isclass(obj) or inspect.isfunction(obj)) else _doc(type(obj))
    assert len(doc) >= 20, f"motioncard.api.{name} has no docstring worth the name: {doc!r}"


@pytest.mark.parametrize("name", [n for n in NAMES if inspect.isclass(getattr(api, n))])
def test_every_public_member_of_a_public_class_has_a_docstring(name):
    missing = [m for m, fn in _members(getattr(api, name)) if not (fn.__doc__ or "").strip()]
    assert not missing, f"motioncard.api.{name}: no docstring on {', '.join(missing)}"
