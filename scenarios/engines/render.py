"""Drawing offscreen with pygame: the overlay every engine's frame carries, and our road renderer.

highway-env draws its own road and vehicles; SUMO's GUI cannot run here, so
`draw_road` draws the road and the bodies for it. Both add the same overlay:
the reference path in blue, the driven path in green, the HUD box.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pygame

from ..geometry import Body


@dataclasses.dataclass(frozen=True)
class Overlay:
    """What a frame shows on top of the engine's own drawing (road frame)."""

    reference_path: np.ndarray  # (K, 2) planned path of the centre of gravity
    driven_path: np.ndarray  # (J, 2) driven path so far
    hud: list  # lines of text


REFERENCE_COLOR, DRIVEN_COLOR = (40, 110, 255), (0, 170, 0)


def draw_overlay(surface, to_pixel, overlay) -> None:
    """Reference path, driven path and the HUD box on a pygame surface.

    `to_pixel(x, y)` maps the road frame to the surface's pixels.
    """
    for path, color in ((overlay.reference_path, REFERENCE_COLOR), (overlay.driven_path, DRIVEN_COLOR)):
        if len(path) > 1:
            pygame.draw.lines(surface, color, False, [to_pixel(x, y) for x, y in path], 2)
    if not pygame.font.get_init():
        pygame.font.init()
    font = pygame.font.Font(None, 20)
    box = pygame.Surface((250, 16 * len(overlay.hud) + 8), pygame.SRCALPHA)
    box.fill((255, 255, 255, 200))
    for i, line in enumerate(overlay.hud):
        box.blit(font.render(line, True, (10, 10, 10)), (6, 4 + 16 * i))
    surface.blit(box, (8, 8))


SCREEN = (900, 300)
SCALE = 5.0  # pixels per metre
EGO_SCREEN_X = 0.35
ACTOR_COLOR, TRAFFIC_COLOR, EGO_COLOR = (230, 40, 40), (100, 200, 255), (50, 200, 0)


def visible_reach_m() -> float:
    """How far along x from the ego a body can be and still be on screen [m]."""
    return SCREEN[0] / SCALE


def draw_road(lanes: int, lane_width_m: float, ego_corners, traffic: list[Body], actors: list[Body], overlay: Overlay):
    """An RGB frame (H, W, 3) of a straight road, its bodies and the overlay; the camera follows the ego."""
    surface = pygame.Surface(SCREEN)
    surface.fill((100, 100, 100))
    centre_x = ego_corners[:, 0].mean()
    road_width = lanes * lane_width_m
    origin_x = centre_x - EGO_SCREEN_X * SCREEN[0] / SCALE
    origin_y = road_width / 2 + 0.5 * SCREEN[1] / SCALE

    def to_pixel(x, y):
        return int(round((x - origin_x) * SCALE)), int(round((origin_y - y) * SCALE))

    for i in range(lanes + 1):
        y = i * lane_width_m
        left, right = to_pixel(origin_x, y), to_pixel(origin_x + SCREEN[0] / SCALE, y)
        if i in (0, lanes):
            pygame.draw.line(surface, (255, 255, 255), left, right, 2)
        else:
            for start in range(0, SCREEN[0], 30):
                pygame.draw.line(surface, (255, 255, 255), (start, left[1]), (start + 15, left[1]), 1)
    for body in traffic:
        pygame.draw.polygon(surface, TRAFFIC_COLOR, [to_pixel(*p) for p in body.corners()])
    for body in actors:
        pygame.draw.polygon(surface, ACTOR_COLOR, [to_pixel(*p) for p in body.corners()])
        pygame.draw.circle(surface, ACTOR_COLOR, to_pixel(body.x, body.y), int(SCALE * body.length), 2)
    pygame.draw.polygon(surface, EGO_COLOR, [to_pixel(*p) for p in ego_corners])
    draw_overlay(surface, to_pixel, overlay)
    return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2)))
