"""The controllers a scenario can run, by name: `CONTROLLERS.get(name)()` creates one.

To add a controller: a module here with a `Controller` subclass (base.py), and
one `register` line below.
"""

from swerve.registry import Registry

from .base import Controller

CONTROLLERS = Registry("controller")
CONTROLLERS.register("lpv", "swerve.control.controllers.lpv:LpvController")
CONTROLLERS.register("open-loop", "swerve.control.controllers.open_loop:OpenLoopController")
CONTROLLERS.register("none", "swerve.control.controllers.open_loop:NoAvoidance")

__all__ = ["CONTROLLERS", "Controller"]
