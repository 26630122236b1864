"""The emulated feed axis: D/A, velocity loop, integration, friction, disturbance, encoder.

``AxisPlant.step(code, enabled)`` is the pure per-sample model: no CAN, no clock. It follows the
timing contract of ``design.timing``: called on SYNC k with the command u_{k-1} received during
cycle k-1, it produces the encoder position p_k. The velocity loop V(z^-1) of the machine file
already contains the leading z^-1, which the cycle itself realises (the command of cycle k-1 is
applied at SYNC k), so the difference equation is run on V's numerator without its leading zero:

    v_k = b_1 w_{k-1} + b_2 w_{k-2} + ... - a_1 v_{k-1} - ...,     p_k = p_{k-1} + T v_k

where w is the velocity command the servo pack sees: D/A code -> volts (saturated at the range)
-> mm/s, plus the analog command offset while the drive is enabled, minus friction, plus the external
disturbance (all as equivalent velocity command). With
every effect off, p equals ``loop_model(V)`` driven by the command sequence (the integration
invariant, tests/integration/test_invariant.py).

Friction is Stribeck friction, f(v) = (Fc + (Fs - Fc) exp(-(v/vs)^2)) s(v) + b v, evaluated with the
velocity of the previous sample. By default s(v) = tanh(v / v_eps), a sign regularised over
+-v_eps (pre-sliding), which keeps the friction loop stable (machine.py checks its slope against the
velocity loop). With ``stiction = true`` s(v) = sign(v) with Karnopp-style stiction instead: an
axis at rest stays at rest (velocity zero, velocity-loop state at rest) while |w| <= Fs, breaks away
against Fs when |w| exceeds it, and sticks again when its velocity would change sign while
|w| <= Fs.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from design import jit, poly
from design.filters import Filter
from emulator import plant_kernel as K
from emulator.rows import row_property
from machine.model import AxisSpec, EmulatorSettings


def _mismatched(num, den, gain: float, pole_factor: float) -> tuple[list[float], list[float]]:
    """The real plant: numerator x gain, poles scaled in radius by pole_factor (angles kept)."""
    num = [gain * v for v in num]
    if pole_factor != 1.0 and len(den) > 1:
        den = poly.from_zeros(np.roots(den) * pole_factor).tolist()
    return num, list(den)


def actual_velocity_loop(spec: AxisSpec, settings: EmulatorSettings) -> tuple[list[float], list[float]]:
    """The velocity loop the emulated axis really has (num with its leading 0, den): the file's
    nominal V with the axis's mismatch applied when ``settings.mismatch`` is on."""
    num, den = list(spec.velocity_num), list(spec.velocity_den)
    if settings.mismatch:
        num, den = _mismatched(num, den, spec.emulation.mismatch_gain, spec.emulation.mismatch_pole_factor)
    return num, den


SEED_STRIDE = 7919          # axis i draws its noise from seed + SEED_STRIDE * i (a prime: no overlap)


def axis_seed(seed: int, axis_index: int) -> int:
    """The noise seed of axis ``axis_index`` for the machine's emulator ``seed``: nodes and the direct
    simulation draw the same noise for the same axis."""
    return seed + SEED_STRIDE * axis_index


class AxisPlant:
    """One emulated axis (the module docstring): its parameters and state as a lane of the compiled
    plant kernel (``emulator.plant_kernel``), read through the attributes below."""
    __slots__ = ("dt", "lsb_v", "min_code", "max_code", "scale", "cpm", "quantize", "loop", "par", "st", "_par2", "_st2",
                 "fc", "fs", "fs_minus_fc", "vs", "veps", "viscous", "stiction", "step_amp", "step_t", "sine_amp",
                 "sine_w", "offset_mm_s", "noise_sd", "friction_on", "disturbance_on")

    def __init__(self, spec: AxisSpec, settings: EmulatorSettings, period_s: float, seed: int):
        em = spec.emulation
        self.dt = period_s
        self.lsb_v = spec.dac.lsb_v
        self.min_code = spec.dac.min_code
        self.max_code = spec.dac.max_code
        self.scale = spec.velocity_scale_mm_s_per_v
        self.cpm = spec.counts_per_mm
        self.quantize = settings.encoder_quantization
        num, den = actual_velocity_loop(spec, settings)
        # V's leading z^-1 is the cycle delay (see the module docstring): run its numerator without it
        self.loop = Filter(num[1:], den)
        self.friction_on = settings.friction and (em.coulomb_friction_mm_s > 0 or em.static_friction_mm_s > 0
                                                  or em.viscous_friction > 0)
        self.fc = em.coulomb_friction_mm_s
        self.fs = max(em.static_friction_mm_s, em.coulomb_friction_mm_s)
        self.fs_minus_fc = self.fs - em.coulomb_friction_mm_s
        self.vs = em.stribeck_velocity_mm_s
        self.veps = em.friction_smoothing_mm_s
        self.viscous = em.viscous_friction
        self.stiction = em.stiction
        self.disturbance_on = settings.disturbance and (em.disturbance_step_mm_s != 0 or em.disturbance_sine_mm_s != 0)
        # analog offset of the velocity command (D/A and servo-input offset): acts while the drive is enabled
        self.offset_mm_s = em.velocity_command_offset_v * spec.velocity_scale_mm_s_per_v if settings.disturbance else 0.0
        self.step_amp = em.disturbance_step_mm_s
        self.step_t = em.disturbance_step_time_s
        self.sine_amp = em.disturbance_sine_mm_s
        self.sine_w = 2.0 * math.pi * em.disturbance_sine_hz
        self.noise_sd = em.encoder_noise_mm if settings.noise else 0.0
        self.par = self._parameters()
        self.st = np.zeros(K.N_ST + self.loop.n + (K.N_RNG if self.noise_sd else 0))
        if self.noise_sd:                         # the generator continues across resets, as it always has
            self.st[K.N_ST + self.loop.n:] = K.seed_state(seed)
        self._par2, self._st2 = self.par[None, :], self.st[None, :]    # the kernels' one-row lane (views)
        self.reset()
        # the kernels' first calls compile them or load them from numba's cache (a quarter of a second):
        # here, on scratch state, not on the node's first SYNC, where it would trip the watchdog
        jit.first_call("emulator plant", lambda: (K.code_step(self._par2, self._st2.copy(), 0, 0.0, False),
                                                  K.velocity_step(self._par2, self._st2.copy(), 0, 0.0, False)))

    def _parameters(self) -> np.ndarray:
        """This axis's row of the plant kernel's parameters."""
        loop = self.loop
        par = np.zeros(K.N_PAR + 2 * (loop.n + 1))
        par[:K.N_PAR] = (self.dt, self.lsb_v, self.min_code, self.max_code, self.scale, self.cpm, self.offset_mm_s,
                         self.friction_on, self.stiction, self.fc, self.fs, self.fs_minus_fc, self.vs, self.veps,
                         self.viscous, self.disturbance_on, self.step_amp, self.step_t, self.sine_amp, self.sine_w,
                         bool(self.noise_sd), loop.n, not any(loop.a[1:]), self.quantize, self.noise_sd,
                         K.N_ST + loop.n)
        par[K.N_PAR:K.N_PAR + loop.n + 1] = loop.b
        par[K.N_PAR + loop.n + 1:] = loop.a
        return par

    def reset(self) -> None:
        """Power-on state: at rest at the origin."""
        self.st[:K.N_ST + self.loop.n] = 0.0              # not the noise generator's state
        self.st[K.X_STUCK] = self.friction_on and self.stiction    # at rest against static friction

    def adopt(self, par: np.ndarray, st: np.ndarray, j: int) -> None:
        """Make row ``j`` of ``par`` and ``st`` (lanes of ``plant_lanes``, at least this plant's width)
        this plant's parameters and state, with their present values: the plant and the lanes are then
        one, whichever steps it."""
        par[j, :self.par.size], st[j, :self.st.size] = self.par, self.st
        self.par, self.st = par[j], st[j]
        self._par2, self._st2 = par[j:j + 1], st[j:j + 1]

    def _get(index: int, doc: str, cast=float):
        return row_property("st", index, doc, cast, settable=False)

    def _settable(index: int, doc: str):
        return row_property("st", index, doc)

    position_mm = _settable(K.X_POSITION, "the axis's true position (mm)")
    measured_mm = _settable(K.X_MEASURED, "what an exact encoder reads (mm; sent as TPDO2 when unquantized)")
    velocity_mm_s = _get(K.X_VELOCITY, "velocity of the last sample (mm/s)")
    time_s = _get(K.X_TIME, "time since power-on (s)")
    count = _get(K.X_COUNT, "the encoder count (int32, wrapped)", int)
    saturated = _get(K.X_SATURATED, "the last enabled D/A code was beyond the code limits", bool)
    command_mm_s = _get(K.X_COMMAND, "the velocity command of the last sample (mm/s)")
    stuck = _get(K.X_STUCK, "at rest against static friction (stiction)", bool)
    del _get, _settable

    def friction_mm_s(self, v: float) -> float:
        """Stribeck friction as equivalent velocity command in mm/s (zero at v = 0)."""
        return K.friction(self._par2, 0, float(v))

    def step_velocity_command(self, w_mm_s: float, enabled: bool = True) -> None:
        """Advance one sample with velocity command w (mm/s) held from the previous cycle.

        ``enabled``: the servo amplifier is on (its input offset acts); off, w must be 0."""
        K.velocity_step(self._par2, self._st2, 0, float(w_mm_s), bool(enabled))

    def step(self, code: int, enabled: bool) -> None:
        """One sampling period driven by D/A ``code`` when ``enabled`` (else the amplifier is off)."""
        K.code_step(self._par2, self._st2, 0, float(code), bool(enabled))


def plant_lanes(plants: Sequence[AxisPlant]) -> tuple[np.ndarray, np.ndarray]:
    """(par, st): every plant a row (lane) of the plant kernel's arrays, padded to the longest loop, each
    plant adopting its row (``AxisPlant.adopt``), so that ``plant_kernel.tick`` steps them all at once."""
    par = np.zeros((len(plants), max(p.par.size for p in plants)))
    st = np.zeros((len(plants), max(p.st.size for p in plants)))
    for j, p in enumerate(plants):
        p.adopt(par, st, j)
    return par, st
