"""The laws beyond the paper: Koren's contour-error estimate and CCC, friction feedforward, their
stability check, and what they do in closed loop."""

import math

import numpy as np
import pytest

from design.document import build_document
from design.filters import Filter
from design.machine_design import ccc_margins, design_machine
from driver.analysis.metrics import path_errors
from driver.control import kernels as K
from driver.control.contouring import (
    contour_estimate,
    friction_feedforward_mm_s,
    path_frame,
    reference_velocity_mm_s,
)
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.packing import AxisLaw, Lanes
from driver.control.pid import PidGains
from driver.motion.trajectory import circle_test
from emulator.plant import AxisPlant
from machine.errors import MotionCardError
from machine.model import FrictionModel, load_machine
from machine.overrides import with_overrides
from motioncard.simulation.batch import BatchSimulator

T = 1e-3
BASE = load_machine()


def _exact_left_distance_circle(p, center, radius):
    """Signed distance of p to a CCW circle, positive to the left of the direction of travel (inside)."""
    return radius - math.hypot(p[0] - center[0], p[1] - center[1])


def test_the_line_estimate_is_the_exact_distance_to_the_line():
    rng = np.random.default_rng(1)
    for _ in range(50):
        theta = rng.uniform(-math.pi, math.pi)
        t = np.array([math.cos(theta), math.sin(theta)])
        n = np.array([-t[1], t[0]])
        d = rng.normal(0.0, 0.5, 2)
        eps, cx, cy = contour_estimate(d[0], d[1], t[0], t[1], n[0], n[1], 0.0)
        assert eps == pytest.approx(float(d @ n), abs=1e-15)          # Koren (1980): C = (-sin, cos)
        assert (cx, cy) == pytest.approx((-math.sin(theta), math.cos(theta)))


def test_the_variable_gain_estimate_on_a_circle_removes_the_lag_error_of_the_linear_one():
    radius, center = 30.0, np.array([0.0, 0.0])
    worst_vg = worst_lin = 0.0
    for theta in np.linspace(0, 2 * math.pi, 37):
        r = center + radius * np.array([math.cos(theta), math.sin(theta)])
        t = np.array([-math.sin(theta), math.cos(theta)])          # CCW
        n = np.array([-t[1], t[0]])                                # towards the centre
        for lag, off in ((1.2, 0.0), (0.5, 0.01), (1.0, -0.02)):   # case B lags ~1.2 mm along the path
            p = r - lag * t + off * n
            d = p - r
            exact = _exact_left_distance_circle(p, center, radius)
            eps, *_ = contour_estimate(d[0], d[1], t[0], t[1], n[0], n[1], 1.0 / radius)
            lin, *_ = contour_estimate(d[0], d[1], t[0], t[1], n[0], n[1], 0.0)
            worst_vg, worst_lin = max(worst_vg, abs(eps - exact)), max(worst_lin, abs(lin - exact))
    assert worst_lin > 0.02                    # kappa lag^2 / 2 = 0.024 mm: a false contour error
    assert worst_vg < 3e-5                     # Koren & Lo (1991): exact to O(|d|^3 / R^2)


def test_the_path_frame_of_a_circle_test():
    for direction, sign in (("ccw", 1.0), ("cw", -1.0)):
        traj = circle_test(BASE, 30.0, 5000.0, direction, turns=0.5)
        t, n, kappa = path_frame(traj.ref_mm, T)
        moving = np.hypot(*np.gradient(traj.ref_mm[:, :2], T, axis=0).T) > 10.0
        assert np.allclose(np.hypot(t[moving, 0], t[moving, 1]), 1.0)
        assert np.allclose(t[:, 0] * n[:, 0] + t[:, 1] * n[:, 1], 0.0)
        cruise = moving & traj.measured
        assert kappa[cruise] == pytest.approx(np.full(cruise.sum(), sign / 30.0), rel=1e-4)
    rest = np.zeros((5, 2))
    t, n, kappa = path_frame(rest, T)
    assert not t.any() and not n.any() and not kappa.any()            # no direction at rest: no coupling


class Coupling:
    """The CCC of kernels.extend on two lanes of their own (everything else of the lanes zero)."""

    def __init__(self, gain, integral, ref):
        m = BASE
        law = AxisLaw(name="x", dt_s=T, gains=PidGains(pgain=0.0), model=Filter([0.0, 1.0]), dac=m.axes[0].command,
                      scale_mm_s_per_v=1.0, applied_per_code_mm_s=1.0, coupled=True, ccc_gain_per_s=gain,
                      ccc_integral_per_s=integral, extended=True)
        self.c = Lanes([law, law], 2)
        t, n, kappa = path_frame(ref, T)
        self.table = np.column_stack([t, n, kappa])

    def correction(self, k, p_x, p_y, r_x, r_y):
        sig = self.c.sig
        sig[:, K.G_POSITION], sig[:, K.G_REFERENCE] = (p_x, p_y), (r_x, r_y)
        K.extend(self.c.lay, self.c.coef, self.c.state, sig, self.table, k, 0, 2)
        return sig[0, K.G_COUPLING], sig[1, K.G_COUPLING]

    eps = property(lambda self: self.c.sig[0, K.G_CCC_EPS])
    u = property(lambda self: self.c.sig[0, K.G_CCC_U])


def test_the_ccc_correction_pushes_back_along_the_normal():
    ref = np.column_stack([np.arange(100) * 0.05, np.zeros(100)])    # +x at 50 mm/s
    c = Coupling(20.0, 0.0, ref)
    du_x, du_y = c.correction(50, ref[50, 0], ref[50, 1] + 0.01, ref[50, 0], ref[50, 1])   # 10 um to the left
    assert c.eps == pytest.approx(0.01) and du_x == pytest.approx(0.0, abs=1e-12)
    assert du_y == pytest.approx(-20.0 * 0.01)                        # u_c = K_c eps, back to the right
    c = Coupling(20.0, 10.0, ref)
    for k in range(10):
        c.correction(k, ref[k, 0], 0.01, ref[k, 0], 0.0)
    assert c.u == pytest.approx(20.0 * (0.01 + 10.0 * 10 * 0.01 * T))  # K_c (eps + K_i sum eps T)


def test_the_friction_feedforward_is_the_emulators_friction_curve():
    m = with_overrides(BASE, {"axes.x.emulator.coulomb_friction_mm_s": 1.3, "axes.x.emulator.static_friction_mm_s": 2.1,
                              "axes.x.emulator.stribeck_velocity_mm_s": 4.0, "axes.x.emulator.friction_smoothing_mm_s": 0.9})
    plant = AxisPlant(m.axes[0], m.emulator, T, 0)
    model = FrictionModel(1.3, 2.1, 4.0, 0.9)
    v = np.linspace(-30, 30, 241)
    assert friction_feedforward_mm_s(v, model) == pytest.approx([plant.friction_mm_s(x) for x in v], abs=1e-12)
    assert not friction_feedforward_mm_s(v, FrictionModel()).any()
    ref = np.column_stack([np.sin(np.arange(50) * 0.1)])
    ahead = reference_velocity_mm_s(ref, T, 3)
    assert ahead[10, 0] == pytest.approx(np.gradient(ref[:, 0], T)[13])


def test_the_cases_beyond_the_paper_say_what_they_lack():
    doc = build_document(design_machine(BASE))
    with pytest.raises(MotionCardError, match="friction model: axis x"):
        Controller(BASE, doc, Case.CFF)
    with pytest.raises(MotionCardError, match="ccc_gain_per_s > 0"):
        Controller(BASE, doc, Case.CCC)
    assert Case.parse("ccf") is Case.CCF and not Case.CCF.paper and Case.CCF.coupled and Case.CCF.friction_feedforward


def test_the_ccc_stability_check():
    d = design_machine(BASE)
    a = d.axes[0]
    kp = a.position.position_gain
    assert ccc_margins(a.velocity, kp, a.dob.q, 0.0, 0.0) is None
    m10, m40 = (ccc_margins(a.velocity, kp, a.dob.q, kc, 0.0) for kc in (10.0, 40.0))
    assert m10.stable and m40.stable and a.margins_case_b.gain_high > m10.gain_high > m40.gain_high
    assert not ccc_margins(a.velocity, kp, a.dob.q, 5000.0, 0.0).stable
    with_i = ccc_margins(a.velocity, kp, a.dob.q, 10.0, 20.0)
    assert with_i.stable and with_i.gain_low > 0.0            # the integral needs some plant gain
    twin = with_overrides(BASE, {"design.contouring.ccc_gain_per_s": 10.0})
    doc = build_document(design_machine(twin))
    assert doc["axes"]["x"]["ccc"]["margins"]["gain_high"] == pytest.approx(m10.gain_high)
    assert build_document(d)["axes"]["x"]["ccc"] is None


@pytest.fixture(scope="module")
def frictional():
    """The paper's machine with a stiff friction (the twin's kind) and its model in the controller."""
    e, f = "axes.{}.emulator.", "axes.{}.friction_model."
    over = {"design.contouring.ccc_gain_per_s": 10.0, "design.contouring.ccc_integral_per_s": 20.0}
    for ax, fc, fs in (("x", 3.0, 6.0), ("y", 1.5, 3.0)):
        over.update({e.format(ax) + "coulomb_friction_mm_s": fc, e.format(ax) + "static_friction_mm_s": fs,
                     e.format(ax) + "friction_smoothing_mm_s": fs / 3, f.format(ax) + "coulomb_mm_s": fc,
                     f.format(ax) + "static_mm_s": fs, f.format(ax) + "stribeck_mm_s": 5.0,
                     f.format(ax) + "smoothing_mm_s": fs / 3})
    m = with_overrides(BASE, over)
    return m, build_document(design_machine(m))


def test_in_closed_loop_each_law_lowers_the_contour_error_of_case_c(frictional):
    m, doc = frictional
    traj = circle_test(m, 30.0, 5000.0, turns=1.0)
    contour = {}
    for case in (Case.C, Case.CCC, Case.CFF, Case.CCF):
        res = BatchSimulator([(m, doc)], case, traj).run()
        contour[case] = path_errors(traj, res.positions_mm[0], res.references_mm(0)).contour_rms_mm
    assert contour[Case.CCC] < 0.98 * contour[Case.C]        # alone a mild stiffening (K_c = 10 1/s)
    assert contour[Case.CFF] < 0.7 * contour[Case.C]
    assert contour[Case.CCF] < 0.7 * contour[Case.C]
    # a friction model 20 % short of the truth: the coupling takes up part of what the feedforward misses
    short = with_overrides(m, {f"axes.{ax}.friction_model.{k}": 0.8 * getattr(a.friction_model, k)
                               for ax, a in (("x", m.axes[0]), ("y", m.axes[1])) for k in ("coulomb_mm_s", "static_mm_s")})
    res = {case: BatchSimulator([(short, doc)], case, traj).run() for case in (Case.CFF, Case.CCF)}
    off = {case: path_errors(traj, r.positions_mm[0], r.references_mm(0)).contour_rms_mm for case, r in res.items()}
    assert off[Case.CCF] < 0.98 * off[Case.CFF]
