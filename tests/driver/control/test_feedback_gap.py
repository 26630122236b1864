"""Ticks without feedback, on the simulated clock: the nodes' feedback lost for 44 ms (what a real-time
run of a part program met on 2026-12-21: 44 ticks of timeouts while the control loop kept its slots,
then a 2 mm excursion). The controller predicts the position in the gap through the velocity loop's
model driven by the commands it applied (``FeedbackGap.MODEL``); holding the last measured velocity
(``HOLD_VELOCITY``, what logs of before were run with) let the observer wind up on a velocity nobody
measured. With fresh feedback on every tick the two are the same controller, bit for bit."""

import numpy as np
import pytest

from driver.control.controller import FeedbackGap
from driver.control.scheduler import RunStatus
from machine.errors import MotionCardError
from motioncard.run.runner import REALTIME_LOST_AFTER_S
from tests.helpers import FaultRig, run_scheduler

GAP_S = 0.044


def _run(policy, gap: bool, case="C"):
    rig = FaultRig(lost_after_s=REALTIME_LOST_AFTER_S)     # as in a real-time run: 100 ms of silence is a loss
    if gap:                                  # the nodes' frames lost, the driver's still arrive: no watchdog trip
        rig.bus.outage(rig.clock() + 0.6, GAP_S, directions=("rx",))
    _, sched, result, errors = run_scheduler(rig=rig, case=case, feed=5000.0, feedback_gap=policy)
    assert result.status is RunStatus.COMPLETED, result.message
    return rig, result, errors


@pytest.mark.parametrize("case", [pytest.param("A", marks=pytest.mark.slow), pytest.param("B", marks=pytest.mark.slow), "C"])
def test_a_44_ms_feedback_gap_is_ridden_through_on_the_model(case):
    _, _, clean = _run(FeedbackGap.MODEL, gap=False, case=case)
    rig, result, model = _run(FeedbackGap.MODEL, gap=True, case=case)
    _, _, held = _run(FeedbackGap.HOLD_VELOCITY, gap=True, case=case)
    assert rig.bus.stats["rx_outage"] > 40 and rig.bus.stats["tx_outage"] == 0
    assert (~np.asarray(result.fresh)).sum() >= 40                      # the gap was felt: ticks without feedback
    # what the gap adds to the largest contour error: holding the velocity over 0.1 mm in every case
    # (0.11 / 0.69 / 0.77 mm for A / B / C when this was written), on the model a tenth of that or
    # less (0 / 0.046 / 0 mm: for B the observer alone, without feedforward, is what carries it)
    model_excess = model.contour_max_mm - clean.contour_max_mm
    held_excess = held.contour_max_mm - clean.contour_max_mm
    assert held_excess > 0.1, (held.contour_max_mm, clean.contour_max_mm)
    assert model_excess < 0.1 * held_excess, (model.contour_max_mm, held.contour_max_mm, clean.contour_max_mm)


def test_with_feedback_on_every_tick_both_policies_are_the_same_controller():
    _, a, _ = _run(FeedbackGap.MODEL, gap=False)
    _, b, _ = _run(FeedbackGap.HOLD_VELOCITY, gap=False)
    assert np.asarray(a.fresh).all()
    assert np.array_equal(a.positions_mm, b.positions_mm)        # the plant moved identically: the same codes


def test_a_log_names_its_policy_and_a_log_of_before_held_the_velocity():
    assert FeedbackGap.of_run({"feedback_gap": "model"}) is FeedbackGap.MODEL
    assert FeedbackGap.of_run({"case": "C"}) is FeedbackGap.HOLD_VELOCITY
    with pytest.raises(MotionCardError, match="feedback_gap 'guess': known are model, hold-velocity"):
        FeedbackGap.of_run({"feedback_gap": "guess"})
