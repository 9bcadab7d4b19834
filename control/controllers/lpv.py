"""The paper's controller: a static state feedback from D-stability LMIs over the LPV polytope (sections III, IV)."""

from __future__ import annotations

import dataclasses

from swerve.vehicle import VehicleParams

from ..design import DEFAULT_DESIGN, DesignOptions, design_on_reference
from ..laws import StaticGainLaw
from ..reference import Reference
from ..synthesis import SynthesisInfeasible
from .base import Controller


class LpvController(Controller):
    """u = u0(t) + K dx with K from `swerve.control.design` (cached on disk by what determines it)."""

    name = "lpv"
    tunable = {"strip_right": (-3.0, -0.3, "linear"), "objective": ("min-gain", "feasibility")}  # swerve tune

    def __init__(self, options: DesignOptions = DEFAULT_DESIGN):
        self.options = options

    def design(self, reference: Reference, params: VehicleParams) -> StaticGainLaw:
        """The verified gain along `reference` for the car `params`.

        Raises
        ------
        SynthesisInfeasible
            No gain, or one that fails a check of `swerve.control.verify`:
            it never drives a car.
        """
        design = design_on_reference(reference, params, self.options, check_paper_case=False)
        if not design.verified:
            failed = "; ".join(design.report["verification"]["failed"])
            raise SynthesisInfeasible(
                f"the LPV gain for the {reference.kind} reference at {reference.spec.speed_kmh:.1f} km/h "
                f"fails verification: {failed}"
            )
        identity = {
            "controller": self.name,
            "design_key": design.report["cache_key"],
            "reference": {"kind": reference.kind, **dataclasses.asdict(reference.spec)},
        }
        return StaticGainLaw(design.K, identity)
