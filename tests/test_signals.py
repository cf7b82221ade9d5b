import os
import signal

import pytest

from torchrl_novelty.app.signals import StopRequest


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_first_signal_requests_a_stop(sig):
    with StopRequest() as stop:
        os.kill(os.getpid(), sig)
        assert stop.requested and stop.signal_name == signal.Signals(sig).name


@pytest.mark.parametrize("first", [signal.SIGINT, signal.SIGTERM])
def test_a_ctrl_c_after_a_stop_request_aborts(first):
    with StopRequest():
        os.kill(os.getpid(), first)
        with pytest.raises(KeyboardInterrupt, match="SIGINT after a stop request"):
            os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.parametrize("again", [signal.SIGTERM, signal.SIGUSR2])
def test_a_repeated_sigterm_is_the_same_request(again):
    # e.g. Slurm signals every process of the job, and reproduce.py passes one more on to its runs
    with StopRequest() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), again)
        assert stop.requested and stop.signal_name == "SIGTERM"


def test_the_log_line_says_what_the_program_does(caplog):
    with StopRequest(action="starting no more runs") as stop:
        os.kill(os.getpid(), signal.SIGTERM)
    assert stop.requested and "SIGTERM received: starting no more runs" in caplog.text


def test_previous_handlers_come_back():
    before = signal.getsignal(signal.SIGTERM)
    with StopRequest():
        assert signal.getsignal(signal.SIGTERM) != before
    assert signal.getsignal(signal.SIGTERM) == before


def test_a_received_signal_is_handed_on_to_a_python_handler_installed_before():
    calls = []
    before = signal.signal(signal.SIGUSR2, lambda signum, frame: calls.append(signum))
    try:
        with StopRequest() as stop:
            os.kill(os.getpid(), signal.SIGUSR2)
            assert stop.requested and calls == []  # the checkpoint comes first ...
        assert calls == [signal.SIGUSR2]  # ... then e.g. submitit requeues the job
    finally:
        signal.signal(signal.SIGUSR2, before)


def test_ctrl_c_is_not_handed_on_to_pythons_default_handler():
    with StopRequest():
        os.kill(os.getpid(), signal.SIGINT)
    # leaving the context raised no KeyboardInterrupt
