"""Whole episodes on highway-env: avoidance outcomes, negative control, determinism, video."""

import json

import imageio.v3 as iio
import numpy as np
import pytest

from swerve.cli import main
from swerve.scenarios import load_scenario
from swerve.scenarios.episode.runner import TIMING_FIELDS, run_episode


def _run(name, overrides=(), seed=None, out=None, video=False):
    return run_episode(load_scenario(name, list(overrides)), seed=seed, out_dir=out, video=video).summary


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lpv_avoids_the_obstacle_in_traffic(seed):
    summary = _run("highway-obstacle", seed=seed)
    assert summary["triggered"] and summary["side"] in ("left", "right")
    assert not summary["collided"] and not summary["offroad"] and not summary["diverged"]
    assert summary["min_clearance_obstacle_m"] > 0.3
    assert summary["max_lateral_error_m"] < 0.10
    assert summary["final_lane"] != 1  # it ended in the lane beside the obstacle's
    # 60 m ahead at 70 km/h is far beyond the point-mass limit (about 13.2 m, tests/scenarios/world/test_feasibility.py)
    assert summary["limit"]["applicable"] and summary["limit_margin_m"] > 40.0
    assert summary["limit_verdict"].startswith(f"avoided {summary['limit_margin_m']:.1f} m from the limit")


def test_without_avoidance_the_car_hits_the_obstacle():
    summary = _run("highway-obstacle", ["controller.kind=none"])
    assert not summary["triggered"]
    assert summary["collided"] and summary["collided_with"] == "obstacle"
    assert summary["limit_verdict"].startswith("hit although")  # avoidable: the limit is 40 m and more closer


def test_inside_the_limit_every_controller_hits():
    # 12 m ahead at 70 km/h: inside the point-mass bound (13.2 m), whatever the controller does
    summary = _run("highway-obstacle", ["obstacle.distance_m=12", "traffic.vehicles=0"])
    assert summary["limit_margin_m"] < 0 and summary["collided"]
    assert summary["limit_verdict"].endswith("no controller could avoid it")


def test_near_the_limit_the_emergency_lane_change_keeps_the_margin_the_sharpest_sine_does_not():
    # 18 m at 70 km/h on a free road, 4.8 m beyond the point-mass limit (13.2 m): the trapezoid steering reaches
    # the 2.4 m offset at the stopped car sooner than any sine within the friction budget (docs/model-notes.md M29)
    summary = _run("highway-obstacle", ["obstacle.distance_m=18", "traffic.vehicles=0"])
    assert summary["passed"] and summary["lane_change_shape"] == "emergency", summary["verdict"]
    assert summary["min_clearance_obstacle_m"] >= 0.5
    # the negative control: the sharpest sine the library holds for it (1.75 s), forced, passes closer than 0.5 m
    forced = _run("highway-obstacle", ["obstacle.distance_m=18", "traffic.vehicles=0", "avoidance.period_s=1.75"])
    assert forced["lane_change_shape"] == "sine" and forced["min_clearance_obstacle_m"] < 0.5
    assert forced["limit_verdict"].startswith("missed it by")


def test_dense_traffic_blocks_the_left_lane():
    summary = _run("highway-obstacle-dense")
    assert summary["side"] in ("right", "brake")
    assert not summary["collided"]


def test_forced_side_into_the_escort_collides_or_is_refused():
    # Negative control for the side choice: forcing the blocked left lane must not be "safe".
    summary = _run(
        "highway-obstacle-dense", ["avoidance.side=left", "avoidance.min_gap_m=0", "avoidance.recheck=false"]
    )
    assert summary["side"] == "left"
    assert summary["collided"] and summary["collided_with"] == "vehicle"


def test_the_recheck_aborts_a_lane_change_into_the_escort():
    summary = _run("highway-obstacle-dense", ["avoidance.side=left", "avoidance.min_gap_m=0"])
    assert summary["side"] == "left" and summary["aborted_at_s"] is not None
    assert summary["collided_with"] != "vehicle"


def test_paper_maneuver_tracks_the_reference():
    summary = _run("paper-maneuver")
    assert summary["triggered"] and summary["side"] == "left"
    assert not summary["collided"] and not summary["diverged"]
    assert summary["final_lane"] == 2  # 6 m = two 3 m lanes to the left
    assert summary["max_lateral_error_m"] < 0.05


@pytest.mark.slow
def test_same_seed_same_summary():
    first, second = _run("highway-obstacle", seed=3), _run("highway-obstacle", seed=3)
    [d.pop(k) for d in (first, second) for k in TIMING_FIELDS]
    assert first == second
    other = _run("highway-obstacle", seed=4)
    other.pop("seed"), first.pop("seed")
    assert other["min_clearance_traffic_m"] != first["min_clearance_traffic_m"]  # the traffic is another


def test_the_ttc_rule_fires_at_its_threshold():
    # The stopped car appears 60 m ahead at 2 s; at 70 km/h the TTC falls to 2.6 s 0.51 s later,
    # and the rule is checked at 15 Hz.
    summary = _run("highway-obstacle", ["traffic.vehicles=0"])
    expected = 2.0 + (60.0 - 70 / 3.6 * 2.6) / (70 / 3.6)
    assert expected <= summary["trigger_time_s"] < expected + 1 / 15 + 1e-9
    assert summary["ttc_at_trigger_s"] <= 2.6


def test_reaction_delay_counts_from_the_rule():
    plain = _run("highway-obstacle", ["traffic.vehicles=0"])
    delayed = _run("highway-obstacle", ["traffic.vehicles=0", "avoidance.reaction_s=0.4"])
    assert delayed["trigger_time_s"] == pytest.approx(plain["trigger_time_s"] + 0.4, abs=1 / 15 + 1e-9)
    assert delayed["min_clearance_obstacle_m"] < plain["min_clearance_obstacle_m"]


def test_an_obstacle_in_another_lane_is_left_alone():
    summary = _run("highway-obstacle", ["traffic.vehicles=0", "obstacle.lane=0"])
    assert not summary["triggered"] and not summary["collided"]
    assert summary["final_lane"] == 1


def test_the_obstacle_lane_is_never_the_target():
    # Obstacles in the ego's lane and, 60 m on, beside it on the left: the maneuver must go right.
    summary = _run("highway-obstacle", ["traffic.vehicles=0", "traffic.free_lane=none"])
    assert summary["side"] == "left"  # baseline: left is preferred on a tie
    from swerve.scenarios.drive.decision import choose_side
    from swerve.scenarios.world.geometry import Body as Other

    spec = load_scenario("highway-obstacle", ["traffic.vehicles=0"])
    blocker = Other(x=260.0, y=10.0, speed=0.0, length=5.0, width=2.0)  # lane 2, ahead
    assert choose_side(spec, 200.0, 19.4, 4.4, 1, [blocker], 5.0) == "right"


def test_debris_and_braking_when_boxed_in():
    debris = _run("highway-obstacle", ["obstacle.kind=debris", "traffic.vehicles=0"])
    assert debris["triggered"] and not debris["collided"]
    boxed = _run("highway-obstacle-dense", ["avoidance.side=auto", "traffic.beside=left", "avoidance.min_gap_m=200"])
    assert boxed["side"] == "brake" and not boxed["collided"]
    assert boxed["final_speed_kmh"] < 0.1  # at rest: 0.0002 km/h (0.34 while the anti-lock released below 0.8 m/s)


def test_episode_files_and_video(tmp_path, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the caller's driver must not blank the video
    summary = _run("highway-obstacle", ["duration_s=4"], out=tmp_path, video=True)
    stored = json.loads((tmp_path / "summary.json").read_text())
    required = """scenario backend seed controller collided collided_with offroad diverged triggered trigger_time_s side
        ttc_at_trigger_s min_clearance_obstacle_m max_lateral_error_m rms_lateral_error_m max_abs_steer_rad
        max_abs_torque_nm peak_lateral_accel_mps2 duration_s wall_time_s video""".split()
    assert set(required) <= set(stored) and stored["scenario"] == "highway-obstacle"
    with np.load(tmp_path / "episode.npz", allow_pickle=False) as record:
        assert record["states"].shape[1] == 8 and record["t"].size == record["commands"].shape[0]
        assert "trigger" in str(record["events"])
    reader = iio.imiter(tmp_path / "episode.mp4")
    frames = np.array([frame for frame in reader])
    meta = iio.immeta(tmp_path / "episode.mp4")
    assert meta["fps"] == 30
    assert abs(frames.shape[0] / 30 - summary["duration_s"]) <= 2 / 30
    assert frames.std() > 10  # not blank
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1  # the picture moves


def test_run_cli_bad_input_is_one_line(capsys):
    assert main(["run", "highway-obstacle", "--set", "road.lanes=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "road.lanes must lie in [2, 6]" in err[0]
    assert main(["run", "no-such-scenario"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_run_cli_writes_outputs(tmp_path, capsys):
    assert main(["run", "paper-maneuver", "--out", str(tmp_path), "--no-video"]) == 0
    out = capsys.readouterr().out
    assert "no collision" in out and str(tmp_path / "summary.json") in out
    assert not (tmp_path / "episode.mp4").exists()


def test_the_runner_decides_in_the_traffic_step_the_obstacle_appears():
    # what the physical limit assumes (no detection latency, docs/feasibility.md): the trigger's time is the
    # obstacle's appearance, and the gap it saw is the whole distance (the time to collision D / v)
    summary = _run("highway-obstacle", ["obstacle.distance_m=40", "traffic.vehicles=0"])
    assert summary["trigger_time_s"] == pytest.approx(2.0)
    assert summary["ttc_at_trigger_s"] == pytest.approx(40.0 / (70 / 3.6), rel=1e-3)
