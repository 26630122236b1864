"""python's `canopen` library as an independent master against `motioncard emulate --profile cia402`
(a real process, on the local bus and, in vcan-vm, on vcan0): identity and device type by SDO, a
TPDO remapped by SDO seen on the bus with its new layout, ``BaseNode402`` walking the drive to
OPERATION ENABLED in cyclic synchronous velocity mode, a move by 0x60FF read back from 0x6064 and
0x606C, abort codes for remapping while OPERATIONAL, and the network scanner finding every node."""

import struct
import time
from pathlib import Path

import canopen
import pytest

from driver import protocol
from driver.protocol import cia402
from driver.protocol.dictionary import PRODUCT_CIA402
from machine.model import load_machine

from tests.helpers import wait_until

from .conftest import EmulatorProcess, add_base_node_402s

pytestmark = [pytest.mark.integration]

EDS = str(Path(protocol.__file__).parent / "data" / "cia402.eds")
M = load_machine()
SLOW = 30.0                      # vcan-vm is a slow qemu guest: every wait of the library, widened (5 s timed out once in CI)


@pytest.fixture
def drives(bus_config):
    emulator = EmulatorProcess(bus_config, "--profile", "cia402", "--sync-timeout-ms", "10000")
    network = canopen.Network()
    network.connect(**bus_config)
    try:
        nodes = add_base_node_402s(network, EDS, SLOW)
        yield network, nodes
    finally:
        network.sync.stop()
        network.disconnect()
        code, err = emulator.terminate()
        assert code == 0, err


def test_a_canopen_master_configures_enables_and_moves_a_cia402_drive(drives, bus_config):
    """One emulator for all of it: in vcan-vm each emulator start costs tens of seconds."""
    network, (x, y) = drives
    for node, axis in ((x, "x"), (y, "y")):
        assert node.sdo[0x1000].raw == cia402.DEVICE_TYPE_SERVO
        assert node.sdo[0x1018][2].raw == PRODUCT_CIA402 and node.sdo[0x1018][4].raw == node.id
        assert node.sdo["Manufacturer device name"].raw.endswith(f"axis {axis}")
    _remapped_tpdo_has_the_new_layout_on_the_bus(network, x)
    # the vcan guest's one vCPU keeps up with 20 SYNCs/s, not always with 100: an SDO answer once
    # took over 30 s behind the emulator's backlog at 10 ms
    _base_node_402_enables_csv_and_moves(network, x, 0.05 if bus_config["interface"] == "socketcan" else 0.01)
    with pytest.raises(canopen.SdoAbortedError) as exc:                 # remap while OPERATIONAL
        x.sdo[0x1A01][0].raw = 0
    assert exc.value.code == 0x08000022
    network.scanner.search()
    deadline = time.monotonic() + 30
    while sorted(network.scanner.nodes) != [1, 2] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sorted(network.scanner.nodes) == [1, 2]


def _remapped_tpdo_has_the_new_layout_on_the_bus(network, x):
    x.nmt.state = "PRE-OPERATIONAL"
    x.tpdo.read()
    x.rpdo.read()
    assert [v.index for v in x.tpdo[1].map] == [0x6041, 0x6064]
    assert [v.index for v in x.rpdo[1].map] == [0x6040, 0x60FF]
    x.tpdo[2].clear()                                                   # TPDO2: velocity and mode
    x.tpdo[2].add_variable(0x606C)
    x.tpdo[2].add_variable(0x6061)
    x.tpdo[2].trans_type = 1
    x.tpdo[2].enabled = True
    # the controlword goes out when the master sets it (event RPDO), and no deadline: this master
    # does not stream commands every cycle
    x.rpdo[1].trans_type = 255
    x.rpdo[1].event_timer = 0
    x.tpdo.save()
    x.rpdo.save()
    assert x.sdo[0x1A01][0].raw == 2 and x.sdo[0x1A01][1].raw == 0x606C0020 and x.sdo[0x1A01][2].raw == 0x60610008
    assert x.sdo[0x1801][1].raw & 0x7FF == 0x281 and not x.sdo[0x1801][1].raw & 0x80000000
    frames = []
    network.subscribe(0x281, lambda can_id, data, ts: frames.append(bytes(data)))
    x.nmt.state = "OPERATIONAL"
    for k in range(1, 4):                                               # each SYNC's answer before the next
        network.sync.transmit(k)
        wait_until(lambda k=k: len(frames) >= k, 30, f"TPDO2's answer to SYNC {k}")
    assert len(frames) == 3 and all(len(f) == 5 for f in frames)                 # int32 velocity + int8 mode
    assert all(struct.unpack("<ib", f) == (0, 0) for f in frames)      # at rest, no mode yet


def _base_node_402_enables_csv_and_moves(network, x, sync_s):
    network.sync.start(sync_s)
    x.setup_402_state_machine(read_pdos=False)                          # the mapping the master just saved
    x.op_mode = "CYCLIC SYNCHRONOUS VELOCITY"
    assert x.sdo[0x6061].raw == int(cia402.Mode.CYCLIC_SYNCHRONOUS_VELOCITY)
    x.state = "OPERATION ENABLED"
    assert x.state == "OPERATION ENABLED" and x.statusword & cia402.SW_FOLLOWS_TARGET
    start = x.sdo[0x6064].raw
    velocity = int(5.0 * M.axes[0].counts_per_mm)                      # 5 mm/s in increments per second
    answers = []                                                        # TPDO1: one per SYNC
    network.subscribe(0x181, lambda can_id, data, ts: answers.append(ts))
    x.rpdo[1]["Target velocity"].raw = velocity
    x.rpdo[1].transmit()
    wait_until(lambda: len(answers) >= 150, 3000 * sync_s, "150 SYNCs' answers")   # 150 SYNCs: the loop settles
    moved = x.sdo[0x6064].raw - start
    actual = x.sdo[0x606C].raw
    assert moved > 0.05 * M.axes[0].counts_per_mm                      # some SYNCs' worth: > 0.05 mm
    assert actual == pytest.approx(velocity, rel=0.15)                 # the loop's DC gain, friction aside
    x.rpdo[1]["Target velocity"].raw = 0
    x.state = "SWITCH ON DISABLED"
    assert x.state == "SWITCH ON DISABLED"
