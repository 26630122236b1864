"""Numbers published in Yeh & Sun (2013), Section IV: the known answers tests and reports compare to."""

import enum
from typing import NamedTuple

import numpy as np

from machine.errors import MotionCardError

V_X_NUM = np.array([0.0, -0.00437948, 0.04225802, 0.09618655])
V_X_DEN = np.array([1.0, -0.88944678, 0.23980063, -0.19529895])
V_Y_NUM = np.array([0.0, -0.00141126, 0.04402946, 0.09340968])
V_Y_DEN = np.array([1.0, -0.83356582, -0.04295967, 0.03239339])

# Case B observer filters (the paper prints 0.024859747 for Q_x num[1]; every other entry has 8 digits)
Q_X_NUM = np.array([0.00497194, 0.024859747, 0.04971949, 0.04971949, 0.02485974, 0.00497194])
Q_X_DEN = np.array([1.0, -2.94719898, 3.23989221, -1.20983151, -0.4541163, 0.52748002, -0.14373367, 0.00883831])
Q_Y_NUM = np.array([0.00511975, 0.02559877, 0.05119755, 0.05119755, 0.02559877, 0.00511975])
Q_Y_DEN = np.array([1.0, -2.91517429, 3.16186245, -1.1599981, -0.41974012, 0.46329684, -0.11089379, 0.00293275])



class PaperCase(enum.StrEnum):
    """The paper's three control cases, Table I's columns (the driver's ``Case.A``, ``Case.B`` and
    ``Case.C`` name theirs as ``paper_case``); a ``PaperCase`` equals and hashes as its name."""
    A = "A"            # position control only
    B = "B"            # A + the disturbance observer (eq. 19)
    C = "C"            # B + the matched ZPETC feedforward with the optimal DPF (eqs. 1-14)


class TableICell(NamedTuple):
    """One cell of Table I: the RMS errors of a circular test, in mm."""
    contour_rms_mm: float
    tracking_rms_mm: float


FEEDS_MM_MIN = (5000.0, 600.0)     # Table I's two feeds, mm/min

# Table I: RMS (contour, tracking) errors in mm by (feed in mm/min, case)
TABLE_I: dict[tuple[float, PaperCase], TableICell] = {
    (5000.0, PaperCase.A): TableICell(0.0242, 1.2028), (5000.0, PaperCase.B): TableICell(0.0145, 1.1750),
    (5000.0, PaperCase.C): TableICell(0.0041, 0.0052),
    (600.0, PaperCase.A): TableICell(0.0321, 0.2046), (600.0, PaperCase.B): TableICell(0.0016, 0.1521),
    (600.0, PaperCase.C): TableICell(0.0016, 0.0019),
}


def paper_case(case) -> PaperCase | None:
    """The paper's case for ``case`` (a ``PaperCase``, a driver ``ControlCase`` or a name, any
    letter case); None for a case beyond the paper (CCC, a plug-in's)."""
    name = str(getattr(case, "name", case)).upper()
    return PaperCase(name) if name in PaperCase.__members__ else None


def table_i(feed_mm_min: float, case) -> TableICell:
    """Table I's cell for ``case`` (as ``paper_case`` takes it) at ``feed_mm_min``; raises, naming the
    published feeds and cases, for anything else."""
    which = paper_case(case)
    if which is None or float(feed_mm_min) not in FEEDS_MM_MIN:
        raise MotionCardError(f"Table I has no cell for case {getattr(case, 'name', case)!r} at {feed_mm_min!r} "
                              f"mm/min: its cases are {', '.join(PaperCase)} and its feeds "
                              f"{' and '.join(f'{f:g}' for f in FEEDS_MM_MIN)} mm/min")
    return TABLE_I[(float(feed_mm_min), which)]
