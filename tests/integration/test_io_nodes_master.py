"""python's `canopen` library as the master of the emulated
CiA 401 module and CiA 406 encoders, through EDS files exported from their dictionaries: device
types and identities by SDO, PDOs configured to transmission type 1 by SDO as CiA 301 has it, then
a servo-on and an analog output that move the axis the encoder reports."""

import tempfile
import threading
import time

import canopen
import pytest
from canopen.objectdictionary.eds import export_eds

from driver.protocol.io_dictionary import DEVICE_TYPE_ENCODER, DEVICE_TYPE_MODULE, encoder_dictionary, module_dictionary
from emulator.server import Emulator
from machine.model import load_machine

pytestmark = [pytest.mark.integration]


def io_machine():
    return load_machine("dyna1007-io")


def _eds(dictionary) -> str:
    with tempfile.NamedTemporaryFile("w", suffix=".eds", delete=False) as f:
        export_eds(dictionary, f)
    return f.name


@pytest.fixture
def network():
    machine = io_machine()
    channel = "io" + str(time.monotonic_ns())[-6:]
    bus = __import__("can").Bus(interface="virtual", channel=channel)
    emu = Emulator(bus, machine)
    stop = threading.Event()
    thread = threading.Thread(target=emu.run, args=(stop.is_set,), daemon=True)
    thread.start()
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel)
    try:
        yield machine, net
    finally:
        net.disconnect()
        stop.set()
        thread.join(10)
        bus.shutdown()


def test_a_canopen_master_configures_the_module_and_an_encoder_and_moves_the_axis(network):
    machine, net = network
    module = net.add_node(10, _eds(module_dictionary(machine)))
    encoder = net.add_node(1, _eds(encoder_dictionary(machine, machine.axes[0])))
    for node in (module, encoder):
        node.sdo.RESPONSE_TIMEOUT = 2.0
    assert module.sdo[0x1000].raw == DEVICE_TYPE_MODULE and encoder.sdo[0x1000].raw == DEVICE_TYPE_ENCODER
    assert encoder.sdo[0x6005][1].raw == 500                       # 2000 counts/mm: 500 nm per count
    # each output's range as CiA 401-1 states it: +-10 V (10000 mV at full scale, offset 0)
    assert [module.sdo[0x6450][k].raw for k in (1, 2)] == [0xFD260000] * 2
    assert [module.sdo[0x6447][k].raw for k in (1, 2)] == [10000] * 2 and module.sdo[0x6446][1].raw == 0
    module.rpdo.read()
    encoder.tpdo.read()
    for pdo in (module.rpdo[1], module.rpdo[2], encoder.tpdo[1]):
        pdo.trans_type = 1
        pdo.enabled = True
    module.rpdo.save()
    encoder.tpdo.save()
    assert [v.name for v in module.rpdo[2].map] == [f"Write analog output 16 bit.Analog output {k}" for k in range(1, 5)]
    net.nmt.state = "OPERATIONAL"
    module.rpdo[1]["Write output 8 bit.Write output 1h to 8h"].raw = 0b01          # servo-on x
    module.rpdo[2]["Write analog output 16 bit.Analog output 1"].raw = 6000
    positions = []
    encoder.tpdo[1].add_callback(lambda pdo: positions.append(pdo[0].raw))
    for _ in range(200):
        module.rpdo[1].transmit()
        module.rpdo[2].transmit()
        net.sync.transmit()
        time.sleep(0.002)
    deadline = time.monotonic() + 5
    while len(positions) < 150 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(positions) >= 150
    signed = [p - (1 << 32) if p & 0x80000000 else p for p in positions]
    assert abs(signed[0]) < 5 and signed[-1] > 1000                               # it moved forward
    assert all(b >= a - 2 for a, b in zip(signed, signed[1:]))                    # monotonic, within noise
