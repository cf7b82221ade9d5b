"""Turns Ctrl-C and SIGTERM (what Slurm sends before preemption) into a polite stop request."""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType

__all__ = ["StopRequest"]

log = logging.getLogger(__name__)


class StopRequest:
    """Context manager: the first SIGINT/SIGTERM/SIGUSR2 sets :attr:`requested`; a second Ctrl-C aborts.

    The training loop polls :attr:`requested` at episode boundaries, writes a
    resumable checkpoint and returns. A SIGINT after the first signal raises
    ``KeyboardInterrupt`` (Ctrl-C twice: stop now, without a checkpoint); a
    repeated SIGTERM or SIGUSR2 is the same request again, since a scheduler or a
    driver script may signal every process of a job (and sends SIGKILL when it
    means it). On leaving the context, a signal that arrived is handed on to the
    handler that was installed before, if it was a Python function: submitit's
    SIGUSR2 handler (sent before a Slurm time limit) then requeues the job, which
    continues with ``resume=auto``. Outside the main thread (where Python cannot
    install signal handlers) it does nothing.

    Args:
        action: what the program does on a stop request, for the log line the first signal writes.

    Examples:
        >>> with StopRequest() as stop:
        ...     stop.requested
        False
    """

    _SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR2)

    def __init__(self, action: str = "finishing the episode, then saving a resumable checkpoint") -> None:
        self.action = action
        self.requested = False
        self.signal_name: str | None = None
        self._received: int | None = None
        self._previous: dict[int, object] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt("SIGINT after a stop request: stopping without a checkpoint")
            return
        self.requested = True
        self._received = signum
        self.signal_name = signal.Signals(signum).name
        log.warning("%s received: %s", self.signal_name, self.action)

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            for sig in self._SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc_info) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        previous = self._previous.get(self._received)
        self._previous.clear()
        if callable(previous) and previous is not signal.default_int_handler:
            previous(self._received, None)
