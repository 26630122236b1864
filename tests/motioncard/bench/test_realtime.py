"""Known answers for the arithmetic behind `motioncard bench` (misses, runs, percentiles)."""

import numpy as np

from driver.control.scheduler import RunResult, RunStatus
from motioncard.bench.realtime import bare_missed_cycles, longest_run, missed_cycles, percentiles

T = 1e-3


def _result(lateness_s, delay_s) -> RunResult:
    n = len(lateness_s)
    z = np.zeros(n)
    return RunResult(RunStatus.COMPLETED, "", n, np.zeros((n, 2)), np.ones(n, bool), np.array(lateness_s),
                     z, z, z, np.array(delay_s), 0)


def test_a_tick_late_by_whole_periods_missed_the_slots_it_skipped():
    # on time; 2.5 periods late (2 skipped slots, its own commands out 2.8 ms after plan: missed);
    # commands 1.2 ms after plan (missed); on time
    r = _result([0.0, 2.5e-3, 0.0, 0.0], [0.3e-3, 2.8e-3, 1.2e-3, 0.3e-3])
    assert missed_cycles(r, T) == [False, True, True, True, True, False]
    assert longest_run(np.array(missed_cycles(r, T))) == 4


def test_the_bare_loop_counts_misses_the_same_way():
    assert bare_missed_cycles(np.array([0.0, 1.0e-3, 0.2e-3, 3.4e-3]), T) == \
        [False, True, True, False, True, True, True, True]
    assert longest_run(np.array([False, True, True, False, True])) == 2
    assert longest_run(np.array([], bool)) == 0


def test_percentiles_are_in_microseconds_and_ignore_missing_values():
    x = np.array([1e-6, 2e-6, np.nan, 3e-6, 100e-6])
    p = percentiles(x, ("p50", "p99", "max"))
    assert p["p50"] == 2.5 and p["max"] == 100.0
    assert 3.0 < p["p99"] < 100.0
