"""The compiled tick (driver/control/kernels.py) against the controller it replaced, bit for bit, and
compiled against interpreted.

The oracle (tests/driver/control/legacy_controller.py) is the interpreted controller of before; both are
driven by the same inputs, built to reach every branch: a circle with feedback gaps under both gap
policies, the full LinuxCNC PID with its limits, references that push the D/A into its clamp, and a
NaN position at the end. Every D/A code and every logged signal must be the same float, bit for bit.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from design import jit
from design.document import build_document
from design.machine_design import design_machine
from driver.control import kernels as K
from driver.control.cases import Case
from driver.control.controller import Controller, FeedbackGap
from machine.errors import MotionCardError
from machine.model import load_machine
from machine.overrides import with_overrides
from tests.driver.control.legacy_controller import LegacyController

TWIN = load_machine("dyna1007-twin")       # friction models, the tuned design: every case can run
FULL_PID = {"axes.x.pid.igain": 40.0, "axes.x.pid.dgain": 0.002, "axes.x.pid.ff1": 0.3, "axes.x.pid.ff2": 1e-4,
            "axes.x.pid.deadband_mm": 2e-4, "axes.x.pid.maxerror_mm": 0.5, "axes.x.pid.maxoutput_mm_s": 35.0,
            "axes.y.pid.bias": 0.05, "axes.y.pid.ff0": 0.5}
SIGNALS = {"reference": K.G_REFERENCE, "shaped": K.G_SHAPED, "position": K.G_POSITION, "error": K.G_ERROR,
           "velocity": K.G_VELOCITY, "output": K.G_OUTPUT, "disturbance": K.G_DISTURBANCE, "applied": K.G_APPLIED,
           "volts": K.G_VOLTS, "friction": K.G_FRICTION, "coupling": K.G_COUPLING}


def inputs(n_axes: int, ticks: int = 1500, seed: int = 7):
    """(reference, measured, fresh) per tick: a 30 mm circle at 5000 mm/min, the axes following with
    lag and noise, 12 % of the ticks without fresh feedback (runs of up to 4), two spikes that clamp
    the D/A, the last position NaN."""
    rng = np.random.default_rng(seed)
    k = np.arange(ticks + 40)
    w = 5000 / 60 / 30 * 1e-3
    ref = np.zeros((k.size, n_axes))
    ref[:, 0], ref[:, 1] = 30 * np.cos(w * k) - 30, 30 * np.sin(w * k)
    measured = np.roll(ref, 3, axis=0)[:ticks] + rng.normal(0, 2e-4, (ticks, n_axes))
    measured[ticks // 4, 0] += 3.0                                    # D/A clamped on axis x
    measured[ticks * 3 // 5:ticks * 3 // 5 + 3, 1] -= 2.0             # and on y, three ticks
    measured[-1, 0] = np.nan
    fresh = np.ones((ticks, n_axes), bool)
    for start in rng.choice(ticks - 5, ticks // 40, replace=False):
        fresh[start:start + rng.integers(1, 5)] = False
    return ref, measured, fresh


def run_kernels(ctl: Controller, ref, measured, fresh) -> np.ndarray:
    """(ticks, axes, signals + code) of ``ctl`` stepped as the scheduler steps it."""
    ticks, n = measured.shape
    ctl.reset(ref[0])
    ctl.prepare(ref)
    out = np.zeros((ticks, n, len(SIGNALS) + 1))
    last = ref.shape[0] - 1
    for k in range(ticks):
        ahead = min(k + ctl.preview, last)
        ctl.sig[:, K.G_REFERENCE], ctl.sig[:, K.G_AHEAD] = ref[k], ref[ahead]
        ctl.sig[:, K.G_MEASURED], ctl.sig[:, K.G_FRESH] = measured[k], fresh[k]
        ctl.step(k)
        out[k, :, :-1] = ctl.sig[:, list(SIGNALS.values())]
        out[k, :, -1] = ctl.sig[:, K.G_CODE]
    return out


def run_legacy(ctl: Controller, machine, ref, measured, fresh) -> tuple[np.ndarray, list[int]]:
    legacy = LegacyController(ctl, machine)
    ticks, n = measured.shape
    legacy.reset(ref[0])
    legacy.prepare(ref)
    out = np.zeros((ticks, n, len(SIGNALS) + 1))
    last = ref.shape[0] - 1
    for k in range(ticks):
        ahead = min(k + legacy.preview, last)
        codes = legacy.tick(k, ref[k].tolist(), ref[ahead].tolist(), measured[k].tolist(), fresh[k].tolist())
        for i, a in enumerate(legacy.axes):
            out[k, i, :-1] = [getattr(a, name) for name in SIGNALS]
            out[k, i, -1] = codes[i]
    return out, [a.dac.clamped for a in legacy.axes]


def assert_bits_equal(got: np.ndarray, want: np.ndarray) -> None:
    """The same float64 bits everywhere (NaN included); on failure, the first tick, axis and signal."""
    diff = got.view(np.int64) != want.view(np.int64)
    diff &= ~(np.isnan(got) & np.isnan(want))                         # any NaN is the NaN the oracle has
    if diff.any():
        k, i, s = np.argwhere(diff)[0]
        name = (list(SIGNALS) + ["code"])[s]
        raise AssertionError(f"tick {k}, axis {i}, {name}: kernels {got[k, i, s]!r}, before {want[k, i, s]!r}")


@pytest.fixture(scope="module")
def docs():
    full = with_overrides(TWIN, FULL_PID)
    return {"twin": (TWIN, build_document(design_machine(TWIN))), "full": (full, build_document(design_machine(full)))}


@pytest.mark.parametrize("case", [c for c in Case if c.plugin is None], ids=lambda c: c.value)
def test_every_case_is_the_controller_of_before_bit_for_bit(docs, case):
    machine, doc = docs["twin"]
    ctl = Controller(machine, doc, case)
    ref, measured, fresh = inputs(len(machine.axes))
    want, clamped = run_legacy(ctl, machine, ref, measured, fresh)
    assert_bits_equal(run_kernels(ctl, ref, measured, fresh), want)
    assert ctl.clamped == clamped and min(clamped) > 0                  # the clamp was reached and counted alike


@pytest.mark.parametrize("gap", list(FeedbackGap), ids=lambda g: g.value)
@pytest.mark.parametrize("case", [Case.A, Case.C, Case.CCF], ids=lambda c: c.value)
def test_the_full_pid_and_both_gap_policies_are_the_controller_of_before(docs, case, gap):
    machine, doc = docs["full"]
    ctl = Controller(machine, doc, case, gap)
    assert not ctl.lanes.laws[0].p_only
    ref, measured, fresh = inputs(len(machine.axes), seed=11)
    want, _ = run_legacy(ctl, machine, ref, measured, fresh)
    got = run_kernels(ctl, ref, measured, fresh)
    assert_bits_equal(got, want)
    if not case.coupled:                                              # (the CCC adds to the output after the PID)
        out = np.abs(got[:-1, 0, list(SIGNALS).index("output")])
        assert out.max() == 35.0 and (out == 35.0).sum() > 10         # maxoutput reached and held


def test_the_oracle_would_see_a_changed_law(docs):
    """The comparison can fail: one changed coefficient in the lanes is found at the first tick it acts."""
    machine, doc = docs["twin"]
    ctl = Controller(machine, doc, Case.B)
    ref, measured, fresh = inputs(len(machine.axes), ticks=300)
    want, _ = run_legacy(ctl, machine, ref, measured, fresh)
    ctl.coef[1, K.C_PGAIN] = np.nextafter(ctl.coef[1, K.C_PGAIN], np.inf)      # one ulp on axis y's K_p
    with pytest.raises(AssertionError, match="axis 1"):
        assert_bits_equal(run_kernels(ctl, ref, measured, fresh), want)


SCRIPT = """
import json, sys
import numpy as np
from design import jit
from design.document import build_document
from design.machine_design import design_machine
from driver.control.cases import Case
from driver.control.controller import Controller
from machine.model import load_machine
from tests.driver.control.test_kernels import inputs, run_kernels
m = load_machine("dyna1007-twin")
doc = json.load(open(sys.argv[1]))
out = [run_kernels(Controller(m, doc, Case(c)), *inputs(2, ticks=600)) for c in ("B", "CCF")]
np.save(sys.argv[2], np.stack(out))
print(jit.KERNELS)
"""


@pytest.mark.skipif(jit.KERNELS != jit.COMPILED, reason=f"the kernels are not compiled here ({jit.describe()})")
@pytest.mark.slow
def test_compiled_and_interpreted_kernels_give_the_same_bits(docs, tmp_path):
    """The same kernels as Python (MOTIONCARD_KERNELS=interpreted, in a process of its own) and compiled
    (here): no fastmath, the same operations in the same order, so the same bits."""
    machine, doc = docs["twin"]
    (tmp_path / "doc.json").write_text(json.dumps(doc))
    env = dict(os.environ, MOTIONCARD_KERNELS="interpreted")
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "doc.json"), str(tmp_path / "out.npy")],
                          env=env, capture_output=True, text=True, timeout=600, cwd=os.getcwd())
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "interpreted"
    interpreted = np.load(tmp_path / "out.npy")
    doc = json.loads((tmp_path / "doc.json").read_text())
    for got, case in zip(interpreted, (Case.B, Case.CCF)):
        assert_bits_equal(run_kernels(Controller(machine, doc, case), *inputs(2, ticks=600)), got)


def test_a_bad_kernels_setting_is_one_line_naming_it(tmp_path):
    env = dict(os.environ, MOTIONCARD_KERNELS="fast")
    done = subprocess.run([sys.executable, "-m", "motioncard.cli", "cases"], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2
    assert done.stderr.strip() == ("motioncard: error: MOTIONCARD_KERNELS='fast': known are 'compiled' and "
                                   "'interpreted'")


def test_a_compiler_failure_is_one_line_with_the_way_out(monkeypatch):
    monkeypatch.setattr(jit, "KERNELS", jit.COMPILED)

    def broken():
        raise TypeError("No implementation of function Function(<built-in function round>)\nmore detail")
    with pytest.raises(MotionCardError, match=r"^controller: numba could not compile the kernels \(TypeError: No "
                                              r"implementation of function Function\(<built-in function round>\)\); "
                                              r"MOTIONCARD_KERNELS=interpreted runs them as Python$"):
        jit.first_call("controller", broken)
