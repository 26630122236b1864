"""The CiA 401 module and CiA 406 encoder nodes: the timing contract through them, the preset,
the watchdog."""

import struct

from driver.protocol import ids
from driver.protocol.codec import encode_nmt, encode_sync
from driver.protocol.ids import NmtCommand
from driver.protocol.io_dictionary import encoder_dictionary, module_dictionary
from emulator.io_nodes import IoEncoder, IoModule, switch_inputs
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


IO_MACHINE = load_machine("dyna1007-io")


def _io_module():
    sent = []
    send = lambda can_id, data: sent.append((can_id, bytes(data)))    # noqa: E731
    plants = [AxisPlant(a, IO_MACHINE.emulator, IO_MACHINE.period_s, axis_seed(IO_MACHINE.emulator.seed, a.index))
              for a in IO_MACHINE.axes]
    module = IoModule(10, IO_MACHINE.emulator, IO_MACHINE.period_s, send,
                      [(p, a.io.output, a.io.servo_on_bit) for p, a in zip(plants, IO_MACHINE.axes)],
                      module_dictionary(IO_MACHINE, 10), [switch_inputs(a, a.io) for a in IO_MACHINE.axes],
                      IO_MACHINE.io_estop_input)
    assert module._drive_write(0x1800, 2, 1) is None              # TPDO1 (the inputs) on every SYNC, as the driver sets
    module.on_nmt(encode_nmt(NmtCommand.START, 0), 0.0)
    return module, plants, sent


def test_the_module_inputs_carry_each_axis_switches_and_the_estop_where_the_file_wires_them():
    # dyna1007-io: x limits -105 / +105 on inputs 0 / 1, home below -95 on 2; y limits +-80 on 3 / 4,
    # home below -70 on 5; the E-stop on 7
    module, (x, y), sent = _io_module()
    assert module.digital_inputs == 0
    cases = [((0.0, 0.0), 0), ((-96.0, 0.0), 1 << 2), ((-106.0, 0.0), 1 << 0 | 1 << 2),
             ((106.0, -71.0), 1 << 1 | 1 << 5), ((0.0, 81.0), 1 << 4), ((0.0, -81.0), 1 << 3 | 1 << 5)]
    for k, ((x_mm, y_mm), expect) in enumerate(cases, start=1):
        x.position_mm, y.position_mm = x_mm, y_mm      # the carriages stand there (servo off: they stay)
        module.on_sync(encode_sync(k), k * 1e-3)
        assert module.digital_inputs == expect, (x_mm, y_mm, bin(module.digital_inputs))
        assert module._drive_read(0x6000, 1) == expect
    module.estop = True
    module.on_sync(encode_sync(len(cases) + 1), 1.0)
    assert module.digital_inputs == 1 << 7 | 1 << 3 | 1 << 5
    frames = [d for i, d in sent if i == ids.cob_id(ids.TPDO1_BASE, 10)]
    assert frames and frames[-1] == bytes([1 << 7 | 1 << 3 | 1 << 5])    # what TPDO1 carries at the SYNC


def test_a_written_preset_is_the_encoders_homed_flag_until_it_is_reset():
    module, encoder, plant, sent = _rig()
    assert encoder._drive_read(0x2019, 0) == 0
    encoder._drive_write(0x6003, 0, (-8000) & 0xFFFFFFFF)
    assert encoder._drive_read(0x2019, 0) == 1 and struct.unpack("<i", struct.pack("<I", encoder.position_value()))[0] == -8000
    encoder.on_nmt(encode_nmt(NmtCommand.RESET_NODE, AXIS.node_id), 0.1)
    assert encoder._drive_read(0x2019, 0) == 0
