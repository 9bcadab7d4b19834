"""Actor behaviours by kind: the road users a scenario places beside the engine's traffic.

`ACTORS.get(kind)(spec, index, scenario)` creates one from its `[[actors]]`
table. To add a behaviour: a module here with an `Actor` subclass (base.py)
and one `register` line below; the spec's `kind` choices follow.
"""

from swerve.common.registry import Registry

ACTORS = Registry("actor kind")
ACTORS.register("stopped-car", "swerve.scenarios.world.actors.static:StoppedCar")
ACTORS.register("debris", "swerve.scenarios.world.actors.static:Debris")
ACTORS.register("slow-lead", "swerve.scenarios.world.actors.moving:SlowLead")
ACTORS.register("braking-lead", "swerve.scenarios.world.actors.moving:BrakingLead")
ACTORS.register("cut-in", "swerve.scenarios.world.actors.moving:CutIn")
ACTORS.register("cut-out", "swerve.scenarios.world.actors.moving:CutOut")
ACTORS.register("blocking", "swerve.scenarios.world.actors.moving:Blocking")
