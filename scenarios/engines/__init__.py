"""Traffic engines by name: `ENGINES.get(name)(render=...)` creates one (protocol in base.py).

To add an engine: a module here with a class that implements `Engine`, and
one `register` line below; `--backend` and the tests' engine lists follow.
"""

import os

from swerve.common.registry import Registry

# Before any engine imports pygame: SDL must not install its own SIGINT/SIGTERM handlers (it turns
# them into a Quit event that nobody reads, so a run could not be stopped), and pygame's banner is noise.
os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

ENGINES = Registry("engine")
ENGINES.register("highway-env", "swerve.scenarios.engines.highway_env:HighwayEnvEngine")
ENGINES.register("sumo", "swerve.scenarios.engines.sumo:SumoEngine")
