"""One offscreen renderer for every engine: the road, its bodies, the overlay and a strip chart.

Both engines hand `draw_road` the same things in the road frame (the ego's
corners, the traffic's and the actors' bodies, the `Overlay` built by
`scenarios/episode/overlay.py`), so a frame depends on the world only, not on the
engine. highway-env's own viewer is not used: it drew every lane stripe and
every car (a rotated sprite) through per-point Python conversions, 4-5 ms a
frame, and its pixels were read back with `surfarray` (another 3-4 ms).

Layout, top to bottom (`frame_size`):
- a HUD band (time, plan, torques);
- the road view: the camera follows the ego along x (the ego's centre at
  EGO_SCREEN_X of the width, SCALE px/m: the 4.4 m ego is 44 px long, 24 m
  behind it and 72 m ahead are in view); the whole road width is shown, lane
  dashes and distance ticks are fixed to the road, so they move past;
  actors beyond the right edge are flagged there with their distance;
- a strip chart of the recent past (CHART_SPAN_S), one row per channel of
  `Overlay.chart` (lateral error, steering, speed), time grid in road time.
  It scrolls: each frame shifts it by the time elapsed and draws only the
  samples that are new, so its cost does not grow with the window. It is
  redrawn whole when its axes change (`Channel.low/high`) or the samples do
  not continue the ones drawn (another episode).

Frames are read with `pygame.image.tobytes` straight into an (H, W, 3) array
(`surfarray.array3d` and a transpose cost five times more).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pygame

from swerve.scenarios.world.geometry import Body


@dataclasses.dataclass(frozen=True)
class Channel:
    """One strip-chart row: samples in display units on a fixed axis [low, high]."""

    name: str  # "lateral error"
    value: str  # the value now, formatted with its unit ("+1.2 cm")
    values: np.ndarray  # (N,) at `Chart.t`
    low: float
    high: float
    unit: str
    color: tuple
    reference: np.ndarray | None = None  # (N,) drawn thin under the values, or None


@dataclasses.dataclass(frozen=True)
class Chart:
    """The recent past for the strip chart: sample times, channels, plan changes."""

    history: int  # identifies the series the samples continue (one per episode)
    t: np.ndarray  # (N,) increasing sample times [s], at least the last CHART_SPAN_S
    channels: tuple  # of Channel
    markers: tuple = ()  # ((time [s], label), ...): plan changes


@dataclasses.dataclass(frozen=True)
class Overlay:
    """What a frame shows besides the bodies (road frame)."""

    reference_path: np.ndarray  # (K, 2) planned path of the centre of gravity
    driven_path: np.ndarray  # (J, 2) driven path so far
    hud: list  # short items of text, shown side by side in the HUD band
    time_s: float = 0.0  # the time the frame shows [s]: the strip chart's right edge
    chart: Chart | None = None
    cones: np.ndarray | None = None  # (K, 2) cone centres of a track
    cones_hit: np.ndarray | None = None  # (K,) bool: cones the ego has touched (drawn knocked over, in red)


SCALE = 10.0  # pixels per metre
WIDTH = 960
EGO_SCREEN_X = 0.25
HUD_H, SHOULDER_TOP, SHOULDER_BOTTOM = 26, 14, 22  # [px]
CHART_ROWS, CHART_ROW_H, CHART_AXIS_H, CHART_LABEL_W = 3, 56, 14, 170  # [px]
CHART_PX_PER_S = 100
CHART_SPAN_S = (WIDTH - CHART_LABEL_W) / CHART_PX_PER_S  # 7.9 s of the recent past
DASH_M, DASH_PERIOD_M = 3.0, 12.0  # lane dashes: 3 m painted every 12 m

REFERENCE_COLOR, DRIVEN_COLOR = (40, 110, 255), (0, 150, 0)
ACTOR_COLOR, TRAFFIC_COLOR, EGO_COLOR = (230, 40, 40), (100, 200, 255), (50, 200, 0)
ACTOR_OUTLINE, TRAFFIC_OUTLINE, EGO_OUTLINE, GLASS = (120, 10, 10), (20, 70, 110), (10, 80, 0), (35, 40, 50)
HUD_BG, HUD_TEXT = (28, 30, 34), (235, 235, 235)
SHOULDER, ASPHALT, PAINT = (96, 124, 84), (92, 94, 98), (240, 240, 240)
LABEL_BG, LABEL_TEXT, PANEL_BG = (236, 236, 236), (90, 90, 90), (252, 252, 252)
GRID, MARKER = (215, 215, 215), (230, 120, 0)
CONE, CONE_HIT, CONE_PX = (255, 140, 0), (220, 0, 0), 3  # a cone is drawn at least 3 px in radius to be seen


def frame_size(lanes: int, lane_width_m: float) -> tuple[int, int]:
    """(height, width) of the frames of a road of `lanes` lanes `lane_width_m` wide; the height is a multiple of 16."""
    height = HUD_H + SHOULDER_TOP + round(lanes * lane_width_m * SCALE) + SHOULDER_BOTTOM
    height += CHART_ROWS * CHART_ROW_H + CHART_AXIS_H
    return -(-height // 16) * 16, WIDTH


def visible_reach_m() -> float:
    """How far along x from the ego a body's reference point can be and the body still be in view [m]."""
    return max(EGO_SCREEN_X, 1.0 - EGO_SCREEN_X) * WIDTH / SCALE + 10.0


_FONTS: dict = {}
_TEXTS: dict = {}


def _text(string: str, size: int, color) -> pygame.Surface:
    """The rendered text, cached (labels, ticks and axis marks recur)."""
    key = (string, size, color)
    surface = _TEXTS.get(key)
    if surface is None:
        if not pygame.font.get_init():  # never initialised, or quit since (pygame.quit(), as highway-env's viewer does)
            pygame.font.init()
            _FONTS.clear()  # fonts made before are unusable
        font = _FONTS.get(size)
        if font is None:
            font = _FONTS[size] = pygame.font.Font(None, size)
        if len(_TEXTS) > 512:
            _TEXTS.clear()
        surface = _TEXTS[key] = font.render(string, True, color)
    return surface


def _lines(surface, color, points: np.ndarray, width: int) -> None:
    if len(points) > 1:
        pygame.draw.lines(surface, color, False, points.tolist(), width)


def draw_overlay(surface, to_pixel, overlay: Overlay) -> None:
    """The reference path (blue), the driven path (green), a track's cones (orange) and the HUD band of a frame.

    `to_pixel(x, y)` maps arrays of road-frame coordinates to (N, 2) integer pixels.
    """
    for path, color in ((overlay.reference_path, REFERENCE_COLOR), (overlay.driven_path, DRIVEN_COLOR)):
        if len(path) > 1:
            _lines(surface, color, to_pixel(path[:, 0], path[:, 1]), 2)
    if overlay.cones is not None:
        hit = overlay.cones_hit if overlay.cones_hit is not None else np.zeros(len(overlay.cones), dtype=bool)
        for (px, py), knocked in zip(to_pixel(overlay.cones[:, 0], overlay.cones[:, 1]).tolist(), hit):
            if knocked:
                pygame.draw.line(surface, CONE_HIT, (px - 4, py - 4), (px + 4, py + 4), 3)
                pygame.draw.line(surface, CONE_HIT, (px - 4, py + 4), (px + 4, py - 4), 3)
            else:
                pygame.draw.circle(surface, CONE, (px, py), CONE_PX)
    surface.fill(HUD_BG, (0, 0, surface.get_width(), HUD_H))
    if overlay.hud:
        slot = (surface.get_width() - 16) // len(overlay.hud)
        for i, item in enumerate(overlay.hud):
            surface.blit(_text(item, 22, HUD_TEXT), (10 + i * slot, 6))


def _rectangles(x, y, heading, length, width) -> np.ndarray:
    """(N, 4, 2) corners of N rectangles, in the order of `geometry.rectangle`.

    That is front-left, front-right, rear-right, rear-left.
    """
    half_l, half_w = (0.5 * np.asarray(length))[:, None], (0.5 * np.asarray(width))[:, None]
    along, across = np.array([1.0, 1.0, -1.0, -1.0]) * half_l, np.array([1.0, -1.0, -1.0, 1.0]) * half_w
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    return np.stack([x[:, None] + along * c - across * s, y[:, None] + along * s + across * c], axis=-1)


def _glass(pixels: np.ndarray) -> np.ndarray:
    """The windscreen quad inside a body's (4, 2) pixel corners (front-left, front-right, rear-right, rear-left)."""
    front_left, front_right, rear_right, rear_left = pixels
    quad = []
    for along, across in ((0.72, 0.14), (0.72, 0.86), (0.58, 0.86), (0.58, 0.14)):
        rear = rear_right + across * (rear_left - rear_right)
        front = front_right + across * (front_left - front_right)
        quad.append(rear + along * (front - rear))
    return np.rint(quad).astype(int)


class FrameRenderer:
    """Draws the frames of one road (lanes x lane width); keeps the strip chart between frames."""

    def __init__(self, lanes: int, lane_width_m: float):
        self.lanes, self.lane_width = lanes, lane_width_m
        self.road_width = lanes * lane_width_m
        self.height, self.width = frame_size(lanes, lane_width_m)
        self.road_top = HUD_H + SHOULDER_TOP  # pixel row of the road's left edge (y = road width)
        self.road_px = round(self.road_width * SCALE)
        self.chart_h = CHART_ROWS * CHART_ROW_H + CHART_AXIS_H
        self.chart_top = self.height - self.chart_h
        self.plot_w = self.width - CHART_LABEL_W
        self.surface = pygame.Surface((self.width, self.height))
        # the frame is drawn on a 32-bit surface (fast drawing), converted by one blit to a 24-bit one whose
        # bytes are R, G, B row after row: its buffer is the frame (tobytes("RGB") would cost 4 times more)
        self._rgb = pygame.Surface((self.width, self.height), 0, 24, (0xFF, 0xFF00, 0xFF0000, 0))
        self._rgb.fill((1, 2, 3))
        self._rgb_direct = self._rgb.get_pitch() == 3 * self.width and self._rgb.get_buffer().raw[:3] == b"\x01\x02\x03"
        self.plot = pygame.Surface((self.plot_w, self.chart_h))
        self._background = None  # the empty plot for the current axes
        self._row_of: dict = {}  # channel name -> its row
        self._key = None  # what the plot shows: history and axes
        self._now_col = 0  # absolute column (time x CHART_PX_PER_S) of the plot's right edge
        self._last_t = None  # time of the last sample drawn
        self._marker_t = -math.inf  # time of the last marker drawn
        self.full_redraws = 0  # times the strip chart was drawn whole (new series, new axes, a jump in time)

    # ---- road view

    def _to_pixel(self, origin_x: float):
        top = self.road_top + self.road_width * SCALE

        def to_pixel(x, y):
            x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            return np.rint(np.stack([(x - origin_x) * SCALE, top - y * SCALE], axis=-1)).astype(int)

        return to_pixel

    def _draw_road(self, origin_x: float) -> None:
        s, width = self.surface, self.width
        s.fill(SHOULDER, (0, HUD_H, width, self.chart_top - HUD_H))
        s.fill(ASPHALT, (0, self.road_top, width, self.road_px))
        s.fill(PAINT, (0, self.road_top, width, 2))
        s.fill(PAINT, (0, self.road_top + self.road_px - 2, width, 2))
        right_x = origin_x + width / SCALE
        first = math.floor(origin_x / DASH_PERIOD_M)
        last = math.ceil(right_x / DASH_PERIOD_M)
        starts = [round((k * DASH_PERIOD_M - origin_x) * SCALE) for k in range(first, last + 1)]
        dash = round(DASH_M * SCALE)
        for lane in range(1, self.lanes):
            row = self.road_top + round((self.road_width - lane * self.lane_width) * SCALE) - 1
            for start in starts:
                s.fill(PAINT, (start, row, dash, 2))
        bottom = self.road_top + self.road_px + 2
        for k in range(math.ceil(origin_x / 10.0), math.floor(right_x / 10.0) + 1):  # ticks 10 m apart, labels 50 m
            col = round((k * 10.0 - origin_x) * SCALE)
            if k % 5 == 0:
                s.fill(PAINT, (col, bottom, 1, 7))
                s.blit(_text(f"{k * 10} m", 16, PAINT), (col + 3, bottom + 4))
            else:
                s.fill(PAINT, (col, bottom, 1, 3))

    def _draw_bodies(self, bodies, to_pixel, fill, outline, glass: bool) -> None:
        """Bodies as filled rectangles with an outline (and a windscreen), their corners computed in one go."""
        if not bodies:
            return
        x, y, heading, length, width = np.array([(b.x, b.y, b.heading, b.length, b.width) for b in bodies]).T
        corners = _rectangles(x, y, heading, length, width)
        pixels = to_pixel(corners[..., 0], corners[..., 1]).tolist()
        if glass:  # the windscreen: 58-72 % of the length from the rear, 72 % of the width
            c, s = np.cos(heading), np.sin(heading)
            panes = _rectangles(x + 0.15 * length * c, y + 0.15 * length * s, heading, 0.14 * length, 0.72 * width)
            panes = to_pixel(panes[..., 0], panes[..., 1]).tolist()
        surface = self.surface
        for i, points in enumerate(pixels):
            pygame.draw.polygon(surface, fill, points)
            pygame.draw.polygon(surface, outline, points, 1)
            if glass:
                pygame.draw.polygon(surface, GLASS, panes[i])

    def _draw_body(self, pixels: np.ndarray, fill, outline, glass: bool) -> None:
        points = pixels.tolist()
        pygame.draw.polygon(self.surface, fill, points)
        pygame.draw.polygon(self.surface, outline, points, 1)
        if glass:
            pygame.draw.polygon(self.surface, GLASS, _glass(pixels.astype(float)).tolist())

    def _flag_ahead(self, actors, ego_front_x: float, right_x: float, to_pixel) -> None:
        """Actors beyond the right edge: a red mark at the edge in their lane, with the gap from the ego's front."""
        for body in actors:
            rear = body.x - body.length / 2
            if rear <= right_x:
                continue
            row = int(to_pixel(body.x, body.y)[1])
            w = self.width
            pygame.draw.polygon(self.surface, ACTOR_COLOR, [(w - 2, row), (w - 14, row - 8), (w - 14, row + 8)])
            label = _text(f"{rear - ego_front_x:.0f} m ahead", 18, (255, 255, 255))
            box = pygame.Rect(0, 0, label.get_width() + 8, label.get_height() + 4)
            box.midright = (w - 15, row)
            self.surface.fill(ACTOR_COLOR, box)
            self.surface.blit(label, (box.x + 4, box.y + 2))

    # ---- strip chart

    def _plot_background(self, channels) -> pygame.Surface:
        back = pygame.Surface((self.plot_w, self.chart_h))
        back.fill(PANEL_BG)
        for row, channel in enumerate(channels[:CHART_ROWS]):
            if channel.low < 0.0 < channel.high:
                back.fill(GRID, (0, int(self._value_rows(channel, np.zeros(1), row)[0]), self.plot_w, 1))
        for row in range(1, CHART_ROWS + 1):
            back.fill(LABEL_TEXT, (0, row * CHART_ROW_H - 1, self.plot_w, 1))
        back.fill(LABEL_BG, (0, CHART_ROWS * CHART_ROW_H, self.plot_w, CHART_AXIS_H))
        return back

    def _value_rows(self, channel: Channel, values: np.ndarray, row: int | None = None) -> np.ndarray:
        if row is None:
            row = self._row_of[channel.name]
        span = CHART_ROW_H - 8
        fraction = (channel.high - np.clip(values, channel.low, channel.high)) / (channel.high - channel.low)
        return np.rint(row * CHART_ROW_H + 3 + fraction * span).astype(int)

    def _columns(self, t: np.ndarray) -> np.ndarray:
        return self.plot_w - 1 - (self._now_col - np.rint(np.asarray(t) * CHART_PX_PER_S).astype(int))

    def _draw_grid(self, first_col: int) -> None:
        """Second lines and their labels in the plot's columns from `first_col` on."""
        plot = self.plot
        left_t = (self._now_col - (self.plot_w - 1 - first_col)) / CHART_PX_PER_S
        for second in range(max(math.ceil(left_t), 0), math.floor(self._now_col / CHART_PX_PER_S) + 1):
            col = int(self._columns(second))
            plot.fill(GRID, (col, 0, 1, CHART_ROWS * CHART_ROW_H - 1))
            plot.fill(LABEL_TEXT, (col, CHART_ROWS * CHART_ROW_H, 1, 4))
            label = _text(f"{second} s", 15, LABEL_TEXT)
            plot.blit(label, (col - 2 - label.get_width(), CHART_ROWS * CHART_ROW_H + 2))

    def _draw_markers(self, chart: Chart) -> None:
        for time_s, label in chart.markers:
            if time_s <= self._marker_t:
                continue
            col = int(self._columns(time_s))
            self.plot.fill(MARKER, (col, 0, 2, CHART_ROWS * CHART_ROW_H - 1))
            text = _text(label, 16, MARKER)
            self.plot.blit(text, (col - 3 - text.get_width(), 3))
            self._marker_t = time_s

    def _draw_samples(self, chart: Chart, start: int) -> None:
        t = chart.t[start:]
        if t.size < 2:
            return
        cols = self._columns(t)
        for channel in chart.channels[:CHART_ROWS]:
            if channel.reference is not None:
                rows = self._value_rows(channel, channel.reference[start:])
                _lines(self.plot, _light(channel.color), np.stack([cols, rows], 1), 1)
            rows = self._value_rows(channel, channel.values[start:])
            _lines(self.plot, channel.color, np.stack([cols, rows], 1), 2)

    def _draw_chart(self, overlay: Overlay) -> None:
        chart = overlay.chart
        s = self.surface
        s.fill(LABEL_BG, (0, self.chart_top, CHART_LABEL_W, self.chart_h))
        if chart is None:
            self.plot.fill(PANEL_BG)
            self._key = None
        else:
            self._update_plot(chart, overlay.time_s)
            for row, channel in enumerate(chart.channels[:CHART_ROWS]):
                top = self.chart_top + row * CHART_ROW_H
                s.blit(_text(channel.name, 17, LABEL_TEXT), (8, top + 6))
                s.blit(_text(channel.value, 24, channel.color), (8, top + 24))
                for value, y in ((channel.high, top + 2), (channel.low, top + CHART_ROW_H - 14)):
                    label = _text(f"{value + 0.0:g} {channel.unit}", 15, LABEL_TEXT)
                    s.blit(label, (CHART_LABEL_W - 4 - label.get_width(), y))
                s.fill(LABEL_TEXT, (0, top + CHART_ROW_H - 1, CHART_LABEL_W, 1))
        s.blit(_text("time", 15, LABEL_TEXT), (CHART_LABEL_W - 34, self.chart_top + CHART_ROWS * CHART_ROW_H + 2))
        s.blit(self.plot, (CHART_LABEL_W, self.chart_top))

    def _update_plot(self, chart: Chart, time_s: float) -> None:
        key = (chart.history, tuple((c.name, c.low, c.high) for c in chart.channels[:CHART_ROWS]))
        now_col = round(time_s * CHART_PX_PER_S)
        start = None
        if key == self._key and self._last_t is not None and now_col >= self._now_col:
            found = int(np.searchsorted(chart.t, self._last_t - 1e-9))
            continues = found < chart.t.size and abs(chart.t[found] - self._last_t) <= 1e-9
            if continues and now_col - self._now_col < self.plot_w:
                start = found
        if start is None:  # the whole window
            if key != self._key:
                self._row_of = {c.name: row for row, c in enumerate(chart.channels[:CHART_ROWS])}
                self._background = self._plot_background(chart.channels)
            self._key, self._now_col, self._marker_t = key, now_col, -math.inf
            self.full_redraws += 1
            self.plot.blit(self._background, (0, 0))
            self._draw_grid(0)
            self._draw_markers(chart)
            self._draw_samples(chart, 0)
        else:  # scroll, then draw the new columns and the new samples only
            shift = now_col - self._now_col
            if shift:
                self.plot.scroll(-shift, 0)
                first = self.plot_w - shift
                self.plot.blit(self._background, (first, 0), pygame.Rect(first, 0, shift, self.chart_h))
                self._now_col = now_col
                self._draw_grid(first)
            self._draw_markers(chart)
            self._draw_samples(chart, start)
        if chart.t.size:
            self._last_t = float(chart.t[-1])

    # ---- the frame

    def draw(self, ego_corners: np.ndarray, traffic: list[Body], actors: list[Body], overlay: Overlay) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 (read-only) of the road, its bodies, the overlay and the strip chart."""
        origin_x = float(ego_corners[:, 0].mean()) - EGO_SCREEN_X * self.width / SCALE
        to_pixel = self._to_pixel(origin_x)
        self._draw_road(origin_x)
        self._draw_bodies(traffic, to_pixel, TRAFFIC_COLOR, TRAFFIC_OUTLINE, glass=True)
        for body in actors:
            centre = to_pixel(body.x, body.y).tolist()
            pygame.draw.circle(self.surface, ACTOR_COLOR, centre, round(SCALE * body.length), 2)
        self._draw_bodies(actors, to_pixel, ACTOR_COLOR, ACTOR_OUTLINE, glass=False)
        right_x = origin_x + self.width / SCALE
        driven = overlay.driven_path[-MAX_DRIVEN_POINTS:]
        if len(driven):
            driven = driven[(driven[:, 0] >= origin_x - 5.0) & (driven[:, 0] <= right_x + 5.0)]
        draw_overlay(self.surface, to_pixel, dataclasses.replace(overlay, driven_path=driven))
        self._draw_body(to_pixel(ego_corners[:, 0], ego_corners[:, 1]), EGO_COLOR, EGO_OUTLINE, glass=True)
        self._flag_ahead(actors, float(ego_corners[:, 0].max()), right_x, to_pixel)
        self._draw_chart(overlay)
        if self._rgb_direct:
            self._rgb.blit(self.surface, (0, 0))
            data = self._rgb.get_buffer().raw
        else:
            data = pygame.image.tobytes(self.surface, "RGB")
        return np.frombuffer(data, np.uint8).reshape(self.height, self.width, 3)


MAX_DRIVEN_POINTS = 4000  # the driven path's tail that can be in view (at 120 Hz, 33 s: 24 m at 0.7 m/s)


def _light(color) -> tuple:
    return tuple(int(c + 0.6 * (255 - c)) for c in color)


_RENDERERS: dict = {}


def renderer_for(lanes: int, lane_width_m: float) -> FrameRenderer:
    """The renderer of a road, kept between frames (its strip chart draws only what is new)."""
    key = (int(lanes), float(lane_width_m))
    if key not in _RENDERERS:
        _RENDERERS[key] = FrameRenderer(lanes, lane_width_m)
    return _RENDERERS[key]


def draw_road(lanes: int, lane_width_m: float, ego_corners, traffic: list[Body], actors: list[Body], overlay: Overlay):
    """An RGB frame (H, W, 3) of a straight road, its bodies, the overlay and the strip chart (`frame_size`)."""
    return renderer_for(lanes, lane_width_m).draw(np.asarray(ego_corners, dtype=float), traffic, actors, overlay)
