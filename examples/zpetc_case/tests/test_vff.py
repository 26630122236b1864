"""The example in-loop law plug-in: case VFF's velocity feedforward is the plug-in's own code, compiled
into motioncard's tick; it is found through its entry point, the scheduler, the batch simulator, a
sweep, `run`, `replay --check` and `table1` run it as they run a built-in case, and a law with the
wrong signature, or one that does not compile, is one line naming the plug-in."""

import json
import time
from dataclasses import replace

import numpy as np
import pytest

from design import jit
from design.document import build_document
from design.machine_design import design_machine
from driver.card.motion_card import MotionCard
from driver.card.stepped_backend import SteppedBackend
from driver.control import kernels as K
from driver.control.cases import Case, ControlCase, _load_plugin, case_document
from driver.control.controller import Controller
from driver.control.scheduler import Mode, Scheduler, SchedulerConfig
from driver.motion.trajectory import circle_test
from driver.recording.runlog import RunLog
from emulator.direct import DirectAxes
from machine.errors import MotionCardError
from machine.model import load_machine
from motioncard.simulation.batch import BatchSimulator
from motioncard.sweep.runs import run_batch
from motioncard.sweep.spec import parse_spec
from tomizuka_zpetc.velocity_feedforward import CASE, velocity_feedforward

MACHINE = load_machine()
DOC = build_document(design_machine(MACHINE))


def scalar(case, traj, machine=MACHINE, doc=DOC):
    axes = DirectAxes(machine)
    card = MotionCard(SteppedBackend(axes, axes.node_ids, time.perf_counter), machine)
    return Scheduler(card, Controller(machine, doc, case), traj, SchedulerConfig(mode=Mode.LOCKSTEP,
                                                                                 disable_gc=False)).run()


def test_the_law_is_the_reference_velocity_over_the_loops_dc_gain():
    params, state, sig = np.array([1.25, 1e-3]), np.zeros(2), np.zeros(K.N_SIG)
    out = []
    for r in (2.0, 2.0, 2.003, 2.007):
        sig[K.G_REFERENCE] = r
        out.append(velocity_feedforward(params, state, sig))
    assert out == pytest.approx([0.0, 0.0, 1.25 * 3.0, 1.25 * 4.0])      # no kick at the start
    doc = case_document(MACHINE, DOC, Case("VFF"))
    x = doc["cases"]["VFF"]["axes"]["x"]["law"]
    v = DOC["axes"]["x"]
    assert x == {"params": [1.0 / (sum(v["velocity_num"]) / sum(v["velocity_den"])), 1e-3], "state": 2}
    assert doc["cases"]["VFF"]["laws"]["law"] is True


def test_it_is_found_through_its_entry_point():
    case = Case("vff")
    assert case.name == "VFF" and case.plugin.target == "tomizuka_zpetc.velocity_feedforward:CASE"
    assert case.law is velocity_feedforward and not Case.problems()


def test_the_scheduler_the_batch_and_a_sweep_run_it_alike_and_it_tracks():
    traj = circle_test(MACHINE, 20.0, 5000.0, turns=0.3)
    vff, b = scalar(Case("VFF"), traj), scalar(Case.B, traj)
    err = lambda r: np.sqrt(np.mean(np.sum((r.positions_mm - traj.ref_mm - (r.positions_mm[0] - traj.ref_mm[0])) ** 2,
                                           axis=1)[200:]))
    assert err(vff) < err(b) / 10, (err(vff), err(b))                  # the feedforward's point
    batch = BatchSimulator([(MACHINE, DOC), (MACHINE, DOC)], Case("VFF"), traj).run()
    for i in range(2):
        np.testing.assert_array_equal(batch.positions_mm[i], vff.positions_mm)
    spec = parse_spec('[run]\ncase = "vff"\nfeed = 5000\nradius = 20\nturns = 0.3\n'
                      '[grid]\n"design.dob.lpf_cutoff_hz" = [79.57747154594767]\n', MACHINE)
    rows = run_batch(MACHINE, list(spec.runs()))["rows"]
    assert [r["status"] for r in rows] == ["completed"] and rows[0]["case"] == "VFF"


class FakeEntryPoint:
    def __init__(self, obj, name="bad"):
        self.name, self.value, self.dist, self._obj = name, f"fake:{name}", None, obj

    def load(self):
        return self._obj


@pytest.mark.parametrize("law, why", [
    (lambda params, state: 0.0, r"law\(params, state\) must take exactly \(params, state, signals\)"),
    (lambda params, state, signals, extra=1: 0.0, r"must take exactly \(params, state, signals\)"),
    (3.0, "law is a float, not a function"),
])
def test_a_law_of_the_wrong_signature_is_one_line_naming_the_plugin(law, why):
    case, problem = _load_plugin(FakeEntryPoint(replace(CASE, name="BADLAW", law=law)), {"B": Case.B}, {})
    assert case is None and problem.startswith("case plug-in bad (fake:bad, from ? ?): ")
    assert __import__("re").search(why, problem) and "\n" not in problem
    assert Case("B") is Case.B                                           # the built-in cases still work


@pytest.mark.skipif(jit.KERNELS != jit.COMPILED, reason="the kernels are not compiled here")
@pytest.mark.filterwarnings("ignore:unsafe cast")
def test_a_law_that_does_not_compile_is_one_line_naming_the_plugin():
    def bad(params, state, signals):
        return {"not": "a number"}[params]                               # no compiled meaning
    case = ControlCase("BADC", "a law numba cannot type", observer=True, feedforward=False, design=CASE.design,
                       law=bad, plugin=Case("VFF").plugin)
    with pytest.raises(MotionCardError, match=r"^case BADC \(plug-in vff .*\): numba could not compile the kernels "
                                              r"\(\w+: .*\); MOTIONCARD_KERNELS=interpreted runs them as Python$"):
        Controller(MACHINE, DOC, case)
    assert Controller(MACHINE, DOC, Case.C).preview > 0                  # the built-in cases still work


@pytest.mark.skipif(jit.KERNELS != jit.COMPILED, reason="the kernels are not compiled here")
def test_a_law_that_allocates_is_refused_with_where_it_allocates():
    """Laws compile without numba's runtime, as the kernels do: an array made in the loop is refused,
    and the line points at the law, not at numba's own code."""
    def allocating(params, state, signals):
        return np.zeros(2)[0]
    case = ControlCase("ALLOC", "a law that makes an array", observer=True, feedforward=False, design=CASE.design,
                       law=allocating, plugin=Case("VFF").plugin)
    with pytest.raises(MotionCardError, match=r"^case ALLOC \(plug-in vff .*\): numba could not compile the kernels "
                                              r"\(TypingError: No implementation of function .*zeros.*, at "
                                              r'".*test_vff\.py", line \d+\); MOTIONCARD_KERNELS='):
        Controller(MACHINE, DOC, case)


@pytest.mark.integration
def test_run_replay_and_table1_run_it_like_a_built_in_case(tmp_path, cli):
    common = ["--mode", "lockstep", "-i", "local", "-c", "vf" + tmp_path.name[-6:], "--turns", "0.2", "--json"]
    p = cli("run", "--case", "vff", *common, "--log", str(tmp_path / "VFF.mcap"))
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["tracking_rms_mm"] < 0.1
    log = RunLog.open(tmp_path / "VFF.mcap")
    assert log.run["case"] == "VFF" and log.run["case_plugin"] == "motioncard-tomizuka-zpetc 0.1.0"
    assert log.design["cases"]["VFF"]["axes"]["y"]["law"]["state"] == 2
    check = cli("replay", str(tmp_path / "VFF.mcap"), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
    table = cli("table1", "--cases", "vff", *common[:4], "--turns", "0.1", "--json", "--log-dir", str(tmp_path / "t1"))
    assert table.returncode == 0, table.stderr
    assert [r["case"] for r in json.loads(table.stdout)["results"]] == ["VFF", "VFF"]
