"""Case CCFT: case CCF with its own observer low-pass and pre-filter ([design.tuned]): the machine file's
table, the design document's tuned part, the controller's choice of filters, the stability check."""

import numpy as np
import pytest

from design.dob import design_dob
from design.document import build_document, validate_document
from design.machine_design import design_machine
from design.report import summary
from design.stability import margins
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.motion.trajectory import circle_test
from machine.errors import DesignError, MachineError, MotionCardError
from machine.model import load_machine
from machine.overrides import with_overrides
from motioncard.simulation.batch import BatchSimulator

BASE = load_machine()
PAPER = {"design.tuned.lpf_order": 5}          # [design.tuned] present, every value the paper's by default
TUNED = {"design.tuned.lpf_order": 3, "design.tuned.lpf_cutoff_hz": 40.0, "design.tuned.dpf_band_hz": [0.0, 250.0]}
# the laws CCF adds, so that CCF and CCFT are runnable on the paper's machine
LAWS = {"design.contouring.ccc_gain_per_s": 20.0, "design.contouring.ccc_integral_per_s": 40.0,
        "axes.x.friction_model.coulomb_mm_s": 1.0, "axes.y.friction_model.coulomb_mm_s": 1.0}


def test_design_tuned_defaults_to_the_papers_settings_and_checks_each_field():
    assert BASE.design.tuned is None
    t = with_overrides(BASE, PAPER).design.tuned
    s = BASE.design
    assert (t.dob_lpf_order, t.dob_lpf_cutoff_hz, t.dpf_order, t.dpf_band_hz) == \
        (s.dob_lpf_order, s.dob_lpf_cutoff_hz, s.dpf_order, s.dpf_band_hz)
    t = with_overrides(BASE, TUNED).design.tuned
    assert (t.dob_lpf_order, t.dob_lpf_cutoff_hz, t.dpf_band_hz) == (3, 40.0, (0.0, 250.0))
    with pytest.raises(MachineError, match=r"design\.tuned\.lpf_cutoff_hz = 600.0: must be a finite number in \(0, 500\) Hz"):
        with_overrides(BASE, {"design.tuned.lpf_cutoff_hz": 600.0})
    with pytest.raises(MachineError, match=r"design\.tuned\.lpf_order = 0: must be an integer in \[1, 12\]"):
        with_overrides(BASE, {"design.tuned.lpf_order": 0})
    with pytest.raises(MachineError, match=r"design\.tuned\.dpf_band_hz = \[200.0, 100.0\]"):
        with_overrides(BASE, {"design.tuned.dpf_band_hz": [200.0, 100.0]})
    with pytest.raises(MachineError, match=r"design\.tuned\.cutoff_hz = 60.0: unknown field"):
        with_overrides(BASE, {"design.tuned.cutoff_hz": 60.0})


def test_the_tuned_design_is_the_machine_designed_with_the_tuned_filters():
    m = with_overrides(BASE, TUNED)
    d = design_machine(m)
    assert design_machine(BASE).tuned is None and d.tuned is not None
    for a, t in zip(d.axes, d.tuned.axes):
        assert t.position.position_gain == a.position.position_gain          # the position loop is case C's
        ref = design_dob(a.velocity, 3, 40.0, m.design.zero_radius)
        np.testing.assert_array_equal(t.dob.q.num, ref.q.num)
        np.testing.assert_array_equal(t.dob.q.den, ref.q.den)
        assert not np.array_equal(t.dob.q.den, a.dob.q.den)
        # its own stability check: the margins with the tuned observer, as case B's are with the paper's
        want = margins(a.velocity, a.position.position_gain, ref.q)
        assert (t.margins_case_b.gain_high, t.margins_case_b.delay_samples) == (want.gain_high, want.delay_samples)
    assert d.tuned.settings.dpf_band_hz == (0.0, 250.0) and d.settings.dpf_band_hz == (0.0, 150.0)
    doc = build_document(d)
    assert doc["tuned"]["settings"]["dob"] == {"lpf_order": 3, "lpf_cutoff_hz": 40.0}
    assert doc["tuned"]["axes"]["x"]["dob"]["q_den"] == [float(v) for v in d.tuned.axes[0].dob.q.den]
    assert build_document(design_machine(BASE))["tuned"] is None
    report = summary(d)
    assert report.count("CCFT    tuned DOB: LPF order 3, cutoff 40 Hz") == 2
    assert "CCFT's matched response: DPF order N = 10, band 0-250 Hz" in report


def test_the_document_checks_its_tuned_part():
    doc = build_document(design_machine(with_overrides(BASE, TUNED)))
    validate_document(doc)
    del doc["tuned"]["axes"]["y"]
    with pytest.raises(DesignError, match=r"tuned\.axes\.y is missing"):
        validate_document(doc)
    doc["tuned"]["axes"]["y"] = {"dob": {"q_num": [], "q_den": [1.0]}, "feedforward": {}}
    with pytest.raises(DesignError, match=r"tuned\.axes\.y\.dob\.q_num"):
        validate_document(doc)


def test_case_ccft_takes_the_tuned_filters_and_refuses_a_design_without_them():
    m = with_overrides(BASE, {**LAWS, **TUNED})
    doc = build_document(design_machine(m))
    ccf, ccft = Controller(m, doc, Case.CCF), Controller(m, doc, Case.CCFT)
    for name, a, t in zip(("x", "y"), ccf.axes, ccft.axes):
        paper, tuned = doc["axes"][name]["dob"]["q_den"], doc["tuned"]["axes"][name]["dob"]["q_den"]
        assert a.law.q.a[:len(paper)] == pytest.approx(paper, rel=1e-15) and not any(a.law.q.a[len(paper):])
        assert t.law.q.a[:len(tuned)] == pytest.approx(tuned, rel=1e-15) and not any(t.law.q.a[len(tuned):])
        assert len(tuned) != len(paper)                          # order 3 against the paper's 5
        assert t.law.gains.pgain == a.law.gains.pgain
    assert Case.parse("ccft") is Case.CCFT and Case.CCFT.tuned and Case.CCFT.coupled and Case.CCFT.friction_feedforward
    assert not Case.CCFT.paper and not Case.CCF.tuned
    plain = with_overrides(BASE, LAWS)
    with pytest.raises(MotionCardError, match=r"case CCFT needs a tuned design: the machine file has no \[design\.tuned\]"):
        Controller(plain, build_document(design_machine(plain)), Case.CCFT)


def test_ccft_with_the_papers_filters_is_ccf_and_with_tuned_ones_is_not():
    traj = circle_test(BASE, 30.0, 5000.0, turns=0.3)
    same = with_overrides(BASE, {**LAWS, **PAPER})
    doc = build_document(design_machine(same))
    a = BatchSimulator([(same, doc)], Case.CCF, traj).run().positions_mm
    b = BatchSimulator([(same, doc)], Case.CCFT, traj).run().positions_mm
    np.testing.assert_array_equal(a, b)
    tuned = with_overrides(BASE, {**LAWS, **TUNED})
    doc = build_document(design_machine(tuned))
    c = BatchSimulator([(tuned, doc)], Case.CCFT, traj).run().positions_mm
    assert np.abs(c - a).max() > 1e-6


def test_a_sweep_reports_the_margins_and_preview_ccft_runs_with():
    from motioncard.sweep.runs import case_margins, run_batch
    from motioncard.sweep.spec import parse_spec
    m = with_overrides(BASE, {**LAWS, **TUNED})
    d = design_machine(m)
    doc = build_document(d)
    ccft, ccf = case_margins(doc, Case.CCFT), case_margins(doc, Case.CCF)
    assert ccft["margin_gain_high"] == min(a.margins_ccc.gain_high for a in d.tuned.axes)
    assert ccf["margin_gain_high"] == min(a.margins_ccc.gain_high for a in d.axes)
    assert ccft["margin_gain_high"] != ccf["margin_gain_high"]
    # a tuned pre-filter of another order has another preview (N + 1 samples), and the row says so
    spec = parse_spec('[run]\ncase = "CCFT"\nturns = 0.05\nradius = 10\n[grid]\n"design.tuned.dpf_order" = [6]', m)
    row = run_batch(m, spec.runs())["rows"][0]
    assert row["status"] == "completed" and row["preview"] == 7 != doc["axes"]["x"]["feedforward"]["preview"]
