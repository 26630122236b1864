"""The sweep's figures say what they show: a colour per value of the other grid keys, a title naming only
what is fixed, no flat metric, a unit on every axis and ticks as the values were written."""

from __future__ import annotations

import pytest

from design.plots import pyplot
from machine.model import load_machine
from motioncard.sweep import plots
from motioncard.sweep.examples import EXAMPLES
from motioncard.sweep.runs import STATUS_OK
from motioncard.sweep.spec import parse_spec

SPEC = EXAMPLES["robustness"].replace("n = 500", "n = 4")        # the shipped study, 4 samples per feed


@pytest.fixture(scope="module")
def sweep():
    spec = parse_spec(SPEC, load_machine())
    rows = []
    for run in spec.runs():
        gain = run.values["axes.x.emulator.mismatch_gain"]
        rows.append({"status": STATUS_OK, **run.values, "contour_rms_mm": 0.001 * gain * run.settings["feed"] / 600,
                     "tracking_rms_mm": 0.002 * gain, "iso_G_um": 3.0 * gain, "margin_gain_high": 4.0})
    return spec, rows


def test_a_flat_metric_is_left_out(sweep):
    spec, rows = sweep
    assert plots.varying(rows) == ["contour_rms_mm", "tracking_rms_mm", "iso_G_um"]


def test_the_title_names_only_what_is_fixed(sweep):
    spec, _ = sweep
    assert plots.fixed_title(spec) == "case C, radius 10 mm, 1 turns, ccw"        # no feed: it is swept


def test_each_value_of_the_other_grid_key_has_its_colour_and_every_axis_a_unit(sweep):
    spec, rows = sweep
    plt = pyplot()
    fig = plots.vs_figure(plt, rows, spec, "axes.x.emulator.mismatch_gain", plots.varying(rows))
    try:
        ax = fig.axes[0]
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["feed = 600 mm/min", "feed = 5000 mm/min"]
        assert ax.get_xlabel() == "axes.x.emulator.mismatch_gain (-)"
        assert ax.get_ylabel() == "contour error RMS (mm)"
        assert fig._suptitle.get_text() == "case C, radius 10 mm, 1 turns, ccw: metrics against axes.x.emulator.mismatch_gain"
    finally:
        plt.close(fig)
    fig = plots.vs_figure(plt, rows, spec, "feed", plots.varying(rows))
    try:
        assert fig.axes[0].get_xlabel() == "feed (mm/min)" and fig.axes[0].get_legend() is None
    finally:
        plt.close(fig)


def test_units_come_from_the_validators_ranges():
    assert plots.unit_of("axes.y.emulator.static_friction_mm_s") == "mm/s"
    assert plots.unit_of("design.dob.lpf_cutoff_hz") == "Hz"
    assert plots.unit_of("design.dob.lpf_order") == "-"
    assert plots.unit_of("direction") == ""


def test_the_envelope_has_units_and_the_values_as_written(sweep, tmp_path):
    spec, rows = sweep
    paths = plots.write_sweep_plots(rows, spec, tmp_path)
    assert sorted(p.name for p in paths) == ["envelope_contour_rms.png", *sorted(
        f"vs_{plots._safe(k)}.png" for k in spec.swept_keys)] and len(paths) == 10
    plt = pyplot()
    fig = plots.envelope_figure(plt, rows, spec)
    try:
        ax = fig.axes[0]
        assert ax.get_xlabel() == "feed (mm/min)" and ax.get_ylabel() == "contour error RMS (um)"
        assert [t.get_text() for t in ax.get_xticklabels()] == ["600", "5000"]
        assert ax.get_title() == "envelope over 4 random samples\ncase C, radius 10 mm, 1 turns, ccw"
    finally:
        plt.close(fig)
