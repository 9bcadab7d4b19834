"""`swerve tune` (scenarios/suite/tune.py): the shipped candidate first, determinism, failed trials, bad input.

Tiny budgets (2-3) and a 3 x 3 grid on lqr and stanley, in this process
(workers=1): what is checked are the tuner's invariants, not its figures.
"""

import json
import math

import pytest

from swerve.cli import main
from swerve.control.controllers.base import tunable_space
from swerve.control.controllers.lqr import LqrController
from swerve.control.controllers.mpc import MpcController
from swerve.control.controllers.open_loop import OpenLoopController
from swerve.control.controllers.stanley import StanleyController
from swerve.control.synthesis import SynthesisInfeasible
from swerve.scenarios.suite.compare import PLANTS
from swerve.scenarios.suite.tune import NOTHING_TO_TUNE, candidates, tune

TINY = {"grid": 3, "range_mps": 4.0, "workers": 1}


def _rank(trial):
    score = trial["score"]
    return (-1, -math.inf) if score is None else (score["converged"], -score["rms_lateral_error_m"])


@pytest.fixture(scope="module")
def tuned():
    return {name: tune(name, budget=3, **TINY) for name in ("lqr", "stanley")}


@pytest.mark.parametrize("name", ["lqr", "stanley"])
def test_the_tuned_score_is_never_below_the_shipped_one(tuned, name):
    result = tuned[name]
    trials = result["trials"]
    assert len(trials) == 3 and result["rule"] == {"budget": 3, "grid": 3, "range_mps": 4.0, "seed": 0}
    assert trials[0]["candidate"] == 0 and result["shipped"] == trials[0]  # candidate 0 is the shipped one
    assert trials[0]["score"] is not None
    assert _rank(result["best"]) >= _rank(result["shipped"])
    assert _rank(result["best"]) == max(_rank(trial) for trial in trials)
    for trial in trials:
        score = trial["score"]
        assert score["of"] == 3 * 3 + len(PLANTS) - 1
        assert score["converged"] == score["roa_converged"] + sum(score["plants_converged"].values())
    # candidates 1.. lie in the controller's space, on its own keywords
    space = tunable_space(LqrController if name == "lqr" else StanleyController)
    for trial in trials[1:]:
        assert set(trial["parameters"]) == set(space)
        for key, (_, low, high, _scale) in space.items():
            assert low <= trial["parameters"][key] <= high
    json.dumps(result, allow_nan=False)  # JSON-ready


def test_the_same_seed_gives_the_same_result(tuned):
    assert tune("lqr", budget=3, **TINY) == tuned["lqr"]
    assert candidates(tunable_space(LqrController), 5, seed=1) != candidates(tunable_space(LqrController), 5, seed=0)


def test_candidates_are_sobol_points_on_each_scale():
    space = {"a": ("range", 0.1, 10.0, "log"), "b": ("range", -2.0, 2.0, "linear"), "c": ("choice", ("x", "y"))}
    chosen = candidates(space, 9, seed=0)
    assert chosen[0] is None and len(chosen) == 9
    assert all(0.1 <= c["a"] <= 10.0 and -2.0 <= c["b"] <= 2.0 and c["c"] in ("x", "y") for c in chosen[1:])
    assert {c["c"] for c in chosen[1:]} == {"x", "y"}  # 8 balanced points reach both choices
    assert candidates({}, 9, seed=0) == [None]


class RefusingLqr(LqrController):
    """The shipped LQR, whose every other candidate's design has no law."""

    name = "refusing-lqr"
    tunable = {"position_tolerance_m": (0.5, 2.0, "log")}

    def design(self, reference, params):
        if self.position_tolerance_m is not None:
            raise SynthesisInfeasible(f"no law at {self.position_tolerance_m:.3f} m\nsecond line")
        return super().design(reference, params)


def test_a_candidate_whose_design_raises_is_a_failed_trial_with_its_reason():
    result = tune(RefusingLqr, budget=3, **TINY)
    failed = result["trials"][1:]
    assert [trial["score"] for trial in failed] == [None, None]
    for trial in failed:
        assert trial["reason"] == f"SynthesisInfeasible: no law at {trial['parameters']['position_tolerance_m']:.3f} m"
    assert result["best"] == result["shipped"] and result["shipped"]["reason"] is None


def test_a_bad_keyword_value_is_a_failed_trial():
    class BadRange(StanleyController):
        tunable = {"speed_time_constant_s": (-1.0, -0.5, "linear")}  # refused by the constructor

    result = tune(BadRange, budget=2, **TINY)
    assert result["trials"][1]["score"] is None and "speed_time_constant_s" in result["trials"][1]["reason"]


def test_a_controller_with_nothing_to_tune_gets_its_shipped_candidate_only():
    result = tune(OpenLoopController, budget=4, **TINY)
    assert result["note"] == NOTHING_TO_TUNE and len(result["trials"]) == 1 and result["space"] == {}


def test_every_space_is_on_constructor_keywords():
    for cls in (LqrController, StanleyController, MpcController):
        space = tunable_space(cls)
        assert space and all(cls(**{}) is not None for _ in space)

    class Stray(LqrController):
        tunable = {"horizon_s": (1.0, 2.0, "log")}

    with pytest.raises(ValueError, match="not a keyword"):
        tunable_space(Stray)

    class Reversed(LqrController):
        tunable = {"position_tolerance_m": (2.0, 1.0, "log")}

    with pytest.raises(ValueError, match="low < high"):
        tunable_space(Reversed)


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["tune", "--budget", "0"], "--budget"),
        (["tune", "--grid", "1"], "--grid"),
        (["tune", "--range-mps", "-1"], "--range-mps"),
        (["tune", "--controllers", "lqr,pid"], "unknown controller 'pid'"),
        (["tune", "--controllers", "lqr,lqr"], "repeat"),
        (["tune", "--workers", "0"], "--workers"),
        (["tune", "--seed", "x"], "--seed"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1


def test_the_command_prints_the_table_and_writes_the_trials(tmp_path, capsys):
    path = tmp_path / "tune.json"
    argv = ["tune", "--controllers", "stanley", "--budget", "2", "--grid", "2", "--workers", "1", "--json", str(path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| stanley |" in out and "wall time" in out
    written = json.loads(path.read_text())
    assert written["not_tuned"] == {} and len(written["controllers"]["stanley"]["trials"]) == 2
