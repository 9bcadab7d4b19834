"""The controllers a scenario can run, by name: `CONTROLLERS.get(name)()` creates one.

A name is a built-in one below, one an installed package declares in the
entry-point group `swerve.controllers`, or a "module:Class" path to any
importable `Controller` subclass (docs/controller-api.md). An episode, `swerve
roa` and `swerve maneuver` create theirs inside the containment
(`contained.contain`): a failure of the controller's code becomes a
`contained.ControllerFault`. To add a built-in controller: a module here with a
`Controller` subclass (base.py), and one `register` line below.
"""

from swerve.common.registry import Registry

CONTROLLERS = Registry(
    "controller", group="swerve.controllers", base="swerve.control.controllers.base:Controller", paths=True
)
CONTROLLERS.register("lpv", "swerve.control.controllers.lpv:LpvController")
CONTROLLERS.register("lqr", "swerve.control.controllers.lqr:LqrController")
CONTROLLERS.register("stanley", "swerve.control.controllers.stanley:StanleyController")
CONTROLLERS.register("mpc", "swerve.control.controllers.mpc:MpcController")
CONTROLLERS.register("open-loop", "swerve.control.controllers.open_loop:OpenLoopController")
CONTROLLERS.register("none", "swerve.control.controllers.open_loop:NoAvoidance")

__all__ = ["CONTROLLERS", "Controller"]


def __getattr__(name: str):
    # `Controller` on first use: listing the names (a spec's choices, --help) imports no model or solver
    if name == "Controller":
        from swerve.control.controllers.base import Controller

        return Controller
    raise AttributeError(f"module 'swerve.control.controllers' has no attribute {name!r}")
