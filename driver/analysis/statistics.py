"""The statistics every figure of motioncard is made of: RMS, largest magnitude, percentiles.

Empty input gives NaN (a figure with no samples is unknown, not zero); percentiles skip non-finite
samples (a stale tick's round trip is NaN).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

PERCENTILE_KEYS = {"p50": 50.0, "p99": 99.0, "p999": 99.9}   # key -> percentile


def rms(x) -> float:
    """Root mean square of ``x``, NaN when empty."""
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def max_abs(x) -> float:
    """Largest magnitude in ``x``, NaN when empty."""
    x = np.asarray(x, float)
    return float(np.max(np.abs(x))) if x.size else float("nan")


def percentiles(x, keys: Iterable[str] = ("p50", "p99"), scale: float = 1.0) -> dict[str, float]:
    """``{key: value}`` for keys of PERCENTILE_KEYS and ``"max"``, of the finite samples of ``x`` times
    ``scale`` (1e6: seconds to microseconds); NaN for each when there is none."""
    keys = tuple(keys)
    unknown = [k for k in keys if k not in PERCENTILE_KEYS and k != "max"]
    if unknown:
        raise ValueError(f"percentile key {unknown[0]!r}: must be one of {', '.join([*PERCENTILE_KEYS, 'max'])}")
    v = np.asarray(x, float) * scale
    v = v[np.isfinite(v)]
    return {k: (float(v.max()) if k == "max" else float(np.percentile(v, PERCENTILE_KEYS[k]))) if v.size
            else float("nan") for k in keys}
