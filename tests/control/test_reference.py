"""The open-loop avoidance reference: shooting hits its targets; sides mirror; cache is faithful."""

import dataclasses

import numpy as np
import pytest

from swerve.control import reference as reference_module
from swerve.control.reference import ManeuverSpec, reference_maneuver


def test_paper_reference_ends_six_metres_left_heading_straight(paper_reference):
    end = paper_reference.states[-1]
    assert end[6] == pytest.approx(6.0, abs=1e-5)
    assert end[7] == pytest.approx(0.0, abs=1e-6)
    assert np.all(paper_reference.inputs[:, 1:] == 0.0), "the paper's reference has no wheel torque"
    # Zero torque: the car only loses speed (drag, rolling resistance, tire scrub).
    assert np.all(np.diff(paper_reference.states[:, 0]) <= 1e-12)
    first, second = paper_reference.amplitudes_rad
    assert first > 0 and second > 0, "left first, then right"


def test_right_side_is_the_mirror_image(params, paper_reference):
    right = reference_maneuver(ManeuverSpec(side="right"), params)
    flip = np.array([1, -1, -1, 1, 1, 1, -1, -1])
    np.testing.assert_allclose(right.states, paper_reference.states * flip, atol=1e-9)
    np.testing.assert_allclose(right.amplitudes_rad, -paper_reference.amplitudes_rad, rtol=1e-6)


def test_cached_reference_equals_a_fresh_one(params, tmp_path, monkeypatch):
    monkeypatch.setenv("SWERVE_CACHE_DIR", str(tmp_path))
    spec = ManeuverSpec(speed_kmh=60.0, offset_m=3.5)
    fresh = reference_maneuver(spec, params, use_cache=False)  # computes, and refreshes the entry
    assert len(list(tmp_path.glob("reference-*.npz"))) == 1
    reference_module._BUILT.clear()  # the in-process memo aside: read the disk entry
    cached = reference_maneuver(spec, params)
    np.testing.assert_array_equal(cached.states, fresh.states)


def test_cache_keys_change_with_what_determines_the_result(params):
    from swerve.control import cache
    from swerve.control.design import DEFAULT_DESIGN, PAPER_STRIP_REDUCED

    base = cache.cache_key("design", spec=ManeuverSpec(), params=params, options=DEFAULT_DESIGN)
    assert base == cache.cache_key("design", spec=ManeuverSpec(), params=params, options=DEFAULT_DESIGN)
    assert base != cache.cache_key("design", spec=ManeuverSpec(), params=params.replace(mu=0.9), options=DEFAULT_DESIGN)
    assert base != cache.cache_key("design", spec=ManeuverSpec(), params=params, options=PAPER_STRIP_REDUCED)
    assert base != cache.cache_key("design", spec=ManeuverSpec(side="right"), params=params, options=DEFAULT_DESIGN)


def test_a_damaged_cache_entry_is_recomputed(params, tmp_path, monkeypatch):
    from swerve.control import cache

    monkeypatch.setenv("SWERVE_CACHE_DIR", str(tmp_path))
    spec = ManeuverSpec(speed_kmh=60.0, offset_m=3.5)
    reference_maneuver(spec, params)
    (entry,) = tmp_path.glob("reference-*.npz")
    entry.write_bytes(b"not a zip file")
    assert cache.load(entry.stem) is None
    reference_module._BUILT.clear()
    np.testing.assert_allclose(reference_maneuver(spec, params).states[-1, 6], 3.5, atol=1e-5)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"speed_kmh": 5.0}, "speed_kmh"),
        ({"offset_m": -1.0}, "offset_m"),
        ({"side": "up"}, "side must be one of"),
        ({"shape": "square"}, "shape must be one of"),
    ],
)
def test_bad_specs_are_rejected(changes, message):
    with pytest.raises(ValueError, match=message):
        ManeuverSpec(**changes)


@pytest.mark.parametrize("speed", [5.0, 18.32, 19.44, 27.5, 36.1, 41.7])
def test_the_steady_cruise_is_found_at_any_speed(speed, params):
    # 18.32 m/s once stopped the root finder with "not making good progress" at rounding noise
    from swerve.control.reference import cruise_inputs
    from swerve.vehicle import derivatives

    state, inputs = cruise_inputs(speed, params)
    assert state[0] == speed
    assert np.max(np.abs(derivatives(state, inputs, params)[[0, 3, 4]])) < 1e-6


def test_a_lane_change_that_brakes_slows_the_car_by_its_brake_and_still_reaches_the_offset(params):
    from swerve.control.reference import brake_torques

    coasting = ManeuverSpec(speed_kmh=90.0, offset_m=3.5, start_s=0.0, period_s=2.5, duration_s=4.5, dt_s=1e-3)
    braking = dataclasses.replace(coasting, brake_mps2=3.0)
    slow, free = reference_maneuver(braking, params), reference_maneuver(coasting, params)
    end = int(round(2.5 / 1e-3))
    # the torque m a r_e also spins the wheels down: the body decelerates by a m / (m + 2 I_w / r_e^2), on top of
    # the drag, rolling resistance and cornering drag the coasting lane change loses to as well
    share = params.mass / (params.mass + 2 * params.wheel_inertia / params.wheel_radius**2)
    extra_loss = (free.states[end, 0] - slow.states[end, 0]) / 2.5
    assert extra_loss == pytest.approx(3.0 * share, rel=0.03)
    assert slow.states[-1, 6] == pytest.approx(3.5, abs=1e-5) and slow.states[-1, 7] == pytest.approx(0.0, abs=1e-6)
    front, rear = brake_torques(3.0, params)
    assert front + rear == pytest.approx(-params.mass * 3.0 * params.wheel_radius)
    assert front / rear == pytest.approx(params.lr / params.lf)
    # braking and cornering share the grip: the combined peak exceeds each part
    assert slow.peak_accel_mps2 > max(slow.peak_lateral_accel_mps2, 3.0 * share)
    # it covers a T^2 / 2 less road in the period: the room a braking lane change gains before an obstacle
    assert free.states[end, 5] - slow.states[end, 5] == pytest.approx(3.0 * share * 2.5**2 / 2, rel=0.05)
    mirrored = reference_maneuver(dataclasses.replace(braking, side="right"), params)
    np.testing.assert_allclose(mirrored.states[:, 6], -slow.states[:, 6], atol=1e-7)


def _emergency(period_s, params, speed_kmh=70.0, side="left"):
    spec = ManeuverSpec(
        speed_kmh=speed_kmh,
        offset_m=4.0,
        side=side,
        start_s=0.0,
        period_s=period_s,
        duration_s=period_s + 2.0,
        dt_s=1 / 960,
        shape="emergency",
    )
    return reference_maneuver(spec, params)


def test_the_emergency_lane_change_ramps_at_its_rate_then_holds(params):
    reference = _emergency(1.7, params)
    steer = reference.inputs[:, 0]
    # shot to the offset with a straight heading, as the sine
    assert reference.states[-1, 6] == pytest.approx(4.0, abs=1e-5) and abs(reference.states[-1, 7]) < 1e-6
    rate = np.abs(np.diff(steer)) / reference.spec.dt_s
    assert rate.max() <= reference_module.EMERGENCY_STEER_RATE_RADPS * (1 + 1e-9)
    # the trapezoid holds its amplitude between the ramps: a plateau of steps with no change at all
    first = steer[: int(0.85 / reference.spec.dt_s)]
    assert np.sum(np.isclose(first, first.max(), rtol=0, atol=1e-12)) * reference.spec.dt_s > 0.4
    # the mirror image to the right
    right = _emergency(1.7, params, side="right")
    np.testing.assert_allclose(right.states[:, 6], -reference.states[:, 6], atol=1e-6)


def test_at_the_same_peak_the_emergency_lane_change_reaches_the_obstacle_sooner(params):
    # the needed offset at a stopped car: 0.9 + 1.0 + 0.5 = 2.4 m. A held steering keeps the lateral acceleration
    # near its peak, where a sine only touches it: for the same peak |a| the trapezoid gets there first
    emergency = _emergency(1.7, params)
    target_peak = emergency.peak_accel_mps2

    def sine(period_s):
        spec = ManeuverSpec(speed_kmh=70.0, offset_m=4.0, start_s=0.0, period_s=period_s, duration_s=period_s + 2.0)
        return reference_maneuver(dataclasses.replace(spec, dt_s=1 / 960), params)

    low, high = 1.5, 2.5  # the sine's peak falls as its period grows (about 1 / T^2): bisect to the same peak
    for _ in range(12):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if sine(middle).peak_accel_mps2 > target_peak else (low, middle)
    matched = sine(high)
    assert matched.peak_accel_mps2 <= target_peak
    reach = lambda r: r.t[np.argmax(r.states[:, 6] >= 2.4)]  # noqa: E731
    assert reach(emergency) < reach(matched) - 0.03
