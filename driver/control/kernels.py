"""The controller's per-tick laws, written once, compiled (``design.jit``), over packed lanes.

A lane is one axis of one controller. Every lane's parameters, state and signals are rows of four
arrays, laid out by ``driver.control.packing``:

* ``lay`` (lanes, L_*) int64: flags, filter orders and where each filter's coefficients and state are;
* ``coef`` (lanes, ...) float64: gains, scales, the D/A, the filters' coefficients (b then a);
* ``state`` (lanes, ...) float64: the loop's memory (last position, gap, PID, CCC sum, filter states);
* ``sig`` (lanes, G_*) float64: the tick's inputs (reference, reference ahead, measured position,
  fresh) and every signal the logger records (shaped reference, error, velocity, ... D/A code).

``table`` (ticks, 5 + columns) holds what is computed for the whole trajectory before a run: the
CCC's path frame (tangent, normal, curvature) and the friction feedforward columns lanes point at.

``tick(lay, coef, state, sig, table, k, n_axes)`` runs one tick of every lane, controller by
controller (``n_axes`` lanes each): ``update`` per lane, then the CCC of its first two axes and the
friction feedforward (``extend``), then the D/A and ``commit``. The real-time scheduler, lockstep and
``replay --check`` call this one function, the batch simulator calls it over the lanes of many
members (``motioncard.simulation.batch``);
``AxisController`` calls the per-lane parts for a single axis. The laws, with the paper's
equations:

* feedforward F_i of eq. (4): its numerator on r_{k+preview}, through the causal denominator;
* the position controller: LinuxCNC ``pid`` (``driver.control.pid``), case A's K_p alone the short path;
* the DOB of Fig. 3 / eqs. (17)-(20): d_hat = Q (D_n v - N_n eps), with N_n starting with z^-1;
* a tick without fresh feedback: the position from the velocity-loop model V(z) (eq. 14) driven by
  the applied commands, or (logs of before) the last velocity held (``controller.FeedbackGap``);
* CCC and friction feedforward beyond the paper (``driver.control.contouring``);
* the D/A: ``driver.card.dac.dac_code``.

Each step does the same floating-point operations in the same order as the Python classes it
replaced (``design.filters.Filter``'s step, the classes ``Pid``, ``Feedforward``, ``DisturbanceObserver``,
``CrossCoupling`` and the D/A rounding of ``DacConverter``), so a log recorded before passes
``replay --check`` bit for bit (``tests/driver/control/test_kernels.py`` holds those classes as its oracle).
"""

from __future__ import annotations

import numpy as np

from design.filters import tdf2_step
from design.jit import compile_law, kernel, kernel_uncached
from driver.card.dac import dac_code
from driver.control.contouring import contour_estimate

# -- lay: int64 per lane ------------------------------------------------------------------------------
L_P_ONLY, L_HOLD_VELOCITY, L_HAS_FF, L_HAS_DOB, L_FRICTION_COL, L_COUPLED, L_EXTENDED = range(7)
FF, MODEL, Q, DN, NN = range(5)                        # the filters of a lane
N_FILTERS = 5
L_N = 7                                                # + filter: its order
L_FIR = L_N + N_FILTERS                                # + filter: 1 if it has no feedback terms
L_B = L_FIR + N_FILTERS                                # + filter: offset of b_0 in coef (a_0 follows b_n)
L_Z = L_B + N_FILTERS                                  # + filter: offset of z_0 in state
L_LAW = L_Z + N_FILTERS                                # a plug-in's in-loop law (1) or none (0) ...
L_LAW_P, L_LAW_NP, L_LAW_S, L_LAW_NS = L_LAW + 1, L_LAW + 2, L_LAW + 3, L_LAW + 4   # ... its params and state
N_LAY = L_LAW + 5

# -- coef: float64 per lane ---------------------------------------------------------------------------
(C_DT, C_PGAIN, C_IGAIN, C_DGAIN, C_BIAS, C_FF0, C_FF1, C_FF2, C_DEADBAND, C_MAXERROR, C_MAXOUTPUT,
 C_SCALE, C_APPLIED_PER_CODE, C_RANGE_V, C_LSB_V, C_MIN_CODE, C_MAX_CODE, C_CCC_GAIN, C_CCC_INTEGRAL) = range(19)
N_COEF = 19                                            # the filters' coefficients follow

# -- state: float64 per lane --------------------------------------------------------------------------
(S_P_PREV, S_GAP, S_V_FRESH, S_MODEL_AT_FRESH, S_P_PRED, S_ERROR_I, S_PREV_ERROR, S_PREV_CMD, S_PREV_CMD_D,
 S_SATURATED, S_CCC_SUM, S_CLAMPED) = range(12)
N_STATE = 12                                           # the filters' states follow

# -- sig: inputs, then the recorded signals -----------------------------------------------------------
(G_REFERENCE, G_AHEAD, G_MEASURED, G_FRESH,
 G_SHAPED, G_POSITION, G_ERROR, G_VELOCITY, G_OUTPUT, G_DISTURBANCE, G_APPLIED, G_VOLTS, G_FRICTION,
 G_COUPLING, G_MODEL_VELOCITY, G_CODE, G_CCC_EPS, G_CCC_U) = range(18)
N_SIG = 18

# -- table: per tick ----------------------------------------------------------------------------------
T_TX, T_TY, T_NX, T_NY, T_KAPPA = range(5)
N_FRAME = 5                                            # friction feedforward columns follow


@kernel
def filter_step(lay, coef, state, j, f, x):
    """y = F(x) for filter ``f`` of lane ``j`` (``design.filters.tdf2_step``)."""
    return tdf2_step(coef, j, lay[j, L_B + f], lay[j, L_N + f], lay[j, L_FIR + f] != 0, state, lay[j, L_Z + f], x)


@kernel
def filter_next(lay, state, j, f):
    """What filter ``f`` of lane ``j`` adds to its next output before its input (z_0; 0 for order 0):
    the next output of a filter whose b_0 is 0."""
    if lay[j, L_N + f] == 0:
        return 0.0
    return state[j, lay[j, L_Z + f]]


@kernel
def pid_update(coef, state, j, command, feedback):
    """(error, output) of the position controller of lane ``j`` (``driver.control.pid``, LinuxCNC's
    ``pid`` semantics): error limit, deadband, integrator held while saturated, derivative, FF0-FF2,
    output limit."""
    dt = coef[j, C_DT]
    e = command - feedback
    m = coef[j, C_MAXERROR]
    if m > 0.0:
        e = m if e > m else (-m if e < -m else e)
    db = coef[j, C_DEADBAND]
    if db > 0.0:
        e = e - db if e > db else (e + db if e < -db else 0.0)
    if state[j, S_SATURATED] == 0.0:
        state[j, S_ERROR_I] += e * dt
    error_d = (e - state[j, S_PREV_ERROR]) / dt
    state[j, S_PREV_ERROR] = e
    cmd_d = (command - state[j, S_PREV_CMD]) / dt
    cmd_dd = (cmd_d - state[j, S_PREV_CMD_D]) / dt
    state[j, S_PREV_CMD] = command
    state[j, S_PREV_CMD_D] = cmd_d
    out = (coef[j, C_BIAS] + coef[j, C_PGAIN] * e + coef[j, C_IGAIN] * state[j, S_ERROR_I]
           + coef[j, C_DGAIN] * error_d + coef[j, C_FF0] * command + coef[j, C_FF1] * cmd_d
           + coef[j, C_FF2] * cmd_dd)
    m = coef[j, C_MAXOUTPUT]
    state[j, S_SATURATED] = 0.0
    if m > 0.0:
        if out > m:
            out = m
            state[j, S_SATURATED] = 1.0
        elif out < -m:
            out = -m
            state[j, S_SATURATED] = 1.0
    return e, out


@kernel
def update(lay, coef, state, sig, j):
    """Lane ``j`` from its inputs (G_REFERENCE, G_AHEAD, G_MEASURED, G_FRESH): the shaped reference, the
    position (measured, or predicted in a gap), velocity, PID, DOB; G_VOLTS before ``extend``."""
    r = sig[j, G_REFERENCE]
    dt = coef[j, C_DT]
    shaped = filter_step(lay, coef, state, j, FF, sig[j, G_AHEAD]) if lay[j, L_HAS_FF] else r
    sig[j, G_SHAPED] = shaped
    vm = filter_next(lay, state, j, MODEL)             # V(z) on the commands up to the last tick (b_0 = 0)
    sig[j, G_MODEL_VELOCITY] = vm
    p = sig[j, G_MEASURED]
    if sig[j, G_FRESH] != 0.0:
        v = (p - state[j, S_P_PREV]) / (dt * (state[j, S_GAP] + 1.0))
        state[j, S_P_PREV] = p
        state[j, S_P_PRED] = p
        state[j, S_GAP] = 0.0
        state[j, S_V_FRESH] = v
        state[j, S_MODEL_AT_FRESH] = vm
    elif lay[j, L_HOLD_VELOCITY] == 0:                 # no measurement: the model's change since the last one
        state[j, S_GAP] += 1.0
        v = state[j, S_V_FRESH] + (vm - state[j, S_MODEL_AT_FRESH])
        p = state[j, S_P_PRED] + v * dt
        state[j, S_P_PRED] = p
    else:                                              # no measurement: hold the last velocity (logs of before)
        state[j, S_GAP] += 1.0
        v = sig[j, G_VELOCITY]
        p = state[j, S_P_PREV] + v * dt * state[j, S_GAP]
    sig[j, G_POSITION] = p
    sig[j, G_VELOCITY] = v
    if lay[j, L_P_ONLY]:
        e = shaped - p
        u = coef[j, C_PGAIN] * e
    else:
        e, u = pid_update(coef, state, j, shaped, p)
    sig[j, G_ERROR] = e
    sig[j, G_OUTPUT] = u
    if lay[j, L_HAS_DOB]:
        nn_eps = filter_next(lay, state, j, NN)        # N_n eps_k, eps_k not yet known (b_0 = 0)
        d = filter_step(lay, coef, state, j, Q, filter_step(lay, coef, state, j, DN, v) - nn_eps)
        sig[j, G_DISTURBANCE] = d
        u = u - d
    sig[j, G_VOLTS] = u / coef[j, C_SCALE]


@kernel
def extend(lay, coef, state, sig, table, k, j0, n_axes):
    """The cases beyond the paper for the controller of lanes j0 .. j0 + n_axes - 1, after ``update``: the
    CCC's correction from its first two axes (Koren; ``contouring``), then each lane's friction
    feedforward of tick k; both added to G_OUTPUT (the CCC) and G_VOLTS."""
    du_x = du_y = 0.0
    if lay[j0, L_COUPLED]:
        x, y = j0, j0 + 1
        dx = sig[x, G_POSITION] - sig[x, G_REFERENCE]
        dy = sig[y, G_POSITION] - sig[y, G_REFERENCE]
        eps, cx, cy = contour_estimate(dx, dy, table[k, T_TX], table[k, T_TY], table[k, T_NX], table[k, T_NY],
                                       table[k, T_KAPPA])
        state[j0, S_CCC_SUM] += eps * coef[j0, C_DT]
        u = coef[j0, C_CCC_GAIN] * (eps + coef[j0, C_CCC_INTEGRAL] * state[j0, S_CCC_SUM])
        sig[j0, G_CCC_EPS] = eps
        sig[j0, G_CCC_U] = u
        du_x, du_y = -cx * u, -cy * u
    for i in range(n_axes):
        j = j0 + i
        col = lay[j, L_FRICTION_COL]
        f = table[k, col] if col >= 0 else 0.0
        du = du_x if i == 0 else (du_y if i == 1 else 0.0)
        sig[j, G_FRICTION] = f
        sig[j, G_COUPLING] = du
        sig[j, G_OUTPUT] += du
        sig[j, G_VOLTS] = sig[j, G_VOLTS] + (du + f) / coef[j, C_SCALE]


@kernel
def convert(coef, state, sig, j):
    """Lane ``j``'s D/A code for G_VOLTS (``dac_code``) into G_CODE; a clamp is counted in S_CLAMPED."""
    code, clamped = dac_code(sig[j, G_VOLTS], coef[j, C_RANGE_V], coef[j, C_LSB_V], coef[j, C_MIN_CODE],
                             coef[j, C_MAX_CODE])
    if clamped:
        state[j, S_CLAMPED] += 1.0
    sig[j, G_CODE] = code
    return code


@kernel
def commit(lay, coef, state, sig, j, code):
    """Lane ``j`` after its D/A code is chosen: what was applied drives the model V(z) and the observer's
    nominal input (v = V (eps + d_hat), eps without the friction feedforward)."""
    applied = code * coef[j, C_APPLIED_PER_CODE]
    sig[j, G_APPLIED] = applied
    friction = sig[j, G_FRICTION]
    filter_step(lay, coef, state, j, MODEL, applied - friction + sig[j, G_DISTURBANCE])
    if lay[j, L_HAS_DOB]:
        filter_step(lay, coef, state, j, NN, applied - friction)


@kernel
def update_all(lay, coef, state, sig):
    """The first phase of a tick: ``update`` of every lane."""
    for j in range(lay.shape[0]):
        update(lay, coef, state, sig, j)


@kernel
def finish_all(lay, coef, state, sig, table, k, n_axes):
    """The second phase of a tick, per controller of ``n_axes`` lanes: the cases beyond the paper
    (``extend``, once every axis is updated: CCC couples them), then the D/A and commit of each lane."""
    lanes = lay.shape[0]
    for j0 in range(0, lanes, n_axes):
        if lay[j0, L_EXTENDED]:
            extend(lay, coef, state, sig, table, k, j0, n_axes)
        for j in range(j0, j0 + n_axes):
            commit(lay, coef, state, sig, j, convert(coef, state, sig, j))


@kernel
def tick(lay, coef, state, sig, table, k, n_axes):
    """One tick of every lane (the module docstring): update, the cases beyond the paper, the D/A and
    commit."""
    update_all(lay, coef, state, sig)
    finish_all(lay, coef, state, sig, table, k, n_axes)


def tick_with_law(law):
    """The tick of a case with a plug-in's in-loop law ``law(params, state, signals) -> mm/s``: after
    each lane's update, the law's velocity command is added to G_OUTPUT and G_VOLTS (the observer then
    sees it as part of what was applied). ``params``, ``state`` are the lane's slices (L_LAW_P ...),
    ``signals`` its row of ``sig`` (read G_*; write only its own state). Compiled for this law when
    first called (numba caches no closure: about a second, paid when the controller is built)."""
    law = compile_law(law)

    def tick_law(lay, coef, state, sig, table, k, n_axes):
        update_all(lay, coef, state, sig)
        for j in range(lay.shape[0]):
            if lay[j, L_LAW]:
                op, oq = lay[j, L_LAW_P], lay[j, L_LAW_S]
                du = law(coef[j, op:op + lay[j, L_LAW_NP]], state[j, oq:oq + lay[j, L_LAW_NS]], sig[j])
                sig[j, G_OUTPUT] += du
                sig[j, G_VOLTS] = sig[j, G_VOLTS] + du / coef[j, C_SCALE]
        finish_all(lay, coef, state, sig, table, k, n_axes)
    return kernel_uncached(tick_law)


def empty_table(ticks: int = 1) -> np.ndarray:
    """A table without the CCC's frame or friction columns (cases that need neither)."""
    return np.zeros((max(ticks, 1), N_FRAME))
