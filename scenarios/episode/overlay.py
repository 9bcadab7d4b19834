"""What a video frame shows besides the bodies: the plan ahead, the path behind, a HUD and the strip chart.

The strip chart's series come from the ego's log (one entry per control tick:
time, state, command, reference state, plan kind). The log is read
incrementally: each frame converts only the entries added since the last one
into growing arrays kept per ego (`_History`), so a frame's cost does not grow
with the episode. The axes of the chart only widen during an episode, in
1-2-5 steps, so the renderer redraws the chart whole only when they do.
"""

from __future__ import annotations

import itertools
import math
import weakref

import numpy as np

from swerve.scenarios.drive.ego import EgoModel
from swerve.scenarios.engines.render import CHART_SPAN_S, Channel, Chart, Overlay
from swerve.vehicle.state import STEER, TAU_F, TAU_R, V, X, Y

PATH_POINTS = 60  # points of the reference path drawn ahead
LATERAL_COLOR, STEER_COLOR, SPEED_COLOR = (200, 40, 160), (220, 110, 0), (30, 100, 220)


def signed(value: float, decimals: int = 0) -> str:
    """`value` rounded to `decimals` with its sign, but zero (also a small negative value) as a plain "0"."""
    text = f"{value:+.{decimals}f}"
    return text[1:] if float(text) == 0.0 else text


def _nice(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k that is at least x > 0."""
    base = 10.0 ** math.floor(math.log10(x))
    return next(m * base for m in (1, 2, 5, 10) if m * base >= x * (1 - 1e-12))


def symmetric_axis(extreme: float, minimum: float) -> tuple[float, float]:
    """(-h, h) with h a 1-2-5 number above `extreme` (the largest |value|), at least `minimum`."""
    half = _nice(max(1.1 * extreme, minimum))
    return -half, half


def covering_axis(low: float, high: float, min_span: float) -> tuple[float, float]:
    """An axis over [low, high] on a 1-2-5 step, `min_span` wide at least, not below 0 for values that are not."""
    step = _nice(max(high - low, min_span) / 2)
    margin = 0.02 * min_span
    axis_low, axis_high = math.floor((low - margin) / step) * step, math.ceil((high + margin) / step) * step
    if low >= 0.0:
        axis_low = max(axis_low, 0.0)
    if axis_high - axis_low < min_span:
        pad = math.ceil((min_span - (axis_high - axis_low)) / 2 / step) * step
        axis_low, axis_high = axis_low - pad, axis_high + pad
    return axis_low, axis_high


_SERIAL = itertools.count(1)
LATERAL_CM, STEER_DEG, SPEED_KMH, REF_SPEED_KMH, POS_X, POS_Y, TIME = range(7)


class _History:
    """An ego's log as growing columns.

    Lateral error [cm], steering [deg], speed and reference speed [km/h], x, y [m], t [s].
    """

    def __init__(self):
        self.serial = next(_SERIAL)
        self.read = 0  # log entries converted
        self.columns = np.empty((7, 1024))
        self.markers: list = []  # (t, plan kind) where the plan kind changes
        self.kind = None
        self.lateral_max = self.steer_max = 0.0
        self.speed_range = (math.inf, -math.inf)

    def update(self, ego: EgoModel) -> None:
        new = ego.log_since(self.read)
        if not new:
            return
        count, n = len(new), self.read
        if n + count > self.columns.shape[1]:
            grown = np.empty((7, max(2 * self.columns.shape[1], n + count)))
            grown[:, :n] = self.columns[:, :n]
            self.columns = grown  # frames made before keep their views of the old arrays
        t = np.fromiter((entry[0] for entry in new), float, count)
        states = np.array([entry[1] for entry in new])
        references = np.array([entry[3] for entry in new])
        block = self.columns[:, n : n + count]
        block[TIME] = t
        block[LATERAL_CM] = 100.0 * (states[:, Y] - references[:, Y])
        block[STEER_DEG] = np.degrees([entry[2][STEER] for entry in new])
        block[SPEED_KMH] = 3.6 * states[:, V]
        block[REF_SPEED_KMH] = 3.6 * references[:, V]
        block[POS_X], block[POS_Y] = states[:, X], states[:, Y]
        for time_s, entry in zip(t, new):
            if entry[4] != self.kind:
                if self.kind is not None:
                    self.markers.append((float(time_s), entry[4]))
                self.kind = entry[4]
        self.read = n + count
        self.lateral_max = max(self.lateral_max, float(np.abs(block[LATERAL_CM]).max()))
        self.steer_max = max(self.steer_max, float(np.abs(block[STEER_DEG]).max()))
        speeds = block[[SPEED_KMH, REF_SPEED_KMH]]
        low, high = self.speed_range
        self.speed_range = (min(low, float(speeds.min())), max(high, float(speeds.max())))

    def chart(self, now_s: float, values_now: tuple[str, str, str], speed_now_kmh: float) -> Chart:
        n = self.read
        t = self.columns[TIME, :n]
        first = int(np.searchsorted(t, now_s - CHART_SPAN_S - 0.5))
        window = self.columns[:, first:n]
        lateral, steer, speed = values_now
        speed_range = (min(self.speed_range[0], speed_now_kmh), max(self.speed_range[1], speed_now_kmh))
        channels = (
            Channel(
                "lateral error",
                lateral,
                window[LATERAL_CM],
                *symmetric_axis(self.lateral_max, 1.0),
                "cm",
                LATERAL_COLOR,
            ),
            Channel("steering", steer, window[STEER_DEG], *symmetric_axis(self.steer_max, 1.0), "deg", STEER_COLOR),
            Channel(
                "speed, reference",
                speed,
                window[SPEED_KMH],
                *covering_axis(*speed_range, 10.0),
                "km/h",
                SPEED_COLOR,
                reference=window[REF_SPEED_KMH],
            ),
        )
        markers = tuple(m for m in self.markers if m[0] >= now_s - CHART_SPAN_S - 0.5)
        return Chart(self.serial, window[TIME], channels, markers)


_HISTORIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # ego -> _History


def episode_overlay(ego: EgoModel, now_s: float) -> Overlay:
    """The reference path from now on, the driven path so far, the HUD and the strip chart's recent past."""
    history = _HISTORIES.get(ego)
    if history is None or history.read > ego.log_length:
        history = _HISTORIES[ego] = _History()
    history.update(ego)
    plan = ego.plan
    row = max(ego.plan_row(), 0)
    reference = plan.states[row :: max(1, len(plan.states) // PATH_POINTS)][:, [X, Y]]
    state, command = ego.state, ego.actuator
    lateral_error = state[Y] - plan.state_at(ego.time_s)[Y]
    hud = [
        f"t {now_s:5.2f} s",
        f"plan {plan.kind}",
        f"tau_f {signed(command[TAU_F])} N m",
        f"tau_r {signed(command[TAU_R])} N m",
    ]
    values_now = (
        f"{signed(lateral_error * 100.0, 1)} cm",
        f"{signed(np.degrees(command[STEER]), 2)} deg",
        f"{state[V] * 3.6:z.1f} km/h",
    )
    n = history.read
    driven = history.columns[POS_X : POS_Y + 1, :n].T  # a view: (n, 2)
    return Overlay(reference, driven, hud, float(now_s), history.chart(now_s, values_now, float(state[V] * 3.6)))
