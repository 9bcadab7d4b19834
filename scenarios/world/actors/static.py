"""Actors that stand still: a stopped car and a piece of debris, the first version's obstacles."""

from __future__ import annotations

from swerve.scenarios.world.actors.base import Actor


class StoppedCar(Actor):
    """A car standing in its lane (the engine's traffic sees it and stops or changes lane)."""

    kind = "stopped-car"
    length_m, width_m = 5.0, 2.0


class Debris(Actor):
    """A 2 m x 2 m object lying in its lane."""

    kind = "debris"
    length_m, width_m = 2.0, 2.0
