"""Episodes run in a child process, each within a wall-clock budget: what a controller does cannot fake a verdict.

`swerve test`, `swerve sweep` and `swerve compare` never import or run a
controller that is not built in (nor, for one rule for all, a built-in one)
in the process that stores verdicts and writes the JUnit file: a `Sandbox`
runs each task in a child process of its own (`swerve.common.child_process`),
which it starts on first use and again after the child ended. The child's
answer is JSON, checked before use; nothing it sends is unpickled.

What can happen to a task (`TaskOutcome.status`):

- "done": the function returned; `value` is its JSON-ready result;
- "error": it raised (the exception's type and first line), or the child
  ended before answering (`sys.exit` or `os._exit` outside the controller
  containment, a crash, the kernel's OOM killer: how it ended and the last
  line it printed), or its answer was not what the task returns;
- "timeout": it ran past its budget (`Budget`); the child and everything it
  started are killed, and the next task gets a new child.

A budget has two parts, both wall-clock seconds: each controller design
(creating the controller and each `design` call, which the child announces
through `contained.PHASE_LISTENER`) gets `design_s`, for up to `MAX_DESIGNS`
designs (later ones count against the run budget); everything else of the
task together gets `run_s`. `episode_budget` sizes them from the episode's
simulated time (docs/controller-api.md, "Where your code runs, and for how
long"): `RUN_BASE_S` plus `RUN_PER_SIMULATED_S` for each simulated second of
each run the task makes, and `DESIGN_S` per design; a command's
`--episode-timeout` and `--design-timeout` replace them.

A child is replaced after `RECYCLE_AFTER` tasks, so that whatever a
controller or a library keeps between episodes cannot make it grow without
bound (docs/performance.md, "Worker memory").
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import time
import traceback

from swerve.common import child_process
from swerve.common.stopping import STOP

#: [s] The run budget of any task, whatever it simulates (start-up, loading the maneuver library, writing).
RUN_BASE_S = 60.0
#: [s] The run budget for each simulated second of each run: far above what one takes on a 2-core machine
#: (the MPC's solves, about 2 ms a tick at 120 Hz, the slowest: docs/controllers-mpc.md).
RUN_PER_SIMULATED_S = 10.0
#: [s] The budget of each controller design (the first robust LPV synthesis on a fresh machine takes minutes).
DESIGN_S = 900.0
#: The designs of one task that get their own budget (an episode designs one law per maneuver, a handful).
MAX_DESIGNS = 16
#: [s] How long a new child may take to import swerve and say it is ready (not part of any task's budget).
START_S = 300.0
#: Tasks after which a child is replaced by a new one.
RECYCLE_AFTER = 200
#: Only swerve's own functions run in a child: a task names a function of a module under this prefix.
TASK_PREFIXES = ("swerve.",)


@dataclasses.dataclass(frozen=True)
class Budget:
    """A task's wall-clock budget [s]: `run_s` for all of it but its designs, `design_s` for each design."""

    run_s: float
    design_s: float = DESIGN_S

    def __post_init__(self):
        for name in ("run_s", "design_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"a time limit must be a positive number of seconds, got {name}={value!r}")


def episode_budget(simulated_s: float, runs: int = 1, episode_s: float | None = None, design_s: float | None = None):
    """The `Budget` of a task of `runs` runs of an episode that simulates `simulated_s` [s] (module docstring);
    `episode_s` and `design_s` replace the sized defaults."""
    run_s = RUN_BASE_S + RUN_PER_SIMULATED_S * simulated_s * runs if episode_s is None else episode_s
    return Budget(run_s, DESIGN_S if design_s is None else design_s)


@dataclasses.dataclass(frozen=True)
class TaskOutcome:
    """What became of a task: `status` "done", "error" or "timeout" (module docstring), `value` (done),
    `message` (one line: error, timeout), `wall_time_s` from sending the task to its end."""

    status: str
    value: object = None
    message: str = ""
    wall_time_s: float = 0.0

    def line(self) -> str:
        """'error: ...' or 'timeout: ...', the stored verdict of a task that did not finish."""
        return f"{self.status}: {self.message}"


_CHILD_CODE = "from swerve.scenarios.suite.sandbox import _child_main; _child_main()"


class Sandbox:
    """A child process that runs swerve's functions for this process, one task at a time (module docstring).

    Use as a context manager, or `close` it: the child is killed. `prefixes` are the module prefixes of the
    functions it runs (`TASK_PREFIXES`; tests add their own).
    """

    def __init__(self, recycle_after: int = RECYCLE_AFTER, prefixes: tuple[str, ...] = TASK_PREFIXES):
        self.recycle_after = recycle_after
        self.prefixes = tuple(prefixes)
        self._child: child_process.Child | None = None
        self._tasks = 0

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Kill the child, if any."""
        if self._child is not None:
            self._child.close()
            self._child = None

    def _ready_child(self) -> child_process.Child:
        if self._child is not None and (not self._child.alive() or self._tasks >= self.recycle_after):
            self.close()
        if self._child is None:
            child = child_process.start(_CHILD_CODE)
            try:
                message = child.receive(time.monotonic() + START_S)
            except child_process.ChildEnded:
                child.reap()
                words = child.ended_words()
                child.close()
                raise RuntimeError(f"a sandbox process did not start: it {words}") from None
            if message != {"ready": True}:
                child.close()
                raise RuntimeError(f"a sandbox process did not start within {START_S:g} s: {str(message)[:200]}")
            self._child, self._tasks = child, 0
        return self._child

    def run(self, function: str, args: tuple, budget: Budget, stop: bool = False, what: str = "episode") -> TaskOutcome:
        """Run `function` ("swerve.module:name") on `args` in the child, within `budget`; its `TaskOutcome`.

        `what` the task is, in its messages ("episode", "measurement").

        With `stop`, a stop request (`STOP`, a signal to this process) kills the task at once and raises
        KeyboardInterrupt, as an episode run in this process would be interrupted.
        """
        if not function.startswith(self.prefixes):
            raise ValueError(f"this sandbox runs functions of {', '.join(self.prefixes)}, not {function!r}")
        child = self._ready_child()
        child.clear_log()
        started = time.monotonic()
        try:
            child.send({"function": function, "args": args})
        except child_process.ChildEnded:
            self.close()
            return TaskOutcome("error", message=f"the {what}'s process ended before its task", wall_time_s=0.0)
        self._tasks += 1
        design_started: float | None = None
        designed_s = 0.0  # time spent in finished designs: not part of the run budget
        designs = 0  # past MAX_DESIGNS, designs count against the run budget: no child escapes it by announcing

        def elapsed() -> float:
            return time.monotonic() - started

        while True:
            if design_started is not None:
                limit_at = design_started + budget.design_s
                over = f"a design ran past its {budget.design_s:g} s limit (--design-timeout)"
            else:
                limit_at = started + designed_s + budget.run_s
                over = f"the {what} ran past its {budget.run_s:g} s limit (--episode-timeout), designs aside"
            # polled when stoppable: a signal is seen within a tenth of a second
            deadline = min(limit_at, time.monotonic() + 0.1) if stop else limit_at
            try:
                message = child.receive(deadline)
            except child_process.ChildEnded as why:
                child.reap()
                words = child.ended_words() if str(why) == "end of file" else f"sent {why}"
                self.close()
                return TaskOutcome(
                    "error", message=f"the {what}'s process ended before its result: it {words}", wall_time_s=elapsed()
                )
            if message is None:
                if stop and STOP.received is not None:
                    self.close()
                    raise KeyboardInterrupt(STOP.received)
                if time.monotonic() >= limit_at:
                    self.close()
                    return TaskOutcome("timeout", message=over + "; its process was killed", wall_time_s=elapsed())
                continue
            if "phase" in message:
                if message["phase"] == "design" and design_started is None and designs < MAX_DESIGNS:
                    design_started, designs = time.monotonic(), designs + 1
                elif message["phase"] == "command" and design_started is not None:
                    designed_s += time.monotonic() - design_started
                    design_started = None
                continue
            if "result" in message:
                return TaskOutcome("done", value=message["result"], wall_time_s=elapsed())
            fault = message.get("fault")
            if isinstance(fault, str):
                return TaskOutcome("error", message=fault[:2000], wall_time_s=elapsed())
            self.close()
            return TaskOutcome(
                "error", message=f"the {what}'s process answered {str(message)[:200]}", wall_time_s=elapsed()
            )


# --- the child ------------------------------------------------------------------------------------------------


def _child_main() -> None:
    """The child's loop: say ready, then run each task the parent sends and answer it (module docstring)."""
    import os

    from swerve.common.jsonio import json_ready
    from swerve.common.text import described, escaped_surrogates

    tasks, messages, _ = child_process.child_setup()
    from threadpoolctl import threadpool_limits

    # as in the CLI's process (`swerve.cli.main`): its tasks' matrices are small, and BLAS threads only contend,
    # with each other and with the other sandboxes (README, "Performance")
    threadpool_limits(1)
    from swerve.control.controllers import contained
    from swerve.scenarios.episode import runner  # noqa: F401 - imported before the first task's clock starts

    contained.PHASE_LISTENER = lambda phase: child_process.send(messages, {"phase": phase})
    child_process.send(messages, {"ready": True})
    while True:
        task = child_process.receive_task(tasks)
        if task is None:
            os._exit(0)
        try:
            module, _, name = task["function"].partition(":")
            result = json_ready(getattr(importlib.import_module(module), name)(*task["args"]))
            answer = {"result": result}
        except BaseException as error:  # noqa: BLE001 - the task's failure is the parent's to record
            detail = escaped_surrogates(described(error)).splitlines()
            where = traceback.extract_tb(error.__traceback__)[-1:] if error.__traceback__ else []
            at = f" (at {where[0].filename}:{where[0].lineno})" if where else ""
            answer = {"fault": f"{type(error).__name__}: {detail[0] if detail else ''}{at}"}
        try:
            child_process.send(messages, answer)
        except (TypeError, ValueError):  # not strict JSON (NaN): the task's own fault
            child_process.send(messages, {"fault": "the task's result is not strict JSON"})
