"""The controller interface: designed before the episode, evaluated at the control rate through its laws.

A controller is created from nothing but its class (the registry,
`swerve.control.controllers.CONTROLLERS`, creates it with no argument). Before
an episode it is handed every reference it may have to track, with the
vehicle parameters it is designed for, and returns one `Law` per reference
(`design`); during the episode only those laws are evaluated, never designed.
Every law's raw command goes through the same actuator layer
(`swerve.control.actuators`) at the same control rate.
"""

from __future__ import annotations

import abc
from typing import ClassVar

from swerve.vehicle import VehicleParams

from ..laws import Law
from ..reference import Reference


class Controller(abc.ABC):
    """A controller under test.

    Attributes
    ----------
    name : str
        Its registry name (what `controller.kind` and `--controller` take).
    avoids : bool
        False for a controller that never starts an avoidance maneuver (the
        negative control of scenario tests).
    """

    name: ClassVar[str]
    avoids: ClassVar[bool] = True

    @abc.abstractmethod
    def design(self, reference: Reference, params: VehicleParams) -> Law:
        """The law that tracks `reference` (states and inputs in SI units) on the car `params`."""
