"""The whole design of a machine: case A gains, the DOB per axis, the matched ZPETC, and the analysis.

``design_machine`` is the single entry point the command line, the design document and the runtime
use; every number they show comes from the ``MachineDesign`` it returns.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from machine.model import DesignSettings, Machine

from . import analysis
from .dob import DobDesign, design_dob
from .position import AxisPositionDesign, PositionDesign, design_position
from .stability import Margins, margins
from .tf import DiscreteTF
from .timing import loop_model, velocity_model
from .zpetc import AxisFeedforward, MatchedFeedforward, design_feedforward


@dataclass(frozen=True, eq=False)
class AxisDesign:
    """The design of one axis: its velocity and position loops, case A's controller, case B's observer,
    case C's feedforward, and the stability margins of each.
    """
    name: str
    velocity: DiscreteTF          # V_i
    loop: DiscreteTF              # P_i = T V_i / (1 - z^-1)
    position: AxisPositionDesign  # case A
    dob: DobDesign                # case B
    feedforward: AxisFeedforward  # case C
    margins_case_a: Margins
    margins_case_b: Margins
    bandwidth_t_hz: float         # -3 dB of T_i
    # cases CCC and CCF: the loop normal to the path, K_p + K_c (1 + K_i T / (1 - z^-1)), with the
    # observer (driver/control/contouring.py); None when design.contouring.ccc_gain_per_s is 0
    margins_ccc: Margins | None = None


@dataclass(frozen=True, eq=False)
class MachineDesign:
    """The control design of a whole machine (design_machine): position controllers, the matched ZPETC feedforward and each axis's observer, with the analysis that shows they work.

    Attributes
    ----------
    machine : Machine
        The machine it was designed for.
    settings : DesignSettings
        The [design] settings used.
    position : PositionDesign
        The position controllers (0.707 damping, matched gains).
    feedforward : MatchedFeedforward
        The matched ZPETC feedforward with the optimal DPF (eqs. 1-14).
    axes : tuple[AxisDesign, ...]
        Each axis's design (velocity model, observer, margins).
    bandwidth_r_hz : float
        -3 dB of R.
    tracking_band_r_hz : float
        The band where ``|1 - R| < 1 %``, Hz.
    tuned : "MachineDesign | None"
        Case CCFT: the same machine designed with [design.tuned]'s observer low-pass and pre-filter
        (its DOB, feedforward, margins and R); None when the machine file has no [design.tuned].
    """
    machine: Machine
    settings: DesignSettings
    position: PositionDesign
    feedforward: MatchedFeedforward
    axes: tuple[AxisDesign, ...]
    bandwidth_r_hz: float
    tracking_band_r_hz: float
    tuned: "MachineDesign | None" = None

    def axis(self, name: str) -> AxisDesign:
        """The design of the axis called ``name``."""
        return next(a for a in self.axes if a.name == name)

    @property
    def dt_s(self) -> float:
        """The sample time (s) the design is for: the machine's period."""
        return self.machine.period_s


def ccc_margins(velocity: DiscreteTF, kp: float, q, kc: float, ki: float) -> Margins | None:
    """The stability check of cross-coupled control: where the path's normal lies along one axis (on a
    circle, at every quadrant point) that axis's position loop is K_p + K_c (1 + K_i T / (1 - z^-1))
    around the observer's velocity loop; its gain and delay margins, as for case B (frozen-time: the
    coefficients C_x, C_y turn slowly, at the path's angular rate). None without CCC."""
    if kc <= 0.0:
        return None
    return margins(velocity, kp + kc, q, ki=kc * ki)


def tuned_settings(s: DesignSettings) -> DesignSettings | None:
    """The design settings of case CCFT: ``s`` with [design.tuned]'s DOB low-pass and DPF (None without)."""
    t = s.tuned
    if t is None:
        return None
    return replace(s, dob_lpf_order=t.dob_lpf_order, dob_lpf_cutoff_hz=t.dob_lpf_cutoff_hz, dpf_order=t.dpf_order,
                   dpf_band_hz=t.dpf_band_hz, tuned=None)


def design_machine(machine: Machine, settings: DesignSettings | None = None) -> MachineDesign:
    """The control design of every axis of ``machine`` from its identified velocity loops: case A's
    position gains (closed loop eq. (1)), the matched ZPETC feedforward (eqs. (1)-(4), (14)) with the
    optimal pre-filter (eqs. (5)-(14)), the DOB's Q (eqs. (17)-(20)), the cross-coupling gains and their
    margins; ``settings`` overrides the file's ``[design]``."""
    s = settings or machine.design
    dt = machine.period_s
    names = [a.name for a in machine.axes]
    velocities = [velocity_model(a.velocity_num, a.velocity_den, dt) for a in machine.axes]
    pos = design_position(names, velocities, s.damping, s.gain_matching)
    ff = design_feedforward(names, [p.closed_loop for p in pos.axes], s.dpf_order, s.dpf_band_hz,
                            s.zero_radius)
    axes = []
    for name, v, p, f in zip(names, velocities, pos.axes, ff.axes):
        dob = design_dob(v, s.dob_lpf_order, s.dob_lpf_cutoff_hz, s.zero_radius)
        axes.append(AxisDesign(
            name=name, velocity=v, loop=loop_model(v), position=p, dob=dob, feedforward=f,
            margins_case_a=margins(v, p.position_gain, None),
            margins_case_b=margins(v, p.position_gain, dob.q),
            bandwidth_t_hz=analysis.bandwidth_3db_hz(p.closed_loop),
            margins_ccc=ccc_margins(v, p.position_gain, dob.q, s.ccc_gain_per_s, s.ccc_integral_per_s)))
    r = ff.r_tf(dt)
    ts = tuned_settings(s)
    return MachineDesign(machine=machine, settings=s, position=pos, feedforward=ff, axes=tuple(axes),
                         bandwidth_r_hz=analysis.bandwidth_3db_hz(r),
                         tracking_band_r_hz=analysis.tracking_band_hz(r, 0.01),
                         tuned=design_machine(machine, ts) if ts is not None else None)
