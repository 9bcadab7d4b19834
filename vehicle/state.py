"""Names and positions of the state and input vectors of the model (eq. 1, 2).

State  [v, u, r, omega_f, omega_r, x, y, psi]: longitudinal and lateral speed in
the body frame [m/s], yaw rate [rad/s], front and rear wheel spin [rad/s], and
the pose of the centre of gravity [m, m, rad] (y to the left, psi counter-clockwise).
Input  [delta_f, tau_f, tau_r]: front steering angle [rad], front and rear axle
torque [N m] (negative brakes).

The integer constants index both vectors in plain Python and in compiled kernels
(numba folds module-level integers into constants).
"""

STATE_NAMES = ("v", "u", "r", "omega_f", "omega_r", "x", "y", "psi")
INPUT_NAMES = ("delta_f", "tau_f", "tau_r")
N_STATES, N_INPUTS = len(STATE_NAMES), len(INPUT_NAMES)

V, U, R, OMEGA_F, OMEGA_R, X, Y, PSI = range(N_STATES)
STEER, TAU_F, TAU_R = range(N_INPUTS)
