"""``motioncard eds``: the EDS file of a node's object dictionary (CiA 306), for CANopen tools."""

from __future__ import annotations

import argparse

from machine.model import PROFILES, Profile

from .common import add_machine_arg, load_machine_arg, write_text_output

HELP = "write the EDS file (CANopen electronic data sheet) of an emulated node's object dictionary"

EPILOG = """\
The EDS describes the node as it behaves: CiA 301 communication objects (device type, error
register and history, SYNC, cycle period, consumer and producer heartbeat, identity, SYNC counter
overflow) and the PDOs with their mapping. Profile "card" (the axis's default): the fixed card
layout (the frames of docs/architecture.md), manufacturer objects for the mapped values
(0x2000-0x2023; the switches and index latch 0x2015-0x2017 in TPDO4, off by default) and the axis's
parameters (0x2100-). Profile "cia402": a CiA 402 servo drive in the modes profile position,
profile velocity, homing, interpolated position, cyclic synchronous position and velocity (0x6502;
no torque modes), every object with its range, 4 RPDOs and 4 TPDOs configurable by SDO in
PRE-OPERATIONAL; drive units are encoder increments and increments per second (0x2100 increments
per mm); the drive's position loop is 0x2110 / 0x2111. COB-IDs are relative
($NODEID+0x180) unless --node-id is given. python's canopen library reads it with
canopen.objectdictionary.import_od(FILE, node_id).

examples:
  motioncard eds > card.eds
  motioncard eds --profile cia402 --out drive.eds
  motioncard eds --machine my-mill.toml --axis y --node-id 2 --out y.eds
"""


def add_parser(sub) -> None:
    """Add ``motioncard eds`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("eds", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    p.add_argument("--axis", help="the axis whose node it describes (default the first)")
    p.add_argument("--profile", choices=PROFILES, type=Profile, help="device profile (default: the axis's, `profile` in the machine file)")
    p.add_argument("--node-id", type=int, metavar="N", help="write absolute COB-IDs for this node id")
    p.add_argument("--module", action="store_true",
                   help="the machine's CiA 401 I/O module ([io], the command side of its cia406 axes) instead of an axis's node")
    p.add_argument("--out", metavar="FILE", help="write here (default standard output)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard eds`` with its parsed ``args``; the exit status."""
    from driver.protocol.dictionary import eds_text
    from machine.errors import MotionCardError
    machine = load_machine_arg(args)
    if args.module:
        from driver.protocol.io_dictionary import module_eds_text
        if not machine.io_module_node_id:
            raise MotionCardError(f"--module: {machine.name} has no CiA 401 module ([io] module_node_id)")
        write_text_output(module_eds_text(machine, args.node_id), args.out)
        return 0
    axis = args.axis or machine.axes[0].name
    machine.axis(axis)                                  # a clear error for an unknown axis
    write_text_output(eds_text(machine, axis, args.profile, args.node_id), args.out)
    return 0
