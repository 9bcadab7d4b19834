"""What produced a result: the package version and a hash of the source behind it.

Summaries and records carry `software_identity()` so that a result can be
traced to the code that computed it, installed or not (a source tree's
version is "0+unknown", its hash still says which source it was).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

from swerve import __version__

ROOT = Path(__file__).resolve().parents[1]
SOURCE_FOLDERS = ("swerve", "vehicle", "control", "scenarios")


def source_digest(root: Path = ROOT) -> str:
    """sha256 (16 hex digits) of the names and contents of every .py and .toml file in `SOURCE_FOLDERS` of `root`."""
    digest = hashlib.sha256()
    for folder in SOURCE_FOLDERS:
        for path in sorted(p for p in (root / folder).rglob("*") if p.suffix in (".py", ".toml")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@lru_cache(maxsize=1)
def software_identity() -> dict:
    """{"package", "version", "source_sha256"} of this installation, JSON-ready."""
    return {"package": "swerve", "version": __version__, "source_sha256": source_digest()}
