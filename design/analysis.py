"""Frequency responses and the figures read off them: -3 dB bandwidth and the |1 - R| < tol band."""

from __future__ import annotations

import numpy as np

from .tf import DiscreteTF


def frequency_grid(dt_s: float, points: int = 4001) -> np.ndarray:
    """0 .. Nyquist in Hz, inclusive."""
    return np.linspace(0.0, 0.5 / dt_s, points)


def _first_crossing(freqs: np.ndarray, values: np.ndarray, level: float, above: bool) -> float:
    """First frequency where ``values`` crosses ``level`` (upwards if ``above``), interpolated."""
    hit = values > level if above else values < level
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return float(freqs[-1])
    i = int(idx[0])
    if i == 0:
        return 0.0
    v0, v1 = values[i - 1], values[i]
    t = (level - v0) / (v1 - v0) if v1 != v0 else 0.0
    return float(freqs[i - 1] + t * (freqs[i] - freqs[i - 1]))


def bandwidth_3db_hz(tf: DiscreteTF, points: int = 8001) -> float:
    """Lowest frequency where |H| falls below |H(1)| / sqrt(2) (Nyquist if it never does)."""
    f = frequency_grid(tf.dt_s, points)
    mag = np.abs(tf.freqresp(f))
    return _first_crossing(f, mag, mag[0] / np.sqrt(2.0), above=False)


def tracking_band_hz(tf: DiscreteTF, tolerance: float = 0.01, points: int = 8001) -> float:
    """Lowest frequency where |1 - H| exceeds ``tolerance`` (the band of accurate tracking)."""
    f = frequency_grid(tf.dt_s, points)
    err = np.abs(1.0 - tf.freqresp(f))
    return _first_crossing(f, err, tolerance, above=True)


def magnitude_db(h: np.ndarray) -> np.ndarray:
    """20 log10 |h|, in dB (floored at -6000 dB instead of -inf)."""
    return 20.0 * np.log10(np.maximum(np.abs(h), 1e-300))
