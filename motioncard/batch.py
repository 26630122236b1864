"""The batch simulator: many lockstep runs of the pure simulation at once, one tick per step of all.

A batch is a list of members (a machine, its design document) that share the case, the trajectory
and the sampling period; everything else may differ: plant, mismatch, friction, offsets, noise,
D/A and encoder, gains, feedforward and DOB filters. Each member is configured by the code the
scalar path runs, not by a second reading of the paper: the emulator's ``AxisPlant`` (mismatch,
friction levels, offset, noise seed), the driver's ``Controller`` (its ``AxisLaw``s: PID gains,
feedforward F_i of eq. (4), DOB Q, N_n, D_n of eqs. (17)-(20), the D/A). It follows the scalar
lockstep run over ``SteppedBackend(DirectAxes)`` step for step: one priming cycle with the drives
disabled, the start offset taken from the position it reads, then per tick the plant step with the
previous tick's D/A codes (the timing contract), feedback, feedforward, PID, DOB, D/A; so every
recorded position equals the scalar run's to rounding (``tests/test_batch.py`` checks 1e-9 mm over
random settings).

Two ways to step, chosen by what the batch holds:

* as arrays (``_run_arrays``): the state of every (member, axis) lane an array, one numpy operation
  per law and tick for the whole batch (SIMD across lanes). This restates the laws of
  ``driver.control.kernels`` and ``emulator.plant_kernel`` in array form, kept equal by the 1e-9 check;
  it is kept because it is ten times faster than the kernels over lanes (about 20 M against 2 M
  axis-ticks per second here: the kernels are scalar per lane). The feedforward's shaped reference
  depends only on the trajectory, so it is computed for the whole run before the loop
  (``scipy.signal.lfilter``, the same transposed direct form II).
* with the compiled kernels themselves over the lanes (``_run_lanes``): one ``plant_kernel.tick`` and
  one controller tick per tick for every lane. Used where the array form has no law: a case with a
  plug-in's in-loop law (``ControlCase.law``) and members with Karnopp stiction (a per-sample branch).

A member that trips its following-error limit is marked at that tick (status, ticks) while the batch
steps on, its later values ignored. Not supported, and refused by name: trajectories whose axes
leave the int32 encoder range.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from scipy import signal

from design.filters import Filter, steady_state
from driver.control.contouring import contour_estimate, friction_feedforward_mm_s, path_frame, reference_velocity_mm_s
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.kernels import G_AHEAD, G_CODE, G_FRESH, G_MEASURED, G_REFERENCE, N_FRAME, N_SIG, S_CLAMPED
from driver.control.packing import Lanes, trajectory_table
from driver.control.scheduler import RunStatus
from driver.motion.trajectory import Trajectory
from emulator.plant import AxisPlant, axis_seed
from emulator.plant_kernel import tick as plant_tick
from machine.errors import MotionCardError
from machine.model import Machine


@dataclass
class BatchResult:
    """Per member: status, ticks run, positions (ticks, axes) in mm, the D/A clamp share."""
    status: list[RunStatus]
    ticks: np.ndarray                       # (members,) ticks run (the trip tick + 1 for a trip)
    positions_mm: np.ndarray                # (members, ticks, axes), measured positions the controller read
    shift_mm: np.ndarray                    # (members, axes), start offset: the reference is trajectory + it
    trajectory: Trajectory
    saturated_share: np.ndarray             # (members, axes) share of ticks whose D/A command was clamped
    messages: list[str]

    def references_mm(self, member: int) -> np.ndarray:
        """(ticks, axes): the reference member ``member`` ran (the trajectory from where it started)."""
        return self.trajectory.ref_mm + self.shift_mm[member]


class _Filters:
    """Transposed direct form II of one filter per lane (lane = member x axis), coefficients padded with
    zeros to a common order (which changes no value); the same operations in the same order as
    ``design.filters.Filter``, into buffers allocated once."""

    def __init__(self, filters: Sequence[Filter]):
        n = max(f.n for f in filters)
        lanes = len(filters)
        self.b = np.zeros((n + 1, lanes))
        self.a = np.zeros((n + 1, lanes))
        for j, f in enumerate(filters):
            self.b[: f.n + 1, j] = f.b
            self.a[: f.n + 1, j] = f.a
        self.n = n
        self.fir = not self.a[1:].any()                 # no feedback terms: skip them (they add zeros)
        self.z = np.zeros((max(n, 1), lanes))
        self._bx = np.zeros((max(n, 1), lanes))
        self._ay = np.zeros((max(n, 1), lanes))

    def step(self, x: np.ndarray) -> np.ndarray:
        z, n = self.z, self.n
        y = self.b[0] * x
        if not n:
            return y
        y += z[0]
        bx = self._bx
        np.multiply(self.b[1:], x, out=bx)               # b_{i+1} x
        bx[:-1] += z[1:]                                 # z_{i+1} + b_{i+1} x (z_{n} = 0)
        if not self.fir:
            np.multiply(self.a[1:], y, out=self._ay)
            bx -= self._ay                               # ... - a_{i+1} y
        self.z, self._bx = bx, z                         # the new state; the old buffer is reused next step
        return y


def _lanes(values) -> np.ndarray:
    return np.asarray(values, dtype=float)


def _uniform(values: np.ndarray):
    """The one value every lane has (a scalar is cheaper in numpy's clip), else the array."""
    return float(values[0]) if values.size and (values == values[0]).all() else values


class BatchSimulator:
    """Members ``(machine, design_doc)``, all with ``case`` on ``trajectory`` (see the module docstring)."""

    def __init__(self, members: Sequence[tuple[Machine, dict[str, Any]]], case: Case, trajectory: Trajectory):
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
        self.exact = np.repeat([not m.emulator.encoder_quantization for m, _ in members], self.n_axes)
        self.plants = plants
        # the compiled kernels over the lanes where the array form has no law (module docstring)
        self.compiled = case.law is not None or any(a.emulation.stiction and m.emulator.friction
                                                    for m, _ in members for a in m.axes)
        self.preview = np.array([c.preview for c in self.controllers])
        self.limits = _lanes([a.limits.following_error_mm for m, _ in members for a in m.axes])
        self.noise_sd = _lanes([p.noise_sd for p in plants])
        if self.compiled:
            self._setup_plant_lanes(plants)
            self._setup_control_lanes(members)
        else:
            self._setup_plant(plants)
            self._setup_control(members)

    # -- configuration, from the scalar objects -----------------------------------------------------
    def _setup_plant(self, plants: list[AxisPlant]) -> None:
        self.loop = _Filters([p.loop for p in plants])
        self.min_code = _lanes([p.min_code for p in plants])
        self.max_code = _lanes([p.max_code for p in plants])
        self.lsb_v = _lanes([p.lsb_v for p in plants])
        self.scale = _lanes([p.scale for p in plants])
        self.cpm = _lanes([p.cpm for p in plants])
        self.offset = _lanes([p.offset_mm_s for p in plants])
        self.friction_on = np.array([p.friction_on for p in plants])
        self.fc, self.fs_minus_fc = _lanes([p.fc for p in plants]), _lanes([p.fs_minus_fc for p in plants])
        self.vs, self.veps, self.viscous = (_lanes([p.vs for p in plants]), _lanes([p.veps for p in plants]),
                                            _lanes([p.viscous for p in plants]))
        self.disturbance_on = np.array([p.disturbance_on for p in plants])
        self.step_amp, self.step_t = _lanes([p.step_amp for p in plants]), _lanes([p.step_t for p in plants])
        self.sine_amp, self.sine_w = _lanes([p.sine_amp for p in plants]), _lanes([p.sine_w for p in plants])

    def _setup_control(self, members) -> None:
        axes = [law for c in self.controllers for law in c.lanes.laws]
        g = [a.gains for a in axes]
        self.pgain, self.igain, self.dgain = _lanes([x.pgain for x in g]), _lanes([x.igain for x in g]), _lanes([x.dgain for x in g])
        self.bias, self.ff0, self.ff1, self.ff2 = (_lanes([x.bias for x in g]), _lanes([x.ff0 for x in g]),
                                                   _lanes([x.ff1 for x in g]), _lanes([x.ff2 for x in g]))
        self.deadband, self.maxerror = _lanes([x.deadband_mm for x in g]), _lanes([x.maxerror_mm for x in g])
        self.maxoutput = _lanes([x.maxoutput_mm_s for x in g])
        self.pid_full = not all(a.p_only for a in axes)
        self.ctl_scale = _lanes([a.scale_mm_s_per_v for a in axes])
        self.applied_per_code = _lanes([a.applied_per_code_mm_s for a in axes])
        # the D/A's range (dac_code); its LSB and code limits are the plant's (the same DacSpec): self.lsb_v, ...
        self.range_v = _lanes([a.dac.range_v for m, _ in members for a in m.axes])
        if self.case.observer:
            self.q = _Filters([a.q for a in axes])
            self.dn = _Filters([a.dn for a in axes])
            self.nn = _Filters([a.nn for a in axes])

    def _setup_plant_lanes(self, plants: list[AxisPlant]) -> None:
        """Every plant's row of the plant kernel's parameters and state (padded to the longest loop)."""
        self.plant_par = np.zeros((len(plants), max(p.par.size for p in plants)))
        self.plant_state = np.zeros((len(plants), max(p.st.size for p in plants)))
        for j, p in enumerate(plants):
            self.plant_par[j, :p.par.size] = p.par
            self.plant_state[j, :p.st.size] = p.st
        self.cpm = _lanes([p.cpm for p in plants])
        self.quantized = any(p.quantize for p in plants)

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
    def _noise(self, n_steps: int) -> np.ndarray | None:
        """Every lane's encoder noise for ``n_steps`` plant steps, drawn from the plant's own generator in
        the order the scalar plant draws it."""
        if not self.noise_sd.any():
            return None
        out = np.zeros((n_steps, len(self.plants)))
        for j, p in enumerate(self.plants):
            if p.noise_sd:
                gauss, sd = p.rng.gauss, p.noise_sd
                out[:, j] = [gauss(0.0, sd) for _ in range(n_steps)]
        return out

    def run(self) -> BatchResult:
        return self._run_lanes() if self.compiled else self._run_arrays()

    def _run_arrays(self) -> BatchResult:
        traj = self.trajectory
        n_ticks = traj.ticks
        lanes = len(self.plants)
        A = self.n_axes
        dt = self.dt
        noise = self._noise(n_ticks + 1)
        # plant state; effects a lane does not have are zero coefficients, which add exactly nothing
        vel = np.zeros(lanes)
        pos = np.zeros(lanes)
        t = 0.0
        codes = np.zeros(lanes)
        on = False                                          # drives enabled (all at once, as card.enable)
        loop = self.loop
        lsb_v, scale, offset, cpm = self.lsb_v, self.scale, self.offset, self.cpm
        fr = self.friction_on
        fc, fs_minus_fc = np.where(fr, self.fc, 0.0), np.where(fr, self.fs_minus_fc, 0.0)
        viscous, vs, veps = np.where(fr, self.viscous, 0.0), self.vs, self.veps
        friction = bool(fr.any())
        dist = self.disturbance_on
        step_amp, sine_amp = np.where(dist, self.step_amp, 0.0), np.where(dist, self.sine_amp, 0.0)
        step_t, sine_w = self.step_t, self.sine_w
        disturbance, sine = bool(dist.any()), bool(sine_amp.any())
        exact_all, exact_none = bool(self.exact.all()), not self.exact.any()

        def plant_step(step: int) -> np.ndarray:
            nonlocal t, vel, pos
            if on:                                          # codes are within the D/A's limits already (below)
                w = codes * lsb_v * scale + offset
            else:
                w = np.zeros(lanes)
            if disturbance:
                d = np.where(t >= step_t, step_amp, 0.0)
                if sine:
                    d += sine_amp * np.sin(sine_w * t)
                w += d
            if friction:
                r = vel / vs
                w -= (fc + fs_minus_fc * np.exp(-r * r)) * np.tanh(vel / veps) + viscous * vel
            vel = loop.step(w)
            pos = pos + dt * vel
            t += dt
            measured = pos if noise is None else pos + noise[step]
            if exact_all:
                return measured
            counts = np.rint(measured * cpm) / cpm
            return counts if exact_none else np.where(self.exact, measured, counts)

        p = plant_step(0)                                   # the priming cycle: drives disabled
        shift = p.reshape(-1, A) - traj.ref_mm[0]           # (members, axes): the trajectory starts there
        shaped_of = self._shaped_reference(shift) if self.case.feedforward else None
        friction_ff = self._friction_feedforward() if self.case.friction_feedforward else None
        coupling = self._coupling() if self.case.coupled else None
        extended = friction_ff is not None or coupling is not None
        if coupling is not None:
            tx, ty, nx, ny, kappa, kc, ki = coupling
            ccc_sum = np.zeros(self.n_members)
            du = np.zeros((self.n_members, A))
        traj_ref = traj.ref_mm
        shift_flat = shift.ravel()

        def cmd_ref(k: int) -> np.ndarray:
            return np.tile(traj_ref[k], self.n_members) + shift_flat
        p_prev = p.copy()
        error_i = np.zeros(lanes)
        prev_error = np.zeros(lanes)
        prev_cmd = p.copy()                                  # Pid.reset(position) at the start
        prev_cmd_d = np.zeros(lanes)
        saturated = np.zeros(lanes, bool)
        positions = np.empty((n_ticks, lanes))
        clamped = np.zeros(lanes)
        pgain, ctl_scale, dac_lsb = self.pgain, self.ctl_scale, self.lsb_v
        range_v = _uniform(self.range_v)
        code_lo, code_hi = _uniform(self.min_code), _uniform(self.max_code)
        dob = self.case.observer
        if dob:
            q, dn, nn, applied_per_code = self.q, self.dn, self.nn, self.applied_per_code
        for k in range(n_ticks):                             # tick 0 steps with the priming commands (off)
            p = plant_step(k + 1)
            positions[k] = p
            cmd = (traj_ref[k] + shift).ravel() if shaped_of is None else shaped_of(k)
            velocity = (p - p_prev) / dt
            p_prev = p
            e = cmd - p
            if self.pid_full:
                u, error_i, prev_error, prev_cmd, prev_cmd_d, saturated = self._pid_full(
                    cmd, e, error_i, prev_error, prev_cmd, prev_cmd_d, saturated)
            else:
                u = pgain * e                               # Pid's P-only path
            if dob:
                u = u - q.step(dn.step(velocity) - (nn.z[0] if nn.n else 0.0))
            volts = u / ctl_scale
            if extended:                                    # kernels.extend: CCC and friction feedforward
                add = np.zeros(lanes) if friction_ff is None else friction_ff[k]
                if coupling is not None:
                    d = (p - cmd_ref(k)).reshape(-1, A)       # p - r at the reference point (not the shaped one)
                    eps, cx, cy = contour_estimate(d[:, 0], d[:, 1], tx[k], ty[k], nx[k], ny[k], kappa[k])
                    ccc_sum += eps * dt
                    uc = kc * (eps + ki * ccc_sum)
                    du[:, 0] = -cx * uc
                    du[:, 1] = -cy * uc
                    add = du.ravel() + add
                volts = volts + add / ctl_scale
            limited = np.clip(volts, -range_v, range_v)     # dac_code: clamp and count (NaN too) ...
            hit = limited != volts
            if hit.any():
                clamped += hit
                limited = np.nan_to_num(limited, nan=0.0)   # ... and NaN is 0 V
            codes = np.clip(np.rint(limited / dac_lsb), code_lo, code_hi)
            if dob:
                nn.step(codes * applied_per_code if friction_ff is None else codes * applied_per_code - friction_ff[k])
            on = True
        if not exact_all and np.abs(positions).max(initial=0.0) * cpm.max() > 2**31 - 1:
            raise MotionCardError("batch: an encoder count left the int32 range (use the scalar simulation)")
        return self._result(positions, shift, clamped, self._trip_ticks(positions, shift))

    def _run_lanes(self) -> BatchResult:
        traj = self.trajectory
        n_ticks = traj.ticks
        lanes = len(self.plants)
        A = self.n_axes
        noise = self._noise(n_ticks + 1)
        par, st = self.plant_par, self.plant_state.copy()   # the plants at power-on (a run may be repeated)
        codes = np.zeros(lanes)
        no_noise = np.zeros(lanes)
        measured_buf = np.empty(lanes)

        def plant_step(step: int, on: bool) -> np.ndarray:
            """Every lane's plant one sample (``emulator.plant_kernel.tick``): what the encoders read."""
            plant_tick(par, st, codes, on, no_noise if noise is None else noise[step], measured_buf)
            return measured_buf

        p = plant_step(0, False).copy()                     # the priming cycle: drives disabled
        shift = p.reshape(-1, A) - traj.ref_mm[0]           # (members, axes): the trajectory starts there
        c = self.lanes
        c.reset(p)                                          # every controller at rest where its axes are
        lay, coef, state, sig, table = c.lay, c.coef, c.state, c.sig, self._table()
        tick = self.controllers[0].tick                     # kernels.tick, or the case's with its in-loop law
        per_axis = sig.reshape(self.n_members, A, N_SIG)    # views of the inputs, (members, axes)
        reference, ahead, measured = per_axis[:, :, G_REFERENCE], per_axis[:, :, G_AHEAD], per_axis[:, :, G_MEASURED]
        sig[:, G_FRESH] = 1.0                               # the pure simulation: every tick's feedback is fresh
        traj_ref = traj.ref_mm
        last = n_ticks - 1
        preview = self.preview
        one_preview = bool((preview == preview[0]).all())
        positions = np.empty((n_ticks, lanes))
        clamped0 = state[:, S_CLAMPED].copy()
        for k in range(n_ticks):                             # tick 0 steps with the priming commands (off)
            p = plant_step(k + 1, k > 0)                   # tick 0: the priming cycle's commands (off)
            positions[k] = p
            np.add(traj_ref[k], shift, out=reference)
            if one_preview:
                np.add(traj_ref[min(k + int(preview[0]), last)], shift, out=ahead)
            else:
                np.add(traj_ref[np.minimum(k + preview, last)], shift, out=ahead)
            measured[:] = p.reshape(-1, A)
            tick(lay, coef, state, sig, table, k, A)         # the controller's laws, compiled, every lane
            codes[:] = sig[:, G_CODE]
        clamped = state[:, S_CLAMPED] - clamped0
        if self.quantized and np.abs(positions).max(initial=0.0) * self.cpm.max() > 2**31 - 1:
            raise MotionCardError("batch: an encoder count left the int32 range (use the scalar simulation)")
        return self._result(positions, shift, clamped, self._trip_ticks(positions, shift))

    def _pid_full(self, cmd, e, error_i, prev_error, prev_cmd, prev_cmd_d, saturated):
        """LinuxCNC pid (driver/control/pid.py) over every lane: error limit, deadband, integrator hold,
        derivative, feedforward terms, output limit."""
        dt = self.dt
        e = np.where(self.maxerror > 0.0, np.clip(e, -self.maxerror, self.maxerror), e)
        db = self.deadband
        e = np.where(db > 0.0, np.where(e > db, e - db, np.where(e < -db, e + db, 0.0)), e)
        error_i = np.where(saturated, error_i, error_i + e * dt)
        error_d = (e - prev_error) / dt
        cmd_d = (cmd - prev_cmd) / dt
        cmd_dd = (cmd_d - prev_cmd_d) / dt
        u = (self.bias + self.pgain * e + self.igain * error_i + self.dgain * error_d
             + self.ff0 * cmd + self.ff1 * cmd_d + self.ff2 * cmd_dd)
        m = self.maxoutput
        saturated = (m > 0.0) & ((u > m) | (u < -m))
        u = np.where(saturated, np.clip(u, -m, m), u)
        return u, error_i, e, cmd, cmd_d, saturated

    def _friction_feedforward(self) -> np.ndarray:
        """(ticks, lanes): each lane's friction feedforward (``Controller.prepare``), from its axis's
        friction model and the design's lead; the reference velocity does not depend on the start offset."""
        traj = self.trajectory.ref_mm
        out = np.zeros((traj.shape[0], len(self.plants)))
        for i, (m, _) in enumerate(self.members):
            v = reference_velocity_mm_s(traj, self.dt, m.design.friction_lead_ticks)
            for j, a in enumerate(m.axes):
                out[:, i * self.n_axes + j] = friction_feedforward_mm_s(v[:, j], a.friction_model)
        return out

    def _coupling(self):
        """The CCC's frame of the trajectory (``Controller.prepare``) and each member's gains."""
        t, n, kappa = path_frame(self.trajectory.ref_mm, self.dt)
        kc = _lanes([m.design.ccc_gain_per_s for m, _ in self.members])
        ki = _lanes([m.design.ccc_integral_per_s for m, _ in self.members])
        return t[:, 0], t[:, 1], n[:, 0], n[:, 1], kappa, kc, ki

    def _shaped_reference(self, shift: np.ndarray):
        """Case C: a function of the tick giving every lane's feedforward output F_i(r_{k+preview})
        (eq. 4), from the steady state at the start position, as the tick kernel produces it. F_i
        is linear and starts in steady state, so a member's output is that of the trajectory itself
        plus F_i(1) times its start offset: one ``lfilter`` per distinct controller and axis."""
        traj = self.trajectory.ref_mm
        n_ticks, A = traj.shape
        groups: dict[int, list[int]] = {}
        for i, ctl in enumerate(self.controllers):
            groups.setdefault(id(ctl), []).append(i)
        bases, offsets = [], np.empty_like(shift)
        for idx in groups.values():
            ctl = self.controllers[idx[0]]
            ahead = np.minimum(np.arange(n_ticks) + ctl.preview, n_ticks - 1)
            base = np.empty((n_ticks, A))
            for j, law in enumerate(ctl.lanes.laws):
                f = law.feedforward
                x = traj[ahead, j]
                if f.n:                                          # from the steady state at the start (reset)
                    base[:, j] = signal.lfilter(f.b, f.a, x, zi=np.array(steady_state(f, float(traj[0, j]))))[0]
                else:
                    base[:, j] = f.b[0] * x
                offsets[idx, j] = float(np.sum(f.b) / np.sum(f.a)) * shift[idx, j]
            bases.append((idx, base))
        if len(bases) == 1:                                      # one design: a row plus the offsets
            base = bases[0][1]
            return lambda k: (base[k] + offsets).ravel()
        full = np.empty((n_ticks, self.n_members, A))
        for idx, base in bases:
            full[:, idx, :] = base[:, None, :]
        full += offsets[None, :, :]
        full = full.reshape(n_ticks, -1)
        return lambda k: full[k]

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
