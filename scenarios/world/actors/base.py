"""What every actor does: appear when its spec says, be put into the engine, be tracked every step.

The runner owns the actors. Each traffic step it asks every actor that has not
appeared yet whether it appears now (`due`), places it (`appear`), lets each
one act (`act`, where a behaviour sends its commands to the engine), and after
the engine's step reads every actor's body back from the engine (`observe`), so
that trigger, side choice, clearances and collisions see where it really is.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import ClassVar

from swerve.vehicle import VehicleParams

from swerve.vehicle.state import V

from swerve.scenarios.world.geometry import Body, front_x, lane_centre


@dataclasses.dataclass(frozen=True)
class World:
    """What an actor may look at when it acts: the ego's state (8,) and the other actors' bodies by name."""

    ego_state: object
    params: VehicleParams
    actors: dict


class Actor(abc.ABC):
    """One road user of the scenario, from its `ActorSpec`.

    Attributes
    ----------
    name : str
        The engine's identifier ("actor0", "actor1", ... in spec order).
    kind : str
        Its registry name.
    length_m, width_m : float
        Its body's size [m].
    body : Body or None
        Where it was at the last observation; None before it appears.
    """

    kind: ClassVar[str]
    length_m: ClassVar[float]
    width_m: ClassVar[float]

    def __init__(self, spec, index: int, scenario):
        self.spec = spec
        self.name = f"actor{index}"
        self.lane = scenario.actor_lane(spec)
        self.lane_y = lane_centre(self.lane, scenario.road.lane_width_m)
        self.body: Body | None = None

    @property
    def appeared(self) -> bool:
        return self.body is not None

    def due(self, now_s: float) -> bool:
        """True at the first traffic step at or after the spec's `appear_s`."""
        return not self.appeared and now_s >= self.spec.appear_s - 1e-9

    def placement(self, ego_state, params: VehicleParams) -> Body:
        """Where it appears: `distance_m` (or `ttc_s` times the ego's speed) ahead of the ego's front, in its lane."""
        gap = self.spec.ttc_s * ego_state[V] if self.spec.ttc_s > 0 else self.spec.distance_m
        x = front_x(ego_state, params) + gap + self.length_m / 2
        return Body(x, self.lane_y, 0.0, self.length_m, self.width_m)

    def appear(self, engine, ego_state, params: VehicleParams) -> Body:
        """Put it into the engine at its placement; returns its body."""
        self.body = self.placement(ego_state, params)
        engine.add_actor(self.name, self.kind, self.body)
        return self.body

    def act(self, now_s: float, engine, world: "World | None" = None) -> None:
        """Send this step's commands to the engine (a static actor sends none); `world` is what it may look at."""

    def observe(self, engine) -> None:
        """Read its body back from the engine after a step."""
        if self.appeared:
            self.body = engine.actor_body(self.name)
