"""The identification experiment of one axis: legs of constant mean velocity with a PRBS on top.

The axis moves in legs that alternate direction between the two ends of a window of ``excursion_mm``
centred on where it starts (the first and the last leg are half legs, from and back to the start),
so it never leaves ``start +- travel/2``. Each leg ramps (raised cosine) to a mean speed, cruises with
a pseudo-random binary sequence of +-``amplitude_mm_s`` added to the velocity, and ramps down. The
legs cycle through two mean speeds per direction (+lo, -lo, +hi, -hi, ...): the mean speed keeps
the axis on one branch of its friction curve while it is excited (friction is then a constant per
direction, estimated with the model), and two speeds per direction separate the loop's DC gain from
those constants. Only the cruise parts are used for estimation; the last full leg is held out for
validation.

Choices from the machine's limits (each can be overridden): mean speeds 15 % and 30 % of the axis's
velocity limit (lower where the travel would give a leg shorter than ``MIN_CRUISE_S`` of cruise);
ramps at half the acceleration limit; the PRBS bit period from the upper band edge (``band_hz``,
default a fifth of the sampling rate: bit = 0.44 / (f_hi T) ticks, the -3 dB point of the PRBS
spectrum); its amplitude such that the nominal loop's response to a PRBS edge stays within the other
half of the acceleration limit (the file's nominal model is a guess; any rough one will do), and below
40 % of the low speed, so the velocity never comes near zero.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

from machine.errors import MotionCardError

TRAVEL_MARGIN = 0.8           # legs use this share of the travel window
MIN_CRUISE_S = 1.0            # shortest cruise part of a leg
SPEED_SHARES = (0.15, 0.30)   # mean speeds, as shares of the velocity limit
MIN_FULL_LEGS = 3             # two to estimate from (with the half legs) and one held out
LFSR_BITS = 15                # PRBS: maximum-length sequence of 2^15 - 1 bits
LFSR_TAPS = (15, 14)          # x^15 + x^14 + 1, primitive


def prbs(n_bits: int, seed: int = 1) -> np.ndarray:
    """``n_bits`` values +-1 of the maximum-length LFSR sequence x^15 + x^14 + 1 from state ``seed``
    (1 .. 2^15 - 1); the sequence repeats after 32767 bits."""
    state = seed & ((1 << LFSR_BITS) - 1)
    if state == 0:
        raise MotionCardError(f"PRBS seed {seed}: must be in [1, {(1 << LFSR_BITS) - 1}] (modulo 2^15)")
    out = np.empty(n_bits)
    a, b = LFSR_TAPS[0] - 1, LFSR_TAPS[1] - 1
    for i in range(n_bits):
        bit = ((state >> a) ^ (state >> b)) & 1
        state = ((state << 1) | bit) & ((1 << LFSR_BITS) - 1)
        out[i] = 1.0 if bit else -1.0
    return out


@dataclass(frozen=True)
class ExcitationPlan:
    """What one axis does during identification (see the module docstring). Units in the names."""
    period_s: float
    seconds: float                      # length of the axis's part, ramps included
    speeds_mm_s: tuple[float, float]    # mean speeds (low, high)
    amplitude_mm_s: float               # PRBS amplitude about the mean velocity
    bit_ticks: int                      # PRBS bit period in ticks
    excursion_mm: float                 # window the legs move in: start +- excursion/2
    ramp_accel_mm_s2: float             # peak acceleration of the mean-velocity ramps
    seed: int = 1                       # PRBS start state

    def to_params(self) -> dict:
        """The plan as the log's trajectory parameters record it."""
        d = asdict(self)
        d["speeds_mm_s"] = list(self.speeds_mm_s)
        return d

    @classmethod
    def from_params(cls, d: dict) -> "ExcitationPlan":
        """The plan a log recorded (``to_params``'s dictionary ``d``); a malformed one is refused."""
        try:
            return cls(**{**d, "speeds_mm_s": tuple(d["speeds_mm_s"])})
        except (KeyError, TypeError) as exc:
            raise MotionCardError(f"identify plan {d!r}: {exc}") from None


def plan_excitation(period_s: float, max_velocity_mm_s: float, max_accel_mm_s2: float, travel_mm: float,
                    nominal_num, nominal_den, seconds: float = 20.0, band_hz: float | None = None,
                    amplitude_mm_s: float | None = None, speeds_mm_s: tuple[float, float] | None = None,
                    seed: int = 1) -> ExcitationPlan:
    """The plan for one axis from its limits and the file's nominal velocity loop (module docstring)."""
    nyquist = 0.5 / period_s
    if not 1.0 <= seconds <= 3600.0:
        raise MotionCardError(f"identify seconds {seconds:g}: must be in [1, 3600] s per axis")
    f_hi = 0.2 / period_s if band_hz is None else band_hz
    if not 0.0 < f_hi <= nyquist:
        raise MotionCardError(f"identify band {f_hi:g} Hz: must be in (0, {nyquist:g}] Hz (Nyquist)")
    bit_ticks = max(1, int(round(0.44 / (f_hi * period_s))))
    excursion = TRAVEL_MARGIN * travel_mm
    ramp_accel = 0.5 * max_accel_mm_s2
    if speeds_mm_s is None:
        lo, hi = (s * max_velocity_mm_s for s in SPEED_SHARES)
        fastest = excursion / (2 * MIN_CRUISE_S)          # half legs must cruise MIN_CRUISE_S too
        hi = min(hi, fastest)
        lo = min(lo, 0.5 * hi)
        speeds_mm_s = (lo, hi)
    lo, hi = speeds_mm_s
    if not 0.0 < lo <= hi <= max_velocity_mm_s:
        raise MotionCardError(f"identify speeds {lo:g}, {hi:g} mm/s: must satisfy 0 < low <= high <= "
                              f"{max_velocity_mm_s:g} mm/s (the velocity limit)")
    if amplitude_mm_s is None:
        step = signal.lfilter(nominal_num, nominal_den, np.ones(200))
        slope = float(np.max(np.abs(np.diff(step)))) / period_s        # (mm/s^2) per (mm/s) of step
        amplitude_mm_s = min(0.4 * lo, 0.5 * max_accel_mm_s2 / max(slope, 1e-12) / 2.0)   # edges are 2 a
    if not 0.0 < amplitude_mm_s < lo:
        raise MotionCardError(f"identify amplitude {amplitude_mm_s:g} mm/s: must be in (0, {lo:g}) mm/s "
                              "(below the low mean speed, so the axis never reverses while excited)")
    if hi + amplitude_mm_s > max_velocity_mm_s:
        raise MotionCardError(f"identify: high speed {hi:g} + amplitude {amplitude_mm_s:g} mm/s exceeds the "
                              f"velocity limit {max_velocity_mm_s:g} mm/s")
    plan = ExcitationPlan(period_s=period_s, seconds=seconds, speeds_mm_s=(lo, hi), amplitude_mm_s=amplitude_mm_s,
                          bit_ticks=bit_ticks, excursion_mm=excursion, ramp_accel_mm_s2=ramp_accel, seed=seed)
    legs, _ = legs_and_velocity(plan)
    if len(legs) - 2 < MIN_FULL_LEGS:
        need = seconds
        while len(legs) - 2 < MIN_FULL_LEGS:
            need += 1.0
            legs, _ = legs_and_velocity(ExcitationPlan(**{**plan.to_params(), "seconds": need,
                                                         "speeds_mm_s": plan.speeds_mm_s}))
        raise MotionCardError(f"identify seconds {seconds:g}: gives {len(legs_and_velocity(plan)[0]) - 2} full legs of "
                              f"{excursion:g} mm, identification needs {MIN_FULL_LEGS}: at least {need:g} s per axis")
    return plan


@dataclass(frozen=True)
class Leg:
    """One leg of an identification move: ramp up, a cruise at ``speed_mm_s`` with the PRBS on it, ramp
    down; in ticks.
    """
    start: int            # first tick of the leg (the ramp up)
    cruise: tuple[int, int]   # [first, end) ticks of the cruise part, where the PRBS acts
    end: int              # one past its last tick
    direction: int        # +1 / -1
    speed_mm_s: float


def _leg_velocity(length_mm: float, speed: float, accel: float, dt: float) -> tuple[np.ndarray, int, int]:
    """Mean velocity of one leg (>= 0): raised-cosine ramp, cruise, ramp; and its cruise [first, end)."""
    t_a = math.pi * speed / (2 * accel)
    n_a = max(1, int(math.ceil(t_a / dt)))
    ramp = speed * (1 - np.cos(np.pi * np.arange(n_a) / n_a)) / 2
    ramp_mm = float(ramp.sum() * dt)
    n_c = max(0, int(round((length_mm - 2 * ramp_mm) / (speed * dt))))
    v = np.concatenate([ramp, np.full(n_c, speed), ramp[::-1]])
    return v, n_a, n_a + n_c


def legs_and_velocity(plan: ExcitationPlan) -> tuple[list[Leg], np.ndarray]:
    """The legs and the commanded velocity (mm/s) at every tick of the axis's part: mean plus PRBS in
    the cruise parts. Its integral returns to the start at the end (within the PRBS's own sum)."""
    dt, E = plan.period_s, plan.excursion_mm
    total = int(round(plan.seconds / dt))
    pattern = [plan.speeds_mm_s[0], plan.speeds_mm_s[0], plan.speeds_mm_s[1], plan.speeds_mm_s[1]]
    parts: list[np.ndarray] = []
    legs: list[Leg] = []
    k = 0
    direction = 1
    i = 0
    while True:
        speed = pattern[i % 4]
        half = i == 0
        v, c0, c1 = _leg_velocity(E / 2 if half else E, speed, plan.ramp_accel_mm_s2, dt)
        back, _, _ = _leg_velocity(E / 2, plan.speeds_mm_s[0], plan.ramp_accel_mm_s2, dt)
        if k + len(v) + len(back) > total and legs:
            break
        legs.append(Leg(start=k, cruise=(k + c0, k + c1), end=k + len(v), direction=direction, speed_mm_s=speed))
        parts.append(direction * v)
        k += len(v)
        direction = -direction
        i += 1
    # back to the start: half a leg the other way, at the low speed
    back, c0, c1 = _leg_velocity(E / 2, plan.speeds_mm_s[0], plan.ramp_accel_mm_s2, dt)
    legs.append(Leg(start=k, cruise=(k + c0, k + c1), end=k + len(back), direction=direction,
                    speed_mm_s=plan.speeds_mm_s[0]))
    parts.append(direction * back)
    velocity = np.concatenate(parts)
    n_excited = sum(leg.cruise[1] - leg.cruise[0] for leg in legs)
    bits = prbs(-(-n_excited // plan.bit_ticks) + 1, plan.seed)
    chips = np.repeat(bits, plan.bit_ticks)
    used = 0
    for leg in legs:
        c0, c1 = leg.cruise
        velocity[c0:c1] += plan.amplitude_mm_s * chips[used:used + c1 - c0]
        used += c1 - c0
    return legs, velocity
