"""Backend plug-ins found through the entry point group motioncard.backends: real distributions on
sys.path (dist-info with entry_points.txt, as pip installs them), each way a plug-in can be broken
as one line naming it, and the built-in card untouched by them."""

import importlib

import pytest

from driver.card.plugins import BUILT_IN, GROUP, backend_plugins, find_backend, open_backend, shadowing
from machine.errors import MotionCardError, PluginError
from machine.model import load_machine
from motioncard.cli import main

MODULE = '''
from driver.card.stepped_backend import SteppedBackend


class _Still:
    exact = False

    def __init__(self, n):
        self.counts, self.positions_mm = [0] * n, [0.0] * n

    def step(self, codes, enabled):
        pass

    def reset(self):
        pass


def good(machine, *, clock, realtime):
    n = len(machine.axes)
    return SteppedBackend(_Still(n), [a.node_id for a in machine.axes], clock)


def raises(machine, *, clock, realtime):
    raise OSError("no card at PCI slot 3")


def wrong_type(machine, *, clock, realtime):
    return object()


def one_axis(machine, *, clock, realtime):
    return SteppedBackend(_Still(1), [1], clock)


not_callable = 42
'''

ENTRY_POINTS = {
    "good-card": "badcards:good", "broken-import": "no_such_module_here:open_card", "raising": "badcards:raises",
    "wrong-type": "badcards:wrong_type", "one-axis": "badcards:one_axis", "not-callable": "badcards:not_callable",
    BUILT_IN: "badcards:good",
}


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    """A distribution 'badcards 1.2.3' with the entry points above, importable from tmp_path."""
    (tmp_path / "badcards.py").write_text(MODULE)
    info = tmp_path / "badcards-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: badcards\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text(f"[{GROUP}]\n" + "".join(f"{k} = {v}\n" for k, v in ENTRY_POINTS.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    return tmp_path


def test_installed_plugins_are_found_with_their_distribution(plugins):
    found = backend_plugins()
    assert {"good-card", "raising", "wrong-type"} <= set(found) and BUILT_IN not in found
    good = found["good-card"]
    assert (good.target, good.distribution, good.version) == ("badcards:good", "badcards", "1.2.3")
    backend = open_backend(good, load_machine(), clock=lambda: 0.0, realtime=False)
    assert len(backend.node_ids) == 2
    assert shadowing() == [f"backend plug-in 'badcards:good' is named {BUILT_IN!r}, the built-in CAN card's name: "
                           "it is ignored"]


@pytest.mark.parametrize("name,message", [
    ("broken-import", r"backend plug-in broken-import \(no_such_module_here:open_card, from badcards 1.2.3\) failed "
                      r"to import: ModuleNotFoundError: No module named 'no_such_module_here'"),
    ("raising", r"backend plug-in raising \(badcards:raises, from badcards 1.2.3\) could not open its card: OSError: "
                r"no card at PCI slot 3"),
    ("wrong-type", r"backend plug-in wrong-type .* returned a value of type object, not a CardBackend"),
    ("one-axis", r"backend plug-in one-axis opened 1 axes for the machine's 2 \(x, y\): one per axis"),
    ("not-callable", r"backend plug-in not-callable .*: badcards:not_callable is a value of type int, not a factory"),
])
def test_each_broken_plugin_is_one_line_naming_it(plugins, name, message):
    with pytest.raises(PluginError, match=message):
        open_backend(find_backend(name), load_machine(), clock=lambda: 0.0, realtime=False)


def test_an_unknown_name_lists_the_known_ones(plugins):
    with pytest.raises(MotionCardError, match=r"backend 'pci-9999' is not installed: known are can, .*good-card") as exc:
        find_backend("pci-9999")
    assert not isinstance(exc.value, PluginError)          # a bad name, not a broken plug-in


def test_a_run_on_a_broken_plugin_is_one_error_line_and_the_built_in_card_is_untouched(plugins, tmp_path, capsys):
    code = main(["run", "--backend", "raising", "--mode", "lockstep", "--log", str(tmp_path / "r.mcap")])
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("motioncard: error:")]
    assert code == 2 and len(errors) == 1 and "backend plug-in raising" in errors[0], err
    assert "Traceback" not in err and not (tmp_path / "r.mcap").exists()
    assert main(["backends", "--json"]) == 0
    out, err = capsys.readouterr()
    import json
    rows = json.loads(out)
    assert rows[0]["name"] == BUILT_IN and rows[0]["kind"] == "built-in"        # the plug-in named "can" is not it
    assert [r["name"] for r in rows].count(BUILT_IN) == 1 and "is ignored" in err


def test_attach_is_refused_on_a_plugin(plugins, tmp_path, capsys):
    code = main(["run", "--backend", "good-card", "--attach", "--mode", "lockstep", "--log", str(tmp_path / "a.mcap")])
    assert code == 2 and "--attach is for the CAN card" in capsys.readouterr().err
