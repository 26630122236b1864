"""``motioncard.runner.StopFlag``: what SIGINT and SIGTERM ask of a run."""

import os
import signal

from driver.control.scheduler import StopRequest
from motioncard.runner import StopFlag


def test_first_signal_asks_for_a_controlled_stop_the_second_for_disabling_at_once():
    with StopFlag() as stop:
        assert stop() is StopRequest.NONE and not stop.set
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop() is StopRequest.CONTROLLED
        os.kill(os.getpid(), signal.SIGINT)
        assert stop() is StopRequest.IMMEDIATE and stop.signals == ["SIGTERM", "SIGINT"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # put back on exit
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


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
