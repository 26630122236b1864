"""Fixtures shared by every test tree of the repository (tests/ and the example plug-ins' tests)."""

from __future__ import annotations

import pytest

from tests.helpers import localbus_env, motioncard_cli


@pytest.fixture
def cli(tmp_path):
    """``cli(*ARGS, env=None, cwd=None, timeout=600)``: the ``motioncard`` command as a user runs it,
    in a process of its own, its output captured as text (a ``subprocess.CompletedProcess``). By
    default it runs in the test's ``tmp_path`` with a local-bus directory of the test's own and no
    ``CAN_INTERFACE``, so that tests never meet on a bus; module-scoped fixtures, which cannot use a
    test's fixture, call ``tests.helpers.motioncard_cli`` itself."""
    own_env = localbus_env(tmp_path)

    def run(*args: str, env: dict | None = None, cwd=None, timeout: float = 600, **kw):
        return motioncard_cli(own_env if env is None else env, *args, timeout=timeout,
                              cwd=tmp_path if cwd is None else cwd, **kw)
    return run


INTEGRATION_DIR = "tests/integration"


def pytest_collection_modifyitems(config, items):
    """Every test under tests/integration/ (real processes on a bus) carries the ``integration``
    mark, so that ``-m "not slow and not integration"`` (the fast subset) leaves them out without each
    file having to say so."""
    for item in items:
        if INTEGRATION_DIR in item.nodeid.replace("\\", "/"):
            item.add_marker(pytest.mark.integration)
