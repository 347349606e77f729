"""SIGINT and SIGTERM as exceptions while a hardware trial runs, so that every way out passes
through the backend's stop.

Python turns SIGINT into KeyboardInterrupt, but SIGTERM ends the process at once: no
`finally` runs and nothing stops the arm. `SignalGuard.install()` (main thread only: Python
delivers signals there) makes both raise `faults.Interrupted` in the main thread, at the next
bytecode; ur-rtde's calls hold the GIL while they block, and the backend makes only short
ones, so it arrives within milliseconds. Inside `deferred()` (the stop sequence itself) a
signal is noted in `pending` instead of interrupting the stop.
"""

from __future__ import annotations

import contextlib
import signal
import threading

from blindjax.hardware.faults import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class SignalGuard:
    """Installs and restores the handlers; `pending`: signals that arrived while deferred."""

    def __init__(self):
        self._previous: dict = {}
        self._deferring = 0
        self.pending: list[int] = []

    @property
    def installed(self) -> bool:
        return bool(self._previous)

    def install(self) -> bool:
        """Install the handlers; False (nothing done) outside the main thread."""
        if self._previous or threading.current_thread() is not threading.main_thread():
            return bool(self._previous)
        self._previous = {sig: signal.signal(sig, self._handle) for sig in SIGNALS}
        return True

    def restore(self):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    @contextlib.contextmanager
    def deferred(self):
        self._deferring += 1
        try:
            yield
        finally:
            self._deferring -= 1

    def _handle(self, signum, frame):
        del frame
        if self._deferring:
            self.pending.append(signum)
            return
        raise Interrupted(signum)


__all__ = ["SIGNALS", "SignalGuard"]
