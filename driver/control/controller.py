"""The per-axis controller of the three control cases, built from the design document.

Case A: position controller only (PID with the designed K_p). Case B: A plus the disturbance
observer. Case C: B plus the matched ZPETC feedforward F_i, fed with the trajectory's preview.
Beyond the paper (driver/control/contouring.py): CCC is C plus cross-coupled control of the first two
axes, CFF is C plus model-based friction feedforward, CCF is C plus both.

Per tick and axis: ``update(r_now, r_ahead, p, fresh)`` returns the D/A voltage; after the D/A
code is chosen, ``commit(code)`` tells the observer what was actually applied. No allocation: every
signal is a slot, read by the logger after the tick.

A tick without fresh feedback (the node answered late) has no new position, and the first fresh
sample after such a gap divides its displacement by the cycles it spans, so the observer never sees
a velocity spike. In the gap the controller predicts the position (``FeedbackGap``): by default from
the commands it applied, through the identified velocity loop V(z) (the observer's nominal plant,
eq. 14), starting from the last measured velocity; logs recorded before that (no ``feedback_gap`` in
their run metadata) held the last measured velocity, which a gap of tens of ms at a corner turned
into an excursion of millimetres, the observer winding up on a velocity nobody measured.
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import numpy as np

from design.filters import Filter
from driver.control.blocks import DisturbanceObserver, Feedforward
from driver.control.cases import ControlCase, case_document
from driver.control.contouring import CrossCoupling, friction_feedforward_mm_s, reference_velocity_mm_s
from driver.control.pid import Pid, PidGains
from machine.errors import MotionCardError
from machine.model import AxisSpec, Machine


class FeedbackGap(Enum):
    """How a tick without fresh feedback gets its position."""
    MODEL = "model"                  # the velocity loop's model V(z) driven by the applied commands
    HOLD_VELOCITY = "hold-velocity"  # the last measured velocity, held (logs recorded before "model")

    @classmethod
    def of_run(cls, run: dict[str, str]) -> "FeedbackGap":
        """The policy a run recorded (its log's ``run`` metadata); a log without one held the velocity."""
        value = run.get("feedback_gap", cls.HOLD_VELOCITY.value)
        try:
            return cls(value)
        except ValueError:
            raise MotionCardError(f"feedback_gap {value!r}: known are "
                                  f"{', '.join(g.value for g in cls)}") from None


class AxisController:
    __slots__ = ("name", "case", "dt", "pid", "ff", "dob", "scale", "applied_per_code", "p_prev", "gap",
                 "reference", "shaped", "position", "error", "velocity", "output", "disturbance",
                 "volts", "applied", "friction_model", "friction_ff", "friction", "coupling",
                 "gap_policy", "model", "model_velocity", "model_at_fresh", "v_fresh", "p_pred")

    def __init__(self, spec: AxisSpec, doc_axis: dict[str, Any], case: ControlCase, dt_s: float,
                 gap_policy: FeedbackGap = FeedbackGap.MODEL):
        self.name = spec.name
        self.case = case
        self.dt = dt_s
        self.gap_policy = gap_policy
        # the velocity loop V(z), run every tick on what it was given; its numerator starts with z^-1,
        # so a tick's model velocity comes from the commands of earlier ticks
        if float(doc_axis["velocity_num"][0]) != 0.0:
            raise MotionCardError(f"axis {spec.name}: the velocity model's numerator must start with z^-1 "
                                  f"(velocity_num[0] = 0, it is {doc_axis['velocity_num'][0]!r})")
        self.model = Filter(doc_axis["velocity_num"], doc_axis["velocity_den"])
        p = spec.pid
        self.pid = Pid(PidGains(pgain=float(doc_axis["position_gain"]), igain=p.igain, dgain=p.dgain, bias=p.bias,
                                ff0=p.ff0, ff1=p.ff1, ff2=p.ff2, deadband_mm=p.deadband_mm,
                                maxerror_mm=p.maxerror_mm, maxoutput_mm_s=p.maxoutput_mm_s), dt_s)
        ff = doc_axis["feedforward"]
        self.ff = Feedforward(ff["num"], ff["den"], ff["preview"]) if case.feedforward else None
        dob = doc_axis["dob"]
        self.dob = (DisturbanceObserver(dob["q_num"], dob["q_den"], doc_axis["velocity_num"], doc_axis["velocity_den"])
                    if case.observer else None)
        self.friction_model = spec.friction_model
        self.friction_ff: list[float] = []        # per tick, from prepare(): the friction feedforward (mm/s)
        self.scale = spec.velocity_scale_mm_s_per_v
        self.applied_per_code = spec.command.lsb_v * spec.velocity_scale_mm_s_per_v
        self.reset(0.0)

    @property
    def preview(self) -> int:
        return self.ff.preview if self.ff is not None else 0

    def reset(self, position_mm: float) -> None:
        self.pid.reset(position_mm)
        if self.ff is not None:
            self.ff.reset(position_mm)
        if self.dob is not None:
            self.dob.reset()
        self.p_prev = position_mm                 # last measured position
        self.gap = 0                              # ticks since it was measured
        self.model.reset()
        self.model_velocity = self.model_at_fresh = 0.0   # mm/s
        self.v_fresh = 0.0                        # the last measured velocity (mm/s)
        self.p_pred = position_mm                 # the predicted position in a gap (mm)
        self.reference = self.shaped = self.position = position_mm
        self.error = self.velocity = self.output = self.disturbance = self.volts = self.applied = 0.0
        self.friction = self.coupling = 0.0       # this tick's friction feedforward and CCC correction (mm/s)

    def prepare(self, ref_mm: np.ndarray, lead_ticks: int) -> None:
        """Before a run, for the reference it will follow (ticks,): the friction feedforward of every tick."""
        if self.case.friction_feedforward:
            v = reference_velocity_mm_s(np.asarray(ref_mm, float)[:, None], self.dt, lead_ticks)[:, 0]
            self.friction_ff = friction_feedforward_mm_s(v, self.friction_model).tolist()

    def update(self, r_now: float, r_ahead: float, p: float, fresh: bool) -> float:
        self.reference = r_now
        shaped = self.ff.step(r_ahead) if self.ff is not None else r_now
        self.shaped = shaped
        model = self.model                        # V(z) on the commands up to the last tick (num[0] = 0)
        vm = model.z[0] if model.n else 0.0
        self.model_velocity = vm
        if fresh:
            v = (p - self.p_prev) / (self.dt * (self.gap + 1))
            self.p_prev = self.p_pred = p
            self.gap = 0
            self.v_fresh = v
            self.model_at_fresh = vm
        elif self.gap_policy is FeedbackGap.MODEL:  # no measurement: the model's change since the last one
            self.gap += 1
            v = self.v_fresh + (vm - self.model_at_fresh)
            p = self.p_pred = self.p_pred + v * self.dt
        else:                                     # no measurement: hold the last velocity (logs of before)
            self.gap += 1
            v = self.velocity
            p = self.p_prev + v * self.dt * self.gap
        self.position = p
        self.velocity = v
        u = self.pid.update(shaped, p)
        self.error = self.pid.error
        self.output = u
        if self.dob is not None:
            d = self.dob.estimate_disturbance(v)
            self.disturbance = d
            u = u - d
        volts = u / self.scale
        self.volts = volts
        return volts

    def add(self, k: int, coupling_mm_s: float) -> float:
        """Cases beyond the paper, after ``update``: add the friction feedforward of tick k and the CCC's
        correction to the command; the volts to send."""
        f = self.friction_ff[k] if self.friction_ff else 0.0
        self.friction, self.coupling = f, coupling_mm_s
        self.output += coupling_mm_s
        volts = self.volts + (coupling_mm_s + f) / self.scale
        self.volts = volts
        return volts

    def commit(self, code: int) -> None:
        applied = code * self.applied_per_code
        self.applied = applied
        # what drove the velocity loop, in the observer's terms (v = V (eps + d_hat), eps without the
        # friction feedforward): its model velocity next tick
        self.model.step(applied - self.friction + self.disturbance)
        if self.dob is not None:
            self.dob.commit(applied - self.friction)      # the observer's nominal input leaves the feedforward out


def axis_document(design_doc: dict[str, Any], name: str, case: ControlCase) -> dict[str, Any]:
    """Axis ``name``'s part of the design document as ``case`` uses it: for case CCFT the observer and
    feedforward (and the CCC's margins) of the document's ``tuned`` design, for a plug-in case the
    blocks it designed (``case_document``), the rest as for every case."""
    doc_axis = design_doc["axes"][name]
    if case.design is not None:
        record = (design_doc.get("cases") or {}).get(case.name)
        if record is None:
            raise MotionCardError(f"case {case.name}: the design document has no design of it (cases.{case.name})")
        return {**doc_axis, **record["axes"].get(name, {})}
    if not case.tuned:
        return doc_axis
    tuned = design_doc.get("tuned")
    if tuned is None:
        raise MotionCardError(f"case {case.value} needs a tuned design: the machine file has no [design.tuned] "
                              "(lpf_order, lpf_cutoff_hz, dpf_order, dpf_band_hz; see bench/tuning_sweep.py)")
    return {**doc_axis, **tuned["axes"][name]}


class Controller:
    """Every axis of a machine, for one case (``Case``: driver/control/cases.py)."""

    def __init__(self, machine: Machine, design_doc: dict[str, Any], case: ControlCase,
                 feedback_gap: FeedbackGap = FeedbackGap.MODEL):
        missing = [a.name for a in machine.axes if a.name not in design_doc["axes"]]
        if missing:
            raise MotionCardError(f"design document has no axis {missing[0]!r} (it has "
                                  f"{', '.join(design_doc['axes'])})")
        doc_dt = design_doc.get("machine", {}).get("period_s", machine.period_s)
        if abs(doc_dt - machine.period_s) > 1e-12:
            raise MotionCardError(f"design document period {doc_dt} s differs from the machine's {machine.period_s} s")
        design_doc = case_document(machine, design_doc, case)
        self.design_doc = design_doc              # with the case's own design (a plug-in's): what a log records
        self.case = case
        self.feedback_gap = feedback_gap
        self.axes = [AxisController(spec, axis_document(design_doc, spec.name, case), case, machine.period_s,
                                    feedback_gap) for spec in machine.axes]
        self.preview = max(a.preview for a in self.axes)
        d = machine.design
        if case.friction_feedforward:
            missing = [a.name for a in machine.axes if not a.friction_model.present]
            if missing:
                raise MotionCardError(f"case {case.value} needs a friction model: axis {missing[0]} has none "
                                      f"([axes.{missing[0]}.friction_model] coulomb_mm_s, static_mm_s, ...)")
        if case.coupled:
            if len(machine.axes) < 2:
                raise MotionCardError(f"case {case.value} couples two axes; the machine has {len(machine.axes)}")
            if d.ccc_gain_per_s <= 0.0:
                raise MotionCardError(f"case {case.value} needs design.contouring.ccc_gain_per_s > 0 "
                                      f"(it is {d.ccc_gain_per_s:g})")
        self.coupling = (CrossCoupling(d.ccc_gain_per_s, d.ccc_integral_per_s, machine.period_s)
                         if case.coupled else None)
        self.friction_lead = d.friction_lead_ticks
        self.extended = case.coupled or case.friction_feedforward    # the scheduler calls add() per tick

    def prepare(self, ref_mm: np.ndarray) -> None:
        """Before a run, for the reference (ticks, axes) it will follow: what the cases beyond the paper
        precompute (the path's frame, the friction feedforward)."""
        ref_mm = np.asarray(ref_mm, float)
        for i, a in enumerate(self.axes):
            a.prepare(ref_mm[:, i], self.friction_lead)
        if self.coupling is not None:
            self.coupling.prepare(ref_mm)

    def add(self, k: int) -> None:
        """After every axis's ``update`` of tick k (cases beyond the paper): the CCC's correction from the
        first two axes' positions and references, and each axis's friction feedforward."""
        axes = self.axes
        du_x = du_y = 0.0
        c = self.coupling
        if c is not None:
            x, y = axes[0], axes[1]
            du_x, du_y = c.correction(k, x.position, y.position, x.reference, y.reference)
        for i, a in enumerate(axes):
            a.add(k, du_x if i == 0 else du_y if i == 1 else 0.0)

    def reset(self, positions_mm) -> None:
        for a, p in zip(self.axes, positions_mm):
            a.reset(p)
        if self.coupling is not None:
            self.coupling.reset()
