"""The ego's plans and the laws behind them: lane keeping, the library's lane changes, braking in lane.

Every law comes from the maneuver library (`swerve.control.library`):
lane changes at the grid's speeds, offsets and periods with their verified
LPV gains, and the lane-keeping gains. The planner takes what it needs from
there, and no LMI is solved during an episode. A car, road or design the
library does not serve (`ManeuverLibrary.serves`) has its laws designed
before the episode instead (`Planner.prepare`), as the library build would,
at the spec's speed; the summary's `library` field says which of the two
happened and why. When to avoid, to which side and with which period is
`swerve.scenarios.drive.decision`.
"""

from __future__ import annotations

import logging
import math
from functools import lru_cache

import numpy as np

from swerve.control.actuators import ActuatorLimits, axle_torques
from swerve.control.controllers import Controller
from swerve.control.controllers.lpv import LpvController
from swerve.control.design import CRUISE_REFERENCE_S
from swerve.control.laws import StaticGainLaw
from swerve.control.library import LibraryError, LibraryGrid, ManeuverLibrary
from swerve.control.reference import ManeuverSpec, cruise_inputs, reference_maneuver, straight_reference
from swerve.scenarios.drive.ego import EgoModel, Plan, Settling
from swerve.scenarios.drive.following import following_accel, leader, max_decel
from swerve.scenarios.world.geometry import lane_centre, lane_of
from swerve.scenarios.world.spec import EGO_START_X_M, ScenarioSpec
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import OMEGA_F, OMEGA_R, V, X, Y

CRUISE_HORIZON_S = 3.0  # a cruise plan is renewed before it runs out
FOLLOW_PLAN_STEPS = 4  # traffic steps a following plan covers (it is replanned every step)
SLOWEST_CRUISE_DESIGN_MPS = 5.0  # below this the cruise gain of 5 m/s is used (a stopped car)
SIDES = {"left": 1, "right": -1}
log = logging.getLogger("swerve.scenarios.drive.planning")


@lru_cache(maxsize=1)
def designs_as_the_library(controller, nominal: LpvController) -> bool:
    """Whether `controller` (contained or not) designs exactly as the library's gains were made: an
    `LpvController` whose class keeps LpvController's own `design`, with `nominal`'s options."""
    return (
        isinstance(controller, LpvController)
        and controller.__class__.design is LpvController.design
        and controller.options == nominal.options
    )


def default_library() -> ManeuverLibrary | None:
    """The library shipped with the package, or None (with one warning) when it cannot be read."""
    try:
        return ManeuverLibrary.load()
    except LibraryError as error:
        log.warning("no maneuver library: %s; laws are designed before each episode", error)
        return None


def target_lane(spec: ScenarioSpec, lane: int, side: str) -> int | None:
    """The lane `avoidance.lanes` over to `side`, None when the road has no such lane."""
    target = lane + SIDES[side] * spec.avoidance.lanes
    return target if 0 <= target < spec.road.lanes else None


class Planner:
    """Builds the ego's plans from laws made before the episode (module docstring).

    The scenario's controller tracks the avoidance maneuver; lane keeping and
    braking in lane use the nominal LPV cruise gain, whatever the controller.
    `library` is the maneuver library to take laws from (default: the shipped
    one; None: design every law before the episode).
    """

    def __init__(self, spec: ScenarioSpec, params: VehicleParams, controller: Controller, library="default"):
        self.spec = spec
        self.params = params
        self.dt_s = spec.integration_dt_s
        self.controller = controller
        self.nominal = LpvController()
        self.library = default_library() if library == "default" else library
        reason = "no library" if self.library is None else self.library.serves(params, self.nominal.options)
        self.use_library = reason is None
        self.library_use = {
            "identity": None if self.library is None else self.library.identity,
            "used": self.use_library,
            "reason": reason,
        }
        # the library's gains are the nominal controller's design: an LPV controller that designs as it does (its
        # own `design`, its options) takes them; a subclass with a design of its own gets its own laws
        self._library_gains = self.use_library and designs_as_the_library(controller, self.nominal)
        self._cruise_laws: dict[float, object] = {}
        self._cruise_trims: dict[float, tuple] = {}
        self._maneuvers: dict[tuple, tuple | None] = {}  # (speed key, period, side, brake) -> (reference, law) or None
        self._prepared = False

    # -- before the episode -------------------------------------------------------------------
    def prepare(self) -> None:
        """Make every law the episode can be expected to need (module docstring); the episode looks them up."""
        speed = self.spec.ego.speed_kmh / 3.6
        self._prepare_cruise(speed)
        if self.controller.avoids:
            self._prepare_cruise(0.0)  # holding the car after a stop
            for side in self._possible_sides():
                for brake in (0.0, *self.braking_levels()):
                    for shape, period in self.choices(speed, brake):
                        made = self.maneuver(speed, side, period, brake, shape)
                        if made is not None and not self.use_library:
                            # The cruise that follows starts at the reference speed of one of its last rows.
                            per_traffic_step = self.spec.rates.integration_hz // self.spec.rates.traffic_hz
                            for end_speed in made[0].states[-per_traffic_step - 2 :, V]:
                                self._prepare_cruise(float(end_speed))
        self._prepared = True

    @property
    def hands_over(self) -> bool:
        """Whether a lane change hands over to the following law once its steering has ended (`avoid`): only when
        the library's cruise gains serve every speed that law may brake through (each is verified over its speed
        interval); a car the library does not serve has cruise laws at the speeds prepared before the episode only,
        and its lane changes settle to their end."""
        return self.use_library

    def periods(self) -> tuple[float, ...]:
        """The steering periods a trigger may choose from, gentlest first."""
        fixed = self.spec.avoidance.period_s
        if fixed != "auto":
            return (float(fixed),)
        grid = self.library.grid if self.library is not None else LibraryGrid()
        return tuple(sorted(grid.periods_s, reverse=True))

    def choices(self, speed_mps: float, brake_mps2: float = 0.0) -> list[tuple[str, float]]:
        """The lane changes a trigger at `speed_mps` [m/s] may choose from, as (shape, period [s]), gentlest first.

        A fixed `avoidance.period_s`: that sine only. Without the library: its grid's sine periods, longest
        first. From the library: the sine lane changes of its periods and, coasting (`brake_mps2` 0), its
        emergency ones (docs/model-notes.md M29), those usable on this road at the entry nearest in speed,
        ordered by their reference's peak acceleration |(a_x, a_y)|, the gentlest first (for the sine ones,
        the longest period first); a tie goes to the sine, then to the longer period.
        """
        if self.spec.avoidance.period_s != "auto" or not self.use_library:
            return [("sine", period) for period in self.periods()]
        grid = self.library.grid
        tried = [("sine", period) for period in grid.periods_s]
        if brake_mps2 == 0.0:
            tried += [("emergency", period) for period in grid.emergency_periods_s]
        usable = []
        for shape, period in tried:
            entry = self.library.entry(speed_mps, self._offset_m(), period, self.params.mu, brake_mps2, shape)
            if entry is not None:
                usable.append((entry.peak_accel_mps2, shape != "sine", -period, shape, period))
        return [(shape, period) for *_, shape, period in sorted(usable)]

    def braking_levels(self) -> tuple[float, ...]:
        """The decelerations [m/s^2] of the lane changes that brake (`avoidance.steer_and_brake`), from the library.

        None (an empty tuple) without the library: designing them before every episode would
        double its preparation, and the library holds them verified.
        """
        if not (self.spec.avoidance.steer_and_brake and self.use_library):
            return ()
        return tuple(self.library.grid.braking_mps2)

    def _possible_sides(self) -> list[str]:
        wanted = self.spec.avoidance.side
        return [
            side
            for side in SIDES
            if target_lane(self.spec, self.spec.ego.lane, side) is not None and wanted in ("auto", side)
        ]

    def _library_cruise_law(self, speed_mps: float) -> StaticGainLaw:
        """The library's lane-keeping law for `speed_mps`, made once per grid speed."""
        found = self.library.cruise_gain(speed_mps)
        if found is None:
            raise RuntimeError(f"the maneuver library has no lane-keeping gain for {speed_mps:.2f} m/s")
        gain, row = found
        key = row["speed_mps"]
        if key not in self._cruise_laws:
            identity = {
                "controller": self.nominal.name,
                "library": self.library.identity,
                "cruise_speed_mps": key,
                "design_key": row["design_key"],
            }
            self._cruise_laws[key] = StaticGainLaw(gain, identity)
        return self._cruise_laws[key]

    def _prepare_cruise(self, speed_mps: float) -> None:
        if self.use_library:
            self._library_cruise_law(speed_mps)
            return
        key = round(speed_mps, 1)
        if key not in self._cruise_laws:
            design_speed = max(key, SLOWEST_CRUISE_DESIGN_MPS)
            reference = straight_reference(design_speed, self.params, duration_s=CRUISE_REFERENCE_S, dt_s=self.dt_s)
            self._cruise_laws[key] = self.nominal.design(reference, self.params)

    def new_ego(self) -> EgoModel:
        """The ego of the spec cruising in its lane at its speed from x = EGO_START_X_M."""
        plan = self.cruise(0.0, EGO_START_X_M, self.spec.ego.lane, self.spec.ego.speed_kmh / 3.6)
        per_tick = self.spec.rates.integration_hz // self.spec.rates.control_hz
        ego = EgoModel(plan.states[0], self.params, self.dt_s, per_tick, ActuatorLimits())
        ego.set_plan(plan)
        ego.renew = self.continuation
        return ego

    def designs(self) -> list[dict]:
        """What made each law prepared or used (`Law.identity`), with the use it was made for; JSON-ready."""
        cruise = [{"use": f"cruise at {key:g} m/s", **law.identity} for key, law in sorted(self._cruise_laws.items())]
        maneuvers = [
            {
                "use": f"avoid {side} at {speed:g} km/h in {period:g} s"
                + (f" braking {brake:g} m/s^2" if brake else "")
                + (f" ({shape})" if shape != "sine" else ""),
                **made[1].identity,
            }
            for (speed, period, side, brake, shape), made in sorted(self._maneuvers.items())
            if made is not None
        ]
        return cruise + maneuvers

    # -- laws: from the library, or designed before the episode -------------------------------
    def _offset_m(self) -> float:
        return self.spec.avoidance.lanes * self.spec.road.lane_width_m

    def maneuver(self, speed_mps, side, period_s, brake_mps2=0.0, shape="sine"):
        """(reference, law) of the lane change to `side` at `speed_mps` in `period_s`, None when there is none.

        `brake_mps2` > 0: the lane change that brakes at that level during the
        steering (the library's only, `braking_levels`); `shape` "emergency": the
        library's emergency lane change (`choices`). From the library: the
        entry nearest in speed (None when the library has no usable one for
        this road). Without it: designed at the speed rounded to 1 km/h,
        before the episode only; during it an unprepared one is None.
        """
        if self.use_library:
            entry = self.library.entry(speed_mps, self._offset_m(), period_s, self.params.mu, brake_mps2, shape)
            key = (None if entry is None else entry.speed_kmh, period_s, side, brake_mps2, shape)
            if entry is None or key in self._maneuvers:
                return None if entry is None else self._maneuvers[key]
            reference = self.library.reference(entry, side, self.dt_s)
            if self._library_gains:
                identity = {
                    "controller": self.controller.name,
                    "library": self.library.identity,
                    "entry": {
                        "speed_kmh": entry.speed_kmh,
                        "offset_m": entry.offset_m,
                        "period_s": entry.period_s,
                        "brake_mps2": entry.brake_mps2,
                        "shape": entry.shape,
                        "side": side,
                    },
                    "design_key": entry.design_key,
                }
                law = StaticGainLaw(self.library.gain(entry, side), identity)
            else:
                law = self.controller.design(reference, self.params)
            self._maneuvers[key] = (reference, law)
            return self._maneuvers[key]
        key = (float(round(speed_mps * 3.6)), period_s, side, brake_mps2, shape)
        if key not in self._maneuvers:
            if self._prepared or brake_mps2 or shape != "sine":
                return None
            reference = reference_maneuver(self.maneuver_spec(speed_mps, side, period_s), self.params)
            self._maneuvers[key] = (reference, self.controller.design(reference, self.params))
        return self._maneuvers[key]

    def maneuver_spec(self, speed_mps, side, period_s) -> ManeuverSpec:
        """The lane change the spec asks for at `speed_mps` (designed at the speed rounded to 1 km/h)."""
        a = self.spec.avoidance
        return ManeuverSpec(
            speed_kmh=round(speed_mps * 3.6),
            offset_m=self._offset_m(),
            side=side,
            start_s=0.0,
            period_s=period_s,
            duration_s=period_s + a.settle_s,
            dt_s=self.dt_s,
        )

    # -- during the episode: look-ups only ----------------------------------------------------
    def _cruise_law(self, speed_mps: float):
        if self.use_library:
            return self._library_cruise_law(speed_mps)
        try:
            return self._cruise_laws[round(speed_mps, 1)]
        except KeyError:
            raise RuntimeError(f"no cruise law was prepared for {speed_mps:.2f} m/s before the episode") from None

    def cruise(
        self, start_s, x_ref, lane, speed_mps, accel_mps2=0.0, horizon_s=CRUISE_HORIZON_S, settling=None
    ) -> Plan:
        """Keep `lane` from reference position x_ref at `start_s`, at `speed_mps` changing by `accel_mps2` (to a stop).

        At constant speed the reference is the steady cruise at that speed
        (`cruise_inputs`). A changing speed takes the steady cruise of the
        nearest 0.1 m/s (solved once each) and adds the torque m a r_e to its
        net torque; the sum is split over the axles by the actuator layer's
        one rule (`swerve.control.actuators.axle_torques`: drive on the front
        axle, brake by the brake balance), so the feed-forward never has the
        front axle driving against a braking rear one. The plan covers `horizon_s`.
        A `settling` (`swerve.scenarios.drive.ego.Settling`: what is left of a handed-over lane change's) is
        added to its rows while it lasts, and carried by the plan.
        """
        trim_speed = speed_mps if accel_mps2 == 0.0 else round(speed_mps, 1)
        if trim_speed not in self._cruise_trims:  # renewals reuse the speed: solve its trim once
            self._cruise_trims[trim_speed] = cruise_inputs(max(trim_speed, 0.1), self.params)
        state, inputs = self._cruise_trims[trim_speed]
        rows = int(round(horizon_s / self.dt_s)) + 1
        t = self.dt_s * np.arange(rows)
        states = np.repeat(state[None], rows, axis=0)
        states[:, Y] = lane_centre(lane, self.spec.road.lane_width_m)
        held = np.repeat(inputs[None], rows, axis=0)
        if accel_mps2 == 0.0:
            states[:, X] = x_ref + speed_mps * t
        else:
            moving = np.minimum(t, speed_mps / -accel_mps2) if accel_mps2 < 0 else t
            speed = speed_mps + accel_mps2 * moving
            scale = speed / max(trim_speed, 0.1)
            states[:, V] = speed
            states[:, OMEGA_F] *= scale
            states[:, OMEGA_R] *= scale
            states[:, X] = x_ref + speed_mps * moving + 0.5 * accel_mps2 * moving**2
            extra = self.params.mass * accel_mps2 * self.params.wheel_radius * (speed > 0)
            held[:, 1], held[:, 2] = axle_torques(held[:, 1] + held[:, 2] + extra, self.params)
        law = self._cruise_law(speed_mps)
        if settling is not None and settling.ended_by(start_s):
            settling = None
        if settling is not None:
            settling.overlay(start_s, states, held)
        return Plan("cruise", start_s, self.dt_s, states, held, law, settling=settling)

    def follow(self, now_s, ego: EgoModel, bodies) -> None:
        """Give the cruising ego the plan of the following law for the coming
        step (`swerve.scenarios.drive.following`).

        A lane change past its `Plan.follow_from_s` (its steering over) is taken over when the law brakes;
        otherwise it settles on to its end, as every other lane change does. Taken over, its reference's
        lateral settling carries on in the following plans (`Settling`): only the speed is the law's.
        """
        ref = ego.plan.state_at(now_s)
        lane = lane_of(ref[Y], self.spec.road.lane_width_m, self.spec.road.lanes)
        ahead = leader(ego.state, self.params, self.spec.road.lane_width_m, bodies)
        speed = float(ref[V])
        accel = following_accel(
            speed, self.spec.ego.speed_kmh / 3.6, self.spec.ego.time_gap_s, ahead, max_decel(self.params)
        )
        if ego.plan.kind != "cruise" and accel >= 0.0:
            return  # a lane change handed over only to brake
        if (accel == 0.0 and ego.plan.states[-1, V] == speed) or (speed <= 0.0 and accel <= 0.0):
            return  # steady already (a free road at the desired speed), or standing: the plan holds
        # replanned every traffic step: a few steps of reference are enough
        horizon = FOLLOW_PLAN_STEPS / self.spec.rates.traffic_hz
        settling = ego.plan.settling if ego.plan.kind == "cruise" else Settling.of(ego.plan, now_s)
        ego.set_plan(self.cruise(now_s, ref[X], lane, speed, accel, horizon, settling))

    def avoid(self, start_s, x_ref, lane, maneuver) -> Plan:
        """The lane change `maneuver` (reference, law) placed at (x_ref, centre of `lane`) at `start_s`.

        A lane change (a `ManeuverSpec`'s: coasting, braking or emergency) hands over to the following law
        once its steering has ended (`Plan.follow_from_s`, `follow`): it was chosen for a target lane where
        the ego may go on braking behind a slower car (`swerve.scenarios.drive.decision.free_sides`), and
        settling at its speed behind one would close on it. A track's double lane change runs to its end, and so
        does every lane change of a car the library does not serve (`hands_over`).
        """
        reference, law = maneuver
        states = reference.states.copy()
        states[:, X] += x_ref
        states[:, Y] += lane_centre(lane, self.spec.road.lane_width_m)
        steering = reference.spec
        follow_from = None
        if isinstance(steering, ManeuverSpec) and self.hands_over:
            follow_from = start_s + steering.start_s + steering.period_s - float(reference.t[0])
        return Plan("avoid", start_s, self.dt_s, states, reference.inputs.copy(), law, follow_from)

    def continuation(self, plan: Plan, time_s: float) -> Plan:
        """What follows `plan` from `time_s`: keep braking (or stand) after a brake, else cruise on.

        The new plan starts where the old reference is at `time_s`, so the
        tracking errors carry over unchanged; after an open-loop maneuver the
        nominal feedback resumes.
        """
        ref = plan.state_at(time_s)
        lane = lane_of(ref[Y], self.spec.road.lane_width_m, self.spec.road.lanes)
        if plan.kind == "brake":
            return self.brake(time_s, ref[X], lane, ref[V])
        return self.cruise(time_s, ref[X], lane, ref[V], settling=plan.settling)

    def brake(self, start_s, x_ref, lane, speed_mps, decel_mps2=None, delay_s=0.0, jerk_mps3=None) -> Plan:
        """Brake in lane at `decel_mps2` (default avoidance.brake_mps2) to a stop, holding the lane.

        Position along the lane is not tracked while braking (its gain column is
        zeroed): the car should stop as soon as it can, not at a planned point.
        A profile (`delay_s` > 0 or a `jerk_mps3`, the UN R157 reference
        driver's): the car first holds its speed for `delay_s` [s] (the
        cruise's trim inputs), then the deceleration rises at `jerk_mps3`
        [m/s^3] to `decel_mps2` (`braking_profile`), its feed-forward the trim
        plus (m r_e + 2 I_w / r_e) a(t) of brake torque (the car's and its
        wheels' inertia) while the car moves.
        """
        decel = self.spec.avoidance.brake_mps2 if decel_mps2 is None else decel_mps2
        if delay_s or jerk_mps3 is not None:
            stops_s = delay_s + braking_profile(np.inf, speed_mps, decel, 0.0, jerk_mps3)[3]
            rows = int(round((stops_s + CRUISE_HORIZON_S) / self.dt_s)) + 1
            speed, distance, decel_t, _ = braking_profile(
                self.dt_s * np.arange(rows), speed_mps, decel, delay_s, jerk_mps3
            )
            if speed_mps not in self._cruise_trims:
                self._cruise_trims[speed_mps] = cruise_inputs(max(speed_mps, 0.1), self.params)
            trim = self._cruise_trims[speed_mps][1]
            radius = self.params.wheel_radius
            per_decel = self.params.mass * radius + 2.0 * self.params.wheel_inertia / radius  # the wheels' too
            total = np.where(speed > 0, trim[1] + trim[2] - per_decel * decel_t, 0.0)
        else:
            rows = int(round((speed_mps / decel + CRUISE_HORIZON_S) / self.dt_s)) + 1
            t = self.dt_s * np.arange(rows)
            speed = np.maximum(speed_mps - decel * t, 0.0)
            distance = np.where(speed > 0, speed_mps * t - 0.5 * decel * t**2, speed_mps**2 / (2 * decel))
            # Brake torque for the deceleration, split by the actuator layer's brake balance (front lr / L).
            total = np.where(speed > 0, -self.params.mass * decel * self.params.wheel_radius, 0.0)
        states = np.zeros((rows, 8))
        states[:, V] = speed
        states[:, OMEGA_F] = states[:, OMEGA_R] = speed / self.params.wheel_radius
        states[:, X] = x_ref + distance
        states[:, Y] = lane_centre(lane, self.spec.road.lane_width_m)
        inputs = np.zeros((rows, 3))
        inputs[:, 1], inputs[:, 2] = axle_torques(total, self.params)
        cruise_law = self._cruise_law(speed_mps)
        gain = cruise_law.static_gain.copy()
        gain[:, X] = 0.0
        identity = {**cruise_law.identity, "modified": "position-along-lane column zeroed"}
        return Plan("brake", start_s, self.dt_s, states, inputs, StaticGainLaw(gain, identity))


def braking_profile(t, speed_mps, decel_mps2, delay_s=0.0, jerk_mps3=None):
    """A brake from `speed_mps` [m/s] at times `t` [s]: none for `delay_s`, then rising at `jerk_mps3` [m/s^3] to
    `decel_mps2` [m/s^2] (at once: `jerk_mps3` None), held to a stop.

    With tau = t - delay_s and the ramp's length T = decel / jerk, the speed lost is jerk tau^2 / 2 on the
    ramp and jerk T^2 / 2 + decel (tau - T) after it; the distance lost against the constant speed its
    integral, jerk tau^3 / 6, then jerk T^3 / 6 + jerk T^2 (tau - T) / 2 + decel (tau - T)^2 / 2.

    Returns
    -------
    (speed, distance, deceleration, stop time)
        The speed [m/s], the distance driven from t = 0 [m] and the deceleration [m/s^2] at `t`
        (arrays like `t`; 0 once stopped), and when the car stops [s].
    """
    t = np.asarray(t, dtype=float)
    ramp_s = 0.0 if jerk_mps3 is None else decel_mps2 / jerk_mps3
    ramp_speed = 0.5 * decel_mps2 * ramp_s  # lost over the whole ramp
    if speed_mps <= ramp_speed:  # stops on the ramp
        stop_tau = math.sqrt(2.0 * speed_mps / jerk_mps3)
    else:
        stop_tau = ramp_s + (speed_mps - ramp_speed) / decel_mps2
    tau = np.clip(t - delay_s, 0.0, stop_tau)
    on_ramp = np.minimum(tau, ramp_s)
    after = tau - on_ramp
    lost_speed = (0.0 if ramp_s == 0.0 else 0.5 * jerk_mps3 * on_ramp**2) + decel_mps2 * after
    lost_distance = decel_mps2 * ramp_s * (ramp_s / 6.0 + 0.5 * after) + 0.5 * decel_mps2 * after**2
    if ramp_s > 0.0:
        lost_distance = np.where(tau < ramp_s, jerk_mps3 * on_ramp**3 / 6.0, lost_distance)
    moving = t < delay_s + stop_tau
    speed = np.where(moving, np.maximum(speed_mps - lost_speed, 0.0), 0.0)
    distance = speed_mps * (np.minimum(t, delay_s + stop_tau)) - lost_distance
    rising = 0.0 if ramp_s == 0.0 else np.minimum(np.maximum(t - delay_s, 0.0) * jerk_mps3, decel_mps2)
    decel = np.where(moving & (t >= delay_s), decel_mps2 if ramp_s == 0.0 else rising, 0.0)
    return speed, distance, decel, delay_s + stop_tau


def cruising_ego(spec: ScenarioSpec, params: VehicleParams, controller: Controller | None = None, library="default"):
    """A prepared planner for `spec` (every law made) and a fresh ego cruising in its lane."""
    planner = Planner(spec, params, controller or LpvController(), library)
    planner.prepare()
    return planner.new_ego(), planner
