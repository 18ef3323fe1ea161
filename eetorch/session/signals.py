"""A session's ordinary stops: SIGTERM, SIGHUP and Ctrl-C end it like quitting.

A logout, a shutdown, a closed terminal (SIGHUP), a process manager (SIGTERM) and Ctrl-C
(SIGINT) all stop a live session. :func:`stop_on_signals` turns the first of them into a
:class:`SessionStopped` raised in the main thread, where the session's loop ends as it does
at the end of its source; the session is then analysed, smoothed and written as usual. While
that wind-down runs, further signals of these kinds are logged and ignored (a terminal's
hang-up often comes with a second one; a process manager's SIGKILL, if it comes, cannot be
caught, which is why the recording and the record are written to survive it).

    with stop_on_signals() as stop:
        try:
            for frame in source: ...
        except SessionStopped as s:
            ended = s.ending            # "terminated", "hangup" or "interrupted"
        ...                             # the wind-down: signals noted, not raised
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["ENDING_OF_SIGNAL", "SessionStopped", "stop_on_signals"]

log = logging.getLogger("eetorch")

ENDING_OF_SIGNAL: dict[int, str] = {
    signal.SIGTERM: "terminated",
    signal.SIGINT: "interrupted",
    **({signal.SIGHUP: "hangup"} if hasattr(signal, "SIGHUP") else {}),
}
"""The record's ending (:data:`eetorch.clinic.record.ENDINGS`) of each signal handled."""


class SessionStopped(BaseException):
    """The session was stopped by a signal (a :class:`BaseException`, as
    :class:`KeyboardInterrupt` is, so that no ``except Exception`` on the way swallows it).

    Attributes:
        signum: the signal's number.
        ending: ``"terminated"``, ``"hangup"`` or ``"interrupted"``.
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.ending = ENDING_OF_SIGNAL.get(self.signum, "terminated")
        super().__init__(f"stopped by {signal.Signals(self.signum).name}")


class _Stop:
    """What :func:`stop_on_signals` yields: the first signal's ending, once one came."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.armed = True

    @property
    def ending(self) -> str | None:
        return None if self.signum is None else ENDING_OF_SIGNAL.get(self.signum, "terminated")

    def disarm(self) -> None:
        """From now on a signal is noted and ignored (the wind-down must not be cut short)."""
        self.armed = False


@contextmanager
def stop_on_signals() -> Iterator[_Stop]:
    """Within the block, the first SIGTERM, SIGHUP or SIGINT raises :class:`SessionStopped`
    in the main thread; later ones (or any once :meth:`_Stop.disarm` is called) are logged and
    ignored. The previous handlers come back on exit. Outside the main thread (where Python
    cannot set handlers) it does nothing."""
    stop = _Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum, _frame):
        name = signal.Signals(signum).name
        if stop.armed and stop.signum is None:
            stop.signum = signum
            stop.disarm()
            raise SessionStopped(signum)
        log.warning("%s received while the session is being written: ignored", name)

    previous = {s: signal.signal(s, handler) for s in ENDING_OF_SIGNAL}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
