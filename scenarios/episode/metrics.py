"""What an episode measures: collisions and clearances during the run, the summary and its verdict at the end.

To add a summary metric: compute it in `episode_summary` from the record (or,
for something only seen during the run, accumulate it in `EpisodeMonitor`) and
document it in the README's list of summary fields. To add an acceptance
criterion: a key in `spec.AcceptanceSpec`, its check in `_criteria` (in the
order of `CRITERIA`), its line in docs/acceptance.md, and the key in the
`[acceptance]` table of every library scenario it applies to.
"""

from __future__ import annotations

import math

import numpy as np

from swerve.control.tracking import Status
from swerve.vehicle import VehicleParams, derivatives
from swerve.vehicle.state import PSI, R, STEER, U, V, X, Y

from swerve.scenarios.drive.ego import EgoModel
from swerve.scenarios.world.geometry import Body, ego_body, ego_reach, lane_of
from swerve.scenarios.world.overlap import body_distance, first_overlap, load_kernels
from swerve.scenarios.world.spec import ScenarioSpec

STATUS_LABELS = {Status.RAN: "ok", Status.DIVERGED: "diverged", Status.LOST: "lost control"}
TRAFFIC_REACH_M = 30.0  # traffic farther than this along x is neither near-missed nor hit this step
#: The sideslip is measured at this speed or faster [m/s]: it has no meaning at standstill (docs/acceptance.md).
SIDESLIP_MIN_SPEED_MPS = 15.0 / 3.6
#: max_sideslip_deg = "auto": |beta| <= atan(SIDESLIP_RULE_S2_PER_M mu g), the ESC literature's bound (Rajamani,
#: Vehicle Dynamics and Control, section 8.2; docs/acceptance.md) [s^2/m].
SIDESLIP_RULE_S2_PER_M = 0.02
#: The outcome errors, checked before the criteria: what ended or spoiled the episode, whatever the acceptance says.
OUTCOME_ERRORS = ("interrupted", "backend_error", "controller_error")
#: Every criterion in the order it is checked: `spec.AcceptanceSpec`'s keys, and track_plan, which has none.
CRITERIA = ("no_collision", "in_control", "on_road", "min_clearance_m", "max_lateral_accel_mu_g", "max_sideslip_deg",
            "max_decel_mps2", "track_plan", "max_cone_hits", "gates_passed", "end_reached")  # fmt: skip


class EpisodeMonitor:
    """Collision and closest approaches, checked after every traffic step on our polygons.

    Each step costs a few bounding-circle tests and, for the bodies that pass
    them, a compiled rectangle test (`overlap.body_distance`): a body whose
    bounding circle is farther than the closest approach so far cannot beat it,
    and its exact distance is not computed.
    """

    def __init__(self, params: VehicleParams):
        self.params = params
        self.reach = ego_reach(params)
        self.min_clearance_actors = math.inf
        self.min_clearance_traffic = math.inf
        load_kernels()  # before the episode: the first step would otherwise load them from numba's cache

    def observe(self, ego: EgoModel, traffic: list[Body], actors: list[Body]) -> str | None:
        """Update the clearances; return what the ego touches now ("vehicle", "obstacle") or None."""
        state = ego.state
        me = ego_body(state, self.params)
        hit = None
        if first_overlap(me, traffic) is not None:
            hit = "vehicle"
        elif first_overlap(me, actors) is not None:
            hit = "obstacle"
        ego_x, ego_y = float(state[X]), float(state[Y])
        for body in actors:
            # only near enough to beat the closest approach so far is the exact distance needed
            if abs(body.x - ego_x) - (body.length + self.params.length) < self.min_clearance_actors:
                self.min_clearance_actors = min(self.min_clearance_actors, body_distance(me, body))
        for body in traffic:
            lower = math.hypot(body.x - ego_x, body.y - ego_y) - self.reach - body.radius
            if lower >= self.min_clearance_traffic:
                continue
            self.min_clearance_traffic = min(self.min_clearance_traffic, body_distance(me, body))
        return hit


def _finite_or_none(value: float) -> float | None:
    return None if math.isinf(value) else float(value)


def _peak(values: np.ndarray) -> float | None:
    """The largest of `values`, None when there are none or it is not finite."""
    peak = float(np.max(values)) if values.size else math.nan
    return peak if math.isfinite(peak) else None


def episode_summary(spec, engine_name, seed, record, params, decision, collided_with, monitor, ego) -> dict:
    """The summary.json fields of an episode (README, "Traffic scenarios", outputs), before its verdict.

    For the episode of `spec` on the engine `engine_name` with traffic seed
    `seed`: `record` is the ego's time series (`EgoModel.record`), `decision`
    the avoidance decision, `collided_with` what the ego hit (None,
    "obstacle", "vehicle"), `monitor` the `EpisodeMonitor` and `ego` the
    `EgoModel`. The peaks the acceptance criteria need are here:
    `peak_lateral_accel_mu_g` (over `params.mu` g), `peak_sideslip_deg` (at
    SIDESLIP_MIN_SPEED_MPS or faster; None if never) and `peak_decel_mps2`.
    """
    states, commands, reference = record["states"], record["commands"], record["reference"]
    lateral = states[:, Y] - reference[:, Y]
    xdot = derivatives(states, commands, params)
    lateral_accel = xdot[:, 1] + states[:, R] * states[:, V]  # the body's, in its own frame: u' + r v and v' - r u
    longitudinal_accel = xdot[:, 0] - states[:, R] * states[:, U]
    moving = np.hypot(states[:, V], states[:, U]) >= SIDESLIP_MIN_SPEED_MPS
    sideslip_deg = np.degrees(np.abs(np.arctan2(states[moving, U], states[moving, V])))
    road_width = spec.road.lanes * spec.road.lane_width_m
    # off the road: any corner of the body beyond an edge line
    extent = 0.5 * (params.length * np.abs(np.sin(states[:, PSI])) + params.width * np.abs(np.cos(states[:, PSI])))
    offroad = bool(np.any((states[:, Y] - extent < 0.0) | (states[:, Y] + extent > road_width)))
    outcome = decision.outcome
    return {
        "scenario": spec.name,
        "backend": engine_name,
        "seed": seed,
        "controller": spec.controller.kind,
        "collided": collided_with is not None,
        "collided_with": collided_with,
        "offroad": offroad,
        "diverged": ego.status == Status.DIVERGED,
        "lost_control": ego.status == Status.LOST,
        "ego_status": STATUS_LABELS[ego.status],
        "triggered": decision.triggered,
        "trigger_time_s": outcome["trigger_time_s"],
        "side": outcome["side"],
        "ttc_at_trigger_s": outcome["ttc_at_trigger_s"],
        "min_clearance_obstacle_m": _finite_or_none(monitor.min_clearance_actors),
        "max_lateral_error_m": float(np.max(np.abs(lateral))),
        "rms_lateral_error_m": float(np.sqrt(np.mean(lateral**2))),
        "max_abs_steer_rad": float(np.max(np.abs(commands[:, STEER]))),
        "max_abs_torque_nm": float(np.max(np.abs(commands[:, 1:]))),
        "actuator_limit_active": bool(ego.limit_hit),
        "peak_lateral_accel_mps2": float(np.max(np.abs(lateral_accel))),
        "peak_lateral_accel_mu_g": _peak(np.abs(lateral_accel) / (params.mu * params.g)),
        "peak_sideslip_deg": _peak(sideslip_deg),
        "peak_decel_mps2": _peak(np.maximum(-longitudinal_accel, 0.0)),
        "final_lane": lane_of(states[-1, Y], spec.road.lane_width_m, spec.road.lanes),
        "final_speed_kmh": float(states[-1, V] * 3.6),
        "duration_s": round(float(record["t"][-1] + 1.0 / spec.rates.control_hz), 9),
        "min_clearance_traffic_m": _finite_or_none(monitor.min_clearance_traffic),
    }


def _printed(value: float, limit: float, unit: str) -> tuple[str, str]:
    """`value` and `limit` with two decimals, or with as many more (up to 6) as it takes to tell them apart."""
    if isinstance(value, int) and isinstance(limit, int):
        return f"{value}{unit}", f"{limit}{unit}"
    for digits in range(2, 7):
        shown = f"{value:.{digits}f}", f"{limit:.{digits}f}"
        if shown[0] != shown[1]:
            break
    return f"{shown[0]}{unit}", f"{shown[1]}{unit}"


def _bound(value: float, limit: float, unit: str, at_least: bool) -> tuple[bool, str]:
    """Whether `value` passes `limit` (at_least: value >= limit, else value <= limit), and the failure's words."""
    passed = value >= limit if at_least else value <= limit
    shown, bound = _printed(value, limit, unit)
    return passed, f"{shown} {'<' if at_least else '>'} {bound}"


def sideslip_limit_deg(acceptance, mu: float) -> float | None:
    """The sideslip limit [deg] of `acceptance.max_sideslip_deg` on a road of friction `mu`; None when "off".

    "auto" is the ESC literature's stability bound atan(0.02 mu g) (`SIDESLIP_RULE_S2_PER_M`).
    """
    limit = acceptance.max_sideslip_deg
    if limit == "off":
        return None
    if limit == "auto":
        return math.degrees(math.atan(SIDESLIP_RULE_S2_PER_M * mu * VehicleParams().g))
    return float(limit)


def _outcome_error(summary: dict) -> dict | None:
    """The first outcome error of `summary` as a failed criterion (name, value, limit, message), or None."""
    if summary.get("interrupted"):
        reason = summary["interrupted"]
        return {"name": "interrupted", "value": reason, "limit": None, "message": str(reason)}
    if summary.get("backend_error"):
        error = summary["backend_error"]
        return {"name": "backend_error", "value": error, "limit": None, "message": f"stopped by the engine: {error}"}
    fault = summary.get("controller_error")
    if fault:
        at = f" at {fault['t_s']:.3f} s" if isinstance(fault.get("t_s"), (int, float)) else ""
        words = f"the {fault.get('controller')} controller failed in its {fault.get('phase')}{at}: {fault.get('message')}"
        return {"name": "controller_error", "value": fault.get("message"), "limit": None, "message": words}
    return None


def _criteria(summary: dict, spec) -> tuple[list[tuple[dict, str | None]], list[dict]]:
    """The criteria of `spec.acceptance` on `summary`, in the order of `CRITERIA`.

    Returns (checked, not_checked): for each criterion checked its row (name,
    value, limit, passed) with the failure's words (None when it passed); for
    each one not checked its name and why.
    """
    a = spec.acceptance
    checked, not_checked = [], []

    def check(name, value, limit, passed, words):
        checked.append(({"name": name, "value": value, "limit": limit, "passed": bool(passed)}, None if passed else words))

    def skip(name, reason):
        not_checked.append({"name": name, "reason": reason})

    def flag(name, held, words):  # a boolean key: checked when true
        if getattr(a, name):
            check(name, held, True, held, words)
        else:
            skip(name, f"acceptance.{name} = false")

    def bound(name, value, limit, unit, at_least, context=""):
        if value is None:  # nothing finite was measured (the model's states were not)
            check(name, None, limit, False, "not measured: no finite value")
            return
        passed, words = _bound(value, limit, unit, at_least)
        check(name, value, limit, passed, words + context)

    flag("no_collision", not summary["collided"], f"collision with the {summary['collided_with']}")
    flag("in_control", not (summary["diverged"] or summary["lost_control"]), f"ego {summary['ego_status']}")
    flag("on_road", not summary["offroad"], "a body corner left the road")

    if a.min_clearance_m == "off":
        skip("min_clearance_m", "acceptance.min_clearance_m = off")
    elif not spec.actors:
        skip("min_clearance_m", "no actors in this scenario")
    elif summary["min_clearance_obstacle_m"] is None:  # the scenario's test did not happen: no pass
        check("min_clearance_m", None, a.min_clearance_m, False,
              f"no actor appeared before the episode ended: no clearance measured (limit {a.min_clearance_m:.2f} m)")  # fmt: skip
    else:
        bound("min_clearance_m", summary["min_clearance_obstacle_m"], a.min_clearance_m, " m", at_least=True)

    if a.max_lateral_accel_mu_g == "off":
        skip("max_lateral_accel_mu_g", "acceptance.max_lateral_accel_mu_g = off")
    else:
        context = f" (peak {summary['peak_lateral_accel_mps2']:.2f} m/s^2 on a road of mu {spec.road.mu:g})"
        bound("max_lateral_accel_mu_g", summary["peak_lateral_accel_mu_g"], a.max_lateral_accel_mu_g, "", False, context)

    sideslip = sideslip_limit_deg(a, spec.road.mu)
    if sideslip is None:
        skip("max_sideslip_deg", "acceptance.max_sideslip_deg = off")
    elif summary["peak_sideslip_deg"] is None:
        skip("max_sideslip_deg", f"the ego never moved at {SIDESLIP_MIN_SPEED_MPS * 3.6:g} km/h or faster")
    else:
        context = " (auto: atan(0.02 mu g))" if a.max_sideslip_deg == "auto" else ""
        bound("max_sideslip_deg", summary["peak_sideslip_deg"], sideslip, " deg", False, context)

    if a.max_decel_mps2 == "off":
        skip("max_decel_mps2", "acceptance.max_decel_mps2 = off")
    else:
        bound("max_decel_mps2", summary["peak_decel_mps2"], a.max_decel_mps2, " m/s^2", at_least=False)

    track = summary.get("track")
    if spec.track.kind == "none":
        for name in ("track_plan", "max_cone_hits", "gates_passed", "end_reached"):
            skip(name, "no cone track (track.kind = none)")
    elif track is None:  # the track was never set up (the controller failed before the episode)
        check("track_plan", False, True, False, f"the {spec.track.kind} track was not driven")
        for name in ("max_cone_hits", "gates_passed", "end_reached"):
            skip(name, f"the {spec.track.kind} track was not driven")
    else:
        reason = summary["track_reference"]["reason"]
        check("track_plan", reason is None, True, reason is None, f"no plan for the {track} track: {reason}")
        if a.max_cone_hits == "off":
            skip("max_cone_hits", "acceptance.max_cone_hits = off")
        else:
            bound("max_cone_hits", summary["cone_hits"], a.max_cone_hits, "", False, f" (cones of the {track} track hit)")
        flag("gates_passed", summary["gates_missed"] == 0,
             f"passed {summary['gates_missed']} row(s) of cones of the {track} track outside the pair")  # fmt: skip
        flag("end_reached", summary["gates_not_reached"] == 0, f"did not reach the end of the {track} track")
    return checked, not_checked


def _passed_words(summary: dict, checked_names: set, count: int) -> str:
    """The verdict of a passed episode: what was shown, in words, and how many criteria were met."""
    if "track_plan" in checked_names:
        words = f"through the {summary['track']} track" + (" without a cone hit" if "max_cone_hits" in checked_names else "")
        words += ", in control" if "in_control" in checked_names else ""
    else:
        parts = (("no_collision", "no collision"), ("on_road", "on the road"), ("in_control", "in control"))
        words = ", ".join(text for name, text in parts if name in checked_names) or "no criterion checked"
    return f"{words} ({count} criteria met)" if count else words


def episode_verdict(summary: dict, spec=None) -> dict:
    """Whether the episode of `summary` passed its acceptance criteria, and why (docs/acceptance.md).

    Parameters
    ----------
    summary : dict
        The episode's summary fields (`episode_summary`, plus `interrupted`,
        `backend_error`, `controller_error` and, on a cone track, the track's
        fields); missing outcome errors count as none.
    spec : ScenarioSpec or dict, optional
        The episode's spec, whose `acceptance` section holds the criteria; a
        dict is a resolved spec as `summary["spec"]` stores it; None takes
        `summary["spec"]`.

    Returns
    -------
    dict
        `passed` (bool); `verdict`, one line: the first failure as
        "criterion: value < limit" (or its words), else what was shown;
        `failed_criterion`, None or {name, value, limit, message} of the first
        failure; `criteria`, a {name, value, limit, passed} row for every
        criterion checked, in the order of `CRITERIA`; `criteria_not_checked`,
        a {name, reason} row for every other one (turned off, or nothing to
        measure in this scenario), never counted as passed. The outcome errors
        (`OUTCOME_ERRORS`: interrupted, backend_error, controller_error) are
        not criteria: the first one present is the failure, before any criterion.
    """
    if spec is None:
        spec = summary["spec"]
    if isinstance(spec, dict):  # as `ScenarioSpec.to_dict` made it (actors a tuple) or as JSON read it back (a list)
        spec = ScenarioSpec.from_dict(spec)
    checked, not_checked = _criteria(summary, spec)
    failed = _outcome_error(summary)
    if failed is None:
        for row, words in checked:
            if words is not None:
                failed = {"name": row["name"], "value": row["value"], "limit": row["limit"], "message": words}
                break
    if failed is None:
        verdict = _passed_words(summary, {row["name"] for row, _ in checked}, len(checked))
    else:
        verdict = f"{failed['name']}: {failed['message']}"
    return {"passed": failed is None, "verdict": verdict, "failed_criterion": failed,
            "criteria": [row for row, _ in checked], "criteria_not_checked": not_checked}  # fmt: skip
