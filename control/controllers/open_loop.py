"""Open loop: the reference's own inputs, no feedback (a negative control for tracking)."""

from __future__ import annotations

import numpy as np

from swerve.vehicle import N_INPUTS, N_STATES, VehicleParams

from ..laws import StaticGainLaw
from ..reference import Reference
from .base import Controller


class OpenLoopController(Controller):
    """u = u0(t): the gain is zero."""

    name = "open-loop"

    def design(self, reference: Reference, params: VehicleParams) -> StaticGainLaw:
        return StaticGainLaw(np.zeros((N_INPUTS, N_STATES)), {"controller": self.name})


class NoAvoidance(OpenLoopController):
    """Never avoids: the car keeps its lane (the scenario tests' negative control)."""

    name = "none"
    avoids = False
