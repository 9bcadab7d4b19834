"""numba, with its cache of compiled kernels in a folder per version of the source: every kernel module of
swerve imports numba from here (`from swerve.vehicle.jit import numba`), so the folder is set before any
kernel is decorated, and importing the rest of swerve (the spec, the CLI's help) imports no numba.

numba's `cache=True` notices when a function's own file changes, not when a
kernel it calls from another file does; a stale cache then silently mixes old
and new code. Every cached kernel of swerve that calls another file's kernels
lives in `vehicle/` or `control/` (sub-folders included), so the cache folder is
keyed by a hash of those files' source (`swerve.common.digest.kernel_digest`). The rectangle kernels of
`scenarios/world/geometry.py` call nothing outside their own file, which numba's own
check covers.
"""

from __future__ import annotations

import os
from pathlib import Path

import numba

from swerve.common.cache_folder import cache_root
from swerve.common.digest import kernel_digest


def configure_numba_cache() -> None:
    """Point numba's cache at <base>/numba-<digest>: base is $NUMBA_CACHE_DIR when the user set it, else swerve's
    cache folder (`swerve.common.cache_folder.cache_root`: $SWERVE_CACHE_DIR, ..., ~/.cache/swerve)."""
    base = Path(os.environ.get("NUMBA_CACHE_DIR") or cache_root())
    numba.config.CACHE_DIR = str(base / f"numba-{kernel_digest()}")


configure_numba_cache()  # before any kernel is decorated: its cache locator reads the folder then

__all__ = ["configure_numba_cache", "numba"]
