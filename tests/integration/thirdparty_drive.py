"""A CiA 402 drive that motioncard did not write: python ``canopen``'s ``LocalNode`` (its SDO server,
NMT slave and heartbeat producer, from a vendor-style EDS, ``data/xd40.eds``) with an application
of its own around it, and the project's plant (``emulator.plant.AxisPlant``) behind it.

The application is written here from CiA 301/402 directly, sharing nothing with ``emulator/``
but the plant: PDO layouts read back from its own object dictionary after every configuration
write; RPDOs of type 0-240 applied at the next SYNC, 254/255 at once; TPDOs of type n sent every
n-th SYNC, 254/255 on change; a strict power state machine (enable operation only from SWITCHED
ON, quick stop ramps 20 cycles to SWITCH ON DISABLED); mode 9 only. No watchdog, no fault.

    python -m tests.integration.thirdparty_drive -i local -c CHANNEL --nodes 1 2
"""

from __future__ import annotations

import argparse
import sys

import canopen
from canopen.sdo import SdoAbortedError

from emulator.plant import AxisPlant, axis_seed
from machine.model import load_machine

from tests.integration.thirdparty_pdo import LocalPdoApp, serve

EDS = __file__.rsplit("/", 1)[0] + "/data/xd40.eds"
STATUS = {"SOD": 0x0240, "READY": 0x0231, "ON": 0x0233, "OE": 0x0237, "QSA": 0x0217}
QUICK_STOP_CYCLES = 20


class XdDrive(LocalPdoApp):
    def __init__(self, network: canopen.Network, node_id: int, spec, settings, period_s: float, seed: int):
        self.cpm = spec.counts_per_mm
        self.plant = AxisPlant(spec, settings, period_s, seed)
        self.state, self.cw, self.mode, self.target = "SOD", 0, 0, 0
        self.qs_left, self.qs_from = 0, 0.0
        super().__init__(network, node_id, EDS)
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)

    # -- the object dictionary as the application sees it ----------------------------------------
    def _read(self, index: int, subindex: int, od):
        return {k[0]: v for k, v in self.values().items()}.get(index)

    def _write(self, index: int, subindex: int, od, data: bytes) -> None:
        if self.pdo_written(index):
            return                                    # read back at the next frame (stored after this call)
        self._set(index, od.decode_raw(data))

    def set_object(self, key, value) -> None:
        try:
            self._set(key[0], value)
        except SdoAbortedError:
            pass                                      # an unsupported mode by PDO: ignored

    def _set(self, index: int, value: int) -> None:
        if index == 0x6040:
            self._controlword(value)
        elif index == 0x60FF:
            self.target = value
        elif index == 0x6060:
            if value not in (0, 9):
                raise SdoAbortedError(0x06090030)
            self.mode = value

    def values(self):
        plant = self.plant
        return {(0x6041, 0): self.statusword, (0x6064, 0): plant.count, (0x6061, 0): self.mode,
                (0x606C, 0): int(round(plant.velocity_mm_s * self.cpm))}

    # -- CiA 402 -----------------------------------------------------------------------------------
    @property
    def statusword(self) -> int:
        return STATUS[self.state] | (0x1000 if self.state == "OE" and self.mode == 9 else 0)

    def _controlword(self, cw: int) -> None:
        s = self.state
        if cw & 0x0082 == 0:
            new = "SOD"                                                   # disable voltage
        elif cw & 0x0086 == 0x0002:
            new = "QSA" if s == "OE" else ("SOD" if s in ("READY", "ON") else s)   # quick stop
        elif cw & 0x0087 == 0x0006:
            new = "READY" if s in ("SOD", "ON", "OE") else s              # shutdown
        elif cw & 0x008F == 0x0007:
            new = "ON" if s in ("READY", "OE") else s                     # switch on / disable operation
        elif cw & 0x008F == 0x000F:
            new = "OE" if s == "ON" else s                                # enable operation: strict
        else:
            new = s
        if new == "QSA" and s != "QSA":
            self.qs_left, self.qs_from = QUICK_STOP_CYCLES, self.plant.command_mm_s
        self.cw, self.state = cw, new

    # -- the cycle ----------------------------------------------------------------------------------
    def cycle(self) -> None:
        plant = self.plant
        if self.state == "OE":
            plant.step_velocity_command(self.target / self.cpm if self.mode == 9 else 0.0)
        elif self.state == "QSA":
            self.qs_left -= 1
            plant.step_velocity_command(self.qs_from * max(self.qs_left, 0) / QUICK_STOP_CYCLES)
            if self.qs_left <= 0:
                self.state = "SOD"
        else:
            plant.step_velocity_command(0.0, enabled=False)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-i", "--interface", required=True)
    p.add_argument("-c", "--channel", required=True)
    p.add_argument("--nodes", type=int, nargs="+", default=[1, 2])
    p.add_argument("--machine", default=None)
    args = p.parse_args(argv)
    machine = load_machine(args.machine)
    network = canopen.Network()
    network.connect(interface=args.interface, channel=args.channel)
    drives = [XdDrive(network, n, machine.axes[k], machine.emulator, machine.period_s,
                      axis_seed(machine.emulator.seed, k)) for k, n in enumerate(args.nodes)]
    return serve(network, drives)


if __name__ == "__main__":
    sys.exit(main())
