"""The controller of an identification run: velocity feedforward with a low-gain position loop.

Per axis, u_k = F (r_{k+1} - r_k) / T + K_p (r_{k+1} - p_k) (mm/s of velocity command): the
feedforward carries the excitation (the reference is the integral of the planned velocity, see
``driver.motion.identification``), scaled by F = 1 / V_n(1) with V_n the file's nominal loop, so
the axis moves at the planned speed even when the nominal DC gain is not 1; the loop, closed at
``loop_hz`` (K_p = 2 pi loop_hz / V_n(1), default 1 Hz), only holds the axis on its planned path
against friction, offset and the model's error. Closed rather than open: an open velocity command
integrates every offset into drift, so the axis would wander out of its travel; a loop this slow
leaves the excitation band (about 1 Hz to the PRBS's upper edge) to the feedforward, and its
correction is part of the measured command u that the estimator uses, so it biases nothing but the
noise it feeds back (encoder quantisation). It is the paper's case A structure (the scheduler's
``Controller``: PID with FF1, the F = 1 "feedforward" with one tick of preview), only slow.
"""

from __future__ import annotations

import math

from design.filters import Filter
from design.tf import DiscreteTF
from driver.control.controller import Controller, FeedbackGap
from driver.control.packing import AxisLaw
from driver.control.pid import PidGains
from machine.errors import MotionCardError
from machine.model import AxisSpec, Machine

DEFAULT_LOOP_HZ = 1.0


def identification_law(spec: AxisSpec, dt_s: float, loop_hz: float) -> AxisLaw:
    """Axis ``spec``'s law for identification: K_p, FF1 and a unit feedforward of one tick preview
    (module docstring); a gap holds the last velocity (the model it would predict with is the one
    being identified)."""
    gain = DiscreteTF(spec.velocity_num, spec.velocity_den, dt_s).dc_gain()
    if not gain > 0:
        raise MotionCardError(f"axis {spec.name}: nominal velocity loop DC gain {gain:g} must be > 0 to "
                              "scale the identification feedforward")
    return AxisLaw(name=spec.name, dt_s=dt_s, gains=PidGains(pgain=2 * math.pi * loop_hz / gain, ff1=1.0 / gain),
                   model=Filter(spec.velocity_num, spec.velocity_den), dac=spec.command,
                   scale_mm_s_per_v=spec.velocity_scale_mm_s_per_v,
                   applied_per_code_mm_s=spec.command.lsb_v * spec.velocity_scale_mm_s_per_v,
                   feedforward=Filter([1.0], [1.0]), preview=1, hold_velocity=True)


class IdentificationController(Controller):
    """Every axis of ``machine`` under ``identification_law``; a ``Controller`` without a case."""

    case = None
    feedback_gap = FeedbackGap.HOLD_VELOCITY

    def __init__(self, machine: Machine, loop_hz: float = DEFAULT_LOOP_HZ):
        nyquist = 0.5 / machine.period_s
        if not 0.0 < loop_hz <= 0.05 * nyquist:
            raise MotionCardError(f"identify loop {loop_hz:g} Hz: must be in (0, {0.05 * nyquist:g}] Hz")
        self.loop_hz = loop_hz
        self.dt = machine.period_s
        self.extended = False                     # nothing beyond each axis's own loop
        self._setup([identification_law(spec, machine.period_s, loop_hz) for spec in machine.axes], 0,
                    [a.friction_model for a in machine.axes])
