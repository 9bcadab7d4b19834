"""Where numba keeps its compiled kernels: a folder per version of the source.

numba's `cache=True` notices when a function's own file changes, not when a
kernel it calls from another file does; a stale cache then silently mixes old
and new code. Every cached kernel of swerve that calls another file's kernels
lives in `vehicle/` or `control/` (sub-folders included), so the cache folder is
keyed by a hash of those files' source. The rectangle kernels of
`scenarios/geometry.py` call nothing outside their own file, which numba's own
check covers.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("vehicle", "control")


def source_digest(root: Path, folders=KERNEL_PACKAGES, suffixes=(".py",)) -> str:
    """A hash of the names and contents of every file ending in one of `suffixes` in `folders` below `root`."""
    digest = hashlib.sha256()
    for package in folders:
        for path in sorted(p for p in (root / package).rglob("*") if p.suffix in suffixes):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@lru_cache(maxsize=1)
def code_digest() -> str:
    """`source_digest` of this installation: the version of the code behind compiled and cached results."""
    return source_digest(ROOT)


def configure_numba_cache() -> None:
    """Point numba's cache at <base>/numba-<digest> (base: $NUMBA_CACHE_DIR, else ~/.cache/swerve)."""
    import numba

    base = Path(os.environ.get("NUMBA_CACHE_DIR") or Path.home() / ".cache" / "swerve")
    numba.config.CACHE_DIR = str(base / f"numba-{code_digest()}")
