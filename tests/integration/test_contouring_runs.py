"""The cases beyond the paper as real runs: emulator process, bus, log, replay; and table1 beside the paper."""

import json

import numpy as np
import pytest

from driver.control.cases import Case
from driver.recording.reader import read_log
from tests.helpers import localbus_env, motioncard_cli

pytestmark = [pytest.mark.integration]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    return localbus_env(tmp_path_factory.mktemp("bus"))


cli = motioncard_cli


def test_a_ccft_run_over_the_bus_logs_its_laws_and_replays_bit_for_bit(env, tmp_path):
    """CCFT: the laws of CCF (friction feedforward, CCC) with the tuned observer and pre-filter."""
    log = tmp_path / "ccft.mcap"
    p = cli(env, "run", "-i", "local", "--machine", "dyna1007-twin", "--case", "CCFT", "--feed", "5000",
            "--turns", "0.3", "--mode", "lockstep", "--log", str(log), "--json")
    assert p.returncode == 0, p.stderr
    rows = [m for m in read_log(log).decoded("/axis/x")]
    friction = np.array([r["friction_feedforward_mm_s"] for r in rows])
    coupling = np.array([r["coupling_mm_s"] for r in rows])
    assert np.abs(friction).max() > 0.5 and (friction > 0).any() and (friction < 0).any()   # both directions
    assert np.abs(coupling).max() > 0.0
    check = cli(env, "replay", str(log), "--check", "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stdout + check.stderr


def test_table1_sets_a_new_case_beside_the_papers_case_c(env, tmp_path):
    p = cli(env, "table1", "-i", "local", "--machine", "dyna1007-twin", "--cases", "C,CCF,CCFT", "--mode", "lockstep",
            "--turns", "0.3", "--log-dir", str(tmp_path), "--json")
    assert p.returncode == 0, p.stderr
    rows = {(r["case"], r["feed_mm_min"]): r for r in json.loads(p.stdout)["results"]}
    for feed in (5000.0, 600.0):
        for case in ("CCF", "CCFT"):
            assert rows[(case, feed)]["paper_case"] == "C"
            assert rows[(case, feed)]["paper_contour_rms_mm"] == rows[("C", feed)]["paper_contour_rms_mm"]
        assert rows[("CCFT", feed)]["contour_rms_mm"] != rows[("CCF", feed)]["contour_rms_mm"]   # its own filters
    for case in ("CCF", "CCFT"):
        assert rows[(case, 5000.0)]["contour_rms_mm"] < 0.7 * rows[("C", 5000.0)]["contour_rms_mm"]
    text = cli(env, "table1", "-i", "local", "--machine", "dyna1007-twin", "--cases", "CCF", "--mode", "lockstep",
               "--turns", "0.1", "--log-dir", str(tmp_path / "t"))
    assert text.returncode == 0 and "[C x" in text.stdout, text.stdout + text.stderr


def test_table1_checks_its_cases_before_the_first_run(env, tmp_path):
    """A named case the machine cannot run is one error line before any run; --cases all leaves it out."""
    p = cli(env, "table1", "-i", "local", "--cases", "A,CCF", "--mode", "lockstep", "--turns", "0.02",
            "--log-dir", str(tmp_path / "named"))
    assert p.returncode != 0
    assert p.stderr.strip().splitlines()[-1].startswith("motioncard: error: case CCF needs a friction model: axis x")
    assert "case A" not in p.stderr and not (tmp_path / "named").exists()
    p = cli(env, "table1", "-i", "local", "--cases", "all", "--mode", "lockstep", "--turns", "0.02",
            "--log-dir", str(tmp_path / "all"), "--json")
    assert p.returncode == 0, p.stderr
    plugins = [c.name for c in Case if c.plugin is not None]             # installed case plug-ins run too
    assert sorted({r["case"] for r in json.loads(p.stdout)["results"]}) == sorted(["A", "B", "C", *plugins])
    for case in ("CCC", "CFF", "CCF", "CCFT"):
        assert f"--cases all: leaving out case {case}:" in p.stderr
