"""python canopen's ``BaseNode402``, unmodified, as the master of the emulated drives in every mode
(a real `motioncard emulate --profile cia402` process, on the local bus; in vcan-vm, test_canopen_cia402
runs BaseNode402 over vcan0, as this takes minutes there):
homing with method 37 and with a home switch method, profile position (absolute, relative, change
immediately), profile velocity, interpolated position, cyclic synchronous position with its
following error compared with the same drive stepped in this process, a limit switch and a
software limit inside PP moves, a following error fault, and torque modes refused.

The machine file is the packaged dyna1007 with its switches moved close to the power-on position
(+-8 mm limits, the home switch at -5 mm), so that every search takes a second, not minutes, at the
master's SYNC period."""

import struct
import time
from pathlib import Path

import canopen
import pytest

from driver import protocol
from driver.protocol import cia402, ids
from driver.protocol.dictionary import dictionary
from emulator.drive402 import Cia402Node
from machine.model import default_machine_path, parse_machine
from machine.toml_edit import edited_text
from tests.emulator.test_node import Sent
from tests.helpers import wait_until

from .conftest import EmulatorProcess, add_base_node_402s, local_bus_only

pytestmark = [pytest.mark.integration]

EDS = str(Path(protocol.__file__).parent / "data" / "cia402.eds")
SLOW = 30.0
PACE = {"sync_s": 0.01}          # the master's SYNC period; 50 ms in the vcan guest (fixture), where
                                 # the emulator, the library's threads and the test share one slow vCPU
NEAR = {"axes.x.emulator.negative_limit_mm": -8.0, "axes.x.emulator.positive_limit_mm": 8.0,
        "axes.x.emulator.home_switch_mm": -5.0}
TEXT = edited_text(default_machine_path().read_text(), {**NEAR, "axes.x.profile": "cia402", "axes.y.profile": "cia402"})
MACHINE = parse_machine(TEXT)
CPM = MACHINE.axes[0].counts_per_mm
# the x servo pack's analog command offset (88 mV = 2.2 mm/s) held by the drive's P loop: its static error
STATIC_COUNTS = (MACHINE.axes[0].emulation.velocity_command_offset_v * MACHINE.axes[0].velocity_scale_mm_s_per_v
                 / MACHINE.axes[0].emulation.drive.position_gain_per_s * CPM)


@pytest.fixture
def drives(bus_config, tmp_path):
    PACE["sync_s"] = 0.05 if bus_config["interface"] == "socketcan" else 0.01
    path = tmp_path / "near-switches.toml"
    path.write_text(TEXT)
    emulator = EmulatorProcess(bus_config, "--sync-timeout-ms", "10000", machine=str(path))
    network = canopen.Network()
    network.connect(**bus_config)
    try:
        nodes = add_base_node_402s(network, EDS, SLOW)
        network.subscribe(ids.TPDO1_BASE + 2, lambda can_id, data, ts: TICKS.__setitem__(0, TICKS[0] + 1))
        yield network, nodes
    finally:
        for node in network.values():
            if node.rpdo[1].period:
                node.rpdo[1].stop()
        network.sync.stop()
        network.disconnect()
        code, err = emulator.terminate()
        assert code == 0, err


def configure(node, target_object, tpdo2=None, cyclic=False):
    """RPDO1 = controlword + ``target_object``, no deadline: sent by the master when the controlword
    is set and applied at once (the library's ``homing()`` and state changes expect a controlword to
    act before the next TPDO), or ``cyclic``: applied at SYNC, sent every SYNC period (CSP)."""
    node.nmt.state = "PRE-OPERATIONAL"
    node.tpdo.read()
    node.rpdo.read()
    node.rpdo[1].clear()
    node.rpdo[1].add_variable(0x6040)
    node.rpdo[1].add_variable(*target_object)
    node.rpdo[1].trans_type = 1 if cyclic else 255
    node.rpdo[1].event_timer = 0
    node.rpdo[1].enabled = True
    if tpdo2:
        node.tpdo[2].clear()
        for obj in tpdo2:
            node.tpdo[2].add_variable(obj)
        node.tpdo[2].trans_type = 1
        node.tpdo[2].enabled = True
    node.tpdo.save()
    node.rpdo.save()
    node.nmt.state = "OPERATIONAL"
    node.setup_402_state_machine(read_pdos=False)
    node.rpdo[1]["Controlword"].raw = 0
    if cyclic:
        node.rpdo[1].start(PACE["sync_s"])


def wait_for(predicate, what, timeout=None):
    """``timeout`` (s) defaults to SLOW at a 10 ms SYNC, longer in proportion at a slower one."""
    wait_until(predicate, timeout or SLOW * PACE["sync_s"] / 0.01, what, PACE["sync_s"])


TICKS = [0]                                                                # node 2's TPDO1s: one per SYNC


def settle(syncs=4):
    """``syncs`` SYNCs have passed (counted by node 2's TPDO1s, on every SYNC, so a slow guest waits
    longer): a command has been applied and the drive has moved on."""
    start = TICKS[0]
    wait_for(lambda: TICKS[0] - start >= syncs, f"{syncs} SYNCs")


def statusword(node):
    return node.check_statusword()                                         # a TPDO1 received from now on


def command(node, control):
    node.controlword = control                                             # sends RPDO1, with its target
    settle()


def set_point(node, target, control=0x1F):
    """The PP handshake: target and bit 4 in RPDO1, wait for bit 12, clear bit 4, wait for it to clear."""
    command(node, control & ~0x10)
    node.rpdo[1]["Target position"].raw = int(target)
    command(node, control)
    wait_for(lambda: statusword(node) & cia402.SW_SET_POINT_ACKNOWLEDGE, "set-point acknowledge")
    command(node, control & ~0x10)
    wait_for(lambda: not statusword(node) & cia402.SW_SET_POINT_ACKNOWLEDGE, "acknowledge cleared")


def home(node):
    """``BaseNode402.homing()``, once more if it reports "not started": it takes the answer from the
    second TPDO after its command, and in the slow vcan guest that can still be one the drive sent
    before the command arrived. A second call sends the same controlword (no new edge, no new start)
    and so only succeeds if the first start did; a homing error fails both."""
    return node.homing(timeout=4 * SLOW) or node.homing(timeout=4 * SLOW)


def reached(node):
    wait_for(lambda: statusword(node) & cia402.SW_TARGET_REACHED, "target reached")
    return node.sdo[0x6064].raw


@local_bus_only
def test_base_node_402_homes_positions_jogs_and_interpolates_the_emulated_drives(drives):
    network, (x, y) = drives
    configure(x, (0x607A, 0))                                              # by SDO, before any SYNC
    configure(y, (0x607A, 0), tpdo2=(0x6062, 0x60F4), cyclic=True)
    network.sync.start(PACE["sync_s"])

    # -- homing: the negative home switch (method 21) at -5 mm, then method 37 where the axis stands
    x.sdo[0x6098].raw = 21
    x.sdo[0x6099][1].raw = int(20 * CPM)
    x.sdo[0x6099][2].raw = int(2 * CPM)
    x.sdo[0x607C].raw = 5000
    assert home(x) and x.is_homed()
    assert abs(x.sdo[0x6064].raw - 5000) <= 2 * STATIC_COUNTS + 0.05 * CPM      # home reads the offset
    assert x.sdo[0x6063].raw == pytest.approx(-5.0 * CPM, abs=0.1 * CPM)        # the plant went to the switch
    x.sdo[0x6098].raw = 37
    x.sdo[0x607C].raw = 1000
    command(x, 0x0F)                                                       # bit 4 low before the new start
    assert home(x) and x.is_homed()
    assert abs(x.sdo[0x6064].raw - 1000) <= STATIC_COUNTS + 5

    # -- profile position: absolute, relative, change set immediately (user units: 1000 = home)
    command(x, 0x0F)
    x.op_mode = "PROFILED POSITION"
    x.state = "OPERATION ENABLED"
    x.sdo[0x6081].raw = int(50 * CPM)
    window = x.sdo[0x6067].raw
    set_point(x, 1000 + 2 * CPM, 0x1F)
    assert abs(reached(x) - (1000 + 2 * CPM)) <= window
    set_point(x, 1 * CPM, 0x5F)                                            # relative: +1 mm
    assert abs(reached(x) - (1000 + 3 * CPM)) <= window
    x.sdo[0x6081].raw = int(5 * CPM)
    set_point(x, 1000 + 6 * CPM, 0x1F)
    settle(20)
    x.sdo[0x6081].raw = int(50 * CPM)                                      # back at 50 mm/s
    set_point(x, 1000, 0x3F)                                               # bit 5: at once, back to home
    peak = max(x.sdo[0x6064].raw for _ in range(5))
    assert abs(reached(x) - 1000) <= window and peak < 1000 + 4 * CPM             # from +3 mm, never on to +6 mm

    # -- a software limit clips the target, bit 11
    x.sdo[0x607D][2].raw = 1000 + 4 * CPM
    set_point(x, 1000 + 6 * CPM, 0x1F)
    assert abs(reached(x) - (1000 + 4 * CPM)) <= window
    x.sdo[0x607D][2].raw = 2**31 - 1

    # -- profile velocity: reaches and holds 0x60FF
    x.op_mode = "PROFILED VELOCITY"
    x.state = "OPERATION ENABLED"
    x.sdo[0x60FF].raw = int(-2 * CPM)
    settle()
    wait_for(lambda: statusword(x) & cia402.SW_TARGET_REACHED, "velocity reached")
    for _ in range(5):
        assert abs(struct.unpack("<i", struct.pack("<i", x.sdo[0x606C].raw))[0] + 2 * CPM) <= x.sdo[0x606D].raw
        settle(10)
    x.sdo[0x60FF].raw = 0
    settle()
    wait_for(lambda: statusword(x) & cia402.SW_SPEED_ZERO, "speed zero")

    # -- a limit switch inside a PP move: stop, bit 11, EMCY 0x8612 (the switch is 8 mm from power-on)
    x.op_mode = "PROFILED POSITION"
    x.state = "OPERATION ENABLED"
    x.emcy.reset()
    command(x, 0x0F)
    x.rpdo[1]["Target position"].raw = int(1000 + 20 * CPM)
    command(x, 0x1F)
    assert x.emcy.wait(0x8612, SLOW) is not None
    settle()
    wait_for(lambda: statusword(x) & cia402.SW_INTERNAL_LIMIT and x.state == "SWITCH ON DISABLED", "limit stop")
    assert x.sdo[0x60FD].raw & 0x2 and 8 * CPM <= x.sdo[0x6063].raw < 9 * CPM
    command(x, 0x0F)
    x.state = "OPERATION ENABLED"
    set_point(x, 1000, 0x1F)                                               # out of the switch: followed
    assert abs(reached(x) - 1000) <= window and not x.sdo[0x60FD].raw & 0x3

    # -- a following error beyond the window faults: EMCY 0x8611
    x.sdo[0x6065].raw = 20
    x.emcy.reset()
    command(x, 0x0F)
    x.rpdo[1]["Target position"].raw = int(1000 + 3 * CPM)
    x.controlword = 0x1F                                                   # the drive faults within SYNCs
    assert x.emcy.wait(0x8611, SLOW) is not None
    wait_for(lambda: x.is_faulted(), "fault")
    assert x.sdo[0x603F].raw == 0x8611 and x.statusword & cia402.SW_FOLLOWING_ERROR
    x.sdo[0x6065].raw = 0xFFFFFFFF
    x.reset_from_fault()
    wait_for(lambda: x.state == "OPERATION ENABLED", "enabled after the fault reset")

    # -- torque modes are refused: by the library (0x6502) and by the drive (abort code)
    with pytest.raises(TypeError):
        x.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
    with pytest.raises(canopen.SdoAbortedError) as e:
        x.sdo[0x6060].raw = 4
    assert e.value.code == 0x06090030

    # -- interpolated position: data records by SDO, interpolation enabled by bit 4
    x.op_mode = "INTERPOLATED POSITION"
    x.state = "OPERATION ENABLED"
    here = x.sdo[0x6064].raw
    x.sdo[0x60C1][1].raw = here
    command(x, 0x1F)
    wait_for(lambda: statusword(x) & cia402.SW_IP_ACTIVE, "interpolation active")
    demands = []
    for k in range(1, 41):
        x.sdo[0x60C1][1].raw = here + 25 * k
        demands.append(x.sdo[0x6062].raw)
    settle(300)                                                            # 300 ms of plant time: settled, friction creep too
    assert demands == sorted(demands) and x.sdo[0x6062].raw == here + 1000
    assert abs(x.sdo[0x6064].raw - (here + 1000)) <= STATIC_COUNTS + 10
    x.controlword = 0x0F

    _csp_follows_a_ramp_with_the_plants_following_error(network, y)


def _csp_follows_a_ramp_with_the_plants_following_error(network, y):
    """CSP on y: the master streams a ramp in RPDO1; TPDO2 reports each SYNC's demand and following
    error. The same drive stepped here with the demands it reported gives the same errors."""
    seen = []                                                              # TPDO1 then TPDO2 of each SYNC, in order
    for cob in (ids.TPDO1_BASE + y.id, ids.TPDO2_BASE + y.id):
        network.subscribe(cob, lambda can_id, data, ts: seen.append((can_id, bytes(data))))
    y.op_mode = "CYCLIC SYNCHRONOUS POSITION"
    y.rpdo[1]["Target position"].raw = 0
    y.state = "OPERATION ENABLED"
    speed = 20.0 * CPM                                                     # 20 mm/s in plant time
    start = len(seen)
    deadline = time.monotonic() + 8 * SLOW                                 # the vcan guest is slow
    while (len(seen) - start) // 2 < 400 and time.monotonic() < deadline:
        syncs = (len(seen) - start) // 2                                   # the ramp advances per SYNC seen
        y.rpdo[1]["Target position"].raw = int(speed * MACHINE.period_s * syncs)
        time.sleep(PACE["sync_s"] / 4)
    settle(10)
    got, status = [], None
    for can_id, data in list(seen):
        if can_id == ids.TPDO1_BASE + y.id:
            status = struct.unpack("<Hi", data)[0]
        elif status is not None:
            got.append((status, struct.unpack("<ii", data)))
    first = next(k for k, (sw, _) in enumerate(got) if cia402.DriveState.from_statusword(sw)
                 is cia402.DriveState.OPERATION_ENABLED)
    run = [f for _, f in got[first:]]
    assert len(run) > 200
    # the same drive, in this process, fed the demands the emulated one reported, SYNC by SYNC
    sent = Sent()
    spec = MACHINE.axes[1]
    node = Cia402Node(spec, MACHINE.emulator, MACHINE.period_s, sent, MACHINE.emulator.seed + 7919,
                      dictionary(MACHINE, "y", node_id=2))
    node.on_nmt(bytes([1, 2]), 0.0)
    node.sdo_write(0x6060, 0, 8)
    for cw in (6, 7):
        node.sdo_write(0x6040, 0, cw)
        node.on_sync(b"\x01", 0.0)
    node.sdo_write(0x6040, 0, 0x0F)
    replay = []
    for k, (demand, _) in enumerate(run):
        node.motion.target_position = demand
        node.on_sync(bytes([(k + 2) % 240 + 1]), 0.0)
        replay.append(node.sdo_read(0x60F4, 0))
    moving = slice(len(run) // 2, len(run))
    emulated = sum(abs(e) for _, e in run[moving]) / len(run[moving])
    stepped = sum(abs(e) for e in replay[moving]) / len(replay[moving])
    assert emulated > 0.01 * CPM                                           # the plant's lag, not zero
    print(f"CSP mean |following error|: emulated {emulated:.2f} inc, stepped here {stepped:.2f} inc, max |difference| {max(abs(a[1] - b) for a, b in zip(run, replay))} inc over {len(run)} SYNCs")
    assert emulated == pytest.approx(stepped, rel=0.05)
