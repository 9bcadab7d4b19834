"""The gymnasium env `swerve/HighwayObstacle-v0`: an agent drives the scenario's ego, one traffic step per action.

`gymnasium.make(ENV_ID, scenario="highway-obstacle", overrides=(), engine="highway-env",
action_type="meta", neighbours=5, render_mode=None)`: `scenario` is a library name, a TOML
path or a `ScenarioSpec`, `overrides` the `--set` strings, `engine` "highway-env" or "sumo"
(libsumo runs one simulation a process: one SUMO env at a time). Every reset builds the
runner's `episode.Episode` of the spec (its traffic, actors and laws) seeded by reset's seed
mod 2^31, so `reset(seed=s)` starts the episode `swerve run --seed s` runs; seed None draws
one from the env's `np_random`. The episode's automatic avoidance decision is off.

Actions, "meta", Discrete(4): 0 keep lane (the runner's nominal driving: lane keeping,
following the moving car ahead; a maneuver or brake under way goes on); 1, 2 avoid left,
right: the lane change the trigger takes to that side (`AvoidanceDecision.take`: the gentlest
library period predicted to keep `avoidance.clearance_m` from the actors, else the shortest),
only while cruising; 3 brake in the lane the car is in (during a lane change: its abort),
held to a standstill as in the runner. "continuous", Box(-1, 1, (2,)): a[0] the steering rate
over the step as a fraction of `ActuatorLimits.steer_rate_max_radps`, a[1] the wheel torque as
a fraction of the largest drive (a[1] >= 0, front axle) or brake (a[1] < 0, shared front/rear
as the static loads l_r/L, as `Planner.brake`); through the one actuator layer (limits,
anti-lock), following and decision off.

Observation, float32 in [-1, 1], `neighbours` x 5 + 7 entries. Per neighbour (traffic and
actors within PERCEPTION_M, nearest along the road first, behind included; rows of zeros when
fewer): presence, x / X_RANGE_M, y / (lanes x lane width), vx / SPEED_RANGE_MPS,
vy / SPEED_RANGE_MPS, relative to the ego's body in the road frame (y to the left), clipped:
highway-env's KinematicObservation with normalize=True. Then the ego: speed / EGO_SPEED_MPS,
lateral speed / EGO_LATERAL_MPS, yaw rate / EGO_YAW_RATE_RADPS, heading / (pi/2), offset from
its lane's centre / (lane width / 2), steering angle / steer_max_rad, position across the road
/ road width (0 the right edge, 1 the left).

Reward per step (the weights below): collision, leaving the road or losing control: -1 and
the episode terminates. Else dt x (PROGRESS_PER_S x speed along the road / spec speed, in
[0, 1], - CLEARANCE_PER_S x (1 - gap / CLEARANCE_MARGIN_M) while the nearest body is closer
than the margin, - COMFORT_PER_S x |lateral acceleration| / (mu g), at most 1). Truncated at
the spec's duration (or an engine failure, `info["backend_error"]`).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from swerve.control.actuators import ActuatorLimits
from swerve.control.laws import StaticGainLaw
from swerve.control.tracking import Status
from swerve.scenarios.drive.ego import EgoModel, Plan
from swerve.scenarios.engines import ENGINES
from swerve.scenarios.episode.loop import Episode
from swerve.scenarios.episode.metrics import TRAFFIC_REACH_M, live_values
from swerve.scenarios.world.geometry import Body, ego_body, lane_centre, lane_of
from swerve.scenarios.world.loader import load_scenario
from swerve.scenarios.world.overlap import body_distance
from swerve.scenarios.world.spec import ScenarioSpec
from swerve.vehicle.state import PSI, STEER, TAU_F, TAU_R, R, U, V, X, Y

META_ACTIONS = ("keep lane", "avoid left", "avoid right", "brake")
# highway-env's KinematicObservation (normalize=True) ranges, Vehicle.MAX_SPEED = 40 m/s:
PERCEPTION_M = 200.0  # AbstractEnv.PERCEPTION_DISTANCE = 5 MAX_SPEED
X_RANGE_M = 200.0  # x in [-5 MAX_SPEED, 5 MAX_SPEED]
SPEED_RANGE_MPS = 80.0  # vx, vy in [-2 MAX_SPEED, 2 MAX_SPEED]
# the ego's scales: each the size of a large but possible value
EGO_SPEED_MPS = 40.0  # highway-env's MAX_SPEED, 144 km/h
EGO_LATERAL_MPS = 5.0  # a car sliding sideways at 5 m/s has lost its grip
EGO_YAW_RATE_RADPS = 1.0  # twice mu g / v at 20 m/s on a dry road
EGO_FEATURES = 7

COLLISION_REWARD = -1.0  # a collision (or leaving the road, losing control) ends the episode at this
PROGRESS_PER_S = 0.1  # so a collision costs as much as 10 s at the desired speed: no haste is worth one
CLEARANCE_PER_S = 0.5  # a near miss costs up to five times what driving earns meanwhile
CLEARANCE_MARGIN_M = 1.0  # two cars centred in adjacent 3.5 m lanes keep 1.7 m: normal traffic is not penalised
COMFORT_PER_S = 0.05  # a second at the friction limit costs half a second of progress: smooth beats abrupt

MANUAL_LAW = StaticGainLaw(np.zeros((3, 8)), {"controller": "manual", "law": "u = u0, the agent's command"})


def manual_plan(ego: EgoModel, action, limits: ActuatorLimits, rows: int) -> Plan:
    """The plan of a continuous action from now over `rows` integration steps, u = u0 (module docstring).

    Reference inputs: the steering ramps from its applied angle at a[0] x the rate limit (each
    control tick's command one tick's ramp ahead, what the rate limit lets through), the torques
    are held. Reference states: the current state extrapolated at its velocity with the heading
    held; the zero gain ignores them, so the record's lateral error means nothing then.
    """
    params, state, t = ego.params, ego.state, ego.dt_s * np.arange(rows)
    tick_s = ego.dt_s * ego.per_tick
    steer_rate = float(action[0]) * limits.steer_rate_max_radps
    front = params.lr / params.wheelbase  # the static load share of the front axle
    max_brake = min(-limits.tau_front_nm[0] / front, -limits.tau_rear_nm[0] / (1.0 - front))  # [N m], both axles
    torque = float(action[1])
    inputs = np.zeros((rows, 3))
    steer = ego.actuator[STEER] + steer_rate * (t + tick_s)
    inputs[:, STEER] = np.clip(steer, -limits.steer_max_rad, limits.steer_max_rad)
    inputs[:, TAU_F] = torque * limits.tau_front_nm[1] if torque >= 0 else torque * max_brake * front
    inputs[:, TAU_R] = 0.0 if torque >= 0 else torque * max_brake * (1.0 - front)
    states = np.repeat(state[None], rows, axis=0)
    vx, vy = road_velocity(state)
    states[:, X] += vx * t
    states[:, Y] += vy * t
    return Plan("manual", ego.time_s, ego.dt_s, states, inputs, MANUAL_LAW)


def road_velocity(state) -> tuple[float, float]:
    """The centre of gravity's velocity [m/s] along and across the road for a model state (8,)."""
    c, s = math.cos(state[PSI]), math.sin(state[PSI])
    return state[V] * c - state[U] * s, state[V] * s + state[U] * c


def _finite(value: float) -> float | None:
    return None if math.isinf(value) else float(value)


def observation(spec: ScenarioSpec, ego: EgoModel, bodies: list[Body], count: int, steer_max_rad: float) -> np.ndarray:
    """The observation (module docstring) of the ego among `bodies` (traffic and actors), `count` of them at most."""
    state, width, lanes = ego.state, spec.road.lane_width_m, spec.road.lanes
    me, (ego_vx, ego_vy) = ego_body(state, ego.params), road_velocity(state)
    near = [b for b in bodies if math.hypot(b.x - me.x, b.y - me.y) < PERCEPTION_M]
    rows = np.zeros((count, 5))
    for row, body in zip(rows, sorted(near, key=lambda b: abs(b.x - me.x))):
        vy = body.lateral_speed or body.speed * math.sin(body.heading)  # a traffic car's: along its heading
        relative = (body.x - me.x, body.y - me.y, body.speed - ego_vx, vy - ego_vy)
        row[:] = 1.0, *np.divide(relative, (X_RANGE_M, lanes * width, SPEED_RANGE_MPS, SPEED_RANGE_MPS))
    y = state[Y]
    offset = y - lane_centre(lane_of(y, width, lanes), width)
    mine = [
        state[V] / EGO_SPEED_MPS,
        state[U] / EGO_LATERAL_MPS,
        state[R] / EGO_YAW_RATE_RADPS,
        state[PSI] / (math.pi / 2),
        offset / (width / 2),
        ego.actuator[STEER] / steer_max_rad,
        y / (lanes * width),
    ]
    return np.clip(np.concatenate([rows.ravel(), mine]), -1.0, 1.0).astype(np.float32)


class SwerveEnv(gym.Env):
    """An agent's episode of a swerve scenario (module docstring); make it with `gymnasium.make(ENV_ID, ...)`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        scenario="highway-obstacle",
        overrides=(),
        engine="highway-env",
        action_type="meta",
        neighbours=5,
        render_mode=None,
    ):
        if isinstance(scenario, ScenarioSpec):
            if overrides:
                raise ValueError("overrides apply to a scenario name or path, not to a ScenarioSpec")
            self.scenario = scenario
        else:
            self.scenario = load_scenario(str(scenario), list(overrides))
        ENGINES.get(engine)  # an unknown name fails here, not at the first reset
        if action_type not in ("meta", "continuous"):
            raise ValueError(f"action_type must be 'meta' or 'continuous', got {action_type!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.engine_name, self.action_type, self.neighbours = engine, action_type, int(neighbours)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.scenario.rates.traffic_hz}
        if action_type == "meta":
            self.action_space = gym.spaces.Discrete(len(META_ACTIONS))
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        size = 5 * self.neighbours + EGO_FEATURES
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (size,), dtype=np.float32)
        self.limits = ActuatorLimits()
        rates = self.scenario.rates
        self.plan_rows = 2 * rates.integration_hz // rates.traffic_hz + 1  # two traffic steps: renewed every step
        self.episode: Episode | None = None

    def reset(self, *, seed=None, options=None):
        """A new episode of the scenario, its traffic seeded by `seed` (module docstring); (observation, info)."""
        super().reset(seed=seed)
        traffic_seed = seed % 2**31 if seed is not None else int(self.np_random.integers(2**31))
        if self.episode is not None:
            self.episode.close()  # before the next: libsumo runs one simulation at a time
        self.episode = Episode(self.scenario, self.engine_name, traffic_seed)
        self.episode.start()
        return self._observe(), self._info(None, None, {}, self._nearest_gap())

    def step(self, action):
        """One traffic step with the agent's `action`; (observation, reward, terminated, truncated, info)."""
        episode = self.episode
        if episode is None or episode.done:
            raise gym.error.ResetNeeded("the episode has ended (or not begun): call reset()")
        before = episode.ego.state.copy()
        if self.action_type == "meta":
            name = META_ACTIONS[int(action)]
            result = self._meta(int(action))
            episode.step(follow=True, decide=False)
        else:
            name, result = "manual", "taken"
            command = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
            episode.ego.set_plan(manual_plan(episode.ego, command, self.limits, self.plan_rows))
            episode.step(follow=False, decide=False)
        state, road_width = episode.ego.state, self.scenario.road.lanes * self.scenario.road.lane_width_m
        if not episode.done and not (0.0 <= state[Y] <= road_width and abs(state[PSI]) <= math.pi / 2):
            episode.interrupt("the ego left the road or turned across it")
        failed = episode.collided_with is not None or episode.ego.status != Status.RAN or bool(episode.interrupted)
        gap = self._nearest_gap()
        terms = {} if failed else self._reward_terms(before, gap)
        reward = COLLISION_REWARD if failed else sum(terms.values())
        info = self._info(name, result, terms, gap)
        if episode.done:
            info["summary"] = episode.result().summary
        return self._observe(), float(reward), bool(failed), bool(episode.done and not failed), info

    def _meta(self, action: int) -> str:
        """Apply a meta action to the ego's plan before the step; what became of it."""
        episode = self.episode
        ego, now, kind = episode.ego, episode.now, episode.ego.plan.kind
        if action == 0:
            return "taken"
        if action == 3:
            if kind == "brake":
                return "ignored: braking already"
            episode.note(episode.decision.brake(now, ego, episode.hazards()))
            return "taken"
        if kind != "cruise":
            return f"ignored: avoiding is for a cruising ego (plan {kind})"
        side = "left" if action == 1 else "right"
        traffic = episode.engine.traffic()
        outcome = episode.decision.take(now, ego, episode.hazards(), traffic, [side], fallback="shortest")
        if outcome["side"] is None:
            return f"refused: {outcome['refused']}"
        episode.note(dict(outcome))
        return "taken"

    def _observe(self) -> np.ndarray:
        episode = self.episode
        bodies = episode.engine.traffic(within_m=PERCEPTION_M) + episode.hazards()
        return observation(self.scenario, episode.ego, bodies, self.neighbours, self.limits.steer_max_rad)

    def _nearest_gap(self) -> float:
        """Distance [m] from the ego's body to the nearest body (traffic within reach, actors); inf for none."""
        episode = self.episode
        me = ego_body(episode.ego.state, episode.params)
        bodies = episode.engine.traffic(within_m=TRAFFIC_REACH_M) + episode.hazards()
        return min((body_distance(me, body) for body in bodies), default=math.inf)

    def _reward_terms(self, before, gap_m: float) -> dict:
        """The reward's terms for the step that started at state `before` and left the nearest body `gap_m` away."""
        episode, state = self.episode, self.episode.ego.state
        dt = 1.0 / self.scenario.rates.traffic_hz
        progress = min(max(road_velocity(state)[0] / (self.scenario.ego.speed_kmh / 3.6), 0.0), 1.0)
        near = max(1.0 - gap_m / CLEARANCE_MARGIN_M, 0.0)
        # lateral acceleration in the body frame, du/dt + r v, over the step
        lateral = (state[U] - before[U]) / dt + 0.5 * (state[R] * state[V] + before[R] * before[V])
        comfort = min(abs(lateral) / (episode.params.mu * episode.params.g), 1.0)
        return {
            "progress": dt * PROGRESS_PER_S * progress,
            "clearance": -dt * CLEARANCE_PER_S * near,
            "comfort": -dt * COMFORT_PER_S * comfort,
        }

    def _info(self, action: str | None, result: str | None, terms: dict, gap_m: float) -> dict:
        """What the step did and measured (README, "Reinforcement learning: the gymnasium env").

        The step's own keys, then the summary fields marked live (`metrics.summary_fields`: what
        the episode measured so far, under the names summary.json gives them).
        """
        episode, ego = self.episode, self.episode.ego
        return {
            "time_s": episode.now,
            "action": action,
            "action_result": result,
            "plan": ego.plan.kind,
            "crashed": episode.collided_with is not None,
            "speed_mps": float(ego.state[V]),
            "lane": lane_of(ego.state[Y], self.scenario.road.lane_width_m, self.scenario.road.lanes),
            "lateral_error_m": float(ego.state[Y] - ego.plan.state_at(ego.time_s)[Y]),
            "clearance_m": _finite(gap_m),
            "reward_terms": terms,
            **live_values(episode.measured()),
        }

    def render(self):
        """The engine's frame (H, W, 3) uint8 with the runner's video overlay; None without render_mode.

        The episode builds its engine with render=False (it writes no video), which both engines
        allow: they draw the frame from the bodies with our own renderer whenever asked.
        """
        if self.render_mode is None:
            return None
        if self.episode is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        return self.episode.engine.render(self.episode.overlay(self.episode.now))

    def close(self):
        """Release the episode's engine; safe to call twice."""
        if self.episode is not None:
            self.episode.close()
            self.episode = None
