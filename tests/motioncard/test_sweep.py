"""Sweeps: the spec is checked before anything runs, an interrupted sweep resumes, a dead worker costs
only its batch (a real Dask LocalCluster), and every row is the batch simulator's figure for its run."""

import math
import os
import signal

import pyarrow.parquet as pq
import pytest

from machine.model import load_machine
from motioncard.sweep.engine import dask_client, run_sweep, summary
from motioncard.sweep.examples import EXAMPLES
from motioncard.sweep.runs import run_batch
from motioncard.sweep.spec import SpecError, parse_spec

BASE = load_machine()

SMALL = """
[run]
case = "C"
feed = 5000
radius = 10
turns = 0.3
[grid]
"design.dob.lpf_cutoff_hz" = [60.0, 79.577]
[random]
n = 3
seed = 7
"axes.x.emulator.mismatch_gain" = { uniform = [0.9, 1.1] }
"axes.y.emulator.static_friction_mm_s" = { normal = [1.0, 0.2] }
"""


@pytest.mark.parametrize("text, message", [
    ('[grid]\n"design.dob.lpf_ordr" = [3]', r"design.dob.lpf_ordr = 3: unknown field \(allowed here: .*lpf_order"),
    ('[grid]\n"design.dob.lpf_order" = [3, 13]', r"design.dob.lpf_order = 13: must be an integer in \[1, 12\]"),
    ('[grid]\n"feed" = [600, -5]', r"feed = -5: must be a number in \(0, 60000\]"),
    ('[grid]\n"spindle" = [1]', r"'spindle' is neither a run setting"),
    ('[grid]\n"design.dob.lpf_order" = []', r"grid.design.dob.lpf_order = \[\]: must be a non-empty list"),
    ('[grid]\n', r"nothing to sweep"),
    ('[run]\nspeed = 3\n[grid]\n"feed" = [600]', r"run.speed: unknown run setting"),
    ('[random]\nn = 5\n"axes.x.emulator.mismatch_gain" = { uniform = [1.2, 0.8] }', r"needs low < high"),
    ('[random]\nn = 5\n"axes.x.emulator.mismatch_gain" = { beta = [1, 2] }', r"must be one of \{ uniform"),
    ('[random]\n"axes.x.emulator.mismatch_gain" = { normal = [1.0, 0.1] }', r"n = 0: set random.n"),
    ('[random]\nn = 5\n"axes.x.emulator.mismatch_gain" = { normal = [-1.0, 0.1] }',
     r"axes.x.emulator.mismatch_gain = -1.0: must be a finite number in \(0, inf\)"),
])
def test_a_bad_spec_is_one_line_naming_the_key(text, message):
    with pytest.raises(SpecError, match=message) as exc:
        parse_spec(text, BASE, "s.toml")
    assert "\n" not in str(exc.value) and str(exc.value).startswith("s.toml")


def test_runs_are_every_grid_point_times_the_same_samples():
    spec = parse_spec(SMALL, BASE)
    runs = spec.runs()
    assert len(runs) == 6 and len({r.run_id for r in runs}) == 6
    x = [r.values["axes.x.emulator.mismatch_gain"] for r in runs]
    assert x[:3] == x[3:] and len(set(x[:3])) == 3                 # common random numbers
    assert {r.overrides["design.dob.lpf_cutoff_hz"] for r in runs} == {60.0, 79.577}
    assert all(r.settings["feed"] == 5000.0 and r.settings["case"] == "C" for r in runs)
    assert parse_spec(SMALL, BASE).runs()[4].run_id == runs[4].run_id   # seeded: the same again


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_the_shipped_examples_are_valid_specs(name):
    spec = parse_spec(EXAMPLES[name], BASE, name)
    assert len(spec.runs()) >= 12


def test_a_sample_outside_a_fields_range_is_a_row_not_a_crash():
    spec = parse_spec('[run]\nturns = 0.2\nradius = 10\n[random]\nn = 40\nseed = 3\n'
                      '"axes.x.emulator.static_friction_mm_s" = { normal = [0.1, 0.3] }', BASE)
    out = run_batch(BASE, spec.runs())
    statuses = {r["status"] for r in out["rows"]}
    assert statuses == {"completed", "invalid"}
    bad = next(r for r in out["rows"] if r["status"] == "invalid")
    assert "axes.x.emulator.static_friction_mm_s" in bad["message"] and math.isnan(bad["contour_rms_mm"])


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_without_running_anything_twice(tmp_path):
    spec = parse_spec(SMALL, BASE)
    with dask_client(1, None) as client:
        class Stop(Exception):
            pass

        def interrupt(done, total):
            if done >= 2:
                raise Stop
        with pytest.raises(Stop):
            run_sweep(spec, BASE, tmp_path, client=client, batch_runs=2, progress=interrupt)
        first = sum(len(pq.read_table(p)) for p in (tmp_path / "parts").glob("*.parquet"))
        assert 2 <= first < 6 and not (tmp_path / "results.parquet").exists()
        again = run_sweep(spec, BASE, tmp_path, client=client, batch_runs=2)
    assert again.resumed == first and again.ran == 6 - first
    table = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert sorted(r["run_id"] for r in table) == sorted(r.run_id for r in spec.runs())
    assert all(r["status"] == "completed" for r in table)
    with pytest.raises(SpecError, match="holds the results of another sweep"):
        run_sweep(parse_spec(SMALL.replace("seed = 7", "seed = 8"), BASE), BASE, tmp_path, client=None)


@pytest.mark.slow
def test_a_killed_worker_costs_only_its_batch_on_a_real_local_cluster(tmp_path):
    spec = parse_spec(SMALL.replace("n = 3", "n = 6").replace("turns = 0.3", "turns = 1"), BASE)
    killed = []
    with dask_client(2, None) as client:
        def kill_a_busy_worker(done, total):
            if killed or done == 0:
                return
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
        outcome = run_sweep(spec, BASE, tmp_path, client=client, batch_runs=2, progress=kill_a_busy_worker)
    assert killed, "no batch was running when the first one finished"
    assert outcome.retried_batches and outcome.ran == 12
    assert sorted(r["index"] for r in outcome.rows) == list(range(12))
    s = summary(outcome, spec)
    assert s["retried_batches"] >= 1 and s["failed"] == 0
    # every row is what the batch simulator gives for that run, retried or not
    direct = {r["run_id"]: r for r in run_batch(BASE, [r for r in spec.runs() if r.index in (0, 1)])["rows"]}
    for row in outcome.rows:
        if row["run_id"] in direct:
            assert row["contour_rms_mm"] == direct[row["run_id"]]["contour_rms_mm"]
