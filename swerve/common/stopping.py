"""SIGINT and SIGTERM as one stop request, which the long commands honour at points where stopping is safe.

`STOP` is the process's one request. `swerve.cli.main` installs it first
thing, for both signals (SIGTERM then behaves like SIGINT instead of killing
the process), in one of two modes:

- raising (every command but the runs of many episodes): a signal raises
  `KeyboardInterrupt(name)` at once, as Python's own SIGINT handler does;
- deferring (`swerve test`, `swerve sweep`): a signal only records its name
  (`STOP.received`); the command asks (`STOP.check()`, `STOP.received`)
  between its steps and stops there: before and after the cluster starts,
  between two stored episodes, and never inside Dask's start-up or shut-down,
  an SQLite commit or a file being written. Inside `STOP.interruptible()` (an
  episode running in this process) a signal raises at once; a second signal
  always does.

`hold(point)` is a test hook: with `SWERVE_HOLD_AT=POINT:FILE` in the
environment, the command writes FILE when it reaches POINT and waits there for
a signal (at most `HOLD_S`), so that a test sends its signal at a known point
of a run instead of at a guessed time.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The test hook's environment variable (`hold`).
HOLD_ENV = "SWERVE_HOLD_AT"
#: [s] The longest a `hold` waits for its signal.
HOLD_S = 600.0


class Stop:
    """A stop request from SIGINT or SIGTERM (module docstring)."""

    def __init__(self) -> None:
        self.received: str | None = None
        self._deferring = False
        self._interruptible = 0
        self._previous: dict = {}

    def install(self, deferring: bool) -> None:
        """Handle SIGINT and SIGTERM from now on, deferring them or raising (main thread only; elsewhere a no-op)."""
        if threading.current_thread() is not threading.main_thread():
            return
        self.received, self._deferring, self._interruptible = None, deferring, 0
        for number in SIGNALS:
            previous = signal.signal(number, self._handle)
            self._previous.setdefault(number, previous)

    def uninstall(self) -> None:
        """The handlers from before `install` back, and no signal received (a process that calls `swerve.cli.main`
        more than once, tests, then calls the library: a past command's signal must not stop it)."""
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()
        self.received, self._deferring = None, False

    @property
    def deferring(self) -> bool:
        return self._deferring

    def _handle(self, number, frame) -> None:
        first = self.received is None
        if first:
            self.received = signal.Signals(number).name
        if first and self._deferring and not self._interruptible:
            return
        raise KeyboardInterrupt(self.received)

    def check(self) -> None:
        """Raise `KeyboardInterrupt(name)` if a signal was received."""
        if self.received is not None:
            raise KeyboardInterrupt(self.received)

    @contextlib.contextmanager
    def interruptible(self) -> Iterator[None]:
        """A block that a signal interrupts at once (KeyboardInterrupt), also while deferring; checks first."""
        self.check()
        self._interruptible += 1
        try:
            yield
        finally:
            self._interruptible -= 1

    def sleep(self, seconds: float) -> bool:
        """Sleep `seconds` (a signal ends the sleep early only when it raises); whether a signal was received."""
        if self.received is None:
            time.sleep(seconds)
        return self.received is not None

    @property
    def exit_status(self) -> int:
        """128 + the signal's number, 0 when none was received."""
        return 128 + int(getattr(signal, self.received)) if self.received else 0


#: The process's stop request.
STOP = Stop()


def interrupted_name(error: BaseException) -> str:
    """The signal's name a `KeyboardInterrupt` stands for: its message when it names one, else `STOP`'s, else SIGINT."""
    text = str(error)
    if text in ("SIGINT", "SIGTERM"):
        return text
    return STOP.received or "SIGINT"


def hold(point: str) -> None:
    """The test hook (module docstring): at `point`, write the file `SWERVE_HOLD_AT` names and wait for a signal."""
    point_at, sep, path = os.environ.get(HOLD_ENV, "").partition(":")
    if not sep or point_at != point:
        return
    Path(path).write_text(f"{os.getpid()}\n")
    deadline = time.monotonic() + HOLD_S
    while STOP.received is None and time.monotonic() < deadline:
        time.sleep(0.05)
