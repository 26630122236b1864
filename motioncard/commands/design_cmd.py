"""``motioncard design``: compute and show the control design of a machine."""

from __future__ import annotations

import argparse

from .common import add_machine_arg, float_pair, load_machine_arg, write_text_output

HELP = "compute the case A/B/C control design (gains, DOB Q filters, matched ZPETC) and its analysis"

EPILOG = """\
Without --json a readable summary per axis: zeros and their split, gains and achieved damping,
DOB cutoff and robustness margins, feedforward preview, bandwidths. With --json, the versioned
design document (format motioncard.design) that `motioncard run` can load; see design/document.py
for every field. Coefficients are in ascending powers of z^-1.

examples:
  motioncard design
  motioncard design --dob-cutoff-hz 60 --dpf-band-hz 0,100 --plot out/design
  motioncard design --json -o design.json
"""


def add_parser(sub) -> None:
    """Add ``motioncard design`` and its options to ``sub`` (the subparsers)."""
    p = sub.add_parser("design", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_machine_arg(p)
    p.add_argument("--dob-order", type=int, metavar="N", help="order of the DOB Butterworth low-pass (eq. 19)")
    p.add_argument("--dob-cutoff-hz", type=float, metavar="F", help="cutoff of the DOB low-pass, Hz")
    p.add_argument("--dpf-order", type=int, metavar="N", help="order N of the optimal digital pre-filter (eq. 5-13)")
    p.add_argument("--dpf-band-hz", type=float_pair, metavar="LO,HI",
                   help="band over which the DPF minimises |1 - R|, Hz")
    p.add_argument("--case", action="append", default=[], metavar="NAME",
                   help="design a case plug-in's own blocks too (the document's cases.NAME; repeatable; "
                        "motioncard cases lists them)")
    p.add_argument("--json", action="store_true", help="print the design document as JSON")
    p.add_argument("-o", "--output", metavar="FILE", help="write the output to FILE instead of stdout")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures (R_i, T_i, Q N_n, DPF) to DIR")
    p.set_defaults(func=run)


def machine_from_args(machine, args: argparse.Namespace):
    """The machine with the command-line overrides of its design settings, validated like the file."""
    from machine.overrides import with_overrides
    for flag, path, value in (("--dob-order", "design.dob.lpf_order", args.dob_order),
                              ("--dob-cutoff-hz", "design.dob.lpf_cutoff_hz", args.dob_cutoff_hz),
                              ("--dpf-order", "design.feedforward.dpf_order", args.dpf_order),
                              ("--dpf-band-hz", "design.feedforward.dpf_band_hz", args.dpf_band_hz)):
        if value is not None:
            shown = ",".join(f"{v:g}" for v in value) if isinstance(value, (tuple, list)) else f"{value:g}"
            machine = with_overrides(machine, {path: list(value) if isinstance(value, tuple) else value},
                                     source=f"{flag} {shown}")
    return machine


def _case_summary(doc: dict, case) -> str:
    """A plug-in case's part of the text summary: where it comes from, each axis's feedforward."""
    record = doc["cases"][case.name]
    plugin = record["plugin"]
    lines = ["", f"case {case.name}: {case.summary} (plug-in {plugin['distribution']} {plugin['version']})"]
    for name, blocks in record["axes"].items():
        ff = blocks["feedforward"]
        lines.append(f"  {name}: feedforward of {len(ff['num'])} numerator / {len(ff['den'])} denominator "
                     f"coefficients, {ff['preview']} samples of preview")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``motioncard design`` with its parsed ``args``; the exit status."""
    from design import document, report
    from design.machine_design import design_machine

    from driver.control.cases import Case, case_document

    machine = machine_from_args(load_machine_arg(args), args)
    d = design_machine(machine)
    doc = document.build_document(d)
    cases = [Case(name) for name in args.case]
    for case in cases:
        if case.design is None:
            from machine.errors import MotionCardError
            raise MotionCardError(f"--case {case.name}: a built-in case; its blocks are in the document already "
                                  "(--case is for a case plug-in's own design)")
        doc = case_document(machine, doc, case)
    if args.json:
        write_text_output(document.dumps(doc), args.output)
    else:
        write_text_output(report.summary(d) + "".join(_case_summary(doc, c) for c in cases) + "\n", args.output)
    if args.plot:
        import sys

        from design.plots import write_design_plots
        for path in write_design_plots(d, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    return 0
