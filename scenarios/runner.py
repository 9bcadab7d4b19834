"""The scenario runner: one episode on a backend, its record, metrics and video.

Each traffic step: the obstacle appears when the spec says; the trigger rule is
checked, and the maneuver starts `reaction_s` after it first holds; on trigger the side is chosen, the ego is
perturbed by (dv0, du0) as the spec asks, and the avoidance (or brake) plan
replaces the cruise plan; then the backend advances the world, the ego inside
it. The episode ends at duration_s, at the first collision, or when the ego's
integration diverges or its control is lost.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from vehicle import VehicleParams, derivatives

from .avoidance import Planner, choose_side, cruising_ego, ego_front_x, in_path, lane_of, time_to_collision
from .backend import BackendError, Other, Overlay, make_backend, polygon_distance
from .ego import EgoModel, body_corners
from .recording import VideoRecorder
from .spec import ScenarioSpec

STATUS_NAMES = ("ok", "diverged", "lost control")


@dataclasses.dataclass
class EpisodeResult:
    summary: dict
    record: dict
    events: list


def run_episode(spec: ScenarioSpec, backend_name="highway-env", seed=None, out_dir: Path | None = None, video=True):
    """Run `spec` once; write episode.npz, summary.json (and episode.mp4) to `out_dir` if given."""
    started = time.perf_counter()
    seed = spec.traffic.seed if seed is None else int(seed)
    params = VehicleParams(mu=spec.road.mu)
    ego, planner = cruising_ego(spec, params)
    backend = make_backend(backend_name, render=video and out_dir is not None)
    recorder = VideoRecorder(out_dir / "episode.mp4", spec.rates.traffic_hz) if video and out_dir else None
    events = []
    obstacle: Other | None = None
    triggered = False
    rule_since = None  # when the trigger rule first held; the maneuver starts reaction_s later
    outcome = {"side": None, "trigger_time_s": None, "ttc_at_trigger_s": None}
    min_clearance = math.inf
    min_traffic_clearance = math.inf
    traffic_dt = 1.0 / spec.rates.traffic_hz
    collided_with = None
    backend_error = None
    loop_started = None
    try:
        backend.reset(spec, seed, ego)
        if recorder is not None:
            recorder.add(backend.render(_overlay(ego, 0.0, spec)), 0.0)
        total_steps = int(round(spec.duration_s * spec.rates.traffic_hz))
        loop_started = time.perf_counter()
        for step in range(total_steps):
            now = step * traffic_dt
            if spec.obstacle is not None and obstacle is None and now >= spec.obstacle.appear_s - 1e-9:
                obstacle = _spawn_obstacle(spec, backend, ego, params)
                events.append({"t_s": now, "event": "obstacle", "x_m": obstacle.x, "lane": spec.obstacle_lane})
            if rule_since is None and spec.controller.kind != "none" and _rule_holds(spec, now, ego, obstacle, params):
                rule_since = now
            if not triggered and rule_since is not None and now >= rule_since + spec.avoidance.reaction_s - 1e-9:
                triggered = True
                outcome.update(_trigger(spec, planner, backend, ego, obstacle, now, params))
                events.append({"t_s": now, "event": "trigger", **outcome})
            backend.step()
            if obstacle is not None and abs(obstacle.x - ego.state[5]) - (obstacle.length + params.length) < min_clearance:
                # only near enough to beat the closest approach so far is the exact distance needed
                for corners in backend.obstacle_corners():
                    min_clearance = min(min_clearance, polygon_distance(body_corners(ego.state, params), corners))
            min_traffic_clearance = _traffic_clearance(backend, ego, params, best=min_traffic_clearance)
            if recorder is not None:
                recorder.add(backend.render(_overlay(ego, now + traffic_dt, spec)), now + traffic_dt)
            collided_with = backend.collision()
            if collided_with is not None:
                events.append({"t_s": now + traffic_dt, "event": "collision", "with": collided_with})
                break
            if ego.status != 0:
                events.append({"t_s": now + traffic_dt, "event": STATUS_NAMES[ego.status]})
                break
    except BackendError as error:  # the engine failed: what ran so far is still the episode's record
        backend_error = str(error)
        events.append({"t_s": ego.time_s, "event": "backend error", "message": backend_error})
        if not ego.record()["t"].size:
            raise
    finally:
        backend.close()
        if recorder is not None:
            recorder.close()
    record = ego.record()
    summary = _summary(spec, backend_name, seed, record, params, outcome, triggered, collided_with, min_clearance, ego)
    summary["min_clearance_traffic_m"] = None if math.isinf(min_traffic_clearance) else float(min_traffic_clearance)
    summary["backend_error"] = backend_error
    summary["wall_time_s"] = time.perf_counter() - started
    summary["loop_time_s"] = None if loop_started is None else time.perf_counter() - loop_started
    summary["video"] = str(out_dir / "episode.mp4") if recorder is not None else None
    if out_dir is not None:
        np.savez(
            out_dir / "episode.npz",
            t=record["t"],
            states=record["states"],
            commands=record["commands"],
            reference=record["reference"],
            plan=record["plan"].astype(str),
            events=np.array(json.dumps(events)),
        )
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return EpisodeResult(summary, record, events)


def _spawn_obstacle(spec: ScenarioSpec, backend, ego: EgoModel, params) -> Other:
    o = spec.obstacle
    front = ego_front_x(ego.state, params)
    gap = o.ttc_s * ego.state[0] if o.ttc_s > 0 else o.distance_m
    length = 2.0 if o.kind == "debris" else 5.0
    return backend.add_obstacle(front + gap + length / 2, spec.obstacle_lane, o.kind)


def _rule_holds(spec: ScenarioSpec, now, ego, obstacle, params) -> bool:
    """The trigger rule of the spec, for an obstacle in the ego's path (module docstring)."""
    a = spec.avoidance
    if a.trigger == "time":
        return now >= a.at_s - 1e-9
    if obstacle is None or not in_path(ego.state, params, obstacle):
        return False
    return a.trigger == "immediate" or time_to_collision(ego.state, params, obstacle) <= a.ttc_s


def _traffic_clearance(backend, ego, params, reach_m=30.0, best=math.inf) -> float:
    """Closest body-to-body distance from the ego to any traffic vehicle within reach_m along x.

    The exact distance is only computed where the bounding circles could beat `best`.
    """
    mine = None
    ego_radius = 0.5 * math.hypot(params.length, params.width) + 0.5 * abs(params.lr - params.lf)
    for other in backend.others(within_m=reach_m):
        lower = math.hypot(other.x - ego.state[5], other.y - ego.state[6]) - ego_radius
        if lower - 0.5 * math.hypot(other.length, other.width) >= best:
            continue
        mine = body_corners(ego.state, params) if mine is None else mine
        best = min(best, polygon_distance(mine, other.corners()))
    return best


def _trigger(spec: ScenarioSpec, planner: Planner, backend, ego: EgoModel, obstacle, now, params) -> dict:
    reference = ego.plan.state_at(now)
    lane = lane_of(reference[6], spec)
    speed = float(reference[0])
    ttc = time_to_collision(ego.state, params, obstacle) if obstacle else None
    others = backend.others() + ([obstacle] if obstacle is not None else [])
    horizon = spec.avoidance.period_s + spec.avoidance.settle_s
    if spec.avoidance.side == "auto":
        side = choose_side(spec, ego.state[5], ego.state[0], params.length, lane, others, horizon)
    else:  # a forced side is taken as long as the road has the lane (the spec checked it at the start)
        target = lane + (spec.avoidance.lanes if spec.avoidance.side == "left" else -spec.avoidance.lanes)
        side = spec.avoidance.side if 0 <= target < spec.road.lanes else "brake"
    feedback = spec.controller.kind == "lpv"
    if side == "brake":
        plan = planner.brake(now, reference[5], lane, speed)
    else:
        plan = planner.avoid(now, reference[5], lane, speed, side, feedback=feedback)
    ego.state[0] += spec.ego.dv0_mps
    ego.state[1] += spec.ego.du0_mps
    ego.set_plan(plan)
    return {"side": side, "trigger_time_s": now, "ttc_at_trigger_s": None if ttc is None or math.isinf(ttc) else ttc}


def _overlay(ego: EgoModel, now, spec: ScenarioSpec) -> Overlay:
    plan = ego.plan
    row = max(ego.plan_row(), 0)
    reference = plan.states[row:: max(1, len(plan.states) // 60), 5:7]
    driven = ego.driven_path()
    state = ego.state
    command = ego.actuator
    lateral_error = state[6] - plan.state_at(ego.time_s)[6]
    hud = [
        f"t {now:5.2f} s   {plan.kind}",
        f"speed {state[0] * 3.6:5.1f} km/h",
        f"steer {np.degrees(command[0]):+5.2f} deg",
        f"tau_f {command[1]:+6.0f} N m  tau_r {command[2]:+6.0f} N m",
        f"lateral error {lateral_error * 100:+6.1f} cm",
    ]
    return Overlay(reference, driven, hud)


def _summary(spec, backend_name, seed, record, params, outcome, triggered, collided_with, min_clearance, ego):
    states, commands, reference = record["states"], record["commands"], record["reference"]
    lateral = states[:, 6] - reference[:, 6]
    xdot = derivatives(states, commands, params)
    lateral_accel = xdot[:, 1] + states[:, 2] * states[:, 0]
    road_width = spec.road.lanes * spec.road.lane_width_m
    # off the road: any corner of the body beyond an edge line
    lateral_extent = 0.5 * (params.length * np.abs(np.sin(states[:, 7])) + params.width * np.abs(np.cos(states[:, 7])))
    offroad = bool(np.any((states[:, 6] - lateral_extent < 0.0) | (states[:, 6] + lateral_extent > road_width)))
    return {
        "scenario": spec.name,
        "backend": backend_name,
        "seed": seed,
        "controller": spec.controller.kind,
        "collided": collided_with is not None,
        "collided_with": collided_with,
        "offroad": offroad,
        "diverged": ego.status == 1,
        "lost_control": ego.status == 2,
        "ego_status": STATUS_NAMES[ego.status],
        "triggered": triggered,
        "trigger_time_s": outcome["trigger_time_s"],
        "side": outcome["side"],
        "ttc_at_trigger_s": outcome["ttc_at_trigger_s"],
        "min_clearance_obstacle_m": None if math.isinf(min_clearance) else float(min_clearance),
        "max_lateral_error_m": float(np.max(np.abs(lateral))),
        "rms_lateral_error_m": float(np.sqrt(np.mean(lateral**2))),
        "max_abs_steer_rad": float(np.max(np.abs(commands[:, 0]))),
        "max_abs_torque_nm": float(np.max(np.abs(commands[:, 1:]))),
        "actuator_limit_active": bool(ego.limit_hit),
        "peak_lateral_accel_mps2": float(np.max(np.abs(lateral_accel))),
        "final_lane": lane_of(states[-1, 6], spec),
        "final_speed_kmh": float(states[-1, 0] * 3.6),
        "duration_s": float(record["t"][-1] + 1.0 / spec.rates.control_hz),
    }
