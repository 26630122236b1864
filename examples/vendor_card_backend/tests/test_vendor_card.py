"""The example plug-in: its timing is motioncard's contract, it is found through its entry point, and
`motioncard run`, `table1` and `replay --check` drive it as they drive the CAN card."""

import json
import random

import pytest

from driver.card.plugins import backend_plugins, open_backend
from driver.card.stepped_backend import SteppedBackend
from driver.protocol.ids import CW_ENABLE
from emulator.direct import DirectAxes
from machine.model import load_machine
from vendor_card_example.backend import VendorCardBackend, open_card
from vendor_card_example.vendor_api import VendorCardError

MACHINE = load_machine()


def _cycle(backend, cycle, codes, enable):
    backend.latch(cycle)
    backend.collect(cycle, float("inf"))
    counts = [f.count for f in backend.feedback]
    for axis, code in enumerate(codes):
        backend.output(axis, code, CW_ENABLE if enable[axis] else 0, cycle)
    return counts


def test_its_counts_are_those_of_the_timing_contract_reference():
    """The same codes through the plug-in and through motioncard's in-process reference of the
    contract (SteppedBackend over the emulator's DirectAxes): the same counts, cycle by cycle."""
    ours = open_card(MACHINE, clock=lambda: 0.0, realtime=False)
    reference = SteppedBackend(DirectAxes(MACHINE), [a.node_id for a in MACHINE.axes], lambda: 0.0)
    ours.start()
    reference.start()
    rng = random.Random(4)
    moved = False
    for cycle in range(1, 400):
        codes = [rng.randint(-3000, 3000) for _ in MACHINE.axes]
        enable = [cycle > 5, cycle > 50]
        a, b = _cycle(ours, cycle, codes, enable), _cycle(reference, cycle, codes, enable)
        assert a == b, cycle
        moved = moved or any(a)
    assert moved


def test_a_code_acts_from_the_next_latch_and_not_without_the_amplifier():
    backend = open_card(MACHINE, clock=lambda: 0.0, realtime=False)
    backend.start()
    assert _cycle(backend, 1, [20000, 20000], [True, False]) == [0, 0]
    counts = [_cycle(backend, c, [20000, 20000], [True, False]) for c in range(2, 40)]
    assert counts[-1][0] > 100 and all(c[1] == 0 for c in counts)      # y: code written, amplifier off


def test_a_library_error_is_a_fault_event_and_a_lost_axis_not_an_exception():
    backend = open_card(MACHINE, clock=lambda: 0.0, realtime=False)
    backend.start()
    backend.card.close()                                 # the card goes away under the run
    backend.output(1, 100, CW_ENABLE, 1)
    assert backend.nodes[1].lost and backend.alarm
    assert [e.kind for e in backend.events] == ["fault"] and "card not open" in backend.events[0].detail
    backend.card.open()
    with pytest.raises(VendorCardError, match="out of range"):
        backend.card.write_dac(0, 40000)


def test_it_is_found_through_its_entry_point():
    plugin = backend_plugins()["vendor-example"]
    assert plugin.distribution == "motioncard-vendor-example" and plugin.target == "vendor_card_example.backend:open_card"
    assert isinstance(open_backend(plugin, MACHINE, clock=lambda: 0.0, realtime=True), VendorCardBackend)


@pytest.mark.integration
def test_motioncard_run_table1_and_replay_drive_it(tmp_path, cli):
    log = tmp_path / "vendor.mcap"
    p = cli("run", "--backend", "vendor-example", "--mode", "lockstep", "--case", "C", "--turns", "0.2",
            "--json", "--log", str(log))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["status"] == "completed" and out["contour_max_mm"] < 0.02 and out["stale_samples"] == 0
    check = cli("replay", str(log), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
    table = cli("table1", "--backend", "vendor-example", "--mode", "lockstep", "--cases", "A", "--turns", "0.25",
                "--json", "--log-dir", str(tmp_path / "t1"))
    assert table.returncode == 0, table.stderr
    rows = json.loads(table.stdout)["results"]
    assert [(r["case"], r["feed_mm_min"]) for r in rows] == [("A", 5000.0), ("A", 600.0)]
