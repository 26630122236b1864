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
import signal
import struct
import sys
import time

import canopen
from canopen.objectdictionary import datatypes as dt
from canopen.sdo import SdoAbortedError

from emulator.plant import AxisPlant, axis_seed
from machine.model import load_machine

EDS = __file__.rsplit("/", 1)[0] + "/data/xd40.eds"
CHARS = {dt.INTEGER8: "b", dt.UNSIGNED8: "B", dt.INTEGER16: "h", dt.UNSIGNED16: "H", dt.INTEGER32: "i",
         dt.UNSIGNED32: "I"}
STATUS = {"SOD": 0x0240, "READY": 0x0231, "ON": 0x0233, "OE": 0x0237, "QSA": 0x0217}
QUICK_STOP_CYCLES = 20


class XdDrive:
    def __init__(self, network: canopen.Network, node_id: int, spec, settings, period_s: float, seed: int):
        self.node = canopen.LocalNode(node_id, EDS)
        network.add_node(self.node)
        self.network = network
        self.od = self.node.object_dictionary
        self.cpm = spec.counts_per_mm
        self.plant = AxisPlant(spec, settings, period_s, seed)
        self.state, self.cw, self.mode, self.target = "SOD", 0, 0, 0
        self.qs_left, self.qs_from = 0, 0.0
        self.pending: dict[int, bytes] = {}
        self.subscribed: list[int] = []
        self.rx: dict[int, tuple] = {}
        self.tx: list[list] = []
        self.dirty = True
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)
        network.subscribe(0x80, self.on_sync)
        self._layouts()

    # -- the object dictionary as the application sees it ----------------------------------------
    def _u(self, index: int, sub: int) -> int:
        return int.from_bytes(self.node.get_data(index, sub), "little")

    def _layout(self, mapping: int) -> tuple[struct.Struct, list[int]]:
        fmt, objects = "<", []
        for sub in range(1, self._u(mapping, 0) + 1):
            entry = self._u(mapping, sub)
            index = entry >> 16
            fmt += CHARS[self.od[index].data_type]
            objects.append(index)
        return struct.Struct(fmt), objects

    def _layouts(self) -> None:
        for can_id in self.subscribed:
            self.network.unsubscribe(can_id, self.on_rpdo)
        self.rx, self.tx, self.subscribed = {}, [], []
        for k in range(4):
            cob = self._u(0x1400 + k, 1)
            if not cob & 0x80000000:
                self.rx[cob & 0x7FF] = (self._u(0x1400 + k, 2), *self._layout(0x1600 + k))
            cob = self._u(0x1800 + k, 1)
            if not cob & 0x80000000:
                self.tx.append([cob & 0x7FF, self._u(0x1800 + k, 2), *self._layout(0x1A00 + k), 0, b""])
        for can_id in self.rx:
            self.network.subscribe(can_id, self.on_rpdo)
            self.subscribed.append(can_id)
        self.dirty = False

    def _read(self, index: int, subindex: int, od):
        live = {0x6041: self.statusword, 0x6064: self.plant.count, 0x6061: self.mode,
                0x606C: int(round(self.plant.velocity_mm_s * self.cpm))}
        return live.get(index)

    def _write(self, index: int, subindex: int, od, data: bytes) -> None:
        if 0x1400 <= index <= 0x1BFF:
            self.dirty = True                         # read back at the next frame (stored after this call)
            return
        self._set(index, od.decode_raw(data))

    def _set(self, index: int, value: int) -> None:
        if index == 0x6040:
            self._controlword(value)
        elif index == 0x60FF:
            self.target = value
        elif index == 0x6060:
            if value not in (0, 9):
                raise SdoAbortedError(0x06090030)
            self.mode = value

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

    # -- PDOs and SYNC -------------------------------------------------------------------------------
    def _apply(self, can_id: int, data: bytes) -> None:
        _, layout, objects = self.rx[can_id]
        for index, value in zip(objects, layout.unpack(data)):
            try:
                self._set(index, value)
            except SdoAbortedError:
                pass                                                  # an unsupported mode by PDO: ignored

    def on_rpdo(self, can_id: int, data, timestamp) -> None:
        if self.node.nmt.state != "OPERATIONAL" or can_id not in self.rx:
            return
        kind, layout, _ = self.rx[can_id]
        if len(data) != layout.size:
            return
        if kind <= 240:
            self.pending[can_id] = bytes(data)
        else:
            self._apply(can_id, bytes(data))

    def on_sync(self, can_id: int, data, timestamp) -> None:
        if self.dirty:
            self._layouts()
        if self.node.nmt.state != "OPERATIONAL":
            return
        for cob, data_ in list(self.pending.items()):
            self._apply(cob, data_)
        self.pending.clear()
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
        values = {0x6041: self.statusword, 0x6064: plant.count, 0x6061: self.mode,
                  0x606C: int(round(plant.velocity_mm_s * self.cpm))}
        for pdo in self.tx:
            cob, kind, layout, objects, count, last = pdo
            frame = layout.pack(*[values.get(i, 0) for i in objects])
            if kind <= 240:
                pdo[4] = count = count + 1
                if kind == 0 or count < kind:
                    continue
                pdo[4] = 0
            elif frame == last:
                continue
            pdo[5] = frame
            self.network.send_message(cob, frame)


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
    for d in drives:
        d.node.nmt.state = "INITIALISING"              # boot-up message
        d.node.nmt.state = "PRE-OPERATIONAL"           # and the heartbeat of 0x1017
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    print("ready", file=sys.stderr, flush=True)
    while not stop:
        time.sleep(0.05)
    for d in drives:
        d.node.nmt.stop_heartbeat()
    network.disconnect()
    return 0


if __name__ == "__main__":
    sys.exit(main())
