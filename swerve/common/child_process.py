"""Python child processes for code whose failures must not become ours: started, talked to and ended here.

A user's controller runs in a child process (`swerve.scenarios.suite.sandbox`,
and the import probe of `swerve.control.controllers.resolve_controller`), so
that nothing it does, `sys.exit`, `os._exit`, a crash, a hang, can end or
stall the process that writes the verdicts. This module is both sides of the
conversation:

- the parent (`start`, `Child`) starts `python -c CODE` with its own
  `sys.path` and working folder, in a session of its own (a Ctrl-C in the
  terminal reaches the parent, which ends the child itself), with stdin
  closed and stdout and stderr into a log file; it sends tasks as pickles
  (the parent trusts what it sends) and reads the child's messages as JSON
  only, each at most `MAX_MESSAGE_BYTES`, with a deadline (`Child.receive`),
  so that nothing a child sends can run code in the parent or make it wait
  for ever; `Child.kill` ends the child's whole process group;
- the child (`child_setup`, `send`, `receive_task`) ignores SIGINT, ends
  itself when its parent has gone (`PARENT_POLL_S`), and writes each message
  whole.

Messages are framed: 8 bytes of length (network order), then the bytes.
"""

from __future__ import annotations

import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from swerve.common.text import shortened

FRAME = struct.Struct("!Q")
#: [bytes] The largest message a child may send (an episode's summary is well under 1 MB).
MAX_MESSAGE_BYTES = 64 * 2**20
#: [s] How often a child checks that its parent is alive.
PARENT_POLL_S = 0.5
#: [characters] How much of the end of a child's log a failure quotes.
LOG_TAIL_CHARS = 400


class ChildEnded(RuntimeError):
    """The child process ended, or sent something that is not a message, before the message awaited."""


def _read_exactly(fd: int, count: int, deadline: float | None) -> bytes | None:
    """`count` bytes from `fd`; None when `deadline` (time.monotonic) passes first; ChildEnded at end of file."""
    chunks, got = [], 0
    while got < count:
        wait = None if deadline is None else deadline - time.monotonic()
        if wait is not None and wait <= 0:
            return None
        ready, _, _ = select.select([fd], [], [], None if wait is None else min(wait, 0.2))
        if not ready:
            continue
        chunk = os.read(fd, min(count - got, 2**20))
        if not chunk:
            raise ChildEnded("end of file")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _strict_constant(name: str):
    raise ValueError(f"{name} is not JSON")


class Child:
    """A started child (`start`): its process, the pipe it reads tasks from, the pipe it writes messages to."""

    def __init__(self, process: subprocess.Popen, tasks_fd: int, messages_fd: int, log: Path):
        self.process = process
        self.tasks_fd = tasks_fd
        self.messages_fd = messages_fd
        self.log = log
        self._pending = b""  # a frame header read before a deadline passed

    def send(self, task) -> None:
        """Send `task` (pickled); ChildEnded when the child has gone."""
        data = pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            os.write(self.tasks_fd, FRAME.pack(len(data)))
            view = memoryview(data)
            while view:
                view = view[os.write(self.tasks_fd, view) :]
        except (BrokenPipeError, OSError) as error:
            raise ChildEnded(f"cannot send: {error}") from None

    def receive(self, deadline: float | None) -> dict | None:
        """The child's next message (a JSON object), or None when `deadline` (time.monotonic) passes first.

        ChildEnded when the child ended, or sent too much or something that is not a JSON object.
        """
        while len(self._pending) < FRAME.size:  # a header read in parts is kept across deadlines
            wait = None if deadline is None else deadline - time.monotonic()
            if wait is not None and wait <= 0:
                return None
            ready, _, _ = select.select([self.messages_fd], [], [], None if wait is None else min(wait, 0.2))
            if ready:
                chunk = os.read(self.messages_fd, FRAME.size - len(self._pending))
                if not chunk:
                    raise ChildEnded("end of file")
                self._pending += chunk
        (length,) = FRAME.unpack(self._pending)
        if length > MAX_MESSAGE_BYTES:
            raise ChildEnded(f"a message of {length} bytes (at most {MAX_MESSAGE_BYTES})")
        data = _read_exactly(
            self.messages_fd, length, None if deadline is None else max(deadline, time.monotonic() + 30)
        )
        self._pending = b""
        if data is None:
            raise ChildEnded("a message cut short")
        try:
            message = json.loads(data.decode("utf-8"), parse_constant=_strict_constant)
        except ValueError as error:
            raise ChildEnded(f"a message that is not strict JSON ({error})") from None
        if not isinstance(message, dict):
            raise ChildEnded("a message that is not a JSON object")
        return message

    def alive(self) -> bool:
        return self.process.poll() is None

    def reap(self, timeout_s: float = 5.0) -> None:
        """Wait up to `timeout_s` for a child whose pipe closed to end, then end it (it may have closed the pipe
        and lived on)."""
        try:
            self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()

    def kill(self) -> None:
        """End the child and everything it started (its process group), and close the pipes."""
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                self.process.kill()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:  # a process in uninterruptible sleep: the kernel reaps it later
            pass
        for fd in (self.tasks_fd, self.messages_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        self.tasks_fd = self.messages_fd = -1

    def close(self) -> None:
        """`kill`, and remove the log."""
        self.kill()
        self.log.unlink(missing_ok=True)

    def ended_words(self) -> str:
        """How the child ended ("exited with code 0", "was killed by SIGSEGV"), with the end of its log."""
        code = self.process.poll()
        if code is None:
            how = "is still running"
        elif code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        else:
            how = f"exited with code {code}"
        return how + self.log_tail()

    def log_tail(self) -> str:
        """'; it printed: ...' (the last line of its stdout and stderr, or its fatal error's, shortened), or ''."""
        try:
            with open(self.log, "rb") as handle:
                handle.seek(max(0, os.fstat(handle.fileno()).st_size - 4 * LOG_TAIL_CHARS))
                text = handle.read().decode("utf-8", "backslashreplace")
        except OSError:
            return ""
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        if not lines:
            return ""
        # a crash's own words (Python's fault handler lists the extension modules after them)
        fatal = [line for line in lines if line.startswith("Fatal Python error")]
        return f"; it printed: {shortened(fatal[-1] if fatal else lines[-1], LOG_TAIL_CHARS)}"

    def clear_log(self) -> None:
        """Empty the log (the child appends to it): each task's failure quotes its own lines."""
        try:
            os.truncate(self.log, 0)
        except OSError:
            pass


def start(code: str, arguments: tuple[str, ...] = ()) -> Child:
    """A child `python -c code` with this process's `sys.path` and working folder (module docstring).

    `code` calls `child_setup()` first; it finds its pipes' descriptors as `sys.argv[1]` (tasks) and
    `sys.argv[2]` (messages), its parent's `sys.path` as JSON in `sys.argv[3]`, then `arguments`.
    """
    task_read, task_write = os.pipe()
    message_read, message_write = os.pipe()
    handle, log = tempfile.mkstemp(prefix="swerve-child-", suffix=".log")
    os.close(handle)
    log_file = open(log, "ab")  # appended to: the parent may empty it between tasks
    try:
        process = subprocess.Popen(
            [sys.executable, "-c", code, str(task_read), str(message_write), json.dumps(sys.path), *arguments],
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=log_file,
            pass_fds=(task_read, message_write),
            start_new_session=True,
            close_fds=True,
        )
    except BaseException:
        for fd in (task_read, task_write, message_read, message_write):
            os.close(fd)
        Path(log).unlink(missing_ok=True)
        raise
    finally:
        log_file.close()
    os.close(task_read)  # the child's ends
    os.close(message_write)
    return Child(process, task_write, message_read, Path(log))


# --- the child's side ------------------------------------------------------------------------------------------


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:  # the parent has gone: nobody will read what this process computes
            os._exit(3)


def child_setup() -> tuple[int, int, tuple[str, ...]]:
    """In the child, first: the parent's `sys.path`, SIGINT ignored, the parent watched; (tasks fd, messages fd,
    the further arguments)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when a run stops
    tasks, messages, path = int(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
    sys.path[:] = [entry for entry in path if isinstance(entry, str)]
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True, name="swerve-parent-watch").start()
    return tasks, messages, tuple(sys.argv[4:])


def send(fd: int, message: dict) -> None:
    """Write `message` (strict JSON) whole to the parent, on the descriptor `fd` (`child_setup`'s messages)."""
    data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
    view = memoryview(FRAME.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


def receive_task(fd: int):
    """The parent's next task (unpickled) from the descriptor `fd` (`child_setup`'s tasks); None when the parent
    closed the pipe."""
    try:
        header = _read_exactly(fd, FRAME.size, None)
        (length,) = FRAME.unpack(header)
        return pickle.loads(_read_exactly(fd, length, None))  # noqa: S301 - from the parent, which made it
    except ChildEnded:
        return None
