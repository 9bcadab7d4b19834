"""Campaign files: expansion counts from the file's arithmetic, one-line errors naming the key, identities, sampling."""

import tomllib

import numpy as np
import pytest

from swerve.common import provenance
from swerve.scenarios import load_scenario
from swerve.scenarios.suite.campaign import (
    CAMPAIGNS,
    Campaign,
    CampaignError,
    Sample,
    campaign_from_dict,
    campaign_names,
    load_campaign,
)
from swerve.scenarios.world.loader import LIBRARY


def write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def range_count(table):
    """How many values a { start, stop, step } range holds, counted here from the file, not by the code."""
    return len(np.arange(table["start"], table["stop"] + table["step"] / 2, table["step"]))


def test_the_shipped_campaigns_are_listed_and_found_by_name():
    assert {"smoke", "highway-envelope"} <= set(campaign_names())
    for name in campaign_names():
        assert load_campaign(name).name == name


def test_smoke_expands_to_four_episodes_in_the_documented_order():
    episodes = load_campaign("smoke").episodes()
    assert len(episodes) == 4
    assert [e.axis_values for e in episodes] == [
        {"ego.speed_kmh": 60, "obstacle.distance_m": 50},
        {"ego.speed_kmh": 60, "obstacle.distance_m": 70},
        {"ego.speed_kmh": 80, "obstacle.distance_m": 50},
        {"ego.speed_kmh": 80, "obstacle.distance_m": 70},
    ]
    assert {(e.scenario, e.seed, e.engine, e.controller.name) for e in episodes} == {
        ("highway-obstacle", 0, "highway-env", "lpv")
    }
    assert episodes[1].overrides == ("ego.speed_kmh=60", "obstacle.distance_m=70")
    spec = episodes[3].spec()
    assert (spec.ego.speed_kmh, spec.obstacle.distance_m, spec.controller.kind) == (80.0, 70.0, "lpv")


def test_highway_envelope_count_and_every_episode_resolves():
    data = tomllib.loads((CAMPAIGNS / "highway-envelope.toml").read_text())
    axes = data["axes"]
    speeds, distances = range_count(axes["ego.speed_kmh"]), range_count(axes["obstacle.distance_m"])
    assert (speeds, distances, len(axes["road.mu"])) == (10, 10, 2)
    expected = (
        speeds * distances * len(axes["road.mu"]) * len(data["seeds"]) * len(data["engines"]) * len(data["controllers"])
    )
    assert expected == 800
    campaign = load_campaign("highway-envelope")
    episodes = campaign.episodes()
    assert len(episodes) == campaign.count == expected
    assert {e.engine for e in episodes} == {"highway-env", "sumo"} and {e.seed for e in episodes} == {0, 1}
    speeds_seen = set()
    for episode in episodes:
        spec = load_scenario(episode.scenario, list(episode.overrides))
        assert spec.ego.speed_kmh == episode.axis_values["ego.speed_kmh"]
        assert spec.obstacle.distance_m == episode.axis_values["obstacle.distance_m"]
        assert spec.road.mu == episode.axis_values["road.mu"]
        speeds_seen.add(spec.ego.speed_kmh)
    assert min(speeds_seen) == 40 and max(speeds_seen) == 130


BASE = 'scenarios = ["highway-obstacle"]\n'


@pytest.mark.parametrize(
    "text, key",
    [
        (BASE + "colour = 3", "unknown key colour"),
        ('scenarios = ["no-such-scenario"]', "unknown scenario 'no-such-scenario'"),
        ('scenarios = ["missing.toml"]', "scenarios: file missing.toml does not exist"),
        ("scenarios = []", "scenarios must not be empty"),
        ('description = "x"', "scenarios is missing"),
        (BASE + 'engines = ["carla"]', "engines: unknown engine 'carla'"),
        (BASE + 'controllers = ["pid"]', "controllers: unknown controller 'pid'"),
        (BASE + "engines = []", "engines must not be empty"),
        (BASE + "seeds = []", "seeds must not be empty"),
        (BASE + 'seeds = "4-2"', "seeds must be"),
        (BASE + "seeds = [-1]", "seeds must lie in [0, 2^31)"),
        (BASE + '[axes]\n"ego.colour" = [1]', "axes.ego.colour"),
        (BASE + '[axes]\n"ego.colour" = [1]', "unknown key ego.colour"),
        (BASE + '[axes]\n"ego.speed_kmh" = [70, 500]', "axes.ego.speed_kmh: ego.speed_kmh = 500"),
        (BASE + '[axes]\n"ego.speed_kmh" = [70, 500]', "ego.speed_kmh must lie in [30.0, 130.0], got 500"),
        (BASE + '[axes]\n"ego.speed_kmh" = []', "axes.ego.speed_kmh must not be empty"),
        (BASE + '[axes]\n"ego.speed_kmh" = [70, 70]', "axes.ego.speed_kmh repeats 70"),
        (BASE + '[axes]\n"ego.speed_kmh" = { start = 40, stop = 80, step = 0 }', "axes.ego.speed_kmh.step must be > 0"),
        (
            BASE + '[axes]\n"ego.speed_kmh" = { start = 40, stop = 80, step = -5 }',
            "axes.ego.speed_kmh.step must be > 0",
        ),
        (
            BASE + '[axes]\n"ego.speed_kmh" = { start = 40, stop = 85, step = 10 }',
            "axes.ego.speed_kmh: the range must step",
        ),
        (BASE + '[axes]\n"ego.speed_kmh" = { start = 40, stop = 80 }', "axes.ego.speed_kmh: a range is"),
        (BASE + '[axes]\n"ego.speed_kmh" = 70', "axes.ego.speed_kmh must be a list or a range"),
        (
            BASE + '[axes]\n"controller.kind" = ["lqr"]',
            "axes.controller.kind is not an axis: use the campaign's controllers",
        ),
        (
            BASE + '[axes]\n"ego.lane" = [1, 3]',
            "axes.ego.lane: ego.lane = 3 on scenario highway-obstacle: ego.lane must",
        ),
        (BASE + '[sample]\nmethod = "sobol"', "sample.method must be one of"),
        (BASE + '[sample]\nmethod = "random"\ncount = 0\nseed = 1', "sample.count must be an integer"),
        (
            BASE
            + '[sample]\nmethod = "random"\ncount = 3\nseed = 1\n[sample.axes]\n"road.mu" = { low = 1.0, high = 0.5 }',
            "sample.axes.road.mu: low must be below high",
        ),
        (
            BASE
            + '[sample]\nmethod = "random"\ncount = 3\nseed = 1\n[sample.axes]\n"road.mu" = { low = 0.5, high = 3.0 }',
            "sample.axes.road.mu: road.mu = ",
        ),
        (BASE + '[sample]\nmethod = "random"\ncount = 3\nseed = 1\nshape = 2', "unknown key sample.shape"),
        (
            BASE + 'seeds = "0-9"\n[axes]\n"ego.speed_kmh" = { start = 30, stop = 130, step = 0.01 }',
            "expands to 100010 episodes, more than the 100000 allowed",
        ),
        (BASE + "name = 3", "name must be a string"),
        ("= broken", "not valid TOML"),
        # bounded before anything is made: a range's seeds are counted from its bounds, not listed first
        (BASE + 'seeds = "0-999999"', "the range '0-999999' holds 1000000 seeds, more than the 100000"),
        (BASE + 'seeds = "0-99999999999"', "seeds must lie in [0, 2^31)"),
        (BASE + f"seeds = [{', '.join(map(str, range(50_000)))}, 3]", "seeds repeats 3"),
        (BASE + f'name = "{"n" * 201}"', "name is 201 characters long, at most 200"),
        ('scenarios = ["' + "s" * 5000 + '"]', "longer than the 4096 characters"),
        ("a = " + "[" * 5000 + "]" * 5000, "nested deeper than the TOML reader can follow"),
    ],
)
def test_a_bad_campaign_raises_one_line_naming_the_key(tmp_path, text, key):
    with pytest.raises(CampaignError) as error:
        load_campaign(write(tmp_path, text))
    message = str(error.value)
    assert "\n" not in message and key in message


def test_zero_episodes_is_an_error(monkeypatch):
    # Every list must be non-empty, so no file reaches zero; the guard stands behind those checks.
    monkeypatch.setattr(Campaign, "count", property(lambda self: 0))
    with pytest.raises(CampaignError, match="^the campaign expands to zero episodes$"):
        campaign_from_dict({"scenarios": ["highway-obstacle"]})


def test_unknown_campaign_names_the_shipped_ones():
    with pytest.raises(CampaignError, match="unknown campaign 'nope' .shipped: .*smoke"):
        load_campaign("nope")


def test_combinations_are_checked_with_the_spec_cross_checks(tmp_path):
    # Each value alone is valid; the combination (130 km/h for 60 s on 2 km) is too long for the road.
    path = write(tmp_path, BASE + '[axes]\n"ego.speed_kmh" = [70, 130]\n"duration_s" = [12.0, 60.0]')
    campaign = load_campaign(path)
    expected = r"^axes: ego.speed_kmh = 130, duration_s = 60.0 on scenario highway-obstacle: road.length_m"
    with pytest.raises(CampaignError, match=expected):
        campaign.episodes()


def test_scenario_paths_are_relative_to_the_campaign_file(tmp_path):
    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "mine.toml").write_text((LIBRARY / "highway-obstacle.toml").read_text())
    campaign = load_campaign(write(tmp_path, 'scenarios = ["specs/mine.toml"]\nseeds = "0-2"'))
    episodes = campaign.episodes()
    assert [e.seed for e in episodes] == [0, 1, 2]
    assert episodes[0].scenario == str((tmp_path / "specs" / "mine.toml").resolve())


def test_identities_are_deterministic_and_unique():
    first = [e.identity for e in load_campaign("highway-envelope").episodes()]
    second = [e.identity for e in load_campaign("highway-envelope").episodes()]
    assert first == second
    assert len(set(first)) == len(first)
    assert all(len(i) == 64 and int(i, 16) >= 0 for i in first)


def test_equal_resolved_specs_get_equal_identities(tmp_path):
    (tmp_path / "highway-obstacle.toml").write_text((LIBRARY / "highway-obstacle.toml").read_text())
    plain = load_campaign(write(tmp_path, BASE + "seeds = [0]", "a.toml")).episodes()
    # The same spec by path, with axes at the scenario's own values and the controller it has anyway.
    text = 'scenarios = ["highway-obstacle.toml"]\ncontrollers = ["lpv"]\n'
    text += '[axes]\n"ego.speed_kmh" = [70.0]\n"obstacle.distance_m" = [60]'
    same = load_campaign(write(tmp_path, text, "b.toml")).episodes()
    assert len(plain) == len(same) == 1
    assert plain[0].overrides != same[0].overrides and plain[0].identity == same[0].identity
    other = load_campaign(write(tmp_path, BASE + "seeds = [1]", "c.toml")).episodes()
    lqr = load_campaign(write(tmp_path, BASE + 'controllers = ["lqr"]', "d.toml")).episodes()
    sumo = load_campaign(write(tmp_path, BASE + 'engines = ["sumo"]', "e.toml")).episodes()
    assert len({plain[0].identity, other[0].identity, lqr[0].identity, sumo[0].identity}) == 4


def test_the_identity_changes_with_the_software(monkeypatch):
    before = [e.identity for e in load_campaign("smoke").episodes()]
    real = provenance.software_identity()
    monkeypatch.setattr(provenance, "software_identity", lambda: {**real, "source_sha256": "0" * 64})
    changed = [e.identity for e in load_campaign("smoke").episodes()]
    monkeypatch.setattr(provenance, "software_identity", lambda: {**real, "version": "99.0"})
    version = [e.identity for e in load_campaign("smoke").episodes()]
    assert not set(before) & set(changed) and not set(before) & set(version) and not set(changed) & set(version)


def lhs(count, seed, axes=(("road.mu", 0.6, 1.0), ("ego.speed_kmh", 40.0, 130.0))):
    return Sample("latin-hypercube", count, seed, axes)


@pytest.mark.parametrize("count, seed", [(1, 0), (7, 3), (20, 7), (50, 123)])
def test_latin_hypercube_puts_one_point_in_each_stratum_of_every_axis(count, seed):
    sample = lhs(count, seed)
    points = np.array(sample.points())
    assert points.shape == (count, 2)
    for column, (_, low, high) in enumerate(sample.axes):
        strata = np.floor((points[:, column] - low) / (high - low) * count).astype(int)
        assert sorted(strata) == list(range(count))


def test_samples_are_reproducible_rounded_and_seeded():
    assert lhs(20, 7).points() == lhs(20, 7).points()
    assert lhs(20, 7).points() != lhs(20, 8).points()
    random = Sample("random", 30, 5, (("road.mu", 0.6, 1.0),), decimals=3)
    values = [p[0] for p in random.points()]
    assert values == [p[0] for p in Sample("random", 30, 5, (("road.mu", 0.6, 1.0),), decimals=3).points()]
    assert all(0.6 <= v <= 1.0 and round(v, 3) == v for v in values)
    assert values != [p[0] for p in Sample("random", 30, 6, (("road.mu", 0.6, 1.0),), decimals=3).points()]


def test_a_sampled_campaign_crosses_the_grid_with_the_points(tmp_path):
    text = BASE + (
        'seeds = [0, 1]\n[axes]\n"ego.speed_kmh" = [60, 80]\n'
        '[sample]\nmethod = "latin-hypercube"\ncount = 5\nseed = 7\n'
        '[sample.axes]\n"road.mu" = { low = 0.6, high = 1.0 }\n'
    )
    campaign = load_campaign(write(tmp_path, text))
    episodes = campaign.episodes()
    assert len(episodes) == campaign.count == 2 * 5 * 2
    mus = [e.axis_values["road.mu"] for e in episodes if e.axis_values["ego.speed_kmh"] == 60 and e.seed == 0]
    assert mus == [p[0] for p in campaign.sample.points()]
    assert all(e.spec().road.mu == e.axis_values["road.mu"] for e in episodes)
    assert episodes[0].overrides[1].startswith("road.mu=0.")
