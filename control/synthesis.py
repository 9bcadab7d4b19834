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
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

STRICTNESS = 1e-4  # LMIs "< 0" are imposed as "<= -STRICTNESS I" in scaled units
OBJECTIVES = ("min-gain", "feasibility")
#: Solver settings tried in turn while the solver reports an inaccurate solution (refused: a gain from
#: an inaccurate LMI solution can destabilise, docs/model-notes.md M16): the defaults, then more iterations.
RETRY_SETTINGS = {"CLARABEL": [{}, {"max_iter": 1000, "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9}]}


class SynthesisInfeasible(RuntimeError):
    """No gain places every vertex in the region; the message says what was asked."""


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
    solve_time_s : float
        Modelling + solving wall time.
    gain_bound : float
        The optimal ||R|| (bound on the scaled gain norm).
    """

    K: np.ndarray
    strip: tuple
    solver: str
    status: str
    solve_time_s: float
    gain_bound: float


def synthesize(vertices_a, vertices_b, strip, state_scale, input_scale, objective="min-gain", solver="CLARABEL"):
    """Solve the D-stability LMIs of eq. 22 for a vertical strip.

    Parameters
    ----------
    vertices_a, vertices_b : (N, n, n), (N, n, m)
    strip : (a, b) with a < b < 0 [1/s]
    state_scale, input_scale : (n,), (m,)
        Typical sizes used to scale the problem.
    objective : "min-gain" or "feasibility"
    solver : a cvxpy solver name

    Raises
    ------
    SynthesisInfeasible
        The solver proves the problem infeasible, fails, or reaches only an
        inaccurate solution (after the retries of `RETRY_SETTINGS`).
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
    constraints = [q >> eye]
    for a_i, b_i in zip(a_scaled, b_scaled):
        closed = a_i @ q + b_i @ r
        herm = closed + closed.T
        constraints.append(herm - 2.0 * right * q << -STRICTNESS * eye)
        constraints.append(herm - 2.0 * left * q >> STRICTNESS * eye)
    if objective == "min-gain":
        bound = cp.Variable()
        constraints.append(cp.bmat([[bound * np.eye(m), r], [r.T, bound * eye]]) >> 0)
        problem = cp.Problem(cp.Minimize(bound), constraints)
    else:
        problem = cp.Problem(cp.Minimize(0), constraints)
    region = f"strip [{left:g}, {right:g}] 1/s over {count} vertices"
    status = None
    for settings in RETRY_SETTINGS.get(solver, [{}]):
        try:
            with warnings.catch_warnings():  # an inaccurate status is handled below, not only warned about
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                problem.solve(solver=solver, **settings)
        except cp.error.SolverError as error:
            raise SynthesisInfeasible(f"LMI solver {solver} failed on the {region}: {error}") from None
        status = problem.status if status is None else f"{problem.status} (re-solved)"
        if problem.status != cp.OPTIMAL_INACCURATE:
            break
    if problem.status != cp.OPTIMAL or q.value is None:
        raise SynthesisInfeasible(f"LMI problem is {problem.status} for the {region}")
    k_scaled = r.value @ np.linalg.inv(q.value)
    gain = k_scaled * su[:, None] / sx[None, :]
    bound_value = float(np.linalg.norm(r.value, 2)) if objective == "feasibility" else float(bound.value)
    return Synthesis(gain, (left, right), solver, status, time.perf_counter() - started, bound_value)
