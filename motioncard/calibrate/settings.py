"""The calibration's settings: the circle of the fitted tests and the search's figures. Kept apart
from the fit (scipy.optimize, the batch simulator) so that building the ``motioncard calibrate``
parser, at every ``motioncard`` start, imports no numerics."""

from __future__ import annotations

from dataclasses import dataclass

from machine.errors import MotionCardError


@dataclass(frozen=True)
class Circle:
    """The circular test of Table I: radius (the paper does not give it), direction, measured turns."""
    radius_mm: float = 30.0
    direction: str = "ccw"
    turns: float = 1.0


@dataclass(frozen=True)
class FitSettings:
    """How the calibration searches: seed, generations, population, polish iterations and the circle it
    runs.
    """
    seed: int = 20130601
    generations: int = 60          # differential evolution's maxiter
    population: int = 10           # its popsize: members = population x parameters
    polish: int = 60               # iterations of the compass search that refines its best
    circle: Circle = Circle()

    def check(self) -> None:
        """Refuse settings outside their ranges, naming the range."""
        if not 1 <= self.generations <= 10_000:
            raise MotionCardError(f"generations {self.generations}: must be in [1, 10000]")
        if not 2 <= self.population <= 100:
            raise MotionCardError(f"population {self.population}: must be in [2, 100] (members per parameter)")
        if not 0 <= self.polish <= 1000:
            raise MotionCardError(f"polish {self.polish}: must be in [0, 1000] (compass-search iterations)")
