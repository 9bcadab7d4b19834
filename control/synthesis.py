"""Static state feedback from D-stability LMIs over the polytope (paper section III, eq. 21, 22).

An LMI region D = {z : L + z M + conj(z) M^T < 0} (eq. 21); the vertical strip
a < Re z < b is L = diag(-2b, 2a), M = diag(1, -1). The polytope is
D-stabilizable by K = R Q^-1 if, at every vertex i (eq. 22, with the paper's
typo B_i L corrected to B_i R, docs/model-notes.md M15),

    L (x) Q + M (x) (A_i Q + B_i R) + M^T (x) (A_i Q + B_i R)^T < 0,

which for the strip is the pair He(A_i Q + B_i R) - 2b Q < 0 and
He(A_i Q + B_i R) - 2a Q > 0. The problem is posed in scaled coordinates
(states and inputs divided by their typical sizes: torques in kN m and so on)
with Q >= I, which fixes the homogeneous scale of (Q, R) and makes
||K_scaled|| <= ||R||; minimising ||R|| (the default objective) then bounds the
gain. Solved with cvxpy and CLARABEL (SCS was reported to return inaccurate,
destabilising gains).

Which solutions are used (`check_lmis`, `ATTEMPTS`). A point the solver calls
optimal, with its default settings, is used as it is. After any other status
(CLARABEL's "AlmostSolved", cvxpy's `optimal_inaccurate`, is the usual one: it
stops a hair short of a tolerance, often a dual residual, while its point is
fine) the LMIs are measured at the point returned, on the gain that will be
used: numpy eigenvalues of He(A_i Q + B_i K Q) - 2 b Q and of
He(A_i Q + B_i K Q) - 2 a Q at every vertex, with K = R Q^-1 as computed, and
of Q. The point is accepted when every one of them holds at the margin the
problem states (<= -STRICTNESS, >= +STRICTNESS, Q >= I) up to
RESIDUAL_TOLERANCE, the feasibility tolerance CLARABEL's defaults promise,
and cond(Q) <= MAX_CONDITION. That is sound: the stability argument needs
only the strict inequalities with some Q > 0, and a point that meets them
with a margin of STRICTNESS - RESIDUAL_TOLERANCE > 0 is such a certificate,
whatever the solver says about its own convergence (its status also speaks
of the dual and of optimality, which the gain does not need); the
eigenvalues of these small symmetric matrices are computed to about 1e-13,
far inside that margin. If the point fails, the next of `ATTEMPTS` is solved
from scratch (looser tolerances on margins moved inwards, then no
equilibration), and its point is checked the same way, whatever its status;
when none holds the problem is refused with the last point's measured
margins, in one line. How the point was accepted, and its measured margins,
are `Synthesis.acceptance` and `Synthesis.residuals`, in the design report
(`lmi_check`).
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

STRICTNESS = 1e-4  # LMIs "< 0" are imposed as "<= -STRICTNESS I" in scaled units
OBJECTIVES = ("min-gain", "feasibility")
#: [scaled units] How far a measured eigenvalue may fall short of its LMI's bound (STRICTNESS, or 1 for
#: Q >= I) for a point to be accepted by its residuals: CLARABEL's default feasibility tolerance (tol_feas),
#: the accuracy a solved point is promised to (there relative to norms of the data of at least 1; here
#: absolute, so no looser). 1e-4 of the strictness margin, so strictness is kept.
RESIDUAL_TOLERANCE = 1e-8
#: Largest condition number of Q accepted by the residual check: K = R Q^-1 is then computed from a Q known
#: to about 1e-8 with a relative error of at most about 1e-2 (the vertex poles and the verification are
#: checked on the gain as computed anyway).
MAX_CONDITION = 1e6
#: The attempts, in turn, for each first-choice solver: (solver, settings, back-off), each solved from scratch
#: (cvxpy would otherwise carry a cached solver's earlier settings over). The first is the solver's defaults;
#: the next ones are tried only when a point fails its residual check (`check_lmis`). A retry with looser
#: tolerances poses the LMIs with their margins moved inwards by its back-off (-(STRICTNESS + back-off),
#: Q >= (1 + back-off) I, 10 times its tolerance): its point, accurate to about its tolerance, then meets the
#: margins the check holds it to. (Tightening the tolerances instead, the retry before these, returned the
#: same stalled point.) The last is the same without equilibration (CLARABEL's scaling, with which its dual
#: residual stalled on the iso3888-1 dry-road design). SCS, the other installed solver for these cones, is
#: left out: on that design it ran 112 s for 20 000 iterations at eps 1e-6 and returned a point 0.0088 past
#: the right edge (and its gains at default accuracy destabilised, docs/model-notes.md M16).
ATTEMPTS = {
    "CLARABEL": (
        ("CLARABEL", {}, 0.0),
        ("CLARABEL", {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}, 1e-6),
        ("CLARABEL", {"equilibrate_enable": False, "tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}, 1e-6),
    ),
}


class SynthesisInfeasible(RuntimeError):
    """No gain places every vertex in the region; the message says what was asked."""


@dataclasses.dataclass(frozen=True)
class LmiResiduals:
    """The LMIs of `synthesize` measured at one point (Q, K), in the scaled units of the synthesis.

    Attributes
    ----------
    right_max : float
        Largest eigenvalue of He(A_i Q + B_i K Q) - 2 b Q over the vertices; must be <= -STRICTNESS.
    left_min : float
        Smallest eigenvalue of He(A_i Q + B_i K Q) - 2 a Q over the vertices; must be >= STRICTNESS.
    q_min : float
        Smallest eigenvalue of Q; must be >= 1 (Q >= I).
    q_condition : float
        Condition number of Q (largest over smallest eigenvalue); must be <= MAX_CONDITION.
    tolerance : float
        How far each bound may be missed (RESIDUAL_TOLERANCE).
    """

    right_max: float
    left_min: float
    q_min: float
    q_condition: float
    tolerance: float = RESIDUAL_TOLERANCE

    @property
    def violations(self) -> list[str]:
        """What fails, one phrase each with its measured value; empty when the LMIs hold."""
        tol, failed = self.tolerance, []
        if not self.right_max <= -STRICTNESS + tol:  # written so that NaN fails
            failed.append(f"right edge {self.right_max:.6g} > -{STRICTNESS:g}")
        if not self.left_min >= STRICTNESS - tol:
            failed.append(f"left edge {self.left_min:.6g} < {STRICTNESS:g}")
        if not self.q_min >= 1.0 - tol:
            failed.append(f"min eig Q {self.q_min:.10g} < 1")
        if not self.q_condition <= MAX_CONDITION:
            failed.append(f"cond Q {self.q_condition:.3g} > {MAX_CONDITION:g}")
        return failed

    @property
    def holds(self) -> bool:
        """Every LMI holds at its stated margin, up to `tolerance`."""
        return not self.violations

    def line(self) -> str:
        """The measured margins in one line."""
        return (
            f"right edge max eig {self.right_max:.6g} (bound -{STRICTNESS:g}), left edge min eig "
            f"{self.left_min:.6g} (bound {STRICTNESS:g}), min eig Q {self.q_min:.10g} (bound 1), "
            f"cond Q {self.q_condition:.3g} (bound {MAX_CONDITION:g}), tolerance {self.tolerance:g}"
        )

    def as_dict(self) -> dict:
        """JSON-ready (a non-finite measurement is None), with `holds`."""
        values = {k: (v if np.isfinite(v) else None) for k, v in dataclasses.asdict(self).items()}
        return {**values, "holds": self.holds}


def check_lmis(a_scaled, b_scaled, strip, q, k_scaled) -> LmiResiduals:
    """Measure the LMIs of `synthesize` at Q = `q` (n, n) and the gain `k_scaled` (m, n), with numpy eigenvalues.

    Parameters
    ----------
    a_scaled, b_scaled : (N, n, n), (N, n, m)
        The vertices in the scaled units of the synthesis.
    strip : (a, b) [1/s]
    q : (n, n) the Lyapunov matrix Q (symmetrised here)
    k_scaled : (m, n) the gain in scaled units; the LMIs are taken with R = K Q,
        so that they speak of the gain that is used, as computed from R Q^-1

    Returns
    -------
    LmiResiduals
        Its `holds` says whether every LMI holds at its stated margin.
    """
    left, right = float(strip[0]), float(strip[1])
    q = np.asarray(q, float)
    q = 0.5 * (q + q.T)
    closed = a_scaled @ q + b_scaled @ (np.asarray(k_scaled, float) @ q)
    herm = closed + np.swapaxes(closed, 1, 2)
    if not (np.all(np.isfinite(herm)) and np.all(np.isfinite(q))):
        return LmiResiduals(np.nan, np.nan, np.nan, np.nan)
    right_max = float(np.linalg.eigvalsh(herm - 2.0 * right * q).max())
    left_min = float(np.linalg.eigvalsh(herm - 2.0 * left * q).min())
    q_eigs = np.linalg.eigvalsh(q)
    condition = float(q_eigs[-1] / q_eigs[0]) if q_eigs[0] > 0.0 else np.inf
    return LmiResiduals(right_max, left_min, float(q_eigs[0]), condition)


@dataclasses.dataclass(frozen=True)
class Synthesis:
    """A solved LMI problem.

    Attributes
    ----------
    K : (3, n) ndarray
        Gain in physical units, u = u0 + K dx.
    strip : (float, float)
        (a, b), the region a < Re z < b [1/s].
    solver, status : str
        The solver and cvxpy status of the accepted attempt.
    solve_time_s : float
        Modelling + solving wall time.
    gain_bound : float
        The optimal ||R|| (bound on the scaled gain norm).
    acceptance : str
        "optimal" (the solver's defaults reached an optimal point) or "residuals"
        (accepted by `check_lmis` after another status or on a later attempt).
    residuals : dict
        JSON-ready: the measured LMIs at the accepted point (`LmiResiduals.as_dict`),
        its settings, and every attempt (solver, settings, status, margins).
    """

    K: np.ndarray
    strip: tuple
    solver: str
    status: str
    solve_time_s: float
    gain_bound: float
    acceptance: str = "optimal"
    residuals: dict = dataclasses.field(default_factory=dict)


def _solve(problem, solver, settings) -> str:
    """Solve `problem` from scratch with `solver` and its `settings`; the cvxpy status (a seam for the tests)."""
    import cvxpy as cp

    with warnings.catch_warnings():  # an inaccurate status is handled by the caller, not only warned about
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        problem.solve(solver=solver, warm_start=False, **settings)
    return problem.status if problem.status is not None else cp.SOLVER_ERROR


def synthesize(vertices_a, vertices_b, strip, state_scale, input_scale, objective="min-gain", solver="CLARABEL"):
    """Solve the D-stability LMIs of eq. 22 for a vertical strip.

    A point the solver calls optimal with its defaults is used as it is; any
    other point only if its LMIs hold when measured (`check_lmis`, module
    docstring), else the next of `ATTEMPTS` is tried.

    Parameters
    ----------
    vertices_a, vertices_b : (N, n, n), (N, n, m)
    strip : (a, b) with a < b < 0 [1/s]
    state_scale, input_scale : (n,), (m,)
        Typical sizes used to scale the problem.
    objective : "min-gain" or "feasibility"
    solver : a cvxpy solver name; its attempts are `ATTEMPTS[solver]` (its defaults alone when it has none)

    Raises
    ------
    SynthesisInfeasible
        The solver proves the problem infeasible, or no attempt returns a point
        whose LMIs hold (the message gives the measured margins of the last point).
    ValueError
        Bad arguments (strip not ordered, unknown objective).
    """
    import cvxpy as cp  # here, not at the top: a design loaded from the cache never pays its import (0.4 s)

    left, right = float(strip[0]), float(strip[1])
    if not left < right < 0.0:
        raise ValueError(f"the strip must satisfy a < b < 0, got [{left}, {right}]")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    started = time.perf_counter()
    count, n, m = vertices_b.shape
    # Identical vertices (parameters that do not vary, e.g. on a straight reference) add nothing.
    stacked = np.concatenate([vertices_a, vertices_b], axis=2).reshape(count, -1)
    _, first = np.unique(stacked, axis=0, return_index=True)
    vertices_a, vertices_b = vertices_a[np.sort(first)], vertices_b[np.sort(first)]
    sx, su = np.asarray(state_scale, float), np.asarray(input_scale, float)
    a_scaled = vertices_a * sx[None, None, :] / sx[None, :, None]
    b_scaled = vertices_b * su[None, None, :] / sx[None, :, None]
    q = cp.Variable((n, n), symmetric=True)
    r = cp.Variable((m, n))
    eye = np.eye(n)
    backoff = cp.Parameter(nonneg=True, value=0.0)  # the margins as posed: STRICTNESS (and 1 for Q) + backoff
    constraints = [q >> (1.0 + backoff) * eye]
    for a_i, b_i in zip(a_scaled, b_scaled):
        closed = a_i @ q + b_i @ r
        herm = closed + closed.T
        constraints.append(herm - 2.0 * right * q << -(STRICTNESS + backoff) * eye)
        constraints.append(herm - 2.0 * left * q >> (STRICTNESS + backoff) * eye)
    if objective == "min-gain":
        bound = cp.Variable()
        constraints.append(cp.bmat([[bound * np.eye(m), r], [r.T, bound * eye]]) >> 0)
        problem = cp.Problem(cp.Minimize(bound), constraints)
    else:
        problem = cp.Problem(cp.Minimize(0), constraints)
    region = f"strip [{left:g}, {right:g}] 1/s over {count} vertices"
    attempts, last = [], None
    for number, (name, settings, offset) in enumerate(ATTEMPTS.get(solver, ((solver, {}, 0.0),))):
        backoff.value = offset
        record = {"solver": name, "settings": settings, "backoff": offset}
        attempts.append(record)
        try:
            status = _solve(problem, name, settings)
        except cp.error.SolverError as error:
            record["status"] = f"solver error: {error}"
            last = f"LMI solver {name} failed on the {region}: {error}"
            continue
        record["status"] = status
        if status in (cp.INFEASIBLE, cp.UNBOUNDED) and number == 0:  # a proof, not a numerical accident
            raise SynthesisInfeasible(f"LMI problem is {status} for the {region}")
        if q.value is None or r.value is None:
            moved = f" with its margins moved in by {offset:g}" if offset else ""
            last = f"LMI problem is {status} for the {region}{moved}"
            continue
        q_value, r_value = np.array(q.value), np.array(r.value)
        try:
            k_scaled = r_value @ np.linalg.inv(q_value)
        except np.linalg.LinAlgError:
            k_scaled = np.full((m, n), np.nan)
        measured = check_lmis(a_scaled, b_scaled, (left, right), q_value, k_scaled)
        record["residuals"] = measured.as_dict()
        optimal = status == cp.OPTIMAL and number == 0
        if optimal or measured.holds:
            break
        last = f"LMI problem is {status} for the {region} and its point fails its LMIs: {measured.line()}"
    else:
        if len(attempts) > 1:
            last += f" (after {len(attempts)} attempts: {', '.join(a['solver'] + ' ' + a['status'] for a in attempts)})"
        raise SynthesisInfeasible(last)
    gain = k_scaled * su[:, None] / sx[None, :]
    bound_value = float(np.linalg.norm(r_value, 2)) if objective == "feasibility" else float(bound.value)
    accepted = {key: value for key, value in record.items() if key != "residuals"}
    residuals = {**measured.as_dict(), **accepted, "attempts": attempts}
    return Synthesis(
        gain,
        (left, right),
        name,
        status,
        time.perf_counter() - started,
        bound_value,
        "optimal" if optimal else "residuals",
        residuals,
    )
