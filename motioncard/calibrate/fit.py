"""The fit: the candidate whose Table I is nearest the paper's, by scipy's differential evolution over
batch simulations, each generation one batch per (feed, case).

Cost: the mean over the 12 cells of log(twin / paper)^2, so a factor of 2 too high and too low cost
the same and the small figures (case C, 600 mm/min) weigh as much as the large ones, plus 4 x the
mean of how far each log ratio lies beyond log(1.25) (linear, not squared): near the target's edge
a cell outside costs far more than one inside, so when two cells pull against each other (the
reversal friction sets both case B's and case C's contour at 5000 mm/min) the fit brings one in
rather than leaving both just outside. A candidate that
fails (a NaN cell: refused values, a following-error trip) costs 1e3. The search is seeded and runs
``updating="deferred"`` with the whole population per call, so its result depends only on the seed
and the settings: ``motioncard calibrate`` run again gives the same file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy import optimize

from machine.errors import MotionCardError
from machine.model import Machine
from motioncard.calibrate import parameters as par
from motioncard.calibrate.settings import FitSettings
from motioncard.calibrate.table import PAPER_MM, Circle, table_of

FAILED_COST = 1e3
TOLERANCE_LOG = float(np.log(1.25))     # the target: every cell within +-25 % of the paper's
OUTSIDE_WEIGHT = 4.0                    # and each log unit beyond it costs 4 more, linearly


@dataclass
class FitResult:
    """The calibration's best parameter vector, its cost, its Table I cells and what the search took."""
    x: np.ndarray
    cost: float
    cells_mm: np.ndarray
    generations: int
    evaluations: int
    seconds: float
    history: list[float] = field(default_factory=list)    # best cost after each generation


def cost_of(cells_mm: np.ndarray) -> np.ndarray:
    """(candidates,) cost of each row of Table I cells (see the module docstring)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log(cells_mm / PAPER_MM)
    outside = np.maximum(np.abs(r) - TOLERANCE_LOG, 0.0)
    c = np.mean(r * r, axis=-1) + OUTSIDE_WEIGHT * np.mean(outside, axis=-1)
    return np.where(np.isfinite(c), c, FAILED_COST)


def calibrate(base: Machine, settings: FitSettings = FitSettings(),
              progress: Callable[[int, int, float], None] = lambda done, of, best: None) -> FitResult:
    """Fit the emulator's unknowns of ``base`` so that its lockstep Table I matches the paper's:
    differential evolution over the batch simulator, then a compass search, seeded by ``settings``.
    """
    settings.check()
    axes = [a.name for a in base.axes]
    t0 = time.perf_counter()
    history: list[float] = []
    evaluations = 0

    def population_cost(xs: np.ndarray) -> np.ndarray:           # xs: (parameters, candidates)
        nonlocal evaluations
        xs = np.atleast_2d(xs.T)
        candidates = [par.overrides(axes, _snapped(x, axes)) for x in xs]
        evaluations += len(candidates)
        return cost_of(table_of(base, candidates, settings.circle))

    def generation_done(intermediate_result) -> None:
        history.append(float(intermediate_result.fun))
        progress(len(history), settings.generations + settings.polish, history[-1])

    res = optimize.differential_evolution(
        population_cost, par.bounds(axes), integrality=par.integrality(axes), popsize=settings.population,
        maxiter=settings.generations, rng=settings.seed, vectorized=True, updating="deferred", polish=False,
        tol=0.0, callback=generation_done, init="sobol")
    x = _snapped(res.x, axes)
    x = _compass_search(x, float(res.fun), axes, lambda xs: population_cost(np.array(xs).T), settings.polish,
                        lambda i, best: (history.append(best), progress(len(history), settings.generations +
                                                                         settings.polish, best)))
    cells = table_of(base, [par.overrides(axes, x)], settings.circle)[0]
    return FitResult(x=x, cost=float(cost_of(cells[None])[0]), cells_mm=cells, generations=len(history),
                     evaluations=evaluations, seconds=time.perf_counter() - t0, history=history)


def _compass_search(x: np.ndarray, cost: float, axes: Sequence[str], costs: Callable[[list], np.ndarray],
                    iterations: int, done: Callable[[int, float], None]) -> np.ndarray:
    """Refine ``x`` by compass search (Kolda, Lewis, Torczon, SIAM Review 45(3), 2003): each iteration
    evaluates x +- step along every parameter (in units of its bounds' width; an integer parameter moves
    by one) as one batch, moves to the best that improves, else halves the step. Deterministic."""
    params = par.parameters(axes)
    width = np.array([p.hi - p.lo for _, p in params])
    step = 0.1
    for i in range(iterations):
        trial = []
        for j, (_, p) in enumerate(params):
            for sign in (1.0, -1.0):
                t = x.copy()
                t[j] += sign * (1.0 if p.integer else step * width[j])
                t = _snapped(t, axes)
                if not np.array_equal(t, x):
                    trial.append(t)
        c = costs(trial) if trial else np.array([])
        best = int(np.argmin(c)) if c.size else -1
        if best >= 0 and c[best] < cost:
            x, cost = trial[best], float(c[best])
        else:
            step *= 0.5
        done(i, cost)
    return x


def _snapped(x: Sequence[float], axes: Sequence[str]) -> np.ndarray:
    """Integer parameters rounded, every value inside its bounds (differential evolution may land on one)."""
    x = np.array(x, dtype=float)
    for i, (_, p) in enumerate(par.parameters(axes)):
        x[i] = min(max(round(x[i]) if p.integer else x[i], p.lo), p.hi)
    return x
