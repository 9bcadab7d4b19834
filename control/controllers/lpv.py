"""The paper's controller: a static state feedback from D-stability LMIs over the LPV polytope (sections III, IV)."""

from __future__ import annotations

from swerve.vehicle import VehicleParams

from ..design import DEFAULT_DESIGN, DesignOptions, design_on_reference
from ..laws import StaticGainLaw
from ..reference import Reference
from .base import Controller


class LpvController(Controller):
    """u = u0(t) + K dx with K from `swerve.control.design` (cached on disk by what determines it)."""

    name = "lpv"

    def __init__(self, options: DesignOptions = DEFAULT_DESIGN):
        self.options = options

    def design(self, reference: Reference, params: VehicleParams) -> StaticGainLaw:
        return StaticGainLaw(design_on_reference(reference, params, self.options, check_paper_case=False).K)
