"""Runtime control blocks (the kernels of driver/control/kernels.py, one lane each): PID semantics, the
feedforward's preview, the observer, stale feedback."""

import numpy as np
import pytest

from design.document import build_document
from design.machine_design import design_machine
from design.filters import Filter
from driver.control import kernels as K
from driver.control.cases import Case
from driver.control.controller import AxisController, Controller
from driver.control.packing import AxisLaw, Lanes, observer_filters
from driver.control.pid import PidGains
from machine.errors import DesignError, MotionCardError
from machine.model import load_machine

T = 1e-3


@pytest.fixture(scope="module")
def doc():
    return build_document(design_machine(load_machine()))


def lane(gains=PidGains(pgain=0.0), **kw) -> Lanes:
    """One lane of the given laws (a unit D/A and scale), reset at 0."""
    m = load_machine()
    return Lanes([AxisLaw(name="x", dt_s=T, gains=gains, model=Filter([0.0, 1.0], [1.0]), dac=m.axes[0].command,
                          scale_mm_s_per_v=1.0, applied_per_code_mm_s=1.0, **kw)], 1)


class Pid:
    """The PID kernel of one lane, called as the controller calls it."""

    def __init__(self, gains, dt):
        assert dt == T
        self.c = lane(gains)

    def update(self, command, feedback):
        return K.pid_update(self.c.coef, self.c.state, 0, command, feedback)[1]

    @property
    def saturated(self):
        return bool(self.c.state[0, K.S_SATURATED])

    @property
    def error_i(self):
        return float(self.c.state[0, K.S_ERROR_I])


def test_pid_proportional_deadband_maxerror():
    pid = Pid(PidGains(pgain=10.0, deadband_mm=0.1, maxerror_mm=1.0), T)
    assert pid.update(0.05, 0.0) == 0.0                      # inside the deadband
    assert pid.update(0.6, 0.0) == pytest.approx(5.0)        # (0.6 - 0.1) * 10
    assert pid.update(5.0, 0.0) == pytest.approx(9.0)        # error limited to 1.0, then deadband


def test_pid_integrator_holds_while_saturated():
    pid = Pid(PidGains(pgain=1.0, igain=100.0, maxoutput_mm_s=2.0), T)
    for _ in range(100):
        out = pid.update(10.0, 0.0)
    assert out == 2.0 and pid.saturated
    held = pid.error_i
    pid.update(10.0, 0.0)
    assert pid.error_i == held                               # no wind-up while saturated
    pid2 = Pid(PidGains(pgain=1.0, igain=100.0), T)
    for _ in range(100):
        pid2.update(10.0, 0.0)
    assert pid2.error_i == pytest.approx(100 * 10.0 * T)


def test_pid_feedforward_terms():
    pid = Pid(PidGains(pgain=0.0, ff0=2.0, ff1=0.5, ff2=0.1), T)
    pid.update(0.0, 0.0)
    out = pid.update(1e-3, 0.0)                              # command ramp of 1 mm/s
    assert out == pytest.approx(2.0 * 1e-3 + 0.5 * 1.0 + 0.1 * (1.0 / T))


def test_feedforward_with_preview_has_no_lag_on_a_ramp(doc):
    ax = doc["axes"]["x"]
    L = ax["feedforward"]["preview"]
    c = lane(feedforward=Filter(ax["feedforward"]["num"], ax["feedforward"]["den"]), preview=L)
    r = np.arange(2000) * 0.05                               # 50 mm/s ramp
    out = [K.filter_step(c.lay, c.coef, c.state, 0, K.FF, r[min(k + L, len(r) - 1)]) for k in range(1500)]
    # R(1) = 1 and a zero-phase (symmetric) R: the shaped reference through T reproduces r without lag
    t_loop = ax["closed_loop"]
    from scipy import signal
    p = signal.lfilter(t_loop["num"], t_loop["den"], out)
    assert np.max(np.abs(p[500:1400] - r[500:1400])) < 1e-6


def test_observer_rejects_a_constant_input_disturbance(doc):
    """Case B: a constant disturbance at the plant input is estimated exactly (Q N_n(1) = 1)."""
    ax = doc["axes"]["x"]
    q, dn, nn = observer_filters(ax["dob"]["q_num"], ax["dob"]["q_den"], ax["velocity_num"], ax["velocity_den"])
    c = lane(q=q, dn=dn, nn=nn)
    plant = Filter(ax["velocity_num"][1:], ax["velocity_den"])
    v = 0.0
    eps = 0.0
    for _ in range(3000):
        v = plant.step(eps + 3.0)                            # disturbance d = 3 mm/s, command u = 0
        c.sig[0, K.G_MEASURED], c.sig[0, K.G_FRESH] = c.sig[0, K.G_POSITION] + v * T, 1.0
        K.update(c.lay, c.coef, c.state, c.sig, 0)           # P gain 0: the output is -d_hat
        d_hat = c.sig[0, K.G_DISTURBANCE]
        eps = 0.0 - d_hat
        K.filter_step(c.lay, c.coef, c.state, 0, K.NN, eps)  # the observer's input as applied
    assert d_hat == pytest.approx(3.0, rel=1e-6)
    assert abs(v) < 1e-6                                     # the disturbance no longer moves the axis


def test_observer_needs_a_strictly_proper_nominal_plant():
    with pytest.raises(DesignError, match="z\\^-1"):
        observer_filters([1.0], [1.0], [0.5, 0.1], [1.0, -0.5])


def test_stale_tick_extrapolates_and_spreads_the_velocity(doc):
    m = load_machine()
    a = AxisController.single(m.axes[0], doc["axes"]["x"], Case.B, T)
    a.reset(0.0)
    a.update(0.0, 0.0, 0.0, True)
    a.update(0.01, 0.01, 0.01, True)                         # 10 mm/s
    a.update(0.02, 0.02, 0.01, False)                        # stale: value not new
    assert a.position == pytest.approx(0.02) and a.velocity == pytest.approx(10.0)
    a.update(0.03, 0.03, 0.03, True)                         # two cycles of motion in one sample
    assert a.velocity == pytest.approx(10.0)


def test_controller_checks_the_design_document(doc):
    m = load_machine()
    bad = dict(doc, axes={"x": doc["axes"]["x"]})
    with pytest.raises(MotionCardError, match="no axis 'y'"):
        Controller(m, bad, Case.A)
    with pytest.raises(MotionCardError, match="case 'D'"):
        Case.parse("D")
    c = Controller(m, doc, Case.C)
    assert c.preview == doc["axes"]["x"]["feedforward"]["preview"]
    assert Controller(m, doc, Case.A).preview == 0


def test_case_lists_for_table1_cases():
    from driver.control.cases import Case
    assert Case.parse_list("c, a") == [Case.C, Case.A] and Case.parse_list("all") == list(Case)
    for bad, why in (("A,Q", "case 'Q': must be one of A, B, C"), ("A,a", "named twice"), (" , ", "at least one")):
        with pytest.raises(MotionCardError, match=why):
            Case.parse_list(bad)
