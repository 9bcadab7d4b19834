"""`swerve report DIR`: the static HTML page and its figures from a hand-built results.sqlite."""

import json
import math
import sqlite3
import statistics
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import pytest

from swerve.cli import main
from swerve.scenarios.suite import results
from swerve.scenarios.suite.report import (
    MAX_LIMIT_LINES,
    boundary_segments,
    heat_grid,
    limit_lines,
    limit_position,
    load,
    margin_counts,
    names_obstacle_distance,
    success_rate,
    write_report,
)

SCHEMA = """
CREATE TABLE campaign(key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE episodes(identity TEXT PRIMARY KEY, position INTEGER, scenario TEXT, engine TEXT, controller TEXT,
    seed INTEGER, overrides TEXT, axes TEXT, status TEXT, attempts INTEGER, passed INTEGER, verdict TEXT,
    feasible INTEGER, feasibility TEXT, summary TEXT, replay TEXT, artefacts TEXT, wall_time_s REAL, finished_at TEXT);
"""


def build(
    folder: Path,
    axes=("ego.speed_kmh", "obstacle.distance_m"),
    controllers=("lpv", "lqr"),
    values=(60, 80, 100),
    summary_extra=None,
):
    """A campaign over `axes` x `values` x `controllers`; returns the rows as dicts (what the test expects).

    `values`: the values of every axis, or a dict of them per axis. `summary_extra(row)`: keys added to the
    summary of each episode that ran (its limit), stored in the row as "extra".
    """
    folder.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(folder / "results.sqlite")
    db.executescript(SCHEMA)
    per_axis = values if isinstance(values, dict) else {key: values for key in axes}
    grid = [{}]
    for key in axes:
        grid = [{**g, key: v} for g in grid for v in per_axis[key]]
    rows = []
    for controller in controllers:
        for g in grid:
            n = len(rows)
            speed, speeds = g[axes[0]], per_axis[axes[0]]
            infeasible = speed == speeds[-1] and (len(axes) < 2 or g[axes[1]] == per_axis[axes[1]][0])  # a corner
            feasible = None if n % 7 == 3 else (0 if infeasible else 1)
            status = "error" if n == 5 else "done"
            passed = (
                None
                if status == "error"
                else int(not infeasible and not (controller == "lqr" and speed == speeds[1]) and n % 5 != 4)
            )
            clearance = 0.0 if passed == 0 else 0.2 + 0.1 * n
            overrides = [f"{k}={v}" for k, v in g.items()] + [f"controller.kind={controller}"]
            replay = f"swerve run --scenario cut-in --engine highway-env --seed {n} " + " ".join(
                f"--set {o}" for o in overrides
            )
            rows.append(
                dict(
                    identity=f"id{n:03d}",
                    position=n,
                    scenario="cut-in",
                    engine="highway-env",
                    controller=controller,
                    seed=n,
                    overrides=overrides,
                    axes=g,
                    status=status,
                    passed=passed,
                    feasible=feasible,
                    clearance=clearance,
                    replay=replay + " <&>",
                    artefacts=None,
                )
            )
    rows[0]["artefacts"] = "episodes/id000"  # the one with a video
    rows[1]["artefacts"] = "episodes/id001"  # a folder without one
    (folder / "episodes/id000").mkdir(parents=True)
    (folder / "episodes/id000/episode.mp4").write_bytes(b"")
    (folder / "episodes/id001").mkdir(parents=True)
    meta = {
        "name": "grid <test>",
        "file": "campaigns/grid.yaml",
        "episodes": str(len(rows) + 2),
        "software": json.dumps({"swerve": "0.1.0", "source_sha256": "abc123"}),
        "axes": json.dumps(list(axes)),
    }
    db.executemany("INSERT INTO campaign VALUES (?, ?)", meta.items())
    for r in rows:
        r["extra"] = summary_extra(r) if summary_extra is not None and r["status"] != "error" else {}
        summary = (
            None
            if r["status"] == "error"
            else json.dumps(
                {
                    "min_clearance_obstacle_m": r["clearance"],
                    "min_clearance_traffic_m": 3.0,
                    "max_lateral_error_m": 0.05 + 0.01 * r["position"],
                    "rms_lateral_error_m": 0.02,
                    "collided": r["passed"] == 0,
                    **r["extra"],
                }
            )
        )
        db.execute(
            "INSERT INTO episodes VALUES "
            "(?, ?, ?, ?, ?, ?, ?, ?, ?, 1, ?, ?, ?, ?, ?, ?, ?, 1.5, '2026-01-01T00:00:00')",
            (
                r["identity"],
                r["position"],
                r["scenario"],
                r["engine"],
                r["controller"],
                r["seed"],
                json.dumps(r["overrides"]),
                json.dumps(r["axes"]),
                r["status"],
                r["passed"],
                "collided" if r["passed"] == 0 else "avoided",
                r["feasible"],
                json.dumps({"feasible": r["feasible"]}),
                summary,
                r["replay"],
                r["artefacts"],
            ),
        )
    db.commit()
    db.close()
    return rows


class Page(HTMLParser):
    """Collects the tags, the links, the text of elements with an id, and the rows of the tables."""

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.links, self.images, self.ids, self.rows, self.codes = [], [], [], {}, [], []
        self._capture = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs["src"])
        if tag == "a":
            self.links.append(attrs["href"])
        if tag in self.VOID:
            return
        self.stack.append(tag)
        if "id" in attrs:
            self._capture.append((attrs["id"], len(self.stack), []))
        if tag == "tr":
            self.rows.append((attrs.get("class"), []))
        if tag == "code":
            self.codes.append("")

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes <{self.stack[-1] if self.stack else None}>"
        while self._capture and self._capture[-1][1] == len(self.stack):
            name, _, text = self._capture.pop()
            self.ids[name] = "".join(text)
        self.stack.pop()

    def handle_data(self, data):
        for _, _, text in self._capture:
            text.append(data)
        if self.rows and "tr" in self.stack:
            self.rows[-1][1].append(data)
        if self.stack and self.stack[-1] == "code":
            self.codes[-1] += data


def parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    assert page.stack == [], page.stack
    return page


def rate_text(rows, feasible_only=False):
    done = [r for r in rows if r["passed"] is not None and (not feasible_only or r["feasible"] == 1)]
    passed = sum(r["passed"] for r in done)
    return f"{passed}/{len(done)} ({100.0 * passed / len(done):.1f} %)"


def test_the_report_shows_the_rates_figures_worst_cases_and_links(tmp_path, capsys):
    rows = build(tmp_path / "camp")
    assert main(["report", str(tmp_path / "camp")]) == 0
    index = Path(capsys.readouterr().out.strip())
    assert index == tmp_path / "camp" / "report" / "index.html"
    page = parse(index)
    # every figure and link is a relative path that exists
    assert {"controllers.png", "axis-0.png", "axis-1.png", "heatmap.png", "distributions.png"} <= set(page.images)
    for ref in page.images + page.links:
        assert not ref.startswith(("/", "http:", "https:", "file:")), ref
        assert (index.parent / unquote(ref)).is_file(), ref
    assert page.links == ["../episodes/id000/episode.mp4"]  # only the folder that holds a video gets a link
    text = index.read_text()
    assert "<script" not in text and "http" not in text
    # the rates printed are the ones the rows give
    assert page.ids["rate-all"] == rate_text(rows)
    assert page.ids["rate-feasible"] == rate_text(rows, feasible_only=True)
    assert page.ids["errors"] == "1"
    assert page.ids["stored"] == f"{len(rows)} / {len(rows) + 2}"
    assert page.ids["not-applicable"] == str(sum(r["feasible"] is None and r["passed"] is not None for r in rows))
    controllers = [cells for kind, cells in page.rows if kind == "controller"]
    assert len(controllers) == 2
    for cells, name in zip(controllers, ("lpv", "lqr")):
        mine = [r for r in rows if r["controller"] == name]
        assert cells[0] == name and rate_text(mine) in cells and rate_text(mine, True) in cells
    # worst cases: the failures first, feasible ones before the others, each with its replay command (escaped)
    worst = [cells for kind, cells in page.rows if kind == "worst"]
    failed = [r for r in rows if r["passed"] == 0]
    assert len(worst) == min(20, len([r for r in rows if r["passed"] is not None]))
    assert [("failed" in cells) for cells in worst[: len(failed)]] == [True] * len(failed)
    assert "failed" not in worst[len(failed)]
    feasibility = [cells[cells.index("failed") + 1] for cells in worst[: len(failed)]]
    assert feasibility == sorted(feasibility, key=["yes", "n/a", "no"].index) and feasibility[0] == "yes"
    by_seed = {str(r["seed"]): r for r in rows}
    for cells in worst:
        assert by_seed[cells[4]]["replay"] in cells  # the exact command, "<&>" unescaped back by the parser
    assert "&lt;&amp;&gt;" in text and "grid &lt;test&gt;" in text
    assert not any(unquote(link).startswith("../episodes/id001") for link in page.links)
    assert "no-heat-map" not in page.ids


def test_a_single_axis_campaign_gets_a_note_instead_of_a_heat_map(tmp_path):
    build(tmp_path / "one", axes=("ego.speed_kmh",), controllers=("lpv",))
    index = write_report(tmp_path / "one")
    page = parse(index)
    assert "heatmap.png" not in page.images and "controllers.png" not in page.images
    assert "needs two" in page.ids["no-heat-map"]
    assert not (index.parent / "heatmap.png").exists()


def test_chosen_axes_and_the_feasibility_boundary(tmp_path):
    axes = ("ego.speed_kmh", "obstacle.distance_m", "traffic.density")
    build(tmp_path / "three", axes=axes, controllers=("lpv",), values=(1, 2))
    assert write_report(tmp_path / "three", axes=("traffic.density", "ego.speed_kmh")).is_file()
    campaign = load(tmp_path / "three")
    xs, ys, rate, feasible = heat_grid(campaign.episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert xs == ["1", "2"] and ys == ["1", "2"]
    assert feasible[0, 1] == 0.0 and feasible[1, 1] == 1.0 and feasible[0, 0] == 1.0  # the corner cell is infeasible
    assert sorted(boundary_segments(feasible)) == [((0.5, -0.5), (0.5, 0.5)), ((0.5, 0.5), (1.5, 0.5))]
    assert rate[0, 1] == 0.0
    assert success_rate(campaign.episodes).counted == sum(e.done for e in campaign.episodes)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["report", "{tmp}/nothing"], "no results.sqlite"),
        (["report", "{tmp}/camp", "--axes", "ego.speed_kmh,weather"], "'weather' is not an axis"),
        (["report", "{tmp}/camp", "--axes", "ego.speed_kmh"], "--axes"),
        (["report", "{tmp}/camp", "--axes", "ego.speed_kmh,ego.speed_kmh"], "--axes"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, tmp_path, capsys):
    build(tmp_path / "camp")
    (tmp_path / "nothing").mkdir()
    assert main([arg.replace("{tmp}", str(tmp_path)) for arg in argv]) == 2
    captured = capsys.readouterr()
    assert fragment in captured.err and len(captured.err.strip().splitlines()) == 1 and captured.out == ""
    assert not (tmp_path / "camp" / "report" / "index.html").exists()


def test_the_report_leaves_nothing_beside_the_database_it_reads(tmp_path):
    build(tmp_path / "camp")
    database = tmp_path / "camp" / "results.sqlite"
    writer = sqlite3.connect(database)
    writer.execute("PRAGMA journal_mode=WAL")  # as a sweep's store (results.open_db) keeps it
    writer.close()  # the last connection: SQLite removes its -wal and -shm
    assert sorted(p.name for p in database.parent.iterdir()) == ["episodes", "results.sqlite"]
    before = database.read_bytes()
    write_report(tmp_path / "camp")
    assert sorted(p.name for p in database.parent.iterdir()) == ["episodes", "report", "results.sqlite"]
    assert database.read_bytes() == before


def test_the_report_reads_what_a_live_sweep_committed(tmp_path):
    rows = build(tmp_path / "camp")
    live = results.open_db(tmp_path / "camp" / "results.sqlite")  # a sweep still writing: its WAL is open
    try:
        live.execute("UPDATE episodes SET verdict = 'committed while live' WHERE position = 0")
        assert (tmp_path / "camp" / "results.sqlite-wal").exists()
        campaign = load(tmp_path / "camp")
        assert len(campaign.episodes) == len(rows)
        assert [e.verdict for e in campaign.episodes if e.position == 0] == ["committed while live"]
    finally:
        live.close()


# The limit: lines on the heat map, the margins' counts, the worst cases' margin

DISTANCES = (30, 40, 60)  # uneven steps: the interpolation between ticks is not a plain rescaling
LIMITS = {(60, 1.0): 25.0, (60, 0.7): 35.0, (80, 1.0): 45.0, (80, 0.7): 65.0}  # [m] per (speed, mu), made up


def limit_summary(limit_m, gap_m):
    """The summary keys `physical_limit` writes, for a limit of `limit_m` at the gap `gap_m`."""
    return {
        "limit": {"applicable": True, "reason": "made up", "gap_m": gap_m, "distance_m": limit_m, "way": "braking"},
        "limit_margin_m": gap_m - limit_m,
    }


def with_mu(row):
    axes = row["axes"]
    return limit_summary(LIMITS[(axes["ego.speed_kmh"], axes["road.mu"])], float(axes["obstacle.distance_m"]))


MU_CAMPAIGN = dict(
    axes=("ego.speed_kmh", "obstacle.distance_m", "road.mu"),
    controllers=("lpv",),
    values={"ego.speed_kmh": (60, 80), "obstacle.distance_m": DISTANCES, "road.mu": (1.0, 0.7)},
    summary_extra=with_mu,
)


@pytest.mark.parametrize(
    "key, names_it",
    [
        ("obstacle.distance_m", True),
        ("actors.0.distance_m", True),
        ("actors.00.distance_m", True),  # the loader reads the index as a number
        ("actors.1.distance_m", False),  # another actor, not the first obstacle
        ("obstacle.speed_kmh", False),
        ("ego.speed_kmh", False),
    ],
)
def test_the_obstacle_distance_is_recognised_in_both_spellings(key, names_it):
    assert names_obstacle_distance(key) is names_it


def test_a_limit_lies_between_the_ticks_around_it_linearly():
    # by hand: 35 m is half-way from 30 (tick 0) to 40 (tick 1); 45 m a quarter of the way from 40 to 60
    assert limit_position(35.0, DISTANCES) == 0.5
    assert limit_position(45.0, DISTANCES) == 1.25
    assert limit_position(30.0, DISTANCES) == 0.0 and limit_position(60.0, DISTANCES) == 2.0
    assert limit_position(29.9, DISTANCES) == -math.inf and limit_position(60.1, DISTANCES) == math.inf
    assert math.isnan(limit_position(math.nan, DISTANCES))
    assert limit_position(50.0, (50,)) == 0.0 and limit_position(49.0, (50,)) == -math.inf


def test_the_limit_line_is_drawn_per_friction_when_friction_changes_it(tmp_path):
    build(tmp_path / "mu", **MU_CAMPAIGN)
    episodes = load(tmp_path / "mu").episodes
    overlay = limit_lines(episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert overlay.distance_axis == 1 and overlay.split_by == ("road.mu",) and not overlay.spread
    assert overlay.left_out == 0 and overlay.note == ""
    assert [line.label for line in overlay.lines] == [
        "limit (point mass), road.mu=0.7",
        "limit (point mass), road.mu=1.0",
    ]
    low, dry = overlay.lines
    # speeds 60, 80 in order; by hand from LIMITS and DISTANCES
    assert low.distances_m == (35.0, 65.0) and low.positions == (0.5, math.inf)
    assert dry.distances_m == (25.0, 45.0) and dry.positions == (-math.inf, 1.25)
    # the distance on x: the same positions, now across the rows
    swapped = limit_lines(episodes, ("obstacle.distance_m", "ego.speed_kmh"))
    assert swapped.distance_axis == 0 and [line.positions for line in swapped.lines] == [low.positions, dry.positions]
    # with mu on the heat map, the speed is what remains to change the limit: a line per speed, over mu 0.7, 1.0
    per_mu = limit_lines(episodes, ("road.mu", "obstacle.distance_m"))
    assert per_mu.split_by == ("ego.speed_kmh",) and not per_mu.spread
    assert [line.distances_m for line in per_mu.lines] == [(35.0, 25.0), (65.0, 45.0)]

    index = write_report(tmp_path / "mu")
    page = parse(index)
    assert "heatmap.png" in page.images and "no-limit-line" not in page.ids
    assert "One line per value of road.mu, which changes the limit." in page.ids["limit-line"]
    assert "the least obstacle.distance_m" in page.ids["limit-line"]


def test_the_least_and_the_greatest_limit_when_no_axis_explains_them(tmp_path):
    def by_controller(row):  # the controller is no axis: nothing in the axes tells the two limits apart
        limit = 35.0 if row["controller"] == "lpv" else 50.0
        return limit_summary(limit, float(row["axes"]["obstacle.distance_m"]))

    build(
        tmp_path / "two",
        controllers=("lpv", "lqr"),
        values={"ego.speed_kmh": (60, 80), "obstacle.distance_m": DISTANCES},
        summary_extra=by_controller,
    )
    episodes = load(tmp_path / "two").episodes
    overlay = limit_lines(episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert overlay.spread and [line.label for line in overlay.lines] == [
        "limit (point mass), least",
        "limit (point mass), greatest",
    ]
    assert [line.positions for line in overlay.lines] == [(0.5, 0.5), (1.5, 1.5)]  # 35 m: 0.5; 50 m: 1 + 10/20
    one = limit_lines([e for e in episodes if e.controller == "lqr"], ("ego.speed_kmh", "obstacle.distance_m"))
    assert not one.spread and one.lines[0].positions == (1.5, 1.5)  # a controller's own panel: one line
    assert "the least and the greatest" in parse(write_report(tmp_path / "two")).ids["limit-line"]


def test_more_groups_than_lines_draw_the_least_and_the_greatest(tmp_path):
    frictions = (1.0, 0.9, 0.8, 0.7, 0.6)
    assert len(frictions) > MAX_LIMIT_LINES

    def by_mu(row):
        return limit_summary(20.0 / row["axes"]["road.mu"], float(row["axes"]["obstacle.distance_m"]))

    build(
        tmp_path / "many",
        axes=("ego.speed_kmh", "obstacle.distance_m", "road.mu"),
        controllers=("lpv",),
        values={"ego.speed_kmh": (60, 80), "obstacle.distance_m": DISTANCES, "road.mu": frictions},
        summary_extra=by_mu,
    )
    overlay = limit_lines(load(tmp_path / "many").episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert overlay.spread and [line.distances_m for line in overlay.lines] == [(20.0, 20.0), (20.0 / 0.6,) * 2]


def test_episodes_whose_gap_is_not_their_distance_are_left_out(tmp_path):
    def placed_by_time(row):  # the gap of an obstacle placed by its time to collision, not its distance_m
        return limit_summary(35.0, 44.4)

    build(tmp_path / "ttc", controllers=("lpv",), values=(30, 40, 60), summary_extra=placed_by_time)
    episodes = load(tmp_path / "ttc").episodes
    overlay = limit_lines(episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert overlay.lines == () and overlay.left_out == sum(e.done for e in episodes)
    assert "is not their obstacle.distance_m" in overlay.note
    assert "no limit line" in parse(write_report(tmp_path / "ttc")).ids["no-limit-line"]


def test_the_margins_are_counted_on_either_side_of_the_limit(tmp_path):
    def margin(row):  # -2 .. 2 m by position, 0 among them (inside); every sixth one without a limit
        n = row["position"]
        if n % 6 == 0:
            return {"limit": {"applicable": False, "reason": "a cut-in"}, "limit_margin_m": None}
        return limit_summary(40.0, 40.0 + (n % 5 - 2))

    rows = build(tmp_path / "margins", summary_extra=margin)
    ran = [r for r in rows if r["passed"] is not None]
    with_margin = [(r["passed"], r["extra"]["limit_margin_m"]) for r in ran if r["extra"]["limit_margin_m"] is not None]
    expected = {
        "failed-beyond": sum(not p and m > 0 for p, m in with_margin),
        "failed-inside": sum(not p and m <= 0 for p, m in with_margin),
        "passed-beyond": sum(p and m > 0 for p, m in with_margin),
        "passed-inside": sum(p and m <= 0 for p, m in with_margin),
    }
    assert min(expected.values()) > 0  # the rows reach every cell of the table
    counts = margin_counts(load(tmp_path / "margins").episodes)
    assert (counts.failed_beyond, counts.failed_inside, counts.passed_beyond, counts.passed_inside) == tuple(
        expected.values()
    )
    assert counts.without == len(ran) - len(with_margin)
    assert counts.passed_median_m == statistics.median(m for p, m in with_margin if p)
    assert counts.failed_median_m == statistics.median(m for p, m in with_margin if not p)

    index = write_report(tmp_path / "margins")
    page = parse(index)
    assert "margins.png" in page.images and (index.parent / "margins.png").is_file()
    for key, count in expected.items():
        assert page.ids[key] == str(count)
    assert page.ids["passed-median"] == f"{statistics.median(m for p, m in with_margin if p):.1f} m"
    assert page.ids["failed-median"] == f"{statistics.median(m for p, m in with_margin if not p):.1f} m"
    # a pass inside the limit is flagged, in red
    assert f"{expected['passed-inside']} episodes passed inside the limit" in page.ids["passed-inside-alarm"]
    assert f'<td id="passed-inside" class="alarm">{expected["passed-inside"]}</td>' in index.read_text()
    assert "not physics'" in index.read_text()
    # the worst cases give each one's margin
    header = next(cells for kind, cells in page.rows if kind is None and "margin to the limit" in cells)
    column = header.index("margin to the limit")
    by_seed = {str(r["seed"]): r for r in rows}
    worst = [cells for kind, cells in page.rows if kind == "worst"]
    assert worst
    for cells in worst:
        margin_m = by_seed[cells[4]]["extra"]["limit_margin_m"]
        assert cells[column] == ("-" if margin_m is None else f"{margin_m:.1f} m")


def test_no_pass_inside_the_limit_raises_no_flag(tmp_path):
    def beyond_when_passed(row):
        return limit_summary(40.0, 45.0 if row["passed"] else 38.0)

    build(tmp_path / "clean", summary_extra=beyond_when_passed)
    index = write_report(tmp_path / "clean")
    page = parse(index)
    assert page.ids["passed-inside"] == "0" and "passed-inside-alarm" not in page.ids
    assert 'class="alarm"' not in index.read_text()


def test_older_summaries_without_a_limit_still_render(tmp_path):
    build(tmp_path / "old")  # summaries as they were before the limit: no limit, no limit_margin_m
    index = write_report(tmp_path / "old")
    page = parse(index)
    assert "heatmap.png" in page.images and "margins.png" not in page.images
    assert not (index.parent / "margins.png").exists()
    assert "written before it" in page.ids["no-limit-line"] and "limit-line" not in page.ids
    assert "no limit_margin_m" in page.ids["no-margins"]
    worst = [cells for kind, cells in page.rows if kind == "worst"]
    assert worst and all(cells[9] == "-" for cells in worst)  # the margin column: nothing to show
    # axes that are not the obstacle's distance: no line either, and the note says why
    page = parse(write_report(tmp_path / "old", axes=("obstacle.distance_m", "ego.speed_kmh")))
    assert "written before it" in page.ids["no-limit-line"]
    build(tmp_path / "speed", axes=("ego.speed_kmh", "road.mu"), controllers=("lpv",), summary_extra=with_mu_free)
    assert "neither axis is the obstacle's distance" in parse(write_report(tmp_path / "speed")).ids["no-limit-line"]


def with_mu_free(row):
    return limit_summary(30.0, 50.0)


def test_one_line_when_the_other_axes_leave_the_limit_alone(tmp_path):
    def by_speed(row):  # traffic.density does not change it; the speed does
        axes = row["axes"]
        return limit_summary(35.0 if axes["ego.speed_kmh"] == 60 else 45.0, float(axes["obstacle.distance_m"]))

    build(
        tmp_path / "one",
        axes=("ego.speed_kmh", "obstacle.distance_m", "traffic.density"),
        controllers=("lpv",),
        values={"ego.speed_kmh": (60, 80), "obstacle.distance_m": DISTANCES, "traffic.density": (0.5, 1.0)},
        summary_extra=by_speed,
    )
    overlay = limit_lines(load(tmp_path / "one").episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert [(line.label, line.positions) for line in overlay.lines] == [("limit (point mass)", (0.5, 1.25))]
    assert "All the episodes of a value have the same limit." in parse(write_report(tmp_path / "one")).ids["limit-line"]


def test_an_axis_that_leaves_the_limit_alone_splits_no_line(tmp_path):
    build(
        tmp_path / "four",
        axes=("ego.speed_kmh", "obstacle.distance_m", "road.mu", "traffic.density"),
        controllers=("lpv",),
        values={**MU_CAMPAIGN["values"], "traffic.density": (0.5, 1.0)},
        summary_extra=with_mu,
    )
    overlay = limit_lines(load(tmp_path / "four").episodes, ("ego.speed_kmh", "obstacle.distance_m"))
    assert overlay.split_by == ("road.mu",) and len(overlay.lines) == 2
