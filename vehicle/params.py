"""Vehicle parameters: a frozen dataclass with SI units, validated on creation.

The defaults describe a C-segment passenger car (see the README, "Parameters");
they are cross-checked against CommonRoad's published parameter sets.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property

import numpy as np

#: Order of the fields in the flat float64 array handed to the compiled kernels.
KERNEL_FIELDS = (
    "mass",
    "yaw_inertia",
    "lf",
    "lr",
    "cg_height",
    "wheel_radius",
    "wheel_inertia",
    "c_kappa",
    "c_alpha",
    "mu",
    "rolling_coeff",
    "drag_area",
    "air_density",
    "g",
    "slip_speed_floor",
    "rolling_speed_scale",
    "brake_lock_speed",
)


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Parameters of the two-track-lumped ("bicycle") model of the paper, section II-A.

    Forces and normal loads are per tire; torques and wheel inertia are per axle
    (each axle carries two tires, hence the factors 2 in eq. 1).

    Attributes
    ----------
    mass : float
        Vehicle mass m [kg].
    yaw_inertia : float
        Yaw moment of inertia I_zz about the centre of gravity [kg m^2].
    lf, lr : float
        Distances from the centre of gravity to the front and rear axles [m].
    cg_height : float
        Height h of the centre of gravity above the ground [m].
    wheel_radius : float
        Effective rolling radius r_e [m].
    wheel_inertia : float
        Spin inertia I_wy of one axle (two wheels) [kg m^2].
    c_kappa : float
        Longitudinal slip stiffness of one tire [N per unit slip].
    c_alpha : float
        Cornering stiffness of one tire [N/rad].
    mu : float
        Tire-road friction coefficient [-], in (0, 2].
    rolling_coeff : float
        Rolling-resistance coefficient f_r [-]; the force is f_r N per tire.
    drag_area : float
        Aerodynamic drag area C_d A [m^2].
    air_density : float
        Air density rho [kg/m^3].
    g : float
        Gravitational acceleration [m/s^2].
    slip_speed_floor : float
        Wheel speed [m/s] below which the slip denominators of eq. 4 are held at
        this value (the formulas are singular at standstill). Above it the
        paper's formulas are used unchanged.
    rolling_speed_scale : float
        Speed [m/s] of the tanh that turns rolling resistance off at standstill
        (a parked car is not pushed backwards). tanh(v/scale) > 0.9999 above 0.5 m/s
        for the default 0.1 m/s.
    brake_lock_speed : float
        Wheel spin rate [rad/s] of the tanh that makes a negative (braking) torque
        act against the wheel's rotation: a friction brake locks a wheel, it does
        not spin it backwards. For the default 1 rad/s, tanh(omega/scale) is within
        1e-5 of 1 at any rolling speed above 7 km/h and equal to 1 in double
        precision above about 21 km/h, so the paper's signed torque is practically
        unchanged there.
    length, width : float
        Body dimensions [m], used for geometry (collisions, drawing), not dynamics.
    """

    mass: float = 1400.0
    yaw_inertia: float = 2100.0
    lf: float = 1.06
    lr: float = 1.59
    cg_height: float = 0.55
    wheel_radius: float = 0.31
    wheel_inertia: float = 2.0
    c_kappa: float = 80_000.0
    c_alpha: float = 60_000.0
    mu: float = 1.0
    rolling_coeff: float = 0.012
    drag_area: float = 0.66
    air_density: float = 1.2
    g: float = 9.81
    slip_speed_floor: float = 1.0
    rolling_speed_scale: float = 0.1
    brake_lock_speed: float = 1.0
    length: float = 4.4
    width: float = 1.8

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"VehicleParams.{field.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"VehicleParams.{field.name} must be finite, got {value!r}")
            if field.name in ("rolling_coeff", "drag_area"):
                if value < 0.0:
                    raise ValueError(f"VehicleParams.{field.name} must be >= 0, got {value!r}")
            elif value <= 0.0:
                raise ValueError(f"VehicleParams.{field.name} must be > 0, got {value!r}")
        if not 0.0 < self.mu <= 2.0:
            raise ValueError(f"VehicleParams.mu must lie in (0, 2], got {self.mu!r}")
        if self.rolling_coeff >= 0.1:
            raise ValueError(f"VehicleParams.rolling_coeff must be < 0.1, got {self.rolling_coeff!r}")
        if self.cg_height >= self.wheelbase:
            raise ValueError(
                f"VehicleParams.cg_height must be below the wheelbase {self.wheelbase} m, got {self.cg_height!r}"
            )

    @property
    def wheelbase(self) -> float:
        """L = lf + lr [m]."""
        return self.lf + self.lr

    @property
    def load_bound(self) -> float:
        """Upper bound of each tire's normal load, m g / 2 [N] (paper's P_z, docs/model-notes.md M4)."""
        return 0.5 * self.mass * self.g

    @cached_property
    def kernel_array(self) -> np.ndarray:
        """The fields of `KERNEL_FIELDS` as a read-only float64 array for the kernels."""
        array = np.array([float(getattr(self, name)) for name in KERNEL_FIELDS], dtype=np.float64)
        array.setflags(write=False)
        return array

    def replace(self, **changes: float) -> VehicleParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
