"""One episode in progress: the world, the ego, its planner and decision, advanced one traffic step at a time.

The scenario runner (`runner.run_episode`) steps an `Episode` to its end and
writes what it measured; the gymnasium env (`gym_env`) steps the same object
with an agent's command in between. Each step: actors appear when their spec
says and act; the cruising ego follows the traffic ahead; on a cone track
(`tracks`) the ego takes the track's reference when it reaches it; the avoidance
decision checks its rule and, at the trigger, hands the ego its new plan (with the
controller `r157-driver`, the UN R157 reference driver perceives, decides and
brakes instead: `swerve.scenarios.drive.reference_driver`); the
engine advances the world, the ego inside it; the actors are read back from
the engine; the monitor checks collisions and clearances on our polygons; and
every body's pose is recorded, the evidence's tracks (`swerve.scenarios.evidence`). The
episode ends at duration_s, when the scenario's storyboard stop trigger fires
(`swerve.scenarios.world.actors.storyboard.Storyboard`), at the first collision, or when the ego's
integration diverges or its control is lost.

The scenario's controller runs contained (`swerve.control.controllers.contained`):
when its code raises or returns something that is not a command, in its design
before the episode or in a law's command during it, the episode ends there as
a failed outcome; what ran is kept and written, and the summary's
`controller_error` says what failed, when and where (docs/controller-api.md).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from swerve.common.provenance import software_identity
from swerve.control.controllers.contained import ContainedController, ControllerFault, contain
from swerve.control.controllers.open_loop import NoAvoidance
from swerve.control.controllers.r157_driver import R157Driver
from swerve.control.tracking import Status
from swerve.scenarios.drive.decision import AvoidanceDecision
from swerve.scenarios.drive.following import FOLLOW_RANGE_M
from swerve.scenarios.drive.planning import Planner
from swerve.scenarios.drive.reference_driver import ReferenceDriver
from swerve.scenarios.drive.track_drive import TrackDrive
from swerve.scenarios.engines import ENGINES
from swerve.scenarios.engines.base import EngineError
from swerve.scenarios.engines.render import Overlay
from swerve.scenarios.episode import warmup
from swerve.scenarios.episode.metrics import (
    STATUS_LABELS,
    TRAFFIC_REACH_M,
    EpisodeMonitor,
    Measured,
    episode_summary,
    episode_verdict,
)
from swerve.scenarios.episode.overlay import episode_overlay
from swerve.scenarios.episode.record import VideoRecorder
from swerve.scenarios.evidence.trajectories import TRACK_REACH_M, Trajectories, TrajectoryRecorder
from swerve.scenarios.world.actors import ACTORS
from swerve.scenarios.world.actors.base import World
from swerve.scenarios.world.actors.storyboard import Storyboard
from swerve.scenarios.world.geometry import ego_body
from swerve.scenarios.world.spec import ScenarioSpec
from swerve.vehicle import VehicleParams


@dataclasses.dataclass
class EpisodeResult:
    """An episode's summary (summary.json's fields), record (the ego's time series), events and every body's track."""

    summary: dict
    record: dict
    events: list
    trajectories: Trajectories | None = None
    criticality: object = None  # the ego's CriticalitySeries (swerve.scenarios.evidence.ego_criticality)


class Episode:
    """An episode of `spec` on the engine `backend_name`, seeded; `start()`, then `step()` until it returns True.

    `video_path`: frames are rendered and written there (mp4). `library`: the
    maneuver library the laws come from (`planning.Planner`; "default": the
    shipped one). Every law is taken or designed in the constructor: none
    during the steps.
    """

    def __init__(
        self,
        spec: ScenarioSpec,
        backend_name="highway-env",
        seed=None,
        video_path: Path | None = None,
        library="default",
    ):
        self.started = time.perf_counter()
        compiling = warmup.start()  # a fresh machine compiles the closed loop on the other core meanwhile
        self.spec = spec
        self.backend_name = backend_name
        self.seed = spec.traffic.seed if seed is None else int(seed)
        self.params = VehicleParams(mu=spec.road.mu)
        self.events: list[dict] = []
        self.controller_error: dict | None = None
        ref = spec.controller.ref  # resolved when the spec was read (a spec made in code: here)
        self.controller_identity = ref.identity
        self.controller: ContainedController | None = None
        try:  # the controller's code runs inside the containment: a fault ends the episode before it starts
            self.controller = contain(ref, period_s=1.0 / spec.rates.control_hz)
            self.planner = Planner(spec, self.params, self.controller, library)
            self.planner.prepare()
            self.ego = self.planner.new_ego()
            self.course = TrackDrive(spec, self.planner, self.params, self.ego) if spec.track.kind != "none" else None
        except ControllerFault as fault:
            self._controller_fault(fault, 0.0)
            # the ego still needs its lane keeping (the nominal LPV cruise gain) to stand on the road at t = 0
            self.planner = Planner(spec, self.params, NoAvoidance(), library)
            self.planner.prepare()
            self.ego = self.planner.new_ego()
            self.course = None
        # the engine (its imports, pygame) and the recorder need no kernel: made while the helper may still compile
        self.actors = [ACTORS.get(actor.kind)(actor, index, spec) for index, actor in enumerate(spec.actors)]
        self.storyboard = Storyboard(spec.storyboard, 1.0 / spec.rates.traffic_hz)
        self.story = self.storyboard.new_state()  # element states and variables, shared by the storyboard's actors
        self.engine = ENGINES.get(backend_name)(render=video_path is not None)
        self.recorder = VideoRecorder(video_path, spec.rates.traffic_hz) if video_path is not None else None
        warmup.finish(compiling)
        # the UN R157 reference driver decides and brakes itself (drive.reference_driver); any other controller
        # tracks what the avoidance decision chooses (it loads the clearance kernel)
        decides = ReferenceDriver if isinstance(self.planner.controller, R157Driver) else AvoidanceDecision
        self.decision = decides(spec, self.params, self.planner)
        self.monitor = EpisodeMonitor(self.params)  # loads the rectangle kernels
        self.tracks = TrajectoryRecorder(spec, self.params)  # every body at the traffic rate (the evidence)
        self.traffic_dt = 1.0 / spec.rates.traffic_hz
        self.steps = int(round(spec.duration_s * spec.rates.traffic_hz))
        self.step_index = 0
        self.collided_with: str | None = None
        self.engine_error: str | None = None
        self.interrupted: str | None = None
        self.loop_started: float | None = None
        self.done = self.controller_error is not None

    @property
    def now(self) -> float:
        return self.step_index * self.traffic_dt

    def start(self) -> None:
        """Build the engine's world around the ego (EngineError when the engine fails)."""
        self.engine.reset(self.spec, self.seed, self.ego)
        self._track()
        self._frame(0.0)
        self.loop_started = time.perf_counter()

    def hazards(self):
        """The bodies of the actors on the road now, each named by its actor (`Body.name`: "actor0", ..., as the
        engines report them)."""
        return [actor.body for actor in self.actors if actor.appeared]

    def step(self, follow=True, decide=True) -> bool:
        """One traffic step; True when the episode has ended (its end, a collision, lost control, an engine error).

        `follow`: the cruising ego follows the car ahead (when the spec says so).
        `decide`: the avoidance decision runs. The gymnasium env turns either
        off when its agent takes that part.
        """
        if self.done:
            return True
        now, ego, engine = self.now, self.ego, self.engine
        try:
            world = World(ego.state, self.params, {a.name: a.body for a in self.actors if a.appeared}, self.story)
            bodies = {"ego": ego_body(ego.state, self.params), **world.actors} if self.storyboard.active else {}
            if self.storyboard.step(now, bodies, self.story):
                # the scenario's stop trigger: its end, as duration_s would be (the events say which it was)
                self.events.append({"t_s": now, "event": "storyboard stop"})
                self.done = True
                return True
            for actor in self.actors:
                if actor.due(now):
                    body = actor.appear(engine, ego.state, self.params)
                    self.events.append(
                        {
                            "t_s": now,
                            "event": "actor",
                            "name": actor.name,
                            "kind": actor.kind,
                            "x_m": body.x,
                            "lane": actor.lane,
                        }
                    )
                actor.act(now, engine, world)
            if follow and self.spec.ego.follow and self._follows(now):  # before an avoidance, after it, or late in it
                actors = self.hazards() if self.decision.follows_actors else []  # the reference driver's are its own
                self.planner.follow(now, ego, engine.traffic(within_m=FOLLOW_RANGE_M) + actors)
            if self.course is not None:
                self.note(self.course.update(now, ego, self.planner))
            if decide:
                self.note(self.decision.update(now, ego, self.hazards(), engine.traffic))
            engine.step()
            for actor in self.actors:
                actor.observe(engine)
            if self.course is not None:
                self.course.monitor.observe(ego)
            self.collided_with = self.monitor.observe(ego, engine.traffic(within_m=TRAFFIC_REACH_M), self.hazards())
            if self.collided_with is None and engine.reports_ego_collision():
                self.collided_with = "vehicle"  # the engine saw a contact our polygons did not (it checks gaps)
            self._track(self.step_index + 1)
        except EngineError as error:  # the engine failed: what ran so far is still the episode's record
            self.engine_error = str(error)
            self.events.append({"t_s": ego.time_s, "event": "backend error", "message": self.engine_error})
            if not ego.record()["t"].size:
                raise
            self.done = True
            return True
        except ControllerFault as fault:  # the controller's code failed: the episode ends, what ran is kept
            # a command fails at the ego's tick (the ego kept the ticks before it); a design at this traffic step
            self._controller_fault(fault, ego.time_s if fault.phase == "command" else now)
            self.done = True
            return True
        self.step_index += 1
        self._frame(self.now)
        if self.collided_with is not None:
            self.events.append({"t_s": self.now, "event": "collision", "with": self.collided_with})
        elif ego.status != Status.RAN:
            self.events.append({"t_s": self.now, "event": STATUS_LABELS[ego.status]})
        self.done = self.collided_with is not None or ego.status != Status.RAN or self.step_index >= self.steps
        return self.done

    def _follows(self, now: float) -> bool:
        """Whether the following law may act now: while cruising, or in a lane change past its hand-over."""
        plan = self.ego.plan
        return plan.kind == "cruise" or (plan.follow_from_s is not None and now >= plan.follow_from_s - 1e-9)

    def _track(self, frame: int = 0) -> None:
        """Record every body's pose in frame `frame` (the evidence's trajectories)."""
        actors = [(a.name, a.kind, a.category, a.body, a.static_object) for a in self.actors if a.appeared]
        self.tracks.observe(frame, self.ego.state, actors, self.engine.traffic(within_m=TRACK_REACH_M))

    def _controller_fault(self, fault: ControllerFault, t_s: float) -> None:
        """End on a controller fault at episode time `t_s` [s]: the summary's `controller_error` and an event."""
        self.controller_error = fault.to_dict(round(float(t_s), 9))
        self.events.append(
            {
                "t_s": self.controller_error["t_s"],
                "event": "controller error",
                "controller": fault.controller,
                "phase": fault.phase,
                "message": fault.message,
                "where": fault.where,
            }
        )

    def note(self, fired: dict | None) -> None:
        """Record a decision's outcome (a trigger or an abort) as an event."""
        if fired is not None:
            self.events.append({"t_s": self.now, "event": fired.pop("event", "trigger"), **fired})

    def interrupt(self, reason: str) -> None:
        """End the episode now, for `reason`: what ran is kept and the summary says `interrupted`."""
        self.interrupted = reason
        self.events.append({"t_s": self.now, "event": "interrupted", "reason": reason})
        self.done = True

    def overlay(self, time_s: float) -> Overlay:
        """What a frame at `time_s` shows besides the bodies: paths, HUD, strip chart and a track's cones."""
        overlay = episode_overlay(self.ego, time_s)
        if self.course is not None:
            monitor = self.course.monitor
            overlay = dataclasses.replace(overlay, cones=monitor.cones, cones_hit=monitor.hit.copy())
        return overlay

    def _frame(self, time_s: float) -> None:
        if self.recorder is not None:
            self.recorder.add(self.engine.render(self.overlay(time_s)), time_s)

    def close(self) -> None:
        """Release the engine and finish the video; safe to call twice."""
        self.engine.close()
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    def result(self, overrides=()) -> EpisodeResult:
        """The record, events and summary so far (`overrides`: the `--set` strings, recorded in the summary).

        The summary's fields are `metrics.summary_fields()`, in that order:
        `episode_summary`'s (from `measured`), then the verdict
        (`metrics.episode_verdict`), the measured times and the identity. An
        episode that ended before its first tick (a design fault) records the
        ego's state at t = 0 alone.
        """
        record = self.ego.record()
        if not record["t"].size:  # nothing ran: the ego as it stood at the start
            plan, state = self.ego.plan, self.ego.state
            record = {
                "t": np.array([self.ego.time_s]),
                "states": state[None].copy(),
                "commands": self.ego.actuator[None, :3].copy(),
                "reference": plan.state_at(self.ego.time_s)[None].copy(),
                "plan": np.array([plan.kind]),
            }
        measured = self.measured(record)
        summary = episode_summary(measured)  # through controller_timing, in the registry's order
        summary.update(episode_verdict(summary, self.spec))  # passed, verdict, failed_criterion, criteria (metrics)
        summary["wall_time_s"] = time.perf_counter() - self.started
        summary["loop_time_s"] = None if self.loop_started is None else time.perf_counter() - self.loop_started
        summary.update(self.identity(overrides))
        series = measured.series if measured.criticality is not None else None
        return EpisodeResult(summary, record, self.events, measured.trajectories, series)

    def measured(self, record: dict | None = None) -> Measured:
        """What the summary fields are computed from now (`metrics.Measured`); `record` None during the run."""
        return Measured(
            self.spec,
            self.backend_name,
            self.seed,
            self.params,
            self.decision,
            self.collided_with,
            self.monitor,
            self.ego,
            record,
            course=self.course,
            library=self.planner.library_use,
            backend_error=self.engine_error,
            interrupted=self.interrupted,
            controller_error=self.controller_error,
            controller=self.controller,
            trajectories=None if record is None else self.tracks.trajectories(),
        )

    def identity(self, overrides=()) -> dict:
        """What made this episode: software, resolved spec, overrides, controller, designs and the plans followed.

        `controller_identity` says how the controller was selected and what it
        is (`ControllerRef.identity` of `spec.controller.ref`: the name given,
        "built-in", "entry point" or "path", the "module:Class", the installed
        distribution and version of an entry point, the SHA-256 of the class's
        source file and of a plug-in's package).
        """
        return {
            "software": software_identity(),
            "spec": self.spec.to_dict(),
            "overrides": list(overrides),
            "controller_identity": self.controller_identity,
            "designs": self.planner.designs(),
            "plans": self.ego.plans,
        }
