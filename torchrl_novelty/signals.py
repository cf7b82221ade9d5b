"""Turns Ctrl-C and SIGTERM (what Slurm sends before preemption) into a polite stop request."""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType

__all__ = ["StopRequest"]

log = logging.getLogger(__name__)


class StopRequest:
    """Context manager: the first SIGINT/SIGTERM/SIGUSR2 sets :attr:`requested`; a second one aborts.

    The training loop polls :attr:`requested` at episode boundaries, writes a
    resumable checkpoint and returns. On leaving the context, a signal that
    arrived is handed on to the handler that was installed before, if it was a
    Python function: submitit's SIGUSR2 handler (sent before a Slurm time limit)
    then requeues the job, which continues with ``resume=auto``. Outside the main
    thread (where Python cannot install signal handlers) it does nothing.

    Examples:
        >>> with StopRequest() as stop:
        ...     stop.requested
        False
    """

    _SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGUSR2)

    def __init__(self) -> None:
        self.requested = False
        self.signal_name: str | None = None
        self._received: int | None = None
        self._previous: dict[int, object] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt(f"second {signal.Signals(signum).name}: stopping without a checkpoint")
        self.requested = True
        self._received = signum
        self.signal_name = signal.Signals(signum).name
        log.warning("%s received: finishing the episode, then saving a resumable checkpoint", self.signal_name)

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
