"""Traffic scenarios around the nonlinear ego, on highway-env or SUMO.

Importing this package registers the gymnasium environment `ENV_ID`
(`gym_env.SwerveEnv`, an agent driving the ego; idempotently, as `import
highway_env` does for its own); the engines themselves are imported only when
a scenario asks for one.
"""

if __name__ != "swerve.scenarios":  # the repository root is on sys.path: see swerve/common/toplevel.py
    from swerve.common.toplevel import yield_to_installed

    yield_to_installed(__name__, __file__)
else:
    from gymnasium.envs.registration import register, registry

    from swerve.scenarios.world.loader import library_names, load_scenario
    from swerve.scenarios.world.spec import ScenarioSpec, SpecError

    ENV_ID = "swerve/HighwayObstacle-v0"

    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="swerve.scenarios.episode.gym_env:SwerveEnv")

    __all__ = ["ENV_ID", "ScenarioSpec", "SpecError", "library_names", "load_scenario"]
