"""The readable summary of a machine design (``motioncard design`` without ``--json``)."""

from __future__ import annotations

import numpy as np

from .machine_design import MachineDesign
from .stability import MAX_GAIN_FACTOR, Margins


def _zeros(zs) -> str:
    zs = np.asarray(zs, dtype=complex)
    if zs.size == 0:
        return "none"
    parts = []
    for z in zs:
        txt = f"{z.real:.5g}" if abs(z.imag) < 1e-12 else f"{z.real:.5g}{z.imag:+.5g}j"
        parts.append(f"{txt} (|z|={abs(z):.4g})")
    return ", ".join(parts)


def _margins(m: Margins) -> str:
    if not m.stable:
        return "UNSTABLE"
    hi = f">= {MAX_GAIN_FACTOR:g}" if m.gain_high >= MAX_GAIN_FACTOR else f"{m.gain_high:.3f}"
    return f"plant gain factor {m.gain_low:.3g} .. {hi}, extra dead time {m.delay_samples} samples"


def summary(d: MachineDesign) -> str:
    """The design in words: every axis's gains, observer, feedforward, margins and bandwidths, as
    ``motioncard design`` prints them.
    """
    s = d.settings
    dt_ms = d.dt_s * 1e3
    lines = [f"machine {d.machine.name}  ({d.machine.source}), T = {dt_ms:g} ms, axes {', '.join(a.name for a in d.axes)}",
             f"zero radius {s.zero_radius:g} (|z| >= it: unacceptable)"]
    kv = d.position.velocity_gain
    lines.append(f"case A: target damping {s.damping:g}, gain matching '{s.gain_matching}'"
                 + (f", common velocity gain Kv = {kv:.4f} 1/s" if kv is not None else ", gains not matched"))
    for a in d.axes:
        p = a.position
        ff = a.feedforward
        lines += [
            "",
            f"axis {a.name}",
            f"  velocity loop zeros        {_zeros(a.velocity.zeros())}",
            f"    acceptable (cancelled)   {_zeros(ff.split.acceptable_zeros)}",
            f"    unacceptable             {_zeros(ff.split.unacceptable_zeros)}",
            f"  case A  K_p = {p.position_gain:.4f} 1/s, Kv = {p.velocity_gain:.4f} 1/s, "
            f"damping {p.damping:.4f} (exact {s.damping:g} would need K_p = {p.exact_gain:.4f} 1/s)",
            f"          T bandwidth (-3 dB) {a.bandwidth_t_hz:.2f} Hz, margins: {_margins(a.margins_case_a)}",
            f"  case B  DOB Q: Butterworth LPF order {a.dob.lpf_order}, cutoff {a.dob.lpf_cutoff_hz:.4f} Hz "
            f"({2 * np.pi * a.dob.lpf_cutoff_hz:.1f} rad/s), Q order {a.dob.q.den.size - 1}",
            f"          margins with DOB: {_margins(a.margins_case_b)}",
            f"  case C  feedforward F: preview {ff.preview} samples ({ff.preview * dt_ms:g} ms), "
            f"{ff.num.size} numerator taps, denominator order {ff.den.size - 1}",
        ]
        if a.margins_ccc is not None:
            lines.append(f"  CCC     K_c = {s.ccc_gain_per_s:g} 1/s, K_i = {s.ccc_integral_per_s:g} 1/s; normal-direction "
                         f"loop with DOB: {_margins(a.margins_ccc)}")
        if d.tuned is not None:
            t = d.tuned.axis(a.name)
            lines += [f"  CCFT    tuned DOB: LPF order {t.dob.lpf_order}, cutoff {t.dob.lpf_cutoff_hz:.4g} Hz; margins with it: "
                      f"{_margins(t.margins_case_b)}",
                      f"          with the CCC: {_margins(t.margins_ccc) if t.margins_ccc is not None else 'no CCC'}; "
                      f"feedforward F preview {t.feedforward.preview} samples"]
        fm = d.machine.axis(a.name).friction_model
        if fm.present:
            lines.append(f"  CFF     friction model Fc {fm.coulomb_mm_s:.4g}, Fs {max(fm.static_mm_s, fm.coulomb_mm_s):.4g}, "
                         f"vs {fm.stribeck_mm_s:.4g}, v_eps {fm.smoothing_mm_s:.4g} mm/s, {s.friction_lead_ticks} ticks ahead: "
                         "open loop (no new loop, nothing to destabilise); at most "
                         f"{max(fm.static_mm_s, fm.coulomb_mm_s):.4g} mm/s = "
                         f"{max(fm.static_mm_s, fm.coulomb_mm_s) / d.machine.axis(a.name).velocity_scale_mm_s_per_v:.3g} V")
    dpf = d.feedforward.dpf
    lines += ["",
              f"matched response R (all axes): DPF order N = {dpf.order}, P = {dpf.unacceptable_count} unacceptable zeros, "
              f"band {s.dpf_band_hz[0]:g}-{s.dpf_band_hz[1]:g} Hz",
              f"  -3 dB bandwidth {d.bandwidth_r_hz:.1f} Hz, |1 - R| < 1 % up to {d.tracking_band_r_hz:.1f} Hz, "
              f"R(1) = {float(np.sum(d.feedforward.r_coeffs)):.12f}"]
    if d.tuned is not None:
        t = d.tuned
        lines += [f"CCFT's matched response: DPF order N = {t.feedforward.dpf.order}, band {t.settings.dpf_band_hz[0]:g}-"
                  f"{t.settings.dpf_band_hz[1]:g} Hz; -3 dB bandwidth {t.bandwidth_r_hz:.1f} Hz, |1 - R| < 1 % up to "
                  f"{t.tracking_band_r_hz:.1f} Hz, R(1) = {float(np.sum(t.feedforward.r_coeffs)):.12f}"]
    return "\n".join(lines)
