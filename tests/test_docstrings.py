"""Every public name of the five packages has a docstring: the module-level classes and functions a
module defines, and the public methods and properties those classes define themselves (a
dataclass's generated signature is no docstring). The API's parameters are checked against their
signatures in tests/motioncard/test_api.py."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

from tests.helpers import has_docstring, public_members

PACKAGES = ("machine", "design", "driver", "emulator", "motioncard")


def _public_names(package: str):
    """(qualified name, documented) of every public name of ``package``'s modules."""
    for info in pkgutil.walk_packages(importlib.import_module(package).__path__, package + "."):
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            yield f"{mod.__name__}.{name}", has_docstring(obj)
            if inspect.isclass(obj):
                for member, value in public_members(obj):
                    yield f"{mod.__name__}.{name}.{member}", has_docstring(value)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_has_a_docstring(package):
    names = list(_public_names(package))
    missing = [q for q, documented in names if not documented]
    assert len(names) > 50 and not missing, f"{len(missing)} of {len(names)} public names without a docstring: " \
                                            + ", ".join(missing[:20])
