"""Traffic engines by name: `ENGINES.get(name)(render=...)` creates one (protocol in base.py).

To add an engine: a module here with a class that implements `Engine`, and
one `register` line below; `--backend` and the tests' engine lists follow.
"""

from swerve.registry import Registry

ENGINES = Registry("engine")
ENGINES.register("highway-env", "swerve.scenarios.engines.highway_env:HighwayEnvEngine")
ENGINES.register("sumo", "swerve.scenarios.engines.sumo:SumoEngine")
