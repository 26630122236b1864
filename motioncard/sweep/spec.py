"""The sweep specification (TOML) and the list of runs it stands for.

```toml
[run]                       # fixed for every run: the names of `motioncard run`
case = "C"
feed = 5000
radius = 30
[grid]                      # every combination; keys are dotted machine-file fields or run settings
"design.dob.lpf_cutoff_hz" = [40.0, 60.0, 79.577, 120.0]
"feed" = [600, 5000]
[random]                    # n seeded samples, combined with every grid point
n = 100
seed = 1
"axes.x.emulator.mismatch_gain" = { uniform = [0.85, 1.15] }
"axes.y.emulator.static_friction_mm_s" = { normal = [1.0, 0.2] }
```

Everything is checked before any run starts, and each problem is one line naming the key: run
settings against their ranges, machine-file keys by setting them into the machine (the one validator
of machine/overrides.py) with every grid value and with each distribution's centre. A random sample
that falls outside a field's range is not an error of the spec: that run's row says so.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import random
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from driver.control.cases import Case
from machine.errors import MachineError, MotionCardError
from machine.files import read_text
from machine.model import Machine
from machine.overrides import with_overrides

RUN_DEFAULTS: dict[str, Any] = {"case": "C", "feed": 5000.0, "radius": 30.0, "direction": "ccw", "turns": 1.0}
DISTRIBUTIONS = ("uniform", "normal", "choice")
MAX_RUNS = 1_000_000


class SpecError(MotionCardError):
    """A sweep specification that cannot be run, with the key that is wrong."""


def check_run_setting(key: str, value: Any, where: str) -> Any:
    """A run setting (case, feed, radius, direction, turns) as its type, or SpecError naming it."""
    def number(low_open: float, high: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value <= low_open or (high is not None and value > high):
            rng = f"({low_open:g}, {'inf' if high is None else f'{high:g}'}" + (")" if high is None else "]")
            raise SpecError(f"{where}: {key} = {value!r}: must be a number in {rng}")
        return float(value)
    if key == "case":
        if isinstance(value, str):
            try:
                return Case(value).name                   # a registered case, plug-ins too
            except MotionCardError:
                pass
        raise SpecError(f"{where}: case = {value!r}: must be one of {', '.join(Case.names())}")
    if key == "direction":
        if value not in ("ccw", "cw"):
            raise SpecError(f"{where}: direction = {value!r}: must be 'ccw' or 'cw'")
        return value
    if key == "feed":
        return number(0.0, 60000.0)
    if key == "radius":
        return number(0.0, 10000.0)
    if key == "turns":
        return number(0.0, 100.0)
    raise SpecError(f"{where}: {key!r} is neither a run setting ({', '.join(RUN_DEFAULTS)}) nor a dotted "
                    "machine-file field (e.g. design.dob.lpf_cutoff_hz)")


@dataclass(frozen=True)
class Distribution:
    """How a random sweep key is drawn: uniform, normal or a choice."""
    kind: str                       # uniform [low, high], normal [mean, sd], choice [values]
    params: tuple

    def sample(self, rng: random.Random) -> Any:
        """One value drawn with ``rng``."""
        if self.kind == "uniform":
            return rng.uniform(*self.params)
        if self.kind == "normal":
            return rng.gauss(*self.params)
        return rng.choice(self.params)

    @property
    def centre(self) -> Any:
        """The distribution's centre (the mean, the interval's middle, the first choice)."""
        return (self.params[0] + self.params[1]) / 2 if self.kind == "uniform" else self.params[0]


def _distribution(key: str, value: Any, where: str) -> Distribution:
    if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
        raise SpecError(f"{where}: random.{key} = {value!r}: must be one of "
                        "{ uniform = [low, high] }, { normal = [mean, sd] }, { choice = [v1, v2, ...] }")
    kind, params = next(iter(value.items()))
    if not isinstance(params, list) or not params:
        raise SpecError(f"{where}: random.{key}.{kind} = {params!r}: must be a list")
    if kind in ("uniform", "normal"):
        if len(params) != 2 or any(isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p)
                                   for p in params):
            raise SpecError(f"{where}: random.{key}.{kind} = {params!r}: must be two finite numbers")
        if kind == "uniform" and not params[0] < params[1]:
            raise SpecError(f"{where}: random.{key}.uniform = {params!r}: needs low < high")
        if kind == "normal" and not params[1] > 0:
            raise SpecError(f"{where}: random.{key}.normal = {params!r}: needs sd > 0")
    return Distribution(kind, tuple(params))


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its index, the swept values (key -> value) and the settings it runs with."""
    index: int
    values: dict[str, Any]
    settings: dict[str, Any]             # case, feed, radius, direction, turns
    overrides: dict[str, Any]            # dotted machine-file fields

    @property
    def run_id(self) -> str:
        """Stable name of the run: the same values give the same id, whatever the order of the spec."""
        text = json.dumps({**self.settings, **self.overrides}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class SweepSpec:
    """A sweep as its file describes it: the fixed run settings, the grid, the random keys and their
    count.
    """
    source: str
    text: str
    run: dict[str, Any]
    grid: dict[str, list[Any]]
    random: dict[str, Distribution] = field(default_factory=dict)
    n_random: int = 0
    seed: int = 0

    @property
    def swept_keys(self) -> list[str]:
        """Every key the sweep varies: the grid's, then the random ones."""
        return [*self.grid, *self.random]

    def runs(self) -> list[Run]:
        """Every grid point x every random sample (the same n samples at every grid point)."""
        rng = random.Random(self.seed)
        samples = [{k: d.sample(rng) for k, d in self.random.items()} for _ in range(self.n_random)] or [{}]
        grid_points = [dict(zip(self.grid, combo)) for combo in itertools.product(*self.grid.values())] or [{}]
        out = []
        for point in grid_points:
            for sample in samples:
                values = {**point, **sample}
                settings = dict(self.run)
                overrides = {}
                for k, v in values.items():
                    if k in RUN_DEFAULTS:
                        settings[k] = v
                    else:
                        overrides[k] = v
                out.append(Run(len(out), values, settings, overrides))
        return out


def load_spec(path: str | Path, machine: Machine) -> SweepSpec:
    """Read and validate the sweep file ``path`` for ``machine``."""
    return parse_spec(read_text(path, "sweep spec", SpecError), machine, str(path))


def parse_spec(text: str, machine: Machine, source: str = "<spec>") -> SweepSpec:
    """Read and check a spec against ``machine`` (module docstring); SpecError on the first problem."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: not valid TOML: {exc}") from None
    unknown = [k for k in data if k not in ("run", "grid", "random")]
    if unknown:
        raise SpecError(f"{source}: unknown table {unknown[0]!r} (allowed: run, grid, random)")
    run = dict(RUN_DEFAULTS)
    for k, v in data.get("run", {}).items():
        if k not in RUN_DEFAULTS:
            raise SpecError(f"{source}: run.{k}: unknown run setting (allowed: {', '.join(RUN_DEFAULTS)})")
        run[k] = check_run_setting(k, v, source)
    grid: dict[str, list[Any]] = {}
    for k, values in data.get("grid", {}).items():
        if not isinstance(values, list) or not values:
            raise SpecError(f"{source}: grid.{k} = {values!r}: must be a non-empty list of values")
        grid[k] = [_check_value(k, v, machine, f"{source}: grid") for v in values]
    rnd = dict(data.get("random", {}))
    n = rnd.pop("n", 0)
    seed = rnd.pop("seed", 0)
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_RUNS:
        raise SpecError(f"{source}: random.n = {n!r}: must be an integer in [0, {MAX_RUNS}]")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise SpecError(f"{source}: random.seed = {seed!r}: must be an integer")
    dists = {k: _distribution(k, v, source) for k, v in rnd.items()}
    if dists and n == 0:
        raise SpecError(f"{source}: random has distributions but n = 0: set random.n to the number of samples")
    for k, d in dists.items():
        if k in grid:
            raise SpecError(f"{source}: {k} is both in grid and in random")
        for v in (d.params if d.kind == "choice" else (d.centre,)):
            _check_value(k, v, machine, f"{source}: random")
    spec = SweepSpec(source, text, run, grid, dists, n if dists else 0, seed)
    total = math.prod(len(v) for v in grid.values()) * max(spec.n_random, 1)
    if not grid and not dists:
        raise SpecError(f"{source}: nothing to sweep: give [grid] values or [random] distributions")
    if total > MAX_RUNS:
        raise SpecError(f"{source}: {total} runs: at most {MAX_RUNS}")
    return spec


def _check_value(key: str, value: Any, machine: Machine, where: str) -> Any:
    if key in RUN_DEFAULTS or "." not in key:
        return check_run_setting(key, value, where)
    try:
        with_overrides(machine, {key: value}, source=where)
    except MachineError as exc:
        raise SpecError(str(exc)) from None
    return value
