"""The scenario runner: one episode on an engine, from a spec to its record, summary and video.

Before the episode every law it may need is taken from the maneuver library
or, for a car the library does not serve, designed (`planning.Planner.prepare`).
Then, each traffic step: actors appear when their spec says and act; the
avoidance decision checks its rule and, at the trigger, hands the ego its new
plan; the engine advances the world, the ego inside it; the actors are read
back from the engine, and the monitor checks collisions and clearances on our
polygons. The episode ends at duration_s, at the first collision, or when the
ego's integration diverges or its control is lost.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from swerve.control.controllers import CONTROLLERS
from swerve.provenance import software_identity
from swerve.control.tracking import Status
from swerve.vehicle import VehicleParams

from . import warmup
from .actors import ACTORS
from .actors.base import World
from .engines import ENGINES
from .engines.base import EngineError
from .metrics import STATUS_LABELS, TRAFFIC_REACH_M, EpisodeMonitor, episode_summary, episode_verdict
from .overlay import episode_overlay
from .decision import AvoidanceDecision
from .following import FOLLOW_RANGE_M
from .planning import Planner
from .record import VideoRecorder, write_episode
from .spec import ScenarioSpec
from .summary_plot import plot_episode


#: Summary fields that are measured times: they differ between two runs of the same episode.
TIMING_FIELDS = ("wall_time_s", "loop_time_s", "decision_time_ms")


@dataclasses.dataclass
class EpisodeResult:
    summary: dict
    record: dict
    events: list


def run_episode(
    spec: ScenarioSpec,
    backend_name="highway-env",
    seed=None,
    out_dir: Path | None = None,
    video=True,
    overrides=(),
    should_stop=None,
    progress=None,
    library="default",
):
    """Run `spec` once on the engine `backend_name`; write episode.npz, summary.json, summary.png (and episode.mp4) to `out_dir`.

    `overrides` (the `--set` strings the spec was loaded with) are recorded
    in the summary. `should_stop()`, asked once per traffic step, ends the
    episode early when it returns a reason (a string): the record so far is
    kept and the summary says `interrupted`. `progress(time_s, duration_s)` is
    called once per traffic step. `library` is the maneuver library the laws
    come from (`planning.Planner`; "default": the shipped one).
    """
    started = time.perf_counter()
    compiling = warmup.start()  # a fresh machine compiles the closed loop on the other core meanwhile
    seed = spec.traffic.seed if seed is None else int(seed)
    params = VehicleParams(mu=spec.road.mu)
    planner = Planner(spec, params, CONTROLLERS.get(spec.controller.kind)(), library)
    planner.prepare()
    warmup.finish(compiling)
    ego = planner.new_ego()
    decision = AvoidanceDecision(spec, params, planner)
    monitor = EpisodeMonitor(params)
    actors = [ACTORS.get(actor.kind)(actor, index, spec) for index, actor in enumerate(spec.actors)]
    engine = ENGINES.get(backend_name)(render=video and out_dir is not None)
    recorder = VideoRecorder(out_dir / "episode.mp4", spec.rates.traffic_hz) if video and out_dir else None
    events = []
    traffic_dt = 1.0 / spec.rates.traffic_hz
    collided_with = None
    engine_error = None
    interrupted = None
    loop_started = None
    try:
        engine.reset(spec, seed, ego)
        if recorder is not None:
            recorder.add(engine.render(episode_overlay(ego, 0.0)), 0.0)
        loop_started = time.perf_counter()
        for step in range(int(round(spec.duration_s * spec.rates.traffic_hz))):
            now = step * traffic_dt
            if should_stop is not None and (interrupted := should_stop()):
                events.append({"t_s": now, "event": "interrupted", "reason": interrupted})
                break
            if progress is not None:
                progress(now, spec.duration_s)
            world = World(ego.state, params, {a.name: a.body for a in actors if a.appeared})
            for actor in actors:
                if actor.due(now):
                    body = actor.appear(engine, ego.state, params)
                    events.append({"t_s": now, "event": "actor", "name": actor.name, "kind": actor.kind,
                                   "x_m": body.x, "lane": actor.lane})  # fmt: skip
                actor.act(now, engine, world)
            hazards = [actor.body for actor in actors if actor.appeared]
            if spec.ego.follow and ego.plan.kind == "cruise":  # before an avoidance and after it
                planner.follow(now, ego, engine.traffic(within_m=FOLLOW_RANGE_M) + hazards)
            fired = decision.update(now, ego, hazards, engine.traffic)
            if fired is not None:
                events.append({"t_s": now, "event": fired.pop("event", "trigger"), **fired})
            engine.step()
            for actor in actors:
                actor.observe(engine)
            hazards = [actor.body for actor in actors if actor.appeared]
            collided_with = monitor.observe(ego, engine.traffic(within_m=TRAFFIC_REACH_M), hazards)
            if collided_with is None and engine.reports_ego_collision():
                collided_with = "vehicle"  # the engine saw a contact our polygons did not (it checks gaps)
            if recorder is not None:
                recorder.add(engine.render(episode_overlay(ego, now + traffic_dt)), now + traffic_dt)
            if collided_with is not None:
                events.append({"t_s": now + traffic_dt, "event": "collision", "with": collided_with})
                break
            if ego.status != Status.RAN:
                events.append({"t_s": now + traffic_dt, "event": STATUS_LABELS[ego.status]})
                break
    except EngineError as error:  # the engine failed: what ran so far is still the episode's record
        engine_error = str(error)
        events.append({"t_s": ego.time_s, "event": "backend error", "message": engine_error})
        if not ego.record()["t"].size:
            raise
    finally:
        engine.close()
        if recorder is not None:
            recorder.close()
    record = ego.record()
    summary = episode_summary(spec, backend_name, seed, record, params, decision, collided_with, monitor, ego)
    summary["period_s"] = decision.outcome["period_s"]
    summary["decision_time_ms"] = decision.outcome["decision_time_ms"]
    summary["aborted_at_s"] = decision.outcome["aborted_at_s"]
    summary["library"] = planner.library_use
    summary["backend_error"] = engine_error
    summary["interrupted"] = interrupted
    summary["passed"], summary["verdict"] = episode_verdict(summary)
    summary["wall_time_s"] = time.perf_counter() - started
    summary["loop_time_s"] = None if loop_started is None else time.perf_counter() - loop_started
    summary["video"] = "episode.mp4" if recorder is not None else None  # beside summary.json
    identity = {
        "software": software_identity(),
        "spec": dataclasses.asdict(spec),
        "overrides": list(overrides),
        "designs": planner.designs(),
        "plans": ego.plans,
    }
    summary.update(identity)
    if out_dir is not None:
        write_episode(out_dir, record, events, summary, identity)
        plot_episode(record, summary, out_dir / "summary.png")
    return EpisodeResult(summary, record, events)
