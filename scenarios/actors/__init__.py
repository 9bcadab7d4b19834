"""Actor behaviours by kind: the road users a scenario places beside the engine's traffic.

`ACTORS.get(kind)(spec, index, scenario)` creates one from its `[[actors]]`
table. To add a behaviour: a module here with an `Actor` subclass (base.py)
and one `register` line below; the spec's `kind` choices follow.
"""

from swerve.registry import Registry

ACTORS = Registry("actor kind")
ACTORS.register("stopped-car", "swerve.scenarios.actors.static:StoppedCar")
ACTORS.register("debris", "swerve.scenarios.actors.static:Debris")
ACTORS.register("slow-lead", "swerve.scenarios.actors.moving:SlowLead")
ACTORS.register("braking-lead", "swerve.scenarios.actors.moving:BrakingLead")
ACTORS.register("cut-in", "swerve.scenarios.actors.moving:CutIn")
ACTORS.register("cut-out", "swerve.scenarios.actors.moving:CutOut")
ACTORS.register("blocking", "swerve.scenarios.actors.moving:Blocking")
