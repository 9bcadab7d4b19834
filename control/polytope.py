"""The LPV polytope (paper section II-D): 8 varying entries of [A~ B~], 2^8 vertices.

Ranking rule (the paper leaves it open, docs/model-notes.md M14). An entry (i, j) of
[A~(t) B~(t)] multiplies the state or input j, whose typical size s_j is
`TYPICAL_STATE` / `TYPICAL_INPUT`; row i's dominant term is
D_i = max_j mean_t |entry_ij(t)| s_j. The score of a varying entry is its range
along the reference relative to the row it lives in,

    score_ij = (max_t entry_ij - min_t entry_ij) s_j / D_i,

so a swing that is large for the equation it sits in ranks high whatever the
units. The six best become parameters theta_1..6; theta_7 and theta_8 are the
kinematic entries the paper adds, y_L' = sin(psi0) dv + (v0 cos psi0 - u0 sin psi0) d psi + ...
(psi0 and v0 cos psi0 to first order). Every other entry is fixed at its mean.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

#: Typical sizes of [dv, du, dr, d omega_f, d omega_r, x_L, y_L, d psi] (m/s, m/s, rad/s, rad/s, rad/s, m, m, rad).
TYPICAL_STATE = np.array([1.0, 0.5, 0.2, 3.0, 3.0, 1.0, 0.5, 0.05])
#: Typical sizes of [delta_f, tau_f, tau_r] (rad, N m, N m).
TYPICAL_INPUT = np.array([0.05, 1000.0, 1000.0])


@dataclasses.dataclass(frozen=True)
class Polytope:
    """Vertices of the LPV model and where they come from.

    Attributes
    ----------
    A, B : (2^q, n, n), (2^q, n, 3)
        Vertex matrices of the design model.
    entries : list of (row, column)
        The parameters theta_k: entry (row, column) of [A B] (column >= n: an input).
    lower, upper : (q,)
        Range of each parameter along the reference.
    scores : (q,)
        Ranking score (module docstring); NaN for the two kinematic parameters.
    labels : list of str
        Human-readable names of the parameters.
    """

    A: np.ndarray
    B: np.ndarray
    entries: list
    lower: np.ndarray
    upper: np.ndarray
    scores: np.ndarray
    labels: list

    @property
    def vertex_count(self) -> int:
        return self.A.shape[0]


def _label(entry, state_names, input_names):
    """ "y_L'/dpsi": the entry of row y_L' that multiplies dpsi."""
    row, column = entry
    names = list(state_names) + list(input_names)
    return f"{state_names[row]}'/{names[column]}"


def build_polytope(a, b, state_names, input_names, typical, mandated, free_parameters=6) -> Polytope:
    """Rank the varying entries of (a, b) over time and build the 2^q vertices.

    Parameters
    ----------
    a, b : (T, n, n), (T, n, m)
        A~(t), B~(t) of the design model along the reference.
    state_names, input_names : sequences of str
    typical : (n + m,)
        Typical size of each state and input (module docstring).
    mandated : list of (row, column)
        Entries that are parameters whatever their score (the kinematic ones).
    free_parameters : int
        How many ranked entries to add.
    """
    n = a.shape[1]
    ab = np.concatenate([a, b], axis=2)
    terms = np.abs(ab) * typical[None, None, :]
    dominant = np.maximum(terms.mean(axis=0).max(axis=1), 1e-300)
    spread = ab.max(axis=0) - ab.min(axis=0)
    score = spread * typical[None, :] / dominant[:, None]
    varying = spread > 1e-9 * np.maximum(np.abs(ab).max(axis=0), 1e-300)
    candidates = [
        (score[i, j], (i, j)) for i in range(n) for j in range(ab.shape[2]) if varying[i, j] and (i, j) not in mandated
    ]
    candidates.sort(key=lambda item: -item[0])
    chosen = [entry for _, entry in candidates[:free_parameters]]
    entries = chosen + list(mandated)
    scores = np.array([score[e] for e in chosen] + [np.nan] * len(mandated))
    lower = np.array([ab[:, i, j].min() for i, j in entries])
    upper = np.array([ab[:, i, j].max() for i, j in entries])
    nominal = ab.mean(axis=0)
    corners = np.array(list(itertools.product((0, 1), repeat=len(entries))), dtype=bool)
    vertices = np.repeat(nominal[None], corners.shape[0], axis=0)
    for k, (i, j) in enumerate(entries):
        vertices[:, i, j] = np.where(corners[:, k], upper[k], lower[k])
    labels = [_label(e, state_names, input_names) for e in entries]
    return Polytope(vertices[:, :, :n], vertices[:, :, n:], entries, lower, upper, scores, labels)
