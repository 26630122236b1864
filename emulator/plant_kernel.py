"""The emulated feed axis's per-sample law, written once and compiled (``design.jit``), over lanes.

The model is the one ``emulator.plant`` describes (D/A, velocity loop V without its leading z^-1,
integration, Stribeck friction with the regularised sign or Karnopp stiction, analog offset, the
external disturbance, encoder noise and quantisation). Lane ``j``'s parameters are row j of ``par`` (P_*,
then the loop's b and a), its state row j of ``st`` (X_*, then the loop's state); the kernels index
the 2-D arrays (no row views: they cost). ``code_step`` is one sample of one lane (``AxisPlant.step``,
behind every emulated node, is a one-row lane); ``tick`` steps every lane in one call (the direct
simulation's axes, a batch). The encoder noise comes from each lane's own generator, kept in its
state: CPython's ``random.Random`` (the Mersenne Twister and its ``gauss``), written as a kernel, so
the same seed gives the same noise sequence the emulator has always drawn, bit for bit
(``tests/emulator/test_plant.py`` checks it against ``random``).
"""

from __future__ import annotations

import math
import random

from design.filters import tdf2_step
from design.jit import kernel

# -- par: parameters per lane --------------------------------------------------------------------------
(P_DT, P_LSB_V, P_MIN_CODE, P_MAX_CODE, P_SCALE, P_CPM, P_OFFSET, P_FRICTION_ON, P_STICTION, P_FC, P_FS,
 P_FS_MINUS_FC, P_VS, P_VEPS, P_VISCOUS, P_DISTURBANCE_ON, P_STEP_AMP, P_STEP_T, P_SINE_AMP, P_SINE_W, P_NOISE_ON,
 P_LOOP_N, P_LOOP_FIR, P_QUANTIZE, P_NOISE_SD, P_RNG_AT) = range(26)
N_PAR = 26                                    # the loop's b_0..b_n, a_0..a_n follow

# -- st: state per lane -------------------------------------------------------------------------------
X_VELOCITY, X_POSITION, X_MEASURED, X_TIME, X_COUNT, X_SATURATED, X_COMMAND, X_STUCK = range(8)
N_ST = 8                                      # the loop's z_0..z_{n-1} follow, then (noise) the generator at P_RNG_AT

# -- the encoder noise's generator in st, from P_RNG_AT: CPython's random.Random, Mersenne Twister MT19937
MT_N, MT_M = 624, 397
R_INDEX, R_GAUSS_NEXT, R_HAS_GAUSS = MT_N, MT_N + 1, MT_N + 2   # after mt[0..623]: its index, gauss's spare
N_RNG = MT_N + 3
TWOPI = 2.0 * math.pi

INT32_SPAN, INT32_HALF = 4294967296.0, 2147483648.0


@kernel
def _mt_next(st, j, o):
    """The next 32-bit output of the Mersenne Twister whose state is st[j, o:o + N_RNG] (CPython's
    genrand_uint32: the words refilled every 624 outputs, then tempered). The words are held as floats
    (exact: below 2^32)."""
    i = int(st[j, o + R_INDEX])
    if i >= MT_N:
        for kk in range(MT_N):                            # mt[kk + M] and mt[0] are new ones past N - M
            y = (int(st[j, o + kk]) & 0x80000000) | (int(st[j, o + (kk + 1) % MT_N]) & 0x7FFFFFFF)
            v = int(st[j, o + (kk + MT_M) % MT_N]) ^ (y >> 1)
            if y & 1:
                v ^= 0x9908B0DF
            st[j, o + kk] = float(v)
        i = 0
    y = int(st[j, o + i])
    st[j, o + R_INDEX] = float(i + 1)
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return y


@kernel
def _random(st, j, o):
    """CPython's random.random(): 53 bits from two outputs, in [0, 1)."""
    a = _mt_next(st, j, o) >> 5
    b = _mt_next(st, j, o) >> 6
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0)


@kernel
def gauss(par, st, j):
    """Lane j's next encoder noise sample (mm): CPython's ``random.gauss(0.0, sd)`` on the lane's
    generator (Box-Muller, its second value kept for the next call), so the same numbers in the same
    order as ``random.Random(seed).gauss`` gives them."""
    o = int(par[j, P_RNG_AT])
    if st[j, o + R_HAS_GAUSS] != 0.0:
        st[j, o + R_HAS_GAUSS] = 0.0
        z = st[j, o + R_GAUSS_NEXT]
    else:
        x2pi = _random(st, j, o) * TWOPI
        g2rad = math.sqrt(-2.0 * math.log(1.0 - _random(st, j, o)))
        z = math.cos(x2pi) * g2rad
        st[j, o + R_GAUSS_NEXT] = math.sin(x2pi) * g2rad
        st[j, o + R_HAS_GAUSS] = 1.0
    return 0.0 + z * par[j, P_NOISE_SD]


def seed_state(seed: int) -> list[float]:
    """The generator's part of a lane's state for ``seed`` (``random.Random(seed)``'s, as floats)."""
    _, words, gauss_next = random.Random(seed).getstate()
    return [float(w) for w in words] + [0.0 if gauss_next is None else gauss_next, float(gauss_next is not None)]


@kernel
def _loop(par, st, j, x):
    return tdf2_step(par, j, N_PAR, int(par[j, P_LOOP_N]), par[j, P_LOOP_FIR] != 0.0, st, N_ST, x)


@kernel
def friction(par, j, v):
    """Lane j's Stribeck friction at velocity v as equivalent velocity command (mm/s; zero at rest): the
    regularised sign tanh(v / v_eps), or sign(v) with stiction; plus the viscous term."""
    if v == 0.0:
        return 0.0
    r = v / par[j, P_VS]
    level = par[j, P_FC] + par[j, P_FS_MINUS_FC] * math.exp(-r * r)
    if par[j, P_STICTION] != 0.0:
        return math.copysign(level, v) + par[j, P_VISCOUS] * v
    return level * math.tanh(v / par[j, P_VEPS]) + par[j, P_VISCOUS] * v


@kernel
def disturbance(par, j, t):
    """Lane j's external disturbance at time t (mm/s): a step at P_STEP_T plus a sine."""
    d = par[j, P_STEP_AMP] if t >= par[j, P_STEP_T] else 0.0
    if par[j, P_SINE_AMP] != 0.0:
        d += par[j, P_SINE_AMP] * math.sin(par[j, P_SINE_W] * t)
    return d


@kernel
def _with_stiction(par, st, j, w):
    """Karnopp: at rest while |w| <= Fs, break away against Fs, stick at a reversal below Fs."""
    fs = par[j, P_FS]
    if st[j, X_STUCK] != 0.0:
        if -fs <= w <= fs:
            return 0.0                                    # held by static friction
        st[j, X_STUCK] = 0.0                              # break away against Fs
        return _loop(par, st, j, w - math.copysign(fs, w))
    v_prev = st[j, X_VELOCITY]
    v = _loop(par, st, j, w - (friction(par, j, v_prev) if v_prev != 0.0 else math.copysign(fs, w)))
    if v * v_prev < 0.0 and -fs <= w <= fs:               # reversal below the static level: stick
        st[j, X_STUCK] = 1.0
        for i in range(int(par[j, P_LOOP_N])):
            st[j, N_ST + i] = 0.0
        return 0.0
    return v


@kernel
def velocity_step(par, st, j, w, enabled):
    """Lane j one sample with velocity command w (mm/s) held from the previous cycle; ``enabled``: the
    servo amplifier is on (its input offset acts). With P_NOISE_ON the encoder reads the position plus
    this sample's noise (``gauss``)."""
    st[j, X_COMMAND] = w
    if enabled:
        w += par[j, P_OFFSET]
    if par[j, P_DISTURBANCE_ON] != 0.0:
        w += disturbance(par, j, st[j, X_TIME])
    if par[j, P_FRICTION_ON] != 0.0 and par[j, P_STICTION] != 0.0:
        v = _with_stiction(par, st, j, w)
    elif par[j, P_FRICTION_ON] != 0.0:
        v = _loop(par, st, j, w - friction(par, j, st[j, X_VELOCITY]))
    else:
        v = _loop(par, st, j, w)
    st[j, X_VELOCITY] = v
    st[j, X_POSITION] += par[j, P_DT] * v
    st[j, X_TIME] += par[j, P_DT]
    measured = st[j, X_POSITION]
    if par[j, P_NOISE_ON] != 0.0:
        measured += gauss(par, st, j)
    st[j, X_MEASURED] = measured              # what an exact encoder reads
    count = float(round(measured * par[j, P_CPM]))
    if not -INT32_HALF <= count <= INT32_HALF - 1.0:
        count = (count + INT32_HALF) % INT32_SPAN - INT32_HALF   # the int32 counter wraps
    st[j, X_COUNT] = count


@kernel
def code_step(par, st, j, code, enabled):
    """Lane j one sample with D/A code ``code`` (saturated at the code limits, X_SATURATED) while
    enabled; a disabled amplifier gets no command."""
    w = 0.0
    if enabled:
        st[j, X_SATURATED] = 0.0
        if code > par[j, P_MAX_CODE]:
            code = par[j, P_MAX_CODE]
            st[j, X_SATURATED] = 1.0
        elif code < par[j, P_MIN_CODE]:
            code = par[j, P_MIN_CODE]
            st[j, X_SATURATED] = 1.0
        w = code * par[j, P_LSB_V] * par[j, P_SCALE]
    velocity_step(par, st, j, w, enabled)


@kernel
def reported(par, st, j):
    """What lane j's encoder reports (mm): its count (not wrapped to int32: the card unwraps it) over the
    counts per mm where P_QUANTIZE, else the exact position."""
    p = st[j, X_MEASURED]
    if par[j, P_QUANTIZE] != 0.0:
        p = round(p * par[j, P_CPM]) / par[j, P_CPM]
    return p


@kernel
def tick(par, st, codes, enabled, out):
    """Every lane one sample: lane j with D/A code codes[j] while enabled[j] (non-zero); what its encoder
    reports (``reported``) into out[j]."""
    for j in range(par.shape[0]):
        code_step(par, st, j, codes[j], enabled[j] != 0.0)
        out[j] = reported(par, st, j)
