"""The controller interface: designed before the episode, evaluated at the control rate through its laws.

This is the public plug-in API; docs/controller-api.md states it in full
(what `design` receives and when, what a law's `command` receives and
returns, the rates, the actuator layer, the real-time budget, and what
happens when user code raises or returns something that is not a command).

A controller is created from its class with the keywords of its
`ControllerRef.options`, none as shipped (`contained.contain`); the class is what `resolve_controller` finds in the
registry `swerve.control.controllers.CONTROLLERS` for a built-in name, an
installed plug-in's name (entry-point group `swerve.controllers`) or a
"module:Class" path. Before an episode it is
handed every reference it may have to track, with the vehicle parameters it
is designed for, and returns one `Law` per reference (`design`); during the
episode only those laws are evaluated. Every law's raw command goes through
the same actuator layer (`swerve.control.actuators`) at the same control
rate. An episode runs its controller inside `contained.ContainedController`:
an exception or a non-finite command ends the episode as a failed outcome
(`summary["controller_error"]`) instead of the process.
"""

from __future__ import annotations

import abc
import inspect
import math
from typing import ClassVar

from swerve.vehicle import VehicleParams

from ..laws import Law
from ..reference import Reference


class Controller(abc.ABC):
    """A controller under test (docs/controller-api.md).

    Attributes
    ----------
    name : str
        Its registry name (what `controller.kind` and `--controller` take);
        a plug-in's is its entry point's name.
    avoids : bool
        False for a controller that never starts an avoidance maneuver (the
        negative control of scenario tests).
    budget_s : float or None
        The time one `Law.command` call may take [s]; None means one control
        period, 1 / rates.control_hz (8.33 ms at the default 120 Hz). Calls
        over it are counted in the summary's `controller_timing`, not failed.
    tunable : dict
        What `swerve tune` (`swerve.scenarios.suite.tune`) may vary: constructor
        keyword -> spec, a spec being a continuous range (low, high, "log") or
        (low, high, "linear"), or a tuple of choices. The class created with no
        argument is the controller as shipped; {} (the default) is nothing to
        tune. `tunable_space` checks it.
    ungated : dict
        Constructor keywords that make it hand out a law its own checks would
        refuse (the LPV controller's `require_verified=False`): a comparison
        runs every controller ungated and applies one gate to all
        (`swerve.control.verify.gate`). Empty for a controller without checks of its own.
    """

    name: ClassVar[str]
    avoids: ClassVar[bool] = True
    budget_s: ClassVar[float | None] = None
    tunable: ClassVar[dict] = {}
    ungated: ClassVar[dict] = {}

    @abc.abstractmethod
    def design(self, reference: Reference, params: VehicleParams) -> Law:
        """The law that tracks `reference` on the car `params`, made before the episode.

        Parameters
        ----------
        reference : Reference
            States (T + 1, 8) and inputs (T + 1, 3) sampled every
            `reference.spec.dt_s` from time 0, in the reference's own frame
            (it starts at x = y = 0, heading 0); in an episode it is then
            placed on the road by a shift of x and y only.
        params : VehicleParams
            The car the law is designed for (the episode's car, road friction
            included).

        Returns
        -------
        Law
            A fresh law for this reference. Raising
            `swerve.control.synthesis.SynthesisInfeasible` says that there is
            no law for it; any other exception is a controller fault.
        """


SCALES = ("log", "linear")


def tunable_space(controller_class) -> dict:
    """`controller_class.tunable`, checked: name -> ("range", low, high, scale) or ("choice", choices).

    Parameters
    ----------
    controller_class : type
        A `Controller` subclass.

    Raises
    ------
    ValueError
        One line naming the first entry that is not a constructor keyword or
        not a spec (a range needs finite low < high, and low > 0 on a log
        scale; a choice at least one value).
    """
    space = getattr(controller_class, "tunable", None) or {}
    if not isinstance(space, dict):
        raise ValueError(f"{controller_class.__name__}.tunable must be a dict, got {type(space).__name__}")
    keywords = inspect.signature(controller_class).parameters
    checked = {}
    for name, spec in space.items():
        where = f"{controller_class.__name__}.tunable[{name!r}]"
        if name not in keywords and not any(k.kind is inspect.Parameter.VAR_KEYWORD for k in keywords.values()):
            raise ValueError(f"{where}: {name!r} is not a keyword of the constructor")
        if not isinstance(spec, tuple) or not spec:
            raise ValueError(f"{where}: expected (low, high, 'log' or 'linear') or a tuple of choices, got {spec!r}")
        numbers = [v for v in spec[:2] if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if len(spec) == 3 and len(numbers) == 2 and spec[2] in SCALES:
            low, high, scale = float(spec[0]), float(spec[1]), spec[2]
            if not (math.isfinite(low) and math.isfinite(high) and low < high and (scale == "linear" or low > 0.0)):
                raise ValueError(f"{where}: the range needs finite low < high (low > 0 on a log scale), got {spec!r}")
            checked[name] = ("range", low, high, scale)
        else:
            checked[name] = ("choice", spec)
    return checked
