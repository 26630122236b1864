"""The pure axis model: timing contract, D/A, friction, encoder."""

import dataclasses
import random

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

from design.filters import Filter
from design.timing import loop_model, velocity_model
from emulator.plant import AxisPlant
from machine.model import load_machine
from tests.helpers import ideal


def _plant(machine, axis=0, seed=1):
    return AxisPlant(machine.axes[axis], machine.emulator, machine.period_s, seed)


def test_filter_matches_lfilter():
    rng = np.random.default_rng(3)
    b, a = [0.1, 0.3, -0.2, 0.05], [1.0, -1.2, 0.5, -0.1]
    f = Filter(b, a)
    x = rng.normal(size=500)
    y = [f.step(v) for v in x]
    assert_allclose(y, signal.lfilter(b, a, x), rtol=1e-12, atol=1e-14)


def test_filter_reset_to_steady_state():
    f = Filter([0.2, 0.1], [1.0, -0.5])
    f.reset(2.0)
    assert f.step(2.0) == pytest.approx(2.0 * 0.3 / 0.5)


@pytest.mark.parametrize("axis", [0, 1])
def test_ideal_plant_is_the_design_loop_model(axis):
    m = ideal()
    plant = _plant(m, axis)
    spec = m.axes[axis]
    rng = np.random.default_rng(axis)
    codes = rng.integers(-3000, 3000, size=400)
    u_mm_s = codes * spec.dac.lsb_v * spec.velocity_scale_mm_s_per_v
    # cycle k: the plant steps with u_{k-1}; p_0 comes from the initial zero command
    positions = []
    held = 0
    for k in range(len(codes)):
        plant.step(held, True)
        positions.append(plant.measured_mm)
        held = int(codes[k])
    model = loop_model(velocity_model(spec.velocity_num, spec.velocity_den, m.period_s))
    assert_allclose(positions, model.simulate(u_mm_s), rtol=0, atol=1e-12)


def test_dac_saturates_and_reports_it():
    m = ideal()
    plant = _plant(m)
    spec = m.axes[0]
    plant.step(10**6, True)
    assert plant.saturated
    assert plant.command_mm_s == pytest.approx(spec.dac.max_code * spec.dac.lsb_v * spec.velocity_scale_mm_s_per_v)
    plant.step(100, True)
    assert not plant.saturated


def test_disabled_drive_commands_zero():
    plant = _plant(ideal())
    for _ in range(50):
        plant.step(5000, False)
    assert plant.position_mm == 0.0


def _with_emulation(m, **changes):
    axes = tuple(dataclasses.replace(a, emulation=dataclasses.replace(a.emulation, **changes)) for a in m.axes)
    return dataclasses.replace(m, axes=axes)


def test_friction_opposes_motion_and_slows_the_axis():
    m = load_machine()
    with_f = _plant(dataclasses.replace(m, emulator=dataclasses.replace(m.emulator, noise=False, disturbance=False)))
    without = _plant(ideal())
    for _ in range(300):
        with_f.step(400, True)
        without.step(400, True)
    assert 0 < with_f.position_mm < without.position_mm
    assert with_f.friction_mm_s(5.0) > 0 > with_f.friction_mm_s(-5.0)
    # Stribeck: friction near standstill exceeds the Coulomb level
    em = m.axes[0].emulation
    assert with_f.friction_mm_s(2.0) > with_f.friction_mm_s(20.0) == pytest.approx(em.coulomb_friction_mm_s, rel=1e-3)
    # the regularised sign: friction passes smoothly through zero
    assert with_f.friction_mm_s(0.0) == 0.0 and 0 < with_f.friction_mm_s(0.01) < 0.1


def test_smooth_friction_lets_an_axis_come_to_rest_without_chatter():
    m = load_machine()
    p = _plant(dataclasses.replace(m, emulator=dataclasses.replace(m.emulator, noise=False, disturbance=False,
                                                                  encoder_quantization=True)))
    for _ in range(300):
        p.step(2000, True)
    for _ in range(500):
        p.step(0, True)
    counts = set()
    for _ in range(300):
        p.step(0, True)
        counts.add(p.count)
    assert len(counts) == 1 and abs(p.velocity_mm_s) < 1e-3


def test_command_offset_acts_only_while_enabled():
    m = load_machine()
    m = dataclasses.replace(m, emulator=dataclasses.replace(m.emulator, friction=False, noise=False))
    spec = m.axes[0]
    on, off = _plant(m), _plant(m)
    for _ in range(500):
        on.step(0, True)
        off.step(0, False)
    assert off.position_mm == 0.0
    expected_v = (
        spec.emulation.velocity_command_offset_v * spec.velocity_scale_mm_s_per_v * sum(spec.velocity_num) / sum(spec.velocity_den))
    assert on.velocity_mm_s == pytest.approx(expected_v, rel=1e-6)


def test_stiction_holds_below_static_level_and_breaks_away_above():
    m = _with_emulation(load_machine(), stiction=True)
    m = dataclasses.replace(m, emulator=dataclasses.replace(m.emulator, noise=False, disturbance=False))
    spec = m.axes[0]
    fs = spec.emulation.static_friction_mm_s
    per_code = spec.dac.lsb_v * spec.velocity_scale_mm_s_per_v
    p = _plant(m)
    below = int(0.9 * fs / per_code)
    for _ in range(200):
        p.step(below, True)
    assert p.position_mm == 0.0 and p.stuck           # held by static friction, no creep
    for _ in range(200):
        p.step(int(3 * fs / per_code), True)
    assert p.position_mm > 0 and not p.stuck          # broke away
    for _ in range(300):
        p.step(0, True)                               # coast to rest: sticks, then holds still
    at_rest = p.position_mm
    for _ in range(300):
        p.step(0, True)
    assert p.stuck and p.position_mm == at_rest and p.velocity_mm_s == 0.0


def test_encoder_quantises_and_wraps():
    m = ideal()
    m = dataclasses.replace(m, emulator=dataclasses.replace(m.emulator, encoder_quantization=True))
    plant = _plant(m)
    plant.position_mm = 2**31 / m.axes[0].counts_per_mm + 1e-3      # just past the int32 range
    plant.step(0, True)
    assert plant.count == -(2**31) + 2
    plant.position_mm = 0.00074
    plant.step(0, True)
    assert plant.count == 1                                         # 1.48 counts rounds to 1


def test_noise_is_deterministic_per_seed():
    m = load_machine()
    axes = list(m.axes)
    axes[0] = dataclasses.replace(axes[0], emulation=dataclasses.replace(axes[0].emulation, encoder_noise_mm=0.001))
    m = dataclasses.replace(m, axes=tuple(axes))
    runs = []
    for seed in (5, 5, 6):
        p = _plant(m, seed=seed)
        out = []
        for _ in range(20):
            p.step(100, True)
            out.append(p.measured_mm)
        runs.append(out)
    assert runs[0] == runs[1] and runs[0] != runs[2]


@pytest.mark.parametrize("seed", [0, 1, 7919, 2**40 + 3])
def test_the_noise_kernel_is_cpythons_random_gauss_bit_for_bit(seed):
    """Each lane's generator is CPython's random.Random written as a kernel: the same samples for the
    same seed, through several refills of its 624 words and both halves of Box-Muller."""
    m = load_machine()
    axes = list(m.axes)
    sd = 0.0013
    axes[0] = dataclasses.replace(axes[0], emulation=dataclasses.replace(axes[0].emulation, encoder_noise_mm=sd))
    m = dataclasses.replace(m, axes=tuple(axes))
    p = _plant(m, seed=seed)
    rng = random.Random(seed)
    got, want = [], []
    for _ in range(1500):                                   # 1500 samples: 3000 randoms, 6000 words
        p.step(0, False)                                     # at rest at 0: what it reads is the noise
        got.append(p.measured_mm)
        want.append(0.0 + rng.gauss(0.0, sd))
    assert got == want
    p.reset()                                                # a reset keeps the generator going
    p.step(0, False)
    assert p.measured_mm == rng.gauss(0.0, sd)


def test_mismatch_scales_gain_and_poles():
    m = load_machine()
    axes = list(m.axes)
    axes[0] = dataclasses.replace(axes[0], emulation=dataclasses.replace(
        axes[0].emulation, mismatch_gain=1.2, mismatch_pole_factor=1.05))
    m = dataclasses.replace(m, axes=tuple(axes), emulator=dataclasses.replace(m.emulator, friction=False))
    p = _plant(m)
    assert p.loop.b[0] == pytest.approx(1.2 * m.axes[0].velocity_num[1])
    nominal_poles = np.sort(np.abs(np.roots(m.axes[0].velocity_den)))
    assert_allclose(np.sort(np.abs(np.roots(p.loop.a))), nominal_poles * 1.05, rtol=1e-9)
