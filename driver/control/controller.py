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

import dataclasses
from enum import Enum
from typing import Any

import numpy as np

from design import jit
from design.filters import Filter
from driver.control import kernels
from driver.control.cases import MISSING_LAW, ControlCase, case_document
from driver.control.packing import AxisLaw, Lanes, observer_filters, trajectory_table
from driver.control.pid import PidGains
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


def axis_law(spec: AxisSpec, doc_axis: dict[str, Any], case: ControlCase, dt_s: float,
             gap_policy: FeedbackGap = FeedbackGap.MODEL) -> AxisLaw:
    """Axis ``spec``'s laws under ``case``, from its part of the design document (``axis_document``)."""
    # the velocity loop V(z), run every tick on what it was given; its numerator starts with z^-1,
    # so a tick's model velocity comes from the commands of earlier ticks
    if float(doc_axis["velocity_num"][0]) != 0.0:
        raise MotionCardError(f"axis {spec.name}: the velocity model's numerator must start with z^-1 "
                              f"(velocity_num[0] = 0, it is {doc_axis['velocity_num'][0]!r})")
    p = spec.pid
    gains = PidGains(pgain=float(doc_axis["position_gain"]), igain=p.igain, dgain=p.dgain, bias=p.bias, ff0=p.ff0,
                     ff1=p.ff1, ff2=p.ff2, deadband_mm=p.deadband_mm, maxerror_mm=p.maxerror_mm,
                     maxoutput_mm_s=p.maxoutput_mm_s)
    ff = doc_axis["feedforward"]
    dob = doc_axis["dob"]
    q, dn, nn = (observer_filters(dob["q_num"], dob["q_den"], doc_axis["velocity_num"], doc_axis["velocity_den"])
                 if case.observer else (None, None, None))
    return AxisLaw(name=spec.name, dt_s=dt_s, gains=gains, model=Filter(doc_axis["velocity_num"], doc_axis["velocity_den"]),
                   dac=spec.command, scale_mm_s_per_v=spec.velocity_scale_mm_s_per_v,
                   applied_per_code_mm_s=spec.command.lsb_v * spec.velocity_scale_mm_s_per_v,
                   feedforward=Filter(ff["num"], ff["den"]) if case.feedforward else None,
                   preview=int(ff["preview"]) if case.feedforward else 0, q=q, dn=dn, nn=nn,
                   hold_velocity=gap_policy is FeedbackGap.HOLD_VELOCITY)


class AxisController:
    """Axis ``lane`` of packed lanes (``driver.control.packing``): its signals, read from the lanes after
    a tick (reference, shaped, position, error, velocity, output, disturbance, applied, volts, friction,
    coupling, model_velocity; mm, mm/s, V), and its own steps for a caller that runs one axis:
    ``update(r_now, r_ahead, p, fresh)`` (the volts), then ``commit(code)``."""
    __slots__ = ("core", "lane", "law", "name", "_sig")

    def __init__(self, core: Lanes, lane: int):
        self.core, self.lane = core, lane
        self.law = core.laws[lane]
        self.name = self.law.name
        self._sig = core.sig[lane]

    @classmethod
    def single(cls, spec: AxisSpec, doc_axis: dict[str, Any], case: ControlCase, dt_s: float,
               gap_policy: FeedbackGap = FeedbackGap.MODEL) -> "AxisController":
        """One axis on lanes of its own (no CCC or friction feedforward: those take a ``Controller``)."""
        return cls(Lanes([axis_law(spec, doc_axis, case, dt_s, gap_policy)], 1), 0)

    @property
    def preview(self) -> int:
        """Samples of look-ahead the axis's feedforward needs."""
        return self.law.preview

    def reset(self, position_mm: float) -> None:
        """Start the axis's lane afresh at ``position_mm`` (filters at rest there)."""
        self.core.reset_lane(self.lane, position_mm)

    def update(self, r_now: float, r_ahead: float, p: float, fresh: bool) -> float:
        """One tick of this axis alone: reference ``r_now`` and ``r_ahead`` (mm, the preview ahead),
        measured position ``p`` (mm) and whether it is ``fresh``; returns the velocity command (mm/s).
        """
        c, j, s = self.core, self.lane, self._sig
        s[kernels.G_REFERENCE], s[kernels.G_AHEAD], s[kernels.G_MEASURED], s[kernels.G_FRESH] = r_now, r_ahead, p, fresh
        kernels.update(c.lay, c.coef, c.state, c.sig, j)
        return float(s[kernels.G_VOLTS])

    def commit(self, code: int) -> None:
        """Tell the lane the D/A ``code`` that was sent (the observer and the gap model use the applied
        command).
        """
        c = self.core
        kernels.commit(c.lay, c.coef, c.state, c.sig, self.lane, float(code))


def _signal(index: int, doc: str) -> property:
    return property(lambda self: float(self._sig[index]), doc=doc)


for _name, _index, _doc in (("reference", kernels.G_REFERENCE, "this tick's reference r_k (mm)"),
                            ("shaped", kernels.G_SHAPED, "the feedforward's output r^s_k (mm; r_k without it)"),
                            ("position", kernels.G_POSITION, "the position the loop used (mm; predicted in a gap)"),
                            ("error", kernels.G_ERROR, "the PID's error (mm)"),
                            ("velocity", kernels.G_VELOCITY, "the measured velocity (mm/s)"),
                            ("output", kernels.G_OUTPUT, "the PID's output plus the CCC's correction (mm/s)"),
                            ("disturbance", kernels.G_DISTURBANCE, "the observer's estimate d_hat (mm/s)"),
                            ("applied", kernels.G_APPLIED, "the command applied, after the D/A (mm/s)"),
                            ("volts", kernels.G_VOLTS, "the D/A voltage asked for (V)"),
                            ("friction", kernels.G_FRICTION, "this tick's friction feedforward (mm/s)"),
                            ("coupling", kernels.G_COUPLING, "this tick's CCC correction (mm/s)"),
                            ("model_velocity", kernels.G_MODEL_VELOCITY, "V(z) on the applied commands (mm/s)"),
                            ("code", kernels.G_CODE, "this tick's D/A code")):
    setattr(AxisController, _name, _signal(_index, _doc))


_LAW_TICKS: dict[int, tuple[Any, Any]] = {}


def law_tick(case: ControlCase):
    """The tick kernel of a case with an in-loop law (``kernels.tick_with_law``), built once per law."""
    entry = _LAW_TICKS.get(id(case.law))
    if entry is None or entry[0] is not case.law:
        entry = _LAW_TICKS[id(case.law)] = (case.law, kernels.tick_with_law(case.law))
    return entry[1]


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
                              "(lpf_order, lpf_cutoff_hz, dpf_order, dpf_band_hz; see bench/studies/tuning_sweep.py)")
    return {**doc_axis, **tuned["axes"][name]}


class Controller:
    """Every axis of a machine, for one case (``Case``: driver/control/cases.py), on lanes of its own:
    ``step(k)`` runs one tick of every axis in one kernel call (``kernels.tick``), from the inputs in
    ``sig`` (G_REFERENCE, G_AHEAD, G_MEASURED, G_FRESH per axis) to the D/A codes in ``sig[:, G_CODE]``;
    ``axes`` read the signals."""

    def __init__(self, machine: Machine, design_doc: dict[str, Any], case: ControlCase,
                 feedback_gap: FeedbackGap = FeedbackGap.MODEL):
        """Parameters
        ----------
        machine : Machine
            The machine, for its axes and period.
        design_doc : dict
            The design document (``design.document.build_document``) the laws' coefficients come from.
        case : ControlCase
            The case to run (``Case.C``, a plug-in's).
        feedback_gap : FeedbackGap
            How a tick without fresh feedback gets its position.
        """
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
        self.dt = machine.period_s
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
        self.extended = bool(case.coupled or case.friction_feedforward)   # kernels.extend runs every tick
        if case.law is MISSING_LAW:
            raise MotionCardError(f"case {case.name}: its in-loop law is the code of plug-in {case.plugin.label}, "
                                  "which is not installed here: install it to run or replay this case")
        laws = []
        for i, spec in enumerate(machine.axes):
            doc_axis = axis_document(design_doc, spec.name, case)
            law = doc_axis.get("law") if case.law is not None else None
            laws.append(dataclasses.replace(
                axis_law(spec, doc_axis, case, machine.period_s, feedback_gap),
                friction_column=kernels.N_FRAME + i if case.friction_feedforward else -1, coupled=bool(case.coupled),
                ccc_gain_per_s=d.ccc_gain_per_s, ccc_integral_per_s=d.ccc_integral_per_s, extended=self.extended,
                law=law is not None, law_params=tuple(law["params"]) if law else (),
                law_state=int(law["state"]) if law else 0))
        self._setup(laws, d.friction_lead_ticks, [a.friction_model for a in machine.axes], case)

    def _setup(self, laws: list[AxisLaw], friction_lead: int, friction_models, case: ControlCase | None = None) -> None:
        self.tick = law_tick(case) if case is not None and case.law is not None else kernels.tick
        self.lanes = Lanes(laws, len(laws))
        c = self.lanes
        self.lay, self.coef, self.state, self.sig = c.lay, c.coef, c.state, c.sig
        self.axes = [AxisController(c, j) for j in range(len(laws))]
        self.preview = max(a.preview for a in self.axes)
        self.friction_lead = friction_lead
        self.friction_models = friction_models
        self.table = kernels.empty_table()
        # the first call compiles the tick (or loads it from numba's cache): here, not at the first SYNC
        who = f"case {case.name} (plug-in {case.plugin.label})" if case is not None and case.plugin else "controller"
        jit.first_call(who, lambda: self.tick(c.lay.copy(), c.coef.copy(), c.state.copy(), c.sig.copy(),
                                                          np.zeros((1, kernels.N_FRAME + c.lanes)), 0, c.n_axes))

    def prepare(self, ref_mm: np.ndarray) -> None:
        """Before a run, for the reference ``ref_mm`` (ticks, axes) it will follow: what the cases beyond the paper
        precompute, into ``table`` (the path's frame for the CCC, each axis's friction feedforward)."""
        friction = ([(kernels.N_FRAME + i, i, self.friction_lead, model) for i, model in enumerate(self.friction_models)]
                    if self.case is not None and self.case.friction_feedforward else [])
        coupled = self.case is not None and bool(self.case.coupled)
        self.table = trajectory_table(ref_mm, self.dt, coupled, friction)
        if coupled:
            self.state[0, kernels.S_CCC_SUM] = 0.0

    def step(self, k: int) -> None:
        """One tick of every axis (the trajectory's tick ``k`` for the tables of ``prepare``)."""
        self.tick(self.lay, self.coef, self.state, self.sig, self.table, k, self.lanes.n_axes)

    @property
    def clamped(self) -> list[int]:
        """D/A writes clamped to the converter's range by ``step``, per axis, since the lanes were made."""
        return [int(v) for v in self.state[:, kernels.S_CLAMPED]]

    def reset(self, positions_mm) -> None:
        """Every lane back to its state at rest at ``positions_mm`` (one per axis, mm): filters, observer, integrators."""
        self.lanes.reset(positions_mm)
