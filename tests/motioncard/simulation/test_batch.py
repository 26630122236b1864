"""The batch simulator equals the scalar lockstep simulation, member by member, bit for bit (it steps
the same kernels)."""

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from design.document import build_document
from design.machine_design import design_machine
from driver.card.motion_card import MotionCard
from driver.card.stepped_backend import SteppedBackend
from driver.control.cases import Case
from driver.control.controller import Controller
from driver.control.scheduler import Mode, RunStatus, Scheduler, SchedulerConfig
from driver.motion.trajectory import circle_test
from emulator.direct import DirectAxes
from machine.errors import MotionCardError
from machine.model import load_machine
from machine.overrides import with_overrides
from motioncard.simulation.batch import BatchSimulator

BASE = load_machine()


def scalar_run(m, doc, case, traj):
    """The scalar reference: the real Scheduler, lockstep, over SteppedBackend(DirectAxes)."""
    axes = DirectAxes(m)
    card = MotionCard(SteppedBackend(axes, axes.node_ids, time.perf_counter), m)
    return Scheduler(card, Controller(m, doc, case), traj, SchedulerConfig(mode=Mode.LOCKSTEP, disable_gc=False)).run()


def member_overrides():
    f = st.floats
    return st.fixed_dictionaries({
        "axes.x.emulator.mismatch_gain": f(0.85, 1.15),
        "axes.y.emulator.mismatch_pole_factor": f(0.98, 1.01),
        "axes.x.emulator.static_friction_mm_s": f(0.0, 2.0),
        "axes.y.emulator.coulomb_friction_mm_s": f(0.0, 1.0),
        "axes.x.emulator.velocity_command_offset_v": f(-0.1, 0.1),
        "axes.y.emulator.encoder_noise_mm": st.sampled_from([0.0, 0.0002]),
        "axes.x.emulator.disturbance_step_mm_s": f(-3.0, 3.0),
        "axes.x.emulator.disturbance_step_time_s": f(0.0, 0.5),
        "axes.y.emulator.disturbance_sine_mm_s": f(0.0, 2.0),
        "axes.y.emulator.disturbance_sine_hz": f(0.0, 20.0),
        "emulator.encoder_quantization": st.booleans(),
        "emulator.seed": st.integers(0, 1000),
        "design.dob.lpf_cutoff_hz": st.sampled_from([40.0, 79.577, 120.0]),
        "design.feedforward.dpf_order": st.sampled_from([8, 10, 14]),
        "axes.x.pid.igain": st.sampled_from([0.0, 20.0]),
        "axes.x.pid.maxoutput_mm_s": st.sampled_from([0.0, 120.0]),
        # the cases beyond the paper: CCC gains, friction model and lead
        "design.contouring.ccc_gain_per_s": f(5.0, 60.0),
        "design.contouring.ccc_integral_per_s": st.sampled_from([0.0, 10.0]),
        "design.contouring.friction_lead_ticks": st.integers(0, 4),
        "axes.x.friction_model.coulomb_mm_s": f(0.1, 2.0),
        "axes.x.friction_model.static_mm_s": f(0.0, 3.0),
        "axes.y.friction_model.coulomb_mm_s": f(0.1, 2.0),
        "axes.y.friction_model.smoothing_mm_s": f(0.5, 3.0),
        # case CCFT's own observer low-pass and pre-filter
        "design.tuned.lpf_order": st.sampled_from([1, 2, 5]),
        "design.tuned.lpf_cutoff_hz": st.sampled_from([40.0, 79.577]),
        "design.tuned.dpf_band_hz": st.sampled_from([[0.0, 150.0], [0.0, 250.0]]),
    })


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=st.sampled_from(list(Case)), members=st.lists(member_overrides(), min_size=2, max_size=3),
       feed=st.sampled_from([600.0, 5000.0]))
@pytest.mark.slow
def test_every_member_equals_the_scalar_lockstep_run(case, members, feed):
    machines = [with_overrides(BASE, o) for o in members]
    docs = [build_document(design_machine(m)) for m in machines]
    traj = circle_test(BASE, 20.0, feed, turns=0.08)
    batch = BatchSimulator(list(zip(machines, docs)), case, traj).run()
    for i, (m, doc) in enumerate(zip(machines, docs)):
        ref = scalar_run(m, doc, case, traj)
        assert batch.status[i] is ref.status and batch.ticks[i] == ref.ticks
        n = ref.ticks
        np.testing.assert_array_equal(batch.positions_mm[i, :n], ref.positions_mm)


def test_a_following_error_trip_is_the_members_status_at_the_scalar_tick():
    tight = with_overrides(BASE, {"axes.x.limits.following_error_mm": 0.05})
    machines = [BASE, tight]
    docs = [build_document(design_machine(m)) for m in machines]
    traj = circle_test(BASE, 20.0, 5000.0, turns=0.1)
    batch = BatchSimulator(list(zip(machines, docs)), Case.A, traj).run()
    ref = scalar_run(tight, docs[1], Case.A, traj)
    assert ref.status is RunStatus.FOLLOWING_ERROR
    assert batch.status == [RunStatus.COMPLETED, RunStatus.FOLLOWING_ERROR]
    assert batch.ticks[1] == ref.ticks and batch.ticks[0] == traj.ticks
    assert "following error on axis x" in batch.messages[1]


def test_members_must_agree_and_stiction_runs_as_the_scalar_plant():
    doc = build_document(design_machine(BASE))
    traj = circle_test(BASE, 20.0, 5000.0, turns=0.05)
    with pytest.raises(MotionCardError, match="no members"):
        BatchSimulator([], Case.C, traj)
    with pytest.raises(MotionCardError, match="trajectory has 3 axes, the batch 2"):
        BatchSimulator([(BASE, doc)], Case.C, dataclasses.replace(traj, ref_mm=np.zeros((10, 3))))
    # Karnopp stiction is the plant kernel's branch, in the batch as behind every emulated node
    sticky = with_overrides(BASE, {"axes.y.emulator.stiction": True, "axes.y.emulator.friction_smoothing_mm_s": 0.1,
                                   "axes.y.emulator.static_friction_mm_s": 2.0})
    batch = BatchSimulator([(BASE, doc), (sticky, doc)], Case.C, traj).run()
    for i, m in enumerate((BASE, sticky)):
        np.testing.assert_array_equal(batch.positions_mm[i], scalar_run(m, doc, Case.C, traj).positions_mm)
    assert np.abs(batch.positions_mm[1] - batch.positions_mm[0]).max() > 1e-4     # it stuck somewhere


@pytest.mark.parametrize("case", [pytest.param(c, marks=() if k == 0 else pytest.mark.slow)     # one in the fast subset
                                  for k, c in enumerate(c for c in Case if not c.paper)])
def test_the_cases_beyond_the_paper_equal_the_scalar_run(case):
    """CCC, friction feedforward and the tuned filters in the batch are the scalar controller's, member by
    member."""
    over = [{"design.contouring.ccc_gain_per_s": 40.0, "design.contouring.ccc_integral_per_s": 5.0,
             "design.contouring.friction_lead_ticks": 2, "axes.x.friction_model.coulomb_mm_s": 1.0,
             "axes.x.friction_model.static_mm_s": 1.5, "axes.y.friction_model.coulomb_mm_s": 0.8,
             "axes.x.emulator.static_friction_mm_s": 1.5, "axes.x.emulator.friction_smoothing_mm_s": 1.0,
             "design.tuned.lpf_order": 2, "design.tuned.lpf_cutoff_hz": 60.0},
            {"design.contouring.ccc_gain_per_s": 15.0, "axes.x.friction_model.coulomb_mm_s": 0.5,
             "axes.y.friction_model.coulomb_mm_s": 0.5, "axes.x.emulator.mismatch_gain": 1.1,
             "design.tuned.lpf_cutoff_hz": 120.0, "design.tuned.dpf_band_hz": [0.0, 250.0]}]
    machines = [with_overrides(BASE, o) for o in over]
    docs = [build_document(design_machine(m)) for m in machines]
    traj = circle_test(BASE, 20.0, 5000.0, turns=0.3)
    batch = BatchSimulator(list(zip(machines, docs)), case, traj).run()
    for i, (m, doc) in enumerate(zip(machines, docs)):
        ref = scalar_run(m, doc, case, traj)
        assert batch.status[i] is ref.status and batch.ticks[i] == ref.ticks
        np.testing.assert_array_equal(batch.positions_mm[i], ref.positions_mm)
    plain = scalar_run(machines[0], docs[0], Case.C, traj)
    assert np.abs(plain.positions_mm - batch.positions_mm[0]).max() > 1e-6     # the law changed the run
