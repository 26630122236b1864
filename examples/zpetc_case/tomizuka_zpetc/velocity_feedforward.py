"""Case VFF: the paper's case B with a velocity feedforward written as a plug-in's own in-loop law.

Each tick, after the position controller and the observer, the law adds to the velocity command

    du_k = K_v (r_k - r_{k-1}) / T,      K_v = 1 / V_n(1)

the reference's velocity scaled by the inverse DC gain of the axis's identified velocity loop V_n (the
design document's ``velocity_num``/``velocity_den``), so that at constant speed the loop does not need
a position error to move the axis (the classical velocity feedforward of a P position loop; LinuxCNC
``pid``'s FF1 is the same term on the commanded position). The law is plain Python over its
parameters, its state and the lane's signals; motioncard compiles it into the tick with its own laws
(``driver.control.kernels.tick_with_law``), so it runs in real time, lockstep, the batch simulator and
replay --check like a built-in law.
"""

from __future__ import annotations

from driver.control.cases import ControlCase
from driver.control.kernels import G_REFERENCE

K_V, PERIOD = 0, 1                      # params: the gain and the sampling period (s)
PREVIOUS, STARTED = 0, 1                # state: the last reference (mm), and whether there is one


def velocity_feedforward(params, state, signals):
    """The velocity command to add this tick (mm/s); its state is zero after a reset."""
    r = signals[G_REFERENCE]
    if state[STARTED] == 0.0:           # the first tick after a reset: no velocity yet
        state[STARTED] = 1.0
        state[PREVIOUS] = r
    du = params[K_V] * (r - state[PREVIOUS]) / params[PERIOD]
    state[PREVIOUS] = r
    return du


def design(machine, design_doc: dict) -> dict:
    """Every axis's law parameters: K_v = 1 / V_n(1) and T (motioncard.cases design: {axis: {"law": ...}})."""
    out = {}
    for a in machine.axes:
        ax = design_doc["axes"][a.name]
        dc_gain = sum(ax["velocity_num"]) / sum(ax["velocity_den"])
        out[a.name] = {"law": {"params": [1.0 / dc_gain, float(design_doc["machine"]["period_s"])], "state": 2}}
    return out


CASE = ControlCase("VFF", "B + velocity feedforward 1/V(1) dr/dt, a plug-in's own in-loop law", observer=True,
                   feedforward=False, design=design, law=velocity_feedforward)
