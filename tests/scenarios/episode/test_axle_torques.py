"""No torque fight: in no episode of the library does one axle drive while the other brakes.

The actuator layer sums every command's axle torques into one net torque and
splits it by one rule (`swerve.control.actuators.split_net_torque`: drive on
the front axle, brake by the brake balance). The check here reads the applied
commands of a whole episode, every library scenario on every engine. The
negative control rebuilds, from the default episode's record, the commands the
rule before it would have applied (the feed-forward, a front-only cruise
torque, plus the feedback's net torque shared 0.6 / 0.4 per axle, a rear drive
share moved to the front), and the same check finds the fight that was seen on
main after the lane change (front +30 to +65 N m against rear -15 to -40 N m).
"""

from functools import cache

import numpy as np
import pytest

from swerve.control.reference import cruise_inputs
from swerve.scenarios import library_names, load_scenario
from swerve.scenarios.episode.runner import run_episode
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import V

TOLERANCE_NM = 1e-6
FRONT_SHARE = 1.59 / 2.65  # l_r / L of VehicleParams(): the static load split the net-torque feedback used

#: What differs from the library spec, to keep the run short: dense-following repeats its pattern after 20 s of
#: its 60; iso3888-1 is driven by the time-varying LQR, as one of tests/scenarios/world/test_tracks.py's runs is
#: (the same spec: its design is shared through the session's design cache; the LPV gain's fresh design for that
#: track, minutes on 2 cores, is tested there once).
OVERRIDES = {"dense-following": ["duration_s=20"], "iso3888-1": ["controller.kind=lqr"]}


def opposed_ticks(commands, tolerance_nm=TOLERANCE_NM):
    """Ticks (bool mask) where the front and rear torques of `commands` (N, 3) have opposite signs, both beyond
    `tolerance_nm`: one axle drives while the other brakes."""
    front, rear = commands[:, 1], commands[:, 2]
    return (np.sign(front) * np.sign(rear) < 0) & (np.minimum(np.abs(front), np.abs(rear)) > tolerance_nm)


@cache
def _episode(name, engine):
    result = run_episode(load_scenario(name, OVERRIDES.get(name, [])), engine, video=False)
    return result.summary, result.record


def test_the_check_catches_opposed_torques_and_only_those():
    commands = np.array([[0, 30, -20], [0, -5, 3], [0, 40, 0], [0, -6, -4], [0, 1e-9, -50], [0, 0, 0]], float)
    assert opposed_ticks(commands).tolist() == [True, True, False, False, False, False]


@pytest.mark.slow
@pytest.mark.each_engine("engine")
@pytest.mark.parametrize("name", library_names())
def test_no_library_episode_drives_one_axle_against_the_other(name, engine):
    summary, record = _episode(name, engine)
    assert summary["ego_status"] == "ok" or summary["lost_control"], summary["verdict"]
    commands = record["commands"]
    assert commands.shape[0] > 0 and np.all(np.isfinite(commands))
    fights = opposed_ticks(commands)
    assert not fights.any(), (
        f"front {commands[fights, 1].min():+.1f}..{commands[fights, 1].max():+.1f} N m against rear "
        f"{commands[fights, 2].min():+.1f}..{commands[fights, 2].max():+.1f} N m at "
        f"{record['t'][fights][0]:.2f}-{record['t'][fights][-1]:.2f} s"
    )
    assert np.all(commands[:, 2] <= 0.0)  # the rear axle only brakes


def old_rule_commands(record, params):
    """The axle torques the rule before the net split would have applied for the same net torques as `record`'s,
    on its cruise ticks (a bool mask and an (N, 3) array; elsewhere the commands as recorded).

    Its feed-forward on a cruise plan: the steady cruise torque at the reference speed (rounded to 0.1 m/s, as the
    planner solves it) on the front axle, plus m a r_e for the reference's acceleration a, on the front axle when
    speeding up, shared 0.6 / 0.4 when slowing down. Its feedback: the rest of the net torque, shared 0.6 / 0.4,
    added axle by axle; a rear drive share then went to the front axle.
    """
    t, speeds, commands = record["t"], record["reference"][:, V], record["commands"]
    cruising = record["plan"] == "cruise"
    accel = np.gradient(speeds, t)
    trims = {speed: cruise_inputs(speed, params)[1][1] for speed in np.unique(np.round(speeds[cruising], 1))}
    old = commands.copy()
    for k in np.flatnonzero(cruising):
        front_ff = trims[round(float(speeds[k]), 1)]
        extra = params.mass * accel[k] * params.wheel_radius
        share = 1.0 if extra > 0 else FRONT_SHARE
        front_ff, rear_ff = front_ff + share * extra, (1.0 - share) * extra
        feedback = commands[k, 1] + commands[k, 2] - front_ff - rear_ff
        front, rear = front_ff + FRONT_SHARE * feedback, rear_ff + (1.0 - FRONT_SHARE) * feedback
        if rear > 0.0:
            front, rear = front + rear, 0.0
        old[k, 1:] = front, rear
    return cruising, old


@pytest.mark.slow
def test_the_rule_before_the_net_split_would_have_fought_in_the_default_episode():
    summary, record = _episode("highway-obstacle", "highway-env")
    assert summary["passed"] and summary["triggered"], summary["verdict"]
    cruising, old = old_rule_commands(record, VehicleParams())
    assert cruising.sum() > 0.5 * cruising.size and not opposed_ticks(record["commands"]).any()
    fights = opposed_ticks(old)
    tick_s = float(np.median(np.diff(record["t"])))
    assert fights.sum() * tick_s > 1.0  # seconds of it
    assert record["t"][fights].min() > summary["trigger_time_s"]  # after the lane change: cruising at 70 km/h
    assert old[fights, 2].min() < -10.0 and old[fights, 1].max() > 10.0  # tens of N m, not rounding
