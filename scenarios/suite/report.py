"""A campaign's static report: `DIR/report/index.html` and PNG figures from `DIR/results.sqlite`.

The page opens from the file system: every path in it is relative, nothing is
fetched from the network and no JavaScript runs. It shows the campaign's
identity and success rates (over all episodes and over the feasible ones, per
controller when there are several), the success rate per value of each axis,
a heat map over two axes with the feasibility boundary drawn on top, the
distributions of the summary fields registered for the report
(`SummaryField.report`: clearance and tracking error; their labels and units
are the registry's), and the worst cases with the `swerve run ...` command
that replays each and a link to its video.

The database is read only (`mode=ro`): a sweep still writing it is not disturbed.
matplotlib draws through its Agg canvas on `Figure` objects of its own (no pyplot).
"""

from __future__ import annotations

import contextlib
import html
import json
import math
import os
import sqlite3
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from urllib.parse import quote

import numpy as np

from swerve.common.atomic import open_written_whole
from swerve.scenarios.episode.metrics import summary_field, summary_fields
from swerve.scenarios.suite import results

DATABASE = "results.sqlite"
REPORT_FOLDER = "report"
WORST_CASES = 20
RANKED_BY = "min_clearance_obstacle_m"  # the summary field that orders the worst cases after the failures
_DPI = 100


def reported_fields() -> tuple:
    """The summary fields the report shows (distributions, medians per controller), in the registry's order."""
    return tuple(f for f in summary_fields() if f.report)


class ReportError(ValueError):
    """Bad input to the report: no database in the folder, an axis the campaign does not have."""


@dataclass
class Episode:
    """One row of the `episodes` table, its JSON columns decoded."""

    identity: str
    position: int
    scenario: str
    engine: str
    controller: str
    seed: int
    overrides: list
    axes: dict
    status: str
    passed: bool | None
    verdict: str
    feasible: bool | None
    summary: dict
    replay: str
    artefacts: str | None

    @property
    def done(self) -> bool:
        """Whether the episode ran to a verdict (not an error)."""
        return self.status == "done" and self.passed is not None

    def metric(self, key: str) -> float:
        """A finite number from the run summary, NaN when absent or not a finite number."""
        value = self.summary.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return math.nan
        return float(value)


@dataclass
class Campaign:
    """The `campaign` table and the episodes of one results database."""

    name: str
    file: str
    expected: int | None
    software: dict
    axes: list
    episodes: list = field(default_factory=list)


def _json(text, default):
    if text is None:
        return default
    try:
        return json.loads(text)
    except (TypeError, ValueError):
        return default


def _flag(value) -> bool | None:
    return None if value is None else bool(value)


def load(folder: Path) -> Campaign:
    """The campaign stored in `folder`/results.sqlite; `ReportError` when there is none or it is not one."""
    path = Path(folder) / DATABASE
    if not path.is_file():
        raise ReportError(f"no {DATABASE} in {folder}")
    try:
        with contextlib.closing(results.open_for_reading(path)) as db:
            meta = dict(db.execute("SELECT key, value FROM campaign").fetchall())
            rows = db.execute(
                "SELECT identity, position, scenario, engine, controller, seed, overrides, axes, status, passed, "
                "verdict, feasible, summary, replay, artefacts FROM episodes ORDER BY position, identity"
            ).fetchall()
    except sqlite3.DatabaseError as error:
        raise ReportError(f"{path} is not a results database ({error})") from None
    try:
        expected = int(meta.get("episodes")) if meta.get("episodes") is not None else None
    except ValueError:
        expected = None
    campaign = Campaign(
        name=meta.get("name") or Path(folder).name,
        file=meta.get("file") or "",
        expected=expected,
        software=_json(meta.get("software"), {}),
        axes=list(_json(meta.get("axes"), [])),
    )
    for r in rows:
        campaign.episodes.append(
            Episode(
                identity=r[0],
                position=r[1],
                scenario=r[2] or "",
                engine=r[3] or "",
                controller=r[4] or "",
                seed=r[5],
                overrides=_json(r[6], []),
                axes=_json(r[7], {}) or {},
                status=r[8] or "",
                passed=_flag(r[9]),
                verdict=r[10] or "",
                feasible=_flag(r[11]),
                summary=_json(r[12], {}) or {},
                replay=r[13] or "",
                artefacts=r[14],
            )
        )
    return campaign


@dataclass(frozen=True)
class Rate:
    """Passed episodes out of those that ran to a verdict."""

    passed: int
    counted: int

    @property
    def fraction(self) -> float:
        """passed / counted, NaN when nothing was counted."""
        return self.passed / self.counted if self.counted else math.nan

    def text(self) -> str:
        """'7/10 (70.0 %)', or '0/0 (-)'."""
        return f"{self.passed}/{self.counted} ({'-' if not self.counted else f'{100.0 * self.fraction:.1f} %'})"


def success_rate(episodes, feasible_only: bool = False) -> Rate:
    """The success rate of `episodes` (errors not counted); over the feasible ones only when `feasible_only`."""
    done = [e for e in episodes if e.done and (not feasible_only or e.feasible is True)]
    return Rate(sum(e.passed for e in done), len(done))


def label(value) -> str:
    """The text of an axis value: strings as they are, everything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def axis_values(episodes, key: str) -> list:
    """The labels of the values axis `key` takes over `episodes`, numeric ones
    sorted, otherwise in order of appearance.
    """
    seen = {}
    for e in episodes:
        if key in e.axes:
            seen.setdefault(label(e.axes[key]), e.axes[key])
    values = list(seen.values())
    if values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        values.sort()
    return [label(v) for v in values]


def _canvas(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    return figure


def _save(figure, path: Path) -> str:
    figure.tight_layout()
    figure.savefig(path, dpi=_DPI)
    return path.name


def _controllers(campaign: Campaign) -> list:
    return list(dict.fromkeys(e.controller for e in campaign.episodes))


def _controller_chart(campaign: Campaign, out: Path) -> str:
    names = _controllers(campaign)
    figure = _canvas(max(4.0, 1.1 * len(names) + 2), 3.2)
    ax = figure.add_subplot()
    x = np.arange(len(names))
    by = defaultdict(list)
    for e in campaign.episodes:
        by[e.controller].append(e)
    ax.bar(x - 0.2, [success_rate(by[n]).fraction for n in names], 0.4, label="all", color="tab:blue")
    ax.bar(x + 0.2, [success_rate(by[n], True).fraction for n in names], 0.4, label="feasible", color="tab:green")
    ax.set_xticks(x, names, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return _save(figure, out / "controllers.png")


def _axis_chart(campaign: Campaign, key: str, index: int, out: Path) -> str:
    values = axis_values(campaign.episodes, key)
    names = _controllers(campaign)
    groups = names if len(names) > 1 else [None]
    figure = _canvas(max(3.6, 0.5 * len(values) * len(groups) + 1.5), 2.8)
    ax = figure.add_subplot()
    x = np.arange(len(values))
    width = 0.8 / len(groups)
    for g, name in enumerate(groups):
        rates = []
        for v in values:
            cell = [
                e
                for e in campaign.episodes
                if key in e.axes and label(e.axes[key]) == v and name in (None, e.controller)
            ]
            rates.append(success_rate(cell).fraction)
        ax.bar(x - 0.4 + width * (g + 0.5), rates, width, label=name or "all")
    ax.set_xticks(x, values, fontsize=7, rotation=30 if len(values) > 6 else 0)
    ax.set_ylim(0, 1.05)
    ax.set_title(key, fontsize=9)
    ax.set_ylabel("success rate", fontsize=8)
    if len(groups) > 1:
        ax.legend(fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    return _save(figure, out / f"axis-{index}.png")


def heat_grid(episodes, axes: tuple, xs=None, ys=None) -> tuple:
    """(x labels, y labels, pass fraction [y, x], feasibility [y, x]) over the two `axes`.

    The labels are the values of `episodes` unless given (`xs`, `ys`: lists of
    `label` texts, a superset of those the episodes take).

    A cell's pass fraction is over its episodes that ran (NaN when none did); its
    feasibility is 1 when one of its episodes was feasible, 0 when some were
    judged and none was, NaN when feasibility did not apply to any.
    """
    xs = axis_values(episodes, axes[0]) if xs is None else list(xs)
    ys = axis_values(episodes, axes[1]) if ys is None else list(ys)
    rate = np.full((len(ys), len(xs)), np.nan)
    feasible = np.full((len(ys), len(xs)), np.nan)
    cells = defaultdict(list)
    for e in episodes:
        if axes[0] in e.axes and axes[1] in e.axes:
            cells[(ys.index(label(e.axes[axes[1]])), xs.index(label(e.axes[axes[0]])))].append(e)
    for (j, i), cell in cells.items():
        rate[j, i] = success_rate(cell).fraction
        judged = [e.feasible for e in cell if e.feasible is not None]
        if judged:
            feasible[j, i] = 1.0 if any(judged) else 0.0
    return xs, ys, rate, feasible


def boundary_segments(feasible: np.ndarray) -> list:
    """The edges ((x0, y0), (x1, y1)) between a feasible and an infeasible
    neighbouring cell (cell centres on integers).
    """
    segments = []
    rows, columns = feasible.shape
    for j in range(rows):
        for i in range(columns):
            if i + 1 < columns and {feasible[j, i], feasible[j, i + 1]} == {0.0, 1.0}:
                segments.append(((i + 0.5, j - 0.5), (i + 0.5, j + 0.5)))
            if j + 1 < rows and {feasible[j, i], feasible[j + 1, i]} == {0.0, 1.0}:
                segments.append(((i - 0.5, j + 0.5), (i + 0.5, j + 0.5)))
    return segments


def _heat_map(campaign: Campaign, axes: tuple, out: Path) -> str:
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    names = _controllers(campaign)
    panels = [("all controllers", campaign.episodes)]
    if len(names) > 1:
        panels += [(n, [e for e in campaign.episodes if e.controller == n]) for n in names]
    xs, ys = axis_values(campaign.episodes, axes[0]), axis_values(campaign.episodes, axes[1])
    width = max(3.6, 0.55 * len(xs) + 2.0)
    figure = _canvas(width * len(panels), max(3.0, 0.45 * len(ys) + 1.6))
    image = None
    for p, (title, episodes) in enumerate(panels):
        ax = figure.add_subplot(1, len(panels), p + 1)
        _, _, rate, feasible = heat_grid(episodes, axes, xs, ys)  # shared labels: missing values stay blank
        image = ax.imshow(np.ma.masked_invalid(rate), origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
        for j in range(len(ys)):
            for i in range(len(xs)):
                if feasible[j, i] == 0.0:  # no episode of the cell was feasible: hatched
                    ax.add_patch(
                        Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="///", edgecolor="0.35", linewidth=0)
                    )
                if not math.isnan(rate[j, i]):
                    ax.text(i, j, f"{rate[j, i]:.0%}", ha="center", va="center", fontsize=7)
        segments = boundary_segments(feasible)
        if segments:
            ax.add_collection(LineCollection(segments, colors="black", linewidths=2.5))
        ax.set_xticks(range(len(xs)), xs, fontsize=7)
        ax.set_yticks(range(len(ys)), ys, fontsize=7)
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_ylim(-0.5, len(ys) - 0.5)
        ax.set_xlabel(axes[0], fontsize=8)
        if p == 0:
            ax.set_ylabel(axes[1], fontsize=8)
        ax.set_title(title, fontsize=9)
    figure.colorbar(image, ax=figure.axes, shrink=0.8, label="pass fraction")
    figure.savefig(out / "heatmap.png", dpi=_DPI, bbox_inches="tight")
    return "heatmap.png"


def _distributions(campaign: Campaign, out: Path) -> str:
    fields = reported_fields()
    figure = _canvas(4.0 * len(fields), 3.0)
    done = [e for e in campaign.episodes if e.done]
    for p, metric in enumerate(fields):
        key, title = metric.name, metric.axis_label()
        ax = figure.add_subplot(1, len(fields), p + 1)
        groups = [
            ("passed", [metric.scaled(e.metric(key)) for e in done if e.passed], "tab:green"),
            ("failed", [metric.scaled(e.metric(key)) for e in done if not e.passed], "tab:red"),
        ]
        groups = [(name, [v for v in values if not math.isnan(v)], colour) for name, values, colour in groups]
        everything = [v for _, values, _ in groups for v in values]
        if everything:
            bins = np.histogram_bin_edges(everything, bins=min(20, max(3, len(everything) // 2)))
            for name, values, colour in groups:
                if values:
                    ax.hist(values, bins=bins, alpha=0.6, color=colour, label=f"{name} ({len(values)})")
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(title, fontsize=8)
        ax.set_ylabel("episodes", fontsize=8)
        ax.grid(alpha=0.3)
    return _save(figure, out / "distributions.png")


def worst_cases(episodes, limit: int = WORST_CASES) -> list:
    """The failed episodes first (feasible ones, the controller's own failures, before the others), then the
    smallest clearances to the obstacle; at most `limit`."""

    def clearance(e):
        value = e.metric(RANKED_BY)
        return math.inf if math.isnan(value) else value

    def key(e):
        failed = not e.passed
        rank = {True: 0, None: 1, False: 2}[e.feasible] if failed else 0
        return (0 if failed else 1, rank, clearance(e), e.position)

    return sorted((e for e in episodes if e.done), key=key)[:limit]


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _shown(name: str, value: float) -> str:
    """`value` of the summary field `name` as its registry shows it; "-" for NaN (absent)."""
    return "-" if math.isnan(value) else summary_field(name).show(value)


def _median(values) -> float:
    values = [v for v in values if not math.isnan(v)]
    return float(np.median(values)) if values else math.nan


def _video_link(folder: Path, episode: Episode) -> str:
    if not episode.artefacts:
        return "-"
    relative = PurePosixPath(episode.artefacts.replace(os.sep, "/"))
    if relative.is_absolute() or ".." in relative.parts or not (folder / relative / "episode.mp4").is_file():
        return "-"
    href = quote(str(PurePosixPath("..") / relative / "episode.mp4"))
    return f'<a href="{_e(href)}">episode.mp4</a>'


def _axes_text(values: dict) -> str:
    return ", ".join(f"{k}={label(v)}" for k, v in values.items()) or "-"


_STYLE = """
body { font-family: sans-serif; margin: 1.5em; max-width: 80em; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; vertical-align: top; }
th { background: #eee; }
code { font-size: 0.85em; word-break: break-all; }
.figures img { margin: 0.3em; border: 1px solid #ddd; }
.note { color: #555; font-style: italic; }
td.failed { color: #a00; } td.passed { color: #070; }
"""


def write_report(folder, axes=None) -> Path:
    """Write `folder`/report/index.html and its PNG figures; return the page's path.

    Parameters
    ----------
    folder : path
        The campaign folder holding results.sqlite (as `swerve sweep` fills it).
    axes : sequence of two str, optional
        The two axes of the heat map (x, then y); by default the first two of
        the campaign's axes. `ReportError` when one is not the campaign's.
    """
    folder = Path(folder)
    campaign = load(folder)
    if axes is not None:
        axes = tuple(axes)
        unknown = [a for a in axes if a not in campaign.axes]
        if unknown:
            raise ReportError(
                f"--axes: {', '.join(map(repr, unknown))} "
                f"{'is not an axis' if len(unknown) == 1 else 'are not axes'} of the campaign "
                f"(axes: {', '.join(campaign.axes) or 'none'})"
            )
        if len(axes) != 2 or axes[0] == axes[1]:
            raise ReportError(f"--axes: expected two different axes, got {','.join(axes)!r}")
    elif len(campaign.axes) >= 2:
        axes = tuple(campaign.axes[:2])
    out = folder / REPORT_FOLDER
    out.mkdir(parents=True, exist_ok=True)
    page = _page(folder, campaign, axes, out)
    target = out / "index.html"
    with open_written_whole(target, "w") as stream:
        stream.write(page)
    return target


def _page(folder: Path, campaign: Campaign, axes, out: Path) -> str:
    episodes = campaign.episodes
    errors = [e for e in episodes if not e.done]
    applicable = [e for e in episodes if e.done and e.feasible is not None]
    not_applicable = sum(1 for e in episodes if e.done and e.feasible is None)
    infeasible = sum(1 for e in applicable if e.feasible is False)
    names = _controllers(campaign)
    expected = "?" if campaign.expected is None else str(campaign.expected)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"/>',
        f"<title>{_e(campaign.name)}: campaign report</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>Campaign {_e(campaign.name)}</h1>",
        "<table>",
        f"<tr><th>campaign file</th><td>{_e(campaign.file or '-')}</td></tr>",
        f'<tr><th>episodes stored / expected</th><td id="stored">{len(episodes)} / {_e(expected)}</td></tr>',
        f'<tr><th>errors</th><td id="errors">{len(errors)}</td></tr>',
        f'<tr><th>success rate, all episodes</th><td id="rate-all">{success_rate(episodes).text()}</td></tr>',
        "<tr><th>success rate, feasible episodes</th>"
        f'<td id="rate-feasible">{success_rate(episodes, True).text()}</td></tr>',
        f"<tr><th>feasibility</th><td>{len(applicable) - infeasible} feasible, {infeasible} infeasible, "
        f'<span id="not-applicable">{not_applicable}</span> not applicable</td></tr>',
        f"<tr><th>axes</th><td>{_e(', '.join(campaign.axes) or 'none')}</td></tr>",
        "</table>",
        "<h2>Software</h2><table>",
        *(
            f"<tr><th>{_e(k)}</th><td><code>{_e(v if isinstance(v, str) else json.dumps(v))}</code></td></tr>"
            for k, v in campaign.software.items()
        ),
        "</table>" if campaign.software else '</table><p class="note">no software identity stored</p>',
    ]
    if len(names) > 1:
        parts += [
            "<h2>Controllers</h2>",
            "<table><tr><th>controller</th><th>episodes</th><th>errors</th>"
            "<th>success rate</th><th>success rate, feasible</th>"
            + "".join(f"<th>median {_e(f.label)}</th>" for f in reported_fields())
            + "</tr>",
        ]
        for name in names:
            mine = [e for e in episodes if e.controller == name]
            done = [e for e in mine if e.done]
            parts.append(
                f'<tr class="controller"><td>{_e(name)}</td><td>{len(mine)}</td><td>{len(mine) - len(done)}</td>'
                f"<td>{success_rate(mine).text()}</td><td>{success_rate(mine, True).text()}</td>"
                + "".join(
                    f"<td>{_e(_shown(f.name, _median([e.metric(f.name) for e in done])))}</td>"
                    for f in reported_fields()
                )
                + "</tr>"
            )
        parts += [
            "</table>",
            f'<p class="figures"><img src="{_controller_chart(campaign, out)}" alt="success rate per controller"/></p>',
        ]
    parts.append("<h2>Success rate per axis value</h2>")
    if campaign.axes and episodes:
        images = [_axis_chart(campaign, key, i, out) for i, key in enumerate(campaign.axes)]
        parts.append(
            '<p class="figures">'
            + "".join(
                f'<img src="{_e(src)}" alt="success rate per value of {_e(key)}"/>'
                for src, key in zip(images, campaign.axes)
            )
            + "</p>"
        )
    else:
        parts.append('<p class="note">the campaign has no axes</p>')
    parts.append("<h2>Heat map</h2>")
    if axes is None:
        parts.append(
            f'<p class="note" id="no-heat-map">no heat map: the campaign has {len(campaign.axes)} '
            f"ax{'is' if len(campaign.axes) == 1 else 'es'}, a heat map needs two</p>"
        )
    elif not episodes:
        parts.append('<p class="note" id="no-heat-map">no heat map: no episodes stored yet</p>')
    else:
        parts += [
            f"<p>Pass fraction per cell of {_e(axes[0])} (x) and {_e(axes[1])} (y), over the other dimensions; "
            "hatched: no episode of the cell was feasible; thick black line: the feasibility boundary.</p>",
            f'<p class="figures"><img src="{_heat_map(campaign, axes, out)}" '
            f'alt="heat map over {_e(axes[0])} and {_e(axes[1])}"/></p>',
        ]
    alt = ", ".join(f.label for f in reported_fields())
    parts += [
        "<h2>Distributions</h2>",
        f'<p class="figures"><img src="{_distributions(campaign, out)}" alt="{_e(alt)}"/></p>',
    ]
    worst = worst_cases(episodes)
    parts.append(
        f"<h2>Worst cases</h2><p>The failed episodes first (the feasible ones first), then the smallest "
        f"clearances; {len(worst)} of {sum(e.done for e in episodes)}.</p>"
    )
    if worst:
        parts.append(
            "<table><tr><th>#</th><th>scenario</th><th>engine</th><th>controller</th><th>seed</th><th>axes</th>"
            f"<th>outcome</th><th>feasible</th><th>{_e(summary_field(RANKED_BY).label)}</th><th>verdict</th>"
            "<th>replay</th><th>video</th></tr>"
        )
        for n, e in enumerate(worst, 1):
            outcome = "passed" if e.passed else "failed"
            feasible = {True: "yes", False: "no", None: "n/a"}[e.feasible]
            parts.append(
                f'<tr class="worst"><td>{n}</td><td>{_e(e.scenario)}</td><td>{_e(e.engine)}</td>'
                f"<td>{_e(e.controller)}</td>"
                f'<td>{_e(e.seed)}</td><td>{_e(_axes_text(e.axes))}</td><td class="{outcome}">{outcome}</td>'
                f"<td>{feasible}</td><td>{_e(_shown(RANKED_BY, e.metric(RANKED_BY)))}</td><td>{_e(e.verdict)}</td>"
                f"<td><code>{_e(e.replay)}</code></td><td>{_video_link(folder, e)}</td></tr>"
            )
        parts.append("</table>")
    if errors:
        parts.append(
            f"<h2>Errors</h2><p>{len(errors)} episodes ended in an error or past their time limit "
            "(not counted in the rates).</p>"
            "<table><tr><th>scenario</th><th>engine</th><th>controller</th><th>seed</th><th>axes</th><th>replay</th></tr>"
        )
        for e in errors[:WORST_CASES]:
            parts.append(
                f'<tr class="error"><td>{_e(e.scenario)}</td><td>{_e(e.engine)}</td><td>{_e(e.controller)}</td>'
                f"<td>{_e(e.seed)}</td><td>{_e(_axes_text(e.axes))}</td><td><code>{_e(e.replay)}</code></td></tr>"
            )
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
