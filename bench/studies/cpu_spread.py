"""How far another CPU's rounding can move the design and the lockstep Table I: the spread, measured.

Another CPU changes the last bits of three kinds of numbers here: BLAS and LAPACK results (OpenBLAS
picks its kernel per CPU; the design's np.roots, np.convolve, solves and least squares), and numpy's
transcendental functions (on AVX-512 machines numpy computes float64 sin, cos, exp, ... with SVML,
up to 4 ulp from glibc). Each child process below computes the machine's design and its 12 Table I
cells (``motioncard/calibrate/table.py``, the lockstep batch simulator) with one kind of result
moved by a random 0, +-1 or +-2 ulp, element by element, from a seeded generator:

* ``design``: the outputs of np.roots, np.convolve, np.linalg.solve / lstsq / eigvals and
  numpy's Gauss-Legendre rule (what another BLAS/LAPACK kernel does to the design);
* ``libm``: the outputs of np.sin, np.cos, np.exp, np.tanh, np.arctan2, np.log, np.sqrt (what SVML
  does to the trajectory, the batch plant's friction and the metrics).

It prints the largest relative change of the DPF's alpha (of its largest coefficient) and of each
cell against the unperturbed run. The OpenBLAS kernels themselves can be compared by running this
by hand under each, one command at a time (``OPENBLAS_CORETYPE=Prescott .venv/bin/python
bench/studies/cpu_spread.py``; never in tests): the unperturbed cells it prints must then agree digit for
digit.

    .venv/bin/python bench/studies/cpu_spread.py [--machine dyna1007-twin] [--seeds 4]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

DESIGN_CALLS = (("", "roots"), ("", "convolve"), ("linalg", "solve"), ("linalg", "lstsq"),
                ("linalg", "eigvals"), ("polynomial.legendre", "leggauss"))
LIBM_CALLS = tuple(("", f) for f in ("sin", "cos", "exp", "tanh", "arctan2", "log", "sqrt"))


def _nudge(np, rng, y):
    """y with each float64 element moved by a random 0, +-1 or +-2 ulp (complex: both parts)."""
    if isinstance(y, tuple):
        return (_nudge(np, rng, y[0]),) + y[1:]
    if isinstance(y, np.ndarray) and y.size and y.dtype == np.complex128:
        return _nudge(np, rng, y.real.copy()) + 1j * _nudge(np, rng, y.imag.copy())
    if isinstance(y, np.ndarray) and y.size and y.dtype == np.float64:
        steps = rng.integers(-2, 3, size=y.shape)
        out = y.copy()
        for s in (1, 2):
            up, down = steps >= s, steps <= -s
            out[up] = np.nextafter(out[up], np.inf)
            out[down] = np.nextafter(out[down], -np.inf)
        return out
    return y


def _perturb(np, calls, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for module_path, name in calls:
        module = np
        for part in filter(None, module_path.split(".")):
            module = getattr(module, part)
        original = getattr(module, name)
        setattr(module, name, lambda *a, _f=original, **k: _nudge(np, rng, _f(*a, **k)))


def child(machine: str, mode: str, seed: int) -> None:
    import numpy as np
    if mode != "none":
        _perturb(np, DESIGN_CALLS if mode == "design" else LIBM_CALLS, seed)
    from machine.model import load_machine
    from motioncard.calibrate.table import table_of
    from motioncard.sweep.runs import design_document
    m = load_machine(machine)
    alpha = design_document(m)["dpf"]["alpha"]         # the document table_of's runs use (cached)
    print(json.dumps({"alpha": alpha, "cells": [float(c) for c in table_of(m, [{}])[0]]}))


def _run(machine: str, mode: str, seed: int) -> dict:
    out = subprocess.run([sys.executable, __file__, "--machine", machine, "--child", mode, str(seed)],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def kernel() -> str:
    try:
        import threadpoolctl
    except ImportError:
        return "unknown (threadpoolctl is not installed)"
    info = [i for i in threadpoolctl.threadpool_info() if i.get("internal_api") == "openblas"]
    return info[0].get("architecture", "?") if info else "no OpenBLAS"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machine", default="dyna1007-twin")
    ap.add_argument("--seeds", type=int, default=4, help="perturbed runs of each kind (default 4)")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "SEED"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.machine, args.child[0], int(args.child[1]))
        return 0
    from motioncard.calibrate.table import CELLS, cell_label
    base = _run(args.machine, "none", 0)
    print(f"machine {args.machine}, OpenBLAS kernel {kernel()}, {args.seeds} perturbed runs of each kind")
    amax = max(abs(a) for a in base["alpha"])
    spread = {}
    for mode in ("design", "libm"):
        runs = [_run(args.machine, mode, seed) for seed in range(1, args.seeds + 1)]
        d_alpha = max(abs(a - b) for r in runs for a, b in zip(r["alpha"], base["alpha"])) / amax
        spread[mode] = [max(abs(r["cells"][i] / base["cells"][i] - 1) for r in runs) for i in range(len(CELLS))]
        print(f"{mode:>6} +-2 ulp: DPF alpha moves {d_alpha:.2g} of its largest coefficient")
    print(f"{'cell':<20} {'unperturbed, mm':>16} {'design':>9} {'libm':>9}   (largest relative change)")
    for i, c in enumerate(CELLS):
        print(f"{cell_label(c):<20} {base['cells'][i]:16.10g} {spread['design'][i]:9.2g} {spread['libm'][i]:9.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
