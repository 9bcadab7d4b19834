"""The controller shoot-out (`swerve compare`): every controller on the same references, plants and scenarios.

Each controller designs its laws by its own stated rule, once (README, "Which
controller?"), and runs through the same loop, actuator layer and rates as
the scenario runner (control 120 Hz, integration 960 Hz). Measured for each:

- the paper case (70 km/h, 6 m to the left, dv0 = du0 = 0.3 m/s): whether it
  converges (`swerve.control.roa.CONVERGENCE_BOX`), max and RMS lateral error,
  max heading error, peak steering rate and torque;
- the region of attraction on a grid of (dv0, du0), the same criterion;
- robustness: the paper case on cars it was not designed for (mu 0.6, mass
  +20 %, a 50 ms actuator delay);
- ISO 3888-2: the highest entry speed of a list without a cone hit;
- the scenario library's verdicts on the engines asked for;
- the cost of a control step (median and 99th percentile of the law's call;
  for a static gain also its share of the compiled loop) and of a fresh design
  (the LPV gain's without its disk cache).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import time

import numpy as np

from swerve.control.controllers import ControllerRef, resolve_controller
from swerve.control.controllers.contained import contain
from swerve.control.controllers.lpv import LpvController
from swerve.control.design import PAPER_CASE_ERROR, design_on_reference
from swerve.control.laws import Law
from swerve.control.reference import ManeuverSpec, reference_maneuver
from swerve.control.roa import controller_region_of_attraction, converged_mask
from swerve.control.tracking import Status, simulate_tracking
from swerve.scenarios.episode.runner import run_episode
from swerve.scenarios.world.loader import library_names, load_scenario
from swerve.vehicle import VehicleParams
from swerve.vehicle.state import PSI, STEER, Y

CONTROL_HZ, INTEGRATION_HZ = 120, 960  # the scenario runner's rates
COMPARED = ("lpv", "lqr", "stanley", "mpc")
PLANTS = {  # name -> (the simulated car, the actuator delay [s]); every law is designed for VehicleParams()
    "nominal": (VehicleParams(), 0.0),
    "mu 0.6": (VehicleParams(mu=0.6), 0.0),
    "mass +20 %": (VehicleParams().replace(mass=1.2 * VehicleParams().mass), 0.0),
    "50 ms delay": (VehicleParams(), 0.05),
}


@dataclasses.dataclass(frozen=True)
class CompareOptions:
    """What `compare` runs (README, "Which controller?"); the defaults are the published table's.

    `controllers` holds names or `ControllerRef`s (`--controllers` resolves
    them while parsing); `compare` resolves each name once and passes the
    objects on. The record in the result holds the names.
    """

    controllers: tuple = COMPARED
    roa_grid: int = 9
    roa_range_mps: float = 4.0
    iso_speeds_kmh: tuple = (40.0, 44.0, 48.0, 52.0, 56.0, 60.0, 64.0)
    scenarios: tuple | None = None  # None: the whole library
    engines: tuple = ("highway-env", "sumo")
    seeds: tuple = (0,)
    workers: int = 2


class TimedLaw(Law):
    """A law whose every `command` call is timed (wall clock, perf_counter) into `durations_s`."""

    def __init__(self, law: Law):
        self.law, self.identity, self.static_gain = law, law.identity, None
        self.durations_s: list[float] = []

    def command(self, time_s, state, reference_state, reference_input):
        started = time.perf_counter()
        raw = self.law.command(time_s, state, reference_state, reference_input)
        self.durations_s.append(time.perf_counter() - started)
        return raw


def paper_reference():
    """The paper's maneuver at the runner's integration step."""
    return reference_maneuver(ManeuverSpec(dt_s=1.0 / INTEGRATION_HZ), VehicleParams())


def tracking_figures(run) -> dict:
    """The paper-case columns of one closed-loop run (module docstring)."""
    errors = run.errors
    finite = np.all(np.isfinite(errors), axis=1)
    per_tick = INTEGRATION_HZ // CONTROL_HZ
    steer = run.commands[::per_tick, STEER]
    steer = steer[np.isfinite(steer)]
    converged = run.status == Status.RAN and bool(converged_mask(errors[-1:], np.array([int(run.status)]))[0])
    return {
        "status": run.status.name.lower(),
        "converged": converged,
        "max_lateral_error_m": float(np.max(np.abs(errors[finite, Y]))),
        "rms_lateral_error_m": float(np.sqrt(np.mean(errors[finite, Y] ** 2))),
        "max_heading_error_rad": float(np.max(np.abs(errors[finite, PSI]))),
        "peak_steer_rate_radps": float(np.max(np.abs(np.diff(steer))) * CONTROL_HZ) if steer.size > 1 else 0.0,
        "peak_torque_nm": float(np.nanmax(np.abs(run.commands[:, 1:]))),
    }


def _step_cost(controller, reference, params) -> dict:
    """The cost of a control step: the law's call (timed on the paper case) and,
    for a static gain, its compiled share.
    """
    law = controller.design(reference, params)
    dt = 1.0 / CONTROL_HZ
    if law.static_gain is not None:
        # the compiled loop with the gain against the same loop with a zero gain: the difference is the law
        zero = np.zeros_like(law.static_gain)
        simulate_tracking(reference, law, PAPER_CASE_ERROR, params, control_dt=dt)  # compiled already: warm
        timings = {}
        for name, gain in (("law", law.static_gain), ("zero", zero)):
            best = math.inf
            for _ in range(5):
                started = time.perf_counter()
                simulate_tracking(reference, gain, PAPER_CASE_ERROR, params, control_dt=dt)
                best = min(best, time.perf_counter() - started)
            timings[name] = best
        ticks = int(round(reference.t[-1] * CONTROL_HZ))
        python = TimedLaw(_PythonGain(law.static_gain))
        simulate_tracking(reference, python, PAPER_CASE_ERROR, params, control_dt=dt)
        return {
            "compiled_loop_per_step_us": timings["law"] / ticks * 1e6,
            "compiled_law_per_step_us": max(timings["law"] - timings["zero"], 0.0) / ticks * 1e6,
            **_percentiles(python.durations_s, "python_call"),
        }
    timed = TimedLaw(law)
    simulate_tracking(reference, timed, PAPER_CASE_ERROR, params, control_dt=dt)
    cost = _percentiles(timed.durations_s, "python_call")
    stats = getattr(law, "stats", None)  # a predictive law's own record of its solves (`mpc.MpcStats`)
    if stats is not None and stats.solve_wall_s:
        cost.update(_percentiles(stats.solve_wall_s, "solver"))
        cost.update({key: int(getattr(stats, key)) for key in ("ticks", "solves", "failures", "late", "fallbacks")})
    return cost


def _fresh_design_time(controller, reference, params) -> float:
    """How long designing the paper case's law takes [s]; the LPV gain's
    synthesis and verification without its cache.
    """
    started = time.perf_counter()
    if isinstance(controller, LpvController):
        design_on_reference(reference, params, controller.options, use_cache=False, check_paper_case=False)
    else:
        controller.design(reference, params)
    return time.perf_counter() - started


class _PythonGain(Law):
    """u = u0 + K dx evaluated in Python: what a static gain costs outside the compiled loop."""

    def __init__(self, gain):
        self.gain = gain

    def command(self, time_s, state, reference_state, reference_input):
        return reference_input + self.gain @ (state - reference_state)


def _percentiles(durations_s, name) -> dict:
    values = np.asarray(durations_s) * 1e6
    return {f"{name}_median_us": float(np.median(values)), f"{name}_p99_us": float(np.percentile(values, 99))}


def _episode(task) -> dict:
    """One scenario run of the comparison (in a sandbox's child process): its verdict and the few fields the
    table needs.

    The task's controller is the `ControllerRef` resolved in the parent: the
    child imports its class (`ControllerRef.cls`) and does not resolve the name again.
    """
    controller, scenario, overrides, engine, seed = task
    try:
        summary = run_episode(
            load_scenario(scenario, list(overrides), controller=controller), engine, seed=seed, video=False
        ).summary
        return {"passed": bool(summary["passed"]), "verdict": summary["verdict"]}
    except Exception as error:  # noqa: BLE001 - one failed episode is an outcome of the table, not its end
        return {"passed": False, "verdict": f"error: {type(error).__name__}: {error}"}


def _episode_tasks(options: CompareOptions, controllers: tuple[ControllerRef, ...]) -> list[tuple]:
    scenarios = options.scenarios if options.scenarios is not None else library_names()
    tasks = []
    for controller in controllers:
        for speed in options.iso_speeds_kmh:
            tasks.append((controller, "iso3888-2", (f"ego.speed_kmh={speed}",), "highway-env", 0))
        for scenario in scenarios:
            for engine in options.engines:
                for seed in options.seeds:
                    tasks.append((controller, scenario, (), engine, seed))
    return tasks


def measure(ref: ControllerRef, options: CompareOptions) -> dict:
    """The controller `ref`'s design time, step cost, paper case on every plant and region of attraction on the
    grid of `options` (in the sandbox's child process: `compare`); JSON-ready."""
    reference, params = paper_reference(), VehicleParams()
    measured = {}
    # contained: a user's controller that fails does so here, as one line (the processes of the region
    # of attraction below get the plain class, which has run by then)
    controller = contain(ref, period_s=1.0 / CONTROL_HZ, timed=False)
    measured["design_time_s"] = _fresh_design_time(controller, reference, params)
    measured["step_cost"] = _step_cost(controller, reference, params)
    cases = {}
    for plant_name, (plant, delay_s) in PLANTS.items():
        run = simulate_tracking(
            reference,
            controller.design(reference, params),
            PAPER_CASE_ERROR,
            plant,
            control_dt=1.0 / CONTROL_HZ,
            delay_s=delay_s,
        )
        cases[plant_name] = tracking_figures(run)
        if plant_name == "nominal":
            measured["trace"] = {
                "t_s": run.t[:: INTEGRATION_HZ // CONTROL_HZ].tolist(),
                "lateral_error_m": run.errors[:: INTEGRATION_HZ // CONTROL_HZ, Y].tolist(),
            }
    measured["paper_case"] = cases
    roa = controller_region_of_attraction(
        ref.cls(),
        reference,
        params,
        params,
        options.roa_grid,
        options.roa_range_mps,
        control_dt=1.0 / CONTROL_HZ,
        workers=options.workers,
    )
    measured["roa"] = {
        **roa.summary(),
        "dv0": roa.dv0.tolist(),
        "du0": roa.du0.tolist(),
        "converged": roa.converged.tolist(),
    }
    return measured


#: [s] What a controller's measurement (`measure`) simulates besides its region of attraction: the fresh
#: design's check, 12 step-cost runs and 4 paper cases of the 6 s paper maneuver.
_MEASURE_SIMULATED_S = 16 * 6.0


def measure_budget(options: CompareOptions, limits=None):
    """The `sandbox.Budget` of one controller's `measure`: sized from what it simulates (the region of
    attraction's grid shared by `options.workers` processes) plus one fresh design (`sandbox.episode_budget`),
    or `limits` (a `sweep.Limits`) when they say."""
    from swerve.scenarios.suite.sandbox import DESIGN_S, episode_budget

    simulated = _MEASURE_SIMULATED_S + options.roa_grid**2 * 6.0 / max(1, options.workers)
    episode_s = getattr(limits, "episode_s", None)
    design_s = getattr(limits, "design_s", None)
    sized = episode_budget(simulated, 1, None, design_s)
    run_s = episode_s if episode_s is not None else sized.run_s + (design_s or DESIGN_S)
    return dataclasses.replace(sized, run_s=run_s)


def _episodes_isolated(tasks, workers: int, limits) -> list[dict]:
    """`_episode` of each task in `workers` sandboxes, each task within its budget; in task order."""
    import threading

    from swerve.scenarios.suite.sandbox import Sandbox, episode_budget

    local = threading.local()
    sandboxes = []

    def one(task) -> dict:
        sandbox = getattr(local, "sandbox", None)
        if sandbox is None:
            sandbox = local.sandbox = Sandbox()
            sandboxes.append(sandbox)
        controller, scenario, overrides, engine, seed = task
        simulated = load_scenario(scenario, list(overrides), controller=controller).duration_s
        budget = episode_budget(simulated, 1, getattr(limits, "episode_s", None), getattr(limits, "design_s", None))
        done = sandbox.run("swerve.scenarios.suite.compare:_episode", (task,), budget)
        if done.status == "done" and isinstance(done.value, dict) and isinstance(done.value.get("passed"), bool):
            return {"passed": done.value["passed"], "verdict": str(done.value.get("verdict"))}
        return {"passed": False, "verdict": done.line() if done.status != "done" else "error: no verdict"}

    try:
        with concurrent.futures.ThreadPoolExecutor(workers) as pool:
            return list(pool.map(one, tasks))
    finally:
        for sandbox in sandboxes:
            sandbox.close()


def compare(options: CompareOptions, progress=None, limits=None) -> dict:
    """Every measurement of the module docstring for each controller of `options`; JSON-ready.

    `progress(what)` is told each stage. Each controller is measured in a child process of its own
    (`sandbox.Sandbox`, within `measure_budget`), one after the other, so that its timings are alone on the
    machine; its scenario runs then run in `options.workers` child processes, each within its episode budget
    (`limits`, a `sweep.Limits`: default sized from the simulated time). A controller whose measurement fails,
    ends its process or runs past its budget is left out of the tables, with its one-line reason in
    `not_measured`; a scenario run that does is a failed run with that reason as its verdict.
    """
    from swerve.scenarios.suite.sandbox import Sandbox

    say = progress or (lambda what: None)
    started = time.perf_counter()
    controllers = tuple(resolve_controller(c) for c in options.controllers)  # ValueError (one line) for a bad name
    results, not_measured = {}, {}
    for ref in controllers:
        say(
            f"{ref.name}: design, paper case, robustness and region of attraction ({options.roa_grid} x "
            f"{options.roa_grid}), in a process of its own"
        )
        with Sandbox() as sandbox:
            done = sandbox.run(
                "swerve.scenarios.suite.compare:measure",
                (ref, options),
                measure_budget(options, limits),
                what="measurement",
            )
        if done.status == "done" and isinstance(done.value, dict):
            results[ref.name] = done.value
        else:
            not_measured[ref.name] = done.line()
            say(f"{ref.name}: not measured: {done.line()}")
    measured = [ref for ref in controllers if ref.name in results]
    tasks = _episode_tasks(options, tuple(measured))
    say(f"{len(tasks)} episodes (ISO 3888-2 speeds and the scenario library) on {options.workers} processes")
    outcomes = _episodes_isolated(tasks, options.workers, limits) if tasks else []
    for name in results:
        results[name]["iso3888_2"] = {"speeds_kmh": list(options.iso_speeds_kmh), "passed": [], "verdicts": []}
        results[name]["library"] = {}
    for (ref, scenario, overrides, engine, seed), outcome in zip(tasks, outcomes):
        name = ref.name
        if scenario == "iso3888-2" and overrides:
            results[name]["iso3888_2"]["passed"].append(outcome["passed"])
            results[name]["iso3888_2"]["verdicts"].append(outcome["verdict"])
        else:
            results[name]["library"].setdefault(engine, []).append({"scenario": scenario, "seed": seed, **outcome})
    for name in results:
        iso = results[name]["iso3888_2"]
        passed = [speed for speed, ok in zip(iso["speeds_kmh"], iso["passed"]) if ok]
        iso["highest_passed_kmh"] = max(passed) if passed else None
    recorded = dataclasses.replace(options, controllers=tuple(ref.name for ref in controllers))  # names, as given
    return {
        "options": dataclasses.asdict(recorded),
        "control_hz": CONTROL_HZ,
        "integration_hz": INTEGRATION_HZ,
        "controllers": results,
        "not_measured": not_measured,
        "wall_time_s": time.perf_counter() - started,
    }
