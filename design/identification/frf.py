"""Nonparametric frequency response of a velocity loop: Welch cross and auto spectra, with coherence.

H1(f) = S_uv(f) / S_uu(f) and the coherence |S_uv|^2 / (S_uu S_vv), from the cruise segments of the
legs (each detrended on its own, spectra averaged over every Welch window of every segment, so a
reversal between legs never enters a window).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import signal

from machine.errors import MotionCardError


@dataclass(frozen=True)
class FrequencyResponse:
    """A velocity loop's frequency response estimated by Welch's method (H1) with its coherence."""
    freq_hz: np.ndarray
    response: np.ndarray        # complex H1, velocity per velocity command
    coherence: np.ndarray
    windows: int                # Welch windows averaged


def welch_response(segments: Sequence[tuple[np.ndarray, np.ndarray]], period_s: float,
                   window_samples: int = 1024) -> FrequencyResponse:
    """H1 and coherence of (input, output) ``segments`` (pairs of equal-length arrays)."""
    usable = [(u, v) for u, v in segments if len(u) >= window_samples]
    if not usable:
        longest = max((len(u) for u, _ in segments), default=0)
        raise MotionCardError(f"frequency response: no segment of at least {window_samples} samples "
                              f"(longest {longest}); run the experiment longer")
    fs = 1.0 / period_s
    s_uu = s_vv = s_uv = 0.0
    windows = 0
    for u, v in usable:
        kw = dict(fs=fs, nperseg=window_samples, detrend="linear", window="hann")
        n = 1 + (len(u) - window_samples) // (window_samples // 2)
        f, p_uu = signal.welch(u, **kw)
        _, p_vv = signal.welch(v, **kw)
        _, p_uv = signal.csd(u, v, **kw)
        s_uu, s_vv, s_uv = s_uu + n * p_uu, s_vv + n * p_vv, s_uv + n * p_uv
        windows += n
    with np.errstate(divide="ignore", invalid="ignore"):
        h = s_uv / s_uu
        coh = np.abs(s_uv) ** 2 / (s_uu * s_vv)
    return FrequencyResponse(freq_hz=f, response=h, coherence=np.nan_to_num(coh), windows=windows)


def model_deviation(frf: FrequencyResponse, num, den, period_s: float, min_coherence: float = 0.97) -> tuple[float, int]:
    """Median of |H_model / H1 - 1| over the bins (f > 0) where the coherence is at least
    ``min_coherence``, and how many bins that is: how far a parametric model departs from what was
    measured, independent of the noise level that bounds the time-domain fit (nan without such bins)."""
    sel = (frf.coherence >= min_coherence) & (frf.freq_hz > 0)
    if not sel.any():
        return float("nan"), 0
    _, h = signal.freqz(num, den, worN=2 * np.pi * frf.freq_hz[sel] * period_s)
    return float(np.median(np.abs(h / frf.response[sel] - 1.0))), int(sel.sum())
