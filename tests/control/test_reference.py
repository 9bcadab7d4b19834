"""The open-loop avoidance reference: shooting hits its targets; sides mirror; cache is faithful."""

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
    [({"speed_kmh": 5.0}, "speed_kmh"), ({"offset_m": -1.0}, "offset_m"), ({"side": "up"}, "side must be one of")],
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
