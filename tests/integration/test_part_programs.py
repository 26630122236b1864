"""Part programs end to end: `motioncard plan`, and `run --gcode` on the three-axis machine over the
local bus, in lockstep and in real time (emulator process, MCAP log, program events, replay --check bit
for bit)."""

import json
import os

import pytest

from driver.recording.reader import read_log
from tests.helpers import localbus_env, motioncard_cli

pytestmark = [pytest.mark.integration]

HELIX_AND_CORNERS = """%
O2001 (a helical entry, corners and an arc: motioncard integration test)
G21 G17 G90 G94 G64 P0.01
S8000 M3
G0 Z2
G1 Z0 F600
G2 X0 Y0 Z-1 I3 J0 F1200
G1 X6 F2400
G1 Y4
G3 X2 Y8 R4
G1 X0 Y0
G0 Z2
M5
M30
%
"""


@pytest.fixture
def env(tmp_path):
    return localbus_env(tmp_path)


cli = motioncard_cli


def test_plan_prints_the_figures_and_refuses_with_the_line(env, tmp_path):
    program = tmp_path / "part.ngc"
    program.write_text(HELIX_AND_CORNERS)
    p = cli(env, "plan", str(program), "--machine", "dyna1007-xyz", "--json", "--plot", str(tmp_path / "plots"))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["moves"] == 8 and out["machine"] == "DYNA 1007 (x, y, z)"
    assert out["time_optimal_bound_s"] <= out["cycle_time_s"] < out["exact_stop_cycle_time_s"]
    for axis, peak in out["peaks"].items():
        assert peak["jerk_mm_s3"] <= peak["jerk_limit_mm_s3"] * (1 + 1e-6), axis
        assert peak["acceleration_mm_s2"] <= peak["acceleration_limit_mm_s2"] * (1 + 1e-6), axis
    assert out["path_deviation_max_mm"] <= 0.01 * (1 + 1e-6)
    assert all(os.path.getsize(f) > 10_000 for f in out["plots"]) and len(out["plots"]) == 3
    assert "3 word(s) for equipment this machine does not drive (M3 M5 S)" in p.stderr   # line 4: S M3; line 13: M5
    text = cli(env, "plan", str(program), "--machine", "dyna1007-xyz")
    assert text.returncode == 0 and "time-optimal bound" in text.stdout and "exact stop" in text.stdout
    # the two-axis paper machine has no z: one line with the program's line, exit 2
    refused = cli(env, "plan", str(program), "--machine", "dyna1007")
    errors = [ln for ln in refused.stderr.splitlines() if ln.startswith("motioncard: error:")]
    assert refused.returncode == 2 and len(errors) == 1
    assert f"{program}:5: Z2: machine 'DYNA 1007' has 2 axes (x, y); Z needs a third axis" in errors[0]


def test_a_three_axis_program_runs_over_the_bus_logs_its_lines_and_replays(env, tmp_path):
    program = tmp_path / "part.ngc"
    program.write_text(HELIX_AND_CORNERS)
    log = tmp_path / "part.mcap"
    p = cli(env, "run", "-i", "local", "--machine", "dyna1007-xyz", "--gcode", str(program), "--case", "C",
            "--mode", "lockstep", "--json", "--log", str(log))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["contour_max_mm"] < 0.02 and out["contour_rms_mm"] < 0.005
    c = read_log(log)
    z = [m["reference_mm"] for m in c.decoded("/axis/z")]
    assert min(z) < -0.99 and max(z) > 1.99                       # the helix went down to -1, the rapids up to 2
    events = [e for e in c.decoded("/events") if e["name"] == "program.word"]
    assert [e["message"].split(": ")[0] for e in events] == [f"{program}:4", f"{program}:4", f"{program}:13"]
    check = cli(env, "replay", str(log), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
    # the report: the contour error per program line adds up to the program's, and the plots along the
    # path and of the path (xy and xz: the helix moves z) are written
    rep = cli(env, "report", str(log), "--json", "--plot", str(tmp_path / "report"))
    assert rep.returncode == 0, rep.stderr
    entry = json.loads(rep.stdout)["logs"][0]
    blocks = entry["blocks"]
    assert {b["line"] for b in blocks} <= set(range(5, 13)) and {7, 8, 10} <= {b["line"] for b in blocks}
    assert sum(b["samples"] for b in blocks) == entry["samples"]
    assert max(b["contour_max_mm"] for b in blocks) == pytest.approx(entry["contour_max_mm"], rel=1e-12)
    total_sq = sum(b["samples"] * b["contour_rms_mm"] ** 2 for b in blocks)
    assert (total_sq / entry["samples"]) ** 0.5 == pytest.approx(entry["contour_rms_mm"], rel=1e-9)
    assert entry["worst_blocks"][0]["contour_max_mm"] == max(b["contour_max_mm"] for b in blocks)
    for name in ("part-along-path.png", "part-path-error.png"):
        assert (tmp_path / "report" / name).stat().st_size > 10_000


def test_a_pause_ends_the_run_there_and_says_so(env, tmp_path):
    program = tmp_path / "pause.ngc"
    program.write_text("G21 G1 X5 F1200\nM0 (measure the part)\nG1 X10\nM2\n")
    log = tmp_path / "pause.mcap"
    p = cli(env, "run", "-i", "local", "--gcode", str(program), "--mode", "lockstep", "--log", str(log))
    assert p.returncode == 0, p.stderr
    assert f"{program}:2: M0 pauses the program: the run ends there" in p.stderr
    x = [m["reference_mm"] for m in read_log(log).decoded("/axis/x")]
    assert max(x) == pytest.approx(5.0, abs=1e-9)
    assert any(e["name"] == "program.paused" for e in read_log(log).decoded("/events"))


def test_the_program_runs_in_real_time_over_the_bus_and_replays_bit_for_bit(env, tmp_path):
    """The same program against the emulator's 1 ms SYNC in real time: the run completes, its log holds
    the program's words as events and replays bit for bit. The contour error is a benchmark figure
    on a shared host, not asserted here beyond a sanity bound."""
    program = tmp_path / "part.ngc"
    program.write_text(HELIX_AND_CORNERS)
    for attempt in range(3):        # a host stall that trips the nodes' watchdog ends a run: again
        log = tmp_path / f"realtime{attempt}.mcap"
        p = cli(env, "run", "-i", "local", "--machine", "dyna1007-xyz", "--gcode", str(program), "--case", "C",
                "--mode", "realtime", "--no-rt", "--emulator-arg=--sync-timeout-ms=1000", "--json", "--log", str(log))
        out = json.loads(p.stdout) if p.stdout.strip() else {}
        if p.returncode == 0 or out.get("status") not in ("node_fault", "node_lost"):
            break
    assert p.returncode == 0, p.stdout + p.stderr
    assert out["contour_max_mm"] < 0.5
    c = read_log(log)
    assert json.loads(c.metadata["run"]["params"])["planner"] == "lookahead-naive-cam"
    events = [e for e in c.decoded("/events") if e["name"] == "program.word"]
    assert [e["message"].split(": ")[0] for e in events] == [f"{program}:4", f"{program}:4", f"{program}:13"]
    check = cli(env, "replay", str(log), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr
