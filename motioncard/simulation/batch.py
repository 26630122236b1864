"""The batch simulator: many lockstep runs of the pure simulation at once, one tick per step of all.

A batch is a list of members (a machine, its design document) that share the case, the trajectory
and the sampling period; everything else may differ: plant, mismatch, friction, offsets, noise,
D/A and encoder, gains, feedforward and DOB filters. Each member is configured by the code the
scalar path runs, not by a second reading of the paper: the emulator's ``AxisPlant`` (mismatch,
friction levels, offset, noise seed), the driver's ``Controller`` (its ``AxisLaw``s: PID gains,
feedforward F_i of eq. (4), DOB Q, N_n, D_n of eqs. (17)-(20), the D/A). It follows the scalar
lockstep run over ``SteppedBackend(DirectAxes)`` step for step: one priming cycle with the drives
disabled, the start offset taken from the position it reads, then per tick the plant step with the
previous tick's D/A codes (the timing contract), feedback, feedforward, PID, DOB, D/A.

It steps with the compiled kernels themselves, over lanes (member, axis): per tick one kernel that
steps every lane's plant (``emulator.plant_kernel.tick``) and hands each lane its reference,
reference ahead and measured position (``_plant_then_inputs``), then one controller tick of every
lane (``driver.control.kernels.tick``, or the case's with its in-loop law). These are the laws the
real-time path runs, not a restatement, in the same order: every recorded position equals the
scalar run's bit for bit (``tests/motioncard/simulation/test_batch.py`` checks it over random settings).

A member that trips its following-error limit is marked at that tick (status, ticks) while the batch
steps on, its later values ignored. Not supported, and refused by name: trajectories whose axes
leave the int32 encoder range.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from design.jit import kernel
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.kernels import G_AHEAD, G_CODE, G_FRESH, G_MEASURED, G_REFERENCE, N_FRAME, S_CLAMPED
from driver.control.packing import Lanes, trajectory_table
from driver.control.scheduler import RunStatus
from driver.motion.trajectory import Trajectory
from emulator.plant import AxisPlant, axis_seed, plant_lanes
from emulator.plant_kernel import tick as plant_tick
from machine.errors import MotionCardError
from machine.model import Machine


@dataclass
class BatchResult:
    """Per member: status, ticks run, positions (ticks, axes) in mm, the D/A clamp share.

    Attributes
    ----------
    status : list[RunStatus]
        Each member's outcome.
    ticks : np.ndarray
        (members,) ticks run (the trip tick + 1 for a trip)
    positions_mm : np.ndarray
        (members, ticks, axes), measured positions the controller read.
    shift_mm : np.ndarray
        (members, axes), start offset: the reference is trajectory + it.
    trajectory : Trajectory
        The reference every member followed (before its shift).
    saturated_share : np.ndarray
        (members, axes) share of ticks whose D/A command was clamped.
    messages : list[str]
        Each member's outcome in words (empty when it completed).
    """
    status: list[RunStatus]
    ticks: np.ndarray
    positions_mm: np.ndarray
    shift_mm: np.ndarray
    trajectory: Trajectory
    saturated_share: np.ndarray
    messages: list[str]

    def references_mm(self, member: int) -> np.ndarray:
        """(ticks, axes): the reference member ``member`` ran (the trajectory from where it started)."""
        return self.trajectory.ref_mm + self.shift_mm[member]


def _lanes(values) -> np.ndarray:
    return np.asarray(values, dtype=float)


@kernel
def _plant_then_inputs(par, st, codes, enabled, measured, sig, ref, shift, preview, k, n_axes):
    """Every lane's plant one sample with its D/A code of the last tick while ``enabled`` (per lane;
    ``plant_kernel.tick``), then its tick-k inputs (member i = lane // n_axes, axis a = lane % n_axes):
    the reference ref[k, a] + shift[lane], the reference ``preview[lane]`` ticks ahead (held at the end),
    the measured position and fresh (the pure simulation has no gaps)."""
    for j in range(sig.shape[0]):
        codes[j] = sig[j, G_CODE]
    plant_tick(par, st, codes, enabled, measured)
    last = ref.shape[0] - 1
    for j in range(sig.shape[0]):
        a = j % n_axes
        sig[j, G_REFERENCE] = ref[k, a] + shift[j]
        sig[j, G_AHEAD] = ref[min(k + preview[j], last), a] + shift[j]
        sig[j, G_MEASURED] = measured[j]
        sig[j, G_FRESH] = 1.0


class BatchSimulator:
    """Members ``(machine, design_doc)``, all with ``case`` on ``trajectory`` (see the module docstring)."""

    def __init__(self, members: Sequence[tuple[Machine, dict[str, Any]]], case: Case, trajectory: Trajectory):
        """Parameters
        ----------
        members : sequence of (Machine, dict)
            Each member's machine and design document; all with the same axes and period.
        case : ControlCase
            The case every member runs.
        trajectory : Trajectory
            The reference every member follows.
        """
        if not members:
            raise MotionCardError("batch: no members")
        m0 = members[0][0]
        self.n_members = len(members)
        self.n_axes = len(m0.axes)
        for i, (m, _) in enumerate(members):
            if len(m.axes) != self.n_axes or abs(m.period_s - m0.period_s) > 1e-15:
                raise MotionCardError(f"batch member {i}: {len(m.axes)} axes at {m.period_s} s, the batch has "
                                      f"{self.n_axes} axes at {m0.period_s} s")
        if trajectory.ref_mm.shape[1] != self.n_axes:
            raise MotionCardError(f"trajectory has {trajectory.ref_mm.shape[1]} axes, the batch {self.n_axes}")
        self.case, self.trajectory, self.dt = case, trajectory, m0.period_s
        self.members = list(members)
        plants = [AxisPlant(a, m.emulator, m.period_s, axis_seed(m.emulator.seed, a.index))
                  for m, _ in members for a in m.axes]
        # one Controller per distinct configuration (design document and the axes' PID, scale and D/A):
        # members of a robustness study share one; it is read for coefficients, never stepped
        shared: dict[Any, Controller] = {}
        self.controllers = []
        for m, doc in members:
            key = (id(doc), m.design, tuple((a.pid, a.velocity_scale_mm_s_per_v, a.dac, a.friction_model) for a in m.axes))
            if key not in shared:
                shared[key] = Controller(m, doc, case)
            self.controllers.append(shared[key])
        self.plants = plants
        self.preview = np.repeat([c.preview for c in self.controllers], self.n_axes).astype(np.int64)
        self.limits = _lanes([a.limits.following_error_mm for m, _ in members for a in m.axes])
        self.plant_par, self.plant_state = plant_lanes(plants)   # every plant a row of the plant kernel's arrays
        self.cpm = _lanes([p.cpm for p in plants])
        self.quantized = any(p.quantize for p in plants)
        self._setup_control_lanes(members)

    # -- configuration, from the scalar objects -----------------------------------------------------
    def _setup_control_lanes(self, members) -> None:
        """Every member's controller as lanes of one ``Lanes`` (n_axes each), the laws those of its
        ``Controller``; the friction feedforward columns shared by members with the same model and lead."""
        friction = bool(self.case.friction_feedforward)
        self.friction_columns: dict[tuple, int] = {}      # (axis, lead, model) -> its column in the table
        laws = []
        for (m, _), ctl in zip(members, self.controllers):
            for j, law in enumerate(ctl.lanes.laws):
                col = -1
                if friction:
                    key = (j, m.design.friction_lead_ticks, m.axes[j].friction_model)
                    col = self.friction_columns.setdefault(key, N_FRAME + len(self.friction_columns))
                laws.append(replace(law, friction_column=col))
        self.lanes = Lanes(laws, self.n_axes)

    def _table(self) -> np.ndarray:
        """The tick kernel's table for the trajectory (``Controller.prepare``); the reference velocity does
        not depend on the start offset."""
        return trajectory_table(self.trajectory.ref_mm, self.dt, bool(self.case.coupled),
                                [(col, j, lead, model) for (j, lead, model), col in self.friction_columns.items()])

    # -- the run ------------------------------------------------------------------------------------
    def run(self) -> BatchResult:
        """Run every member over the whole trajectory from power-on: each member's feedback, D/A codes and
        errors, equal bit for bit to its scalar lockstep run. A run may be repeated."""
        traj = self.trajectory
        n_ticks = traj.ticks
        lanes = len(self.plants)
        A = self.n_axes
        par, st = self.plant_par, self.plant_state.copy()   # the plants at power-on (a run may be repeated)
        codes = np.zeros(lanes)
        zeros, ones = np.zeros(lanes), np.ones(lanes)
        measured = np.empty(lanes)
        plant_tick(par, st, codes, zeros, measured)        # the priming cycle: drives off
        p = measured.copy()
        shift = p.reshape(-1, A) - traj.ref_mm[0]           # (members, axes): the trajectory starts there
        c = self.lanes
        c.reset(p)                                          # every controller at rest where its axes are
        lay, coef, state, sig, table = c.lay, c.coef, c.state, c.sig, self._table()
        tick = self.controllers[0].tick                     # kernels.tick, or the case's with its in-loop law
        ref, shift_lanes, preview = traj.ref_mm, shift.ravel().copy(), self.preview
        positions = np.empty((n_ticks, lanes))
        clamped0 = state[:, S_CLAMPED].copy()
        for k in range(n_ticks):                             # tick 0 steps with the priming commands (off)
            _plant_then_inputs(par, st, codes, ones if k > 0 else zeros, measured, sig, ref, shift_lanes, preview, k, A)
            positions[k] = measured
            tick(lay, coef, state, sig, table, k, A)         # the controller's laws, compiled, every lane
        clamped = state[:, S_CLAMPED] - clamped0
        if self.quantized and np.abs(positions).max(initial=0.0) * self.cpm.max() > 2**31 - 1:
            raise MotionCardError("batch: an encoder count left the int32 range (use the scalar simulation)")
        return self._result(positions, shift, clamped, self._trip_ticks(positions, shift))

    def _trip_ticks(self, positions: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """Per lane, the first tick whose following error |r - p| exceeds the axis limit (the scalar
        run's trip), or -1. A trip does not change what the batch steps, so it is found afterwards."""
        n_ticks, lanes = positions.shape
        first = np.full(lanes, -1)
        rows = max(1, (1 << 15) // max(lanes, 1))        # blocks of ticks that stay in cache
        err = np.empty((rows, lanes))
        shift = shift.ravel()
        for k0 in range(0, n_ticks, rows):
            k1 = min(k0 + rows, n_ticks)
            e = err[: k1 - k0]
            ref = self.trajectory.ref_mm[k0:k1]
            np.subtract(np.tile(ref, (1, self.n_members)), positions[k0:k1], out=e)
            e += shift
            over = np.abs(e, out=e) > self.limits
            hit = over.any(axis=0) & (first < 0)
            if hit.any():
                first[hit] = k0 + over[:, hit].argmax(axis=0)
        return first

    def _result(self, positions, shift, clamped, trip_tick) -> BatchResult:
        n_ticks = positions.shape[0]
        A = self.n_axes
        pos = positions.reshape(n_ticks, self.n_members, A).transpose(1, 0, 2)
        ref = self.trajectory.ref_mm
        trips = trip_tick.reshape(self.n_members, A)
        status, ticks, messages = [], np.full(self.n_members, n_ticks), []
        for i in range(self.n_members):
            tripped = [(int(trips[i, j]), j) for j in range(A) if trips[i, j] >= 0]
            if tripped:
                k, j = min(tripped)
                status.append(RunStatus.FOLLOWING_ERROR)
                ticks[i] = k + 1
                name = self.members[i][0].axes[j].name
                messages.append(f"following error on axis {name}: {abs(ref[k, j] + shift[i, j] - pos[i, k, j]):.4f} mm "
                                f"> limit {self.members[i][0].axes[j].limits.following_error_mm:g} mm at tick {k}")
            else:
                status.append(RunStatus.COMPLETED)
                messages.append(f"{n_ticks} ticks")
        share = clamped.reshape(self.n_members, A) / max(n_ticks, 1)
        return BatchResult(status=status, ticks=ticks, positions_mm=pos, shift_mm=shift, trajectory=self.trajectory,
                           saturated_share=share, messages=messages)
