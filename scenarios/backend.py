"""The engine-neutral interface between the scenario runner and a traffic engine.

Everything crossing it is in the road frame of `scenarios.ego` (x along the
road, y to the left from the right edge, lane 0 the rightmost). A backend owns
the traffic; the ego's dynamics stay ours (`EgoModel`), and a backend only
advances them at its traffic step and shows the result to its traffic.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .spec import ScenarioSpec

if TYPE_CHECKING:  # the ego module draws its body with rectangle() below
    from .ego import EgoModel


class BackendError(RuntimeError):
    """The traffic engine failed; the message is one line. The runner records it as the outcome."""


@dataclasses.dataclass(frozen=True)
class Other:
    """Another road user in the road frame: centre x, y [m], speed along x [m/s], size [m], heading [rad]."""

    x: float
    y: float
    speed: float
    length: float
    width: float
    heading: float = 0.0

    def corners(self) -> np.ndarray:
        return rectangle(self.x, self.y, self.heading, self.length, self.width)


def rectangle(x, y, heading, length, width) -> np.ndarray:
    """(4, 2) corners of a body centred at (x, y)."""
    c, s = np.cos(heading), np.sin(heading)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [length / 2, width / 2]
    return np.array([x, y]) + half @ np.array([[c, s], [-s, c]])


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex polygons."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))):
            return False
    return True


def _points_to_edges(points: np.ndarray, poly: np.ndarray) -> float:
    start = poly
    edge = np.roll(poly, -1, axis=0) - poly
    rel = points[:, None, :] - start[None, :, :]
    t = np.clip(np.einsum("pkd,kd->pk", rel, edge) / np.einsum("kd,kd->k", edge, edge), 0.0, 1.0)
    nearest = start[None] + t[..., None] * edge[None]
    return float(np.sqrt(((points[:, None, :] - nearest) ** 2).sum(-1)).min())


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (vertices in order); 0 if they overlap."""
    if polygons_overlap(a, b):
        return 0.0
    return min(_points_to_edges(a, b), _points_to_edges(b, a))


@dataclasses.dataclass(frozen=True)
class Overlay:
    """What a frame shows on top of the engine's own drawing (road frame)."""

    reference_path: np.ndarray  # (K, 2) planned path of the centre of gravity
    driven_path: np.ndarray  # (J, 2) driven path so far
    hud: list  # lines of text


class Backend(Protocol):
    """One traffic engine. A scenario runs on any backend through these calls only."""

    name: str

    def reset(self, spec: ScenarioSpec, seed: int, ego: "EgoModel") -> None:
        """Build road and traffic for `spec`, seeded, and place `ego` (its state is in the road frame)."""

    def add_obstacle(self, x: float, lane: int, kind: str) -> Other:
        """Put a stopped car or debris centred at road position x in `lane`; returns it."""

    def step(self) -> None:
        """Advance the world one traffic step; the ego advances by its own fine steps within it."""

    def others(self, within_m: float = float("inf")) -> list[Other]:
        """The traffic vehicles (not the obstacle), those within `within_m` of the ego along x if given."""

    def obstacle_corners(self) -> list[np.ndarray]:
        """(4, 2) corners of each obstacle, where the engine has them."""

    def collision(self) -> str | None:
        """What the ego has hit since reset: "obstacle", "vehicle" or None."""

    def render(self, overlay: Overlay) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of the current state with the overlay."""

    def close(self) -> None:
        """Release the engine."""


def make_backend(name: str, render: bool) -> Backend:
    """A backend by name ("highway-env" or "sumo")."""
    if name == "highway-env":
        from .highway import HighwayEnvBackend

        return HighwayEnvBackend(render=render)
    if name == "sumo":
        from .sumo import SumoBackend

        return SumoBackend(render=render)
    raise ValueError(f"unknown backend {name!r} (available: {', '.join(BACKENDS)})")


BACKENDS = ("highway-env", "sumo")
