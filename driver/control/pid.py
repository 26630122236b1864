"""The position controller, with LinuxCNC ``pid`` semantics where they apply.

    error   = command - feedback, limited to +-maxerror (when maxerror > 0)
    error  -> 0 inside +-deadband, reduced by the deadband outside it
    errorI += error * T, unless the previous output was saturated (integrator hold)
    errorD  = (error - previous error) / T
    output  = bias + Pgain error + Igain errorI + Dgain errorD + FF0 cmd + FF1 cmd' + FF2 cmd''
    output  limited to +-maxoutput (when maxoutput > 0)

Units here: positions in mm, output in mm/s of velocity command, so Pgain is in 1/s. Case A of the
paper is Pgain = K_p from the design and everything else zero. The law itself is
``driver.control.kernels.pid_update`` (compiled); these are its parameters.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PidGains:
    """The gains of the PID position loop (LinuxCNC's pid component: P, I, D, bias, feedforwards
    FF0-FF2, deadband and limits), in the units given.
    """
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
