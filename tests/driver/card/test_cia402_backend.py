"""The driver as a CANopen master of CiA 402 drives, on the in-process loopback and a simulated
clock: it identifies and configures each drive by SDO (mapping, deadline, mode, periods), walks it
to OPERATION ENABLED in CSV one step per cycle, moves it, maps the statusword onto the card's
status bits, recovers from a fault by reset, and stops it safely (quick stop, then disable voltage).
Refusals: a card node under the CiA 402 backend, and the reverse."""

import struct

import pytest

from driver.card.can_backend import CanBackend
from driver.card.cia402_backend import Cia402Backend, card_status, controlword_for
from driver.card.configuration import read_identity, read_mapping
from driver.card.motion_card import MotionCard
from driver.protocol import cia402, ids
from driver.protocol.cia402 import DriveState
from emulator.loopback import LoopbackBus
from machine.errors import MotionCardError
from machine.model import load_machine
from machine.overrides import with_overrides
from tests.helpers import SimClock, ideal

DRIVES = ideal(with_overrides(load_machine(), {"axes.x.profile": "cia402", "axes.y.profile": "cia402"}),
               encoder_quantization=True)


class DriveRig:
    def __init__(self, machine=DRIVES, backend_class=Cia402Backend):
        self.machine = machine
        self.clock = SimClock()
        self.bus = LoopbackBus(machine, self.clock)
        kw = {"period_s": machine.period_s} if backend_class is Cia402Backend else {}
        self.backend = backend_class(self.bus, [a.node_id for a in machine.axes], self.clock, **kw)
        self.card = MotionCard(self.backend, machine)
        self.sent = []                                        # (id, data) of every frame the driver sent
        self.backend.tap = lambda msg, out: out and self.sent.append((msg.arbitration_id, bytes(msg.data)))

    def prepare(self):
        self.backend.prepare(self.clock() + 1.0, 5)

    def cycle(self, volts=(0.0, 0.0)):
        self.card.sync()
        status = self.card.read_feedback(0.0005)
        for i, v in enumerate(volts):
            self.card.write_volts(i, v)
        return status

    def up(self):
        self.prepare()
        assert self.card.bring_up(1.0)
        self.card.enable()
        for _ in range(4):
            self.cycle()


@pytest.mark.parametrize("state, control, word", [
    (DriveState.SWITCH_ON_DISABLED, ids.CW_ENABLE, cia402.CMD_SHUTDOWN),
    (DriveState.READY_TO_SWITCH_ON, ids.CW_ENABLE, cia402.CMD_SWITCH_ON),
    (DriveState.SWITCHED_ON, ids.CW_ENABLE, cia402.CMD_ENABLE_OPERATION),
    (DriveState.OPERATION_ENABLED, ids.CW_ENABLE, cia402.CMD_ENABLE_OPERATION),
    (DriveState.OPERATION_ENABLED, 0, cia402.CMD_QUICK_STOP),
    (DriveState.QUICK_STOP_ACTIVE, ids.CW_ENABLE, cia402.CMD_QUICK_STOP),
    (DriveState.SWITCHED_ON, 0, cia402.CMD_SHUTDOWN),
    (DriveState.FAULT, ids.CW_ENABLE, cia402.CMD_DISABLE_VOLTAGE),
    (DriveState.FAULT, ids.CW_ENABLE | ids.CW_FAULT_RESET, cia402.CMD_FAULT_RESET),
    (None, ids.CW_ENABLE, cia402.CMD_SHUTDOWN),
])
def test_the_card_control_word_walks_the_power_state_machine(state, control, word):
    assert controlword_for(state, control) == word


def test_statusword_maps_onto_the_card_status_bits():
    assert card_status(0x1237, DriveState.OPERATION_ENABLED) == ids.SW_ENABLED
    assert card_status(0x0208, DriveState.FAULT) == ids.SW_FAULT
    assert card_status(0x0A37 | cia402.SW_WARNING, DriveState.OPERATION_ENABLED) == (
        ids.SW_ENABLED | ids.SW_SATURATED | ids.SW_COMMAND_HELD)


def test_prepare_identifies_and_configures_every_drive_by_sdo():
    r = DriveRig()
    r.prepare()
    for axis, info in enumerate(r.backend.identities):
        assert info["device_type"] == cia402.DEVICE_TYPE_SERVO and info["profile"] == "cia402"
        assert info["serial"] == axis + 1 and info["sync_counter_overflow"] == 240 and r.backend.sync_counter
        assert info["skipped"] == []                      # read-only 0x1006 and 0x60C2 already say 1 ms
        rpdo, tpdo = read_mapping(r.backend, axis, 0x1400), read_mapping(r.backend, axis, 0x1800)
        assert rpdo == {"cob_id": 0x201 + axis, "valid": True, "transmission": 1,
                        "objects": ["0x6040:0/16", "0x60FF:0/32"]}
        assert tpdo["objects"] == ["0x6041:0/16", "0x6064:0/32"] and tpdo["transmission"] == 1
        node = r.bus.emulator.nodes[axis]
        assert node.mode == 9 and node.pdos.channels[0x1400].event_timer_ms == 5
    downloads = [d for c, d in r.sent if 0x601 <= c <= 0x602 and d[0] & 0xE0 == 0x20]
    assert len(downloads) >= 2 * 14                         # the remapping procedure, both nodes


def test_enable_move_and_safe_stop():
    r = DriveRig()
    r.up()
    assert r.backend.drive_states == [DriveState.OPERATION_ENABLED] * 2
    assert all(s & ids.SW_ENABLED for s in r.card.status)
    start = list(r.card.position_mm)
    volts = 10.0 / r.machine.axes[0].velocity_scale_mm_s_per_v          # 10 mm/s
    for _ in range(500):
        r.cycle((volts, -volts))
    moved = [p - s for p, s in zip(r.card.position_mm, start)]
    assert moved[0] > 4.0 and moved[1] < -4.0                             # ~5 mm in 0.5 s
    r.sent.clear()
    r.card.stop()
    words = [struct.unpack("<H", d[:2])[0] for c, d in r.sent if c == 0x201]
    assert words[0] == cia402.CMD_QUICK_STOP and words[-1] == cia402.CMD_DISABLE_VOLTAGE
    assert r.backend.drive_states == [DriveState.SWITCH_ON_DISABLED] * 2
    assert all(n.state is ids.NmtState.PRE_OPERATIONAL for n in r.bus.emulator.nodes)


def test_a_fault_is_reported_and_a_reset_brings_the_drive_back():
    r = DriveRig()
    r.up()
    for _ in range(6):                                      # no commands: the 5 ms deadline trips them
        r.card.sync()
        r.card.read_feedback(0.0005)
    for _ in range(r.bus.emulator.nodes[0].ramp_cycles + 3):
        r.cycle()
    assert r.backend.drive_states == [DriveState.FAULT] * 2 and r.card.faulted_nodes() == [1, 2]
    assert all(s & ids.SW_FAULT for s in r.card.status)
    r.card.fault_reset()
    for _ in range(5):
        r.cycle()
    assert r.backend.drive_states == [DriveState.OPERATION_ENABLED] * 2


def test_a_card_node_is_refused_by_the_drive_backend_and_a_drive_by_the_card_backend():
    cards = ideal(load_machine(), encoder_quantization=True)
    r = DriveRig(cards, Cia402Backend)
    with pytest.raises(MotionCardError, match=r"node 1: device type 0x00000000 is not a CiA 402 drive"):
        r.prepare()
    r = DriveRig(DRIVES, CanBackend)
    with pytest.raises(MotionCardError, match=r'node 1 is a CiA 402 drive .* set profile = "cia402"'):
        r.backend.prepare(r.clock() + 1.0, 5)
    assert read_identity(DriveRig(cards, CanBackend).backend, 0)["profile"] == "card"


def test_the_card_backend_puts_back_a_card_layout_that_another_master_remapped():
    from driver.protocol.dictionary import dictionary
    cards = ideal(load_machine(), encoder_quantization=True)
    r = DriveRig(cards, CanBackend)
    b = r.backend
    for index, sub, data in ((0x1800, 1, 0x80000181), (0x1A00, 0, 0), (0x1A00, 1, 0x20100020), (0x1A00, 0, 1),
                             (0x1800, 1, 0x181)):                        # another master: count only
        assert b.sdo_download(0, index, sub, struct.pack("<B" if index == 0x1A00 and sub == 0 else "<I", data))
    assert r.bus.emulator.nodes[0].remapped
    b.prepare(r.clock() + 1.0, 5, defaults=[dictionary(cards, a.name, "card", a.node_id) for a in cards.axes])
    assert b.restored == [["0x1800"], []] and not r.bus.emulator.nodes[0].remapped
    assert r.card.bring_up(1.0)
    assert r.cycle().name == "FRESH"                                      # the codec's frames again


@pytest.mark.parametrize("profile", ["card", "cia402"])
def test_with_a_master_heartbeat_a_dead_driver_faults_the_nodes_and_a_clean_stop_does_not(profile):
    machine = with_overrides(DRIVES if profile == "cia402" else ideal(load_machine(), encoder_quantization=True),
                             {"bus.master_node_id": 100})
    machine = ideal(machine, encoder_quantization=True)
    for dies in (True, False):
        r = DriveRig(machine, Cia402Backend if profile == "cia402" else CanBackend)
        r.backend.produce_heartbeat(machine.master_node_id, machine.master_heartbeat_s)
        r.up()
        for _ in range(300):                                   # 0.3 s of cycles: heartbeats go out
            r.cycle((0.1, 0.1))
        node = r.bus.emulator.nodes[0]
        assert node.consumers[100].last_s is not None           # it watches the driver's heartbeat
        if not dies:
            r.card.stop()
        emulator = r.bus.emulator
        for _ in range(100):                                    # then 0.5 s of silence from the driver
            r.clock.advance(0.005)
            emulator.check_sync_timeout(r.clock())
            emulator.poll_timers(r.clock())
        lost = 0x8130 in node.error_history
        assert lost is dies, (profile, dies, node.error_history)
        if profile == "cia402":
            assert (node.drive_state is DriveState.FAULT) is dies, (node.drive_state, node.error_history)
