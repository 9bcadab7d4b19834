"""`swerve report DIR`: the static HTML page and its figures from a hand-built results.sqlite."""

import json
import sqlite3
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import pytest

from swerve.cli import main
from swerve.scenarios.suite import results
from swerve.scenarios.suite.report import boundary_segments, heat_grid, load, success_rate, write_report

SCHEMA = """
CREATE TABLE campaign(key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE episodes(identity TEXT PRIMARY KEY, position INTEGER, scenario TEXT, engine TEXT, controller TEXT,
    seed INTEGER, overrides TEXT, axes TEXT, status TEXT, attempts INTEGER, passed INTEGER, verdict TEXT,
    feasible INTEGER, feasibility TEXT, summary TEXT, replay TEXT, artefacts TEXT, wall_time_s REAL, finished_at TEXT);
"""


def build(
    folder: Path, axes=("ego.speed_kmh", "obstacle.distance_m"), controllers=("lpv", "lqr"), values=(60, 80, 100)
):
    """A campaign over `axes` x `values` x `controllers`; returns the rows as dicts (what the test expects)."""
    folder.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(folder / "results.sqlite")
    db.executescript(SCHEMA)
    grid = [{}]
    for key in axes:
        grid = [{**g, key: v} for g in grid for v in values]
    rows = []
    for controller in controllers:
        for g in grid:
            n = len(rows)
            speed = g[axes[0]]
            infeasible = speed == values[-1] and (len(axes) < 2 or g[axes[1]] == values[0])  # one corner cell
            feasible = None if n % 7 == 3 else (0 if infeasible else 1)
            status = "error" if n == 5 else "done"
            passed = (
                None
                if status == "error"
                else int(not infeasible and not (controller == "lqr" and speed == values[1]) and n % 5 != 4)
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
