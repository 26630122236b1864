"""The integration invariant of the timing contract (docs/architecture.md), over a real bus and a real emulator process.

With friction, noise and quantization off, the encoder sequence the emulator produces for a command
sequence equals, to 1e-9 mm, the response of the design's loop model P = T V / (1 - z^-1) to the
same sequence: the design's model is the emulator's model.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from design.timing import loop_model, velocity_model
from driver.card.motion_card import FeedbackStatus
from driver.protocol.ids import StatusWord

pytestmark = [pytest.mark.integration]
CYCLES = 300


def test_emulator_over_the_bus_is_the_design_loop_model(session_factory):
    s = session_factory("--ideal", exact=True)
    s.start()
    s.card.enable()
    rng = np.random.default_rng(20130601)
    codes = rng.integers(-4000, 4000, size=(CYCLES, len(s.machine.axes))) + 2000
    codes[:, 1] = np.cumsum(rng.integers(-200, 200, size=CYCLES)).clip(-6000, 6000)   # a smoother one too
    measured = np.zeros((CYCLES, len(s.machine.axes)))
    for k in range(CYCLES):
        assert s.cycle(codes[k]) is FeedbackStatus.FRESH
        assert not any(fb.status & (StatusWord.FAULT | StatusWord.COMMAND_HELD) for fb in s.backend.feedback), k
        # s.cycle read p_k and then wrote u_k; p_k is in the card now
        measured[k] = s.card.position_mm
    for i, spec in enumerate(s.machine.axes):
        u_mm_s = codes[:, i] * spec.dac.lsb_v * spec.velocity_scale_mm_s_per_v
        model = loop_model(velocity_model(spec.velocity_num, spec.velocity_den, s.machine.period_s))
        expected = model.simulate(u_mm_s)
        assert np.max(np.abs(expected)) > 1.0                      # the axes really moved
        assert_allclose(measured[:, i], expected, rtol=0, atol=1e-9)
