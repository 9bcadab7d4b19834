"""Normal loads from vertical and pitch balance with load transfer (eq. 9).

Per tire (docs/model-notes.md M3): vertical balance 2 N_f + 2 N_r = m g. Pitch balance
about the centre of gravity, with the tire forces at the ground (depth h) and
rolling resistance at the hub (depth h - r_e, docs/model-notes.md M7):

    2 (N_r l_r - N_f l_f) = 2 h (F_xxf - F_xyf + F_xr) - 2 (h - r_e)(R_xxf + R_xr).

The "roll" equation of the paper is dropped (a bicycle has no track; docs/model-notes.md M5).
The tire forces are eliminated with the longitudinal equation of motion (eq. 1a),
2 (F_xxf - F_xyf + F_xr) = m a_x + 2 (R_xxf + R_xr) + F_aero, where
a_x = v' - r u is the body acceleration (docs/model-notes.md M6). Rolling resistance is
f_r N per tire, so the balance is linear in the loads and

    N_f = [m g (l_r - r_e f_r s) - h (m a_x + F_aero)] / (2 L - 2 r_e f_r s (1 - cos delta))
    N_r = m g / 2 - N_f

with s = tanh(v / v_s) the rolling-resistance switch. These are the saturation
inputs h_1, h_2 of eq. 13; the loads the tires feel are their smooth
saturations in [0, m g / 2] (`saturated_load`, docs/model-notes.md M4).
"""

from __future__ import annotations

import math

from swerve.vehicle.jit import numba


@numba.njit(cache=True, error_model="numpy")
def unsaturated_loads(ax, f_aero, delta, rolling_switch, mass, g, lf, lr, cg_height, wheel_radius, rolling_coeff):
    """(N^_f, N^_r) per tire [N] for body acceleration `ax` [m/s^2]; see the module docstring.

    Parameters
    ----------
    ax : float
        Body acceleration a_x = v' - r u [m/s^2].
    f_aero : float
        Aerodynamic drag force [N].
    delta : float
        Front steering angle [rad].
    rolling_switch : float
        tanh(v / v_s), the rolling-resistance switch s in [0, 1].
    mass, g : float
        Vehicle mass [kg] and gravitational acceleration [m/s^2].
    lf, lr : float
        Distances from the centre of gravity to the front and rear axles [m].
    cg_height : float
        Height h of the centre of gravity [m].
    wheel_radius : float
        Effective rolling radius r_e [m].
    rolling_coeff : float
        Rolling-resistance coefficient f_r [-].
    """
    roll = wheel_radius * rolling_coeff * rolling_switch
    wheelbase = lf + lr
    n_front = (mass * g * (lr - roll) - cg_height * (mass * ax + f_aero)) / (
        2.0 * wheelbase - 2.0 * roll * (1.0 - math.cos(delta))
    )
    return n_front, 0.5 * mass * g - n_front


#: Width of the load saturation's corners, as a fraction of its bound (docs/model-notes.md M4).
LOAD_CORNER_FRACTION = 0.005
_IDENTITY_DEPTH = 40.0  # [corner widths] e^-40 = 4e-18


@numba.njit(cache=True, error_model="numpy")
def _softplus(z):
    """log(1 + e^z), without overflow."""
    return max(z, 0.0) + math.log1p(math.exp(-abs(z)))


@numba.njit(cache=True, error_model="numpy")
def saturated_load(n_hat, load_bound):
    """The tire's load [N]: `n_hat` = N^ [N] bounded smoothly to [0, `load_bound` = m g / 2] [N] (eq. 8).

    The paper's logistic is not the identity inside its range (+0.33 % on the
    static rear load, +17 % at -1 g, 819 N on a lifted tire). This smooth
    clamp, w softplus(N^/w) - w softplus((N^ - B)/w) with w = 0.5 % of B, is
    the identity to within w e^(-d/w) at a distance d from either bound (below
    a millinewton from d = 0.05 B, below the last bit from d = 40 w = 0.2 B,
    where N^ is returned as it is), monotone, C-infinity and bounded by (0, B):
    the same static saturation of h in the LFT form, with slope 1 inside
    (docs/model-notes.md M4).
    """
    width = LOAD_CORNER_FRACTION * load_bound
    if _IDENTITY_DEPTH * width < n_hat < load_bound - _IDENTITY_DEPTH * width:
        return n_hat  # the two corrections, w e^(-d/w) < 1e-16 w, are below the load's last bit
    return width * (_softplus(n_hat / width) - _softplus((n_hat - load_bound) / width))
