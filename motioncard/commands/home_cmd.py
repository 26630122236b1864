"""``motioncard home``: find each axis's machine zero (card nodes and CiA 406 encoders: the driver's
sequence; CiA 402: mode 6)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import load_machine_arg
from .run_common import DEFAULT_LOG_DIR, add_run_args, load_design, realtime_settings, run_bus, stamp

HELP = "home the axes: find each one's machine zero (home switch, index pulse, home offset)"

EPILOG = """\
Each axis is homed as its [axes.<n>.homing] table says (method, search and latch velocities,
acceleration, home offset, sequence), one after the other in sequence order, in one scheduler run
logged to MCAP like any run (default logs/<time>-home.mcap; the phases are /events named homing).

Card nodes: the driver runs the method's phases itself in its 1 ms loop (CiA 402 method numbers
3-6, 19-22, 33, 34, 35, 37): e.g. method 5 searches the home switch at the search velocity, stops,
leaves the switch at the latch velocity, and stops at the first index pulse beyond its edge; the
count latched on the index (0x2016) is the home. The node then gets the count offset (0x2018) that
makes the home read home_offset_mm, and its homed flag (0x2019), which it clears when it boots or is
reset. CiA 402 drives: the method, speeds, acceleration and home offset are written by SDO (0x6098,
0x6099, 0x609A, 0x607C), the drive homes itself in mode 6, and the driver waits for its statusword
(bits 12 and 10: homing attained, target reached; bit 13: error) and reads 0x2019. A CiA 401 module
with CiA 406 encoders (profile cia406): the driver's sequence on the switches wired to the module's
inputs ([axes.<n>.io] home_input, ...), methods 19-22, 35, 37 (an encoder latches no index pulse);
then each encoder's preset (0x6003) makes the home read home_offset_mm.

Before homing, positions are the power-on ones: a homing run checks no soft limits, but it stops on
a limit switch (unless the method searches it), on the E-stop and on Ctrl-C like any run. Homing an
emulator that ends with the command homes nothing that stays: start `motioncard emulate` (or use
real nodes) and home with --attach; a machine file with require_homing = true then lets run, table1,
identify and jog --to start only while every node says it is homed.

Exit status: 0 every axis homed, 6 homing failed (a phase found nothing within its distance, or the
drive reported a homing error), 2 refused (bad input, a switch or the E-stop active), 4 limit switch,
5 E-stop, 130 signal, 1 any other fault.

examples:
  motioncard home --attach -i local -c mc0
  motioncard home --axes x --attach -i local -c mc0 --json
  motioncard home --profile cia402 --attach -i local -c mc0
"""


def add_parser(sub) -> None:
    """Add ``motioncard home`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("home", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--axes", metavar="X,Y", help="the axes to home, comma-separated (default all, in sequence order)")
    p.add_argument("--case", default="C", choices=("A", "B", "C"),
                   help="controller of a card node's search moves (default C)")
    p.add_argument("--log", metavar="PATH", help="MCAP file to write")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_run_args(p, circle=False)
    p.set_defaults(func=run)


class HomingSession:
    """What ``run_case`` does around the scheduler for homing (``RunSpec.session``)."""

    def __init__(self, machine, order: list[int]):
        self.machine = machine
        self.order = order
        profiles = {machine.axes[i].profile for i in range(len(machine.axes))}
        if len(profiles) > 1:
            from machine.errors import MotionCardError
            raise MotionCardError("homing a machine that mixes node profiles (" + ", ".join(sorted(profiles)) + ") is "
                                  "not supported: a drive homes itself (mode 6), a card node and a CiA 406 encoder by "
                                  "the driver's sequence; home the axes of each profile with a machine file of that profile")
        from machine.model import Profile
        self.drive = profiles == {Profile.CIA402}
        self.encoders = profiles == {Profile.CIA406}
        self.homing = None

    def before(self, backend) -> None:
        """Before the run: configure the drives' homing (a drive homes itself)."""
        from driver.control.homing import configure_drive_homing
        if self.drive:
            configure_drive_homing(backend, self.machine, self.order)

    def watch(self, card):
        """The run's ``Watch``: the card's searches or the drives' own homing."""
        from driver.control.homing import CardHoming, DriveHoming
        self.homing = (DriveHoming if self.drive else CardHoming)(card, self.order)
        return self.homing

    def after(self, backend, result, recorder) -> None:
        """After the run: apply the homes found (card offsets, encoder presets, drives' results) and log
        them.
        """
        from driver.control.homing import apply_card_homes, apply_encoder_presets, finish_drive_homes
        from driver.control.log_level import LogLevel
        from driver.control.scheduler import RunStatus
        self.homing.unfinished(result.ticks)
        if result.status is RunStatus.COMPLETED:
            finish = finish_drive_homes if self.drive else apply_encoder_presets if self.encoders else apply_card_homes
            finish(backend, self.machine, self.homing)
            failed = [r for r in self.homing.results if not r.ok]
            if failed:
                result.status = RunStatus.HOMING_FAILED
                result.message = "; ".join(f"axis {r.axis}: {r.message}" for r in failed)
        for r in self.homing.results:
            if r.ok:
                recorder.event(LogLevel.INFO, "homed", f"axis {r.axis}: home count {r.home_count}, now at "
                               f"{r.position_mm:.4f} mm, {r.duration_s:.2f} s")
            else:
                recorder.event(LogLevel.ERROR, "homing", f"axis {r.axis}: {r.message}")


def hold_trajectory(machine, seconds: float):
    """The reference a homing run starts from: every axis at rest (relative: where it stands) for ``seconds``."""
    import numpy as np

    from driver.motion.paths import Line
    from driver.motion.trajectory import Trajectory
    n = max(1, int(round(seconds / machine.period_s)))
    return Trajectory(machine.period_s, np.zeros((n, len(machine.axes))), np.zeros(n, bool), (Line((0.0, 0.0), (0.0, 0.0)),),
                      np.zeros(n, dtype=int), None, "homing", {"kind": "home"})


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard home`` with its parsed ``args``; the exit status."""
    from motioncard.run.runner import StopFlag
    with StopFlag() as stop:
        return _home(args, stop)


def _home(args: argparse.Namespace, stop) -> int:
    from driver.control.cases import Case
    from driver.control.homing import drive_homing_timeout_s, homing_order
    from driver.control.scheduler import Mode, RunStatus
    from motioncard.run.runner import RunSpec, exit_code_for, run_case

    machine = load_machine_arg(args)
    order = homing_order(machine, [a.strip() for a in args.axes.split(",")] if args.axes else None)
    session = HomingSession(machine, order)
    if session.drive:         # the drive moves itself: the run lasts as long as its searches may take
        seconds = 1.0 + sum(drive_homing_timeout_s(machine.axes[i].homing) for i in order)
    else:
        seconds = 0.2         # the first phase is planned at rest, from the switches the axis sees
    case = Case.parse(args.case)
    mode = Mode.parse(args.mode)
    choice = run_bus(args)
    doc = load_design(machine, args.design)
    log = Path(args.log) if args.log else DEFAULT_LOG_DIR / f"{stamp()}-home.mcap"
    realtime, emulator_cpu = realtime_settings(args)
    names = ", ".join(machine.axes[i].name for i in order)
    spec = RunSpec(case=case, trajectory=hold_trajectory(machine, seconds), mode=mode, log_path=log, attach=args.attach,
                   label=f"home {names}", realtime=realtime, emulator_cpu=emulator_cpu, emulator_args=args.emulator_arg,
                   needs_homing=False, session=session)
    outcome = run_case(spec, machine, doc, choice, stop, {"label": spec.label})
    r = outcome.result
    results = session.homing.results if session.homing is not None else []
    from machine.model import Profile
    s = {"status": r.status.value, "message": r.message, "log": str(outcome.log_path),
         "profile": Profile.CIA402 if session.drive else Profile.CARD, "axes": [h.as_dict() for h in results],
         **({"stopped_by": r.stopped_by} if r.stopped_by else {})}
    if args.json:
        print(json.dumps(s))
    elif r.status is RunStatus.REFUSED:
        print(f"motioncard: error: {r.message} (log: {outcome.log_path})", file=sys.stderr)
    else:
        print(f"home {names}, {mode.value}: {r.status.value}" + ("" if r.status.ok else f" ({r.message})"))
        for h in results:
            if h.ok:
                extra = "".join(f", {k.replace('_count', '')} at count {getattr(h, k)}" for k in ("switch_count", "index_count")
                                if getattr(h, k) is not None)
                print(f"  {h.axis}: machine zero at encoder count {h.home_count} (method {h.method}){extra}; now at "
                      f"{h.position_mm:.4f} mm; {h.duration_s:.2f} s")
            else:
                print(f"  {h.axis}: not homed: {h.message}")
        print(f"  log: {outcome.log_path}")
    return exit_code_for(r.status)
