"""The CiA 402 drive's modes beyond CSV on a simulated clock, byte by byte: profile position with
its set-point handshake, profile velocity, every homing method against the machine's switches and
index pulse, interpolated and cyclic synchronous position with the drive's own position loop,
limit switches, software limits, the following error fault, quick stop options, and the abort
codes of bad writes. Known answers: the trapezoid's duration, CSP's steady ramp error
v (1 - ff V(1)) / (K_p V(1)) of the loop of eq. (1), the index pulse and switch positions."""

import math
import random
import struct

import pytest

from driver.protocol import cia402, ids
from driver.protocol.cia402 import DriveState
from driver.protocol.ids import NmtCommand
from emulator.drive402 import position_gain_for
from driver.protocol.homing import METHODS
from machine.errors import MachineError
from machine.model import load_machine
from machine.overrides import with_overrides
from tests.emulator.test_drive402 import AXIS, M, OE, SOD, Drive, abort_code, ok

CPM = AXIS.counts_per_mm
SDO_TX = ids.SDO_TX_BASE + 1
EMCY = ids.EMCY_BASE + 1 if hasattr(ids, "EMCY_BASE") else 0x81


def s32(v):
    return struct.unpack("<i", struct.pack("<I", v))[0]


class Modes(Drive):
    def enable(self, mode):
        self.nmt(NmtCommand.START)
        assert self.download(0x6060, 0, mode, "<b") == ok(0x6060, 0)
        for cw in (cia402.CMD_SHUTDOWN, cia402.CMD_SWITCH_ON, cia402.CMD_ENABLE_OPERATION):
            self.control(cw)
            self.sync()
        assert self.node.drive_state is OE

    def control(self, cw):
        assert self.download(0x6040, 0, cw, "<H") == ok(0x6040, 0)

    def write(self, index, value, sub=0, fmt="<i"):
        assert self.download(index, sub, value, fmt) == ok(index, sub), f"0x{index:04X}"

    def status(self):
        return self.upload(0x6041)

    def position(self):
        return s32(self.upload(0x6064))

    def run_until(self, done, limit=30000):
        for n in range(1, limit + 1):
            self.sync()
            if done():
                return n
        raise AssertionError(f"not done in {limit} SYNCs: statusword 0x{self.status():04X}")


def emcy_codes(d):
    return [struct.unpack("<H", f[:2])[0] for c, f in d.sent if c == 0x80 + 1]


# -- profile position ---------------------------------------------------------------------------
def test_pp_moves_to_the_target_in_the_trapezoids_time_with_the_set_point_handshake():
    d = Modes()
    d.enable(1)
    v, a = 20.0 * CPM, 400.0 * CPM                                      # 20 mm/s, 400 mm/s^2
    d.write(0x6081, int(v), fmt="<I")
    d.write(0x6083, int(a), fmt="<I")
    d.write(0x6084, int(a), fmt="<I")
    d.write(0x607A, int(10 * CPM))
    assert not d.status() & cia402.SW_SET_POINT_ACKNOWLEDGE
    d.control(0x1F)                                                     # bit 4: new set-point
    assert d.status() & cia402.SW_SET_POINT_ACKNOWLEDGE                 # taken over at once
    d.control(0x0F)
    assert not d.status() & cia402.SW_SET_POINT_ACKNOWLEDGE             # handshake closed
    n = d.run_until(lambda: d.node.motion.active is False)
    expected = (10 * CPM) / v + v / a                                   # cruise + one ramp (s)
    assert n * M.period_s == pytest.approx(expected, abs=0.01)
    d.run_until(lambda: d.status() & cia402.SW_TARGET_REACHED)
    assert abs(d.position() - 10 * CPM) <= d.upload(0x6067)             # within the position window
    d.sync(300)                                                         # settled (no friction, no offset here)
    assert d.node.plant.position_mm == pytest.approx(10.0, abs=0.001)


def test_pp_relative_buffered_and_immediate_set_points():
    d = Modes()
    d.enable(1)
    d.write(0x607A, int(2 * CPM))
    d.control(0x1F), d.control(0x0F)
    d.run_until(lambda: d.status() & cia402.SW_TARGET_REACHED)
    d.write(0x607A, int(1 * CPM))
    d.control(0x5F), d.control(0x4F)                                    # bit 6: relative to the last target
    d.run_until(lambda: d.status() & cia402.SW_TARGET_REACHED)
    assert abs(d.position() - 3 * CPM) <= d.upload(0x6067)
    # single set-point mode: a second set-point waits for the first; bit 12 stays while it is buffered
    d.write(0x607A, int(8 * CPM))
    d.control(0x1F), d.control(0x0F)
    d.sync(20)
    d.write(0x607A, int(5 * CPM))
    d.control(0x1F), d.control(0x0F)
    assert d.status() & cia402.SW_SET_POINT_ACKNOWLEDGE
    peak = 0
    for _ in range(3000):
        d.sync()
        peak = max(peak, d.position())
    assert peak >= 8 * CPM - d.upload(0x6067) and abs(d.position() - 5 * CPM) <= d.upload(0x6067)
    assert not d.status() & cia402.SW_SET_POINT_ACKNOWLEDGE
    # change set immediately (bit 5): the new target replaces the one in progress
    d.write(0x607A, int(9 * CPM))
    d.control(0x1F), d.control(0x0F)
    d.sync(20)
    d.write(0x607A, int(6 * CPM))
    d.control(0x3F), d.control(0x2F)
    peak = 0
    for _ in range(3000):
        d.sync()
        peak = max(peak, d.position())
    assert peak < 7 * CPM and abs(d.position() - 6 * CPM) <= d.upload(0x6067)


def test_pp_halt_stops_on_the_deceleration_and_the_move_goes_on_after_it():
    d = Modes()
    d.enable(1)
    d.write(0x607A, int(20 * CPM))
    d.control(0x1F), d.control(0x0F)
    d.sync(300)
    d.control(0x10F)                                                    # halt
    n = d.run_until(lambda: d.node.motion.v_demand == 0.0)
    assert n * M.period_s == pytest.approx(d.upload(0x6081) / d.upload(0x6084), abs=0.003)
    d.sync(20)
    assert d.status() & cia402.SW_TARGET_REACHED and d.position() < 20 * CPM - 1000
    d.control(0x0F)
    d.run_until(lambda: d.status() & cia402.SW_TARGET_REACHED)
    assert abs(d.position() - 20 * CPM) <= d.upload(0x6067)


def test_pp_targets_beyond_the_software_limit_and_speeds_beyond_0x607f_are_clipped_with_bit_11():
    d = Modes()
    d.enable(1)
    d.write(0x607D, int(4 * CPM), sub=2)
    d.write(0x607F, int(10 * CPM), fmt="<I")
    d.write(0x6081, int(50 * CPM), fmt="<I")
    d.write(0x607A, int(30 * CPM))
    d.control(0x1F), d.control(0x0F)
    d.sync()
    assert d.status() & cia402.SW_INTERNAL_LIMIT
    top = 0.0
    for _ in range(1500):
        d.sync()
        top = max(top, abs(d.node.motion.v_demand))
    assert top == pytest.approx(10 * CPM)                               # 0x607F, not 0x6081
    assert abs(d.position() - 4 * CPM) <= d.upload(0x6067)


# -- profile velocity ---------------------------------------------------------------------------
def test_pv_ramps_to_the_target_velocity_and_reports_reached_and_speed_zero():
    d = Modes()
    d.enable(3)
    d.sync(20)
    assert d.status() & cia402.SW_SPEED_ZERO
    d.write(0x6083, int(100 * CPM), fmt="<I")
    d.write(0x60FF, int(10 * CPM))
    n = d.run_until(lambda: d.node.motion.v_demand == 10 * CPM)
    assert n * M.period_s == pytest.approx(0.1, abs=0.002)              # 10 mm/s at 100 mm/s^2
    d.run_until(lambda: d.status() & cia402.SW_TARGET_REACHED)
    assert not d.status() & cia402.SW_SPEED_ZERO
    d.sync(200)
    assert s32(d.upload(0x606C)) == pytest.approx(10 * CPM, rel=0.02)   # held
    d.write(0x60FF, 0)
    d.run_until(lambda: d.status() & cia402.SW_SPEED_ZERO)


# -- homing -----------------------------------------------------------------------------------------
SW = AXIS.emulation.switches
FIRST_INDEX_ABOVE = lambda x: SW.index_offset_mm + math.floor((x - SW.index_offset_mm) / SW.index_pitch_mm + 1) * SW.index_pitch_mm
FIRST_INDEX_BELOW = lambda x: SW.index_offset_mm + math.ceil((x - SW.index_offset_mm) / SW.index_pitch_mm - 1) * SW.index_pitch_mm
NEG, POS = SW.negative_limit_mm, SW.positive_limit_mm
# the machine's home switch is a negative one (active below -95 mm); a positive one at +20 mm for 3, 4, 19, 20
HOMES = [
    (1, "negative", FIRST_INDEX_ABOVE(NEG)), (2, "negative", FIRST_INDEX_BELOW(POS)),
    (3, "positive", FIRST_INDEX_BELOW(20.0)), (4, "positive", FIRST_INDEX_ABOVE(20.0)),
    (5, "negative", FIRST_INDEX_ABOVE(-95.0)), (6, "negative", FIRST_INDEX_BELOW(-95.0)),
    (17, "negative", NEG), (18, "negative", POS), (19, "positive", 20.0), (20, "positive", 20.0),
    (21, "negative", -95.0), (22, "negative", -95.0),
    (33, "negative", FIRST_INDEX_BELOW(0.0)), (34, "negative", FIRST_INDEX_ABOVE(0.0)),
    (35, "negative", 0.0), (37, "negative", 0.0),
]


def homing_drive(side, start_mm=0.0):
    edge = 20.0 if side == "positive" else -95.0
    machine = with_overrides(M, {"axes.x.emulator.home_switch_side": side, "axes.x.emulator.home_switch_mm": edge})
    d = Modes(machine)
    d.enable(6)
    d.write(0x6099, int(100 * CPM), sub=1, fmt="<I")
    d.write(0x6099, int(2 * CPM), sub=2, fmt="<I")
    d.write(0x607C, 1234)
    return d


@pytest.mark.parametrize("method, side, home_mm", HOMES)
def test_every_homing_method_finds_its_home_and_the_home_reads_the_offset(method, side, home_mm):
    d = homing_drive(side)
    d.write(0x6098, method, fmt="<b")
    assert d.status() & 0x3400 == 0x0400                                # not started
    d.control(0x1F)
    d.sync()
    moving = method not in (35, 37)
    if moving:
        assert d.status() & 0x3400 == 0x0000                            # in progress
    n = d.run_until(lambda: d.status() & 0x3400 in (0x1400, 0x2000, 0x2400), limit=20000)
    assert d.status() & 0x3400 == 0x1400                                # attained, target reached
    latch_mm = d.node.motion.homing_latch / CPM
    resolution = 0.5 / CPM if method < 17 or method in (33, 34) else 2.0 * M.period_s + 1 / CPM
    assert latch_mm == pytest.approx(home_mm, abs=resolution)
    # the home position reads the home offset: where the axis stands is that plus how far it ran on
    past = d.node.plant.count - d.node.motion.homing_latch
    assert d.position() == 1234 + past and abs(past) < 0.01 * CPM
    travelled = abs(home_mm) / 100.0                                    # at least the travel at the search speed
    assert (n * M.period_s >= 0.8 * travelled) if moving else n == 1


def test_homing_against_a_missing_switch_ends_in_a_homing_error_at_the_limit():
    d = homing_drive("negative")
    d.write(0x6098, 19, fmt="<b")                                       # a positive home switch: there is none
    d.control(0x1F)
    d.run_until(lambda: d.status() & 0x3400 == 0x2400, limit=20000)     # error, at rest
    assert d.node.inputs.inputs & 0x2 and d.node.drive_state is OE     # on the positive limit, no quick stop


def test_homing_is_interrupted_by_halt_and_a_boot_forgets_it():
    d = homing_drive("negative")
    d.write(0x6098, 21, fmt="<b")
    d.control(0x1F)
    d.sync(100)
    d.control(0x11F)
    d.sync()
    assert d.status() & 0x3400 == 0x0000 or d.status() & 0x3400 == 0x0400
    d.run_until(lambda: d.node.motion.v_demand == 0.0)
    assert d.status() & 0x3400 == 0x0400                                # interrupted
    d.write(0x6098, 37, fmt="<b")
    d.control(0x0F), d.control(0x1F)
    d.sync()
    assert d.status() & 0x3400 == 0x1400 and d.node.motion.homed
    d.nmt(NmtCommand.RESET_NODE)
    d.write(0x6060, 6, fmt="<b")
    assert not d.node.motion.homed and d.upload(0x6041) & 0x3400 == 0x0400 and d.position() == d.node.plant.count


# -- interpolated and cyclic synchronous position --------------------------------------------------
def remap_rpdo1(d, objects):
    d.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
    d.download(0x1400, 1, 0x80000000 | (ids.RPDO1_BASE + 1))
    d.download(0x1600, 0, 0, "<B")
    for k, (index, sub, bits) in enumerate(objects, start=1):
        assert d.download(0x1600, k, (index << 16) | (sub << 8) | bits) == ok(0x1600, k)
    d.download(0x1600, 0, len(objects), "<B")
    d.download(0x1400, 1, ids.RPDO1_BASE + 1)


def rpdo(d, fmt, *values):
    d.node.receive_routes()[ids.RPDO1_BASE + 1](struct.pack(fmt, *values), d.t)


def test_ip_follows_its_data_records_interpolated_over_the_period():
    d = Modes()
    d.write(0x60C2, 2, sub=1, fmt="<B")                                 # 2 ms: two SYNCs per record
    remap_rpdo1(d, [(0x6040, 0, 16), (0x60C1, 1, 32)])
    d.enable(7)
    assert not d.status() & cia402.SW_IP_ACTIVE
    demands = []
    for k in range(1, 201):
        rpdo(d, "<Hi", 0x1F, 40 * k)                                    # a ramp: 40 inc per 2 ms = 10 mm/s
        d.sync()
        demands.append(s32(d.upload(0x6062)))                           # half way through the period
        d.sync()
        demands.append(s32(d.upload(0x6062)))                           # at the record
    assert d.status() & cia402.SW_IP_ACTIVE
    assert demands[:4] == [20, 40, 60, 80] and demands[-1] == 40 * 200
    assert d.node.plant.velocity_mm_s == pytest.approx(10.0, rel=0.01)
    assert abs(s32(d.upload(0x60F4))) < 0.05 * CPM
    for _ in range(300):                                                # bit 4 off: interpolation stops, holds
        rpdo(d, "<Hi", 0x0F, 0)                                         # (RPDO1 has a 5 ms deadline)
        d.sync()
    assert not d.status() & cia402.SW_IP_ACTIVE and s32(d.upload(0x6062)) == 40 * 200
    assert d.node.plant.position_mm == pytest.approx(4.0, abs=0.005)


def csp_ramp(machine, speed_mm_s, n, ff=None):
    d = Modes(machine)
    remap_rpdo1(d, [(0x6040, 0, 16), (0x607A, 0, 32)])
    if ff is not None:
        d.write(0x2111, ff, fmt="<f")
    d.enable(8)
    step = speed_mm_s * CPM * M.period_s
    errors = []
    for k in range(n):
        rpdo(d, "<Hi", 0x0F, int(round(step * k)))
        d.sync()
        errors.append(s32(d.upload(0x60F4)))
    return d, errors


@pytest.mark.parametrize("ff", [1.0, 0.0])
def test_csp_following_error_is_the_drive_loops_known_answer(ff):
    """Steady ramp error of the P loop over V with feedforward ff. The loop sees the count of the last
    SYNC: p_d(k) - p(k-1) = v (1 - ff V(1)) / (K_p V(1)); 0x60F4 is the error at one instant,
    p_d(k) - p(k), one period's travel v T less."""
    d, errors = csp_ramp(M, 20.0, 1500, ff)
    v1 = sum(AXIS.velocity_num) / sum(AXIS.velocity_den)
    kp = AXIS.emulation.drive.position_gain_per_s
    v = 20.0 * CPM
    expected = v * (1 - ff * v1) / (kp * v1) - v * M.period_s
    assert sum(errors[-200:]) / 200 == pytest.approx(expected, rel=0.01, abs=1.0)
    assert expected > 40                                                # the loop's lag is visible


def test_a_machine_file_without_the_gain_gets_case_as_rule():
    machine = load_machine()
    spec = machine.axes[0]
    assert position_gain_for(spec, machine.period_s) == pytest.approx(66.8435, rel=1e-4)   # design's exact_gain


def test_every_mode_keeps_the_timing_contract_a_target_at_sync_k_acts_at_k_plus_1():
    for mode, obj, value in ((8, (0x607A, 0, 32), 200), (7, (0x60C1, 1, 32), 200), (3, (0x60FF, 0, 32), 2000),
                             (9, (0x60FF, 0, 32), 2000), (1, (0x607A, 0, 32), 2000)):
        d = Modes()
        remap_rpdo1(d, [(0x6040, 0, 16), obj])
        d.enable(mode)
        base = 0x0F if mode != 7 else 0x1F
        rpdo(d, "<Hi", base, 0)
        d.sync(5)
        assert d.node.plant.command_mm_s == pytest.approx(0.0, abs=1e-9), mode
        rpdo(d, "<Hi", base | (0x10 if mode == 1 else 0), value)        # during cycle k-1 ...
        assert d.node.plant.command_mm_s == pytest.approx(0.0, abs=1e-9), mode
        d.sync()                                                        # ... acts at SYNC k
        assert abs(d.node.plant.command_mm_s) > 1e-6, mode


# -- the machine around the drive --------------------------------------------------------------------
def test_a_limit_switch_inside_a_pp_move_stops_the_axis_with_bit_11_and_an_emcy():
    d = Modes()
    d.enable(1)
    d.write(0x6081, int(50 * CPM), fmt="<I")
    d.write(0x607A, int((POS + 10) * CPM))
    d.control(0x1F), d.control(0x0F)
    d.run_until(lambda: d.node.drive_state is not OE, limit=10000)
    assert 0x8612 in emcy_codes(d)
    d.sync(100)
    assert d.node.drive_state is SOD and d.status() & cia402.SW_INTERNAL_LIMIT and d.upload(0x60FD) & 0x2
    stopped = d.node.plant.position_mm
    assert POS <= stopped < POS + 1.0
    d.write(0x6060, 1, fmt="<b")
    for cw in (6, 7, 15):
        d.control(cw)
        d.sync()
    d.write(0x607A, int((POS + 5) * CPM))                               # further in: refused
    d.control(0x1F), d.control(0x0F)
    d.sync(500)
    assert d.node.plant.position_mm <= stopped + 0.01 and d.status() & cia402.SW_INTERNAL_LIMIT
    d.write(0x607A, int((POS - 5) * CPM))                               # out of it: followed
    d.control(0x1F), d.control(0x0F)
    d.run_until(lambda: d.status() & cia402.SW_TARGET_REACHED, limit=5000)
    assert d.node.plant.position_mm == pytest.approx(POS - 5, abs=0.01) and not d.upload(0x60FD) & 0x3


def test_a_following_error_beyond_the_window_faults_with_emcy_8611():
    d = Modes()
    d.enable(1)
    d.write(0x6065, 20, fmt="<I")                                       # 10 um
    d.write(0x6081, int(50 * CPM), fmt="<I")
    d.write(0x607A, int(10 * CPM))
    d.control(0x1F), d.control(0x0F)
    d.run_until(lambda: d.node.drive_state is DriveState.FAULT, limit=2000)
    assert d.upload(0x603F) == 0x8611 and 0x8611 in emcy_codes(d)
    assert d.status() & cia402.SW_FOLLOWING_ERROR


@pytest.mark.parametrize("option, final", [(2, SOD), (6, DriveState.QUICK_STOP_ACTIVE), (1, SOD),
                                           (5, DriveState.QUICK_STOP_ACTIVE), (0, SOD)])
def test_quick_stop_as_0x605a_says(option, final):
    d = Modes()
    d.enable(3)
    d.write(0x605A, option, fmt="<h")
    d.write(0x60FF, int(20 * CPM))
    d.sync(300)
    d.control(cia402.CMD_QUICK_STOP)
    d.sync(300)
    assert d.node.drive_state is final and abs(d.node.plant.velocity_mm_s) < 0.05
    if final is DriveState.QUICK_STOP_ACTIVE:
        d.control(cia402.CMD_ENABLE_OPERATION)                          # transition 16
        assert d.node.drive_state is OE


# -- bad input ----------------------------------------------------------------------------------------
def test_bad_writes_get_their_standard_abort_codes():
    d = Modes()
    top = d.upload(0x6080)
    assert abort_code(d.download(0x607F, 0, top + 1)) == 0x06090031                 # above 0x6080
    assert abort_code(d.download(0x6083, 0, 0)) == 0x06090032                       # zero acceleration
    assert abort_code(d.download(0x6086, 0, 1, "<h")) == 0x06090031                 # no S-curve
    assert abort_code(d.download(0x60C0, 0, -1, "<h")) == 0x06090032                # linear only
    assert abort_code(d.download(0x6098, 0, 7, "<b")) == 0x06090030                 # method not implemented
    assert abort_code(d.download(0x6098, 0, -1, "<b")) == 0x06090030
    assert abort_code(d.download(0x605A, 0, 3, "<h")) == 0x06090030                 # no such option
    assert abort_code(d.download(0x60C2, 2, -4, "<b")) == 0x06090030                # 0.1 ms: not whole SYNCs
    assert abort_code(d.download(0x2110, 0, struct.unpack("<I", struct.pack("<f", 0.0))[0])) == 0x06090030
    assert abort_code(d.download(0x60F4, 0, 0)) == 0x06010002                       # read-only
    d.nmt(NmtCommand.ENTER_PRE_OPERATIONAL)
    d.download(0x1400, 1, 0x80000000 | (ids.RPDO1_BASE + 1))
    d.download(0x1600, 0, 0, "<B")
    assert abort_code(d.download(0x1600, 1, 0x60980008)) == 0x06040041              # homing method: not mappable
    assert abort_code(d.download(0x1600, 1, 0x60F40020)) == 0x06040041              # read-only into an RPDO
    assert d.download(0x1600, 1, 0x607A0020) == ok(0x1600, 1)


def test_fuzzed_writes_of_the_drives_objects_never_crash_it_or_move_it():
    d = Modes()
    d.nmt(NmtCommand.START)
    rng = random.Random(4021)
    objects = [(i, s) for i in d.node.dictionary if i >= 0x2000 and i != 0x6040
               for s in ([0] if not hasattr(d.node.dictionary[i], "subindices") else list(d.node.dictionary[i].subindices))]
    for i in range(4000):
        index, sub = rng.choice(objects)
        size = rng.choice((1, 2, 4))
        frame = struct.pack("<BHB", 0x23 | ((4 - size) << 2), index, sub) + bytes(rng.randrange(256) for _ in range(4))
        d.sdo.on_request(frame, d.t)
        if i % 5 == 0:
            d.sync()
            d.control(cia402.CMD_DISABLE_VOLTAGE)                       # what the master commands: off
    assert d.node.plant.position_mm == 0.0 and d.sdo.library_errors == 0


def test_fuzzed_rpdos_of_modes_and_targets_never_crash_the_drive_or_move_it():
    """RPDO1 remapped to modes of operation + target position + a 16-bit dummy entry: random frames
    (of every length) give modes, targets or malformed-frame EMCYs, never motion: no controlword came."""
    d = Modes()
    remap_rpdo1(d, [(0x6060, 0, 8), (0x607A, 0, 32), (0x0006, 0, 16)])
    d.nmt(NmtCommand.START)
    rng = random.Random(4022)
    route = d.node.receive_routes()[ids.RPDO1_BASE + 1]
    modes = set()
    for i in range(3000):
        route(bytes(rng.randrange(256) for _ in range(rng.choice((7, 7, 7, 3, 8)))), d.t)
        modes.add(d.node.mode)
        if i % 2 == 0:
            d.sync()
    assert len(modes) >= 5 and d.node.malformed > 0                    # modes were taken, bad ones refused
    assert d.node.plant.position_mm == 0.0 and d.node.drive_state is SOD


@pytest.mark.parametrize("edit, field", [
    ({"axes.x.emulator.positive_limit_mm": 250.0}, "positive_limit_mm"),        # beyond the travel (200)
    ({"axes.x.emulator.negative_limit_mm": 5.0}, "negative_limit_mm"),          # on the wrong side of 0
    ({"axes.x.emulator.home_switch_mm": 110.0}, "home_switch_mm"),               # beyond the positive limit
    ({"axes.x.emulator.home_switch_side": "up"}, "home_switch_side"),
    ({"axes.x.emulator.index_offset_mm": 5.0}, "index_offset_mm"),               # not inside one pitch
    ({"axes.x.emulator.drive_position_gain_per_s": 0.0}, "drive_position_gain_per_s"),
])
def test_switches_outside_the_travel_or_out_of_order_get_one_error_line(edit, field):
    with pytest.raises(MachineError) as e:
        with_overrides(load_machine(), edit)
    text = str(e.value)
    assert "\n" not in text and f"axes.x.emulator.{field}" in text
