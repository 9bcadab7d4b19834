"""The maneuver library: the shipped file is current and covers the scenarios, mirror symmetry, look-ups, storage."""

import json
import math

import clarabel
import numpy as np
import pytest

from swerve.cli import main
from swerve.control import design as design_module
from swerve.control import library as library_module
from swerve.control.controllers.lpv import LpvController
from swerve.control.design import ERROR_STATE_NAMES, design_on_reference, plant_family, torque_split
from swerve.control.library import (
    DEFAULT_PATH,
    DESIGN_TIERS,
    FRICTION_USE,
    LibraryError,
    LibraryGrid,
    ManeuverLibrary,
    build_entry,
    mirror_gain,
    mirror_states,
)
from swerve.control.linearize import linearize
from swerve.control.polytope import TYPICAL_INPUT, TYPICAL_STATE
from swerve.control.reference import reference_maneuver
from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import Planner
from swerve.scenarios.world.loader import library_names
from swerve.vehicle import VehicleParams


@pytest.fixture(scope="module")
def shipped():
    return ManeuverLibrary.load()


def test_the_shipped_library_was_built_for_this_model(shipped):
    # A changed vehicle model must come with a rebuilt library (swerve precompute): else this fails.
    assert shipped.stale_reason() is None


def test_the_shipped_library_lists_what_it_could_not_make(shipped):
    counts = shipped.counts()
    grid = shipped.grid
    coasting = len(grid.speeds_kmh) * len(grid.offsets_m) * len(grid.periods_s)
    braking = len(grid.braking_mps2) * len(grid.speeds_kmh) * len(grid.braking_offsets_m) * len(grid.periods_s)
    emergency = len(grid.speeds_kmh) * len(grid.emergency_offsets_m) * len(grid.emergency_periods_s)
    assert sum(counts.values()) == coasting + braking + emergency
    assert {e.key for e in shipped.entries} == set(grid.points())
    for entry in shipped.entries:
        assert entry.usable == (entry.status == "ok")
        if entry.usable:
            assert np.all(np.isfinite(entry.gain)) and np.all(np.isfinite(entry.amplitudes_rad))
        else:
            assert entry.reason  # never a silent gap


def test_a_lane_change_beyond_the_friction_budget_is_refused_not_designed(shipped):
    # 8 m in 2 s: a sine of lateral acceleration with amplitude 2 pi D / T^2 = 12.6 m/s^2 > 0.8 g.
    entry = shipped.at(70.0, 8.0, 2.0)
    assert entry.status in ("out-of-friction", "no-reference")
    allowed = FRICTION_USE * 1.0 * 9.81
    for e in shipped.entries:
        if e.usable:
            assert e.peak_accel_mps2 <= allowed + 0.01


def test_braking_lane_changes_are_held_and_brake_on_the_friction_circle(shipped, params):
    grid = shipped.grid
    assert grid.braking_mps2 and grid.braking_lanes == (1,)
    usable = [e for e in shipped.entries if e.brake_mps2 and e.usable]
    # the highway speeds, where a lane change that brakes is what the decision falls back on
    for speed in (70.0, 100.0, 130.0):
        assert any(e.speed_kmh == speed for e in usable), f"no braking lane change at {speed:g} km/h"
    for entry in usable:
        reference = shipped.reference(entry, "left", grid.dt_s)
        steering = reference.t < entry.period_s
        # the wheels carry the brake torque m a r_e during the steering, split as the static loads, none after
        total = -params.mass * entry.brake_mps2 * params.wheel_radius
        np.testing.assert_allclose(reference.inputs[steering, 1], total * params.lr / params.wheelbase)
        np.testing.assert_allclose(reference.inputs[steering, 2], total * params.lf / params.wheelbase)
        assert np.all(reference.inputs[~steering, 1:] == 0.0)
        assert reference.states[-1, 6] == pytest.approx(entry.offset_m, abs=1e-5)
        # at least the brake's share of the speed is lost (drag and cornering add to it)
        lost = reference.states[0, 0] - reference.states[int(round(entry.period_s / grid.dt_s)), 0]
        assert lost > 0.9 * entry.brake_mps2 * entry.period_s
    # a car that the brake would stop before the lane change ends has no such entry
    stopped = shipped.at(30.0, 4.0, 3.0, grid.braking_mps2[-1])  # 3 m/s^2 for 3 s: more than 30 km/h
    assert stopped.status == "no-reference" and "stops the car" in stopped.reason


@pytest.mark.parametrize("name", library_names())
def test_the_library_serves_every_library_scenario(shipped, name):
    spec = load_scenario(name)
    params = VehicleParams(mu=spec.road.mu)
    planner = Planner(spec, params, LpvController(), shipped)
    assert planner.use_library, planner.library_use["reason"]
    speed = spec.ego.speed_kmh / 3.6
    for side in planner._possible_sides():
        made = [planner.maneuver(speed, side, period) for period in planner.periods()]  # coasting ones
        assert any(m is not None for m in made), f"{name}: no {side} lane change at {spec.ego.speed_kmh} km/h"


def test_an_entry_rebuilds_from_its_two_amplitudes(shipped):
    entry = shipped.at(70.0, 4.0, 3.0)
    rebuilt = shipped.reference(entry, "left", 1 / 960)
    # the shooting's targets, reached again from the stored amplitudes alone
    assert rebuilt.states[-1, 6] == pytest.approx(4.0, abs=1e-5)
    assert rebuilt.states[-1, 7] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.slow
def test_rebuilding_an_entry_reproduces_the_shipped_one(shipped):
    grid, params = shipped.grid, shipped.params
    fresh = build_entry(grid, params, 70.0, 4.0, 3.0)
    stored = shipped.at(70.0, 4.0, 3.0)
    assert fresh["status"] == stored.status == "ok"
    # the reference: a shooting solved to xtol 1e-12, on the same model (the test above): reproduced to round-off
    np.testing.assert_allclose(fresh["amplitudes_rad"], stored.amplitudes_rad, rtol=1e-8)

    # The gain is not compared entry by entry. CLARABEL (default settings, as `synthesize` calls it first) stops
    # at a relative duality gap of tol_gap_rel = 1e-8 with the LMIs met to tol_feas = 1e-8: that fixes the optimal
    # bound ||R|| to 1e-8 and the constraints, not the minimiser (Q, R). Q enters only the constraints; how far
    # a point at gap eps lies from the optimal set is bounded by c eps^(2^-d) (Sturm's error bound for LMIs), c
    # and the singularity degree d unknown, so no tolerance on K follows from the solver's. It rounds
    # differently on another machine: the rebuilt K differs from the shipped one by 7e-5 (relative, here) to
    # 8e-4 (AMD EPYC). What the solver's tolerance does guarantee is checked instead, on the shipped gain
    # against the problem posed afresh: the LMIs' certificate (every vertex's poles in the strip), the
    # optimal bound, and everything the library accepts a gain by.
    reference = reference_maneuver(grid.maneuver(70.0, 4.0, 3.0), params)  # the one just built (from the cache)
    designs = [design_on_reference(reference, params, tier, check_paper_case=False) for tier in DESIGN_TIERS]
    design = next(d for d in designs if d.report["cache_key"] == fresh["design_key"])  # the tier the entry took
    tier, report = design.options, design.report
    # the shipped gain has the design's structure: no wheel-speed feedback, torque rows in the static-load split
    index = [ERROR_STATE_NAMES.index(name) for name in report["design_states"]]
    split = torque_split(params) if tier.torque == "net" else np.eye(3)
    k_design = np.linalg.lstsq(split, stored.gain[:, index], rcond=None)[0]
    assert np.all(np.delete(stored.gain, index, axis=1) == 0.0)
    np.testing.assert_allclose(split @ k_design, stored.gain[:, index], rtol=0, atol=1e-12 * np.abs(stored.gain).max())
    # D-stability of the fresh polytope: He(A_i Q + B_i R) - 2 b Q <= -STRICTNESS I and the left edge's LMI
    # held (to tol_feas = 1e-8, far inside that margin) for the shipped (Q, R), so its K = R Q^-1 puts
    # every vertex's poles strictly inside the strip, as the fresh one does (a vertex model moves by round-off)
    left, right = report["strip"]
    for gain in (design.arrays["K_design"], k_design):
        real = np.linalg.eigvals(design.arrays["A_vertices"] + design.arrays["B_vertices"] @ gain).real
        assert left < real.min() and real.max() < right, (real.min(), real.max())
    # no larger than the optimum allows: ||K_scaled|| = ||R Q^-1|| <= ||R|| / lambda_min(Q) <= t_shipped /
    # (1 - tol_feas), and t_shipped <= t* (1 + tol_gap_rel) + tol_gap_abs, t* <= the fresh bound
    settings = clarabel.DefaultSettings()
    bound = report["gain_bound_scaled"]
    allowed = (bound * (1 + settings.tol_gap_rel) + settings.tol_gap_abs) / (1 - settings.tol_feas)
    input_scale = TYPICAL_INPUT[: k_design.shape[0]]
    scaled = k_design * TYPICAL_STATE[index][None, :] / input_scale[:, None]
    assert np.linalg.norm(scaled, 2) <= allowed
    # and the library's acceptance of a gain, on the shipped one: the verification on every car of the design's
    # family (with the 50 ms delay), convergence from the speed errors at the grid's margins, the mirror check
    family = plant_family(params, tier)
    linearizations = [linearize(reference, plant, stride=tier.stride) for _, plant in family]
    verification, _ = design_module._verify(reference, family, linearizations, stored.gain, tier)
    assert verification["passed"], verification["failed"]
    margins = [m / 3.6 for m in grid.speed_margins_kmh(70.0)]
    assert library_module._speed_error_check(reference, stored.gain, family, margins) is None
    assert library_module._mirror_check(grid, grid.maneuver(70.0, 4.0, 3.0), reference, stored.gain, params) is None


def test_the_right_lane_change_is_the_mirror_of_the_left(params):
    grid = LibraryGrid()
    left = reference_maneuver(grid.maneuver(90.0, 3.5, 2.5, "left"), params)
    right = reference_maneuver(grid.maneuver(90.0, 3.5, 2.5, "right"), params)
    np.testing.assert_allclose(right.states, mirror_states(left.states), atol=1e-7)
    np.testing.assert_allclose(right.inputs[:, 0], -left.inputs[:, 0], atol=1e-9)


def test_mirroring_a_gain_twice_gives_it_back():
    gain = np.random.default_rng(1).normal(size=(3, 8))
    np.testing.assert_array_equal(mirror_gain(mirror_gain(gain)), gain)
    # steering on lateral states keeps its sign; steering on speed flips
    assert mirror_gain(gain)[0, 6] == gain[0, 6] and mirror_gain(gain)[0, 0] == -gain[0, 0]


def test_look_up_takes_the_nearest_speed_within_half_a_step(shipped):
    assert shipped.entry(73.0 / 3.6, 4.0, 3.0, 1.0).speed_kmh == 70.0
    assert shipped.entry(76.0 / 3.6, 4.0, 3.0, 1.0).speed_kmh == 80.0
    assert shipped.entry(32.0 / 3.6, 3.0, 3.0, 1.0).speed_kmh == 30.0
    assert shipped.entry(20.0 / 3.6, 4.0, 3.0, 1.0) is None  # below the grid by more than half a step
    assert shipped.entry(70.0 / 3.6, 4.4, 3.0, 1.0) is None  # not an offset of the grid
    below, above = shipped.grid.speed_margins_kmh(50.0)
    assert (below, above) == (2.5, 5.0)


def test_a_wet_road_only_gets_maneuvers_within_its_friction(shipped):
    mu = 0.6
    for entry in shipped.entries:
        found = shipped.entry(entry.speed_kmh / 3.6, entry.offset_m, entry.period_s, mu, entry.brake_mps2)
        if found is not None:
            assert found.peak_accel_mps2 <= FRICTION_USE * mu * 9.81
            assert found.mu_low <= mu


def test_a_library_survives_a_save_and_load(shipped, tmp_path):
    path = tmp_path / "copy.npz"
    shipped.save(path)
    copy = ManeuverLibrary.load(path)
    assert copy.identity == shipped.identity
    for a, b in zip(copy.entries, shipped.entries):
        assert (a.key, a.status) == (b.key, b.status)
        np.testing.assert_array_equal(a.gain, b.gain)


def test_a_damaged_library_file_is_named_in_one_line(tmp_path):
    path = tmp_path / "broken.npz"
    path.write_bytes(b"not a library")
    with pytest.raises(LibraryError, match="is not a maneuver library"):
        ManeuverLibrary.load(path)
    with pytest.raises(LibraryError, match="no maneuver library at"):
        ManeuverLibrary.load(tmp_path / "missing.npz")


def _rewritten(source, target, change):
    """The library file `source` copied to `target` with `change(arrays)` applied to its arrays, as a hand
    (or a disk) would: the stored hash left as it was."""
    with np.load(source, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    change(arrays)
    np.savez_compressed(target, **arrays)
    return target


def _first_amplitude_scaled(text: str) -> str:
    document = json.loads(text)
    first = next(row for row in document["entries"] if row["status"] == "ok")
    first["amplitudes_rad"][0] *= 1.01
    return json.dumps(document)


@pytest.mark.parametrize(
    "change",
    [
        lambda a: a.update(gains=np.zeros_like(a["gains"])),
        lambda a: a.update(cruise_gains=a["cruise_gains"] * 1.001),
        lambda a: a.update(meta_json=np.array(_first_amplitude_scaled(str(a["meta_json"])))),
        lambda a: a.pop("content_sha256"),
    ],
    ids=["gains zeroed", "lane keeping scaled", "an amplitude changed", "no hash"],
)
def test_a_library_whose_numbers_were_changed_is_refused_in_one_line(change, tmp_path, capsys):
    path = _rewritten(DEFAULT_PATH, tmp_path / "changed.npz", change)
    with pytest.raises(LibraryError) as refusal:
        ManeuverLibrary.load(path)
    assert "do not match the hash stored with them" in str(refusal.value) and len(str(refusal.value).splitlines()) == 1
    assert main(["library", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err


def test_a_truncated_library_file_is_refused_in_one_line(tmp_path, capsys):
    path = tmp_path / "truncated.npz"
    data = DEFAULT_PATH.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert main(["library", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is not a maneuver library" in err


def test_the_library_command_says_its_numbers_were_checked(shipped, capsys):
    assert main(["library"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert shipped.identity in first and f"match their hash {shipped.content_sha256[:16]}" in first


def test_a_changed_model_makes_the_library_stale(shipped):
    library = ManeuverLibrary(shipped.meta, shipped.entries, shipped.cruise, shipped.probe * (1 + 1e-6))
    assert "changed" in library.stale_reason()


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("speeds_kmh", (5.0,), "speeds_kmh must lie in"),
        ("periods_s", (0.5,), "periods_s must lie in"),
        ("lanes", (4,), "lanes must be whole numbers"),
        ("lane_widths_m", (4.0, 4.0), "repeated"),
        ("speeds_kmh", (math.nan,), "speeds_kmh must lie in"),
        ("braking_mps2", (12.0,), "braking_mps2 must lie in"),
        ("braking_lanes", (3,), "braking_lanes must be among lanes"),
        ("emergency_lanes", (2, 3), "emergency_lanes must be among lanes"),
        ("emergency_periods_s", (0.5,), "emergency_periods_s must lie in"),
        ("lane_widths_m", (5.0,), None),  # allowed alone; with 3 lanes it exceeds 12 m
    ],
)
def test_bad_grids_are_refused_with_the_field_named(field, value, message):
    if message is None:
        with pytest.raises(LibraryError, match="within 12 m"):
            LibraryGrid(**{field: value}, lanes=(3,), braking_lanes=(), emergency_lanes=())
        return
    with pytest.raises(LibraryError, match=message):
        LibraryGrid(**{field: value})


def test_a_build_takes_the_rows_a_library_made_by_the_same_code_and_builds_the_rest(shipped):
    # 70 and 80 km/h keep the speed errors of the shipped grid (half of 10 km/h on each side) and 19-20 m/s the
    # cruise tolerance (0.5 m/s): their 2 s rows are taken; 2.25 s is not in the shipped grid and is built
    grid = LibraryGrid(
        speeds_kmh=(70.0, 80.0),
        lane_widths_m=(4.0,),
        lanes=(1,),
        periods_s=(2.0, 2.25),
        braking_mps2=(),
        emergency_periods_s=(),
        cruise_speeds_mps=(19.0, 20.0),
    )
    built = library_module.build_library(grid, shipped.params, reuse=shipped)
    assert built.meta["reused"] == {"from": shipped.identity, "entries": 2, "cruise": 2}
    for speed in (70.0, 80.0):
        taken, original = built.at(speed, 4.0, 2.0), shipped.at(speed, 4.0, 2.0)
        assert taken.status == original.status == "ok" and np.array_equal(taken.gain, original.gain)
        assert built.at(speed, 4.0, 2.25).status in library_module.STATUSES
    assert [row["speed_mps"] for row in built.cruise] == [19.0, 20.0]
    # another car lends nothing: its rows would differ
    heavier = shipped.params.replace(mass=shipped.params.mass * 1.1)
    assert library_module.reusable_rows(grid, heavier, shipped) == ({}, {})
    # nor does a grid whose speeds change the speed errors an entry is checked from
    coarse = LibraryGrid(
        speeds_kmh=(70.0, 90.0),
        lane_widths_m=(4.0,),
        lanes=(1,),
        periods_s=(2.0,),
        braking_mps2=(),
        emergency_periods_s=(),
    )
    assert library_module.reusable_rows(coarse, shipped.params, shipped)[0] == {}


def test_the_emergency_lane_changes_are_held_verified_and_listed(shipped, capsys):
    grid = shipped.grid
    assert grid.emergency_periods_s and grid.emergency_lanes == (1,)
    for speed in (70.0, 100.0, 130.0):  # highway speeds, where the obstacle is closest to the limit
        held = [shipped.at(speed, 4.0, period, 0.0, "emergency") for period in grid.emergency_periods_s]
        usable = [entry for entry in held if entry.usable]
        assert usable, f"no emergency lane change at {speed:g} km/h"
        for entry in usable:  # within the friction budget, and a gain the design family made
            assert entry.peak_accel_mps2 <= FRICTION_USE * 9.81 + 0.01 and entry.design_key
            assert entry.mu_low in (0.6, 0.8)
    # the entries the friction refuses are kept with their reason, as every other lane change
    refused = [e for e in shipped.entries if e.shape == "emergency" and not e.usable]
    assert refused and all(e.reason for e in refused)
    assert main(["library"]) == 0
    assert "dry road, emergency:" in capsys.readouterr().out
