"""Design figures as PNG files (headless matplotlib; needs the ``plot`` extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from machine.errors import MotionCardError

from .analysis import frequency_grid, magnitude_db
from .machine_design import MachineDesign
from .tf import DiscreteTF


def save_figure(fig, path, dpi: int = 110) -> Path:
    """Lay out (unless the figure has a layout engine of its own), write and close ``fig`` (PNG at
    ``dpi``); return its path."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return Path(path)


def pyplot():
    """matplotlib.pyplot on the headless Agg backend, or a clear error without the plot extra."""
    try:
        import matplotlib
    except ImportError:
        raise MotionCardError("plots need matplotlib: pip install 'motioncard[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _bode(plt, title: str, curves: list[tuple[str, np.ndarray, dict]], f: np.ndarray, path: Path,
          phase: bool = True) -> Path:
    fig, axes = plt.subplots(2 if phase else 1, 1, figsize=(8, 6 if phase else 4), sharex=True, squeeze=False)
    for label, h, style in curves:
        axes[0, 0].semilogx(f[1:], magnitude_db(h[1:]), label=label, **style)
        if phase:
            axes[1, 0].semilogx(f[1:], np.degrees(np.unwrap(np.angle(h[1:]))), label=label, **style)
    axes[0, 0].set_ylabel("magnitude (dB)")
    axes[0, 0].set_title(title)
    axes[0, 0].grid(True, which="both", alpha=0.3)
    axes[0, 0].legend()
    if phase:
        axes[1, 0].set_ylabel("phase (deg)")
        axes[1, 0].grid(True, which="both", alpha=0.3)
    axes[-1, 0].set_xlabel("frequency (Hz)")
    return save_figure(fig, path)


def write_design_plots(d: MachineDesign, out_dir: str | Path) -> list[Path]:
    """Write the design's plots (Bode plots of the matched loops, R, the observer, pole-zero maps) as
    PNG files into ``out_dir``; returns their paths.
    """
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f = frequency_grid(d.dt_s, 4001)
    styles = [dict(lw=2.5), dict(lw=1.2, ls="--"), dict(lw=1.0, ls=":")]
    files = []
    r_curves = []
    for i, a in enumerate(d.axes):
        r_i = a.feedforward.tf(d.dt_s).freqresp(f) * a.position.closed_loop.freqresp(f)
        r_curves.append((f"R_{a.name} = F_{a.name} T_{a.name}", r_i, styles[i % 3]))
    files.append(_bode(plt, "Matched axial responses R_i (must coincide, zero phase)", r_curves, f,
                       out / "R_axes.png"))
    files.append(_bode(plt, "Closed position loops T_i (case A)",
                       [(f"T_{a.name}", a.position.closed_loop.freqresp(f), styles[i % 3])
                        for i, a in enumerate(d.axes)], f, out / "T_axes.png"))
    files.append(_bode(plt, "DOB: Q N_n (all-pass x low-pass, eq. 18)",
                       [(f"Q_{a.name} N_{a.name}", a.dob.q_times_nominal_numerator().freqresp(f), styles[i % 3])
                        for i, a in enumerate(d.axes)], f, out / "QN_axes.png"))
    dpf = d.feedforward.dpf
    dpf_tf = DiscreteTF(dpf.coeffs, np.array([1.0]), d.dt_s, dpf.lead)
    files.append(_bode(plt, f"Optimal digital pre-filter, N = {dpf.order}", [("DPF", dpf_tf.freqresp(f), styles[0])],
                       f, out / "DPF.png"))
    return files
