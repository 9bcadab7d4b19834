"""The nonlinear ego, engine-neutral: state, the plan it tracks, and its fine-step integration.

Frame: x along the road, y to the left, psi counter-clockwise (the vehicle
model's frame); the road's right edge is y = 0 and lane i's centre is at
(i + 1/2) lane_width. Each backend maps this frame to its engine's.

A `Plan` is a reference sampled at the integration step, with the law that
tracks it: the nominal lane keeping (a straight constant-speed reference and
the LPV cruise gain), the avoidance lane change (the maneuver's reference
placed at the trigger pose, with the law the scenario's controller designed
for it), or a brake in lane. All run through `swerve.control.tracking.run_law`
and the one actuator layer, so the hand-over between them only swaps plans.
When a law's command fails (`ControllerFault`), the ticks before the failing
one are kept in the log and the ego stands at the state they reached.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from swerve.control.actuators import ActuatorLimits, init_actuator
from swerve.control.controllers.contained import ControllerFault
from swerve.control.laws import Law
from swerve.control.tracking import Status, run_law
from swerve.vehicle import N_INPUTS, N_STATES, VehicleParams
from swerve.vehicle.state import PSI, STEER, R, U, X, Y


@dataclasses.dataclass
class Plan:
    """A reference for the ego from `start_s` on, one row per integration step.

    Attributes
    ----------
    kind : "cruise", "avoid" or "brake"
    start_s : float, time of row 0 [s]
    dt_s : float, time between rows (the ego's integration step) [s]
    states : (M + 1, 8) reference states in the road frame
    inputs : (M + 1, 3) reference inputs
    law : the law that tracks it
    follow_from_s : time [s] from which the following law takes the plan over when it brakes (a lane
        change, once its steering has ended: `swerve.scenarios.drive.planning.Planner.follow`), or None
        (never: the plan runs to its end)
    settling : the rest of a handed-over lane change's lateral settling that this plan carries on
        (`Settling`), or None
    """

    kind: str
    start_s: float
    dt_s: float
    states: np.ndarray
    inputs: np.ndarray
    law: Law
    follow_from_s: float | None = None
    settling: Settling | None = None

    def row_at(self, time_s: float) -> int:
        """The row of episode time `time_s` [s], held to the plan's first and last."""
        return min(max(int(round((time_s - self.start_s) / self.dt_s)), 0), self.states.shape[0] - 1)

    def state_at(self, time_s: float) -> np.ndarray:
        return self.states[self.row_at(time_s)]


@dataclasses.dataclass(frozen=True)
class Settling:
    """What is left of a lane change's lateral settling when the following law takes it over, in episode time.

    At the end of its steering a lane change's reference is still turning back to straight: the car is still
    moving sideways, yawing, a few centimetres short of the lane centre (its reference settles over
    `avoidance.settle_s`; docs/model-notes.md M31). A lane-keeping plan that starts there straight would
    make that motion a tracking error; carrying it over keeps the reference continuous.

    Attributes
    ----------
    start_s : float, episode time of row 0 [s]
    dt_s : float, time between rows [s]
    states : (K, 8) the reference's states less its settled last row: nonzero in the lateral channels
        (u, r, y, psi) only
    inputs : (K, 3) its inputs less its last row's: the steering's only
    """

    start_s: float
    dt_s: float
    states: np.ndarray
    inputs: np.ndarray

    LATERAL_STATES = (U, R, Y, PSI)

    @classmethod
    def of(cls, plan: Plan, from_s: float) -> Settling:
        """The settling of lane change `plan` from episode time `from_s` to its end (its last row settled)."""
        row = plan.row_at(from_s)
        states = np.zeros_like(plan.states[row:])
        lateral = list(cls.LATERAL_STATES)
        states[:, lateral] = plan.states[row:, lateral] - plan.states[-1, lateral]
        inputs = np.zeros_like(plan.inputs[row:])
        inputs[:, STEER] = plan.inputs[row:, STEER] - plan.inputs[-1, STEER]
        return cls(plan.start_s + row * plan.dt_s, plan.dt_s, states, inputs)

    def overlay(self, start_s: float, states: np.ndarray, inputs: np.ndarray) -> None:
        """Add the settling to a plan's rows (`states`, `inputs`, row 0 at episode time `start_s`), in place."""
        first = int(round((start_s - self.start_s) / self.dt_s))
        begin, end = max(first, 0), min(first + states.shape[0], self.states.shape[0])
        if begin < end:
            states[begin - first : end - first] += self.states[begin:end]
            inputs[begin - first : end - first] += self.inputs[begin:end]

    def ended_by(self, time_s: float) -> bool:
        """Whether nothing of it is left at episode time `time_s` [s]."""
        return time_s >= self.start_s + (self.states.shape[0] - 1) * self.dt_s - 1e-9


class EgoModel:
    """Integrates the ego along its current plan; records every control tick."""

    def __init__(self, state, params: VehicleParams, dt_s: float, per_tick: int, limits: ActuatorLimits):
        self.state = np.asarray(state, dtype=np.float64).copy()
        self.params = params
        self.dt_s = dt_s
        self.per_tick = per_tick
        self.limits = limits.as_array()
        self.time_s = 0.0
        self.step_index = 0
        self.plan: Plan | None = None
        self.actuator = np.zeros(4)
        self.status = Status.RAN
        self.limit_hit = False
        self.renew = None  # renew(plan, time_s) -> the plan that continues `plan` from time_s
        self._log: list[tuple] = []  # one entry per control tick, unpacked from _pending on demand
        self._pending: list[tuple] = []  # one per `advance`: (start time, ticks, states, commands, reference, kind)
        self._log_length = 0
        self.plans: list[dict] = []  # each plan followed: its start time, kind and law identity (JSON-ready)

    def set_plan(self, plan: Plan) -> None:
        """Follow `plan` from now on; the actuators keep their current position."""
        if abs(plan.dt_s - self.dt_s) > 1e-12:
            raise ValueError(f"plan step {plan.dt_s} s differs from the ego's {self.dt_s} s")
        if self.plan is None:
            self.actuator = init_actuator(plan.inputs[0])
        self.plan = plan
        entry = {"kind": plan.kind, **plan.law.identity}
        if not self.plans or {k: v for k, v in self.plans[-1].items() if k != "t_s"} != entry:  # not a renewal
            self.plans.append({"t_s": round(self.time_s, 9), **entry})

    def plan_row(self) -> int:
        return int(round((self.time_s - self.plan.start_s) / self.dt_s))

    def advance(self, steps: int) -> None:
        """Integrate `steps` fine steps (a whole number of control ticks) along the plan."""
        if self.status != Status.RAN:
            return
        row = self.plan_row()
        if row + steps >= self.plan.states.shape[0]:
            if self.renew is None:
                raise RuntimeError(f"the {self.plan.kind} plan ends before t = {self.time_s + steps * self.dt_s:.3f} s")
            self.set_plan(self.renew(self.plan, self.time_s))
            row = self.plan_row()
        ref_x = self.plan.states[row : row + steps + 1]
        ref_u = self.plan.inputs[row : row + steps + 1]
        states = np.empty((steps + 1, N_STATES))
        commands = np.empty((steps, N_INPUTS))
        law_start_s = self.time_s - self.plan.start_s  # a law is timed along its reference (`Law.command`)
        try:
            status, stop, hit, _ = run_law(
                self.state,
                ref_x,
                ref_u,
                self.plan.law,
                law_start_s,
                self.limits,
                self.per_tick,
                self.dt_s,
                self.params.kernel_array,
                states,
                commands,
                self.actuator,
            )
        except ControllerFault as fault:  # the ticks before the failing one ran: keep them, then let the episode end
            if fault.time_s is not None:
                ran = min(max(int(round((fault.time_s - law_start_s) / self.dt_s)), 0), steps)
                self._keep(states, commands, ref_x, range(0, ran, self.per_tick), ran)
            raise
        self.limit_hit |= bool(hit)
        status = Status(int(status))
        done = steps if status == Status.RAN else stop
        if status == Status.DIVERGED:  # keep the last finite state
            self._append_log(states, commands, ref_x, range(0, done, self.per_tick))
            self.status = status
            finite = np.all(np.isfinite(states), axis=1)
            self.state = states[np.flatnonzero(finite)[-1]].copy()
            return
        self._keep(states, commands, ref_x, range(0, done, self.per_tick), done)
        self.status = status

    def _append_log(self, states, commands, reference, ticks) -> None:
        # The log keeps this call's arrays; its per-tick entries are written out only when read (`_unpack`):
        # appending them here, eight tuples of three views a traffic step, cost 4 us (0.2 us now).
        self._pending.append((self.time_s, ticks, states, commands, reference, self.plan.kind))
        self._log_length += len(ticks)

    def _keep(self, states, commands, reference, ticks, done: int) -> None:
        """Log `ticks` of this call's arrays and move the ego to its state after `done` fine steps."""
        self._append_log(states, commands, reference, ticks)
        self.state = states[done].copy()
        self.time_s += done * self.dt_s
        self.step_index += done

    def _unpack(self) -> list[tuple]:
        """The log with every entry written out: (time, state, command, reference, kind) per control tick."""
        for start_s, ticks, states, commands, reference, kind in self._pending:
            self._log.extend((start_s + k * self.dt_s, states[k], commands[k], reference[k], kind) for k in ticks)
        self._pending.clear()
        return self._log

    def log_since(self, first: int) -> list[tuple]:
        """The log entries from number `first` on: (time [s], state (8,), command (3,), reference (8,), plan kind).

        One per control tick; a renderer reads only what is new since its last frame.
        """
        return self._unpack()[first:]

    @property
    def log_length(self) -> int:
        """How many control ticks the log holds."""
        return self._log_length

    def driven_path(self) -> np.ndarray:
        """(J, 2) positions (x, y) of the centre of gravity so far, one per control tick."""
        return np.array([entry[1][[X, Y]] for entry in self._unpack()] + [self.state[[X, Y]]])

    def record(self) -> dict[str, np.ndarray]:
        """The time series so far: t, states, commands, reference states, plan kind per row."""
        if not self._unpack():
            return {"t": np.zeros(0)}
        t, states, commands, refs, kinds = zip(*self._log)
        return {
            "t": np.array(t),
            "states": np.array(states),
            "commands": np.array(commands),
            "reference": np.array(refs),
            "plan": np.array(kinds),
        }
