"""The control cases: each a registered ``ControlCase`` (the laws it composes, its design inputs, its
one-line document), the paper's and this project's built in, others from plug-in packages.

Built in: the paper's A (position control, 0.707 damping, matched K_v), B (A + the disturbance
observer, eq. 19), C (B + the matched ZPETC feedforward with the optimal DPF, eqs. 1-14), and beyond
the paper CCC, CFF, CCF (C + cross-coupled control, friction feedforward, both) and CCFT (CCF with
[design.tuned]'s observer and pre-filter).

A plug-in package adds a case by naming a ``ControlCase`` (or a function returning one) in its
``pyproject.toml``::

    [project.entry-points."motioncard.cases"]
    my-case = "my_package.cases:CASE"

Its laws are the built-in blocks (PID with the case A gain, observer, feedforward filter, CCC,
friction feedforward), chosen by its flags; what it brings is the design of the feedforward, the
block outside the loop (so the loop, its margins and the observer stay those of the design
document): ``design(machine, design_doc)`` returns, per axis, the filter as the design document
writes one::

    {"x": {"feedforward": {"num": [...], "den": [...], "preview": 3}}, "y": {...}}

(num from z^preview downwards, den causal in z^-1 and monic, preview in samples; an axis left out
keeps case C's).

A plug-in may also run a law of its own in the loop: ``law``, a function ``law(params, state,
signals) -> mm/s`` (float arrays: the axis's parameters and state, its row of the tick's signals,
``driver.control.kernels.G_*``), called every tick after the position controller and the observer,
its result added to the velocity command; its design sizes it per axis as ``{"law": {"params":
[...], "state": N}}``. It is compiled into the tick (``kernels.tick_with_law``); a law whose
signature is not (params, state, signals) is refused at registration, one that does not compile
when the controller is built, each in one line naming the plug-in.
``case_document`` runs it once and keeps the result, with the plug-in's name and version, in the
design document under ``cases`` (so a run's log replays without the plug-in); every path that runs
a case (the scheduler, lockstep, the pure and batch simulations, replay --check, sweeps) reads it
there. A plug-in that fails to import, is not a ``ControlCase``, takes a built-in name, or whose
design raises or returns blocks that are malformed or unstable is one line naming it; the built-in
cases are not affected.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field, replace
from importlib import metadata
from typing import Any, Callable, Iterator

import numpy as np

from machine.errors import MotionCardError, PluginError
from machine.paper import PaperCase

GROUP = "motioncard.cases"
DESIGN_KEYS = {"feedforward": ("num", "den", "preview"),   # what a plug-in designs, per axis
               "law": ("params", "state")}


@dataclass(frozen=True)
class CasePlugin:
    """Where a plug-in case comes from: its entry point and the distribution that declares it.

    Attributes
    ----------
    entry_point : str
        The entry point's name in the group motioncard.cases (the case's name).
    target : str
        The object it loads, as "module:attribute".
    distribution : str
        The installed distribution that declares it.
    version : str
        Its version.
    """
    entry_point: str
    target: str
    distribution: str
    version: str

    def metadata(self) -> dict[str, str]:
        """What a log records of the plug-in: its entry point, target, distribution and version."""
        return {"entry_point": self.entry_point, "target": self.target, "distribution": self.distribution,
                "version": self.version}

    @property
    def label(self) -> str:
        """One line naming the plug-in, its target and the distribution it came from."""
        return f"{self.entry_point} ({self.target}, from {self.distribution} {self.version})"


@dataclass(frozen=True, eq=False)
class ControlCase:
    """One control case: the blocks it runs and where their design comes from.

    Attributes
    ----------
    name : str
        The name commands and logs use ("C", "CCF", a plug-in's), unique case-insensitively.
    summary : str
        One line: what it is (``motioncard cases``, --help, the design document)
    observer : bool
        The disturbance observer (eq. 19)
    feedforward : bool
        A feedforward filter with preview (case C: the matched ZPETC, eq. 4)
    coupled : bool
        Cross-coupled control of the first two axes.
    friction_feedforward : bool
        Friction feedforward at the reference velocity.
    tuned : bool
        Observer and feedforward from the design's ``tuned`` part.
    paper : bool
        One of the paper's cases (Table I has figures for it)
    design : Callable[[Any, dict], dict] | None
        A plug-in's feedforward per axis (module docstring)
    plugin : CasePlugin | None
        Where a plug-in case comes from (None: built in).
    law : Callable | None
        A plug-in's in-loop law(params, state, signals) -> mm/s (module docstring)
    """
    name: str
    summary: str
    observer: bool
    feedforward: bool
    coupled: bool = False
    friction_feedforward: bool = False
    tuned: bool = False
    paper: bool = False
    design: Callable[[Any, dict], dict] | None = None
    plugin: CasePlugin | None = field(default=None, compare=False)
    law: Callable | None = None

    @property
    def paper_case(self) -> PaperCase | None:
        """Table I's column for this case (``machine.paper.TABLE_I``); None for a case beyond the paper."""
        return PaperCase(self.name) if self.paper else None

    @property
    def value(self) -> str:
        """The case's name, as the Enum it replaced gave it (``Case.C.value == 'C'``)."""
        return self.name

    def __repr__(self) -> str:
        return f"<ControlCase {self.name}{' from ' + self.plugin.label if self.plugin else ''}>"

    def laws(self) -> dict[str, bool]:
        """Which blocks the case composes (observer, feedforward, coupling, friction feedforward, an in-loop law)."""
        return {"observer": self.observer, "feedforward": self.feedforward, "coupled": self.coupled,
                "friction_feedforward": self.friction_feedforward, "law": self.law is not None}


BUILT_IN = (
    ControlCase("A", "position control, 0.707 damping, matched Kv", observer=False, feedforward=False, paper=True),
    ControlCase("B", "A + disturbance observer (eq. 19)", observer=True, feedforward=False, paper=True),
    ControlCase("C", "B + matched ZPETC feedforward with the optimal DPF (eqs. 1-14)", observer=True,
                feedforward=True, paper=True),
    ControlCase("CCC", "C + cross-coupled control (Koren 1980; variable gain for circles, Koren & Lo 1991)",
                observer=True, feedforward=True, coupled=True),
    ControlCase("CFF", "C + friction feedforward at the reference velocity (Armstrong-Helouvry et al. 1994)",
                observer=True, feedforward=True, friction_feedforward=True),
    ControlCase("CCF", "C + cross-coupled control + friction feedforward", observer=True, feedforward=True,
                coupled=True, friction_feedforward=True),
    ControlCase("CCFT", "CCF with the paper's DOB (eq. 19) and DPF (eqs. 5-13) at [design.tuned]'s settings",
                observer=True, feedforward=True, coupled=True, friction_feedforward=True, tuned=True),
)


class CaseRegistry:
    """Every case by name (case-insensitive): the built-in ones as attributes (``Case.C``), the
    installed plug-ins' loaded on first use. ``Case("C")`` looks one up, iterating gives them all."""

    def __init__(self, built_in: tuple[ControlCase, ...]):
        self._built_in = {c.name: c for c in built_in}
        for c in built_in:
            setattr(self, c.name, c)
        self._plugins: dict[str, ControlCase] | None = None
        self._problems: list[str] = []

    # -- plug-ins -------------------------------------------------------------------------------
    def _load(self) -> dict[str, ControlCase]:
        if self._plugins is None:
            self._plugins, self._problems = {}, []
            for ep in metadata.entry_points(group=GROUP):
                case, problem = _load_plugin(ep, self._built_in, self._plugins)
                if case is not None:
                    self._plugins[case.name.upper()] = case
                if problem:
                    self._problems.append(problem)
        return self._plugins

    def reload(self) -> None:
        """Look the installed plug-ins up again (after installing one in the same process)."""
        self._plugins = None

    def problems(self) -> list[str]:
        """One line per plug-in that could not be registered."""
        self._load()
        return list(self._problems)

    # -- lookup ---------------------------------------------------------------------------------
    def __iter__(self) -> Iterator[ControlCase]:
        yield from self._built_in.values()
        yield from sorted(self._load().values(), key=lambda c: c.name)

    def names(self) -> list[str]:
        """Every case's name, built-in ones first."""
        return [c.name for c in self]

    def __call__(self, name: str) -> ControlCase:
        key = str(name).upper()
        for c in self._built_in.values():
            if c.name.upper() == key:
                return c
        found = self._load().get(key)
        if found is None:
            broken = f" ({'; '.join(self._problems)})" if self._problems else ""
            raise MotionCardError(f"case {name!r}: must be one of {', '.join(self.names())}{broken}")
        return found

    def parse(self, text: str) -> ControlCase:
        """The case named ``text`` (an argparse ``type``)."""
        return self(text)

    def parse_list(self, text: str) -> list[ControlCase]:
        """A comma-separated list of cases ("A,C"), or "all" for every case, in the order given."""
        if text.strip().lower() == "all":
            return list(self)
        cases = [self(part.strip()) for part in text.split(",") if part.strip()]
        if not cases:
            raise MotionCardError(f"cases {text!r}: name at least one of {', '.join(self.names())}, or all")
        if len(set(map(id, cases))) != len(cases):
            raise MotionCardError(f"cases {text!r}: a case is named twice")
        return cases

    def of_log(self, name: str, design_doc: dict[str, Any]) -> ControlCase:
        """The case a log ran: the registered one, or for a plug-in that is not installed here the
        laws its design document recorded (its blocks are in the document: nothing to design)."""
        try:
            return self(name)
        except MotionCardError:
            record = (design_doc.get("cases") or {}).get(name)
            if record is None:
                raise
            laws = record["laws"]
            info = record.get("plugin") or {}
            plugin = CasePlugin(info.get("entry_point", name), info.get("target", "?"),
                                info.get("distribution", "?"), info.get("version", "?"))
            return ControlCase(name, record.get("summary", ""), observer=bool(laws["observer"]),
                               feedforward=bool(laws["feedforward"]), coupled=bool(laws["coupled"]),
                               friction_feedforward=bool(laws["friction_feedforward"]), design=_recorded, plugin=plugin,
                               law=MISSING_LAW if laws.get("law") else None)


def _recorded(machine, design_doc):                   # a logged plug-in case: its design is in the document
    raise MotionCardError("the case's plug-in is not installed and its design document has no design of it")


def MISSING_LAW(params, state, signals):              # a logged plug-in case's in-loop law: code, not in the log
    """The in-loop law of a logged plug-in case that is not installed here: raises, naming why."""
    raise MotionCardError("the case's in-loop law is its plug-in's code, which is not installed here")


LAW_PARAMETERS = ("params", "state", "signals")


def law_signature_problem(law: Any) -> str:
    """'' when ``law`` can be an in-loop law (a function of exactly (params, state, signals)), else why not."""
    if not callable(law):
        return f"law is a {type(law).__name__}, not a function (params, state, signals) -> mm/s"
    try:
        sig = inspect.signature(getattr(law, "py_func", law))
    except (TypeError, ValueError):
        return "law has no signature to check: it must be a function (params, state, signals) -> mm/s"
    kinds = [p.kind for p in sig.parameters.values()]
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    if len(kinds) != 3 or any(k not in positional for k in kinds):
        return f"law{sig} must take exactly (params, state, signals) and return the mm/s to add"
    return ""


def _load_plugin(ep, built_in: dict[str, ControlCase], taken: dict[str, ControlCase]):
    dist = getattr(ep, "dist", None)
    plugin = CasePlugin(ep.name, ep.value, dist.name if dist else "?", dist.version if dist else "?")
    where = f"case plug-in {plugin.label}"
    try:
        obj = ep.load()
        if callable(obj) and not isinstance(obj, ControlCase):
            obj = obj()
    except Exception as exc:            # a plug-in's failure of any kind: name it, keep the others
        return None, f"{where} failed to import: {type(exc).__name__}: {exc}"
    if not isinstance(obj, ControlCase):
        return None, f"{where} is a {type(obj).__name__}, not a ControlCase (driver/control/cases.py)"
    if obj.name.upper() in {n.upper() for n in built_in}:
        return None, f"{where} is named {obj.name!r}, a built-in case's name: it is ignored"
    if obj.name.upper() in taken:
        return None, f"{where} is named {obj.name!r}, as {taken[obj.name.upper()].plugin.label}: it is ignored"
    if not obj.name or not obj.name.replace("-", "").replace("_", "").isalnum():
        return None, f"{where}: name {obj.name!r} must be letters, digits, '-' or '_'"
    if obj.tuned:
        return None, f"{where}: tuned = true is case CCFT's; a plug-in brings its own design instead"
    if obj.design is not None and not callable(obj.design):
        return None, f"{where}: design is a {type(obj.design).__name__}, not a function (machine, design_doc)"
    if obj.law is not None:
        problem = law_signature_problem(obj.law)
        if problem:
            return None, f"{where}: {problem}"
    return replace(obj, plugin=plugin), None


Case = CaseRegistry(BUILT_IN)


def case_document(machine, design_doc: dict[str, Any], case: ControlCase) -> dict[str, Any]:
    """``design_doc`` with ``case``'s own design under ``cases`` (a plug-in's blocks, validated), or
    ``design_doc`` itself for a case without one or a document that already has it."""
    if case.design is None:
        return design_doc
    who = f"case {case.name} (plug-in {case.plugin.label})" if case.plugin else f"case {case.name}"
    names = [a.name for a in machine.axes]
    recorded = (design_doc.get("cases") or {}).get(case.name)
    if recorded is not None:                  # designed before (a --design file, a log): checked, not redone
        if not isinstance(recorded, dict) or not isinstance(recorded.get("axes"), dict):
            raise MotionCardError(f"design document: cases.{case.name} must be a table with 'axes'")
        _validated(recorded["axes"], names, case, f"design document: cases.{case.name}")
        return design_doc
    try:
        blocks = case.design(machine, design_doc)
    except MotionCardError as exc:
        raise PluginError(f"{who}: {exc}") from None
    except Exception as exc:            # the plug-in's own failure
        raise PluginError(f"{who}: its design raised {type(exc).__name__}: {exc}") from None
    axes = _validated(blocks, names, case, who)
    record = {"summary": case.summary, "laws": case.laws(), "axes": axes,
              "plugin": case.plugin.metadata() if case.plugin else None}
    return {**design_doc, "cases": {**(design_doc.get("cases") or {}), case.name: record}}


def _validated(blocks: Any, names: list[str], case: ControlCase, who: str) -> dict[str, Any]:
    if not isinstance(blocks, dict):
        raise PluginError(f"{who}: its design returned a {type(blocks).__name__}, not {{axis: {{block: ...}}}}")
    unknown = [n for n in blocks if n not in names]
    if unknown:
        raise PluginError(f"{who}: its design has an axis {unknown[0]!r}; the machine has {', '.join(names)}")
    out: dict[str, Any] = {}
    for name, parts in blocks.items():
        if not isinstance(parts, dict):
            raise PluginError(f"{who}: axis {name}: a {type(parts).__name__}, not {{block: ...}}")
        axis: dict[str, Any] = {}
        for block, value in parts.items():
            if block not in DESIGN_KEYS:
                raise PluginError(f"{who}: axis {name}: block {block!r} is not one a plug-in designs "
                                      f"({', '.join(DESIGN_KEYS)})")
            if block == "feedforward" and not case.feedforward or block == "law" and case.law is None:
                raise PluginError(f"{who}: axis {name}: designs a {block} but the case does not run one")
            axis[block] = _block(value, block, f"{who}: axis {name}: {block}")
        out[name] = axis
    return out


def _block(value: Any, block: str, where: str) -> dict[str, Any]:
    keys = DESIGN_KEYS[block]
    if not isinstance(value, dict) or set(value) != set(keys):
        got = sorted(value) if isinstance(value, dict) else type(value).__name__
        raise MotionCardError(f"{where}: must have exactly {', '.join(keys)} (it has {got})")
    if block == "law":
        return _law_block(value, where)
    out = {}
    for key in keys:
        if key == "preview":
            p = value[key]
            if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= 1000:
                raise MotionCardError(f"{where}: preview = {p!r}: must be an integer 0-1000 (samples)")
            out[key] = p
            continue
        try:
            coeffs = [float(c) for c in value[key]]
        except (TypeError, ValueError):
            raise MotionCardError(f"{where}: {key} must be a list of numbers") from None
        if not coeffs or not all(math.isfinite(c) for c in coeffs):
            raise MotionCardError(f"{where}: {key} must be a non-empty list of finite numbers")
        out[key] = coeffs
    den = out["den"]
    if den[0] != 1.0:
        raise MotionCardError(f"{where}: the denominator must be monic (first coefficient 1, it is {den[0]!r})")
    radius = float(np.max(np.abs(np.roots(den)))) if len(den) > 1 else 0.0
    if radius >= 1.0:
        raise MotionCardError(f"{where}: unstable: a pole of radius {radius:.6g} (all must lie inside the unit circle)")
    return out


def _law_block(value: dict[str, Any], where: str) -> dict[str, Any]:
    """An in-loop law's design: its parameters (finite numbers, up to 256) and its state size (0-256)."""
    try:
        params = [float(c) for c in value["params"]]
    except (TypeError, ValueError):
        raise MotionCardError(f"{where}: params must be a list of numbers") from None
    if len(params) > 256 or not all(math.isfinite(c) for c in params):
        raise MotionCardError(f"{where}: params must be at most 256 finite numbers (it has {len(params)})")
    n = value["state"]
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 256:
        raise MotionCardError(f"{where}: state = {n!r}: must be an integer 0-256 (the law's state values)")
    return {"params": params, "state": n}
