"""A CiA 401 analog output module and CiA 406 encoders that motioncard did not write: python
``canopen``'s ``LocalNode`` (SDO server, NMT slave, heartbeat producer) loaded with vendor-style EDS
files (``data/aio8.eds``, ``data/le58.eds``), an application of its own around each (PDOs from
``thirdparty_pdo``, written from CiA 301/401/406), and the project's plant behind the module's
outputs. Only the plant is shared with ``emulator/``.

At a SYNC the module applies the synchronous RPDOs of the cycle before, moves each axis one period
with its analog output (0x6411:k, +-32767 = the D/A range) and its servo-on bit (0x6200:1), and
sends its inputs (each axis's limit and home switches where the machine file wires them to an input,
judged on the carriage's position after the step); then each encoder sends 0x6004 (the module
subscribed to SYNC first). A written preset (0x6003) is what the position reads from then on. No
watchdog, no error mode, no E-stop.

    python -m tests.integration.thirdparty_io -i local -c CHANNEL [--machine dyna1007-io]
"""

from __future__ import annotations

import argparse
import sys

import canopen

from emulator.plant import AxisPlant, axis_seed
from machine.model import load_machine
from tests.integration.thirdparty_pdo import LocalPdoApp, serve

DATA = __file__.rsplit("/", 1)[0] + "/data/"


def switch_inputs(spec, x_mm: float) -> int:
    """The module's input bits of one axis's switches at carriage position ``x_mm``: a limit switch is
    on at and beyond its position, the home switch on its side of its edge."""
    sw, io, bits = spec.emulation.switches, spec.io, 0
    on = {"negative_limit_input": sw.negative_limit_mm is not None and x_mm <= sw.negative_limit_mm,
          "positive_limit_input": sw.positive_limit_mm is not None and x_mm >= sw.positive_limit_mm,
          "home_input": sw.home_switch_mm is not None and (
              x_mm > sw.home_switch_mm if sw.home_switch_side == "positive" else x_mm < sw.home_switch_mm)}
    for key, active in on.items():
        if active and getattr(io, key) is not None:
            bits |= 1 << getattr(io, key)
    return bits


class AioModule(LocalPdoApp):
    def __init__(self, network, node_id: int, wiring, specs=()):
        self.wiring = wiring                      # [(plant, output 1-4, servo-on bit)]
        self.specs = list(specs)                  # the axes (their switches and inputs), as wiring
        self.analog, self.outputs, self.inputs = [0, 0, 0, 0], 0, 0
        super().__init__(network, node_id, DATA + "aio8.eds")
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)

    def _read(self, index: int, subindex: int, od):
        if index == 0x6411 and 1 <= subindex <= 4:
            return self.analog[subindex - 1]
        return {0x6200: self.outputs, 0x6000: self.inputs}.get(index) if subindex == 1 else None

    def _write(self, index: int, subindex: int, od, data: bytes) -> None:
        if not self.pdo_written(index):
            self.set_object((index, subindex), od.decode_raw(data))

    def set_object(self, key, value) -> None:
        index, sub = key
        if index == 0x6411 and 1 <= sub <= 4:
            self.analog[sub - 1] = value
        elif index == 0x6200 and sub == 1:
            self.outputs = value & 0xFF

    def values(self):
        return {(0x6000, 1): self.inputs}

    def cycle(self) -> None:
        for plant, output, bit in self.wiring:
            plant.step(self.analog[output - 1], bool(self.outputs >> bit & 1))
        inputs = 0
        for (plant, _, _), spec in zip(self.wiring, self.specs):
            inputs |= switch_inputs(spec, plant.position_mm)
        self.inputs = inputs


class LeEncoder(LocalPdoApp):
    def __init__(self, network, node_id: int, plant: AxisPlant):
        self.plant, self.offset = plant, 0
        super().__init__(network, node_id, DATA + "le58.eds")
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)

    def position(self) -> int:
        return (self.plant.count - self.offset) & 0xFFFFFFFF

    def _read(self, index: int, subindex: int, od):
        return self.position() if index == 0x6004 else None

    def _write(self, index: int, subindex: int, od, data: bytes) -> None:
        if not self.pdo_written(index) and index == 0x6003:
            preset = od.decode_raw(data)
            self.offset = self.plant.count - (preset - (1 << 32) if preset & 0x80000000 else preset)

    def values(self):
        return {(0x6004, 0): self.position()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-i", "--interface", required=True)
    p.add_argument("-c", "--channel", required=True)
    p.add_argument("--machine", default="dyna1007-io")
    args = p.parse_args(argv)
    machine = load_machine(args.machine)
    network = canopen.Network()
    network.connect(interface=args.interface, channel=args.channel)
    plants = [AxisPlant(a, machine.emulator, machine.period_s, axis_seed(machine.emulator.seed, a.index))
              for a in machine.axes]
    module = AioModule(network, machine.io_module_node_id,
                       [(plant, a.io.output, a.io.servo_on_bit) for plant, a in zip(plants, machine.axes)], machine.axes)
    encoders = [LeEncoder(network, a.node_id, plant) for plant, a in zip(plants, machine.axes)]
    return serve(network, [module, *encoders])


if __name__ == "__main__":
    sys.exit(main())
