"""Equal-budget tuning (`swerve tune`): every controller gets the same number of candidates and the same objective.

The shoot-out (`compare`) judges each controller by its shipped rule; this
asks how much of the difference is the rule's. Each controller says what may
vary (`Controller.tunable`, checked by `base.tunable_space`), and gets:

- the same budget of candidate designs: candidate 0 is the controller as
  shipped (its class created with no argument), candidates 1 .. budget - 1
  are the points of one scrambled Sobol sequence (`scipy.stats.qmc.Sobol`,
  seeded by `seed`) mapped onto its space, a range on its log or linear
  scale, a choice by index;
- the same objective: the number of converged runs (`roa.converged_mask`,
  the convergence box) of a grid x grid region of attraction over
  +-range_mps in (dv0, du0) on the nominal car, plus those of the paper case
  (`PAPER_CASE_ERROR`) on the three other cars of `compare.PLANTS` (mu 0.6,
  mass +20 %, a 50 ms actuator delay), every law designed for the nominal car
  as in `compare`; ties go to the lower RMS lateral error of the nominal paper
  case, then to the earlier candidate (the shipped one first).

Every candidate is created with its class's `Controller.ungated` keywords
(the LPV controller's `require_verified=False`), as `compare` runs it: the
objective judges it, not a check of its own that the others do not have.
A candidate whose construction or design raises (an infeasible LMI,
`SynthesisInfeasible`; a ValueError of a keyword) is a failed trial with its
one-line reason, below every scored one; it never ends the tuning. The best
candidate is therefore never worse than the shipped one, unless the shipped
one fails and no candidate scores. Same arguments, same result: nothing here
depends on the clock (the CLI adds the wall time).
"""

from __future__ import annotations

import inspect
import math

import numpy as np

from swerve.control.controllers import ControllerRef, resolve_controller
from swerve.control.controllers.base import Controller, tunable_space
from swerve.control.design import PAPER_CASE_ERROR
from swerve.control.roa import controller_region_of_attraction
from swerve.control.tracking import simulate_tracking
from swerve.scenarios.suite.compare import CONTROL_HZ, PLANTS, paper_reference, tracking_figures
from swerve.vehicle import VehicleParams

NOTHING_TO_TUNE = "nothing to tune"


def controller_class(ref_or_class) -> tuple[str, type]:
    """(name, class) of `ref_or_class`: a `ControllerRef`, a `Controller` subclass or a name to resolve."""
    if isinstance(ref_or_class, str):
        ref_or_class = resolve_controller(ref_or_class)
    if isinstance(ref_or_class, ControllerRef):
        return ref_or_class.name, ref_or_class.cls
    if isinstance(ref_or_class, type) and issubclass(ref_or_class, Controller):
        return getattr(ref_or_class, "name", ref_or_class.__name__), ref_or_class
    raise ValueError(f"expected a controller name, ControllerRef or Controller class, got {ref_or_class!r}")


def shipped_parameters(cls: type, space: dict) -> dict:
    """The constructor's defaults of the keywords of `space` (`tunable_space`): the shipped candidate's values.

    None where a keyword has no default or its default is None (the controller's rule decides).
    """
    keywords = inspect.signature(cls).parameters
    shipped = {}
    for name in space:
        default = keywords[name].default if name in keywords else inspect.Parameter.empty
        shipped[name] = None if default is inspect.Parameter.empty else default
    return shipped


def _value(spec: tuple, x: float):
    """The point `x` in [0, 1) of the unit interval mapped onto one spec of `tunable_space`."""
    if spec[0] == "choice":
        choices = spec[1]
        return choices[min(int(x * len(choices)), len(choices) - 1)]
    _, low, high, scale = spec
    if scale == "log":
        return float(low * (high / low) ** x)
    return float(low + x * (high - low))


def candidates(space: dict, budget: int, seed: int) -> list[dict | None]:
    """The budget's candidates: None (the shipped controller), then budget - 1 scrambled Sobol points on `space`.

    Parameters
    ----------
    space : dict
        `tunable_space` of the controller; {} gives the shipped candidate only.
    budget : int
        The number of candidates (>= 1).
    seed : int
        The Sobol sequence's scrambling seed.
    """
    count = budget - 1 if space else 0
    if count <= 0:
        return [None]
    from scipy.stats import qmc

    sampler = qmc.Sobol(len(space), scramble=True, rng=np.random.default_rng(seed))
    points = sampler.random_base2(max(0, math.ceil(math.log2(count))))[:count]  # a power of two: balanced
    names = list(space)
    return [None] + [{name: _value(space[name], float(x)) for name, x in zip(names, point)} for point in points]


def score_candidate(controller: Controller, grid: int, range_mps: float, workers: int) -> dict:
    """The objective of the module docstring for one controller object; JSON-ready.

    Parameters
    ----------
    controller : Controller
        The candidate (it pickles when `workers` > 1 and its law is not a static gain).
    grid, range_mps, workers : int, float, int
        The region of attraction's points per axis, half-width [m/s] and processes.

    Returns
    -------
    dict
        converged (the objective), of (its maximum), roa_converged, plants_converged (name -> bool) and
        rms_lateral_error_m (the nominal paper case's, the tie-break).
    """
    reference, params = paper_reference(), VehicleParams()
    control_dt = 1.0 / CONTROL_HZ
    cases = {}
    for plant_name, (plant, delay_s) in PLANTS.items():  # nominal first: a design that raises fails here, at once
        law = controller.design(reference, params)
        run = simulate_tracking(reference, law, PAPER_CASE_ERROR, plant, control_dt=control_dt, delay_s=delay_s)
        cases[plant_name] = tracking_figures(run)
    roa = controller_region_of_attraction(
        controller, reference, params, params, grid, range_mps, control_dt=control_dt, workers=workers
    )
    others = {name: bool(case["converged"]) for name, case in cases.items() if name != "nominal"}
    roa_converged = int(np.count_nonzero(roa.converged))
    return {
        "converged": roa_converged + sum(others.values()),
        "of": int(roa.converged.size) + len(others),
        "roa_converged": roa_converged,
        "plants_converged": others,
        "rms_lateral_error_m": float(cases["nominal"]["rms_lateral_error_m"]),
    }


def _rank(trial: dict) -> tuple:
    """The sort key of a trial, higher is better: converged runs, then the lower RMS lateral error."""
    score = trial["score"]
    if score is None:
        return (-1, -math.inf)
    rms = score["rms_lateral_error_m"]
    return (score["converged"], -rms if math.isfinite(rms) else -math.inf)


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0]}" if text else type(error).__name__


def _check(budget, grid, range_mps, workers, seed) -> None:
    def whole(value, low):
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= low

    if not whole(budget, 1):
        raise ValueError(f"budget must be an integer >= 1, got {budget!r}")
    if not whole(grid, 2):
        raise ValueError(f"grid must be an integer >= 2, got {grid!r}")
    if not (isinstance(range_mps, (int, float)) and 0.0 < range_mps < math.inf):
        raise ValueError(f"range_mps must be a positive finite speed, got {range_mps!r}")
    if not whole(workers, 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if not whole(seed, 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")


def tune(ref_or_class, budget=8, grid=5, range_mps=4.0, workers=2, seed=0, progress=None) -> dict:
    """Tune one controller on the budget and objective of the module docstring; JSON-ready.

    Parameters
    ----------
    ref_or_class : ControllerRef, type or str
        The controller: a ref, a `Controller` subclass or a name `resolve_controller` takes.
    budget : int
        Candidate evaluations, the shipped one included.
    grid : int
        Region-of-attraction points per axis.
    range_mps : float
        Its half-width in dv0 and du0 [m/s].
    workers : int
        Processes of each region of attraction (`controller_region_of_attraction`).
    seed : int
        The Sobol sequence's scrambling seed.
    progress : callable, optional
        `progress(what)` is told each candidate.

    Returns
    -------
    dict
        controller, rule (budget, grid, range_mps, seed), space, note (NOTHING_TO_TUNE or None), shipped and best
        (each a trial: candidate, parameters, score, reason) and trials (every one, in order).

    Raises
    ------
    ValueError
        A bad argument, or a `tunable` that is not a space (`tunable_space`): one line.
    """
    _check(budget, grid, range_mps, workers, seed)
    say = progress or (lambda what: None)
    name, cls = controller_class(ref_or_class)
    space = tunable_space(cls)
    shipped = shipped_parameters(cls, space)
    ungated_keywords = dict(getattr(cls, "ungated", {}) or {})
    trials = []
    chosen_list = candidates(space, budget, seed)
    for index, chosen in enumerate(chosen_list):
        parameters = dict(shipped) if chosen is None else chosen
        try:  # ungated (`Controller.ungated`): the objective judges a candidate, not its own checks
            controller = cls(**{**ungated_keywords, **(chosen or {})})
            score, reason = score_candidate(controller, grid, range_mps, workers), None
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001 - a candidate that cannot be designed (or exits) is a failed trial
            score, reason = None, _one_line(error)
        trial = {"candidate": index, "parameters": parameters, "score": score, "reason": reason}
        trials.append(trial)
        outcome = f"{score['converged']} of {score['of']} converged" if score else f"failed: {reason}"
        shipped_text = " (shipped)" if index == 0 else ""
        say(f"{name}: trial {index + 1}/{len(chosen_list)}, candidate {index}{shipped_text}: {outcome}")
    best = max(range(len(trials)), key=lambda k: (_rank(trials[k]), -k))
    return {
        "controller": name,
        "rule": {"budget": budget, "grid": grid, "range_mps": float(range_mps), "seed": seed},
        "space": {key: list(spec[1:]) if spec[0] == "range" else list(spec[1]) for key, spec in space.items()},
        "note": None if space else NOTHING_TO_TUNE,
        "shipped": trials[0],
        "best": trials[best],
        "trials": trials,
    }


def _score_text(trial: dict) -> str:
    score = trial["score"]
    if score is None:
        return f"failed ({trial['reason']})"
    return f"{score['converged']}/{score['of']} (RMS {score['rms_lateral_error_m'] * 100:.2f} cm)"


def _parameters_text(parameters: dict) -> str:
    def value(v):
        if v is None:
            return "rule"
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    return ", ".join(f"{key}={value(v)}" for key, v in parameters.items()) or "-"


def table(results: dict) -> str:
    """A Markdown table of `tune` results by controller name: shipped and best scores and parameters."""
    lines = [
        "| controller | shipped | tuned | tuned candidate | tuned parameters | failed trials |",
        "|---|---|---|---|---|---|",
    ]
    for name, result in results.items():
        best = result["best"]
        failed = sum(trial["score"] is None for trial in result["trials"])
        tuned = result["note"] or _parameters_text(best["parameters"])
        lines.append(
            f"| {name} | {_score_text(result['shipped'])} | {_score_text(best)} | {best['candidate']} | {tuned} | "
            f"{failed} of {len(result['trials'])} |"
        )
    return "\n".join(lines) + "\n"
