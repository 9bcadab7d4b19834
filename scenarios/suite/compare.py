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
- one gate for all (`swerve.control.verify.gate`): the same time-varying and
  nonlinear checks, on the same friction-aware car family and with the same
  delay, of every controller's law on the paper's reference and on the ISO
  track's references, every controller run ungated (`Controller.ungated`);
- ISO 3888-2: the highest entry speed of a list without a cone hit, ungated,
  and the highest one whose law also passes the gate;
- the scenario library's verdicts on the engines asked for;
- each controller as shipped and tuned with the same budget of candidates on
  the same objective (`swerve.scenarios.suite.tune`): every measurement here
  but the library's scenarios, again for the tuned one;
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
from swerve.control.design import PAPER_CASE_ERROR, ROBUST_DESIGN, design_on_reference, family_exclusions, plant_family
from swerve.control.laws import Law
from swerve.control.reference import ManeuverSpec, reference_maneuver
from swerve.control.roa import controller_region_of_attraction, converged_mask
from swerve.control.synthesis import SynthesisInfeasible
from swerve.control.tracking import Status, simulate_tracking
from swerve.control.verify import gate as verify_gate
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
    tune_budget: int = 8  # candidates per controller (`swerve.scenarios.suite.tune`); 0: as shipped only
    tune_grid: int = 5
    tuned: tuple = ()  # ((name, ((keyword, value), ...)), ...): tuned parameters given (`--tuned`), not searched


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
    controller, scenario, overrides, engine, seed, gated = task
    try:
        controller = controller if gated else ungated(controller)  # here, in the child: the class is user code
        summary = run_episode(
            load_scenario(scenario, list(overrides), controller=controller), engine, seed=seed, video=False
        ).summary
        return {"passed": bool(summary["passed"]), "verdict": summary["verdict"]}
    except Exception as error:  # noqa: BLE001 - one failed episode is an outcome of the table, not its end
        return {"passed": False, "verdict": f"error: {type(error).__name__}: {error}"}


def _episode_tasks(options: CompareOptions, variants: dict) -> list[tuple]:
    """(key, controller, scenario, overrides, engine, seed, gated) of every scenario run: the ISO 3888-2 speeds
    for every variant, run ungated (`ungated`, applied in the child that runs it), and the library's scenarios for
    the shipped ones, gated as a user runs them."""
    scenarios = options.scenarios if options.scenarios is not None else library_names()
    tasks = []
    for key, ref in variants.items():
        for speed in options.iso_speeds_kmh:
            tasks.append((key, ref, "iso3888-2", (f"ego.speed_kmh={speed}",), "highway-env", 0, False))
        if key[1] != "shipped":
            continue
        for scenario in scenarios:
            for engine in options.engines:
                for seed in options.seeds:
                    tasks.append((key, ref, scenario, (), engine, seed, True))
    return tasks


def gate_family(reference, params: VehicleParams) -> tuple[list, list]:
    """(cars, exclusions): the robust design's family of `params` without the cars whose grip is below
    `reference`'s peak acceleration (`swerve.control.design.plant_family`), and the excluded ones with why."""
    family = plant_family(params, ROBUST_DESIGN, peak_accel_mps2=reference.peak_accel_mps2)
    return family, family_exclusions(params, ROBUST_DESIGN, reference.peak_accel_mps2)


def gate_on(controller, reference, params: VehicleParams, workers: int = 1) -> dict:
    """The one gate (`swerve.control.verify.gate`) of `controller`'s law along `reference` for the car `params`,
    its runs split over `workers` processes; JSON-ready."""
    family, excluded = gate_family(reference, params)
    return verify_gate(
        controller, reference, params, family, exclusions=excluded, control_dt=1.0 / CONTROL_HZ, workers=workers
    )


def measure(ref: ControllerRef, options: CompareOptions) -> dict:
    """The controller `ref`'s design time, step cost, paper case on every plant, region of attraction on the
    grid of `options` and gate on the paper's reference (in the sandbox's child process: `compare`); JSON-ready."""
    reference, params = paper_reference(), VehicleParams()
    ref = ungated(ref)  # here, in the child: the class is user code, never imported by the parent
    measured = {}
    # contained: a user's controller that fails does so here, as one line (the processes of the region
    # of attraction below get the plain controller, which has run by then)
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
        ref.create(),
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
    measured["gate"] = gate_on(ref.create(), reference, params, options.workers)
    return measured


def iso_gate(ref: ControllerRef, speed_kmh: float) -> dict:
    """The gate of `ref`'s law on the ISO 3888-2 track's reference at `speed_kmh` (in a sandbox's child); JSON-ready.

    The reference and car are the episode's (`track_drive.track_reference`):
    what the ungated run at that speed drove.
    """
    from swerve.scenarios.drive.track_drive import track_reference

    ref = ungated(ref)  # here, in the child: the class is user code
    spec = load_scenario("iso3888-2", [f"ego.speed_kmh={speed_kmh:g}"], controller=ref)
    params = VehicleParams(mu=spec.road.mu)
    reference, reason = track_reference(spec, params)
    if reference is None:
        return {"passed": False, "failed": [f"no reference: {reason}"]}
    controller = contain(ref, period_s=1.0 / CONTROL_HZ, timed=False)
    try:
        return gate_on(controller, reference, params)
    except SynthesisInfeasible as error:
        return {"passed": False, "failed": [f"no law: {error}"]}


#: The runs of one gate (`swerve.control.verify.gate`): the paper case on each of the family's 9 cars, the
#: delayed one, and the linear checks' 9 (one from no error, one per error state).
GATE_RUNS = 9 + 1 + 9
#: [s] What a controller's measurement (`measure`) simulates besides its region of attraction: the fresh
#: design's check, 12 step-cost runs and 4 paper cases of the 6 s paper maneuver, and the gate's runs.
_MEASURE_SIMULATED_S = (16 + GATE_RUNS) * 6.0


def measure_budget(options: CompareOptions, limits=None):
    """The `sandbox.Budget` of one controller's `measure`: sized from what it simulates (the region of
    attraction's grid shared by `options.workers` processes) plus one fresh design (`_budget`),
    or `limits` (a `sweep.Limits`) when they say."""
    return _budget(_MEASURE_SIMULATED_S + options.roa_grid**2 * 6.0 / max(1, options.workers), 1, limits)


def _budget(simulated_s: float, designs: int, limits):
    """A `sandbox.Budget` for a task that simulates `simulated_s` [s] and makes `designs` fresh designs."""
    from swerve.scenarios.suite.sandbox import DESIGN_S, episode_budget

    episode_s = getattr(limits, "episode_s", None)
    design_s = getattr(limits, "design_s", None)
    sized = episode_budget(simulated_s, 1, None, design_s)
    run_s = episode_s if episode_s is not None else sized.run_s + designs * (design_s or DESIGN_S)
    return dataclasses.replace(sized, run_s=run_s)


def _isolated(tasks, workers: int, limits) -> list:
    """Each task (function path, arguments, `sandbox.Budget`, what) in `workers` sandboxes; their `Done`s,
    in task order."""
    import threading

    from swerve.scenarios.suite.sandbox import Sandbox

    local = threading.local()
    sandboxes = []

    def one(task):
        sandbox = getattr(local, "sandbox", None)
        if sandbox is None:
            sandbox = local.sandbox = Sandbox()
            sandboxes.append(sandbox)
        function, arguments, budget, what = task
        return sandbox.run(function, arguments, budget, what=what)

    try:
        with concurrent.futures.ThreadPoolExecutor(max(1, workers)) as pool:
            return list(pool.map(one, tasks))
    finally:
        for sandbox in sandboxes:
            sandbox.close()


def _episodes_isolated(tasks, workers: int, limits) -> list[dict]:
    """`_episode` of each task in `workers` sandboxes, each task within its budget; in task order."""
    from swerve.scenarios.suite.sandbox import episode_budget

    jobs = []
    for task in tasks:
        controller, scenario, overrides, engine, seed, _ = task
        simulated = load_scenario(scenario, list(overrides), controller=controller).duration_s
        budget = episode_budget(simulated, 1, getattr(limits, "episode_s", None), getattr(limits, "design_s", None))
        jobs.append(("swerve.scenarios.suite.compare:_episode", (task,), budget, "episode"))
    outcomes = []
    for done in _isolated(jobs, workers, limits):
        if done.status == "done" and isinstance(done.value, dict) and isinstance(done.value.get("passed"), bool):
            outcomes.append({"passed": done.value["passed"], "verdict": str(done.value.get("verdict"))})
        else:
            outcomes.append({"passed": False, "verdict": done.line() if done.status != "done" else "error: no verdict"})
    return outcomes


def _gate_outcome(done) -> dict:
    if done.status == "done" and isinstance(done.value, dict) and isinstance(done.value.get("passed"), bool):
        return done.value
    return {"passed": False, "failed": [done.line() if done.status != "done" else "error: no gate result"]}


def _iso_gates(variants, results, options, limits) -> None:
    """The ISO 3888-2 gates of every variant, from its highest passed speed down to the first verified one.

    A speed whose run failed, or below the highest verified one, is not
    gated (its flag is None): the verified top speed is all the table reads.
    The variants are gated side by side in `options.workers` sandboxes.
    """
    pending = {}
    for key in variants:
        iso = results[key]["iso3888_2"]
        passed = [speed for speed, ok in zip(iso["speeds_kmh"], iso["passed"]) if ok]
        iso["verified"] = [None] * len(iso["speeds_kmh"])
        iso["gates"] = [None] * len(iso["speeds_kmh"])
        iso["highest_verified_kmh"] = None
        pending[key] = sorted(passed, reverse=True)
    simulated = GATE_RUNS * 12.0  # an ISO 3888-2 reference lasts about 12 s
    while any(pending.values()):
        round_keys = [key for key, speeds in pending.items() if speeds]
        jobs = [
            (
                "swerve.scenarios.suite.compare:iso_gate",
                (variants[key], pending[key][0]),
                _budget(simulated, 1, limits),
                "gate",
            )
            for key in round_keys
        ]
        for key, done in zip(round_keys, _isolated(jobs, options.workers, limits)):
            speed = pending[key].pop(0)
            iso = results[key]["iso3888_2"]
            index = iso["speeds_kmh"].index(speed)
            outcome = _gate_outcome(done)
            iso["gates"][index] = {
                "passed": outcome["passed"],
                "failed": outcome.get("failed", []),
                "family_excluded": outcome.get("family_excluded", []),
            }
            iso["verified"][index] = outcome["passed"]
            if outcome["passed"]:
                iso["highest_verified_kmh"] = speed
                pending[key] = []


def _tuned_refs(controllers, options, say, limits) -> tuple[dict, dict]:
    """(name -> tuning record, name -> tuned `ControllerRef`): each controller tuned with the same budget
    (`swerve.scenarios.suite.tune.tune`) in a sandbox, or its parameters from `options.tuned`."""
    given = {name: dict(parameters) for name, parameters in options.tuned}
    records, refs = {}, {}
    for ref in controllers:
        if ref.name in given:
            records[ref.name] = {"given": True, "parameters": given[ref.name]}
        elif options.tune_budget > 0:
            say(f"{ref.name}: tuning, {options.tune_budget} candidates, in a process of its own")
            runs = options.tune_budget * (options.tune_grid**2 / max(1, options.workers) + 3)
            done = _isolated(
                [
                    (
                        "swerve.scenarios.suite.tune:tune",
                        (ref, options.tune_budget, options.tune_grid, options.roa_range_mps, options.workers),
                        _budget(runs * 6.0, options.tune_budget, limits),
                        "tuning",
                    )
                ],
                1,
                limits,
            )[0]
            if done.status != "done" or not isinstance(done.value, dict):
                records[ref.name] = {"error": done.line()}
                continue
            records[ref.name] = done.value
        else:
            continue
        record = records[ref.name]
        best = record.get("best") or {}
        if record.get("given"):
            parameters = record["parameters"]
            if not parameters:
                continue  # given as the shipped one
        elif best.get("candidate", 0) != 0 and best.get("score") is not None:
            parameters = best["parameters"]
        else:
            continue  # the shipped candidate is the best: the tuned controller is the shipped one
        try:  # a parameter None is the controller's own rule: the constructor's default
            refs[ref.name] = ref.with_options(**{key: value for key, value in parameters.items() if value is not None})
        except ValueError as error:
            record["error"] = str(error)
    return records, refs


def compare(options: CompareOptions, progress=None, limits=None) -> dict:
    """Every measurement of the module docstring for each controller of `options`; JSON-ready.

    `progress(what)` is told each stage. Each controller is tuned (when
    `options.tune_budget` > 0) and measured as shipped and as tuned in a
    child process of its own (`sandbox.Sandbox`, within `measure_budget`), one
    after the other, so that its timings are alone on the machine; its
    scenario runs and its ISO gates then run in `options.workers` child
    processes, each within its budget (`limits`, a `sweep.Limits`: default
    sized from the simulated time). A controller whose measurement fails,
    ends its process or runs past its budget is left out of the tables, with
    its one-line reason in `not_measured`; a scenario run that does is a
    failed run with that reason as its verdict.
    """
    from swerve.scenarios.suite.sandbox import Sandbox

    say = progress or (lambda what: None)
    started = time.perf_counter()
    controllers = tuple(resolve_controller(c) for c in options.controllers)  # ValueError (one line) for a bad name
    tunings, tuned_refs = _tuned_refs(controllers, options, say, limits)
    variants = {}  # (name, "shipped" | "tuned") -> the ref it runs ungated
    for ref in controllers:
        variants[(ref.name, "shipped")] = ref
        if ref.name in tuned_refs:
            variants[(ref.name, "tuned")] = tuned_refs[ref.name]
    results, not_measured = {}, {}
    for key, ref in variants.items():
        label = ref.name if key[1] == "shipped" else f"{ref.name}, tuned"
        say(
            f"{label}: design, paper case, robustness, region of attraction ({options.roa_grid} x "
            f"{options.roa_grid}) and gate, in a process of its own"
        )
        with Sandbox() as sandbox:
            done = sandbox.run(
                "swerve.scenarios.suite.compare:measure",
                (ref, options),
                measure_budget(options, limits),
                what="measurement",
            )
        if done.status == "done" and isinstance(done.value, dict):
            results[key] = done.value
        else:
            not_measured[label] = done.line()
            say(f"{label}: not measured: {done.line()}")
    measured = {key: ref for key, ref in variants.items() if key in results}
    tasks = _episode_tasks(options, measured)
    say(f"{len(tasks)} episodes (ISO 3888-2 speeds and the scenario library) on {options.workers} processes")
    outcomes = _episodes_isolated([task[1:] for task in tasks], options.workers, limits) if tasks else []
    for key in results:
        results[key]["iso3888_2"] = {"speeds_kmh": list(options.iso_speeds_kmh), "passed": [], "verdicts": []}
        results[key]["library"] = {}
    for (key, _, scenario, overrides, engine, seed, _), outcome in zip(tasks, outcomes):
        if scenario == "iso3888-2" and overrides:
            results[key]["iso3888_2"]["passed"].append(outcome["passed"])
            results[key]["iso3888_2"]["verdicts"].append(outcome["verdict"])
        else:
            results[key]["library"].setdefault(engine, []).append({"scenario": scenario, "seed": seed, **outcome})
    for key in results:
        iso = results[key]["iso3888_2"]
        passed = [speed for speed, ok in zip(iso["speeds_kmh"], iso["passed"]) if ok]
        iso["highest_passed_kmh"] = max(passed) if passed else None
    say("the ISO 3888-2 gates, from each controller's highest passed speed down")
    _iso_gates(measured, results, options, limits)
    table = {}
    for (name, variant), measurement in results.items():
        entry = table.setdefault(name, {})
        if variant == "shipped":
            entry.update(measurement)
        else:
            entry["tuned"] = {"options": dict(variants[(name, variant)].options), **measurement}
    for name, record in tunings.items():
        if name in table:
            table[name]["tuning"] = record
    recorded = dataclasses.replace(options, controllers=tuple(ref.name for ref in controllers))  # names, as given
    return {
        "options": dataclasses.asdict(recorded),
        "control_hz": CONTROL_HZ,
        "integration_hz": INTEGRATION_HZ,
        "rule": FAIRNESS_RULE,
        "controllers": table,
        "not_measured": not_measured,
        "wall_time_s": time.perf_counter() - started,
    }


#: What every controller of the comparison gets alike; printed beside the tables.
FAIRNESS_RULE = (
    "Every controller gets the same rule: its law designed for the nominal car on the same references; the same "
    "tuning budget and objective (swerve.scenarios.suite.tune); the same gate (swerve.control.verify.gate: the "
    "time-varying and nonlinear checks on the same friction-aware car family, with the same 50 ms delay), run "
    "ungated and flagged verified or not; the same loop, actuator layer and rates."
)


def ungated(ref: ControllerRef) -> ControllerRef:
    """`ref` with its class's `Controller.ungated` keywords added: it hands out the law its own checks would
    refuse, and the one gate judges it like every other. It imports the class: only a sandbox's child calls it."""
    extra = getattr(ref.cls, "ungated", {}) or {}
    return ref.with_options(**{**extra, **dict(ref.options)}) if extra else ref
