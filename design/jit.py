"""The compiler of the per-tick kernels: numba, or the same functions interpreted.

Every per-tick law (the controller's blocks in ``driver.control.kernels``, the D/A in
``driver.card.dac``, the plant in ``emulator.plant_kernel``) is written once, as a plain Python
function over float64 arrays and scalars, and decorated with ``kernel``. With numba installed
(a project dependency) ``kernel`` is ``numba.njit(cache=True)``: compiled on first call, the machine
code cached in ``__pycache__`` for the next process. No ``fastmath``: the compiled code does the
same IEEE 754 double operations in the same order as the interpreter, so a kernel's results are
the same bits either way (``tests/driver/control/test_kernels.py`` checks it).

Kernels are compiled without numba's runtime (``_nrt=False``): they allocate nothing (the arrays
are their caller's), so they need no reference counts, and those counts were most of their cost.
Every array a kernel passes to the kernel it calls got an atomic increment and decrement: about 18
ns per call, more than the law itself (a lane of the tick was 207 ns with them, 80 ns without). The
option is numba's own but not a documented one; where a numba has it not, the kernels compile with
the runtime, as before. A plug-in's in-loop law is compiled the same way, so it may not allocate
either (an array made in a law fails to compile, and the case is refused in one line).

Without numba (or with ``MOTIONCARD_KERNELS=interpreted``, to debug a kernel with pdb) the
decorator returns the function unchanged: the same law, slower. ``KERNELS`` says which, and the
runner prints it at start-up (``describe()``).
"""

from __future__ import annotations

import os
from typing import Callable, TypeVar

from machine.errors import MotionCardError

F = TypeVar("F", bound=Callable)

ENV = "MOTIONCARD_KERNELS"
COMPILED, INTERPRETED = "compiled", "interpreted"


def _choose() -> tuple[str, str, Callable | None, Callable | None, str]:
    """(how, the start-up line, the decorator and its uncached twin or None, a problem with the
    environment or '')."""
    raw = os.environ.get(ENV, "")
    wanted = raw.strip().lower() or COMPILED
    problem = ""
    if wanted not in (COMPILED, INTERPRETED):
        problem = f"{ENV}={raw!r}: known are {COMPILED!r} and {INTERPRETED!r}"
        wanted = COMPILED
    if wanted == INTERPRETED:
        return INTERPRETED, f"interpreted ({ENV}={INTERPRETED})", None, None, problem
    try:
        import numba
    except Exception as exc:                     # not installed, or its llvmlite does not load here
        return INTERPRETED, f"interpreted (numba unavailable: {type(exc).__name__}: {exc})", None, None, problem
    flags = {"nogil": True}
    if hasattr(getattr(numba.core.options, "DefaultOptions", None), "_nrt"):
        flags["_nrt"] = False                    # no reference counts (the module docstring)
    return (COMPILED, f"compiled (numba {numba.__version__}, cached in __pycache__)",
            numba.njit(cache=True, **flags), numba.njit(**flags), problem)


KERNELS, _DESCRIPTION, _njit, _uncached, _PROBLEM = _choose()


def kernel(fn: F) -> F:
    """The decorator of a per-tick kernel (see the module docstring)."""
    return fn if _njit is None else _njit(fn)


def kernel_uncached(fn: F) -> F:
    """``kernel`` without the cache: for a function built at run time (a closure over a plug-in's law),
    which numba cannot cache."""
    return fn if _njit is None else _uncached(fn)


def compile_law(fn: Callable) -> Callable:
    """A plug-in's in-loop law as the compiled tick calls it: already a numba function, or compiled here
    (interpreted kernels take it as it is)."""
    if _njit is None or hasattr(fn, "py_func"):
        return fn
    return _uncached(fn)


def check() -> None:
    """Raise ``MotionCardError`` (one line) when ``MOTIONCARD_KERNELS`` names no known way (the CLI
    calls it first; the kernels were decorated compiled meanwhile)."""
    if _PROBLEM:
        raise MotionCardError(_PROBLEM)


def first_call(what: str, call: Callable[[], object]) -> None:
    """Run ``call`` (a kernel's first call, which compiles it or loads it from the cache) before a run
    needs it, so that no tick pays for it; a compiler that fails here is one line naming ``what``, the
    error and the way out, not a traceback."""
    try:
        call()
    except Exception as exc:
        if KERNELS != COMPILED:
            raise
        raise MotionCardError(f"{what}: numba could not compile the kernels ({type(exc).__name__}: {_gist(exc)}); "
                              f"{ENV}={INTERPRETED} runs them as Python") from exc


def _gist(exc: Exception) -> str:
    """The line of a compiler error that says what failed (numba's first lines name only its pipeline
    stage), and the first place in the source outside the installed packages (the law or kernel that
    failed, not numba's own overloads), when it says so."""
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    what = next((ln for ln in lines if not ln.startswith("Failed in ")), lines[0] if lines else type(exc).__name__)
    where = next((ln for ln in lines if ln.startswith('File "') and "site-packages" not in ln), "")
    what = what.rstrip(":")
    return f"{what}, at {where[5:].rstrip(':')}" if where else what


def describe() -> str:
    """One line for the start-up banner: how the kernels run."""
    return f"kernels: {_DESCRIPTION}"
