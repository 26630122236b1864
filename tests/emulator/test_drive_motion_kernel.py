"""The CiA 402 drive's compiled motion law (emulator.drive_motion_kernel) against itself interpreted, and
the façade's rows (emulator.drive_motion.DriveMotion): what the master writes lands where the kernel
reads it. The modes' behaviour (trapezoids, homing methods, windows, bits) is tests/emulator/
test_drive402_modes.py's, through the whole node."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from design import jit
from driver.protocol.cia402 import HomingMethod
from driver.protocol.homing import HomingStatus
from emulator import drive_motion_kernel as K
from emulator.axis_io import AxisInputs
from emulator.drive_motion import CSP, HM, IP, PP, PV, DriveMotion
from machine.model import AxisSwitches

CPM = 1000.0
SWITCHES = AxisSwitches(negative_limit_mm=-20.0, positive_limit_mm=20.0, home_switch_mm=3.0,
                        home_switch_side="positive", index_pitch_mm=4.0, index_offset_mm=0.3)


def _run(setup, script, steps: int, x0: float = 0.0) -> list[tuple]:
    """The drive over a toy velocity loop (first order, 10 ms, DC gain 0.86): per SYNC, the velocity
    demand, the statusword bits, the demand and the homing state."""
    inputs = AxisInputs(SWITCHES, CPM)
    inputs.reset(x0)
    m = DriveMotion(0.001, inputs, 30.0, 1.0)
    setup(m)
    x, v = x0, 0.0
    count = round(x * CPM)
    m.reset(count, 0.0)
    previous, rows = 0, []
    for k in range(steps):
        mode, control = script(k, m)
        if control != previous:
            m.on_controlword(mode, control, previous, count)
        previous = control
        command = m.step(mode, control, count, v * CPM)
        v += (0.86 * command / CPM - v) * 0.1
        x += v * 0.001
        inputs.update(x)
        count = round(x * CPM)
        rows.append((command, m.status_bits(mode, control), m.p_demand, m.v_demand, m.home_shift,
                     K.HOMING_CODES[m.homing_status], m.following_error_flag))
        m.following_fault = False
    return rows


def trace() -> np.ndarray:
    """Every mode once: PP with clipped, relative-buffered and immediate set-points and a halt; PV with a
    halt; IP against the software limits; CSP with a velocity offset; homing by an index method
    started on and off its switch, and by an unknown method."""
    rows: list[tuple] = []

    def pp(m):
        m.profile_velocity, m.max_profile_velocity = 50000, 40000
        m.profile_acceleration = m.profile_deceleration = 200000
        m.software_min, m.software_max = -30000, 30000
        m.position_window, m.position_cycles = 5, 3
        m.following_window, m.following_cycles = 400, 3

    def pp_script(k, m):
        m.target_position = 10000 if k < 300 else (-50000 if k < 320 else 2000)
        bits = 0x10 if k < 5 or 300 <= k < 305 else 0x50 if 320 <= k < 325 else 0x30 if 330 <= k < 335 else 0
        return PP, 0x0F | bits | (0x100 if 700 <= k < 760 else 0)
    rows += _run(pp, pp_script, 1000)

    def pv(m):
        m.max_profile_velocity, m.profile_acceleration, m.profile_deceleration = 30000, 100000, 150000
        m.velocity_window, m.velocity_cycles, m.velocity_threshold, m.threshold_cycles = 200, 4, 50, 3

    def pv_script(k, m):
        m.pv_target = 20000 if k < 300 else -40000
        return PV, 0x0F | (0x100 if 450 <= k < 500 else 0)
    rows += _run(pv, pv_script, 600)

    def ip(m):
        m.ip_cycles, m.software_min, m.software_max = 2, -5000, 5000

    def ip_script(k, m):
        m.ip_record = 2 * int(3000 * math.sin(k / 50.0))
        return IP, 0x0F | (0x10 if 10 <= k < 400 else 0) | (0x100 if 420 <= k < 440 else 0)
    rows += _run(ip, ip_script, 460)

    def csp(m):
        m.velocity_offset, m.following_window, m.following_cycles = 100, 30, 2

    def csp_script(k, m):
        m.target_position = int(k * k * 0.05) if k < 300 else 4500
        return CSP, 0x0F | (0x100 if 350 <= k < 360 else 0)
    rows += _run(csp, csp_script, 400)

    for method, x0 in ((HomingMethod.POSITIVE_HOME_INDEX_LEFT, 0.0), (HomingMethod.POSITIVE_HOME_INDEX_LEFT, 5.0),
                       (HomingMethod.NEGATIVE_LIMIT, 0.0), (99, 0.0)):
        def hm(m, method=int(method)):
            m.homing_method = method
            m.homing_switch_speed, m.homing_zero_speed, m.homing_acceleration = 40000, 2000, 400000
            m.home_offset = 123
        rows += _run(hm, lambda k, m: (HM, 0x0F | (0x10 if k >= 2 else 0)), 2500, x0)
    return np.array(rows, dtype=float)


SCRIPT = """
import sys
import numpy as np
from design import jit
from tests.emulator.test_drive_motion_kernel import trace
np.save(sys.argv[1], trace())
print(jit.KERNELS)
"""


@pytest.mark.skipif(jit.KERNELS != jit.COMPILED, reason=f"the kernels are not compiled here ({jit.describe()})")
def test_the_compiled_motion_law_gives_the_interpreted_bits(tmp_path):
    env = dict(os.environ, MOTIONCARD_KERNELS="interpreted")
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "out.npy")], env=env, capture_output=True,
                          text=True, timeout=600, cwd=os.getcwd())
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "interpreted"
    interpreted, compiled = np.load(tmp_path / "out.npy"), trace()
    assert interpreted.shape == compiled.shape
    differ = np.flatnonzero((interpreted.view(np.int64) != compiled.view(np.int64)).any(axis=1))
    assert differ.size == 0, f"{differ.size} SYNCs differ, the first {differ[0]}: {interpreted[differ[0]]} " \
                             f"against {compiled[differ[0]]}"


def test_the_trace_reaches_every_homing_outcome_and_moves():
    """The scenario exercises what it claims (else the bit-for-bit comparison proves little)."""
    rows = trace()
    codes = set(rows[:, 5])
    for status in (HomingStatus.IN_PROGRESS, HomingStatus.COMPLETED, HomingStatus.ERROR_AT_REST):
        assert K.HOMING_CODES[status] in codes
    assert (rows[:, 4] != 0).any()                     # a home was found and shifted the positions
    assert (rows[:, 6] != 0).any()                     # a following error was flagged
    assert np.abs(rows[:, 0]).max() > 10000            # the drive moved


def test_the_masters_writes_are_the_rows_the_kernel_reads():
    m = DriveMotion(0.001, AxisInputs(AxisSwitches(), CPM), 30.0, 0.5)
    m.target_position, m.profile_velocity, m.homing_method = -7, 2 ** 31 - 1, int(HomingMethod.NEGATIVE_LIMIT)
    assert (m.par[K.Q_TARGET_POSITION], m.par[K.Q_PROFILE_VELOCITY], m.par[K.Q_KP], m.par[K.Q_FF]) == (
        -7.0, 2147483647.0, 30.0, 0.5)
    assert m.target_position == -7 and type(m.target_position) is int
    assert m.par[K.Q_SEARCHED_LIMITS] == 1.0           # method 17 homes on the negative limit switch
    m.pending = 12.5
    assert m.pending == 12.5 and m.st[K.S_HAS_PENDING] == 1.0
    m.pending = None
    assert m.pending is None
    m.homing_status = HomingStatus.ERROR_MOVING
    assert m.homing_status is HomingStatus.ERROR_MOVING


def test_a_reset_keeps_the_home_and_forgets_the_move():
    m = DriveMotion(0.001, AxisInputs(AxisSwitches(), CPM), 30.0, 1.0)
    m.home_offset = 50
    K.home_found(m._par2, m._st2, 0, 20.0)
    m.active, m.pending, m.following_fault = True, 3.0, True
    m.reset(40, 7.0)
    assert (m.homed, m.home_shift, m.homing_status) == (True, 30, HomingStatus.COMPLETED)
    assert (m.active, m.pending, m.following_fault, m.p_demand, m.v_demand, m.last_target_user) == (
        False, None, False, 40.0, 7.0, 70)
    m.power_on()
    assert (m.homed, m.home_shift, m.homing_status) == (False, 0, HomingStatus.INTERRUPTED)


def test_set_phases_lays_the_search_out_in_the_state_row_and_refuses_more_than_it_holds():
    st = np.full(K.N_ST, 7.0)
    K.set_phases(st, [(-1, 0, 1, 1), (1, 1, 0, 1)])
    assert st[K.S_PHASES:K.S_PHASES + 8].tolist() == [-1, 0, 1, 1, 1, 1, 0, 1]
    assert st[K.S_N_PHASES] == 2 and st[K.S_PHASE_AT] == 0
    with pytest.raises(ValueError, match="5 homing phases: the state row holds at most 4"):
        K.set_phases(st, [(1, 0, 1, 1)] * 5)
