"""Worst-case bus load of a configuration on classic CAN (11-bit identifiers, bit stuffing included).

A classic base-format frame with n data bytes has 44 + 8n bits plus the 3-bit interframe space;
the 34 + 8n bits from start of frame to the end of the CRC are subject to stuffing, which in the
worst case inserts one bit after every four (the first stuff bit after five, then every four:
floor((34 + 8n - 1) / 4)). So the worst-case length is

    8 n + 47 + floor((34 + 8 n - 1) / 4)  bits                  (Davis et al., Real-Time Systems 2007)

e.g. 65 bits for a 1-byte SYNC and 135 bits for an 8-byte PDO. Per cycle the bus carries one SYNC,
one command and one feedback frame per axis (plus the float64 position frame when encoder
quantization is off); heartbeats and counter frames are amortised over the heartbeat period.
Profile ``card``: 8-byte command (D/A code, control word, cycle), 7-byte feedback, 8-byte counters
with every heartbeat. Profile ``cia402`` (the default mapping the driver configures): 6-byte RPDO
(controlword, target velocity), 6-byte TPDO (statusword, position actual), no counters frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from driver.protocol import codec as protocol
from machine.errors import MotionCardError

WARN_FRACTION = 0.70
LIMIT_FRACTION = 1.00


def frame_bits_worst_case(data_bytes: int) -> int:
    """Bits on the wire of a classic CAN frame with 11-bit identifier and ``data_bytes`` data bytes,
    with the worst-case bit stuffing.
    """
    if not 0 <= data_bytes <= 8:
        raise MotionCardError(f"classic CAN frame of {data_bytes} data bytes: must be 0..8")
    return 8 * data_bytes + 47 + (34 + 8 * data_bytes - 1) // 4


@dataclass(frozen=True)
class BusLoad:
    """The worst-case share of the bus one control cycle takes."""
    axes: int
    period_s: float
    bitrate_bps: int
    bits_per_cycle: float
    fraction: float          # of the bus bandwidth, worst case

    @property
    def percent(self) -> float:
        """The load in percent."""
        return 100.0 * self.fraction

    profile: str = "card"

    def describe(self) -> str:
        """The load in one line, with what it was computed for."""
        return (f"worst-case bus load {self.percent:.1f} % ({self.bits_per_cycle:.0f} bits per "
                f"{self.period_s * 1e3:g} ms cycle at {self.bitrate_bps / 1e6:g} Mbit/s, {self.axes} axes, "
                f"{self.profile} profile)")


CIA402_COMMAND_BYTES = 6      # 0x6040 (U16) + 0x60FF (I32)
CIA402_FEEDBACK_BYTES = 6     # 0x6041 (U16) + 0x6064 (I32)
IO_ANALOG_BYTES = 8           # the CiA 401 module's RPDO2: 0x6411:1-4 (I16 each), up to four axes
IO_SERVO_ON_BYTES = 1         # its RPDO1: 0x6200:1, the servo-on bits
IO_INPUTS_BYTES = 1           # its TPDO1: 0x6000:1, the digital inputs
IO_POSITION_BYTES = 4         # a CiA 406 encoder's TPDO1: 0x6004 (U32)


def bus_load(axes: int, period_s: float, bitrate_bps: int, *, high_resolution_position: bool = False,
             heartbeat_period_s: float = 0.1, profile: str = "card") -> BusLoad:
    """The worst-case bus load of one cycle of ``axes`` axes every ``period_s`` at ``bitrate_bps``:
    SYNC, commands, feedback (and the exact positions when ``high_resolution_position``), heartbeats
    every ``heartbeat_period_s``, in the frames of ``profile``.
    """
    if axes < 1:
        raise MotionCardError(f"{axes} axes: need at least one")
    if not (period_s > 0 and math.isfinite(period_s)):
        raise MotionCardError(f"cycle period {period_s!r} s: must be positive")
    if bitrate_bps <= 0:
        raise MotionCardError(f"bitrate {bitrate_bps!r} bit/s: must be positive")
    if profile not in ("card", "cia402", "io"):
        raise MotionCardError(f"profile {profile!r}: must be card, cia402 or io")
    per_cycle = frame_bits_worst_case(protocol.SYNC.size)
    if profile == "io":                # one CiA 401 module for all axes, a CiA 406 encoder per axis
        per_cycle += (frame_bits_worst_case(IO_ANALOG_BYTES) + frame_bits_worst_case(IO_SERVO_ON_BYTES)
                      + frame_bits_worst_case(IO_INPUTS_BYTES)
                      + frame_bits_worst_case(protocol.HEARTBEAT.size) * period_s / heartbeat_period_s)
        per_axis = frame_bits_worst_case(IO_POSITION_BYTES)
        periodic = frame_bits_worst_case(protocol.HEARTBEAT.size)
    elif profile == "cia402":
        per_axis = frame_bits_worst_case(CIA402_COMMAND_BYTES) + frame_bits_worst_case(CIA402_FEEDBACK_BYTES)
        periodic = frame_bits_worst_case(protocol.HEARTBEAT.size)
    else:
        per_axis = frame_bits_worst_case(protocol.COMMAND.size) + frame_bits_worst_case(protocol.FEEDBACK.size)
        if high_resolution_position:
            per_axis += frame_bits_worst_case(protocol.POSITION.size)
        periodic = frame_bits_worst_case(protocol.HEARTBEAT.size) + frame_bits_worst_case(protocol.COUNTERS.size)
    bits = per_cycle + axes * (per_axis + periodic * period_s / heartbeat_period_s)
    return BusLoad(axes=axes, period_s=period_s, bitrate_bps=bitrate_bps, bits_per_cycle=bits,
                   fraction=bits / (bitrate_bps * period_s), profile=profile)


def check_bus_load(load: BusLoad) -> str | None:
    """Refuse a load above 100 %; return a warning text above 70 %, else None."""
    if load.fraction > LIMIT_FRACTION:
        raise MotionCardError(f"{load.describe()}: exceeds 100 %; lower the axis count, "
                              f"lengthen the period or raise the bitrate")
    if load.fraction > WARN_FRACTION:
        return f"warning: {load.describe()}: above {WARN_FRACTION:.0%}, little margin for retries and other traffic"
    return None
