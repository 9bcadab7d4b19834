"""swerve: testing emergency collision-avoidance control in simulated traffic.

One import namespace over the repository's folders (pyproject.toml maps them):
`swerve.vehicle` (vehicle/), `swerve.control` (control/), `swerve.scenarios`
(scenarios/), and `swerve.cli`. Importing `swerve.scenarios` registers the
gymnasium environments (idempotently), as `import highway_env` does.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("swerve")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"
