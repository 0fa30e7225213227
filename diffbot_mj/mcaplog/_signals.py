"""SIGINT and SIGTERM while a run log is being written (:class:`SignalGuard`): caught between the writer's calls,
deferred to the end of one, so that the file is finished from a consistent state; the handlers before it are
restored after."""

from __future__ import annotations

import signal
import threading
from typing import Any, Callable

from ..errors import critical_enter, critical_leave


__all__ = ["SignalGuard"]


class SignalGuard:
    """The run logger's SIGINT / SIGTERM handling.

    Args:
        die: called with the signal's number when it takes effect (outside a writer call); it finishes the file
            and raises.

    Attributes:
        busy: inside a writer call (a signal now waits for :meth:`leave`).
    """

    def __init__(self, die: Callable[[int], None]) -> None:
        self._die = die
        self.busy = False
        self._pending_signal: int | None = None
        self._old_handlers: dict[int, Any] = {}

    def install(self, handler: Callable[[int, Any], None]) -> None:
        """``handler`` for SIGINT and SIGTERM (main thread only: elsewhere Python cannot set one)."""
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old_handlers[sig] = signal.signal(sig, handler)

    def on_signal(self, signum: int, frame) -> None:
        """The signal now, or at the end of the writer call under way."""
        if self.busy:
            self._pending_signal = signum
            return
        self._die(signum)

    def enter(self) -> None:
        """A writer call begins."""
        self.busy = True
        critical_enter()          # a signal the CLI turns into Interrupted waits for leave

    def leave(self) -> None:
        """A writer call ends: a signal that came during it takes effect now."""
        self.busy = False
        try:
            if self._pending_signal is not None:
                sig, self._pending_signal = self._pending_signal, None
                self._die(sig)
        finally:
            critical_leave()

    def restore(self) -> None:
        """The handlers as they were before :meth:`install` (idempotent)."""
        for sig, old in self._old_handlers.items():
            try:
                signal.signal(sig, old)
            except (ValueError, TypeError):
                pass
        self._old_handlers.clear()
