"""The summary plot of an episode (a PNG): the paths, lateral error, steering, speed and torques against time.

`plot_episode(record, summary, path)` takes the episode's record (the dict of
`EgoModel.record()`, or the arrays of episode.npz: t, states, commands,
reference, plan) and its summary (summary.json's fields). It marks the
trigger (`trigger_time_s`) and, for an episode that ended in a collision
(`collided`), the collision: at `collision_time_s` if the summary has it, else
at the end of the record (`duration_s`: an episode stops at its first
collision). Times the plan is not the cruise (avoidance, braking) are shaded.

matplotlib draws through its Agg canvas on a `Figure` of its own: no pyplot,
no global backend switch, nothing left open.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from swerve.vehicle.state import STEER, TAU_F, TAU_R, V, X, Y

TRIGGER_COLOR, COLLISION_COLOR, SHADE_COLOR = "tab:orange", "tab:red", "0.92"
EGO_COLOR, REFERENCE_COLOR = "tab:green", "tab:blue"


def _time(summary: dict, key: str) -> float | None:
    value = summary.get(key)
    if value is None or isinstance(value, bool):
        return None
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def event_times(summary: dict) -> dict[str, float]:
    """{"trigger": t, "collision": t} [s] for the events the summary reports (absent ones left out)."""
    times = {}
    trigger = _time(summary, "trigger_time_s")
    if trigger is not None and summary.get("triggered", True):
        times["trigger"] = trigger
    if summary.get("collided"):
        collision = _time(summary, "collision_time_s")
        collision = _time(summary, "duration_s") if collision is None else collision
        if collision is not None:
            times["collision"] = collision
    return times


def _title(summary: dict) -> str:
    parts = [str(summary.get(key)) for key in ("scenario", "backend") if summary.get(key) is not None]
    if summary.get("seed") is not None:
        parts.append(f"seed {summary['seed']}")
    if summary.get("side"):
        parts.append(f"avoidance: {summary['side']}")
    if summary.get("verdict"):
        parts.append(str(summary["verdict"]))
    elif summary.get("collided"):
        parts.append(f"collided with {summary.get('collided_with') or 'something'}")
    return ", ".join(parts) or "episode"


def _at_least(ax, values: np.ndarray, span: float) -> None:
    """A y range of `span` at least around `values` (no axis blown up from rounding noise), no offset notation."""
    ax.ticklabel_format(axis="y", useOffset=False)
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return
    low, high = float(finite.min()), float(finite.max())
    if high - low < span:
        centre = 0.5 * (low + high)
        ax.set_ylim(centre - 0.5 * span, centre + 0.5 * span)


def _road(summary: dict) -> tuple[int, float] | None:
    """(lanes, lane width) from the resolved spec the summary may carry."""
    road = summary.get("spec", {}).get("road") if isinstance(summary.get("spec"), dict) else None
    try:
        return int(road["lanes"]), float(road["lane_width_m"])
    except (TypeError, KeyError, ValueError):
        return None


def _shade_plans(axes, t: np.ndarray, plan: np.ndarray | None) -> None:
    """Shade the spans where the plan is not the cruise, once per axes."""
    if plan is None or not len(plan):
        return
    active = np.asarray(plan).astype(str) != "cruise"
    edges = np.flatnonzero(np.diff(np.concatenate([[False], active, [False]]).astype(int)))
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    for start, stop in zip(edges[::2], edges[1::2]):
        for ax in axes:
            ax.axvspan(t[start], t[stop - 1] + step, color=SHADE_COLOR, zorder=0, lw=0)


def plot_episode(record: dict, summary: dict, path) -> Path:
    """Write the episode's summary plot as a PNG at `path`; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    t = np.asarray(record.get("t", np.zeros(0)), dtype=float)
    figure = Figure(figsize=(10.0, 12.0), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    figure.suptitle(_title(summary))
    grid = figure.add_gridspec(5, 1, height_ratios=[1.4, 1, 1, 1, 1])
    path_ax = figure.add_subplot(grid[0])
    series = [figure.add_subplot(grid[i]) for i in range(1, 5)]
    for ax in series[1:]:
        ax.sharex(series[0])
    for ax in series[:-1]:
        ax.tick_params(labelbottom=False)
    if t.size == 0:
        for ax in [path_ax, *series]:
            ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes)
        figure.savefig(path, format="png")
        return path

    states, commands, reference = (np.asarray(record[key], dtype=float) for key in ("states", "commands", "reference"))
    events = event_times(summary)

    # paths in the road frame, lane lines when the summary carries the spec
    road = _road(summary)
    if road is not None:
        lanes, width = road
        for i in range(lanes + 1):
            path_ax.axhline(
                i * width,
                color="0.3" if i in (0, lanes) else "0.7",
                lw=1 if i in (0, lanes) else 0.8,
                ls="-" if i in (0, lanes) else "--",
                zorder=0,
            )
    path_ax.plot(states[:, X], states[:, Y], color=EGO_COLOR, lw=2.0, label="ego (centre of gravity)")
    path_ax.plot(reference[:, X], reference[:, Y], color=REFERENCE_COLOR, lw=1.0, ls="--", label="reference")
    for name, color, marker in (("trigger", TRIGGER_COLOR, "o"), ("collision", COLLISION_COLOR, "X")):
        if name in events:
            row = min(int(np.searchsorted(t, events[name])), len(t) - 1)
            label = f"{name} ({events[name]:.2f} s)"
            path_ax.plot(states[row, X], states[row, Y], marker, color=color, ms=9, label=label)
    path_ax.set_xlabel("x along the road [m]")
    path_ax.set_ylabel("y [m]")
    path_ax.set_title("path")
    path_ax.legend(loc="best", fontsize="small")

    lateral, steer, speed = 100.0 * (states[:, Y] - reference[:, Y]), np.degrees(commands[:, STEER]), 3.6 * states[:, V]
    lateral_ax, steer_ax, speed_ax, torque_ax = series
    lateral_ax.plot(t, lateral, color="tab:purple")
    lateral_ax.axhline(0.0, color="0.6", lw=0.8)
    lateral_ax.set_ylabel("lateral error [cm]")
    steer_ax.plot(t, steer, color="tab:orange")
    steer_ax.axhline(0.0, color="0.6", lw=0.8)
    steer_ax.set_ylabel("steering [deg]")
    speed_ax.plot(t, speed, color=EGO_COLOR, lw=2.0, label="ego")
    speed_ax.plot(t, 3.6 * reference[:, V], color=REFERENCE_COLOR, ls="--", lw=1.0, label="reference")
    speed_ax.set_ylabel("speed [km/h]")
    speed_ax.legend(loc="best", fontsize="small")
    torque_ax.plot(t, commands[:, TAU_F], label="front axle")
    torque_ax.plot(t, commands[:, TAU_R], label="rear axle")
    torque_ax.axhline(0.0, color="0.6", lw=0.8)
    torque_ax.set_ylabel("torque [N m]")
    torque_ax.set_xlabel("time [s]")
    torque_ax.legend(loc="best", fontsize="small")
    _at_least(lateral_ax, lateral, 2.0)
    _at_least(steer_ax, steer, 2.0)
    _at_least(speed_ax, np.concatenate([speed, 3.6 * reference[:, V]]), 10.0)
    _at_least(torque_ax, commands[:, [TAU_F, TAU_R]].ravel(), 200.0)
    _shade_plans(series, t, record.get("plan"))
    for name, color in (("trigger", TRIGGER_COLOR), ("collision", COLLISION_COLOR)):
        if name in events:
            for ax in series:
                ax.axvline(events[name], color=color, lw=1.4, ls="--" if name == "trigger" else "-")
            left = name == "collision"  # it is at the end: its label goes left of the line
            lateral_ax.annotate(
                name,
                (events[name], 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(-3 if left else 3, -12),
                textcoords="offset points",
                color=color,
                fontsize="small",
                ha="right" if left else "left",
            )
    for ax in [path_ax, *series]:
        ax.grid(True, color="0.9", lw=0.6)
    end = max(t[-1], events.get("collision", t[-1]))
    series[0].set_xlim(t[0], end + 0.01 * max(end - t[0], 1.0))
    figure.savefig(path, format="png")
    return path
