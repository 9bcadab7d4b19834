"""The world a scenario describes: its spec and loader, road geometry, traffic layout, cone tracks, actors,
and what physics allows in it (feasibility). Imports nothing of the other rooms of `swerve.scenarios`."""
