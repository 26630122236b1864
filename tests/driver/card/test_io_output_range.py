"""The analog output range a CiA 401 module states (0x6447 scaling, 0x6446 offset, 0x6450 SI unit):
CiA 303-2 unit decoding, what the emulated module states for the machine file, and the driver's
check of it against the file's D/A over a python-can virtual bus (an SDO server answering only
those objects)."""

import struct
import threading
import time

import can
import pytest

from driver.card.io_backend import IoBackend, _Node
from driver.protocol.io_dictionary import (
    SI_MILLIVOLT,
    module_dictionary,
    output_range_v,
    output_ranges_mv,
    volts_per_unit,
)
from machine.errors import MotionCardError
from machine.model import load_machine, load_toml, machine_from_data

MACHINE = load_machine("dyna1007-io")


def test_si_units_decode_to_volts_and_anything_else_is_not_a_voltage():
    assert volts_per_unit(SI_MILLIVOLT) == pytest.approx(1e-3)
    assert volts_per_unit(0x00260000) == 1.0                       # V
    assert volts_per_unit(0x03260000) == pytest.approx(1e3)        # kV
    assert volts_per_unit(0xFA260000) == pytest.approx(1e-6)       # uV
    assert volts_per_unit(0xFD040000) is None                      # mA: a current output
    assert volts_per_unit(0x00260300) is None                      # V/s: has a denominator
    assert output_range_v(10000, 0, SI_MILLIVOLT) == pytest.approx((10.0, 0.0))
    assert output_range_v(5, -1, 0x00260000) == (5.0, -1.0)
    assert output_range_v(20, 4, 0xFD040000) is None


def _with_range(axis: str, range_v: float):
    """dyna1007-io with ``axis``'s D/A range changed."""
    data = load_toml(MACHINE.text, "io.toml")
    data["axes"][axis]["dac"]["range_v"] = range_v
    return machine_from_data(data, "io.toml", MACHINE.text)


def test_the_emulated_module_states_each_wired_axis_d_a_range_and_10_v_elsewhere():
    machine = _with_range("y", 9.0)
    assert output_ranges_mv(MACHINE) == [10000, 10000, 10000, 10000]
    assert output_ranges_mv(machine) == [10000, 9000, 10000, 10000]
    d = module_dictionary(machine, 10)
    assert [d[0x6447][k].default for k in range(1, 5)] == [10000, 9000, 10000, 10000]
    assert all(d[0x6450][k].default == SI_MILLIVOLT and d[0x6446][k].default == 0 for k in range(1, 5))


class _RangeServer:
    """Answers expedited SDO uploads of the module (node 10) from ``objects`` {(index, sub): bytes};
    anything else is aborted with 0x06020000 (object does not exist)."""

    def __init__(self, bus, objects):
        self.bus, self.objects, self.stop = bus, objects, threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is None or msg.arbitration_id != 0x60A or msg.data[0] != 0x40:
                continue
            index, sub = struct.unpack_from("<HB", msg.data, 1)
            value = self.objects.get((index, sub))
            if value is None:
                reply = bytes([0x80]) + msg.data[1:4] + struct.pack("<I", 0x06020000)
            else:
                reply = bytes([0x43 | (4 - len(value)) << 2]) + msg.data[1:4] + value.ljust(4, b"\0")
            self.bus.send(can.Message(arbitration_id=0x58A, data=reply, is_extended_id=False))

    def close(self):
        self.stop.set()
        self.thread.join(2)


def _check(objects, machine=MACHINE):
    channel = f"ior{time.monotonic_ns()}"
    bus, nodes = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    server = _RangeServer(nodes, objects)
    try:
        backend = IoBackend(bus, machine)
        module = _Node(backend, 10)
        for axis in machine.axes:
            backend._check_output_range(module, axis, 0.5)
    finally:
        server.close()
        bus.shutdown()
        nodes.shutdown()


def _stated(mv_x, mv_y, unit=SI_MILLIVOLT, offset=0):
    objects = {}
    for k, mv in ((1, mv_x), (2, mv_y)):
        objects[(0x6447, k)] = struct.pack("<i", mv)
        objects[(0x6446, k)] = struct.pack("<i", offset)
        objects[(0x6450, k)] = struct.pack("<I", unit)
    return objects


def test_a_module_stating_the_file_range_or_no_range_passes():
    _check(_stated(10000, 10000))
    _check({})                                                     # no CiA 401-1 set-up objects: no check
    _check(_stated(10, 10, unit=0x00260000))                       # in volts


def test_a_module_whose_range_differs_from_the_file_is_one_line_naming_both():
    with pytest.raises(MotionCardError) as e:
        _check(_stated(10000, 5000))
    assert str(e.value) == ("node 10 ([io] module_node_id): analog output 2 (axis y): the module's range is +-5 V "
                            "(0x6447:2 = 5000), the machine file's axes.y.dac.range_v is 10 V")
    with pytest.raises(MotionCardError, match=r"analog output 1 \(axis x\): SI unit 0xFD040000 .* is not a voltage"):
        _check(_stated(20, 20, unit=0xFD040000))
    with pytest.raises(MotionCardError, match=r"offset 0x6446:1 = 0.5 V; the machine file's D/A is symmetric"):
        _check(_stated(10000, 10000, offset=500))
    no_unit = {key: v for key, v in _stated(10000, 10000).items() if key[0] != 0x6450}
    with pytest.raises(MotionCardError, match=r"states a scaling \(0x6447:1\) but no SI unit \(0x6450:1\)"):
        _check(no_unit)


def test_a_range_within_half_a_unit_of_the_file_passes_and_one_unit_off_does_not():
    _check(_stated(10000, 10000), _with_range("x", 10.0004))      # 10000.4 mV: within half a mV of 10000
    with pytest.raises(MotionCardError, match="range is \\+-9.999 V"):
        _check(_stated(9999, 10000))
