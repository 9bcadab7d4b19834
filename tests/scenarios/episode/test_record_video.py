"""Video: frame size and zoom on both engines, one drawing for both, the strip chart, the HUD's numbers,
the recorder's timing, the summary plot. A few frames each, no whole episodes."""

import re

import imageio.v3 as iio
import numpy as np
import pytest

from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import cruising_ego
from swerve.scenarios.engines import ENGINES
from swerve.scenarios.engines.render import (
    CHART_LABEL_W,
    CHART_PX_PER_S,
    EGO_COLOR,
    EGO_SCREEN_X,
    Channel,
    Chart,
    FrameRenderer,
    Overlay,
    frame_size,
)
from swerve.scenarios.episode.overlay import episode_overlay, signed
from swerve.scenarios.episode.record import VideoRecorder
from swerve.scenarios.episode.summary_plot import event_times, plot_episode
from swerve.scenarios.world.geometry import rectangle
from swerve.vehicle import VehicleParams

NEGATIVE_ZERO = re.compile(r"-0(\.0+)?(?![.\d])")  # "-0", "-0.0", ... but not "-0.05"


@pytest.fixture(scope="module")
def planners():
    """Prepared planners (laws designed once) for the busy road and for the empty one."""
    out = {}
    for name, overrides in (("busy", ["traffic.vehicles=20"]), ("empty", ["traffic.vehicles=0"])):
        spec = load_scenario("highway-obstacle", overrides)
        out[name] = (spec, cruising_ego(spec, VehicleParams(mu=spec.road.mu))[1])
    return out


def _frames(backend, spec, planner, steps, every=1):
    """Frames of the first `steps` traffic steps on `backend`: [(time, frame)], the frame at t = 0 first."""
    ego = planner.new_ego()
    engine = ENGINES.get(backend)(render=True)
    dt = 1.0 / spec.rates.traffic_hz
    try:
        engine.reset(spec, spec.traffic.seed, ego)
        frames = [(0.0, engine.render(episode_overlay(ego, 0.0)))]
        for step in range(1, steps + 1):
            engine.step()
            if step % every == 0 or step == steps:
                frames.append((step * dt, engine.render(episode_overlay(ego, step * dt))))
    finally:
        engine.close()
    return frames, ego


def _ego_extent(frame, chart_top):
    """Length [px] of the ego's colour along the row through its middle, and that row's centre column."""
    mask = np.all(frame[:chart_top] == EGO_COLOR, axis=-1)
    rows = np.flatnonzero(mask.any(axis=1))
    assert rows.size, "the ego's colour is nowhere in the road view"
    cols = np.flatnonzero(mask[rows[rows.size // 2]])
    return cols[-1] - cols[0] + 1, 0.5 * (cols[0] + cols[-1])


@pytest.mark.each_engine("backend")
def test_frames_size_zoom_and_strip_chart(backend, planners):
    spec, planner = planners["busy"]
    frames, ego = _frames(backend, spec, planner, steps=30, every=15)
    height, width = frame_size(spec.road.lanes, spec.road.lane_width_m)
    chart_top = height - FrameRenderer(spec.road.lanes, spec.road.lane_width_m).chart_h
    for _, frame in frames:
        assert frame.shape == (height, width, 3) and frame.dtype == np.uint8
        length, centre = _ego_extent(frame, chart_top)
        assert length >= 40  # the zoom: the 4.4 m car is 44 px, less its outline
        assert abs(length - 10.0 * ego.params.length) <= 3
        assert abs(centre - EGO_SCREEN_X * width) <= 3  # the camera follows the ego
    plot = [frame[chart_top:, CHART_LABEL_W:].astype(int) for _, frame in frames]
    assert np.abs(plot[1] - plot[0]).mean() > 0.5 and np.abs(plot[2] - plot[1]).mean() > 0.5  # it moves on
    # two seconds drawn: the curves (their colours) fill about 2 s x CHART_PX_PER_S columns
    drawn = np.any(np.abs(plot[2] - 252).sum(axis=-1) > 60, axis=0)
    assert drawn.sum() >= 1.5 * CHART_PX_PER_S
    road = [frame[:chart_top].astype(int) for _, frame in frames]
    assert np.abs(road[2] - road[0]).mean() > 0.5  # the traffic and the road marks move past


@pytest.mark.sumo
def test_both_engines_draw_the_same_frame(planners):
    spec, planner = planners["empty"]
    highway, _ = _frames("highway-env", spec, planner, steps=0)
    sumo, _ = _frames("sumo", spec, planner, steps=0)
    assert np.array_equal(highway[0][1], sumo[0][1])


def _synthetic_overlay(now_s, history=1, wide_from_s=None):
    """A chart of three channels sampled at 120 Hz over the last 8 s, axes that widen at `wide_from_s`."""
    t = np.arange(max(0, round((now_s - 8.0) * 120)), round(now_s * 120) + 1) / 120
    half = 2.0 if wide_from_s is None or now_s < wide_from_s else 5.0
    rows = (("one", 1.0, (200, 40, 160)), ("two", 2.0, (220, 110, 0)), ("three", 0.5, (30, 100, 220)))
    channels = tuple(
        Channel(name, f"{signed(np.sin(now_s * k), 2)} u", np.sin(t * k) * k, -half, half, "u", color)
        for name, k, color in rows
    )
    path = np.stack([200.0 + 19.4 * t, np.full_like(t, 6.0)], axis=1)
    ahead = np.stack([np.linspace(path[-1, 0], path[-1, 0] + 60.0, 30), np.full(30, 6.0)], axis=1)
    chart = Chart(history, t, channels, ((2.5, "avoid"),))
    return Overlay(ahead, path, [f"t {now_s:5.2f} s", "plan cruise"], now_s, chart), path[-1]


def _draw(renderer, now_s, **options):
    overlay, (x, y) = _synthetic_overlay(now_s, **options)
    return renderer.draw(rectangle(x - 0.27, y, 0.0, 4.4, 1.8), [], [], overlay)


@pytest.mark.parametrize("wide_from_s", [None, 6.0])
def test_strip_chart_drawn_incrementally_matches_a_whole_drawing(wide_from_s):
    scrolled = FrameRenderer(3, 4.0)
    times = np.round(np.arange(0, 151) / 15, 12)
    for now_s in times:
        last = _draw(scrolled, now_s, wide_from_s=wide_from_s)
    assert scrolled.full_redraws == (1 if wide_from_s is None else 2)  # the first frame, and a change of axes
    whole = _draw(FrameRenderer(3, 4.0), times[-1], wide_from_s=wide_from_s)
    top = scrolled.chart_top
    differ = np.any(last[top:] != whole[top:], axis=-1)
    assert differ.mean() < 0.005  # the same picture, give or take a pixel where segments join


def test_strip_chart_starts_over_for_another_episode():
    renderer = FrameRenderer(3, 4.0)
    for now_s in (1.0, 1.2, 1.4):
        _draw(renderer, now_s)
    again = _draw(renderer, 0.5, history=2)
    assert renderer.full_redraws == 2
    fresh = _draw(FrameRenderer(3, 4.0), 0.5, history=2)
    assert np.array_equal(again, fresh)


def test_no_negative_zero_in_the_hud(planners):
    assert [signed(v) for v in (-0.3, 0.0, -0.0, 0.4, 2.6, -2.6)] == ["0", "0", "0", "0", "+3", "-3"]
    assert [signed(v, 1) for v in (-0.04, 0.04, -0.06, 12.34)] == ["0.0", "0.0", "-0.1", "+12.3"]
    spec, planner = planners["empty"]
    ego = planner.new_ego()
    ego.actuator[:3] = [-1e-6, -0.3, -0.4]  # steering, front and rear torque just below zero
    overlay = episode_overlay(ego, 0.0)
    texts = [*overlay.hud, *(channel.value for channel in overlay.chart.channels)]
    assert not [text for text in texts if NEGATIVE_ZERO.search(text)], texts
    assert "tau_f 0 N m" in overlay.hud and "tau_r 0 N m" in overlay.hud


def test_recorder_writes_real_time_30_fps(tmp_path):
    path = tmp_path / "video.mp4"
    recorder = VideoRecorder(path, 15)
    frame = np.zeros((64, 96, 3), np.uint8)
    for k in range(16):  # 0 .. 1 s at 15 Hz; one array drawn over each time: the recorder keeps its own copy
        frame[:] = 15 * k
        recorder.add(frame, k / 15)
    recorder.close()
    assert recorder.frames_written == 31  # video frames at 0, 1/30, ... 1 s
    video = iio.imread(path, index=None)
    assert video.shape == (31, 64, 96, 3) and iio.immeta(path)["fps"] == 30
    shown = np.round(video.reshape(31, -1).mean(axis=1) / 15)
    assert list(shown) == [j // 2 for j in range(31)]  # each video frame: the latest world frame at or before it


def _record(duration_s=3.0, rate=120):
    t = np.arange(0, duration_s * rate) / rate
    states = np.zeros((t.size, 8))
    states[:, 0], states[:, 5] = 19.4 - 0.5 * t, 200.0 + 19.4 * t  # v, x
    states[:, 6] = 6.0 + 4.0 / (1.0 + np.exp(-4.0 * (t - 1.8)))  # y: a lane change
    reference = states.copy()
    reference[:, 6] += 0.02 * np.sin(3.0 * t)
    commands = np.stack([0.02 * np.sin(2.0 * t), -800.0 * (t > 1.0), -300.0 * (t > 1.0)], axis=1)
    plan = np.where(t < 1.0, "cruise", "avoid")
    return {"t": t, "states": states, "commands": commands, "reference": reference, "plan": plan}


def test_summary_plot_is_written_and_readable(tmp_path):
    summary = {
        "scenario": "highway-obstacle",
        "backend": "sumo",
        "seed": 3,
        "triggered": True,
        "trigger_time_s": 1.0,
        "side": "left",
        "collided": True,
        "collided_with": "obstacle",
        "duration_s": 3.0,
        "spec": {"road": {"lanes": 3, "lane_width_m": 4.0}},
    }
    assert event_times(summary) == {"trigger": 1.0, "collision": 3.0}
    assert event_times({"triggered": False, "trigger_time_s": None, "collided": False, "duration_s": 9.0}) == {}
    path = plot_episode(_record(), summary, tmp_path / "summary.png")
    assert path == tmp_path / "summary.png"
    image = iio.imread(path)
    assert image.ndim == 3 and image.shape[0] >= 800 and image.shape[1] >= 800
    assert image[..., :3].std() > 20  # not blank
    # a record without samples and a summary without events still give a picture
    empty = plot_episode({"t": np.zeros(0)}, {"collided": False}, tmp_path / "empty.png")
    assert iio.imread(empty).shape[0] > 0
