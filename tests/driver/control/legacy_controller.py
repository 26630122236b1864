"""The oracle of tests/driver/control/test_kernels.py: the controller as interpreted Python objects, frozen as
it was before its laws became the compiled kernels of driver/control/kernels.py (the classes Pid,
Feedforward, DisturbanceObserver, CrossCoupling, DacConverter and AxisController of that time, in the
same operation order). Logs recorded by it replay bit for bit under the kernels; this copy lets the
tests prove it on inputs no log holds (gaps under both policies, the full PID, clamps, NaN). It is a
test oracle, not a second implementation: nothing outside the tests imports it.
"""

from __future__ import annotations

import math

from design.filters import Filter
from driver.control.contouring import friction_feedforward_mm_s, path_frame, reference_velocity_mm_s
from driver.control.controller import FeedbackGap


class Dac:
    def __init__(self, spec):
        self.range_v, self.lsb_v, self.min_code, self.max_code = spec.range_v, spec.lsb_v, spec.min_code, spec.max_code
        self.clamped = 0

    def code(self, volts):
        r = self.range_v
        if not volts <= r or not volts >= -r:
            self.clamped += 1
            volts = 0.0 if volts != volts else math.copysign(r, volts)
        code = round(volts / self.lsb_v)
        return self.max_code if code > self.max_code else (self.min_code if code < self.min_code else code)


class Pid:
    def __init__(self, g, dt):
        self.g, self.dt = g, dt
        self.p_only = not any((g.igain, g.dgain, g.bias, g.ff0, g.ff1, g.ff2, g.deadband_mm, g.maxerror_mm,
                               g.maxoutput_mm_s))
        self.reset(0.0)

    def reset(self, command):
        self.error_i = self.prev_error = self.prev_cmd_d = self.error = 0.0
        self.prev_cmd = command
        self.saturated = False

    def update(self, command, feedback):
        g, dt = self.g, self.dt
        if self.p_only:
            e = command - feedback
            self.error = e
            return g.pgain * e
        e = command - feedback
        if g.maxerror_mm > 0.0:
            e = g.maxerror_mm if e > g.maxerror_mm else (-g.maxerror_mm if e < -g.maxerror_mm else e)
        db = g.deadband_mm
        if db > 0.0:
            e = e - db if e > db else (e + db if e < -db else 0.0)
        self.error = e
        if not self.saturated:
            self.error_i += e * dt
        error_d = (e - self.prev_error) / dt
        self.prev_error = e
        cmd_d = (command - self.prev_cmd) / dt
        cmd_dd = (cmd_d - self.prev_cmd_d) / dt
        self.prev_cmd, self.prev_cmd_d = command, cmd_d
        out = (g.bias + g.pgain * e + g.igain * self.error_i + g.dgain * error_d + g.ff0 * command + g.ff1 * cmd_d
               + g.ff2 * cmd_dd)
        m = g.maxoutput_mm_s
        self.saturated = False
        if m > 0.0 and (out > m or out < -m):
            out = m if out > m else -m
            self.saturated = True
        return out


class Axis:
    """AxisController as it was: update, add, commit (the scheduler's order)."""

    def __init__(self, law, gap_policy):
        self.law, self.dt, self.gap_policy = law, law.dt_s, gap_policy
        self.pid = Pid(law.gains, law.dt_s)
        self.ff = None if law.feedforward is None else Filter(law.feedforward.b, law.feedforward.a)
        self.model = Filter(law.model.b, law.model.a)
        self.dob = None if law.q is None else tuple(Filter(f.b, f.a) for f in (law.q, law.dn, law.nn))
        self.dac = Dac(law.dac)
        self.friction_ff: list[float] = []

    def reset(self, p):
        self.pid.reset(p)
        if self.ff is not None:
            self.ff.reset(p)
        for f in (self.model,) + (self.dob or ()):
            f.reset()
        self.p_prev = self.p_pred = p
        self.gap = 0
        self.model_at_fresh = self.v_fresh = 0.0
        self.reference = self.shaped = self.position = p
        self.error = self.velocity = self.output = self.disturbance = self.volts = self.applied = 0.0
        self.friction = self.coupling = 0.0

    def update(self, r, r_ahead, p, fresh):
        self.reference = r
        shaped = self.ff.step(r_ahead) if self.ff is not None else r
        self.shaped = shaped
        vm = self.model.z[0] if self.model.n else 0.0
        if fresh:
            v = (p - self.p_prev) / (self.dt * (self.gap + 1))
            self.p_prev = self.p_pred = p
            self.gap = 0
            self.v_fresh, self.model_at_fresh = v, vm
        elif self.gap_policy is FeedbackGap.MODEL:
            self.gap += 1
            v = self.v_fresh + (vm - self.model_at_fresh)
            p = self.p_pred = self.p_pred + v * self.dt
        else:
            self.gap += 1
            v = self.velocity
            p = self.p_prev + v * self.dt * self.gap
        self.position, self.velocity = p, v
        u = self.pid.update(shaped, p)
        self.error, self.output = self.pid.error, u
        if self.dob is not None:
            q, dn, nn = self.dob
            nn_eps = nn.z[0] if nn.n else 0.0
            d = q.step(dn.step(v) - nn_eps)
            self.disturbance = d
            u = u - d
        self.volts = u / self.law.scale_mm_s_per_v

    def add(self, k, du):
        f = self.friction_ff[k] if self.friction_ff else 0.0
        self.friction, self.coupling = f, du
        self.output += du
        self.volts = self.volts + (du + f) / self.law.scale_mm_s_per_v

    def commit(self):
        code = self.dac.code(self.volts)
        applied = code * self.law.applied_per_code_mm_s
        self.applied = applied
        self.model.step(applied - self.friction + self.disturbance)
        if self.dob is not None:
            self.dob[2].step(applied - self.friction)
        return code


class LegacyController:
    """Every axis of ``controller`` (a ``Controller``: its laws, case and machine) as the objects of before."""

    def __init__(self, controller, machine):
        self.case = controller.case
        self.axes = [Axis(law, controller.feedback_gap) for law in controller.lanes.laws]
        self.preview = max(a.law.preview for a in self.axes)
        self.machine = machine
        d = machine.design
        self.gain, self.integral, self.dt = d.ccc_gain_per_s, d.ccc_integral_per_s, machine.period_s

    def reset(self, positions):
        for a, p in zip(self.axes, positions):
            a.reset(float(p))
        self.sum = 0.0

    def prepare(self, ref):
        if self.case.friction_feedforward:
            for i, a in enumerate(self.axes):
                v = reference_velocity_mm_s(ref[:, i][:, None], self.dt, self.machine.design.friction_lead_ticks)[:, 0]
                a.friction_ff = friction_feedforward_mm_s(v, self.machine.axes[i].friction_model).tolist()
        if self.case.coupled:
            t, n, kappa = path_frame(ref, self.dt)
            self.frame = (t[:, 0].tolist(), t[:, 1].tolist(), n[:, 0].tolist(), n[:, 1].tolist(), kappa.tolist())

    def tick(self, k, r, r_ahead, p, fresh):
        """One tick as the scheduler ran it; the D/A codes."""
        for i, a in enumerate(self.axes):
            a.update(r[i], r_ahead[i], p[i], fresh[i])
        if self.case.coupled or self.case.friction_feedforward:
            du_x = du_y = 0.0
            if self.case.coupled:
                x, y = self.axes[0], self.axes[1]
                tx, ty, nx, ny, kappa = (c[k] for c in self.frame)
                dx, dy = x.position - x.reference, y.position - y.reference
                along = dx * tx + dy * ty
                half = 0.5 * kappa * along
                cx, cy = nx - half * tx, ny - half * ty
                eps = cx * dx + cy * dy
                self.sum += eps * self.dt
                u = self.gain * (eps + self.integral * self.sum)
                du_x, du_y = -cx * u, -cy * u
            for i, a in enumerate(self.axes):
                a.add(k, du_x if i == 0 else du_y if i == 1 else 0.0)
        return [a.commit() for a in self.axes]

