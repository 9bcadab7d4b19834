"""The paper's controller: a static state feedback from D-stability LMIs over the LPV polytope (sections III, IV)."""

from __future__ import annotations

import dataclasses
import math

from swerve.vehicle import VehicleParams

from ..design import DEFAULT_DESIGN, DesignOptions, design_on_reference
from ..laws import StaticGainLaw
from ..reference import Reference
from ..synthesis import OBJECTIVES, SynthesisInfeasible
from .base import Controller


class LpvController(Controller):
    """u = u0(t) + K dx with K from `swerve.control.design` (cached on disk by what determines it).

    Parameters
    ----------
    options : DesignOptions
        The design; default `DEFAULT_DESIGN`.
    require_verified : bool
        True (the default): a gain that fails its design's verification
        (`swerve.control.verify`) is refused. False: it is returned all the
        same, its failures in the law's `identity["verification_failed"]`, so
        that a comparison can run it ungated like the baselines.
    strip_right : float, optional
        The LMI strip's right edge b [1/s] instead of the options' (it must stay
        right of their left edge and below 0).
    objective : str, optional
        The synthesis objective instead of the options' (one of
        `swerve.control.synthesis.OBJECTIVES`).
    """

    name = "lpv"
    tunable = {"strip_right": (-3.0, -0.3, "linear"), "objective": ("min-gain", "feasibility")}  # swerve tune
    ungated = {"require_verified": False}  # compare: one gate for all (Controller.ungated)

    def __init__(
        self,
        options: DesignOptions = DEFAULT_DESIGN,
        require_verified: bool = True,
        strip_right: float | None = None,
        objective: str | None = None,
    ):
        changes = {}
        if strip_right is not None:
            left = options.strip[0]
            if not (isinstance(strip_right, (int, float)) and math.isfinite(strip_right) and left < strip_right < 0):
                raise ValueError(f"strip_right must lie in ({left:g}, 0) 1/s, got {strip_right!r}")
            changes["strip"] = (left, float(strip_right))
        if objective is not None:
            if objective not in OBJECTIVES:
                raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
            changes["objective"] = objective
        self.options = dataclasses.replace(options, **changes) if changes else options
        self.require_verified = bool(require_verified)

    def design(self, reference: Reference, params: VehicleParams) -> StaticGainLaw:
        """The verified gain along `reference` for the car `params` (or, unless `require_verified`, the gain).

        Raises
        ------
        SynthesisInfeasible
            No gain, or (with `require_verified`) one that fails a check of
            `swerve.control.verify`: it never drives a car.
        """
        design = design_on_reference(reference, params, self.options, check_paper_case=False)
        failures = list(design.report["verification"]["failed"]) if not design.verified else []
        if not design.verified and not failures:
            failures = ["the verification report is not of this gain"]
        if failures and self.require_verified:
            raise SynthesisInfeasible(
                f"the LPV gain for the {reference.kind} reference at {reference.spec.speed_kmh:.1f} km/h "
                f"fails verification: {'; '.join(failures)}"
            )
        identity = {
            "controller": self.name,
            "design_key": design.report["cache_key"],
            "reference": {"kind": reference.kind, **dataclasses.asdict(reference.spec)},
        }
        if failures:
            identity["verification_failed"] = failures
        return StaticGainLaw(design.K, identity)
