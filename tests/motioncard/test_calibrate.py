"""motioncard calibrate: its parameters and bounds, its cost, its determinism, and the packaged twin."""

import json
import math
import re

import numpy as np
import pytest

from machine.errors import MotionCardError
from machine.model import load_machine, packaged_machines
from motioncard.calibrate import parameters as par
from motioncard.calibrate.checks import quadrant_spikes
from motioncard.calibrate.fit import FitSettings, calibrate, cost_of
from motioncard.calibrate.table import CELLS, PAPER_MM, Circle, table_of
from motioncard.calibrate.twin_file import twin_text

AXES = ["x", "y"]
BASE = load_machine("dyna1007")


def _middle():
    return np.array([0.5 * (lo + hi) for lo, hi in par.bounds(AXES)])


def test_every_parameter_has_bounds_and_a_reason_and_maps_onto_the_machine_file():
    for _, p in par.parameters(AXES):
        assert p.lo < p.hi and len(p.reason) > 20
    x = _middle()
    over = par.overrides(AXES, x)
    m = load_machine("dyna1007")
    from machine.overrides import with_overrides
    twin = with_overrides(m, over)               # the one validator of the file accepts it
    assert twin.axes[0].counts_per_mm == twin.axes[1].counts_per_mm == par.RESOLUTIONS_COUNTS_PER_MM[3]
    fs = over["axes.x.emulator.static_friction_mm_s"]
    assert over["axes.x.emulator.friction_smoothing_mm_s"] == pytest.approx(fs / x[-1])
    bad = x.copy()
    bad[0] = 9.0
    with pytest.raises(MotionCardError, match=r"coulomb_friction_mm_s = 9.0: outside its bounds \[0, 4\]"):
        par.overrides(AXES, bad)
    with pytest.raises(MotionCardError, match="16 values|vector has"):
        par.overrides(AXES, x[:-1])


def test_the_cost_is_zero_on_the_paper_and_weighs_a_miss_beyond_25_percent():
    assert cost_of(PAPER_MM[None])[0] == 0.0
    one = PAPER_MM.copy()
    one[3] *= 2.0
    expected = (math.log(2) ** 2 + 4 * (math.log(2) - math.log(1.25))) / 12
    assert cost_of(one[None])[0] == pytest.approx(expected)
    inside = PAPER_MM.copy()
    inside[3] *= 1.2
    assert cost_of(inside[None])[0] == pytest.approx(math.log(1.2) ** 2 / 12)
    broken = PAPER_MM.copy()
    broken[0] = math.nan
    assert cost_of(broken[None])[0] == 1e3


@pytest.mark.slow
def test_a_calibration_is_deterministic_and_its_file_loads():
    settings = FitSettings(generations=1, population=2, polish=1, circle=Circle(turns=0.2))
    a = calibrate(BASE, settings)
    b = calibrate(BASE, settings)
    assert np.array_equal(a.x, b.x) and a.cost == b.cost and a.evaluations >= 2 * 2 * 16
    text = twin_text(BASE, a.x, a.cells_mm, "test twin", "motioncard calibrate (test)", a.cost)
    path_values = par.overrides(AXES, a.x)
    from machine.model import parse_machine
    twin = parse_machine(text, "<test twin>")
    assert twin.name == "test twin"
    assert twin.axes[1].emulation.stribeck_velocity_mm_s == pytest.approx(
        path_values["axes.y.emulator.stribeck_velocity_mm_s"], rel=1e-5)
    assert twin.axes[0].friction_model.static_mm_s == pytest.approx(twin.axes[0].emulation.static_friction_mm_s)
    assert "(calibrated) bounds [0.85, 1.15]" in text and "Calibration (assumed values" not in text


def test_the_packaged_twin_reproduces_what_its_header_says():
    """The header's 12 figures, as written (5 digits), are what this machine recomputes.

    Exact, not within a tolerance: the cells are the same to the last bit under every OpenBLAS
    kernel tried and move by at most 2e-13 when the design's BLAS/LAPACK results or numpy's
    transcendental functions are moved by +-2 ulp (bench/studies/cpu_spread.py), far inside the 5th digit.
    (Before the DPF was solved without A_1, the kernels moved case C's cells by up to 0.3 %.)"""
    assert "dyna1007-twin" in packaged_machines() and "dyna1007" in packaged_machines()
    twin = load_machine("dyna1007-twin")
    text = packaged_machines()["dyna1007-twin"].read_text()
    header = {}
    for line in text.splitlines():
        m = re.match(r"^#\s+([ABC]) (\d+) (contour|tracking)\s+([\d.]+)\s+([\d.]+)", line)
        if m:
            header[(float(m.group(2)), m.group(1), m.group(3))] = m.group(4)
    assert len(header) == 12
    cells = table_of(twin, [{}])[0]
    for cell, v in zip(CELLS, cells):
        assert f"{v:.5g}" == header[cell], cell                           # as twin_file.py writes them
    within = sum(abs(v / p - 1) <= 0.25 for v, p in zip(cells, PAPER_MM))
    assert within >= 10                                                  # the figure of the closing note


def test_the_spike_measure_finds_a_reversal_spike_and_not_a_smooth_error():
    radius, center = 30.0, np.array([0.0, 0.0])
    theta = np.radians(np.arange(0.0, 360.0, 0.1))
    smooth = 0.003 * np.cos(2 * theta)                       # an ellipse: no spike
    spiky = smooth + 0.010 * np.exp(-(((np.degrees(theta) - 93.0) / 1.5) ** 2))    # after y reverses at 90
    for e, dominant in ((smooth, False), (spiky, True)):
        pts = np.column_stack([(radius + e) * np.cos(theta), (radius + e) * np.sin(theta)])
        s = quadrant_spikes(pts, center, radius, "ccw", "X")
        assert s.dominant is dominant
    assert s.angle_deg == 90.0 and s.spike_mm == pytest.approx(0.010, rel=0.1)


@pytest.mark.slow
def test_calibrate_check_reports_every_cell_and_the_evidence(cli):
    p = cli("calibrate", "--check", "dyna1007-twin", "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert len(r["cells"]) == 12 and set(r["other_radii"]) == {"21", "39"}
    assert [s["case"] for s in r["fig6_spikes"]] == ["A", "B", "C"]
    bad = cli("calibrate", "--generations", "0", timeout=60)
    assert bad.returncode == 2 and "generations 0: must be in [1, 10000]" in bad.stderr
