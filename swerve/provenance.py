"""What produced a result: the package version and a hash of the source behind it.

Summaries and records carry `software_identity()` so that a result can be
traced to the code that computed it, installed or not (a source tree's
version is "0+unknown", its hash still says which source it was).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from swerve import __version__
from swerve.vehicle._jit_cache import source_digest

ROOT = Path(__file__).resolve().parents[1]
SOURCE_FOLDERS = ("swerve", "vehicle", "control", "scenarios")


@lru_cache(maxsize=1)
def software_identity() -> dict:
    """{"package", "version", "source_sha256"} of this installation, JSON-ready.

    The hash covers every .py and .toml file (the scenario library) of `SOURCE_FOLDERS`.
    """
    digest = source_digest(ROOT, SOURCE_FOLDERS, (".py", ".toml"))
    return {"package": "swerve", "version": __version__, "source_sha256": digest}
