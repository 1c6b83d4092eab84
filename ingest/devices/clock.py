"""Clocks for devices and the recorder: real time or virtual time that tests control.

:class:`RealClock` is the host's monotonic clock; :class:`VirtualClock` only moves
when told to (``sleep_until`` jumps to the time), so that simulated cameras, the files
back-end and the recorder (:class:`ingest.record.Recorder`) run on it without ever
sleeping, and tests never wait for, nor assert on, wall-clock time (STYLE.md, rule 8).
Times are integer nanoseconds (``now_ns``); ``sleep(seconds)`` is there for callers
that think in seconds.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

from toolkit.checks import check_int, check_nonnegative

__all__ = ["Clock", "VirtualClock", "RealClock"]


class Clock(Protocol):
    """Time source: ``now_ns()`` [ns] and ``sleep_until(t_ns)``."""

    def now_ns(self) -> int: ...

    def sleep_until(self, t_ns: int) -> None: ...


class VirtualClock:
    """A clock that only moves when told to: ``sleep_until`` jumps to the time.

    Parameters
    ----------
    start_ns : int, default 0
        The initial time [ns].
    """

    def __init__(self, start_ns: int = 0) -> None:
        self._t = check_int(start_ns, name="start_ns")
        self._lock = threading.Lock()

    def now_ns(self) -> int:
        return self._t

    def advance(self, dt_ns: int) -> None:
        """Move the clock forward by ``dt_ns`` >= 0 [ns]."""
        dt = check_int(dt_ns, name="dt_ns", minimum=0)
        with self._lock:
            self._t += dt

    def sleep_until(self, t_ns: int) -> None:
        with self._lock:
            self._t = max(self._t, int(t_ns))

    def sleep(self, seconds: float) -> None:
        self.advance(int(round(check_nonnegative(seconds, name="seconds") * 1e9)))


class RealClock:
    """The host's monotonic clock (``time.monotonic_ns``); ``sleep_until`` really sleeps."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, t_ns: int) -> None:
        dt = (int(t_ns) - time.monotonic_ns()) / 1e9
        if dt > 0:
            time.sleep(dt)

    def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` >= 0 [s]."""
        s = check_nonnegative(seconds, name="seconds")
        if s > 0:
            time.sleep(s)
