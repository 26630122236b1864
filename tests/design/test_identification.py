"""design.identification: the excitation keeps the machine's limits, the estimator recovers a known
loop and its friction constants from noisy data, and bad orders or data are one clear error."""

import numpy as np
import pytest
from scipy import signal

from design.identification.excitation import legs_and_velocity, plan_excitation, prbs
from design.identification.fit import Segment, check_orders, fit_velocity_loop
from design.identification.frf import model_deviation, welch_response
from machine.errors import MotionCardError
from machine.model import load_machine

M = load_machine()
X = M.axis("x")
T = M.period_s


def _plan(**kw):
    lim = X.limits
    return plan_excitation(T, lim.max_velocity_mm_s, lim.max_acceleration_mm_s2, lim.travel_mm,
                           X.velocity_num, X.velocity_den, **kw)


def test_prbs_is_the_maximum_length_sequence():
    bits = prbs(2 * 32767, seed=5)
    assert np.array_equal(bits[:32767], bits[32767:])                     # period 2^15 - 1 ...
    assert not any(np.array_equal(bits[:200], bits[k:k + 200]) for k in range(1, 32767, 997))   # ... and no shorter
    assert (bits[:32767] > 0).sum() == 16384                               # one more 1 than -1
    with pytest.raises(MotionCardError, match="seed 32768: must be in"):
        prbs(10, seed=32768)


def test_the_excitation_keeps_velocity_acceleration_travel_and_time():
    plan = _plan(seconds=20.0)
    legs, v = legs_and_velocity(plan)
    lim = X.limits
    assert len(v) * T <= 20.0
    assert np.max(np.abs(v)) <= lim.max_velocity_mm_s
    position = np.cumsum(v) * T
    assert np.max(np.abs(position)) <= lim.travel_mm / 2
    assert abs(position[-1]) < 2.0                                         # back where it started
    mean = v.copy()
    for leg in legs:                                                       # the ramps: at most half the limit
        c0, c1 = leg.cruise
        mean[c0:c1] = leg.direction * leg.speed_mm_s
        assert np.all(np.sign(v[c0:c1]) == leg.direction)                 # one friction branch per leg
    assert np.max(np.abs(np.diff(mean))) / T <= 0.5 * lim.max_acceleration_mm_s2 * 1.001
    assert [leg.direction for leg in legs] == [(-1) ** i for i in range(len(legs))]
    assert {leg.speed_mm_s for leg in legs} == set(plan.speeds_mm_s)
    # the nominal loop's response to a PRBS edge stays within the other half of the acceleration limit
    step = signal.lfilter(X.velocity_num, X.velocity_den, np.ones(100))
    assert 2 * plan.amplitude_mm_s * np.max(np.diff(step)) / T <= 0.5 * lim.max_acceleration_mm_s2 * 1.001


@pytest.mark.parametrize("kw, message", [
    ({"seconds": 0.5}, r"seconds 0.5: must be in \[1, 3600\]"),
    ({"band_hz": 600.0}, r"band 600 Hz: must be in \(0, 500\]"),
    ({"speeds_mm_s": (30.0, 250.0)}, r"speeds 30, 250 mm/s: must satisfy 0 < low <= high <= 200"),
    ({"amplitude_mm_s": 40.0}, r"amplitude 40 mm/s: must be in \(0, 30\)"),
])
def test_bad_excitation_settings_name_the_value_and_the_range(kw, message):
    with pytest.raises(MotionCardError, match=message):
        _plan(**kw)


TRUE_NUM = [0.0, -0.0049, 0.0473, 0.1077]
TRUE_DEN = [1.0, -0.8894, 0.2398, -0.1953]


def _data(seed=1, noise=0.3, n_legs=6, length=3000, c=(1.7, 2.7)):
    rng = np.random.default_rng(seed)
    segs = []
    for i in range(n_legs):
        d = 1 if i % 2 == 0 else -1
        u = d * 30.0 + 4.0 * np.repeat(rng.choice([-1.0, 1.0], length // 2), 2)
        w = u + (c[0] if d > 0 else c[1])
        v = signal.lfilter(TRUE_NUM, TRUE_DEN, w, zi=signal.lfiltic(TRUE_NUM, TRUE_DEN, [d * 30.0 * 0.86] * 3,
                                                                      list(w[:1]) * 3))[0]
        segs.append(Segment(u=u, v=v + noise * rng.standard_normal(length), direction=d, history=4))
    return segs


def test_output_error_recovers_a_known_loop_and_its_input_constants():
    segs = _data()
    fit = fit_velocity_loop(segs[:-1], segs[-1:], 3, 3)
    w = np.linspace(0.001, 0.6, 200)                  # 0.16 .. 95 Hz
    _, h = signal.freqz(fit.num, fit.den, worN=w)
    _, h0 = signal.freqz(TRUE_NUM, TRUE_DEN, worN=w)
    assert np.max(np.abs(h / h0 - 1)) < 0.02
    assert fit.dc_gain == pytest.approx(sum(TRUE_NUM) / sum(TRUE_DEN), rel=0.005)
    assert fit.input_constant_mm_s[1] == pytest.approx(1.7, abs=0.05)
    assert fit.input_constant_mm_s[-1] == pytest.approx(2.7, abs=0.05)
    assert fit.coulomb_mm_s == pytest.approx(0.5, abs=0.05) and fit.offset_mm_s == pytest.approx(2.2, abs=0.05)
    assert fit.stable and not fit.problems and fit.num[0] == 0.0
    assert all(0 < s < 0.05 for s in fit.num_std + fit.den_std)
    assert fit.validation_fit_percent > 70 and abs(fit.validation_fit_percent - fit.fit_percent) < 3   # noise-limited
    frf = welch_response([(s.u, s.v) for s in segs], T, 512)
    dev, bins = model_deviation(frf, fit.num, fit.den, T)
    assert bins > 20 and dev < 0.03
    low, _ = model_deviation(frf, [0.0, 0.1], [1.0, -0.88], T)       # a first-order guess departs clearly
    assert low > 0.1


def test_orders_the_data_cannot_carry_and_data_without_motion_are_refused():
    segs = _data(n_legs=3, length=400)
    with pytest.raises(MotionCardError, match=r"orders nb=13, na=3: need 1 <= nb <= 12"):
        check_orders(13, 3, 10_000)
    with pytest.raises(MotionCardError, match=r"orders nb=12, na=12: 26 parameters from 1188 samples do not fit"):
        fit_velocity_loop(segs, [], 12, 12)
    still = [Segment(u=np.full(400, s.direction * 1.0), v=np.zeros(400), direction=s.direction, history=4) for s in segs]
    with pytest.raises(MotionCardError, match="the axis did not move"):
        fit_velocity_loop(still, [], 3, 3)
    with pytest.raises(MotionCardError, match="both directions"):
        fit_velocity_loop([s for s in segs if s.direction > 0], [], 3, 3)
