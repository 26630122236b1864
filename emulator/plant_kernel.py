"""The emulated feed axis's per-sample law, written once and compiled (``design.jit``), over lanes.

The model is the one ``emulator.plant`` describes (D/A, velocity loop V without its leading z^-1,
integration, Stribeck friction with the regularised sign or Karnopp stiction, analog offset, the
external disturbance, encoder noise and quantisation). Lane ``j``'s parameters are row j of ``par`` (P_*,
then the loop's b and a), its state row j of ``st`` (X_*, then the loop's state); the kernels index
the 2-D arrays (no row views: they cost). ``code_step`` is one sample of one lane (``AxisPlant.step``,
behind every emulated node, is a one-row lane); ``tick`` steps every lane in one call (the direct
simulation's axes, a batch). The encoder noise is drawn
by the caller (Python's ``random.Random.gauss``, the generator the emulator has always used: the
same noise sequence for the same seed) and passed in.
"""

from __future__ import annotations

import math

from design.filters import tdf2_step
from design.jit import kernel

# -- par: parameters per lane --------------------------------------------------------------------------
(P_DT, P_LSB_V, P_MIN_CODE, P_MAX_CODE, P_SCALE, P_CPM, P_OFFSET, P_FRICTION_ON, P_STICTION, P_FC, P_FS,
 P_FS_MINUS_FC, P_VS, P_VEPS, P_VISCOUS, P_DISTURBANCE_ON, P_STEP_AMP, P_STEP_T, P_SINE_AMP, P_SINE_W, P_NOISE_ON,
 P_LOOP_N, P_LOOP_FIR, P_QUANTIZE) = range(24)
N_PAR = 24                                    # the loop's b_0..b_n, a_0..a_n follow

# -- st: state per lane -------------------------------------------------------------------------------
X_VELOCITY, X_POSITION, X_MEASURED, X_TIME, X_COUNT, X_SATURATED, X_COMMAND, X_STUCK = range(8)
N_ST = 8                                      # the loop's z_0..z_{n-1} follow

INT32_SPAN, INT32_HALF = 4294967296.0, 2147483648.0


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
def velocity_step(par, st, j, w, enabled, noise):
    """Lane j one sample with velocity command w (mm/s) held from the previous cycle; ``enabled``: the
    servo amplifier is on (its input offset acts). ``noise``: this sample's encoder noise (mm; used
    when P_NOISE_ON)."""
    st[j, X_COMMAND] = w
    if enabled:
        w += par[j, P_OFFSET]
    if par[j, P_DISTURBANCE_ON] != 0.0:
        w += disturbance(par, j, st[j, X_TIME])
    if par[j, P_FRICTION_ON] != 0.0 and par[j, P_STICTION] != 0.0:
        v = _with_stiction(par, st, j, w)
    elif par[j, P_FRICTION_ON] != 0.0:
        v = st[j, X_VELOCITY]
        if v != 0.0:
            r = v / par[j, P_VS]
            w -= ((par[j, P_FC] + par[j, P_FS_MINUS_FC] * math.exp(-r * r)) * math.tanh(v / par[j, P_VEPS])
                  + par[j, P_VISCOUS] * v)
        v = _loop(par, st, j, w)
    else:
        v = _loop(par, st, j, w)
    st[j, X_VELOCITY] = v
    st[j, X_POSITION] += par[j, P_DT] * v
    st[j, X_TIME] += par[j, P_DT]
    measured = st[j, X_POSITION]
    if par[j, P_NOISE_ON] != 0.0:
        measured += noise
    st[j, X_MEASURED] = measured              # what an exact encoder reads
    count = float(round(measured * par[j, P_CPM]))
    if not -INT32_HALF <= count <= INT32_HALF - 1.0:
        count = (count + INT32_HALF) % INT32_SPAN - INT32_HALF   # the int32 counter wraps
    st[j, X_COUNT] = count


@kernel
def code_step(par, st, j, code, enabled, noise):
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
    velocity_step(par, st, j, w, enabled, noise)


@kernel
def reported(par, st, j):
    """What lane j's encoder reports (mm): its count (not wrapped to int32: the card unwraps it) over the
    counts per mm where P_QUANTIZE, else the exact position."""
    p = st[j, X_MEASURED]
    if par[j, P_QUANTIZE] != 0.0:
        p = round(p * par[j, P_CPM]) / par[j, P_CPM]
    return p


@kernel
def tick(par, st, codes, enabled, noise, out):
    """Every lane one sample: lane j with D/A code codes[j] while enabled[j] (non-zero), and encoder noise
    noise[j]; what its encoder reports (``reported``) into out[j]."""
    for j in range(par.shape[0]):
        code_step(par, st, j, codes[j], enabled[j] != 0.0, noise[j])
        out[j] = reported(par, st, j)
