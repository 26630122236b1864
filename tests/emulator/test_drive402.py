"""The CiA 402 drive node on a simulated clock, byte by byte: the power state machine, CSV motion,
the RPDO deadline watchdog and fault reset, PDO remapping by SDO with the CiA 301 rules and their
abort codes, the consumed heartbeat with 0x6007, and fuzzed SDO and PDO frames."""

import random
import struct

import pytest

from driver.protocol import cia402, ids
from driver.protocol import codec as protocol
from driver.protocol.cia402 import DriveState
from driver.protocol.dictionary import dictionary
from driver.protocol.ids import NmtCommand, NmtState
from emulator.drive402 import Cia402Node, next_state
from emulator.node import WatchdogState
from emulator.plant import actual_velocity_loop
from emulator.sdo import SdoResponder
from machine.model import load_machine
from machine.overrides import with_overrides
from tests.emulator.test_node import Sent
from tests.helpers import ideal

M = ideal(with_overrides(load_machine(), {"axes.x.profile": "cia402"}), encoder_quantization=True)
AXIS = M.axes[0]
SDO_TX, RPDO1, TPDO1 = ids.SDO_TX_BASE + 1, ids.RPDO1_BASE + 1, ids.TPDO1_BASE + 1
SOD, READY, ON, OE = (DriveState.SWITCH_ON_DISABLED, DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON,
                      DriveState.OPERATION_ENABLED)


class Drive:
    def __init__(self, machine=M):
        self.sent = Sent()
        od = dictionary(machine, "x", node_id=1)
        self.routes_changed = 0
        self.node = Cia402Node(machine.axes[0], machine.emulator, machine.period_s, self.sent, 1, od,
                               on_routes_changed=self._changed)
        self.sdo = SdoResponder(self.node, od, self.sent)
        self.k = 0
        self.t = 0.0

    def _changed(self):
        self.routes_changed += 1

    def nmt(self, command):
        self.node.on_nmt(protocol.encode_nmt(command, 1), self.t)

    def sync(self, n=1):
        for _ in range(n):
            self.k = ids.next_sync_counter(self.k)
            self.t += M.period_s
            self.node.on_sync(bytes([self.k]), self.t)

    def rpdo(self, control, velocity=0, data=None):
        ch = self.node.pdos.channels[0x1400]
        route = self.node.receive_routes()[ch.cob_id]
        route(struct.pack("<Hi", control, velocity) if data is None else data, self.t)

    def command(self, control, velocity=0, n=1):
        for _ in range(n):
            self.rpdo(control, velocity)
            self.sync()

    def download(self, index, sub, value, fmt="<I"):
        size = struct.calcsize(fmt)
        cmd = 0x23 | ((4 - size) << 2)
        self.sdo.on_request(struct.pack("<BHB", cmd, index, sub) + struct.pack(fmt, value).ljust(4, b"\0"), self.t)
        return self.last_answer()

    def upload(self, index, sub=0):
        self.sdo.on_request(struct.pack("<BHB4x", 0x40, index, sub), self.t)
        answer = self.last_answer()
        assert answer[0] & 0xE0 == 0x40, f"abort 0x{struct.unpack('<I', answer[4:])[0]:08X}"
        return struct.unpack("<I", answer[4:])[0]

    def last_answer(self):
        return [d for c, d in self.sent if c == SDO_TX][-1]

    def tpdo1(self):
        return [struct.unpack("<Hi", d) for c, d in self.sent if c == TPDO1]

    def enable(self):
        self.nmt(NmtCommand.START)
        assert self.download(0x6060, 0, 9, "<b") == ok(0x6060, 0)
        for cw in (cia402.CMD_SHUTDOWN, cia402.CMD_SWITCH_ON, cia402.CMD_ENABLE_OPERATION):
            self.command(cw)
        assert self.node.drive_state is OE


def ok(index, sub):
    return struct.pack("<BHB4x", 0x60, index, sub)


def abort_code(answer):
    assert answer[0] == 0x80
    return struct.unpack("<I", answer[4:])[0]


@pytest.mark.parametrize("state, control, expected", [
    (SOD, cia402.CMD_SHUTDOWN, READY),                     # 2
    (READY, cia402.CMD_SWITCH_ON, ON),                     # 3
    (READY, cia402.CMD_ENABLE_OPERATION, OE),              # 3 + 4
    (ON, cia402.CMD_ENABLE_OPERATION, OE),                 # 4
    (OE, cia402.CMD_SWITCH_ON, ON),                        # 5: disable operation
    (ON, cia402.CMD_SHUTDOWN, READY),                      # 6
    (READY, cia402.CMD_DISABLE_VOLTAGE, SOD),              # 7
    (OE, cia402.CMD_SHUTDOWN, READY),                      # 8
    (OE, cia402.CMD_DISABLE_VOLTAGE, SOD),                 # 9
    (ON, cia402.CMD_QUICK_STOP, SOD),                      # 10
    (OE, cia402.CMD_QUICK_STOP, DriveState.QUICK_STOP_ACTIVE),   # 11
    (DriveState.QUICK_STOP_ACTIVE, cia402.CMD_DISABLE_VOLTAGE, SOD),   # 12
    (SOD, cia402.CMD_SWITCH_ON, SOD),                      # no direct switch on
    (SOD, cia402.CMD_ENABLE_OPERATION, SOD),
    (DriveState.FAULT, cia402.CMD_ENABLE_OPERATION, DriveState.FAULT),
    (DriveState.FAULT, cia402.CMD_FAULT_RESET, SOD),       # 15 (rising edge from 0)
])
def test_power_state_machine_transitions(state, control, expected):
    assert next_state(state, control, 0) is expected


def test_fault_reset_needs_a_rising_edge():
    assert next_state(DriveState.FAULT, 0x80, 0x80) is DriveState.FAULT


def test_statusword_decodes_as_every_state():
    for s in DriveState:
        assert DriveState.from_statusword(s.bits | cia402.SW_REMOTE) is s


def test_boot_up_then_enable_in_csv_over_rpdo_and_move():
    d = Drive()
    assert d.sent.of(ids.HEARTBEAT_BASE) == [b"\x00"]
    assert d.upload(0x1000) == cia402.DEVICE_TYPE_SERVO
    assert d.upload(0x6041) == 0x0240                      # switch on disabled, remote
    assert d.upload(0x6502) == 0x1E5                       # PP, PV, HM, IP, CSP, CSV (bits 0, 2, 5-8)
    d.enable()
    sw, pos = d.tpdo1()[-1]
    assert DriveState.from_statusword(sw) is OE and sw & cia402.SW_FOLLOWS_TARGET and sw & cia402.SW_VOLTAGE_ENABLED
    v_inc_s = int(10.0 * AXIS.counts_per_mm)                # 10 mm/s
    d.command(cia402.CMD_ENABLE_OPERATION, v_inc_s, n=1000)
    num, den = actual_velocity_loop(AXIS, M.emulator)
    dc_gain = sum(num) / sum(den)                                              # V(1) of the emulated loop
    moved = d.tpdo1()[-1][1] - pos
    assert moved == pytest.approx(10.0 * dc_gain * AXIS.counts_per_mm, rel=0.02)     # ~1 s at 10 mm/s
    assert d.upload(0x6064) == d.node.plant.count & 0xFFFFFFFF
    assert d.upload(0x606C) == pytest.approx(v_inc_s * dc_gain, rel=1e-3)
    assert d.node.watchdog is WatchdogState.ARMED and d.node.trips == 0


def test_a_synchronous_rpdo_acts_at_the_next_sync_and_tpdos_only_when_operational():
    d = Drive()
    d.sync(3)
    assert d.tpdo1() == []                                 # PRE-OPERATIONAL: no PDOs
    d.nmt(NmtCommand.START)
    d.rpdo(cia402.CMD_SHUTDOWN)
    assert d.node.drive_state is SOD                       # held until the SYNC
    d.sync()
    assert d.node.drive_state is READY and DriveState.from_statusword(d.tpdo1()[-1][0]) is READY


def test_target_velocity_is_clipped_to_the_drive_maximum_with_bit_11():
    d = Drive()
    d.enable()
    d.command(cia402.CMD_ENABLE_OPERATION, 2**31 - 1, n=2)
    sw, _ = d.tpdo1()[-1]
    assert sw & cia402.SW_INTERNAL_LIMIT
    assert d.node.plant.command_mm_s == pytest.approx(AXIS.dac.range_v * AXIS.velocity_scale_mm_s_per_v)


def test_missed_rpdos_trip_the_drive_into_fault_and_a_reset_recovers_it():
    d = Drive()
    d.enable()
    d.command(cia402.CMD_ENABLE_OPERATION, int(20 * AXIS.counts_per_mm), n=50)
    d.sync(4)                                               # 4 misses: held, warning bit, no trip
    assert d.node.drive_state is OE and d.tpdo1()[-1][0] & cia402.SW_WARNING
    d.sync()                                                # the 5th: deadline 5 ms
    emcy = d.sent.of(ids.EMCY_BASE)
    assert emcy and struct.unpack("<H", emcy[-1][:2])[0] == 0x8250
    assert d.node.drive_state is DriveState.FAULT_REACTION_ACTIVE
    assert d.upload(0x603F) == 0x8250 and d.upload(0x1001) == 0x11
    d.sync(d.node.ramp_cycles + 1)
    assert d.node.drive_state is DriveState.FAULT
    d.command(cia402.CMD_ENABLE_OPERATION, 10_000, n=3)     # refused while faulted
    assert d.node.drive_state is DriveState.FAULT
    d.command(cia402.CMD_FAULT_RESET)
    assert d.node.drive_state is SOD and d.upload(0x603F) == 0
    assert struct.unpack("<H", d.sent.of(ids.EMCY_BASE)[-1][:2])[0] == 0     # error reset EMCY
    for cw in (cia402.CMD_SHUTDOWN, cia402.CMD_SWITCH_ON, cia402.CMD_ENABLE_OPERATION):
        d.command(cw)
    assert d.node.drive_state is OE


def test_quick_stop_ramps_to_zero_then_switch_on_disabled():
    d = Drive()
    d.enable()
    d.command(cia402.CMD_ENABLE_OPERATION, int(20 * AXIS.counts_per_mm), n=100)
    d.command(cia402.CMD_QUICK_STOP)
    assert d.node.drive_state is DriveState.QUICK_STOP_ACTIVE
    d.command(cia402.CMD_QUICK_STOP, n=d.node.ramp_cycles + 1)
    assert d.node.drive_state is SOD and d.node.plant.command_mm_s == 0.0


def test_remapping_tpdo1_by_sdo_follows_the_cia301_rules():
    d = Drive()
    d.nmt(NmtCommand.START)
    assert abort_code(d.download(0x1800, 1, 0x80000181)) == 0x08000022          # OPERATIONAL: refused
    d.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
    assert abort_code(d.download(0x1A00, 1, 0x606C0020)) == 0x06010000          # PDO still valid
    assert d.download(0x1800, 1, 0x80000181) == ok(0x1800, 1)                   # disable
    assert abort_code(d.download(0x1A00, 1, 0x606C0020)) == 0x06010000          # count not 0 yet
    assert d.download(0x1A00, 0, 0, "<B") == ok(0x1A00, 0)
    assert abort_code(d.download(0x1A00, 1, 0x606C0010)) == 0x06040041          # wrong length
    assert abort_code(d.download(0x1A00, 1, 0x12340020)) == 0x06020000          # no such object
    assert abort_code(d.download(0x1A00, 1, 0x10000020)) == 0x06040041          # not mappable
    assert d.download(0x1A00, 1, 0x606C0020) == ok(0x1A00, 1)
    assert d.download(0x1A00, 2, 0x60410010) == ok(0x1A00, 2)
    assert d.download(0x1A00, 3, 0x60640020) == ok(0x1A00, 3)
    assert abort_code(d.download(0x1A00, 0, 9, "<B")) == 0x06090030             # more than the entries
    assert abort_code(d.download(0x1A00, 0, 3, "<B")) == 0x06040042             # 80 bits
    assert d.download(0x1A00, 3, 0x60610008) == ok(0x1A00, 3)
    assert d.download(0x1A00, 0, 3, "<B") == ok(0x1A00, 0)
    assert abort_code(d.download(0x1A00, 4, 0x60640020)) == 0x06010000
    assert abort_code(d.download(0x1800, 2, 252, "<B")) == 0x06090030           # RTR types: not offered
    assert abort_code(d.download(0x1800, 1, 0x201)) == 0x06090030               # RPDO1's identifier
    assert d.download(0x1800, 1, 0x191) == ok(0x1800, 1)                        # valid again, new id
    assert abort_code(d.download(0x1800, 1, 0x192)) == 0x06090030               # id of a valid PDO
    assert d.upload(0x1A00, 0) == 3 and d.upload(0x1800, 1) == 0x191
    d.nmt(NmtCommand.START)
    d.sync()
    frames = [data for c, data in d.sent if c == 0x191]
    assert len(frames) == 1 and len(frames[0]) == 7
    v, sw, mode = struct.unpack("<iHb", frames[0])
    assert DriveState.from_statusword(sw) is SOD and v == 0 and mode == 0
    assert d.tpdo1() == []                                                      # nothing on the old id


def test_rpdo_mapping_rules_and_route_changes():
    d = Drive()
    before = d.routes_changed
    assert abort_code(d.download(0x1600, 1, 0x60410010)) == 0x06010000          # RPDO1 valid
    assert d.download(0x1400, 1, 0x80000201) == ok(0x1400, 1)
    assert d.download(0x1600, 0, 0, "<B") == ok(0x1600, 0)
    assert abort_code(d.download(0x1600, 1, 0x60410010)) == 0x06040041          # statusword is read-only
    assert d.download(0x1600, 1, 0x60400010) == ok(0x1600, 1)
    assert d.download(0x1600, 2, 0x00050008) == ok(0x1600, 2)                   # dummy byte
    assert d.download(0x1600, 3, 0x60FF0020) == ok(0x1600, 3)
    assert d.download(0x1600, 0, 3, "<B") == ok(0x1600, 0)
    assert d.download(0x1400, 1, 0x301) == ok(0x1400, 1)
    assert d.routes_changed > before and 0x301 in d.node.receive_routes() and RPDO1 not in d.node.receive_routes()
    d.nmt(NmtCommand.START)
    d.download(0x6060, 0, 9, "<b")
    route = d.node.receive_routes()[0x301]
    for cw in (cia402.CMD_SHUTDOWN, cia402.CMD_SWITCH_ON, cia402.CMD_ENABLE_OPERATION):
        route(struct.pack("<HBi", cw, 0, 500), d.t)
        d.sync()
    assert d.node.drive_state is OE and d.node.target_inc_s == 500
    route(b"\x0f\x00", d.t)                                                     # short: malformed, not applied
    assert d.node.malformed == 1


def test_bad_sdo_requests_get_the_right_abort_codes():
    d = Drive()
    assert abort_code(d.download(0x6060, 0, 10, "<b")) == 0x06090030            # CST: no torque loop
    assert abort_code(d.download(0x6060, 0, 4, "<b")) == 0x06090030             # PT: no torque loop
    assert abort_code(d.download(0x6060, 0, 2, "<b")) == 0x06090030             # vl: not offered
    assert abort_code(d.download(0x6041, 0, 0, "<H")) == 0x06010002             # read-only
    assert abort_code(d.download(0x6040, 0, 6, "<I")) == 0x06070010             # wrong size
    assert abort_code(d.download(0x5FFF, 0, 6, "<H")) == 0x06020000             # no object
    assert abort_code(d.download(0x6007, 0, 7, "<h")) == 0x06090030             # no such option
    assert abort_code(d.download(0x1016, 1, 0x01FF0064)) == 0x06090030          # bits 24-31 set
    assert d.download(0x1016, 1, 0x007F0064) == ok(0x1016, 1)
    assert abort_code(d.download(0x1016, 2, 0x007F00C8)) == 0x06040043          # same producer twice


@pytest.mark.parametrize("option, expected", [(1, DriveState.FAULT), (2, SOD), (3, SOD), (0, OE)])
def test_a_lost_master_heartbeat_acts_as_0x6007_says(option, expected):
    d = Drive()
    assert d.download(0x1016, 1, (0x7F << 16) | 100) == ok(0x1016, 1)
    assert d.download(0x6007, 0, option, "<h") == ok(0x6007, 0)
    d.enable()
    d.node.on_heartbeat(0x7F, b"\x05", d.t)
    for _ in range(90):
        d.command(cia402.CMD_ENABLE_OPERATION, 1000)
        d.node.poll(d.t)
    assert d.node.drive_state is OE                        # 90 ms after the heartbeat: fine
    for _ in range(120):
        d.command(cia402.CMD_ENABLE_OPERATION, 1000)
        d.node.poll(d.t)
    codes = [struct.unpack("<H", e[:2])[0] for e in d.sent.of(ids.EMCY_BASE)]
    assert codes.count(0x8130) == 1                        # heartbeat error, once
    assert d.node.drive_state is expected


def test_heartbeat_period_is_writable_and_0_stops_it():
    d = Drive()
    assert d.download(0x1017, 0, 20, "<H") == ok(0x1017, 0)
    d.sent.clear()
    for i in range(101):
        d.node.poll(i * 1e-3)
    assert len(d.sent.of(ids.HEARTBEAT_BASE)) == 5         # every 20 ms over 100 ms
    d.download(0x1017, 0, 0, "<H")
    d.sent.clear()
    for i in range(101, 300):
        d.node.poll(i * 1e-3)
    assert d.sent.of(ids.HEARTBEAT_BASE) == []


def test_fuzzed_sdo_and_pdo_frames_never_crash_the_drive_or_move_it():
    d = Drive()
    d.nmt(NmtCommand.START)
    rng = random.Random(402)
    route = d.node.receive_routes()[RPDO1]
    for i in range(3000):
        frame = bytes(rng.randrange(256) for _ in range(rng.choice((8, 8, 8, 3, 0))))
        d.sdo.on_request(frame, d.t)
        if i % 3 == 0:
            d.sync()
        if i % 7 == 0:
            route(bytes(rng.randrange(256) for _ in range(rng.choice((6, 2, 7)))), d.t)
            d.rpdo(cia402.CMD_DISABLE_VOLTAGE)             # what the master commands: off
    assert d.node.plant.position_mm == 0.0 and d.node.state is NmtState.OPERATIONAL
    assert d.sdo.library_errors == 0
