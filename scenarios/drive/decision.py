"""The avoidance decision: when to trigger, which side, which maneuver (sized to the danger).

Trigger: only an actor in the ego's path (ahead of its front, overlapping its
width) counts; its time to collision extrapolates its braking (a braking
lead's), the ego at its speed. With `avoidance.stop_trigger` the ttc rule also
holds once stopping STOP_MARGIN_M short of such an actor would take
STOP_TRIGGER_FRICTION_USE mu g (`stopping_decel`): the threshold grows with the
stopping distance, at speed and on wet roads before `ttc_s`.

Side choice ("auto", for each stage below): the lane `lanes` over is free for a lane change when no
vehicle in it or in a lane crossed on the way (or moving into one, at its speed
across the road, within `prediction.LATERAL_HORIZON_S`), the actors included,
comes closer to the ego than `min_gap_m` bumper to bumper, each at its current
speed. When the ego follows traffic (`ego.follow`) and the library serves the
car (`Planner.hands_over`), every lane change hands over to the following law
once its steering has ended (`Planner.avoid`), and it is judged that way
(`following_motion`): the ego holds its speed through the steering (or brakes,
for a lane change that brakes), then follows the target lane's nearest car
ahead; the cars ahead are judged until it no longer closes on its leader, those
behind over the lane change's length (period plus settling). Otherwise, and in
the first stage, a coasting lane change is judged with the ego at its speed over the longest
maneuver (gentlest period plus settling: the smallest |x_o(t) - x_e(t)| over t
in [0, T] of two uniform motions), one that brakes over its own length. Free
lanes are ranked by that closest approach, largest first; left
wins a tie (the overtaking side).

Period ("auto", sized to the danger, docs/model-notes.md M25): on the best
free side, the gentlest lane change of the library (`Planner.choices`: sine
and emergency ones, the lowest peak first) whose lane change, placed at
the trigger, keeps the actors at least `clearance_m` away
(`prediction.predicted_clearance`) and whose peak lateral acceleration the
road's friction allows; if none clears there, the next free side. A fixed
`period_s` takes that period without the clearance check (the first
version's behaviour). When no lane change alone clears
(`avoidance.steer_and_brake`), the library's lane changes that brake during
the steering are tried the same way, on the sides free for a car that brakes
(M28): they arrive later and slower, which is what a slower car in the
target lane, or an obstacle too close for a coasting lane change, needs.
Last (when the lane changes hand over), the coasting lane changes are tried
again on the sides free only as the following law brakes behind a slower car
in the target lane: right after the steering, and as hard as the road allows
(with the following law braking to 0.8 mu g this tracked worse than a lane
change that brakes during its steering, docs/model-notes.md M30; M31 the
braking it has now); so it is the last resort before the choice below the
margin.
When none clears `clearance_m` (`below_the_margin`): the brake in lane is
predicted too (at `brake_mps2`, or, when that would not stop in time, as a
full brake: planned at all of mu g, predicted at 0.9 mu g, `braking_decel`). When it is predicted to stop at least
STOP_MARGIN_M behind the actors in its path without touching any actor, it
is taken (side "brake"). When it is predicted to hit, or to stop inside that
margin, the lane change tried with the largest positive predicted clearance
is taken instead, the gentler on a tie (within CLEARANCE_TIE_M: the lower
peak acceleration of its reference, `gentleness`, then the lighter braking
during the steering, then the order tried). No lane change
with a positive predicted clearance (or no free lane): brake in lane. The
summary's `decision_rule` names the rule that chose (`RULES`).

Re-check (`avoidance.recheck`): every traffic step of the lane change, what
is left of it is predicted again (against the cars ahead in the lane it ends
in, only up to its hand-over, when it has one: from there the following law
keeps the ego behind them) against the actors and the traffic near
the ego (those ahead of it: the ones behind brake for it), each with its
acceleration and, for a second, its speed across the road. When it would come
within RECHECK_MARGIN_M of one of them (a car entering the target lane), the
lane change is aborted: the ego brakes at
`brake_mps2` in the lane it started from or the one it was heading for,
whichever braking is predicted to keep clearer (the lane it is in on a tie;
`aborted_at_s` in the summary).

A lane change taken below `clearance_m` is aborted only when what is left of
it is predicted to come closer than the smaller of RECHECK_MARGIN_M and half
the clearance it was taken with: it was chosen knowing it would pass closer
than RECHECK_MARGIN_M, and braking was predicted to be worse.

An agent that decides itself (`swerve.scenarios.episode.gym_env`) takes the same
plans through `AvoidanceDecision.take` with the side it chose (and, when no
period clears, the shortest period there instead of braking) and
`AvoidanceDecision.brake`; the trigger rule and the re-check are then off.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import ClassVar

import numpy as np

from swerve.scenarios.drive.ego import EgoModel
from swerve.scenarios.drive.following import (
    COMFORT_DECEL_MPS2,
    STATIONARY_MPS,
    can_lead,
    following_accel,
    max_decel,
)
from swerve.scenarios.drive.planning import SIDES, Planner, target_lane
from swerve.scenarios.drive.prediction import (
    LATERAL_HORIZON_S,
    PlanBoxes,
    in_path,
    load_kernels,
    may_come_within,
    predicted_clearance,
    time_to_collision,
)
from swerve.scenarios.world.geometry import Body, front_x, lane_of
from swerve.scenarios.world.spec import ScenarioSpec
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import U, V, X, Y

STOP_MARGIN_M = 2.0  # [m] a brake in lane aims to stop this far behind the actor (the following law's s0)
# A full brake in lane asks for all of mu g and the anti-lock holds the tires near their peak: the car then
# decelerates at 0.95 mu g over the middle of a stop from 130 km/h on a dry road (measured, docs/guide/avoidance.md;
# the brake's build-up and the static brake balance keep it under 1). It is predicted at BRAKE_FRICTION_USE mu g,
# under what it does: a brake planned at 0.9 mu g itself ran at 0.88 mu g (its speed loop lags), and predicted at
# its planned deceleration it stopped 2 m too late at 130 km/h.
FULL_BRAKE_FRICTION_USE = 1.0
BRAKE_FRICTION_USE = 0.9  # a full brake in lane is predicted at this share of mu g
# `avoidance.stop_trigger`: the trigger fires at the latest when stopping STOP_MARGIN_M short would take this
# share of mu g, leaving the rest, up to BRAKE_FRICTION_USE, for a traffic step's wait and the brake's build-up
STOP_TRIGGER_FRICTION_USE = 0.8
RECHECK_REACH_M = 80.0  # traffic farther than this along the road cannot meet the rest of a lane change
RECHECK_MARGIN_M = 0.1  # [m] abort when the rest of the lane change is predicted to come closer than this
CLEARANCE_TIE_M = 0.01  # [m] predicted clearances this close are a tie, for the choice below the margin
FOLLOW_PREDICTION_S = 30.0  # [s] past its end a lane change is predicted while it closes, this long at most
# [m/s] the following law reaches its leader's speed only asymptotically: closing slower than this, the approach
# is over (what is left of it, decimetres for IDM, is far inside min_gap_m's metres)
SETTLED_CLOSING_MPS = 0.1

# The rules that choose the plan at the trigger (the summary's `decision_rule`), module docstring
CLEARED = "cleared the margin"
FIXED_PERIOD = "fixed period: no clearance check"
BEST_BRAKING_HITS = "best clearance below the margin: braking predicted to hit"
BEST_BRAKING_SHORT = "best clearance below the margin: braking stops inside its margin"
BRAKING_OUTSIDE = "braking: stops outside its margin"
BRAKING_NO_POSITIVE = "braking: no lane change with a positive predicted clearance"
AGENT_SHORTEST = "the agent's side: its shortest period, none cleared"
AGENT_BRAKE = "braking: the agent's command"
RULES = (
    CLEARED,
    FIXED_PERIOD,
    BEST_BRAKING_HITS,
    BEST_BRAKING_SHORT,
    BRAKING_OUTSIDE,
    BRAKING_NO_POSITIVE,
    AGENT_SHORTEST,
    AGENT_BRAKE,
)


@dataclasses.dataclass(frozen=True)
class BrakingPrediction:
    """The brake in lane as predicted at the trigger.

    Attributes
    ----------
    decel_mps2 : float
        Its deceleration (`AvoidanceDecision.braking_decel`) [m/s^2].
    clearance_m : float
        Its predicted clearance to every actor [m] (<= 0: it is predicted to hit one; inf: no actor).
    stop_gap_m : float
        Its predicted clearance to the actors in the ego's path [m], where it stops behind
        them (inf: none in its path).
    """

    decel_mps2: float
    clearance_m: float
    stop_gap_m: float

    @property
    def hits(self) -> bool:
        """Predicted to touch an actor."""
        return self.clearance_m <= 0.0

    @property
    def keeps_margin(self) -> bool:
        """Predicted to touch no actor and to stop at least STOP_MARGIN_M behind those in its path."""
        return not self.hits and self.stop_gap_m >= STOP_MARGIN_M

    def to_dict(self) -> dict:
        """JSON-ready (an infinite clearance is null)."""
        finite = lambda value: None if math.isinf(value) else value  # noqa: E731
        return {
            "brake_mps2": self.decel_mps2,
            "predicted_clearance_m": finite(self.clearance_m),
            "stop_gap_m": finite(self.stop_gap_m),
        }


def gentleness(candidate: dict) -> tuple[float, float]:
    """The order of gentleness of a lane change tried, smaller first: the lower peak acceleration |(a_x, a_y)| of
    its reference (`peak_accel_mps2`; without one, the longer steering period: the lower peak for the same
    offset, about 1 / T^2), then the lighter braking during the steering."""
    brake = float(candidate.get("brake_mps2", 0.0))
    if candidate.get("peak_accel_mps2") is not None:
        return (float(candidate["peak_accel_mps2"]), brake)
    return (-float(candidate["period_s"]), brake)


def below_the_margin(candidates: list[dict], braking: BrakingPrediction) -> tuple[int | None, str]:
    """When no lane change cleared `avoidance.clearance_m`: which one to take instead, if any, and the rule why.

    Parameters
    ----------
    candidates : list of dict
        The lane changes tried, in the order tried (the trigger event's `candidates`): each with
        `period_s`, `brake_mps2` and `predicted_clearance_m` [m] (a candidate without a predicted
        clearance, or with null, is not counted).
    braking : BrakingPrediction
        The brake in lane, predicted.

    Returns
    -------
    (int or None, str)
        The index in `candidates` of the lane change to take, None to brake in lane; and the
        rule that chose (one of `RULES`). Braking predicted to keep its margin (no contact, its stop
        STOP_MARGIN_M or more behind the actors in its path) is taken. Otherwise the lane change with
        the largest positive predicted clearance; of those within CLEARANCE_TIE_M of it, the gentlest
        (`gentleness`), then the first tried. None positive: braking, the fallback.
    """
    if braking.keeps_margin:
        return None, BRAKING_OUTSIDE
    positive = [
        (index, candidate["predicted_clearance_m"])
        for index, candidate in enumerate(candidates)
        if candidate.get("predicted_clearance_m") is not None and candidate["predicted_clearance_m"] > 0.0
    ]
    if not positive:
        return None, BRAKING_NO_POSITIVE
    best = max(clearance for _, clearance in positive)
    tied = [index for index, clearance in positive if clearance >= best - CLEARANCE_TIE_M]
    chosen = min(tied, key=lambda index: (gentleness(candidates[index]), index))
    return chosen, BEST_BRAKING_HITS if braking.hits else BEST_BRAKING_SHORT


def closest_approach(ego_x, ego_speed, other: Body, horizon_s: float, ego_decel_mps2=0.0, braking_s=0.0) -> float:
    """Smallest centre distance along x between the ego and `other` over [0, horizon_s].

    `other` keeps its speed; the ego keeps its speed, or first brakes at
    `ego_decel_mps2` for `braking_s` (to a stop at most). The gap is then a
    quadratic in t, then a line: on each piece its smallest |value| is at an
    end or at the quadratic's vertex, unless it changes sign there (0).
    """
    decel = max(float(ego_decel_mps2), 0.0)
    braking = min(max(float(braking_s), 0.0), horizon_s, ego_speed / decel if decel > 0.0 else 0.0)
    gap0, rate = other.x - ego_x, other.speed - ego_speed
    gap = lambda t: gap0 + rate * t + 0.5 * decel * t**2  # noqa: E731 (while braking)
    points = [gap(0.0), gap(braking)]
    if decel > 0.0 and 0.0 < -rate / decel < braking:
        points.append(gap(-rate / decel))
    points.append(gap(braking) + (rate + decel * braking) * (horizon_s - braking))  # then at the speed reached
    if min(points) <= 0.0 <= max(points):
        return 0.0
    return min(abs(p) for p in points)


def following_motion(
    spec: ScenarioSpec,
    ego_x,
    ego_speed,
    ego_length,
    leaders,
    decel_mps2,
    braking_s,
    maneuver_s,
    follow_decel_mps2,
    handover_s=None,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """(t, x, closing): the ego's centre along the road [m] at t = 0, dt, ... (dt one traffic step) through a lane
    change that hands over to the following law (`Planner.follow`), predicted; `closing` is True when
    it reaches its leader.

    The ego brakes at `decel_mps2` for `braking_s` (a lane change that brakes during its steering), holds its
    speed until `handover_s` (the steering's end, `Plan.follow_from_s`; `braking_s` when None), coasts (the
    lane change settling) until the following law (`following_accel`) brakes, and from then on, and from
    `maneuver_s` (the plan's end) in any case, moves as that law says behind the nearest of `leaders` (the
    target lane's bodies, each at its speed, chosen as `following.leader` chooses), braking at most
    `follow_decel_mps2` (what the tires give). Past `maneuver_s` it runs on while it still closes on the
    leader faster than SETTLED_CLOSING_MPS, FOLLOW_PREDICTION_S at most: an approach still closing then (a far
    leader barely slower, which the law nears only slowly) ends in one last point, the law's comfortable
    braking (COMFORT_DECEL_MPS2) to the leader's speed, which takes (v - v_o)^2 / (2 b) more of the gap.
    """
    handover_s = braking_s if handover_s is None else max(handover_s, braking_s)
    dt = 1.0 / spec.rates.traffic_hz
    desired, time_gap = spec.ego.speed_kmh / 3.6, spec.ego.time_gap_s
    t, x, v, handed, closing, reached, ahead = 0.0, float(ego_x), float(ego_speed), False, True, False, None
    times, xs = [t], [x]
    while closing and t < maneuver_s + FOLLOW_PREDICTION_S - 1e-9:
        ahead = None
        for body in leaders:
            gap = body.x + body.speed * t - body.length / 2 - (x + ego_length / 2)
            if can_lead(body, gap) and (ahead is None or gap < ahead[1]):
                ahead = (body, gap)
        if ahead is not None and ahead[1] <= 0.0:
            reached = True
            break
        if t >= maneuver_s - 1e-9 and (ahead is None or v <= ahead[0].speed + SETTLED_CLOSING_MPS):
            closing = False  # the nearest approach is behind
            break
        if t < braking_s - 1e-9:
            accel = -decel_mps2
        elif t < handover_s - 1e-9:
            accel = 0.0
        else:
            law = following_accel(v, desired, time_gap, ahead, follow_decel_mps2)
            handed = handed or law < 0.0 or t >= maneuver_s - 1e-9
            accel = law if handed else 0.0
        moved = max(v + accel * dt, 0.0)
        x += 0.5 * (v + moved) * dt
        v, t = moved, t + dt
        times.append(t)
        xs.append(x)
    if closing and not reached and ahead is not None:  # out of time, still closing on the leader
        rest_s = max(v - ahead[0].speed, 0.0) / COMFORT_DECEL_MPS2
        times.append(t + rest_s)
        xs.append(x + v * rest_s - 0.5 * COMFORT_DECEL_MPS2 * rest_s**2)
        closing = False
    return np.array(times), np.array(xs), closing


def approach_along(times, ego_xs, other: Body, until_s: float) -> float:
    """Smallest centre distance along x between the ego at (`times`, `ego_xs`) and `other` at its speed, over
    [0, until_s] (0 when they pass each other)."""
    kept = times <= until_s + 1e-9
    gaps = other.x + other.speed * times[kept] - ego_xs[kept]
    if gaps.min() <= 0.0 <= gaps.max():
        return 0.0
    return float(np.abs(gaps).min())


def free_sides(
    spec: ScenarioSpec,
    ego_x,
    ego_speed,
    ego_length,
    lane,
    others,
    maneuver_s,
    ego_decel_mps2=0.0,
    braking_s=0.0,
    follow_decel_mps2=None,
    handover_s=None,
) -> list[str]:
    """The sides whose target lane is free (module docstring), best first; spec.avoidance.side restricts them.

    `others` includes the actors; every lane the maneuver crosses must be free.
    `ego_decel_mps2`, `braking_s`: the ego brakes that hard that long first
    (`closest_approach`), for a lane change that brakes. `follow_decel_mps2`: the lane change hands over
    to the following law at `handover_s` (its steering's end; `braking_s` when None), which brakes at most
    that hard (`following_motion`): the bodies ahead are judged while the ego closes on the target lane's
    leader, the ones behind over `maneuver_s`.
    """
    wanted = spec.avoidance.side
    width, lanes = spec.road.lane_width_m, spec.road.lanes
    clearance = {}
    for side, sign in SIDES.items():
        if target_lane(spec, lane, side) is None or (wanted != "auto" and side != wanted):
            continue
        crossed = {lane + sign * k for k in range(1, spec.avoidance.lanes + 1)}
        motion = None
        if follow_decel_mps2 is not None:
            target = lane + sign * spec.avoidance.lanes
            # the ones ahead: a car behind, at its speed, would drive through the ego, which its driver brakes for
            leaders = [other for other in others if lane_of(other.y, width, lanes) == target and other.x > ego_x]
            *motion, closing = following_motion(
                spec,
                ego_x,
                ego_speed,
                ego_length,
                leaders,
                ego_decel_mps2,
                braking_s,
                maneuver_s,
                follow_decel_mps2,
                handover_s,
            )
            if closing:  # it reaches the leader
                continue
        worst = np.inf
        for other in others:
            # in a crossed lane now, or moving into one within the lateral horizon (a car cutting across)
            drifted = other.y + other.lateral_speed * LATERAL_HORIZON_S
            if {lane_of(other.y, width, lanes), lane_of(drifted, width, lanes)} & crossed:
                bodies = (ego_length + other.length) / 2
                if motion is None:
                    approach = closest_approach(ego_x, ego_speed, other, maneuver_s, ego_decel_mps2, braking_s)
                else:  # the ones behind brake for the ego themselves past the maneuver
                    approach = approach_along(*motion, other, np.inf if other.x > ego_x else maneuver_s)
                worst = min(worst, approach - bodies)
        if worst >= spec.avoidance.min_gap_m:
            clearance[side] = worst
    return sorted(clearance, key=lambda side: (clearance[side], side == "left"), reverse=True)


def choose_side(spec: ScenarioSpec, ego_x, ego_speed, ego_length, lane, others, maneuver_s) -> str:
    """The best of `free_sides`, or 'brake' when there is none."""
    sides = free_sides(spec, ego_x, ego_speed, ego_length, lane, others, maneuver_s)
    return sides[0] if sides else "brake"


def untriggered_outcome() -> dict:
    """The decision's outcome fields before any trigger (the summary reads them: `metrics`)."""
    return {
        "side": None,
        "period_s": None,
        "trigger_time_s": None,
        "ttc_at_trigger_s": None,
        "decision_time_ms": None,
        "candidates": [],
        "aborted_at_s": None,
        "lane_change_brake_mps2": None,
        "lane_change_shape": None,
        "decision_rule": None,
        "braking": None,
    }


class AvoidanceDecision:
    """The trigger rule and the choice of plan at the trigger, over the episode."""

    #: The cruising ego's following law sees the actors too (the UN R157 reference driver's does not:
    #: `swerve.scenarios.drive.reference_driver`).
    follows_actors: ClassVar[bool] = True

    def __init__(self, spec: ScenarioSpec, params: VehicleParams, planner: Planner):
        self.spec = spec
        self.params = params
        self.planner = planner
        self.rule_since: float | None = None  # when the rule first held; the maneuver starts reaction_s later
        self.triggered = False
        self.outcome = untriggered_outcome()
        self._recheck_margin_m = RECHECK_MARGIN_M  # smaller for a lane change taken below the margin
        self._boxes: PlanBoxes | None = None  # the re-check's boxes of the lane change's tails
        if planner is not None and planner.controller.avoids:
            load_kernels()  # the prediction's kernel, before the episode: the trigger's decision time holds none of it

    @property
    def hands_over(self) -> bool:
        """Whether the ego's lane changes are taken over by the following law once their steering has ended: it
        follows traffic (`ego.follow`) and its planner hands over (`Planner.hands_over`)."""
        return self.spec.ego.follow and self.planner.hands_over

    def _rule_holds(self, now, ego: EgoModel, hazards: list[Body]) -> bool:
        a = self.spec.avoidance
        if a.trigger == "time":
            return now >= a.at_s - 1e-9
        in_the_way = [body for body in hazards if in_path(ego.state, self.params, body)]
        if not in_the_way:
            return False
        if a.trigger == "immediate":
            return True
        if min(time_to_collision(ego.state, self.params, body) for body in in_the_way) <= a.ttc_s:
            return True
        limit = STOP_TRIGGER_FRICTION_USE * self.params.mu * self.params.g
        return a.stop_trigger and self.stopping_decel(ego, in_the_way) >= limit

    def update(self, now, ego: EgoModel, hazards: list[Body], traffic) -> dict | None:
        """Check the rule at `now`; at the trigger, give the ego its new plan and return the outcome.

        `hazards` are the actors' bodies, `traffic()` the engine's traffic bodies (asked for at the trigger only).
        """
        if not self.planner.controller.avoids:
            return None
        if self.triggered:
            return self._recheck(now, ego, hazards, traffic)
        if self.rule_since is None and self._rule_holds(now, ego, hazards):
            self.rule_since = now
        if self.rule_since is None or now < self.rule_since + self.spec.avoidance.reaction_s - 1e-9:
            return None
        return self.take(now, ego, hazards, traffic())

    def _recheck(self, now, ego: EgoModel, hazards, traffic) -> dict | None:
        """During the lane change: abort to braking when what is left of it no longer keeps clear (module docstring)."""
        if not self.spec.avoidance.recheck or ego.plan.kind != "avoid":
            return None
        row = ego.plan_row()
        # traffic behind the ego is left out: it is its own driver's to brake for the ego, and IDM or SUMO does
        others = hazards + [body for body in traffic(within_m=RECHECK_REACH_M) if body.x > ego.state[X]]
        reference = ego.plan.states[row]
        rest, dt, lead = ego.plan.states[row:], self.planner.dt_s, ego.state[V] - reference[V]
        # only the bodies that could come within the margin matter here: the others are left out unmeasured
        if self._boxes is None or self._boxes.states is not ego.plan.states:
            self._boxes = PlanBoxes(ego.plan.states, dt)  # once per lane change
        box = self._boxes.box(row, lead)
        margin = self._recheck_margin_m
        near = may_come_within(rest, dt, lead, self.params, others, margin, box)
        width, lanes = self.spec.road.lane_width_m, self.spec.road.lanes
        followed = self._followed(ego, near)
        gap = predicted_clearance(rest, dt, lead, self.params, [body for body in near if id(body) not in followed])
        if followed:  # the cars the following law follows once it has taken over (`_after_handover`)
            handover = ego.plan.row_at(ego.plan.follow_from_s)
            if handover > row:
                kept = [body for body in near if id(body) in followed]
                gap = min(gap, predicted_clearance(ego.plan.states[row : handover + 1], dt, lead, self.params, kept))
                gap = min(gap, self._after_handover(ego.plan.states[handover], (handover - row) * dt, lead, kept))
        if gap >= margin:
            return None
        here = lane_of(ego.state[Y], width, lanes)
        ends = {lane_of(ego.plan.states[0, Y], width, lanes), lane_of(ego.plan.states[-1, Y], width, lanes)}
        braking = {}  # lane -> (plan, predicted clearance): the lane it is in first, on a tie
        for lane in [here, *sorted(ends - {here})]:
            plan = self.planner.brake(now, reference[X], lane, float(reference[V]))
            braking[lane] = (plan, predicted_clearance(plan.states, self.planner.dt_s, 0.0, self.params, others))
        lane = max(braking, key=lambda k: braking[k][1])
        ego.set_plan(braking[lane][0])
        self.outcome["aborted_at_s"] = now
        return {
            "event": "abort",
            "predicted_clearance_m": float(gap),
            "lane": lane,
            "braking_clearance_m": {str(k): v[1] for k, v in braking.items()},
        }

    def _followed(self, ego: EgoModel, bodies: list[Body]) -> set[int]:
        """The ids of `bodies` the following law keeps the ego behind once it takes the lane change over (none when
        it does not, `hands_over`): those moving (a standing one is not a leader, `following.leader`) wholly ahead
        of the ego's front in the lane the lane change ends in."""
        if not self.hands_over or ego.plan.follow_from_s is None:
            return set()
        width, lanes = self.spec.road.lane_width_m, self.spec.road.lanes
        final_lane, front = lane_of(ego.plan.states[-1, Y], width, lanes), front_x(ego.state, self.params)
        return {
            id(body)
            for body in bodies
            if lane_of(body.y, width, lanes) == final_lane
            and body.x - body.length / 2 > front
            and body.speed >= STATIONARY_MPS
        }

    def _after_handover(self, state, wait_s, lead_mps, bodies: list[Body]) -> float:
        """The least bumper gap [m] the ego can keep behind `bodies` (cars ahead in its lane) once the following
        law takes over at the reference `state`, `wait_s` from now: from there it brakes at most `max_decel`, each
        body keeping its acceleration (to a stop); the friction bound g - (v - v_o)^2 / (2 d), or, behind a body
        that stops, the gap between the two stopping points."""
        decel, least = max_decel(self.params), math.inf
        speed = float(state[V]) + lead_mps
        front_of_ego = float(state[X]) + lead_mps * wait_s + self.params.length / 2
        for body in bodies:
            accel = min(body.accel, 0.0)
            moving_s = wait_s if accel == 0.0 else min(wait_s, body.speed / -accel)
            body_x = body.x + body.speed * moving_s + 0.5 * accel * moving_s**2
            body_speed = body.speed + accel * moving_s
            gap = float(body_x - body.length / 2 - front_of_ego)
            least = min(least, gap - max(speed - body_speed, 0.0) ** 2 / (2.0 * decel))
            if accel < 0.0:  # it stops: the ego must stop behind where it stops
                least = min(least, gap + body_speed**2 / (-2.0 * accel) - speed**2 / (2.0 * decel))
        return float(least)

    def _sides(self, ego, lane, others, brake_mps2=0.0, period_s=None, handed=True) -> list[str]:
        """The free sides (`free_sides`) for the lane change of `period_s` that brakes at `brake_mps2` during its
        steering (0: it coasts).

        When the ego follows traffic and its planner hands over (`hands_over`), every lane change hands over to
        the following law once its steering has ended (`Planner.avoid`): its target lane is judged over its own
        length (the period and the settling after it), the ego braking at `brake_mps2` for the period, then
        following: the following law keeps it behind a slower car, and `min_gap_m` is its room. Otherwise (or
        `handed` False) one that brakes is judged over its own length, braking for its period, and a coasting
        one (or `period_s` None) at its speed over the longest maneuver."""
        spec = self.spec
        if spec.avoidance.side != "auto":  # a forced side is taken as long as the road has the lane
            return [spec.avoidance.side] if target_lane(spec, lane, spec.avoidance.side) is not None else []
        follow_decel, handover = None, None
        handed = handed and self.hands_over
        if period_s is not None and (brake_mps2 or handed):
            horizon, braking_s = period_s + spec.avoidance.settle_s, period_s if brake_mps2 else 0.0
            if handed:  # it hands over to the following law at its steering's end (`Planner.avoid`)
                follow_decel = max_decel(self.params)
                handover = period_s
        else:
            horizon, braking_s = max(self.planner.periods()) + spec.avoidance.settle_s, 0.0
        return free_sides(
            spec,
            ego.state[X],
            ego.state[V],
            self.params.length,
            lane,
            others,
            horizon,
            brake_mps2,
            braking_s,
            follow_decel,
            handover,
        )

    def take(self, now, ego: EgoModel, hazards: list[Body], traffic: list[Body], sides=None, fallback="brake") -> dict:
        """Give the ego its avoidance plan from `now` (module docstring) and return the outcome.

        The trigger calls this; so does an agent that decides itself (`swerve.scenarios.episode.gym_env`).
        `hazards` are the actors' bodies, `traffic` the engine's. `sides`: the sides to try, in
        order; None chooses them as the trigger does (`free_sides` from traffic and actors, or
        spec.avoidance.side). A side the road has no lane on is skipped. On each side the
        library's periods are tried gentlest first; then, when none clears, the same with the
        lane changes that brake (`Planner.braking_levels`); the first that clears
        `avoidance.clearance_m` is taken (rule "cleared the margin"; a fixed period is taken
        unchecked). When none clears, `fallback` "brake" predicts the brake in lane
        (`BrakingPrediction`) and chooses by `below_the_margin`: braking when it is predicted to
        stop outside its margin; else the lane change tried with the largest positive predicted
        clearance, the gentler on a tie; braking when none is positive. `fallback` "shortest"
        (an agent's) takes the shortest period that exists on the first side that has one, and
        when no side has one leaves the ego's plan as it was: the outcome's side is None and its
        `refused` says why. The outcome's `decision_rule` names the rule that chose (`RULES`),
        its `braking` the brake in lane predicted (null when it was not).
        """
        started = time.perf_counter()
        spec, planner = self.spec, self.planner
        reference = ego.plan.state_at(now)
        lane = lane_of(reference[Y], spec.road.lane_width_m, spec.road.lanes)
        speed = float(reference[V])
        lead = ego.state[V] - speed
        ttc = self._ttc(ego, hazards)
        fixed = spec.avoidance.period_s != "auto"
        plan, side, period, brake, candidates, shortest = None, "brake", None, None, [], None
        chosen_shape = None
        placed_at = {}  # index in candidates -> (plan, side, period, level, shape), for the choice below the margin
        rule, braking = None, None
        # the stages (braking level, judged with the hand-over), module docstring: the coasting lane changes whose
        # target lane is free with the ego at its speed; those that brake; last, the coasting ones whose target
        # lane is free only as the following law brakes behind a slower car (hard, right after the steering)
        stages = [(0.0, False), *((level, True) for level in planner.braking_levels())]
        if self.hands_over and sides is None:
            stages.append((0.0, True))
        tried_before = set()  # (side, period, level, shape) placed in an earlier stage
        for level, handed in stages:  # the sides of a stage are found only when it is reached
            choices = planner.choices(speed, level)
            free_for = {}  # the sides free for each of the stage's lane changes, by period (`_sides`)
            if sides is not None:
                stage_sides = sides
            elif level == 0.0 and not handed:
                stage_sides = self._sides(ego, lane, traffic + hazards, handed=False)
            else:
                for _, period_s in choices:
                    if period_s not in free_for:  # a sine and an emergency lane change may share a period
                        free_for[period_s] = self._sides(ego, lane, traffic + hazards, level, period_s)
                stage_sides = list(dict.fromkeys(side for found in free_for.values() for side in found))
            for candidate_side in stage_sides:
                if target_lane(spec, lane, candidate_side) is None:  # only a forced side can lack its lane
                    candidates.append({"side": candidate_side, "brake_mps2": level, "result": "no lane on that side"})
                    continue
                for shape, candidate_period in choices:
                    tried = {"side": candidate_side, "period_s": candidate_period, "brake_mps2": level, "shape": shape}
                    if (candidate_side, candidate_period, level, shape) in tried_before:
                        continue  # the last stage's coasting lane change, placed already in the first
                    if free_for and candidate_side not in free_for.get(candidate_period, ()):
                        candidates.append({**tried, "result": "the target lane is not free for it"})
                        continue
                    made = planner.maneuver(speed, candidate_side, candidate_period, level, shape)
                    if made is None:
                        candidates.append({**tried, "result": "not in the library for this speed and road"})
                        continue
                    placed = planner.avoid(now, reference[X], lane, made)
                    tried_before.add((candidate_side, candidate_period, level, shape))
                    tried["peak_accel_mps2"] = made[0].peak_accel_mps2
                    # periods come gentlest first; the agent's fallback is a lane change that does not brake
                    if level == 0.0 and (shortest is None or shortest[1] == candidate_side):
                        shortest = (placed, candidate_side, candidate_period, shape)
                    if not fixed:
                        gap = predicted_clearance(placed.states, self.planner.dt_s, lead, self.params, hazards)
                        placed_at[len(candidates)] = (placed, candidate_side, candidate_period, level, shape)
                        candidates.append({**tried, "predicted_clearance_m": None if math.isinf(gap) else gap})
                        if gap < spec.avoidance.clearance_m:
                            continue
                    plan, side, period, brake, chosen_shape = placed, candidate_side, candidate_period, level, shape
                    rule = FIXED_PERIOD if fixed else CLEARED
                    break
                if plan is not None:
                    break
            if plan is not None or fixed:  # a fixed period is the first version's rule: no braking lane change
                break
        if plan is None and fallback == "shortest":
            if shortest is None:
                reasons = sorted({candidate["result"] for candidate in candidates}) or ["no side to try"]
                return {**self._outcome(now, None, None, ttc, candidates, started), "refused": "; ".join(reasons)}
            plan, side, period, chosen_shape = shortest
            brake, rule = 0.0, AGENT_SHORTEST
        if plan is None:
            decel = self.braking_decel(ego, hazards)
            braking_plan = planner.brake(now, reference[X], lane, speed, decel)
            braking = self._predict_braking(ego, braking_plan, lead, hazards, decel)
            chosen, rule = below_the_margin(candidates, braking)
            if chosen is None and decel > self.spec.avoidance.brake_mps2:  # a full brake: all the tires give
                plan = planner.brake(
                    now, reference[X], lane, speed, FULL_BRAKE_FRICTION_USE * self.params.mu * self.params.g
                )
            elif chosen is None:
                plan = braking_plan
            else:
                plan, side, period, brake, chosen_shape = placed_at[chosen]
                clearance = candidates[chosen]["predicted_clearance_m"]
                self._recheck_margin_m = min(RECHECK_MARGIN_M, 0.5 * clearance)
        ego.state[V] += spec.ego.dv0_mps
        ego.state[U] += spec.ego.du0_mps
        ego.set_plan(plan)
        self.triggered = True
        self.outcome = {
            **self._outcome(now, side, period, ttc, candidates, started, rule),
            "lane_change_brake_mps2": brake,
            "lane_change_shape": chosen_shape,
            "braking": None if braking is None else braking.to_dict(),
        }
        return self.outcome

    def _predict_braking(self, ego: EgoModel, plan, lead_mps, hazards: list[Body], decel) -> BrakingPrediction:
        """The brake in lane `plan` predicted as the lane changes are (`predicted_clearance`, the ego leading its
        reference by `lead_mps` t): against every actor, and against those in the ego's path."""
        dt = self.planner.dt_s
        in_the_way = [body for body in hazards if in_path(ego.state, self.params, body)]
        return BrakingPrediction(
            float(decel),
            predicted_clearance(plan.states, dt, lead_mps, self.params, hazards),
            predicted_clearance(plan.states, dt, lead_mps, self.params, in_the_way),
        )

    def braking_decel(self, ego: EgoModel, hazards: list[Body]) -> float:
        """The deceleration a brake in lane is predicted with [m/s^2]: `brake_mps2`, or a full brake's when that
        would not stop in time.

        For each actor in the ego's path, the deceleration that keeps
        STOP_MARGIN_M of its gap (`stopping_decel`). When the largest exceeds `brake_mps2`
        the car brakes as hard as the road allows (`take` plans FULL_BRAKE_FRICTION_USE mu g: the
        anti-lock keeps the wheels turning near the friction limit), as an
        emergency brake does, and not just hard enough: a brake in lane does not
        track its position (`Planner.brake`), so its stopping point drifts by a
        few metres, more than any margin sized to the metre would leave. It is
        predicted at BRAKE_FRICTION_USE mu g, under what that brake achieves.
        """
        gentle = self.spec.avoidance.brake_mps2
        needed = self.stopping_decel(ego, [body for body in hazards if in_path(ego.state, self.params, body)])
        return gentle if needed <= gentle else max(BRAKE_FRICTION_USE * self.params.mu * self.params.g, gentle)

    def stopping_decel(self, ego: EgoModel, in_the_way: list[Body]) -> float:
        """The deceleration [m/s^2] that stops the ego STOP_MARGIN_M behind every body of `in_the_way` (0 for none).

        To a standing or braking body's stopping point, v^2 / (2 (gap - margin + v_o^2 / (2 a_o))); behind a
        steady one, at its speed, (v - v_o)^2 / (2 (gap - margin)); the largest over the bodies.
        """
        v, needed = float(ego.state[V]), 0.0
        for body in in_the_way:
            room = body.x - body.length / 2 - front_x(ego.state, self.params) - STOP_MARGIN_M
            if body.accel < 0.0 or body.speed <= 0.0:  # it stops (or stands): stop behind where it stops
                ahead = body.speed**2 / (-2.0 * body.accel) if body.accel < 0.0 else 0.0
                needed = max(needed, v**2 / (2.0 * max(room + ahead, 1e-3)))
            elif v > body.speed:
                needed = max(needed, (v - body.speed) ** 2 / (2.0 * max(room, 1e-3)))
        return needed

    def brake(self, now, ego: EgoModel, hazards: list[Body]) -> dict:
        """Brake in the lane the car is in from `now` (an agent's command); returns the event (`hazards`: the actors).

        During a lane change this is its abort (`aborted_at_s`, as the re-check's); from a
        cruise it is taken as a trigger that brakes (side "brake").
        """
        started = time.perf_counter()
        ttc = self._ttc(ego, hazards)
        reference = ego.plan.state_at(now)
        lane = lane_of(ego.state[Y], self.spec.road.lane_width_m, self.spec.road.lanes)
        aborting = ego.plan.kind == "avoid"
        ego.set_plan(self.planner.brake(now, reference[X], lane, float(reference[V])))
        if aborting:
            self.outcome["aborted_at_s"] = now
            return {"event": "abort", "lane": lane}
        self.triggered = True
        self.outcome = self._outcome(now, "brake", None, ttc, [], started, AGENT_BRAKE)
        return dict(self.outcome)

    def _ttc(self, ego: EgoModel, hazards) -> float:
        """The smallest time to collision with an actor in the ego's path (inf for none)."""
        in_the_way = [body for body in hazards if in_path(ego.state, self.params, body)]
        return min((time_to_collision(ego.state, self.params, body) for body in in_the_way), default=math.inf)

    @staticmethod
    def _outcome(now, side, period, ttc, candidates, started, rule=None) -> dict:
        ttc = None if math.isinf(ttc) else ttc
        return {
            "side": side,
            "period_s": period,
            "trigger_time_s": now,
            "ttc_at_trigger_s": ttc,
            "decision_time_ms": (time.perf_counter() - started) * 1e3,
            "candidates": candidates,
            "aborted_at_s": None,
            "lane_change_brake_mps2": None,
            "lane_change_shape": None,
            "decision_rule": rule,
            "braking": None,
        }
