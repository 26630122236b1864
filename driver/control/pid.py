"""The position controller, with LinuxCNC ``pid`` semantics where they apply.

    error   = command - feedback, limited to +-maxerror (when maxerror > 0)
    error  -> 0 inside +-deadband, reduced by the deadband outside it
    errorI += error * T, unless the previous output was saturated (integrator hold)
    errorD  = (error - previous error) / T
    output  = bias + Pgain error + Igain errorI + Dgain errorD + FF0 cmd + FF1 cmd' + FF2 cmd''
    output  limited to +-maxoutput (when maxoutput > 0)

Units here: positions in mm, output in mm/s of velocity command, so Pgain is in 1/s. Case A of the
paper is Pgain = K_p from the design and everything else zero.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PidGains:
    pgain: float                # 1/s
    igain: float = 0.0          # 1/s^2
    dgain: float = 0.0          # dimensionless (mm/s per mm/s)
    bias: float = 0.0           # mm/s
    ff0: float = 0.0            # 1/s
    ff1: float = 0.0            # dimensionless
    ff2: float = 0.0            # s
    deadband_mm: float = 0.0
    maxerror_mm: float = 0.0    # 0: unlimited
    maxoutput_mm_s: float = 0.0  # 0: unlimited


class Pid:
    __slots__ = ("g", "dt", "error_i", "prev_error", "prev_cmd", "prev_cmd_d", "saturated", "error", "output",
                 "_p_only", "_pgain")

    def __init__(self, gains: PidGains, dt_s: float):
        self.g = gains
        self.dt = dt_s
        g = gains
        # the paper's position controller is P only: a short path for it (same result as the full one)
        self._p_only = not any((g.igain, g.dgain, g.bias, g.ff0, g.ff1, g.ff2, g.deadband_mm, g.maxerror_mm,
                                g.maxoutput_mm_s))
        self._pgain = g.pgain
        self.reset(0.0)

    @property
    def p_only(self) -> bool:
        """Every term but the P gain is zero (the fast path of ``update``)."""
        return self._p_only

    def reset(self, command_mm: float) -> None:
        self.error_i = 0.0
        self.prev_error = 0.0
        self.prev_cmd = command_mm
        self.prev_cmd_d = 0.0
        self.saturated = False
        self.error = 0.0
        self.output = 0.0

    def update(self, command_mm: float, feedback_mm: float) -> float:
        if self._p_only:
            e = command_mm - feedback_mm
            self.error = e
            out = self._pgain * e
            self.output = out
            return out
        g = self.g
        dt = self.dt
        e = command_mm - feedback_mm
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
        cmd_d = (command_mm - self.prev_cmd) / dt
        cmd_dd = (cmd_d - self.prev_cmd_d) / dt
        self.prev_cmd = command_mm
        self.prev_cmd_d = cmd_d
        out = (g.bias + g.pgain * e + g.igain * self.error_i + g.dgain * error_d
               + g.ff0 * command_mm + g.ff1 * cmd_d + g.ff2 * cmd_dd)
        m = g.maxoutput_mm_s
        self.saturated = False
        if m > 0.0:
            if out > m:
                out = m
                self.saturated = True
            elif out < -m:
                out = -m
                self.saturated = True
        self.output = out
        return out
