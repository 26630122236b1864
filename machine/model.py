"""The machine description: what the controller and the emulator know about a machine.

A machine is described in TOML (the packaged default is the paper's DYNA 1007,
``machine/data/dyna1007.toml``). Loading validates every field and raises ``MachineError``
with one line naming the field, the value and the allowed range; nothing downstream has to
re-check what is here.
"""

from __future__ import annotations

from enum import StrEnum

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from machine.errors import MachineError
from machine.fields import Table
from machine.files import read_text

FORMAT_VERSION = 1
DEFAULT_MACHINE = "dyna1007.toml"
GAIN_MATCHING = ("balanced", "min_damping", "none")   # what case A matches once every axis has its damping
DOB_LPF_ORDERS = (1, 12)     # allowed orders of the DOB's Butterworth low-pass (eq. 19), inclusive
DPF_ORDERS = (0, 60)         # allowed orders N of the optimal digital pre-filter (eqs. 5-13), inclusive
class Profile(StrEnum):
    """The device profile of an axis's node: what the driver talks to and the emulator emulates. A
    ``StrEnum``: each member is the text the machine file, the logs and ``--profile`` use ("card" ...)."""
    CARD = "card"        # motioncard's card node: D/A code and encoder count PDOs (the paper's motion card)
    CIA402 = "cia402"    # a CiA 402 servo drive (CSV and the modes beyond it)
    CIA406 = "cia406"    # a CiA 406 encoder as the node, its command an analog output of the CiA 401 module


PROFILES = (Profile.CARD, Profile.CIA402)    # the profiles of a node that is a whole axis (--profile)
AXIS_PROFILES = tuple(Profile)               # what an axis may be
MODULE_ANALOG_OUTPUTS = 4          # a CiA 401 module's analog outputs (0x6411:1-4)
MODULE_INPUT_BITS = 8              # its digital inputs 0x6000:1, bits 0-7 (switches, E-stop)
# the CiA 402 methods a cia406 axis homes with: the home switch without index pulse (a CiA 406
# encoder latches none), or the current position; not the limit-switch methods (a limit stops a run)
ENCODER_HOMING_METHODS = (19, 20, 21, 22, 35, 37)
IO_SWITCH_INPUTS = ("negative_limit_input", "positive_limit_input", "home_input")
MAX_FRICTION_SLOPE = 4.0   # (mm/s)/(mm/s): friction feedback steeper than this destabilises typical velocity loops


# The planner's defaults where a machine file says nothing: the jerk limit as a multiple of the
# acceleration limit (1/s: the acceleration builds up in 20 ms), and the corner tolerance of G64 without P.
JERK_PER_ACCELERATION_PER_S = 50.0
DEFAULT_PATH_TOLERANCE_MM = 0.02

@dataclass(frozen=True)
class DacSpec:
    """A symmetric bipolar D/A converter."""
    range_v: float          # full scale: outputs lie in [-range_v, +range_v] V
    bits: int               # resolution

    @property
    def lsb_v(self) -> float:
        """Volts per code: 2 range_v / 2^bits."""
        return 2.0 * self.range_v / (1 << self.bits)

    @property
    def max_code(self) -> int:
        """The largest D/A code (two's complement of ``bits``)."""
        return (1 << (self.bits - 1)) - 1

    @property
    def min_code(self) -> int:
        """The smallest D/A code."""
        return -(1 << (self.bits - 1))


@dataclass(frozen=True)
class CommandSpec:
    """What one velocity-command code of an axis means, in the converter's terms: a D/A code of the
    card (``DacSpec``), or the target velocity of a CiA 402 drive in encoder increments per second
    (lsb = 1 / (velocity scale x counts per mm) volt-equivalents, up to what the D/A could command)."""
    range_v: float
    lsb_v: float
    min_code: int
    max_code: int
    unit: str


@dataclass(frozen=True)
class AxisLimits:
    """What an axis may do: velocity, acceleration and jerk limits, the following-error limit, its
    travel and soft limits.
    """
    max_velocity_mm_s: float
    max_acceleration_mm_s2: float
    following_error_mm: float
    travel_mm: float | None = None   # usable travel; identification stays within +- travel/2 of its start
    min_mm: float = -math.inf        # soft limits in machine coordinates (mm): no reference beyond them
    max_mm: float = math.inf
    max_jerk_mm_s3: float = math.inf  # jerk limit for trajectory planning (the file's, or JERK_PER_ACCELERATION_PER_S x acceleration)

    @property
    def soft(self) -> bool:
        """The axis has a soft limit on either side."""
        return math.isfinite(self.min_mm) or math.isfinite(self.max_mm)


@dataclass(frozen=True)
class PidSettings:
    """Position-controller terms beyond the designed proportional gain (LinuxCNC pid names)."""
    igain: float = 0.0            # 1/s^2
    dgain: float = 0.0
    bias: float = 0.0             # mm/s
    ff0: float = 0.0              # 1/s
    ff1: float = 0.0
    ff2: float = 0.0              # s
    deadband_mm: float = 0.0
    maxerror_mm: float = 0.0      # 0: unlimited
    maxoutput_mm_s: float = 0.0   # 0: unlimited


@dataclass(frozen=True)
class FrictionModel:
    """The friction the controller compensates (cases with friction feedforward): the Stribeck curve of
    ``emulator.plant`` as equivalent velocity command, as identified or calibrated. All zero: none."""
    coulomb_mm_s: float = 0.0
    static_mm_s: float = 0.0
    stribeck_mm_s: float = 1.0
    smoothing_mm_s: float = 1.0

    @property
    def present(self) -> bool:
        """There is friction to compensate (Coulomb or static > 0)."""
        return self.coulomb_mm_s > 0.0 or self.static_mm_s > 0.0


HOME_SWITCH_SIDES = ("positive", "negative")   # the side of its edge on which a home switch is active


@dataclass(frozen=True)
class AxisSwitches:
    """Limit switches, home switch and encoder index pulse of an emulated axis, in mm of the plant's
    position (0 where the axis powers on). None: the axis has no such switch. A limit switch is
    active at and beyond its position; the home switch on ``home_switch_side`` of its edge; an index
    pulse (the encoder's Z channel, once per motor revolution) at ``index_offset_mm + n index_pitch_mm``."""
    negative_limit_mm: float | None = None
    positive_limit_mm: float | None = None
    home_switch_mm: float | None = None
    home_switch_side: str = "negative"
    index_pitch_mm: float | None = None
    index_offset_mm: float = 0.0


@dataclass(frozen=True)
class DriveLoop:
    """The emulated CiA 402 drive's position loop (modes 1, 6, 7, 8): a P controller over the velocity
    loop with velocity feedforward, velocity command = ff v_demand + K_p (p_demand - p_actual).
    ``position_gain_per_s`` None: the gain that gives the axis's own loop the paper's 0.707 damping
    (case A's rule, ``design.position.gain_for_damping``)."""
    position_gain_per_s: float | None = None
    velocity_feedforward: float = 1.0


@dataclass(frozen=True)
class AxisEmulation:
    """What the emulated servo pack of an axis does beyond the nominal velocity loop."""
    coulomb_friction_mm_s: float      # friction, as equivalent velocity command at the loop input
    static_friction_mm_s: float
    stribeck_velocity_mm_s: float
    viscous_friction: float           # mm/s of command per mm/s of velocity
    friction_smoothing_mm_s: float    # v_eps of the regularised sign (pre-sliding band)
    stiction: bool                    # Karnopp stiction with a hard sign instead of the regularised one
    disturbance_step_mm_s: float
    disturbance_step_time_s: float
    disturbance_sine_mm_s: float
    disturbance_sine_hz: float
    velocity_command_offset_v: float  # analog offset of the velocity command while enabled
    encoder_noise_mm: float           # standard deviation
    mismatch_gain: float              # real / nominal plant gain
    mismatch_pole_factor: float       # real / nominal pole radii
    switches: AxisSwitches = AxisSwitches()   # the machine around the drive: limit and home switches, index pulse
    drive: DriveLoop = DriveLoop()        # the CiA 402 drive's own position loop


HOMING_METHODS = (1, 2, 3, 4, 5, 6, 17, 18, 19, 20, 21, 22, 33, 34, 35, 37)   # CiA 402 numbering


@dataclass(frozen=True)
class HomingSpec:
    """``[axes.<n>.homing]``: how the driver finds the axis's machine zero. ``method`` is a CiA 402
    homing method (``driver/protocol/homing.py``: 5 = negative home switch, then the first index pulse
    on its positive side). A CiA 402 drive gets it with the speeds, the acceleration and the home
    offset by SDO (0x6098, 0x6099, 0x609A, 0x607C) and homes itself (mode 6); a card node is homed by
    the driver's own sequence in its 1 ms loop (``driver/control/homing.py``). After homing the home
    position reads ``home_offset_mm``. Axes home one after the other, by ``sequence`` (then file order:
    LinuxCNC's HOME_SEQUENCE). A phase that finds nothing within ``search_distance_mm`` (at the search
    velocity) or ``latch_distance_mm`` (at the latch velocity) is a homing error."""
    method: int = 5
    search_velocity_mm_min: float = 1200.0     # the switch search (0x6099:1)
    latch_velocity_mm_min: float = 60.0        # the final approach, the index search (0x6099:2): 1 um per 1 ms tick
    acceleration_mm_s2: float = 500.0          # 0x609A; the card's search ramps
    home_offset_mm: float = 0.0                # 0x607C: what the home position reads afterwards
    sequence: int = 0
    search_distance_mm: float = 250.0
    latch_distance_mm: float = 12.0


@dataclass(frozen=True)
class AxisIo:
    """``[axes.<n>.io]`` of a ``cia406`` axis: where the machine's CiA 401 module commands it."""
    output: int                         # its analog output, 0x6411 sub-index 1-4 (+-32767 = +-range_v)
    servo_on_bit: int                   # its servo-on: bit 0-7 of the module's digital outputs 0x6200:1
    negative_limit_input: int | None = None   # its switches: bit 0-7 of the module's digital inputs
    positive_limit_input: int | None = None   # 0x6000:1 (None: not wired to the module)
    home_input: int | None = None


@dataclass(frozen=True)
class AxisSpec:
    """One feed axis: its identified velocity loop and its I/O scaling.

    Attributes
    ----------
    name : str
        The axis letter as the machine file names it (x, y, z).
    index : int
        Position in the file; node id = index + 1 (docs/architecture.md, bus protocol)
    velocity_num : tuple[float, ...]
        V(z^-1) numerator, ascending powers of z^-1, mm/s per mm/s.
    velocity_den : tuple[float, ...]
        V(z^-1) denominator, den[0] == 1.
    velocity_scale_mm_s_per_v : float
        Servo-pack velocity command per volt of D/A output.
    dac : DacSpec
        Its D/A converter (full scale and bits).
    counts_per_mm : float
        Encoder resolution.
    limits : AxisLimits
        Its velocity, acceleration, jerk and following-error limits, travel and soft limits.
    emulation : AxisEmulation
        What the emulator models of it beyond the velocity loop (friction, disturbances, offsets,
        quantization).
    pid : PidSettings
        Its position controller's settings.
    friction_model : FrictionModel
        The friction the friction feedforward compensates.
    profile : Profile
        One of AXIS_PROFILES: the device profile of its node (docs/architecture.md)
    homing : HomingSpec | None
        [axes.<n>.homing]; None: the axis cannot be homed.
    g28_mm : float | None
        G-code G28 position (mm, machine coordinates); None: not given.
    g30_mm : float | None
        G-code G30 position (mm, machine coordinates); None: not given.
    io : AxisIo | None
        A cia406 axis: its module output and servo-on bit.
    """
    name: str
    index: int
    velocity_num: tuple[float, ...]
    velocity_den: tuple[float, ...]
    velocity_scale_mm_s_per_v: float
    dac: DacSpec
    counts_per_mm: float
    limits: AxisLimits
    emulation: AxisEmulation
    pid: PidSettings = PidSettings()
    friction_model: FrictionModel = FrictionModel()
    profile: Profile = Profile.CARD
    homing: HomingSpec | None = None
    g28_mm: float | None = None
    g30_mm: float | None = None
    io: AxisIo | None = None

    @property
    def node_id(self) -> int:
        """The axis's CANopen node-ID (1 for the first axis, in the file's order)."""
        return self.index + 1

    @property
    def command(self) -> CommandSpec:
        """The unit of the commands the driver sends this axis's node (its profile's)."""
        if self.profile is Profile.CIA402:
            per_v = self.velocity_scale_mm_s_per_v * self.counts_per_mm
            top = int(self.dac.range_v * per_v)
            return CommandSpec(self.dac.range_v, 1.0 / per_v, -top, top, "inc/s")
        d = self.dac
        return CommandSpec(d.range_v, d.lsb_v, d.min_code, d.max_code, "D/A code")


@dataclass(frozen=True)
class DesignSettings:
    """The machine file's ``[design]``: what the control laws are computed from (damping, gain
    matching, the zero radius, the DOB low-pass and the DPF; the cases beyond the paper's settings).
    """
    damping: float                      # target damping ratio of the dominant closed-loop poles
    gain_matching: str                  # one of GAIN_MATCHING
    zero_radius: float                  # |z| >= zero_radius: unacceptable zero
    dob_lpf_order: int
    dob_lpf_cutoff_hz: float
    dpf_order: int
    dpf_band_hz: tuple[float, float]
    # the cases beyond the paper ([design.contouring]): cross-coupled control and friction feedforward
    ccc_gain_per_s: float = 0.0          # K_c: velocity command (mm/s) per mm of contour error
    ccc_integral_per_s: float = 0.0      # K_i: the CCC's integral corner, u_c = K_c (eps + K_i int eps dt)
    friction_lead_ticks: int = 0         # friction feedforward on the reference velocity this far ahead
    # case CCFT ([design.tuned]): its own DOB low-pass and DPF, found by a sweep; None: the file has none
    tuned: "TunedSettings | None" = None


@dataclass(frozen=True)
class TunedSettings:
    """``[design.tuned]``: the observer's low-pass and the pre-filter of case CCFT (CCF with them), each
    defaulting to the paper's setting in ``[design.dob]`` / ``[design.feedforward]``."""
    dob_lpf_order: int
    dob_lpf_cutoff_hz: float
    dpf_order: int
    dpf_band_hz: tuple[float, float]


@dataclass(frozen=True)
class EmulatorSettings:
    """The machine file's ``[emulator]``: the emulated servo packs' watchdog, heartbeat and SYNC
    timeout, and the switches that turn their effects (friction, disturbance, noise, mismatch,
    quantization) on or off.
    """
    seed: int
    watchdog_misses: int              # consecutive missed commands that trip the watchdog
    watchdog_ramp_s: float            # time for the output to ramp to zero after a trip
    sync_timeout_s: float             # no SYNC this long while a command is held: trip (0: never)
    heartbeat_period_s: float
    friction: bool                    # switches: False turns the effect off on every axis
    disturbance: bool
    noise: bool
    mismatch: bool
    encoder_quantization: bool        # False: exact positions, sent as float64 (TPDO2)


@dataclass(frozen=True)
class Machine:
    """A machine as its file describes it: the axes, the control design settings, the bus and the emulator; built by load_machine or parse_machine, validated, immutable.

    Attributes
    ----------
    name : str
        The machine file's name field.
    period_s : float
        The control period T, in s (1 ms on the DYNA 1007).
    axes : tuple[AxisSpec, ...]
        The feed axes in the file's order (node ids 1, 2, ...).
    design : DesignSettings
        The [design] settings the control laws are computed from.
    bitrate_bps : int
        The CAN bit rate.
    emulator : EmulatorSettings
        How the emulator models the servo packs and their watchdog.
    master_node_id : int
        The driver's own node id for its heartbeat (0: it sends none)
    master_heartbeat_s : float
        The driver's heartbeat period.
    io_module_node_id : int
        [io] module_node_id: the CiA 401 module of the cia406 axes (0: none)
    io_estop_input : int | None
        [io] estop_input: the E-stop on bit 0-7 of its inputs 0x6000:1.
    require_homing : bool
        Run, table1, identify and jog --to refuse axes not homed since their node booted.
    path_tolerance_mm : float
        [planner] default_tolerance_mm: G64 without P.
    source : str
        Where it was read from (a path, a packaged name, or <memory>).
    text : str
        The TOML text it was read from.
    overrides : tuple[tuple[str, object], ...]
        Fields changed after reading ``text`` (machine.overrides.with_overrides), as (dotted path,
        value)
    """
    name: str
    period_s: float
    axes: tuple[AxisSpec, ...]
    design: DesignSettings
    bitrate_bps: int
    emulator: EmulatorSettings
    master_node_id: int = 0
    master_heartbeat_s: float = 0.1
    io_module_node_id: int = 0
    io_estop_input: int | None = None
    require_homing: bool = False
    path_tolerance_mm: float = DEFAULT_PATH_TOLERANCE_MM
    source: str = field(default="<memory>", compare=False)
    text: str = field(default="", compare=False, repr=False)
    overrides: tuple[tuple[str, object], ...] = field(default=(), compare=False)

    def axis(self, name: str) -> AxisSpec:
        """The axis called ``name``; a ``MachineError`` naming the axes there are otherwise."""
        for ax in self.axes:
            if ax.name == name:
                return ax
        raise MachineError(f"{self.source}: no axis {name!r} (axes: {', '.join(a.name for a in self.axes)})")

    @property
    def axis_names(self) -> tuple[str, ...]:
        """The axes' names, in the file's order (the order of every per-axis array)."""
        return tuple(a.name for a in self.axes)


# ---------------------------------------------------------------------------------------------
def default_machine_path() -> Path:
    """The packaged DYNA 1007's machine file."""
    return Path(str(resources.files("machine") / "data" / DEFAULT_MACHINE))


def packaged_machines() -> dict[str, Path]:
    """The machine files shipped in the package (``machine/data/*.toml``), by name (file stem)."""
    data = Path(str(resources.files("machine") / "data"))
    return {p.stem: p for p in sorted(data.glob("*.toml"))}


def machine_path(name_or_path: str | Path | None) -> Path:
    """A machine file's path: ``None`` is the packaged DYNA 1007, a bare name that is no file is a
    packaged machine (``dyna1007``), anything else a path."""
    if name_or_path is None:
        return default_machine_path()
    path = Path(name_or_path)
    if not path.exists() and path.suffix == "" and len(path.parts) == 1:
        packaged = packaged_machines()
        if path.name in packaged:
            return packaged[path.name]
        raise MachineError(f"machine {str(name_or_path)!r}: no such file, and no packaged machine of that name "
                           f"(packaged: {', '.join(packaged)})")
    return path


def load_machine(path: str | Path | None = None) -> Machine:
    """Read and validate the machine file ``path``, or a packaged machine by name; ``None`` means the
    packaged DYNA 1007."""
    path = machine_path(path)
    return parse_machine(read_text(path, "machine file", MachineError), source=str(path))


_TABLE_HEADER = re.compile(r"^[ \t]*\[(?!\[)([^\]]+)\][ \t]*(#.*)?$", re.M)


def with_axis_copy(machine: Machine, src: str, new: str) -> Machine:
    """The machine with axis ``src`` copied as a new axis ``new``: every ``[axes.<src>...]`` table of its
    TOML text, renamed, appended, and the result parsed (its ``text`` is a file the emulator process can
    load). Only standard table headers are understood; anything else is refused. A copy of a cia406
    axis gets the module's first free analog output and servo-on bit, no switch inputs, and so no
    homing table (it could not search a home switch)."""
    if new in machine.axis_names:
        raise MachineError(f"{machine.source}: axis {new!r} exists already")
    spec = machine.axis(src)
    wiring = _free_wiring(machine, src, new) if spec.io is not None else None
    text = machine.text
    heads = list(_TABLE_HEADER.finditer(text))
    pieces = []
    for h, nxt in zip(heads, heads[1:] + [None]):
        name = h.group(1).strip()
        if name == f"axes.{src}" or name.startswith(f"axes.{src}."):
            body = text[h.end():nxt.start() if nxt else len(text)]
            if wiring is not None and name == f"axes.{src}.homing":
                continue
            if wiring is not None and name == f"axes.{src}.io":
                body = _rewired(body, wiring)
            pieces.append(f"[axes.{new}{name[len('axes.' + src):]}]{body}")
    if not pieces:
        raise MachineError(f"{machine.source}: axis {src!r} is not written as [axes.{src}] tables; "
                           "cannot copy it")
    out = text.rstrip("\n") + "\n\n" + "".join(p if p.endswith("\n") else p + "\n" for p in pieces)
    extended = parse_machine(out, source=machine.source)
    copy = extended.axis(new)
    want = replace(spec, name=new, index=copy.index)
    if wiring is not None:
        want = replace(want, io=wiring, homing=None)
    if copy != want:
        raise MachineError(f"{machine.source}: copying axis {src!r} as {new!r} did not give the same axis")
    return extended


def _free_wiring(machine: Machine, src: str, new: str) -> AxisIo:
    """The first analog output and servo-on bit of the module that no axis uses (no switch inputs)."""
    used = [a.io for a in machine.axes if a.io is not None]
    output = next((k for k in range(1, MODULE_ANALOG_OUTPUTS + 1) if k not in {u.output for u in used}), None)
    bit = next((b for b in range(8) if b not in {u.servo_on_bit for u in used}), None)
    if output is None or bit is None:
        raise MachineError(f"{machine.source}: axis {src!r} cannot be copied as {new!r}: every analog output "
                           f"of the CiA 401 module (1-{MODULE_ANALOG_OUTPUTS}) is taken")
    return AxisIo(output=output, servo_on_bit=bit)


def _rewired(body: str, io: AxisIo) -> str:
    """An ``[axes.<n>.io]`` table's text with ``io``'s output and servo-on bit and no switch inputs."""
    body = re.sub(r"(?m)^output\s*=\s*\d+", f"output = {io.output}", body)
    body = re.sub(r"(?m)^servo_on_bit\s*=\s*\d+", f"servo_on_bit = {io.servo_on_bit}", body)
    return re.sub(r"(?m)^(" + "|".join(IO_SWITCH_INPUTS) + r")\s*=.*\n?", "", body)


def parse_machine(text: str, source: str = "<memory>") -> Machine:
    """Validate the TOML ``text`` of a machine file (``source`` names it in errors)."""
    return machine_from_data(load_toml(text, source), source, text)


def load_toml(text: str, source: str) -> dict:
    """Parse TOML ``text``; a syntax error is a ``MachineError`` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MachineError(f"{source}: not valid TOML: {exc}") from None


def machine_from_data(data: dict, source: str, text: str) -> Machine:
    """The one validator of machine values: every field of the parsed TOML ``data`` checked against
    its type and range (the file, and every override of it, go through here)."""
    top = Table(data, "", source)
    top.integer("format", low=1, high=FORMAT_VERSION)
    name = top.string("name")
    timing = top.table("timing")
    period_s = timing.number("period_s", low=1e-5, high=1.0, unit="s")
    timing.finish()
    design = _design_settings(top.table("design", {}), period_s)
    bus = top.table("bus", {})
    bitrate = bus.integer("bitrate_bps", 1_000_000, low=10_000, high=8_000_000)
    master_node_id = bus.integer("master_node_id", 0, low=0, high=127)
    master_heartbeat_s = bus.number("master_heartbeat_ms", 100.0, low=10.0, high=10_000.0, unit="ms") * 1e-3
    bus.finish()
    emulator = _emulator_settings(top.table("emulator", {}), period_s)
    require_homing = top.boolean("require_homing", False)
    planner = top.table("planner", {})
    path_tolerance_mm = planner.number("default_tolerance_mm", DEFAULT_PATH_TOLERANCE_MM, low=0.0, high=10.0,
                                       low_open=True, unit="mm")
    planner.finish()
    axes_table = top.table("axes")
    if not list(axes_table.keys()):
        raise MachineError(f"{source}: axes has no axis (at least one [axes.<name>] table is required)")
    axes = tuple(_axis(axes_table, axis_name, i, period_s) for i, axis_name in enumerate(axes_table.keys()))
    axes_table.finish()
    if require_homing and any(a.homing is None for a in axes):
        raise top.fail("require_homing", True, "needs an [axes.<n>.homing] table for every axis (missing: "
                       + ", ".join(a.name for a in axes if a.homing is None) + ")")
    io_t = top.table("io") if "io" in top.keys() else None
    top.finish()
    io_module, estop_input = _check_io(top, io_t, axes, master_node_id)
    if master_node_id and master_node_id <= len(axes):
        raise bus.fail("master_node_id", master_node_id,
                       f"is the node id of axis {axes[master_node_id - 1].name} (axes are nodes 1-{len(axes)}); "
                       f"use {len(axes) + 1}-127, or 0 for no heartbeat")
    return Machine(name=name, period_s=period_s, axes=axes, design=design, bitrate_bps=bitrate,
                   emulator=emulator, master_node_id=master_node_id, master_heartbeat_s=master_heartbeat_s,
                   io_module_node_id=io_module, io_estop_input=estop_input,
                   require_homing=require_homing, path_tolerance_mm=path_tolerance_mm, source=source, text=text)


def _emulator_settings(t: Table, period_s: float) -> EmulatorSettings:
    settings = EmulatorSettings(
        seed=t.integer("seed", 0, low=0, high=2**63 - 1),
        watchdog_misses=t.integer("watchdog_misses", 5, low=1, high=1000),
        watchdog_ramp_s=t.number("watchdog_ramp_s", 0.02, low=0.0, high=10.0, unit="s"),
        sync_timeout_s=t.number("sync_timeout_s", 0.01, low=0.0, high=3600.0, unit="s"),
        heartbeat_period_s=t.number("heartbeat_period_s", 0.1, low=period_s, high=60.0, unit="s"),
        friction=t.boolean("friction", True),
        disturbance=t.boolean("disturbance", True),
        noise=t.boolean("noise", True),
        mismatch=t.boolean("mismatch", True),
        encoder_quantization=t.boolean("encoder_quantization", True),
    )
    t.finish()
    return settings


def _axis_emulation(t: Table, period_s: float) -> AxisEmulation:
    def nonneg(key: str, unit: str) -> float:
        return t.number(key, 0.0, low=0.0, unit=unit)
    em = AxisEmulation(
        coulomb_friction_mm_s=nonneg("coulomb_friction_mm_s", "mm/s"),
        static_friction_mm_s=nonneg("static_friction_mm_s", "mm/s"),
        stribeck_velocity_mm_s=t.number("stribeck_velocity_mm_s", 1.0, low=0.0, low_open=True, unit="mm/s"),
        viscous_friction=nonneg("viscous_friction", "mm/s per mm/s"),
        friction_smoothing_mm_s=t.number("friction_smoothing_mm_s", 1.0, low=0.0, low_open=True, unit="mm/s"),
        stiction=t.boolean("stiction", False),
        disturbance_step_mm_s=t.number("disturbance_step_mm_s", 0.0, unit="mm/s"),
        disturbance_step_time_s=nonneg("disturbance_step_time_s", "s"),
        disturbance_sine_mm_s=nonneg("disturbance_sine_mm_s", "mm/s"),
        disturbance_sine_hz=t.number("disturbance_sine_hz", 0.0, low=0.0, high=0.5 / period_s, unit="Hz"),
        velocity_command_offset_v=t.number("velocity_command_offset_v", 0.0, low=-1.0, high=1.0, unit="V"),
        encoder_noise_mm=nonneg("encoder_noise_mm", "mm"),
        mismatch_gain=t.number("mismatch_gain", 1.0, low=0.0, low_open=True),
        mismatch_pole_factor=t.number("mismatch_pole_factor", 1.0, low=0.0, low_open=True),
        switches=_axis_switches(t),
        drive=DriveLoop(
            position_gain_per_s=(t.number("drive_position_gain_per_s", low=0.0, high=1000.0, low_open=True, unit="1/s")
                                 if "drive_position_gain_per_s" in t.keys() else None),
            velocity_feedforward=t.number("drive_velocity_feedforward", 1.0, low=0.0, high=2.0)),
    )
    slope = max(em.static_friction_mm_s, em.coulomb_friction_mm_s) / em.friction_smoothing_mm_s + em.viscous_friction
    if not em.stiction and slope > MAX_FRICTION_SLOPE:
        raise t.fail("friction_smoothing_mm_s", em.friction_smoothing_mm_s,
                     f"friction rises {slope:.3g} (mm/s)/(mm/s) near zero velocity, above {MAX_FRICTION_SLOPE:g}: "
                     f"the emulated friction loop would chatter; widen the smoothing to at least "
                     f"{max(em.static_friction_mm_s, em.coulomb_friction_mm_s) / (MAX_FRICTION_SLOPE - em.viscous_friction):.3g} mm/s "
                     "or set stiction = true")
    t.finish()
    return em


def _axis_switches(t: Table) -> AxisSwitches:
    def optional(key: str, **kw) -> float | None:
        return t.number(key, **kw) if key in t.keys() else None
    pitch = optional("index_pitch_mm", low=0.0, high=1000.0, low_open=True, unit="mm")
    switches = AxisSwitches(
        negative_limit_mm=optional("negative_limit_mm", high=0.0, high_open=True, unit="mm"),
        positive_limit_mm=optional("positive_limit_mm", low=0.0, low_open=True, unit="mm"),
        home_switch_mm=optional("home_switch_mm", unit="mm"),
        home_switch_side=t.string("home_switch_side", "negative", choices=HOME_SWITCH_SIDES),
        index_pitch_mm=pitch,
        index_offset_mm=t.number("index_offset_mm", 0.0, low=0.0, high=pitch if pitch else 0.0,
                                 high_open=bool(pitch), unit="mm"),
    )
    return switches


def _check_switches(t: Table, switches: AxisSwitches, travel_mm: float | None) -> None:
    """Switches inside the travel (+-travel_mm of the power-on position) and in order: negative limit,
    home edge, positive limit."""
    low, high = switches.negative_limit_mm, switches.positive_limit_mm
    for key, value in (("negative_limit_mm", low), ("positive_limit_mm", high), ("home_switch_mm", switches.home_switch_mm)):
        if value is not None and travel_mm is not None and abs(value) > travel_mm:
            raise t.fail(key, value, f"outside the axis's travel: must be in [{-travel_mm:g}, {travel_mm:g}] mm "
                                     "(limits.travel_mm either side of the power-on position)")
    home = switches.home_switch_mm
    if home is not None:
        lo = -math.inf if low is None else low
        hi = math.inf if high is None else high
        if not lo < home < hi:
            raise t.fail("home_switch_mm", home, f"must lie between the limit switches, in ({lo:g}, {hi:g}) mm")


def _filter_settings(dob: Table, ff: Table, nyquist_hz: float, defaults: "DesignSettings | None") -> tuple:
    """(DOB low-pass order, its cutoff in Hz, DPF order N, DPF band in Hz) from a DOB table and a
    feedforward table (which may be one table), each field defaulting to ``defaults`` (else the paper's)."""
    cutoff = dob.number("lpf_cutoff_hz", defaults.dob_lpf_cutoff_hz if defaults else 500.0 / (2 * math.pi),
                        low=0.0, high=nyquist_hz, low_open=True, high_open=True, unit="Hz")
    band = ff.numbers("dpf_band_hz", list(defaults.dpf_band_hz) if defaults else [0.0, 150.0], length=2)
    if not (0.0 <= band[0] < band[1] <= nyquist_hz):
        raise ff.fail("dpf_band_hz", list(band), f"must satisfy 0 <= low < high <= {nyquist_hz:g} Hz (Nyquist)")
    order = dob.integer("lpf_order", defaults.dob_lpf_order if defaults else 5,
                        low=DOB_LPF_ORDERS[0], high=DOB_LPF_ORDERS[1])
    n = ff.integer("dpf_order", defaults.dpf_order if defaults else 10, low=DPF_ORDERS[0], high=DPF_ORDERS[1])
    return order, cutoff, n, (band[0], band[1])


def _design_settings(t: Table, period_s: float) -> DesignSettings:
    nyquist_hz = 0.5 / period_s
    dob = t.table("dob", {})
    ff = t.table("feedforward", {})
    contouring = t.table("contouring", {})
    order, cutoff, n, band = _filter_settings(dob, ff, nyquist_hz, None)
    settings = DesignSettings(
        damping=t.number("damping", 0.707, low=0.0, high=1.0, low_open=True, high_open=True),
        gain_matching=t.string("gain_matching", "balanced", choices=GAIN_MATCHING),
        zero_radius=t.number("zero_radius", 0.9, low=0.0, high=1.0, low_open=True),
        dob_lpf_order=order,
        dob_lpf_cutoff_hz=cutoff,
        dpf_order=n,
        dpf_band_hz=band,
        ccc_gain_per_s=contouring.number("ccc_gain_per_s", 0.0, low=0.0, high=1e4, unit="1/s"),
        ccc_integral_per_s=contouring.number("ccc_integral_per_s", 0.0, low=0.0, high=1e4, unit="1/s"),
        friction_lead_ticks=contouring.integer("friction_lead_ticks", 0, low=0, high=50),
    )
    if "tuned" in t.keys():
        tuned = t.table("tuned")
        settings = replace(settings, tuned=TunedSettings(*_filter_settings(tuned, tuned, nyquist_hz, settings)))
        tuned.finish()
    contouring.finish()
    dob.finish()
    ff.finish()
    t.finish()
    return settings


def _axis(axes: Table, name: str, index: int, period_s: float) -> AxisSpec:
    t = axes.table(name)
    num, den = _velocity_model(t)
    dac_t = t.table("dac")
    dac = DacSpec(range_v=dac_t.number("range_v", low=0.0, high=1000.0, low_open=True, unit="V"),
                  bits=dac_t.integer("bits", low=2, high=32))
    dac_t.finish()
    enc_t = t.table("encoder")
    counts_per_mm = enc_t.number("counts_per_mm", low=0.0, high=1e9, low_open=True, unit="counts/mm")
    enc_t.finish()
    lim_t = t.table("limits")
    limits = AxisLimits(
        max_velocity_mm_s=lim_t.number("max_velocity_mm_s", low=0.0, low_open=True, unit="mm/s"),
        max_acceleration_mm_s2=lim_t.number("max_acceleration_mm_s2", low=0.0, low_open=True, unit="mm/s^2"),
        following_error_mm=lim_t.number("following_error_mm", low=0.0, low_open=True, unit="mm"),
        travel_mm=(lim_t.number("travel_mm", low=0.0, low_open=True, high=1e5, unit="mm")
                   if "travel_mm" in lim_t.keys() else None),
        min_mm=lim_t.number("min_mm", -math.inf, low=-1e5, high=1e5, unit="mm") if "min_mm" in lim_t.keys() else -math.inf,
        max_mm=lim_t.number("max_mm", math.inf, low=-1e5, high=1e5, unit="mm") if "max_mm" in lim_t.keys() else math.inf,
    )
    acceleration = limits.max_acceleration_mm_s2
    limits = replace(limits, max_jerk_mm_s3=lim_t.number(
        "max_jerk_mm_s3", JERK_PER_ACCELERATION_PER_S * acceleration, low=acceleration, high=1e9, unit="mm/s^3"))
    if limits.min_mm >= limits.max_mm:
        raise lim_t.fail("max_mm", limits.max_mm, f"must be greater than min_mm ({limits.min_mm:g} mm)")
    lim_t.finish()
    scale = t.number("velocity_scale_mm_s_per_v", low=0.0, low_open=True, unit="mm/s per V")
    reach = dac.range_v * scale
    if limits.max_velocity_mm_s > reach:
        raise lim_t.fail("max_velocity_mm_s", limits.max_velocity_mm_s,
                         f"exceeds what the D/A can command (range_v x velocity_scale = {reach:g} mm/s)")
    profile = Profile(t.string("profile", Profile.CARD, choices=AXIS_PROFILES))
    io = _axis_io(t.table("io"), dac) if "io" in t.keys() else None
    if profile is Profile.CIA406 and io is None:
        raise t.fail("profile", profile, "needs an [axes.<n>.io] table: the module output and servo-on bit")
    if io is not None and profile is not Profile.CIA406:
        raise t.fail("io", "{...}", f"is for a cia406 axis (its command on a CiA 401 module); this axis is {profile}")
    pid_t = t.table("pid", {})
    pid = PidSettings(**{k: pid_t.number(k, 0.0, low=0.0 if k in ("deadband_mm", "maxerror_mm", "maxoutput_mm_s") else None)
                         for k in PidSettings.__dataclass_fields__})
    pid_t.finish()
    fm_t = t.table("friction_model", {})
    friction_model = FrictionModel(
        coulomb_mm_s=fm_t.number("coulomb_mm_s", 0.0, low=0.0, high=1e3, unit="mm/s"),
        static_mm_s=fm_t.number("static_mm_s", 0.0, low=0.0, high=1e3, unit="mm/s"),
        stribeck_mm_s=fm_t.number("stribeck_mm_s", 1.0, low=0.0, low_open=True, unit="mm/s"),
        smoothing_mm_s=fm_t.number("smoothing_mm_s", 1.0, low=0.0, low_open=True, unit="mm/s"))
    fm_t.finish()
    em_t = t.table("emulator", {})
    emulation = _axis_emulation(em_t, period_s)
    _check_switches(em_t, emulation.switches, limits.travel_mm)
    if emulation.mismatch_pole_factor != 1.0 and len(den) > 1:
        worst = max(abs(p) for p in np.roots(den)) * emulation.mismatch_pole_factor
        if worst >= 1.0:
            raise em_t.fail("mismatch_pole_factor", emulation.mismatch_pole_factor,
                            f"makes the emulated velocity loop unstable (pole radius {worst:.4g} >= 1)")
    homing = _axis_homing(t.table("homing"), limits) if "homing" in t.keys() else None
    if homing is not None and io is not None:
        _check_encoder_homing(t, homing, io)
    # the G28 / G30 positions a part program goes to (LinuxCNC keeps them in parameters 5161 / 5181):
    # inside the soft limits, where the axis may stand
    low, high = (limits.min_mm if math.isfinite(limits.min_mm) else -1e5), (limits.max_mm if math.isfinite(limits.max_mm) else 1e5)
    g28, g30 = (t.number(k, low=low, high=high, unit="mm") if k in t.keys() else None for k in ("g28_mm", "g30_mm"))
    t.finish()
    return AxisSpec(name=name, index=index, velocity_num=num, velocity_den=den,
                    velocity_scale_mm_s_per_v=scale, dac=dac, counts_per_mm=counts_per_mm, limits=limits,
                    emulation=emulation, pid=pid, friction_model=friction_model, profile=profile, homing=homing,
                    g28_mm=g28, g30_mm=g30, io=io)


def _axis_io(t: Table, dac: DacSpec) -> AxisIo:
    io = AxisIo(output=t.integer("output", low=1, high=MODULE_ANALOG_OUTPUTS),
                servo_on_bit=t.integer("servo_on_bit", low=0, high=7),
                **{k: t.integer(k, low=0, high=MODULE_INPUT_BITS - 1) for k in IO_SWITCH_INPUTS if k in t.keys()})
    t.finish()
    if dac.bits != 16:
        raise t.fail("output", io.output, f"is a 16-bit output of the CiA 401 module (0x6411), the axis's "
                                          f"[dac] bits = {dac.bits}: set bits = 16")
    return io


def _check_encoder_homing(t: Table, homing: HomingSpec, io: AxisIo) -> None:
    """A cia406 axis homes on its module's home-switch input, the zero set by the encoder's preset."""
    h = t.table("homing")
    if homing.method not in ENCODER_HOMING_METHODS:
        raise h.fail("method", homing.method, "is not a method of a cia406 axis: its CiA 406 encoder latches no "
                     "index pulse, and a limit switch stops a run; use "
                     + ", ".join(map(str, ENCODER_HOMING_METHODS)) + " (home switch without index, current position)")
    if homing.method in (19, 20, 21, 22) and io.home_input is None:
        raise h.fail("method", homing.method, "searches the home switch, and [io] of this axis wires none to the "
                     "module: set home_input (bit 0-7 of 0x6000:1)")


def _check_io(top: Table, io: Table | None, axes: tuple[AxisSpec, ...], master_node_id: int) -> tuple[int, int | None]:
    """The ``[io]`` module of the cia406 axes: its node id, no two axes on one output or one servo-on
    bit, no input wired twice, no node id twice. Returns the module's node id (0: no module) and its
    E-stop input (None: not wired)."""
    users = [a for a in axes if a.profile is Profile.CIA406]
    if io is None:
        if users:
            raise top.fail("io", None, "is required: axis " + ", ".join(a.name for a in users) + " has profile "
                           "cia406, its command on a CiA 401 module ([io] module_node_id)")
        return 0, None
    module = io.integer("module_node_id", low=1, high=127)
    estop = io.integer("estop_input", low=0, high=MODULE_INPUT_BITS - 1) if "estop_input" in io.keys() else None
    io.finish()
    if not users:
        raise io.fail("module_node_id", module, "no axis has profile cia406: the module commands nothing")
    for what, key in (("analog output", "output"), ("servo-on bit", "servo_on_bit")):
        seen: dict[int, str] = {}
        for a in users:
            v = getattr(a.io, key)
            if v in seen:
                raise MachineError(f"{top.source}: axes.{a.name}.io.{key} = {v}: axis {seen[v]} is wired to that "
                                   f"{what} of the module already: one per axis")
            seen[v] = a.name
    inputs: dict[int, str] = {} if estop is None else {estop: "[io] estop_input"}
    for a in users:
        for key in IO_SWITCH_INPUTS:
            v = getattr(a.io, key)
            if v is None:
                continue
            if v in inputs:
                raise MachineError(f"{top.source}: axes.{a.name}.io.{key} = {v}: input {v} of the module is "
                                   f"{inputs[v]} already: one signal per input")
            inputs[v] = f"axes.{a.name}.io.{key}"
    if module <= len(axes) or module == master_node_id:
        whose = "the driver's (master_node_id)" if module == master_node_id else f"axis {axes[module - 1].name}'s"
        raise io.fail("module_node_id", module, f"is {whose} node id (axes are nodes 1-{len(axes)}): use another")
    return module, estop


def _axis_homing(t: Table, limits: AxisLimits) -> HomingSpec:
    vmax_mm_min = limits.max_velocity_mm_s * 60.0
    method = t.integer("method", 5, low=1, high=37)
    if method not in HOMING_METHODS:
        raise t.fail("method", method, f"not a homing method motioncard implements ({', '.join(map(str, HOMING_METHODS))})")
    search = t.number("search_velocity_mm_min", 1200.0, low=0.0, high=vmax_mm_min, low_open=True, unit="mm/min")
    latch = t.number("latch_velocity_mm_min", 60.0, low=0.0, high=search, low_open=True, unit="mm/min")
    spec = HomingSpec(
        method=method, search_velocity_mm_min=search, latch_velocity_mm_min=latch,
        acceleration_mm_s2=t.number("acceleration_mm_s2", min(500.0, limits.max_acceleration_mm_s2), low=0.0,
                                    high=limits.max_acceleration_mm_s2, low_open=True, unit="mm/s^2"),
        home_offset_mm=t.number("home_offset_mm", 0.0, low=-1e5, high=1e5, unit="mm"),
        sequence=t.integer("sequence", 0, low=0, high=99),
        search_distance_mm=t.number("search_distance_mm", 250.0, low=0.0, high=1e5, low_open=True, unit="mm"),
        latch_distance_mm=t.number("latch_distance_mm", 12.0, low=0.0, high=1e4, low_open=True, unit="mm"))
    t.finish()
    return spec


def _velocity_model(t: Table) -> tuple[tuple[float, ...], tuple[float, ...]]:
    num = t.numbers("velocity_num", min_length=2)
    den = t.numbers("velocity_den", min_length=1)
    if den[0] == 0.0:
        raise t.fail("velocity_den", list(den), "leading coefficient must be nonzero")
    if num[0] != 0.0:
        raise t.fail("velocity_num", list(num),
                     "first coefficient must be 0: the velocity loop contains the leading z^-1 "
                     "of the timing contract (docs/architecture.md)")
    num = tuple(v / den[0] for v in num)
    den = tuple(v / den[0] for v in den)
    if len(den) > 1:
        poles = np.roots(den)
        worst = max(abs(p) for p in poles)
        if worst >= 1.0:
            raise t.fail("velocity_den", list(den),
                         f"velocity loop is unstable: pole of magnitude {worst:.6g} (all must be < 1)")
    scale = sum(abs(v) for v in num)
    if scale == 0.0 or abs(sum(num)) <= 1e-9 * scale:
        raise t.fail("velocity_num", list(num), "numerator has zero DC gain (sum of coefficients is 0)")
    return num, den
