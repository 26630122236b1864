"""IoBackend per cycle, byte-level over a python-can virtual bus: the switches on the module's inputs
become each axis's status bits 8-11, an encoder's position is paired with the inputs of its own cycle
even when it comes first (a lower COB-ID wins arbitration), and a cycle whose inputs never come
still completes, with the inputs last seen (counted)."""

import struct
import time

import can

from driver.card.io_backend import IoBackend
from driver.protocol import ids
from machine.model import load_machine

MACHINE = load_machine("dyna1007-io")        # x: limits on inputs 0 / 1, home 2; y: 3 / 4 / 5; E-stop 7


def _pair():
    channel = f"iob{time.monotonic_ns()}"
    return can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)


def _send(bus, can_id, data):
    bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))


def _cycle(backend, nodes, k, frames):
    backend.latch(k)
    assert nodes.recv(1.0).arbitration_id == ids.SYNC_ID
    for can_id, data in frames:
        _send(nodes, can_id, data)
    return backend.collect(k, time.monotonic() + 0.3)


def test_inputs_become_status_bits_and_pair_with_the_positions_of_their_cycle():
    bus, nodes = _pair()
    try:
        backend = IoBackend(bus, MACHINE)
        x, y, module = 0x181, 0x182, 0x18A
        pos = lambda c: struct.pack("<I", c & 0xFFFFFFFF)     # noqa: E731
        # the encoders first, then the inputs: x on its home switch, y on its positive limit
        assert _cycle(backend, nodes, 1, [(x, pos(-190000)), (y, pos(5)), (module, bytes([1 << 2 | 1 << 4]))]) == 2
        fx, fy = backend.feedback
        assert fx.fresh and fy.fresh and fx.count == -190000 and fy.count == 5
        assert fx.status & 0x0F00 == ids.SW_HOME_SWITCH and fy.status & 0x0F00 == ids.SW_POSITIVE_LIMIT
        assert backend.active_inputs == [set(), {"positive_limit"}]
        # the inputs first this time; the E-stop reaches every axis
        assert _cycle(backend, nodes, 2, [(module, bytes([1 << 7])), (x, pos(1)), (y, pos(2))]) == 2
        assert all(f.status & 0x0F00 == ids.SW_ESTOP for f in backend.feedback)
        assert backend.active_inputs == [{"estop"}, {"estop"}] and backend.stale_inputs == 0
        # no inputs frame: the positions still count, with the inputs last seen
        assert _cycle(backend, nodes, 3, [(x, pos(3)), (y, pos(4))]) == 2
        assert backend.stale_inputs == 1 and fx.count == 3 and fx.status & 0x0F00 == ids.SW_ESTOP
    finally:
        bus.shutdown()
        nodes.shutdown()


def test_without_wired_inputs_an_encoder_position_is_not_held():
    text = MACHINE.text
    for key in ("negative_limit_input", "positive_limit_input", "home_input", "estop_input"):
        text = "\n".join(line for line in text.splitlines() if not line.startswith(key))
    text = text.replace("method = 21", "method = 35")
    from machine.model import load_toml, machine_from_data
    machine = machine_from_data(load_toml(text, "plain.toml"), "plain.toml", text)
    bus, nodes = _pair()
    try:
        backend = IoBackend(bus, machine)
        assert _cycle(backend, nodes, 1, [(0x181, struct.pack("<I", 7)), (0x182, struct.pack("<I", 8))]) == 2
        assert backend.stale_inputs == 0 and backend.feedback[0].count == 7
    finally:
        bus.shutdown()
        nodes.shutdown()
