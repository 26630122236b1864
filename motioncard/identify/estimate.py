"""From the MCAP log of an identification run to one velocity-loop model per axis, checked.

The log holds everything: the machine the run used, the excitation plans (run metadata, the
trajectory's ``params``), and per tick the D/A code each axis wrote (u = code x LSB x velocity scale,
mm/s of command, exactly what the servo pack got before its own offset) and the position it read
(velocity v_k = (p_k - p_{k-1}) / T). Cruise parts of the legs become segments (cut where feedback
was stale), the last full leg of each axis is held out for validation, and
``design.identification`` fits V(z) and the friction constants and estimates the frequency response.
When the run started its own emulator from the recorded machine, the truth is known: the emulated
plant (``emulator.plant.actual_velocity_loop``), its friction and offset; the result says how far
the model is from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy import signal

from design.identification.excitation import MIN_FULL_LEGS
from design.identification.fit import Segment, VelocityLoopFit, fit_velocity_loop
from design.identification.frf import FrequencyResponse, model_deviation, welch_response
from driver.motion.identification import AxisPart, identification_parts, plans_from_params
from driver.recording.runlog import RunLog
from emulator.plant import actual_velocity_loop
from machine.errors import MotionCardError
from machine.model import Machine

MIN_SEGMENT_SAMPLES = 300
COMPARE_BAND_HZ = (0.1, 100.0)


@dataclass
class AxisIdentification:
    """What identification found for one axis: the fit, the frequency response, and how the run went."""
    axis: str
    fit: VelocityLoopFit
    frf: FrequencyResponse
    segments: int
    held_out_leg: int
    nominal: tuple[list[float], list[float]]               # the file's model before
    truth: tuple[list[float], list[float]] | None = None   # the emulated plant, when known
    truth_friction: dict[str, float] = field(default_factory=dict)
    following_error_max_mm: float = 0.0
    travel_max_mm: float = 0.0                             # largest distance from the start
    dac_saturated_share: float = 0.0
    frf_period_s: float = 0.001

    @cached_property
    def frf_deviation(self) -> tuple[float, int]:
        """(median |V / H1 - 1| where the coherence is >= 0.97, bins): ``design.identification.frf.model_deviation``."""
        return model_deviation(self.frf, self.fit.num, self.fit.den, self.frf_period_s)

    def compare_to_truth(self, band_hz=COMPARE_BAND_HZ, points: int = 400) -> dict[str, float] | None:
        """Largest magnitude error (share), phase error (degrees) over ``band_hz`` and DC gain error."""
        if self.truth is None:
            return None
        dt = self.frf_period_s
        f = np.logspace(math.log10(band_hz[0]), math.log10(band_hz[1]), points)
        w = 2 * np.pi * f * dt
        _, h_id = signal.freqz(self.fit.num, self.fit.den, worN=w)
        _, h_true = signal.freqz(*self.truth, worN=w)
        ratio = h_id / h_true
        true_dc = float(np.sum(self.truth[0]) / np.sum(self.truth[1]))
        return {"magnitude_error_max": float(np.max(np.abs(np.abs(ratio) - 1.0))),
                "phase_error_max_deg": float(np.max(np.abs(np.degrees(np.angle(ratio))))),
                "dc_gain_error": float(self.fit.dc_gain / true_dc - 1.0), "band_hz": list(band_hz)}


@dataclass
class Identification:
    """An identification run's result: every axis's, the log it came from, and whether the true plant
    was known (emulated).
    """
    machine: Machine
    axes: list[AxisIdentification]
    log_path: str
    truth_known: bool


def _by_tick(values: np.ndarray, ticks: np.ndarray, n: int, fill: float = np.nan) -> np.ndarray:
    """``values`` (one per logged row) placed at their ticks, as floats; ``fill`` where no row came."""
    out = np.full(n, fill)
    out[ticks] = values
    return out


def _fresh_runs(ok: np.ndarray, c0: int, c1: int, history: int) -> list[tuple[int, int]]:
    """[a, b) within [c0, c1) where every tick from a - history on is fresh, at least MIN_SEGMENT_SAMPLES long."""
    runs, a = [], None
    for k in range(c0, c1):
        good = bool(ok[max(0, k - history):k + 1].all())
        if good and a is None:
            a = k
        elif not good and a is not None:
            runs.append((a, k))
            a = None
    if a is not None:
        runs.append((a, c1))
    return [(a, b) for a, b in runs if b - a >= MIN_SEGMENT_SAMPLES]


def _segments(part: AxisPart, u: np.ndarray, v: np.ndarray, ok: np.ndarray, history: int,
              legs: list[int]) -> list[Segment]:
    out = []
    for i in legs:
        leg = part.legs[i]
        c0, c1 = (part.start + leg.cruise[0], part.start + leg.cruise[1])
        for a, b in _fresh_runs(ok, c0, min(c1, len(u)), history):
            out.append(Segment(u=u[a - history:b], v=v[a - history:b], direction=leg.direction, history=history))
    return out


def identify_from_log(log: RunLog, orders: tuple[int, int] = (3, 3), window_samples: int = 1024) -> Identification:
    """Fit every axis the identification run in ``log`` excited (module docstring)."""
    run = log.run
    if run.get("kind") != "identify" or log.params.get("kind") != "identify":
        raise MotionCardError(f"{log.path}: holds no identify run (run kind {run.get('kind', log.params.get('kind', '?'))!r}); "
                              "record one with `motioncard identify --out FILE`")
    machine = log.machine
    plans = plans_from_params(log.params)
    parts, ref = identification_parts(machine, plans)
    nb, na = orders
    history = max(nb, na) + 1
    truth_known = run.get("attach", "True") == "False"
    T = machine.period_s
    out = []
    for part in parts:
        sig = log.axes[part.index]
        spec = machine.axes[part.index]
        n = int(sig.tick.max()) + 1 if len(sig.tick) else 0
        end = part.start + part.legs[-1].end
        if n < end:
            raise MotionCardError(f"{log.path}: the run of axis {part.axis} ended at tick {n}, before its "
                                  f"excitation did ({end}): identify needs the whole experiment")
        p = _by_tick(sig.position_mm, sig.tick, n)
        fresh = _by_tick(sig.fresh.astype(float), sig.tick, n, 0.0) > 0.5
        code = _by_tick(sig.dac_code.astype(float), sig.tick, n)
        u = code * spec.command.lsb_v * spec.velocity_scale_mm_s_per_v
        v = np.empty(n)
        v[0] = 0.0
        v[1:] = np.diff(p) / T
        ok = fresh & np.concatenate([[False], fresh[:-1]]) & np.isfinite(u)
        full = [i for i, leg in enumerate(part.legs) if 0 < i < len(part.legs) - 1]
        if len(full) < MIN_FULL_LEGS:
            raise MotionCardError(f"axis {part.axis}: {len(full)} full legs; identify needs at least {MIN_FULL_LEGS} "
                                  "(run longer: --seconds)")
        held_out = full[-1]
        est_legs = [i for i in range(len(part.legs)) if i != held_out]
        est = _segments(part, u, v, ok, history, est_legs)
        val = _segments(part, u, v, ok, history, [held_out])
        fit = fit_velocity_loop(est, val, nb, na)
        # the spectra from whole cruise parts: cut at every late answer, the pieces of a real-time run are
        # too short for Welch windows, and a few windows make the coherence look high whatever the noise
        whole = _segments(part, u, v, np.isfinite(u) & np.isfinite(v), history, list(range(len(part.legs))))
        frf = welch_response([(s.u[s.history:], s.v[s.history:]) for s in whole], T, window_samples)
        k0, k1 = part.start, part.start + part.legs[-1].end
        following = np.abs(ref[k0:k1, part.index] + (p[0] - ref[0, part.index]) - p[k0:k1])
        limit = spec.dac.max_code
        ident = AxisIdentification(
            axis=part.axis, fit=fit, frf=frf, segments=len(est) + len(val), held_out_leg=held_out,
            nominal=(list(spec.velocity_num), list(spec.velocity_den)), frf_period_s=T,
            following_error_max_mm=float(np.nanmax(following)),
            travel_max_mm=float(np.nanmax(np.abs(p[k0:k1] - p[0]))),
            dac_saturated_share=float(np.mean(np.abs(code[k0:k1]) >= limit)))
        if truth_known:
            ident.truth = actual_velocity_loop(spec, machine.emulator)
            em = spec.emulation
            scale = spec.velocity_scale_mm_s_per_v
            ident.truth_friction = {
                "coulomb_friction_mm_s": em.coulomb_friction_mm_s if machine.emulator.friction else 0.0,
                "command_offset_mm_s": em.velocity_command_offset_v * scale if machine.emulator.disturbance else 0.0}
        out.append(ident)
    return Identification(machine=machine, axes=out, log_path=str(log.path), truth_known=truth_known)


def axis_summary(a: AxisIdentification) -> dict[str, Any]:
    """Axis ``a``'s identification as the report's figures."""
    f = a.fit
    s: dict[str, Any] = {
        "axis": a.axis, "velocity_num": f.num, "velocity_den": f.den, "num_std": f.num_std, "den_std": f.den_std,
        "dc_gain": f.dc_gain, "poles_abs": sorted(float(abs(p)) for p in f.poles), "stable": f.stable,
        "fit_percent": f.fit_percent, "validation_fit_percent": f.validation_fit_percent,
        "samples": f.samples, "segments": a.segments, "held_out_leg": a.held_out_leg,
        "coulomb_friction_mm_s": f.coulomb_mm_s, "command_offset_mm_s": f.offset_mm_s,
        "input_constants_mm_s": {"+": f.input_constant_mm_s[1], "-": f.input_constant_mm_s[-1]},
        "arx": {"num": f.arx_num, "den": f.arx_den},
        "frf_median_deviation": a.frf_deviation[0], "frf_coherent_bins": a.frf_deviation[1],
        "following_error_max_mm": a.following_error_max_mm, "travel_max_mm": a.travel_max_mm,
        "dac_saturated_share": a.dac_saturated_share, "problems": list(f.problems)}
    cmp = a.compare_to_truth()
    if cmp is not None:
        s["truth"] = {"velocity_num": a.truth[0], "velocity_den": a.truth[1], **cmp, **a.truth_friction}
    return s
