"""The design document: what ``motioncard design --json`` writes and the runtime loads.

Format ``motioncard.design``, version 1. All coefficient arrays are in ascending powers of z^-1;
a non-causal numerator (``feedforward.num``, ``R.num``, ``dpf.num``) starts at z^preview, i.e.
``num[0]`` multiplies z^preview. Units: ``position_gain`` and ``velocity_gain`` in 1/s (commanded
mm/s per mm of error), velocity models from velocity command (mm/s) to velocity (mm/s), times in s,
frequencies in Hz.

Top level: ``format``, ``version``, ``software``, ``machine`` {name, source, period_s},
``settings`` {damping, gain_matching, zero_radius, dob {lpf_order, lpf_cutoff_hz},
feedforward {dpf_order, dpf_band_hz}}, ``R`` {num, preview, bandwidth_3db_hz,
tracking_band_1pct_hz}, ``dpf`` {num, preview, alpha, gamma}, ``velocity_gain`` (common Kv or null)
and ``axes.<name>`` with:

* ``velocity_num``, ``velocity_den``: V_i
* ``position_gain``: case A K_p; ``velocity_gain``: K_p V_i(1); ``damping``: achieved;
  ``exact_gain``: the K_p for the exact target damping
* ``closed_loop`` {num, den}: T_i of eq. (1); ``bandwidth_3db_hz``
* ``zeros`` {acceptable, unacceptable}: [re, im] pairs of T_i's numerator zeros
* ``dob`` {q_num, q_den, lpf_num, lpf_den, lpf_order, lpf_cutoff_hz, margins}
* ``feedforward`` {num, den, preview}
* ``margins_case_a``: {gain_low, gain_high, delay_samples}
* ``ccc``: {margins} of the CCC's normal-direction loop, or null without CCC

``tuned`` (case CCFT; null when the machine file has no ``[design.tuned]``): the same machine designed
with the tuned observer low-pass and pre-filter: ``settings`` {dob, feedforward}, ``R``, ``dpf`` and
``axes.<name>`` {dob, feedforward, ccc} as above.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from machine.errors import DesignError
from machine.version import __version__

from .machine_design import MachineDesign
from .stability import Margins

FORMAT = "motioncard.design"
VERSION = 1


def _arr(a) -> list[float]:
    return [float(v) for v in np.asarray(a, dtype=float)]


def _zeros(zs) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in np.asarray(zs, dtype=complex)]


def _margins(m: Margins) -> dict[str, Any]:
    return {"stable": m.stable, "gain_low": m.gain_low, "gain_high": m.gain_high,
            "delay_samples": m.delay_samples}


def _filters(a) -> dict[str, Any]:
    """An axis's observer and feedforward, with the margins the observer gives (cases B, C, CCC)."""
    return {
        "dob": {"q_num": _arr(a.dob.q.num), "q_den": _arr(a.dob.q.den),
                "lpf_num": _arr(a.dob.lpf.num), "lpf_den": _arr(a.dob.lpf.den),
                "lpf_order": a.dob.lpf_order, "lpf_cutoff_hz": a.dob.lpf_cutoff_hz,
                "margins": _margins(a.margins_case_b)},
        "feedforward": {"num": _arr(a.feedforward.num), "den": _arr(a.feedforward.den),
                        "preview": a.feedforward.preview},
        "ccc": None if a.margins_ccc is None else {"margins": _margins(a.margins_ccc)},
    }


def _shaping(d: MachineDesign) -> dict[str, Any]:
    """The matched response R and the pre-filter of a design."""
    ff = d.feedforward
    return {"R": {"num": _arr(ff.r_coeffs), "preview": ff.r_lead, "bandwidth_3db_hz": d.bandwidth_r_hz,
                  "tracking_band_1pct_hz": d.tracking_band_r_hz},
            "dpf": {"num": _arr(ff.dpf.coeffs), "preview": ff.dpf.lead, "alpha": _arr(ff.dpf.alpha),
                    "gamma": _arr(ff.dpf.gamma)}}


def _filter_settings(s) -> dict[str, Any]:
    return {"dob": {"lpf_order": s.dob_lpf_order, "lpf_cutoff_hz": s.dob_lpf_cutoff_hz},
            "feedforward": {"dpf_order": s.dpf_order, "dpf_band_hz": list(s.dpf_band_hz)}}


def _tuned(d: MachineDesign) -> dict[str, Any] | None:
    """Case CCFT's own observer and feedforward ([design.tuned]), or None."""
    t = d.tuned
    if t is None:
        return None
    return {"settings": _filter_settings(t.settings), **_shaping(t),
            "axes": {a.name: _filters(a) for a in t.axes}}


def build_document(d: MachineDesign) -> dict[str, Any]:
    """The design document of ``d``: every coefficient the controllers run on, as JSON-ready values
    (the schema the module docstring gives; ``dumps`` writes it, ``validate_document`` checks it)."""
    s = d.settings
    axes = {}
    for a in d.axes:
        axes[a.name] = {
            "velocity_num": _arr(a.velocity.num),
            "velocity_den": _arr(a.velocity.den),
            "position_gain": a.position.position_gain,
            "velocity_gain": a.position.velocity_gain,
            "damping": a.position.damping,
            "exact_gain": a.position.exact_gain,
            "closed_loop": {"num": _arr(a.position.closed_loop.num), "den": _arr(a.position.closed_loop.den)},
            "bandwidth_3db_hz": a.bandwidth_t_hz,
            "zeros": {"acceptable": _zeros(a.feedforward.split.acceptable_zeros),
                      "unacceptable": _zeros(a.feedforward.split.unacceptable_zeros)},
            **_filters(a),
            "margins_case_a": _margins(a.margins_case_a),
        }
    return {
        "format": FORMAT,
        "version": VERSION,
        "software": f"motioncard {__version__}",
        "machine": {"name": d.machine.name, "source": d.machine.source, "period_s": d.dt_s},
        "settings": {"damping": s.damping, "gain_matching": s.gain_matching, "zero_radius": s.zero_radius,
                     **_filter_settings(s),
                     "contouring": {"ccc_gain_per_s": s.ccc_gain_per_s, "ccc_integral_per_s": s.ccc_integral_per_s,
                                    "friction_lead_ticks": s.friction_lead_ticks}},
        "velocity_gain": d.position.velocity_gain,
        **_shaping(d),
        "axes": axes,
        "tuned": _tuned(d),
    }


def dumps(doc: dict[str, Any]) -> str:
    """The design document as the JSON text logs and files carry (indented, NaN allowed)."""
    return json.dumps(doc, indent=2, allow_nan=True) + "\n"


# -- reading (for the runtime) -------------------------------------------------------------------
def _need(obj: dict, key: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise DesignError(f"design document: {where}{key} is missing")
    return obj[key]


def _coeffs(obj: dict, key: str, where: str) -> list[float]:
    v = _need(obj, key, where)
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                   and math.isfinite(x) for x in v):
        raise DesignError(f"design document: {where}{key} = {str(v)[:60]}: must be a non-empty list of finite numbers")
    return [float(x) for x in v]


def validate_document(doc: Any) -> dict[str, Any]:
    """Check the structure the runtime relies on; return ``doc`` unchanged."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise DesignError(f"design document: format must be {FORMAT!r}, got {str(doc.get('format') if isinstance(doc, dict) else doc)[:40]!r}")
    if doc.get("version") != VERSION:
        raise DesignError(f"design document: version {doc.get('version')!r} is not supported (supported: {VERSION})")
    axes = _need(doc, "axes", "")
    if not isinstance(axes, dict) or not axes:
        raise DesignError("design document: axes must be a non-empty table")
    for name, ax in axes.items():
        w = f"axes.{name}."
        _coeffs(ax, "velocity_num", w)
        _coeffs(ax, "velocity_den", w)
        kp = _need(ax, "position_gain", w)
        if not isinstance(kp, (int, float)) or not math.isfinite(kp) or kp <= 0:
            raise DesignError(f"design document: {w}position_gain = {kp!r}: must be a positive number (1/s)")
        _validate_filters(ax, w)
    tuned = doc.get("tuned")
    if tuned is not None:
        t_axes = _need(tuned, "axes", "tuned.")
        for name in axes:
            _validate_filters(_need(t_axes, name, "tuned.axes."), f"tuned.axes.{name}.")
    return doc


def _validate_filters(ax: dict, w: str) -> None:
    dob = _need(ax, "dob", w)
    _coeffs(dob, "q_num", w + "dob.")
    _coeffs(dob, "q_den", w + "dob.")
    ff = _need(ax, "feedforward", w)
    _coeffs(ff, "num", w + "feedforward.")
    _coeffs(ff, "den", w + "feedforward.")
    pv = _need(ff, "preview", w + "feedforward.")
    if not isinstance(pv, int) or isinstance(pv, bool) or pv < 0:
        raise DesignError(f"design document: {w}feedforward.preview = {pv!r}: must be an integer >= 0")


def load_document(path: str | Path) -> dict[str, Any]:
    """A design document read from ``path`` and validated; a ``DesignError`` naming the file and the
    problem when it cannot be read or is not one."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise DesignError(f"{path}: cannot read design document: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise DesignError(f"{path}: not valid JSON: {exc}") from None
    return validate_document(doc)
