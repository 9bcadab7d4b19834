"""Containment of a controller's code: its failures become one exception type, its calls are timed.

An episode (and `swerve roa`, `swerve maneuver`, `swerve compare`) runs its
controller through `ContainedController`, a proxy around an instance of the
resolved controller's class (`contain`, given a `ControllerRef`).
Everything user code can do wrong at the seam becomes a `ControllerFault`
carrying the controller's name, the phase ("design" or "command"), the time,
a one-line message and the formatted traceback of the user's code:

- creating the controller or its `design` raises (anything but
  `SynthesisInfeasible`, the protocol's "no law for this reference", which
  passes through as it does for the built-in LPV controller), or `design`
  returns something that is not a `Law`, or a law whose `static_gain` is not
  a finite (3, 8) array or whose `identity` is not a JSON-ready dict;
- a law's `command` raises, or returns anything but 3 finite numbers.

"Raises" means any exception, `SystemExit` (a `sys.exit` in the user's code),
`GeneratorExit` and other `BaseException`s included: user code cannot end the
process through the seam, nor make a run that did not finish look finished.
Only `KeyboardInterrupt` passes through: an interrupt (Ctrl-C, or SIGTERM as
the commands turn it into one) still interrupts.

The laws `design` returns are wrapped in `ContainedLaw`. A law with a static
gain keeps running in the compiled loop: its gain is checked and forwarded,
and `command` is never called. Any other law has every `command` call timed
with `time.perf_counter`; `ContainedController.timing` reports the calls
against the controller's budget (`Controller.budget_s`, one control period by
default). The episode turns a fault
into an error outcome (`swerve.scenarios.episode.loop`); docs/controller-api.md
states the contract.
"""

from __future__ import annotations

import inspect
import json
import math
import time
import traceback

import numpy as np

from swerve.common import jsonio
from swerve.common.text import described, escaped_surrogates
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import N_INPUTS, N_STATES

from ..laws import Law
from ..reference import Reference
from ..synthesis import SynthesisInfeasible
from . import ControllerRef
from .base import Controller

PHASES = ("design", "command")
#: Told "design" when a controller is created or starts a design, "command" when that ends: the sandbox that
#: runs an episode in a child process (swerve.scenarios.suite.sandbox) sets it, to time designs on their own budget.
PHASE_LISTENER = None


def _entering(phase: str) -> None:
    if PHASE_LISTENER is not None:
        PHASE_LISTENER(phase)


class ControllerFault(Exception):
    """A controller's code failed at the seam (module docstring).

    Attributes
    ----------
    controller : str
        The controller's name (as selected: a registry name or a "module:Class" path).
    phase : str
        "design" (creating the controller, `design`, or what it returned) or "command".
    message : str
        One line: the exception's type and first line, or what was wrong with the result.
    traceback : str or None
        The formatted traceback from the user's code down to the raise (the
        containment's own frame left out); None for a wrong result.
    time_s : float or None
        For a command: the `time_s` the law was called with (time along its
        reference) [s]; None for a design.
    where : str or None
        "file:line" of the user's code where it failed (the innermost frame),
        or of the method that returned the wrong result.
    """

    def __init__(
        self,
        controller: str,
        phase: str,
        message: str,
        traceback: str | None = None,
        time_s: float | None = None,
        where: str | None = None,
    ):
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        # what a user's code raised reaches summaries, tables, JUnit and the terminal: nothing in it may break them
        safe = [
            None if text is None else escaped_surrogates(str(text)) for text in (controller, message, traceback, where)
        ]
        self.controller, self.message, self.traceback, self.where = safe
        self.phase, self.time_s = phase, time_s
        super().__init__(self.line())

    def __reduce__(self):  # rebuilt from its fields when it crosses a process boundary (a region-of-attraction worker)
        return (ControllerFault, (self.controller, self.phase, self.message, self.traceback, self.time_s, self.where))

    @classmethod
    def from_exception(cls, controller: str, phase: str, error: BaseException, time_s: float | None = None):
        """The fault for `error`, caught one frame above the user's code: that frame is left out of the traceback.

        Parameters
        ----------
        controller : str
            The controller's name.
        phase : str
            "design" or "command".
        error : BaseException
            What the user's code raised.
        time_s : float, optional
            The law's time for a command [s].
        """
        tb = error.__traceback__.tb_next if error.__traceback__ is not None else None
        try:
            text = "".join(traceback.format_exception(type(error), error, tb)) if tb is not None else None
        except Exception:  # noqa: BLE001 - a user's __str__ that raises: the traceback without its last line
            text = "".join(traceback.format_tb(tb)) if tb is not None else None
        where = None
        if tb is not None:
            frame = traceback.extract_tb(tb)[-1]
            where = f"{frame.filename}:{frame.lineno}"
        detail = described(error).splitlines()[0] if described(error) else ""
        message = f"{type(error).__name__}: {detail}" if detail else type(error).__name__
        return cls(controller, phase, message, text, time_s, where)

    def line(self) -> str:
        """The fault in one line: who, in which phase, when, what, where."""
        when = f" at t = {self.time_s:.3f} s along its reference" if self.time_s is not None else ""
        where = f" ({self.where})" if self.where else ""
        return f"controller {self.controller!r} failed in {self.phase}{when}: {self.message}{where}"

    def to_dict(self, t_s: float | None) -> dict:
        """The summary's `controller_error`: controller, phase, t_s (the
        episode's time [s], given), message, traceback, where.
        """
        return {
            "controller": self.controller,
            "phase": self.phase,
            "t_s": t_s,
            "message": self.message,
            "traceback": self.traceback,
            "where": self.where,
        }


def _where(function) -> str | None:
    """ "file:line" of a function's source, None when it has none (a builtin, a compiled extension)."""
    try:
        return f"{inspect.getsourcefile(function)}:{inspect.getsourcelines(function)[1]}"
    except (OSError, TypeError):
        return None


def _short(value) -> str:
    """`value` for a one-line message: at most 120 characters, no line break."""
    if isinstance(value, np.ndarray):
        text = f"array {np.array2string(value, precision=6, separator=', ', max_line_width=10**6)}"
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= 120 else text[:117] + "..."


class ContainedLaw(Law):
    """A controller's law behind the containment (module docstring); the same `command`, checked and timed.

    Parameters
    ----------
    inner : Law
        The law the controller designed.
    controller : str
        The controller's name, for faults and the identity.
    timed : bool
        Record the duration of every `command` call (`durations_s`).

    Attributes
    ----------
    inner : Law
    static_gain : ndarray (3, 8) or None
        The inner law's gain, checked and read-only: the law then runs compiled.
    identity : dict
        The inner law's identity (JSON-ready), with "controller" added when it has none.
    calls : int
        `command` calls so far (one that failed included).
    durations_s : list of float or None
        The duration of each call [s] when `timed`.

    Any other attribute is the inner law's (a predictive law's `stats`).
    """

    def __init__(self, inner: Law, controller: str, timed: bool = True):
        self.inner, self.controller = inner, controller
        self.calls = 0
        self.durations_s: list[float] | None = [] if timed else None
        identity = getattr(inner, "identity", None)
        if identity is None:
            identity = {}
        if not isinstance(identity, dict):
            raise ControllerFault(
                controller,
                "design",
                f"the law's identity is {type(identity).__name__}, not a dict",
                where=_where(type(inner)),
            )
        try:
            identity = json.loads(jsonio.dumps(identity, indent=None))
        except (TypeError, ValueError) as error:
            raise ControllerFault(
                controller, "design", f"the law's identity is not JSON-ready: {error}", where=_where(type(inner))
            ) from None
        self.identity = {"controller": controller, **identity}
        gain = getattr(inner, "static_gain", None)
        if gain is not None:
            try:
                gain = np.array(gain, dtype=np.float64)
            except (TypeError, ValueError) as error:
                raise ControllerFault(
                    controller, "design", f"the law's static_gain is not numeric: {error}", where=_where(type(inner))
                ) from None
            if gain.shape != (N_INPUTS, N_STATES) or not np.all(np.isfinite(gain)):
                raise ControllerFault(
                    controller,
                    "design",
                    f"the law's static_gain must be a finite ({N_INPUTS}, {N_STATES}) array, got shape {gain.shape}",
                    where=_where(type(inner)),
                )
            gain.setflags(write=False)
        self.static_gain = gain

    def command(self, time_s, state, reference_state, reference_input):
        """The inner law's command (3,), checked; a `ControllerFault` when it raises or returns anything else.

        Parameters
        ----------
        time_s, state, reference_state, reference_input
            As `Law.command`.
        """
        self.calls += 1
        started = time.perf_counter()
        try:
            raw = self.inner.command(time_s, state, reference_state, reference_input)
        except KeyboardInterrupt:  # an interrupt interrupts (module docstring)
            raise
        except BaseException as error:  # noqa: BLE001 - user code: whatever it raises is a fault of the controller
            self._time(started)
            raise ControllerFault.from_exception(self.controller, "command", error, float(time_s)) from None
        self._time(started)
        try:  # checked on Python floats: a third of the cost of numpy's isfinite on 3 numbers
            values = np.asarray(raw, dtype=np.float64).tolist()
            good = len(values) == N_INPUTS and all(map(math.isfinite, values))
        except (TypeError, ValueError):
            good = False
        if not good:
            raise ControllerFault(
                self.controller,
                "command",
                f"returned {_short(raw)}; expected 3 finite numbers [delta_f rad, tau_f N m, tau_r N m]",
                time_s=float(time_s),
                where=_where(type(self.inner).command),
            )
        return np.array(values)

    def _time(self, started: float) -> None:
        if self.durations_s is not None:
            self.durations_s.append(time.perf_counter() - started)

    def __getattr__(self, name):
        """What the law itself records besides the protocol (a predictive law's `stats`): the inner law's."""
        if name == "inner":  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)


class ContainedController(Controller):
    """A proxy around a controller (module docstring): `design` contained, its laws `ContainedLaw`.

    Attributes and methods not defined here are the inner controller's, and
    `isinstance(proxy, type(inner))` holds (`__class__` is forwarded), so that
    code asking which controller it has (the planner's LPV check, which takes
    the maneuver library's gains) sees the controller itself.

    Parameters
    ----------
    inner : Controller
        The controller (an instance).
    name : str, optional
        The name it was selected by; default its `name` attribute.
    period_s : float, optional
        The control period [s]: the budget when the controller's `budget_s` is None.
    timed : bool
        Time every `command` call of its laws (`timing`).
    """

    def __init__(self, inner: Controller, name: str | None = None, period_s: float | None = None, timed: bool = True):
        self.inner = inner
        own = getattr(inner, "name", None)
        self.name = name if name is not None else (own if isinstance(own, str) else type(inner).__qualname__)
        self.period_s = period_s
        self.timed = timed
        self.laws: list[ContainedLaw] = []

    @property
    def __class__(self):  # noqa: D401 - isinstance sees the inner controller's class (class docstring)
        return type(self.inner)

    def __getattr__(self, attribute):
        if (
            attribute.startswith("__") or attribute == "inner"
        ):  # nothing of the proxy's own: no recursion while unpickling
            raise AttributeError(attribute)
        return getattr(self.inner, attribute)

    def __reduce__(self):  # pickled as its parts (region-of-attraction workers each get a copy)
        return (ContainedController, (self.inner, self.name, self.period_s, self.timed))

    def __repr__(self) -> str:
        return f"ContainedController({self.inner!r}, name={self.name!r})"

    @property
    def avoids(self) -> bool:
        """The inner controller's `avoids` (True when it does not say)."""
        return bool(getattr(self.inner, "avoids", True))

    @property
    def budget_s(self) -> float | None:
        """The time a command call may take [s]: the controller's `budget_s`, else one control period (`period_s`)."""
        own = getattr(self.inner, "budget_s", None)
        return float(own) if own is not None else self.period_s

    def design(self, reference: Reference, params: VehicleParams) -> Law:
        """The inner controller's law for `reference` on `params`, as a `ContainedLaw` (faults: module docstring)."""
        _entering("design")
        try:
            law = self.inner.design(reference, params)
        except SynthesisInfeasible:  # the protocol's "no law for this reference" (base.Controller.design)
            raise
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001 - user code (SystemExit, GeneratorExit included)
            raise ControllerFault.from_exception(self.name, "design", error) from None
        finally:
            _entering("command")
        if not isinstance(law, Law):
            raise ControllerFault(
                self.name,
                "design",
                f"design returned {_short(law)}, not a swerve.control.laws.Law",
                where=_where(type(self.inner).design),
            )
        contained = ContainedLaw(law, self.name, self.timed)
        self.laws.append(contained)
        return contained

    def timing(self) -> dict | None:
        """The summary's `controller_timing`: the command calls of every law
        designed so far, or None when none was made.

        Returns
        -------
        dict or None
            "calls", "median_us", "p99_us", "max_us" [us], "budget_us" (the
            budget [us], None when there is none) and "over_budget" (the calls
            that took longer). None when no law was called from Python: a
            static gain that ran compiled, or no avoidance at all.
        """
        durations = [d for law in self.laws if law.durations_s for d in law.durations_s]
        if not durations:
            return None
        values = np.asarray(durations) * 1e6
        budget = self.budget_s
        budget_us = None if budget is None or not math.isfinite(budget) else budget * 1e6
        return {
            "calls": int(values.size),
            "median_us": float(np.median(values)),
            "p99_us": float(np.percentile(values, 99)),
            "max_us": float(np.max(values)),
            "budget_us": budget_us,
            "over_budget": int(np.sum(values > budget_us)) if budget_us is not None else 0,
        }


def contain(controller: ControllerRef, period_s: float | None = None, timed: bool = True) -> ContainedController:
    """The resolved `controller` created and contained.

    Parameters
    ----------
    controller : ControllerRef
        What `resolve_controller` made of `controller.kind` or `--controller`;
        its class is created here, its name goes into the faults.
    period_s : float, optional
        The control period [s] (the budget by default).
    timed : bool
        Time the laws' command calls.

    Raises
    ------
    TypeError
        `controller` is not a `ControllerRef` (a name is resolved where it
        enters, `resolve_controller`, not here).
    ControllerFault
        Creating it raised (phase "design").
    """
    if not isinstance(controller, ControllerRef):
        raise TypeError(
            f"contain takes a ControllerRef (resolve_controller), got {type(controller).__name__} {controller!r}"
        )
    _entering("design")
    try:
        inner = controller.create()
    except KeyboardInterrupt:
        raise
    except BaseException as error:  # noqa: BLE001 - user code (SystemExit, GeneratorExit included)
        raise ControllerFault.from_exception(controller.name, "design", error) from None
    finally:
        _entering("command")
    return ContainedController(inner, controller.name, period_s, timed)
