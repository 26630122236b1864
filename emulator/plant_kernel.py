"""The emulated feed axis's per-sample law, written once and compiled (``design.jit``), over lanes.

The model is the one ``emulator.plant`` describes (D/A, velocity loop V without its leading z^-1,
integration, Stribeck friction with the regularised sign or Karnopp stiction, analog offset, the
external disturbance, encoder noise and quantisation). Its parameters are a row of ``par`` (P_*,
then the loop's b and a), its state a row of ``st`` (X_*, then the loop's state). ``code_step`` is
one sample of one axis (``AxisPlant.step``, behind every emulated node and the direct simulation);
``tick`` steps every lane of a batch in one call (``motioncard.batch``). The encoder noise is drawn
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
def _loop(par, st, x):
    return tdf2_step(par, N_PAR, int(par[P_LOOP_N]), par[P_LOOP_FIR] != 0.0, st, N_ST, x)


@kernel
def friction(par, v):
    """Stribeck friction at velocity v as equivalent velocity command (mm/s; zero at rest): the
    regularised sign tanh(v / v_eps), or sign(v) with stiction; plus the viscous term."""
    if v == 0.0:
        return 0.0
    r = v / par[P_VS]
    level = par[P_FC] + par[P_FS_MINUS_FC] * math.exp(-r * r)
    if par[P_STICTION] != 0.0:
        return math.copysign(level, v) + par[P_VISCOUS] * v
    return level * math.tanh(v / par[P_VEPS]) + par[P_VISCOUS] * v


@kernel
def disturbance(par, t):
    """The external disturbance at time t (mm/s): a step at P_STEP_T plus a sine."""
    d = par[P_STEP_AMP] if t >= par[P_STEP_T] else 0.0
    if par[P_SINE_AMP] != 0.0:
        d += par[P_SINE_AMP] * math.sin(par[P_SINE_W] * t)
    return d


@kernel
def _with_stiction(par, st, w):
    """Karnopp: at rest while |w| <= Fs, break away against Fs, stick at a reversal below Fs."""
    fs = par[P_FS]
    if st[X_STUCK] != 0.0:
        if -fs <= w <= fs:
            return 0.0                                    # held by static friction
        st[X_STUCK] = 0.0                                 # break away against Fs
        return _loop(par, st, w - math.copysign(fs, w))
    v_prev = st[X_VELOCITY]
    v = _loop(par, st, w - (friction(par, v_prev) if v_prev != 0.0 else math.copysign(fs, w)))
    if v * v_prev < 0.0 and -fs <= w <= fs:               # reversal below the static level: stick
        st[X_STUCK] = 1.0
        for i in range(int(par[P_LOOP_N])):
            st[N_ST + i] = 0.0
        return 0.0
    return v


@kernel
def velocity_step(par, st, w, enabled, noise):
    """One sample with velocity command w (mm/s) held from the previous cycle; ``enabled``: the servo
    amplifier is on (its input offset acts). ``noise``: this sample's encoder noise (mm; used when
    P_NOISE_ON)."""
    st[X_COMMAND] = w
    if enabled:
        w += par[P_OFFSET]
    if par[P_DISTURBANCE_ON] != 0.0:
        w += disturbance(par, st[X_TIME])
    if par[P_FRICTION_ON] != 0.0 and par[P_STICTION] != 0.0:
        v = _with_stiction(par, st, w)
    elif par[P_FRICTION_ON] != 0.0:
        v = st[X_VELOCITY]
        if v != 0.0:
            r = v / par[P_VS]
            w -= ((par[P_FC] + par[P_FS_MINUS_FC] * math.exp(-r * r)) * math.tanh(v / par[P_VEPS])
                  + par[P_VISCOUS] * v)
        v = _loop(par, st, w)
    else:
        v = _loop(par, st, w)
    st[X_VELOCITY] = v
    st[X_POSITION] += par[P_DT] * v
    st[X_TIME] += par[P_DT]
    measured = st[X_POSITION]
    if par[P_NOISE_ON] != 0.0:
        measured += noise
    st[X_MEASURED] = measured                 # what an exact encoder reads
    count = float(round(measured * par[P_CPM]))
    if not -INT32_HALF <= count <= INT32_HALF - 1.0:
        count = (count + INT32_HALF) % INT32_SPAN - INT32_HALF   # the int32 counter wraps
    st[X_COUNT] = count


@kernel
def code_step(par, st, code, enabled, noise):
    """One sample with D/A code ``code`` (saturated at the code limits, X_SATURATED) while enabled; a
    disabled amplifier gets no command."""
    w = 0.0
    if enabled:
        st[X_SATURATED] = 0.0
        if code > par[P_MAX_CODE]:
            code = par[P_MAX_CODE]
            st[X_SATURATED] = 1.0
        elif code < par[P_MIN_CODE]:
            code = par[P_MIN_CODE]
            st[X_SATURATED] = 1.0
        w = code * par[P_LSB_V] * par[P_SCALE]
    velocity_step(par, st, w, enabled, noise)


@kernel
def tick(par, st, codes, enabled, noise, out):
    """Every lane one sample (a batch): lane j with D/A code codes[j] and noise noise[j]; the position
    its encoder reports into out[j] (mm): its count (not wrapped to int32: the card unwraps it) over the
    counts per mm where P_QUANTIZE, else the exact position."""
    for j in range(par.shape[0]):
        code_step(par[j], st[j], codes[j], enabled, noise[j])
        p = st[j, X_MEASURED]
        if par[j, P_QUANTIZE] != 0.0:
            p = round(p * par[j, P_CPM]) / par[j, P_CPM]
        out[j] = p
