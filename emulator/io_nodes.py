"""Standard CANopen I/O in front of the emulated servo packs: a CiA 401 analog output module that
drives the packs' velocity inputs (and their servo-on through its digital outputs), and one CiA 406
encoder per axis (driver/protocol/io_dictionary.py has their dictionaries).

The servo pack is the same ``AxisPlant`` as behind a card node, so the timing contract holds: at
SYNC k the module applies the outputs it received during cycle k-1 (synchronous RPDOs, type 1-240)
and steps every plant one period with them; then each encoder latches its plant's position and
sends it (its TPDO, type 1). The server hands SYNC to the module first. Event-driven RPDOs (254/255,
the CiA 401 default) act at once and are held; event-driven TPDOs go on a change or their timer.

The module's digital inputs (0x6000:1) carry the machine's switches where the machine file wires
them (``[axes.<n>.io]`` negative_limit_input, positive_limit_input, home_input; ``[io]``
estop_input): each axis's ``AxisInputs`` (emulator/axis_io.py) follows its plant at every step, and
the inputs are sampled after the step, with the position the encoders latch at the same SYNC.

Watchdog: while any servo-on output is set, a SYNC without a fresh analog-output RPDO is a miss;
``watchdog_misses`` in a row (or no SYNC for ``sync_timeout_s``) trip it: the analog outputs go to
their error value where their error mode (0x6443) says so (0 V by default), every servo-on output
drops, EMCY 0x8250 is sent, and the module refuses outputs until it is started again (NMT).
"""

from __future__ import annotations

from driver.protocol.codec import INT32_MAX, INT32_MIN, wrap_int32
from driver.protocol.ids import EmcyCode, ErrorRegister, NmtState
from driver.protocol.cia402 import DI_HOME_SWITCH, DI_NEGATIVE_LIMIT, DI_POSITIVE_LIMIT
from driver.protocol.io_dictionary import ANALOG_OUTPUTS, HOMED_OBJECT
from machine.model import IO_SWITCH_INPUTS, AxisIo, AxisSpec, EmulatorSettings

from .axis_io import AxisInputs
from .device import ABORT_VALUE_RANGE, CanopenDevice, Send
from .node import REST_VELOCITY_MM_S, WatchdogState
from .pdo import SYNC_TYPES_MAX, PdoChannel, PdoRuntime
from .plant import AxisPlant


def _mapped(ch: PdoChannel) -> list[tuple[int, int]]:
    """The (index, sub-index) of each object a PDO maps, in frame order."""
    return [(e >> 16, (e >> 8) & 0xFF) for e in ch.entries[:ch.count]]


class _IoDevice(CanopenDevice):
    """What the module and the encoder share: configurable PDOs from ``dictionary`` (their SDO
    records, reset with the communication, event-driven TPDOs at the timer poll), and the
    profile's own objects through ``_object_read`` / ``_object_write``."""

    def __init__(self, node_id: int, settings: EmulatorSettings, send: Send, dictionary, getters: dict):
        super().__init__(node_id, settings.heartbeat_period_s, settings.heartbeat_period_s, send)
        self.dictionary = dictionary
        self.pdo = PdoRuntime(dictionary, send, getters)
        self.boot()

    def _reset_drive_communication(self) -> None:
        self.pdo.reset()

    def poll(self, now_s: float) -> None:
        super().poll(now_s)
        if self.pdo.event_tx and self.state is NmtState.OPERATIONAL:
            self.pdo.send_events(now_s, timers=True)

    def _drive_read(self, index: int, subindex: int):
        if self.pdo.table.handles(index):
            return self.pdo.table.read(index, subindex)
        return self._object_read(index, subindex)

    def _drive_write(self, index: int, subindex: int, value: int) -> int | None:
        if self.pdo.table.handles(index):
            return self.pdo.write(index, subindex, value, self.state is NmtState.PRE_OPERATIONAL)
        return self._object_write(index, subindex, value)

    def _object_read(self, index: int, subindex: int):
        return None

    def _object_write(self, index: int, subindex: int, value: int) -> int | None:
        return None


def switch_inputs(spec: AxisSpec, io: AxisIo) -> tuple[AxisInputs, tuple[tuple[int, int], ...]]:
    """An axis's switches as the module sees them: its ``AxisInputs`` and, for each switch wired to the
    module, (its 0x60FD-style bit in ``AxisInputs.inputs``, the module input's mask)."""
    wired = tuple((bit, 1 << getattr(io, key)) for bit, key in zip(
        (DI_NEGATIVE_LIMIT, DI_POSITIVE_LIMIT, DI_HOME_SWITCH), IO_SWITCH_INPUTS) if getattr(io, key) is not None)
    return AxisInputs(spec.emulation.switches, spec.counts_per_mm), wired


class IoModule(_IoDevice):
    """The CiA 401 module: analog output ``channel`` and servo-on bit ``bit`` per axis, given as
    ``wiring`` = [(plant, output 1-4, servo-on bit 0-7)]; ``switches`` (one per wiring entry, or
    none) what ``switch_inputs`` gives for its axis, ``estop_input`` the E-stop's input bit."""

    profile = "cia401"

    def __init__(self, node_id: int, settings: EmulatorSettings, period_s: float, send: Send,
                 wiring: list[tuple[AxisPlant, int, int]], dictionary, switches=(), estop_input: int | None = None):
        self.settings = settings
        self.period_s = period_s
        self.wiring = wiring
        self.switches = list(switches)
        self.estop_mask = 0 if estop_input is None else 1 << estop_input
        self.estop = False                 # the machine's E-stop (``Emulator.set_estop``; not reset by NMT)
        super().__init__(node_id, settings, send, dictionary, {0x6000: lambda: self.digital_inputs})

    # -- state ----------------------------------------------------------------------------------
    def _reset_drive(self) -> None:
        self.analog = [0] * ANALOG_OUTPUTS                # 0x6411:1-4
        self.digital_outputs = 0                          # 0x6200:1
        self.digital_inputs = 0                           # 0x6000:1
        self.error_mode = [1] * ANALOG_OUTPUTS            # 0x6443
        self.error_value = [0] * ANALOG_OUTPUTS           # 0x6444
        self.tripped = False
        self.consecutive_misses = 0
        self.analog_fresh = False
        for plant, _, _ in self.wiring:
            plant.reset()
        for inputs, _ in self.switches:
            inputs.reset()
        self.sample_inputs()

    def _on_start(self) -> None:
        self.tripped = False
        self.consecutive_misses = 0

    def _on_leave_operational(self) -> None:
        self.digital_outputs = 0
        self.analog = [0] * ANALOG_OUTPUTS

    def _master_lost(self) -> None:
        self._trip()

    @property
    def error_register(self) -> int:
        """The error register 0x1001: generic error while tripped."""
        return int(ErrorRegister.GENERIC) if self.tripped else 0

    # what the server asks of every node
    @property
    def watchdog(self) -> WatchdogState:
        """The module's output watchdog."""
        if self.tripped:
            return WatchdogState.TRIPPED
        return WatchdogState.ARMED if self.digital_outputs else WatchdogState.DISARMED

    @property
    def fresh(self) -> bool:
        """An analog output value arrived this cycle."""
        return self.analog_fresh

    @property
    def needs_free_running(self) -> bool:
        """SYNCs stopped: a servo on must trip, and tripped axes coast to rest on their own."""
        if self.state is not NmtState.OPERATIONAL:
            return False
        return (bool(self.digital_outputs) and not self.tripped) or (
            self.tripped and any(abs(p.velocity_mm_s) > REST_VELOCITY_MM_S for p, _, _ in self.wiring))

    def shutdown(self) -> None:
        """Clean stop: outputs to zero, servos off, heartbeat says STOPPED."""
        self.analog = [0] * ANALOG_OUTPUTS
        self.digital_outputs = 0
        self.state = NmtState.STOPPED
        self.heartbeat()

    def receive_routes(self) -> dict:
        """Receive handlers by identifier: one per RPDO channel."""
        return {ch.cob_id: (lambda data, now_s, ch=ch: self.on_rpdo(ch, data, now_s)) for ch in self.pdo.receive}

    # -- frames -----------------------------------------------------------------------------------
    def on_rpdo(self, ch: PdoChannel, data: bytes, now_s: float) -> None:
        """Receive PDO ``data`` on channel ``ch`` at ``now_s``: digital or analog outputs (only in
        OPERATIONAL; a wrong length is reported).
        """
        if self.state is not NmtState.OPERATIONAL:
            return
        if ch.layout is None or len(data) != ch.layout.size:
            self.note_malformed(now_s)
            return
        if ch.transmission <= SYNC_TYPES_MAX:
            ch.pending = bytes(data)                      # acts at the next SYNC
        else:
            self._apply(ch, data)

    def _apply(self, ch: PdoChannel, data: bytes) -> None:
        for (index, sub), value in zip(_mapped(ch), ch.layout.unpack(data)):
            self._set(index, sub, value)

    def _set(self, index: int, sub: int, value: int) -> None:
        if self.tripped:
            return
        if index == 0x6411 and 1 <= sub <= ANALOG_OUTPUTS:
            self.analog[sub - 1] = value
            self.analog_fresh = True
        elif index == 0x6200 and sub == 1:
            self.digital_outputs = value & 0xFF

    def on_sync(self, data: bytes, now_s: float) -> None:
        """Apply what came during the last cycle, step the plants, send the synchronous TPDOs."""
        if self.state is not NmtState.OPERATIONAL:
            return
        self.syncs += 1
        if data:
            self.last_sync = data[0]
        for ch in self.pdo.receive:
            if ch.pending is not None:
                self._apply(ch, ch.pending)
                ch.pending = None
        if self.digital_outputs and not self.tripped:
            if self.analog_fresh:
                self.consecutive_misses = 0
            else:
                self.consecutive_misses += 1
                self.missed_total += 1
                if self.consecutive_misses >= self.settings.watchdog_misses:
                    self._trip()
        self.analog_fresh = False
        self.step_plants()
        self.pdo.send_sync()

    def step_plants(self) -> None:
        """One period of every servo pack with its analog output and servo-on; then the inputs."""
        for plant, output, bit in self.wiring:
            plant.step(self.analog[output - 1], bool(self.digital_outputs >> bit & 1))
        for (plant, _, _), (inputs, _) in zip(self.wiring, self.switches):
            inputs.update(plant.position_mm)          # the switches follow the carriage
        self.sample_inputs()

    def sample_inputs(self) -> None:
        """0x6000:1 from the switches and the E-stop as they are now."""
        bits = self.estop_mask if self.estop else 0
        for inputs, wired in self.switches:
            level = inputs.inputs
            for bit, mask in wired:
                if level & bit:
                    bits |= mask
        self.digital_inputs = bits

    def on_sync_timeout(self) -> None:
        """One period without SYNC while driving: trip, and the axes move on (coasting)."""
        if self.digital_outputs and not self.tripped:
            self._trip()
        self.step_plants()

    def _trip(self) -> None:
        self.tripped = True
        self.trips += 1
        for k in range(ANALOG_OUTPUTS):
            if self.error_mode[k]:
                self.analog[k] = self.error_value[k]
        self.digital_outputs = 0
        self.emergency(EmcyCode.RPDO_TIMEOUT, int(ErrorRegister.GENERIC), count=self.trips)

    # -- SDO --------------------------------------------------------------------------------------
    def _object_read(self, index: int, subindex: int):
        if index == 0x6411 and subindex:
            return self.analog[subindex - 1]
        if index == 0x6200 and subindex:
            return self.digital_outputs
        if index == 0x6000 and subindex:
            return self.digital_inputs
        if index == 0x6443 and subindex:
            return self.error_mode[subindex - 1]
        if index == 0x6444 and subindex:
            return self.error_value[subindex - 1]
        return None

    def _object_write(self, index: int, subindex: int, value: int) -> int | None:
        if index == 0x6443 and 1 <= subindex <= ANALOG_OUTPUTS:
            if value not in (0, 1):
                return ABORT_VALUE_RANGE
            self.error_mode[subindex - 1] = value
        elif index == 0x6444 and 1 <= subindex <= ANALOG_OUTPUTS:
            self.error_value[subindex - 1] = value
        elif index in (0x6411, 0x6200) and subindex:
            self._set(index, subindex, value)
        return None


class IoEncoder(_IoDevice):
    """The CiA 406 encoder of one axis: the position value of ``plant`` less the preset offset."""

    profile = "cia406"

    def __init__(self, spec: AxisSpec, settings: EmulatorSettings, send: Send, plant: AxisPlant, dictionary):
        self.spec = spec
        self.plant = plant
        super().__init__(spec.node_id, settings, send, dictionary, {0x6004: self.position_value})

    def _reset_drive(self) -> None:
        self.offset = 0                                   # counts: the preset (0x6003) moved the zero
        self.preset = 0                                   # 0x6003 as last written
        self.homed = False                                # 0x2019: a preset was written since boot / reset

    @property
    def error_register(self) -> int:
        """The error register 0x1001 (an encoder has no faults here)."""
        return 0

    watchdog = WatchdogState.DISARMED          # an encoder holds no command
    fresh = True
    needs_free_running = False

    def shutdown(self) -> None:
        """Stop: heartbeat STOPPED."""
        self.state = NmtState.STOPPED
        self.heartbeat()

    def receive_routes(self) -> dict:
        """None: an encoder receives no PDO."""
        return {}

    def count(self) -> int:
        """Position value 0x6004: the encoder count minus the preset's offset, int32."""
        c = self.plant.count - self.offset
        return c if INT32_MIN <= c <= INT32_MAX else wrap_int32(c)

    def position_value(self) -> int:
        """0x6004 as sent (U32: a negative position in two's complement)."""
        return self.count() & 0xFFFFFFFF

    def on_sync(self, data: bytes, now_s: float) -> None:
        """Latch and send (the module has stepped the plant already at this SYNC)."""
        if self.state is not NmtState.OPERATIONAL:
            return
        self.syncs += 1
        self.pdo.send_sync()

    def _object_read(self, index: int, subindex: int):
        if index == 0x6004:
            return self.position_value()
        if index == 0x6003:
            return self.preset
        if index == HOMED_OBJECT:
            return int(self.homed)
        return None

    def _object_write(self, index: int, subindex: int, value: int) -> int | None:
        if index == 0x6003:
            preset = value - (1 << 32) if value & 0x80000000 else value
            self.offset = self.plant.count - preset       # the position reads the preset from now on
            self.preset = value
            self.homed = True
        return None
