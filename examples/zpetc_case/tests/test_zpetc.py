"""The example case plug-in: Tomizuka's ZPETC is zero phase with unit DC gain on each axis and, unlike
the paper's case C, unmatched across axes; it is found through its entry point, and `motioncard
design`, `run`, `replay --check`, `table1`, a sweep's batch and the batch simulator run it as they
run a built-in case."""

import json
import time

import numpy as np
import pytest

from design.document import build_document
from design.machine_design import design_machine
from driver.card.motion_card import MotionCard
from driver.card.stepped_backend import SteppedBackend
from driver.control.cases import Case, case_document
from driver.control.controller import Controller
from driver.control.scheduler import Mode, Scheduler, SchedulerConfig
from driver.motion.trajectory import circle_test
from driver.recording.runlog import RunLog
from emulator.direct import DirectAxes
from machine.model import load_machine
from motioncard.simulation.batch import BatchSimulator
from motioncard.sweep.runs import run_batch
from motioncard.sweep.spec import parse_spec
from tomizuka_zpetc.case import CASE, tomizuka_feedforward

MACHINE = load_machine()
DOC = build_document(design_machine(MACHINE))


def _response(ff: dict, closed_loop: dict, w: np.ndarray) -> np.ndarray:
    """R = F T on the unit circle at ``w`` (rad/sample)."""
    z = np.exp(1j * w)
    f = sum(c * z ** (ff["preview"] - k) for k, c in enumerate(ff["num"])) / \
        sum(c * z ** -k for k, c in enumerate(ff["den"]))
    t = sum(c * z ** -k for k, c in enumerate(closed_loop["num"])) / \
        sum(c * z ** -k for k, c in enumerate(closed_loop["den"]))
    return f * t


def test_each_axis_is_zero_phase_with_unit_dc_gain_and_the_axes_are_not_matched():
    w = np.linspace(0.0, 0.9 * np.pi, 60)
    responses = []
    for name in ("x", "y"):
        loop = DOC["axes"][name]["closed_loop"]
        ff = tomizuka_feedforward(loop["num"], loop["den"], DOC["settings"]["zero_radius"])
        r = _response(ff, loop, w)
        assert np.max(np.abs(r.imag)) < 1e-9 and abs(r[0] - 1.0) < 1e-12
        responses.append(r.real)
    assert np.max(np.abs(responses[0] - responses[1])) > 0.01       # each axis its own B^u: unmatched
    # the paper's case C is matched: one R for every axis
    c = [_response(DOC["axes"][n]["feedforward"], DOC["axes"][n]["closed_loop"], w) for n in ("x", "y")]
    assert np.max(np.abs(c[0] - c[1])) < 1e-9


def test_it_is_found_through_its_entry_point():
    case = Case("zpetc")
    assert case.name == "ZPETC" and case.plugin.distribution == "motioncard-tomizuka-zpetc"
    assert case.plugin.target == "tomizuka_zpetc.case:CASE" and case.laws() == CASE.laws()
    assert "ZPETC" in [c.name for c in Case] and not Case.problems()


def test_the_batch_simulator_and_a_sweep_run_it_as_the_scalar_scheduler_does():
    traj = circle_test(MACHINE, 20.0, 5000.0, turns=0.3)
    case = Case("ZPETC")
    axes = DirectAxes(MACHINE)
    card = MotionCard(SteppedBackend(axes, axes.node_ids, time.perf_counter), MACHINE)
    ref = Scheduler(card, Controller(MACHINE, DOC, case), traj,
                    SchedulerConfig(mode=Mode.LOCKSTEP, disable_gc=False)).run()
    batch = BatchSimulator([(MACHINE, DOC)], case, traj).run()
    np.testing.assert_allclose(batch.positions_mm[0], ref.positions_mm, rtol=0, atol=1e-9)
    spec = parse_spec('[run]\ncase = "zpetc"\nfeed = 5000\nradius = 20\nturns = 0.3\n'
                      '[grid]\n"design.dob.lpf_cutoff_hz" = [79.57747154594767]\n', MACHINE)
    rows = run_batch(MACHINE, list(spec.runs()))["rows"]
    assert [r["status"] for r in rows] == ["completed"] and rows[0]["case"] == "ZPETC"


@pytest.mark.integration
def test_design_run_replay_and_table1_run_it_like_a_built_in_case(tmp_path, cli):
    design = cli("design", "--case", "zpetc", "--json", "-o", str(tmp_path / "d.json"))
    assert design.returncode == 0, design.stderr
    doc = json.loads((tmp_path / "d.json").read_text())
    assert doc["cases"]["ZPETC"]["plugin"]["distribution"] == "motioncard-tomizuka-zpetc"
    common = ["--mode", "lockstep", "-i", "local", "-c", "zp" + tmp_path.name[-6:], "--turns", "0.3", "--json"]
    out = {}
    for case in ("ZPETC", "B"):
        p = cli("run", "--case", case, *common, "--log", str(tmp_path / f"{case}.mcap"))
        assert p.returncode == 0, p.stderr
        out[case] = json.loads(p.stdout)
    # the feedforward's point: it tracks far closer than the same loop without it
    assert out["ZPETC"]["tracking_rms_mm"] < out["B"]["tracking_rms_mm"] / 5, out
    log = RunLog.open(tmp_path / "ZPETC.mcap")
    assert log.run["case"] == "ZPETC" and log.run["case_plugin"] == "motioncard-tomizuka-zpetc 0.1.0"
    assert log.design["cases"]["ZPETC"]["axes"] == doc["cases"]["ZPETC"]["axes"]
    check = cli("replay", str(tmp_path / "ZPETC.mcap"), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
    table = cli("table1", "--cases", "zpetc", "--design", str(tmp_path / "d.json"), *common[:4], "--turns", "0.1",
                "--json", "--log-dir", str(tmp_path / "t1"))
    assert table.returncode == 0, table.stderr
    assert [(r["case"], r["feed_mm_min"]) for r in json.loads(table.stdout)["results"]] == [("ZPETC", 5000.0),
                                                                                           ("ZPETC", 600.0)]
