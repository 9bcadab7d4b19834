"""pytest plugin: the `swerve_run` fixture, a scenario run as a test.

::

    def test_cut_in(swerve_run):
        assert swerve_run("cut-in", controller="mypkg.avoid:MyController", engine="sumo").passed

``swerve_run(scenario="highway-obstacle", *, controller=None, engine="highway-env",
seed=None, overrides=(), video=False)`` runs one episode in this process, as
``swerve run`` does (the same seed gives the same result), writes its outputs
(summary.json, episode.npz, summary.png, and episode.mp4 when `video`) into
the test's `tmp_path`, or into ``--swerve-out DIR/<test>/``, and returns a
`SwerveResult`. `controller` is a controller name, an installed plug-in's or
a "module:Class" path (None: the scenario's `controller.kind`); `seed` the
traffic seed (None: the scenario's `traffic.seed`); `overrides` `--set`
overrides, a dict key -> value or "key=value" strings. A bad argument (unknown
scenario, key, engine, a controller that cannot be loaded) fails the test
with that one line.

A failing test that called `swerve_run` shows, in a "swerve runs" section of
its report, each run's verdict, failed criterion, summary path and the
``swerve run`` command that replays it, whatever the assertion was.
`SwerveResult.assert_passed()` raises an AssertionError with the same text;
`bool(result)` is `result.passed`, and its repr is one line.

``@pytest.mark.swerve(**kwargs)`` gives a test (or a module, with
`pytestmark`) default keyword arguments of `swerve_run`, the closest marker
winning per key.

Importing this module imports only the standard library and pytest: it is
loaded into every pytest session of an environment where swerve is installed
(entry point ``pytest11: swerve``; ``-p no:swerve`` disables it). swerve's
scenarios are imported at the first run.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import pytest

#: The scenario `swerve_run` runs when none is named.
DEFAULT_SCENARIO = "highway-obstacle"
_KWARGS = ("scenario", "controller", "engine", "seed", "overrides", "video")
_RUNS = pytest.StashKey[list]()


def pytest_addoption(parser):
    """--swerve-out DIR (pytest hook; `parser` is pytest's)."""
    group = parser.getgroup("swerve", "swerve scenario runs (swerve_run fixture)")
    group.addoption(
        "--swerve-out",
        metavar="DIR",
        default=None,
        help="write swerve_run outputs to DIR/<test>/ (kept) instead of each test's tmp_path",
    )


def pytest_configure(config):
    """Register the `swerve` marker (pytest hook; `config` is the session's)."""
    config.addinivalue_line(
        "markers",
        "swerve(**kwargs): default keyword arguments of the swerve_run fixture in this test "
        "(scenario, controller, engine, seed, overrides, video)",
    )


@dataclasses.dataclass(frozen=True, eq=False)
class SwerveResult:
    """One `swerve_run` episode: its outcome, its files and how to replay it.

    Attributes
    ----------
    passed : bool
        The summary's verdict (also `bool(result)`).
    verdict : str
        The reason, one line.
    failed_criterion : dict or None
        The acceptance criterion that failed, {"name", "value", "limit", "message"}
        (read from the summary's checks when it has no `failed_criterion`); None when passed.
    criteria : list of dict
        Every criterion checked, {"name", "value", "limit", "passed"} (empty when the summary has none).
    controller_error : dict or None
        The summary's `controller_error`: the controller's code failed (its traceback is there).
    summary : dict
        The whole summary.json.
    summary_path, record_path : Path
        summary.json and episode.npz.
    video_path : Path or None
        episode.mp4 when recorded.
    replay : str
        The ``swerve run`` command that replays the episode.
    """

    scenario: str
    engine: str
    seed: int
    controller: str
    passed: bool
    verdict: str
    failed_criterion: dict | None
    criteria: list
    controller_error: dict | None
    summary: dict = dataclasses.field(repr=False)
    summary_path: Path = dataclasses.field(repr=False)
    record_path: Path = dataclasses.field(repr=False)
    video_path: Path | None = dataclasses.field(repr=False)
    replay: str = dataclasses.field(repr=False)
    message: str = dataclasses.field(repr=False, default="")

    def __bool__(self) -> bool:
        return bool(self.passed)

    def __repr__(self) -> str:
        word = "PASSED" if self.passed else "FAILED"
        return (
            f"<SwerveResult {word} {self.scenario} on {self.engine}, seed {self.seed}, "
            f"{self.controller}: {self.verdict}>"
        )

    def explain(self) -> str:
        """The run in a few lines: outcome, failed criterion, controller error, summary path, replay command."""
        lines = [
            f"swerve run {'PASSED' if self.passed else 'FAILED'}: {self.verdict}",
            f"  run:      {self.scenario} on {self.engine}, seed {self.seed}, controller {self.controller}",
        ]
        if self.message:
            lines.append(f"  failed:   {self.message}")
        if self.controller_error:
            fault = self.controller_error
            lines.append(
                f"  controller error in {fault.get('phase')}: {fault.get('message')} (traceback in summary.json)"
            )
        lines += [f"  summary:  {self.summary_path}", f"  replay:   {self.replay}"]
        return "\n".join(lines)

    def assert_passed(self) -> None:
        """Raise AssertionError with `explain()` unless the run passed (the frame is hidden from pytest's traceback)."""
        __tracebackhide__ = True
        if not self.passed:
            raise AssertionError(self.explain())


class SwerveRunner:
    """The `swerve_run` fixture's value: call it to run a scenario (module
    docstring); `results` lists the runs so far.
    """

    def __init__(self, request):
        self._request = request
        self._base: Path | None = None
        self.results: list[SwerveResult] = []

    def __repr__(self) -> str:
        return "<swerve_run>"

    def _defaults(self) -> dict:
        merged: dict = {}
        for marker in reversed(list(self._request.node.iter_markers("swerve"))):  # farthest first, closest last
            if marker.args:
                pytest.fail("@pytest.mark.swerve takes keyword arguments only", pytrace=False)
            for key, value in marker.kwargs.items():
                if key not in _KWARGS:
                    pytest.fail(
                        f"@pytest.mark.swerve: unknown argument {key!r} (valid: {', '.join(_KWARGS)})", pytrace=False
                    )
                merged[key] = value
        return merged

    def _folder(self) -> Path:
        if self._base is None:
            out = self._request.config.getoption("swerve_out")
            if out:
                root = Path(self._request.config.invocation_params.dir)  # a relative DIR: from where pytest was started
                self._base = (root / out).resolve() / _safe(self._request.node.nodeid)
                shutil.rmtree(self._base, ignore_errors=True)  # this session's runs of the test, not an earlier one's
            else:
                self._base = self._request.getfixturevalue("tmp_path")
        return self._base

    def __call__(
        self,
        scenario: str | None = None,
        *,
        controller: str | None = None,
        engine: str | None = None,
        seed: int | None = None,
        overrides=None,
        video: bool | None = None,
    ) -> SwerveResult:
        """Run `scenario` once and return its `SwerveResult` (arguments: module
        docstring; None takes the marker's or the default).
        """
        __tracebackhide__ = True
        given = {
            "scenario": scenario,
            "controller": controller,
            "engine": engine,
            "seed": seed,
            "overrides": overrides,
            "video": video,
        }
        kwargs = {**self._defaults(), **{k: v for k, v in given.items() if v is not None}}
        scenario = kwargs.get("scenario", DEFAULT_SCENARIO)
        engine = kwargs.get("engine", "highway-env")
        overrides = kwargs.get("overrides", ())
        if isinstance(overrides, str):
            overrides = [overrides]
        from swerve.scenarios.suite import testing

        problem = None
        try:
            if not isinstance(scenario, (str, Path)) or not isinstance(engine, str):
                raise ValueError(f"scenario and engine must be strings, got {scenario!r} and {engine!r}")
            seeds = None if kwargs.get("seed") is None else [kwargs["seed"]]
            plan = testing.plan_for_scenarios([str(scenario)], [engine], seeds, kwargs.get("controller"), overrides)
            episode = plan.episodes()[0]
        except ValueError as error:
            problem = str(error)
        if problem is not None:  # outside the except: the report shows the one line, no exception chain
            pytest.fail(f"swerve_run: {problem}", pytrace=False)
        name = (
            f"{len(self.results):02d}-{_safe(testing.suite_name(episode.scenario))}-{episode.engine}-seed{episode.seed}"
        )
        folder = self._folder() / name
        summary = testing.run_case(episode, folder, video=bool(kwargs.get("video", False)))
        passed = bool(summary.get("passed"))
        criterion = testing.failed_criterion(summary)
        result = SwerveResult(
            scenario=testing.suite_name(episode.scenario),
            engine=episode.engine,
            seed=episode.seed,
            controller=episode.controller.name,
            passed=passed,
            verdict=summary.get("verdict", ""),
            failed_criterion=criterion,
            criteria=list(summary.get("criteria") or []),
            controller_error=summary.get("controller_error"),
            summary=summary,
            summary_path=folder / "summary.json",
            record_path=folder / "episode.npz",
            video_path=folder / "episode.mp4" if (folder / "episode.mp4").is_file() else None,
            replay=testing.replay_command(episode),
            message="" if criterion is None else testing.failure_message(criterion, summary.get("verdict", "")),
        )
        self.results.append(result)
        return result


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._")[:120] or "run"


@pytest.fixture
def swerve_run(request) -> SwerveRunner:
    """Run a swerve scenario in this test:
    ``swerve_run("cut-in", controller=..., engine="sumo").passed`` (module docstring).
    """
    runner = SwerveRunner(request)
    request.node.stash[_RUNS] = runner.results
    return runner


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Add the "swerve runs" section to the report of a failed test `item` that
    ran scenarios (`call`: its call phase).
    """
    outcome = yield
    report = outcome.get_result()
    runs = item.stash.get(_RUNS, None)
    if runs and report.failed and report.when == "call":
        shown = str(call.excinfo.value) if call.excinfo is not None else ""
        if not all(result.replay in shown for result in runs):  # assert_passed() already says it all
            report.sections.append(("swerve runs", "\n\n".join(result.explain() for result in runs)))
