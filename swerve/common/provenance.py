"""What produced a result: the package version and a hash of the source behind it.

Summaries and records carry `software_identity()` so that a result can be
traced to the code that computed it, installed or not (a source tree's
version is "0+unknown", its hash still says which source it was).
"""

from __future__ import annotations

from functools import lru_cache

from swerve import __version__
from swerve.common.digest import source_digest

SOURCE_PACKAGES = ("swerve", "swerve.vehicle", "swerve.control", "swerve.scenarios")


@lru_cache(maxsize=1)
def software_identity() -> dict:
    """{"package", "version", "source_sha256"} of this installation, JSON-ready.

    The hash covers every .py and .toml file (the scenario library) of `SOURCE_PACKAGES`
    (the `swerve` package's own folder holds the others only in a wheel; `source_digest` finds each by its
    import name, so a sub-package is hashed under its own name whichever way swerve is installed).
    """
    digest = source_digest(SOURCE_PACKAGES, (".py", ".toml"))
    return {"package": "swerve", "version": __version__, "source_sha256": digest}
