"""``motioncard.run.runner.StopFlag``: what SIGINT and SIGTERM ask of a run."""

import os
import signal

from driver.control.scheduler import StopRequest
from motioncard.run.runner import StopFlag


def test_first_signal_asks_for_a_controlled_stop_the_second_for_disabling_at_once():
    # SIGINT as an interactive shell leaves it to python, whatever this test runner inherited (a
    # background job of a non-interactive shell ignores it: the next test)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with StopFlag() as stop:
            assert stop() is StopRequest.NONE and not stop.set
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop() is StopRequest.CONTROLLED
            os.kill(os.getpid(), signal.SIGINT)
            assert stop() is StopRequest.IMMEDIATE and stop.signals == ["SIGTERM", "SIGINT"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # put back on exit
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    finally:
        signal.signal(signal.SIGINT, old)


def test_an_ignored_sigint_stays_ignored_and_sigterm_is_handled_anyway():
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with StopFlag() as stop:
            assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            assert stop() is StopRequest.NONE
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop() is StopRequest.CONTROLLED
    finally:
        signal.signal(signal.SIGINT, old)


# -- retry_host_stalls: which trips are run again ---------------------------------------------------

def _outcome(tmp_path, status, stall_s=0.0, kind=""):
    import numpy as np

    from driver.analysis.metrics import PathErrors
    from driver.control.scheduler import RunResult
    from motioncard.run.runner import RunOutcome
    log = tmp_path / "case.mcap"
    z = np.zeros(0)
    result = RunResult(status, "", 0, np.zeros((0, 2)), z.astype(bool), z, z, z, z, z, 0, host_stall_s=stall_s,
                       stall_kind=kind)
    return RunOutcome(None, result, PathErrors(0, 0, 0, 0, 0), log, {}, {}, None)


def _retried(tmp_path, outcomes, retries=4):
    from motioncard.run.runner import retry_host_stalls
    queue = list(outcomes)

    def run_once():                                   # each run writes its log again
        (tmp_path / "case.mcap").write_bytes(b"log")
        return queue.pop(0)
    last, attempts = retry_host_stalls(run_once, tmp_path / "case.mcap", retries, lambda: False, "case")
    return last, attempts, len(outcomes) - len(queue)


def test_a_stall_past_the_timeout_is_retried_up_to_the_limit_one_just_under_it_once_and_a_fault_never(tmp_path, capsys):
    from driver.control.scheduler import RunStatus
    fault, done = RunStatus.NODE_FAULT, RunStatus.COMPLETED
    gap = [_outcome(tmp_path, fault, 0.015, "sync_gap") for _ in range(6)]
    last, attempts, ran = _retried(tmp_path, gap + [_outcome(tmp_path, done)], retries=4)
    assert (attempts, ran, last.result.host_stall_s) == (4, 5, 0.015)
    assert len(list((tmp_path / "stalled").iterdir())) == 4
    near = [_outcome(tmp_path, fault, 0.009, "near_sync_gap") for _ in range(3)]
    last, attempts, ran = _retried(tmp_path, near)
    assert (attempts, ran) == (1, 2) and last.result.stall_kind == "near_sync_gap"
    assert "just under the nodes' SYNC timeout (retried once)" in capsys.readouterr().err
    last, attempts, ran = _retried(tmp_path, [_outcome(tmp_path, fault), _outcome(tmp_path, done)])
    assert (attempts, ran) == (0, 1) and last.result.status is fault
