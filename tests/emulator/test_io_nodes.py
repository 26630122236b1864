"""The CiA 401 module and CiA 406 encoder nodes: the timing contract through them, the preset,
the watchdog."""

import struct

from driver.protocol import ids
from driver.protocol.codec import encode_nmt, encode_sync
from driver.protocol.ids import NmtCommand
from driver.protocol.io_dictionary import encoder_dictionary, module_dictionary
from emulator.io_nodes import IoEncoder, IoModule
from emulator.plant import AxisPlant, axis_seed
from machine.model import load_machine

MACHINE = load_machine()
AXIS = MACHINE.axes[0]


def _rig():
    sent = []
    send = lambda can_id, data: sent.append((can_id, bytes(data)))    # noqa: E731
    plant = AxisPlant(AXIS, MACHINE.emulator, MACHINE.period_s, axis_seed(MACHINE.emulator.seed, 0))
    module = IoModule(10, MACHINE.emulator, MACHINE.period_s, send, [(plant, 1, 0)], module_dictionary(MACHINE, 10))
    encoder = IoEncoder(AXIS, MACHINE.emulator, send, plant, encoder_dictionary(MACHINE, AXIS, AXIS.node_id))
    for node in (module, encoder):
        node.on_nmt(encode_nmt(NmtCommand.START, 0), 0.0)
    return module, encoder, plant, sent


def _sync(module, encoder, k, now):
    module.on_sync(encode_sync(k), now)
    encoder.on_sync(encode_sync(k), now)


def test_a_synchronous_output_acts_from_the_next_sync_as_behind_a_card_node():
    module, encoder, plant, sent = _rig()
    analog = next(ch for ch in module.pdo.receive if ch.comm_index == 0x1401)
    digital = next(ch for ch in module.pdo.receive if ch.comm_index == 0x1400)
    analog.transmission = digital.transmission = 1
    reference = AxisPlant(AXIS, MACHINE.emulator, MACHINE.period_s, axis_seed(MACHINE.emulator.seed, 0))
    for k in range(1, 60):
        _sync(module, encoder, k, k * 1e-3)
        reference.step(8000 if k > 1 else 0, k > 1)
        assert plant.count == reference.count, k
        module.on_rpdo(digital, bytes([1]), k * 1e-3)
        module.on_rpdo(analog, struct.pack("<4h", 8000, 0, 0, 0), k * 1e-3)
    assert plant.count > 100 and not module.tripped


def test_the_preset_moves_the_position_value_and_negative_positions_wrap():
    module, encoder, plant, _ = _rig()
    encoder.sdo_write(0x6003, 0, (-5) & 0xFFFFFFFF)
    assert encoder.count() == -5 and encoder.position_value() == (1 << 32) - 5


def test_missed_outputs_trip_the_watchdog_outputs_to_error_value_servo_off_emcy():
    module, encoder, plant, sent = _rig()
    module.on_rpdo(module.pdo.receive[0], bytes([1]), 0.0)        # servo-on, event-driven: at once
    for k in range(1, MACHINE.emulator.watchdog_misses + 2):
        _sync(module, encoder, k, k * 1e-3)
    assert module.tripped and module.digital_outputs == 0 and module.analog == [0, 0, 0, 0]
    assert any(can_id == ids.cob_id(ids.EMCY_BASE, 10) for can_id, _ in sent)
