"""Linear time-varying MPC on the exact linearization of the reference, solved each control tick with cvxpy.

Formulation (docs/controllers-mpc.md has the rules, the reasons and the measured figures):

* **Prediction model.** The error dynamics dx' = A~(t) dx + B~(t) du of the
  exact linearization (`swerve.control.linearize`, `Linearization.exact`),
  the full 8-state model with both axle torques as inputs. It is made
  discrete once per reference, at design time: a zero-order hold over every
  control period along the reference (the matrices frozen over one period),
  composed over the node spacing (`MpcOptions.node_s`, 0.05 s), so that a
  node's transition follows the reference's variation inside the node.
* **Decision variables** (scaled to order one): the error states at the N + 1
  nodes and the input deviations du_k from the reference input u0 over the N
  nodes, each held over its node.
* **Cost.** Bryson's rule: a state at `tolerance_scale` (3) times its
  convergence-box tolerance (`swerve.control.roa.CONVERGENCE_BOX`), an input
  deviation at its actuator limit, and a steering-deviation rate at the
  steering-rate limit each cost 1; the wheel speeds are not weighted. A
  terminal cost from the discrete Riccati equation (DARE) of the node model
  at the window's end (stage weights without the rate term).
* **Constraints** on the absolute commands u0 + du at every node: the
  steering angle, the steering rate (between nodes over the node spacing;
  from the previous command over one control period for the first node,
  which is what the car gets one period after the previous one), the front
  and rear torque ranges of `swerve.control.actuators.ActuatorLimits`.
* **One parametrised problem per law** (DPP; `cp.sum_squares(L @ z)`, never
  `quad_form` of a parametric expression), built at design time; at each tick
  only its Parameters are set and it is solved with `warm_start=True`:
  CLARABEL by default (cvxpy keeps the solver and updates its data), or OSQP
  (warm-started from the previous iterate, polishing off explicitly).
* **Fallback.** When the solver raises, reports a status other than optimal
  (or optimal_inaccurate), or the tick's computation took longer than the
  deadline (the control period: in simulation the plant does not wait, so the
  command would have come too late), the law returns the previous plan's
  input for this time (its deviation at the node containing this time, on
  this tick's reference input) if the plan still covers it, else the
  reference input u0 (the feed-forward). Every returned command is then
  projected onto the steering angle, steering rate and torque limits. The law
  counts solves, failures, late solves and fallbacks and keeps every solve's
  wall time and every returned command with its time.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import cvxpy as cp
import numpy as np
import scipy.linalg

from swerve.vehicle import N_INPUTS, N_STATES, VehicleParams
from swerve.vehicle.state import OMEGA_F, OMEGA_R, PSI, STEER, TAU_F, TAU_R, R, U, V, X, Y

from ..actuators import ActuatorLimits
from ..laws import Law
from ..linearize import linearize
from ..reference import Reference
from ..roa import CONVERGENCE_BOX
from .base import Controller

SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
SOURCES = ("solve", "plan", "feed-forward")  # where a returned command came from
_BOX_STATES = {"v": V, "u": U, "r": R, "x_L": X, "y_L": Y, "psi": PSI}


@dataclasses.dataclass(frozen=True)
class MpcOptions:
    """How the MPC is made.

    Attributes
    ----------
    nodes : int
        Prediction nodes N (the horizon is N node_s).
    node_s : float
        Node spacing [s]; rounded to a whole number of control periods.
    control_dt_s : float
        The control period the law is called at [s] (the runner's 120 Hz): the
        first node's steering-rate bound and the default deadline.
    tolerance_scale : float
        Bryson's rule: a state error of `tolerance_scale` times its
        convergence-box tolerance costs as much as an input at its limit.
    state_weight : float
        Multiplies every state weight (stage and terminal); 0 is the
        negative control (no feedback).
    rate_weight : float
        Weight of the rate of the steering *deviation* from the reference's
        at the steering-rate limit (per node; the first node's over one
        control period from the previous command's deviation); 0 for none.
        The reference's own steering rate is not penalised (it would pull
        the car off its reference).
    solver : str
        "CLARABEL" (interior point; cvxpy keeps the solver and updates its
        data, there is no iterate warm start) or "OSQP" (ADMM, warm-started
        from the previous solution). CLARABEL by default: OSQP needs
        thousands of iterations on this QP when the steering rate or the
        torque limits are active (docs/controllers-mpc.md).
    eps : float
        OSQP's absolute and relative tolerances (CLARABEL keeps its defaults).
    max_iter : int
        OSQP's iteration limit.
    polish : bool
        OSQP's polishing (passed explicitly: cvxpy would turn it on whenever
        the matrices change).
    deadline_s : float or None
        A tick whose computation takes longer is late and takes the fallback;
        None for the control period, math.inf for no deadline.
    limits : ActuatorLimits
        The constraints (the actuator layer's limits).
    """

    nodes: int = 20
    node_s: float = 0.05
    control_dt_s: float = 1.0 / 120.0
    tolerance_scale: float = 3.0
    state_weight: float = 1.0
    rate_weight: float = 1.0
    solver: str = "CLARABEL"
    eps: float = 1e-5
    max_iter: int = 4000
    polish: bool = False
    deadline_s: float | None = None
    limits: ActuatorLimits = ActuatorLimits()

    def __post_init__(self) -> None:
        if self.nodes < 1 or self.node_s <= 0.0 or self.control_dt_s <= 0.0:
            raise ValueError("nodes, node_s and control_dt_s must be positive")
        if self.node_s < self.control_dt_s * (1 - 1e-9):
            raise ValueError(f"node_s {self.node_s} s is shorter than the control period {self.control_dt_s} s")
        if not (0.0 < self.tolerance_scale < math.inf and self.state_weight >= 0.0):
            raise ValueError("tolerance_scale must be positive and finite and state_weight not negative")
        if not 0.0 <= self.rate_weight < math.inf:
            raise ValueError(f"rate_weight must be a finite number >= 0, got {self.rate_weight!r}")
        if self.solver not in ("OSQP", "CLARABEL"):
            raise ValueError(f"solver must be OSQP or CLARABEL, got {self.solver!r}")

    @property
    def deadline(self) -> float:
        """The deadline [s] a tick's computation must meet."""
        return self.control_dt_s if self.deadline_s is None else float(self.deadline_s)


DEFAULT_MPC = MpcOptions()


def bryson_weights(options: MpcOptions, params: VehicleParams):
    """State and input scales and the scaled stage weight of Bryson's rule.

    From `options` (its `tolerance_scale`, `state_weight` and `limits`).
    Returns (state_scale (8,), input_scale (3,), q (8,)): the decision
    variables are z = dx / state_scale and w = du / input_scale, and the stage
    cost is sum(q z^2) + sum(w^2). A weighted state's scale is its
    convergence-box tolerance, so that q = state_weight / tolerance_scale^2;
    a wheel speed's scale is the longitudinal tolerance over the wheel radius,
    with no weight. An input's scale is its actuator limit (the larger
    magnitude of the torque range).
    """
    state_scale = np.empty(N_STATES)
    q = np.zeros(N_STATES)
    for name, index in _BOX_STATES.items():
        state_scale[index] = CONVERGENCE_BOX[name]
        q[index] = options.state_weight / options.tolerance_scale**2
    state_scale[[OMEGA_F, OMEGA_R]] = CONVERGENCE_BOX["v"] / params.wheel_radius
    lim = options.limits
    input_scale = np.array(
        [lim.steer_max_rad, max(abs(v) for v in lim.tau_front_nm), max(abs(v) for v in lim.tau_rear_nm)]
    )
    return state_scale, input_scale, q


def discretize(a, b, step_s):
    """Zero-order-hold (A_d, B_d) of batches a (T, n, n), b (T, n, m) over `step_s` [s]."""
    n, m = a.shape[-1], b.shape[-1]
    block = np.zeros((a.shape[0], n + m, n + m))
    block[:, :n, :n] = a * step_s
    block[:, :n, n:] = b * step_s
    e = scipy.linalg.expm(block)
    return e[:, :n, :n], e[:, :n, n:]


def compose(ad, bd, steps):
    """Transition over `steps` consecutive periods from each start j: (Phi_j, Gamma_j), input held.

    `ad` (T, n, n), `bd` (T, n, m) are per-period discrete models; the result
    has the same length T, the last ones holding the final period's model.
    """
    total = ad.shape[0]
    phi = np.broadcast_to(np.eye(ad.shape[1]), ad.shape).copy()
    gamma = np.zeros_like(bd)
    for step in range(steps):
        index = np.minimum(np.arange(total) + step, total - 1)
        phi = ad[index] @ phi
        gamma = ad[index] @ gamma + bd[index]
    return phi, gamma


@dataclasses.dataclass
class MpcStats:
    """What a law did over its calls.

    Attributes
    ----------
    ticks : int
        Calls of `command`.
    solves : int
        Solver calls.
    failures : int
        Solves that raised or ended with a status outside optimal / optimal_inaccurate.
    late : int
        Solves that succeeded but whose tick took longer than the deadline.
    fallbacks : int
        Ticks that returned the fallback (failures + late).
    solve_wall_s : list of float
        Wall time of each solver call (cvxpy's `solve`) [s].
    solver_s : list of float
        The solver's own report of its time for each successful call [s]
        (OSQP's is its run time; CLARABEL 0.11's grows with the number of
        data updates, so it is no measure there).
    compute_s : list of float
        Wall time of each tick up to the solution (parameters set and solved) [s].
    tick_wall_s : list of float
        Wall time of each whole `command` call [s].
    times_s, commands, sources : lists
        Each returned command (3,) with its time [s] and where it came from (`SOURCES`).
    max_violation : float
        The solver's largest violation of a constraint before projection, in
        the scaled units (steering / 0.6 rad, torque / its limit).
    """

    ticks: int = 0
    solves: int = 0
    failures: int = 0
    late: int = 0
    fallbacks: int = 0
    solve_wall_s: list = dataclasses.field(default_factory=list, repr=False)
    solver_s: list = dataclasses.field(default_factory=list, repr=False)
    compute_s: list = dataclasses.field(default_factory=list, repr=False)
    tick_wall_s: list = dataclasses.field(default_factory=list, repr=False)
    times_s: list = dataclasses.field(default_factory=list, repr=False)
    commands: list = dataclasses.field(default_factory=list, repr=False)
    sources: list = dataclasses.field(default_factory=list, repr=False)
    max_violation: float = 0.0

    def summary(self) -> dict:
        """JSON-ready counters and the median and 99th percentile of the timings [ms]."""

        def pct(values, q):
            return float(np.percentile(values, q) * 1e3) if values else None

        return {
            "ticks": self.ticks,
            "solves": self.solves,
            "failures": self.failures,
            "late": self.late,
            "fallbacks": self.fallbacks,
            "solve_ms_median": pct(self.solve_wall_s, 50),
            "solve_ms_p99": pct(self.solve_wall_s, 99),
            "solver_ms_median": pct(self.solver_s, 50),
            "solver_ms_p99": pct(self.solver_s, 99),
            "tick_ms_median": pct(self.tick_wall_s, 50),
            "tick_ms_p99": pct(self.tick_wall_s, 99),
            "max_violation_scaled": self.max_violation,
        }


class MpcLaw(Law):
    """The LTV-MPC along one reference (module docstring); its problem is built once, here.

    Attributes
    ----------
    problem : cvxpy.Problem
        The parametrised QP.
    stats : MpcStats
    design_s : dict
        Wall times of the design's parts [s].
    clock : callable
        The clock a tick is timed on, against the deadline and into `stats` [s]:
        `time.perf_counter`; a test may put its own (a virtual clock) in its place.
    """

    def __init__(self, reference: Reference, params: VehicleParams, options: MpcOptions, identity: dict):
        started = time.perf_counter()
        self.options = options
        self.identity = dict(identity)
        self.design_s = {}
        dt = reference.spec.dt_s
        self.stride = max(1, int(round(options.control_dt_s / dt)))
        self.grid_s = self.stride * dt  # the design's time grid: the control period, on reference samples
        self.per_node = max(1, int(round(options.node_s / self.grid_s)))
        self.node_s = self.per_node * self.grid_s
        n = options.nodes

        lin = linearize(reference, params, self.stride)
        a, b = lin.exact()
        self.design_s["linearize"] = time.perf_counter() - started
        mark = time.perf_counter()
        pad = n * self.per_node + 1
        last = a.shape[0] - 1
        index = np.minimum(np.arange(a.shape[0] + pad), last)  # beyond the end: the last sample held
        ad, bd = discretize(a[index], b[index], self.grid_s)
        phi, gamma = compose(ad, bd, self.per_node)
        self.state_scale, self.input_scale, q = bryson_weights(options, params)
        sx, su = self.state_scale, self.input_scale
        self.a_nodes = phi * (1.0 / sx)[None, :, None] * sx[None, None, :]
        self.b_nodes = gamma * (1.0 / sx)[None, :, None] * su[None, None, :]
        self.u0_grid = reference.inputs[np.minimum(np.arange(index.size) * self.stride, reference.inputs.shape[0] - 1)]
        self.design_s["discretize"] = time.perf_counter() - mark
        mark = time.perf_counter()
        self.terminal = self._terminal_factors(q)
        self.design_s["dare"] = time.perf_counter() - mark
        mark = time.perf_counter()
        self._build(q)
        self.design_s["build"] = time.perf_counter() - mark
        mark = time.perf_counter()
        self.stats = MpcStats()
        self.clock = time.perf_counter
        self.reset()
        self._solve_once()  # compile the problem now, not at the first tick
        self.design_s["compile"] = time.perf_counter() - mark
        self.design_s["total"] = time.perf_counter() - started

    # -- design -------------------------------------------------------------------------------
    def _terminal_factors(self, q):
        """L_j with L_j^T L_j the DARE solution of the node model starting at grid point j (every node's start)."""
        count = self.a_nodes.shape[0]
        factors = np.zeros((count, N_STATES, N_STATES))
        if not np.any(q > 0):
            return factors  # no state weight: no cost-to-go
        weight, r = np.diag(q), np.eye(N_INPUTS)
        for j in range(0, count, self.per_node):
            p = scipy.linalg.solve_discrete_are(self.a_nodes[j], self.b_nodes[j], weight, r)
            p = 0.5 * (p + p.T)
            values, vectors = np.linalg.eigh(p)
            factor = (vectors * np.sqrt(np.clip(values, 0.0, None))).T  # factor^T factor = p
            factors[j : j + self.per_node] = factor
        return factors

    def _build(self, q):
        n, opt, lim = self.options.nodes, self.options, self.options.limits
        su = self.input_scale
        self.z = cp.Variable((n + 1, N_STATES), name="z")
        self.w = cp.Variable((n, N_INPUTS), name="w")
        self.p_a = cp.Parameter((n * N_STATES, N_STATES), name="A")
        self.p_b = cp.Parameter((n * N_STATES, N_INPUTS), name="B")
        self.p_z0 = cp.Parameter(N_STATES, name="z0")
        self.p_u0 = cp.Parameter((n, N_INPUTS), name="u0")  # reference input at the nodes, scaled
        self.p_prev = cp.Parameter(name="previous_steer")  # scaled
        self.p_prev_dev = cp.Parameter(name="previous_steer_deviation")  # scaled: previous command - its u0
        self.p_terminal = cp.Parameter((N_STATES, N_STATES), name="terminal")
        z, w = self.z, self.w
        constraints = [z[0] == self.p_z0]
        for k in range(n):
            rows = slice(k * N_STATES, (k + 1) * N_STATES)
            constraints.append(z[k + 1] == self.p_a[rows] @ z[k] + self.p_b[rows] @ w[k])
        absolute = self.p_u0 + w
        steer_max = lim.steer_max_rad / su[STEER]
        constraints += [
            absolute[:, STEER] <= steer_max,
            absolute[:, STEER] >= -steer_max,
            absolute[:, TAU_F] >= lim.tau_front_nm[0] / su[TAU_F],
            absolute[:, TAU_F] <= lim.tau_front_nm[1] / su[TAU_F],
            absolute[:, TAU_R] >= lim.tau_rear_nm[0] / su[TAU_R],
            absolute[:, TAU_R] <= lim.tau_rear_nm[1] / su[TAU_R],
            cp.abs(absolute[0, STEER] - self.p_prev) <= lim.steer_rate_max_radps * opt.control_dt_s / su[STEER],
        ]
        if n > 1:
            constraints.append(
                cp.abs(cp.diff(absolute[:, STEER])) <= lim.steer_rate_max_radps * self.node_s / su[STEER]
            )
        weighted = np.flatnonzero(q > 0)
        cost = cp.sum_squares(w) + cp.sum_squares(self.p_terminal @ z[n])
        if opt.rate_weight > 0.0:
            first = lim.steer_rate_max_radps * opt.control_dt_s / su[STEER]
            cost += opt.rate_weight * cp.square((w[0, STEER] - self.p_prev_dev) / first)
            if n > 1:
                per_node = lim.steer_rate_max_radps * self.node_s / su[STEER]
                cost += opt.rate_weight * cp.sum_squares(cp.diff(w[:, STEER]) / per_node)
        if weighted.size and n > 1:
            cost += cp.sum_squares(z[1:n, weighted] @ np.diag(np.sqrt(q[weighted])))
        self.problem = cp.Problem(cp.Minimize(cost), constraints)
        if not self.problem.is_dcp(dpp=True):
            raise AssertionError("the MPC problem is not DPP")  # a design error, never a run-time case
        self._solver_options = {"solver": opt.solver, "warm_start": True}
        if opt.solver == "OSQP":
            self._solver_options.update(eps_abs=opt.eps, eps_rel=opt.eps, max_iter=opt.max_iter, polishing=opt.polish)

    def _set_window(self, grid_index, error, reference_input, previous_steer, previous_deviation=0.0):
        n, m = self.options.nodes, self.per_node
        starts = np.minimum(grid_index + m * np.arange(n), self.a_nodes.shape[0] - 1)
        self.p_a.value = self.a_nodes[starts].reshape(n * N_STATES, N_STATES)
        self.p_b.value = self.b_nodes[starts].reshape(n * N_STATES, N_INPUTS)
        self.p_z0.value = error / self.state_scale
        u0 = self.u0_grid[starts] / self.input_scale
        u0[0] = reference_input / self.input_scale
        self.p_u0.value = u0
        self.p_prev.value = previous_steer / self.input_scale[STEER]
        self.p_prev_dev.value = previous_deviation / self.input_scale[STEER]
        self.p_terminal.value = self.terminal[min(grid_index + m * n, self.terminal.shape[0] - 1)]

    def _solve_once(self):
        """One solve at the reference's start with no error: compiles the problem (design time)."""
        self._set_window(0, np.zeros(N_STATES), self.u0_grid[0], float(self.u0_grid[0][STEER]))
        self._solve()

    # -- run time -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the run (previous command and plan); the counters are kept (`stats`)."""
        self._last_time = None
        self._last_steer = None
        self._last_deviation = 0.0  # the previous command's steering minus its reference steering [rad]
        self._plan = None  # (time of its first node [s], du (N, 3) [SI])

    def _new_run(self, time_s) -> bool:
        if self._last_time is None:
            return True
        gap = time_s - self._last_time
        return not (0.5 * self.options.control_dt_s <= gap <= 1.5 * self.options.control_dt_s)

    def _fallback(self, time_s, reference_input):
        if self._plan is not None:
            start, du = self._plan
            k = int(math.floor((time_s - start) / self.node_s + 1e-9))
            if 0 <= k < du.shape[0]:
                return reference_input + du[k], "plan"
        return reference_input.copy(), "feed-forward"

    def _project(self, command, previous_steer):
        lim = self.options.limits
        step = lim.steer_rate_max_radps * self.options.control_dt_s
        out = np.array(command, dtype=np.float64)
        out[STEER] = min(max(out[STEER], previous_steer - step), previous_steer + step)
        out[STEER] = min(max(out[STEER], -lim.steer_max_rad), lim.steer_max_rad)
        out[TAU_F] = min(max(out[TAU_F], lim.tau_front_nm[0]), lim.tau_front_nm[1])
        out[TAU_R] = min(max(out[TAU_R], lim.tau_rear_nm[0]), lim.tau_rear_nm[1])
        return out

    def _solve(self):
        """Solve the problem as its Parameters stand; returns its status (raises what the solver raises).

        cvxpy's "Solution may be inaccurate" warning is silenced: an
        optimal_inaccurate status is counted as a solve (its violation is
        recorded in `MpcStats.max_violation`); every other warning (a "not
        DPP" one above all) passes.
        """
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            self.problem.solve(**self._solver_options)
        return self.problem.status

    def command(self, time_s, state, reference_state, reference_input):
        clock = self.clock
        entered = clock()
        stats = self.stats
        stats.ticks += 1
        reference_input = np.asarray(reference_input, dtype=np.float64)
        if self._new_run(time_s):
            self.reset()
        previous_steer = float(reference_input[STEER]) if self._last_steer is None else self._last_steer
        error = np.asarray(state, dtype=np.float64) - np.asarray(reference_state, dtype=np.float64)
        grid_index = max(0, int(round(time_s / self.grid_s)))
        command, source, late_plan = None, "solve", None
        try:
            self._set_window(grid_index, error, reference_input, previous_steer, self._last_deviation)
            stats.solves += 1
            started = clock()
            try:
                status = self._solve()
            finally:
                stats.solve_wall_s.append(clock() - started)
            computed = clock() - entered
            stats.compute_s.append(computed)
            solved = status in SOLVED and self.w.value is not None and np.all(np.isfinite(self.w.value))
        except Exception:  # noqa: BLE001 - any solver or cvxpy error takes the fallback
            solved, computed = False, math.inf
        if not solved:
            stats.failures += 1
        else:
            stats_time = self.problem.solver_stats.solve_time
            if stats_time is not None:
                stats.solver_s.append(float(stats_time))
            du = self.w.value * self.input_scale
            stats.max_violation = max(stats.max_violation, self._violation())
            late = computed > self.options.deadline
            fresh = (time_s, du)
            if late:
                stats.late += 1
                if computed <= 2.0 * self.options.deadline:
                    late_plan = fresh  # it arrives before the next tick: that tick's fallback may use it
            else:
                command = reference_input + du[0]
                self._plan = fresh
        if command is None:
            stats.fallbacks += 1
            command, source = self._fallback(time_s, reference_input)
            if late_plan is not None:
                self._plan = late_plan
        command = self._project(command, previous_steer)
        self._last_time, self._last_steer = time_s, float(command[STEER])
        self._last_deviation = float(command[STEER] - reference_input[STEER])
        stats.times_s.append(float(time_s))
        stats.commands.append(command.copy())
        stats.sources.append(source)
        stats.tick_wall_s.append(clock() - entered)
        return command

    def _violation(self) -> float:
        """The solution's largest violation of an input constraint, in the scaled units (limit = 1)."""
        lim, su = self.options.limits, self.input_scale
        absolute = self.p_u0.value + self.w.value
        steer = absolute[:, STEER]
        over = [
            np.abs(steer) - lim.steer_max_rad / su[STEER],
            lim.tau_front_nm[0] / su[TAU_F] - absolute[:, TAU_F],
            absolute[:, TAU_F] - lim.tau_front_nm[1] / su[TAU_F],
            lim.tau_rear_nm[0] / su[TAU_R] - absolute[:, TAU_R],
            absolute[:, TAU_R] - lim.tau_rear_nm[1] / su[TAU_R],
            np.abs(np.diff(steer)) - lim.steer_rate_max_radps * self.node_s / su[STEER],
            [abs(steer[0] - self.p_prev.value) - lim.steer_rate_max_radps * self.options.control_dt_s / su[STEER]],
        ]
        return max(0.0, max(float(np.max(v)) if len(v) else 0.0 for v in over))

    def commands_array(self):
        """(times (K,) [s], commands (K, 3) [rad, N m, N m]) of every returned command."""
        return np.array(self.stats.times_s), np.array(self.stats.commands).reshape(-1, N_INPUTS)


class MpcController(Controller):
    """Linear time-varying MPC on the exact linearization (module docstring), one law per reference.

    Parameters
    ----------
    options : MpcOptions
        How the MPC is made (default `DEFAULT_MPC`, the rule).
    tolerance_scale, rate_weight : float or None
        Replace the fields of the same names of `options` (None: keep them):
        Bryson's factor on the convergence box and the steering-rate weight.
    """

    name = "mpc"
    #: What `swerve tune` may vary (`base.Controller.tunable`); the defaults are `DEFAULT_MPC`'s.
    tunable = {"tolerance_scale": (1.0, 10.0, "log"), "rate_weight": (0.1, 10.0, "log")}

    def __init__(
        self,
        options: MpcOptions = DEFAULT_MPC,
        tolerance_scale: float | None = None,
        rate_weight: float | None = None,
    ):
        replaced = {
            name: float(value)
            for name, value in (("tolerance_scale", tolerance_scale), ("rate_weight", rate_weight))
            if value is not None
        }
        self.options = dataclasses.replace(options, **replaced) if replaced else options  # checked there

    def design(self, reference: Reference, params: VehicleParams) -> MpcLaw:
        """The MPC law along `reference` for the car `params`: discrete models, terminal costs, the compiled problem."""
        options = dataclasses.asdict(self.options)  # the limits too, as a dict
        identity = {
            "controller": self.name,
            "options": options,
            "reference": {"kind": reference.kind, **dataclasses.asdict(reference.spec)},
        }
        with warnings.catch_warnings():
            warnings.simplefilter("error", UserWarning)  # a "not DPP" warning at compilation is a design error
            return MpcLaw(reference, params, self.options, identity)
