"""Where swerve keeps what it caches: designs, references, compiled kernels, and its commands' matplotlib cache.

One folder, `cache_root()`: $SWERVE_CACHE_DIR, else $XDG_CACHE_HOME/swerve, else ~/.cache/swerve. Inside it
`numba-<source hash>/` holds the compiled kernels (`swerve.vehicle.jit`; $NUMBA_CACHE_DIR, when set, is the
user's choice for numba and wins), `matplotlib/` the font list matplotlib builds on its first import in a
swerve command (`use_for_matplotlib`), and the rest are the design and reference entries (`swerve.control.cache`).
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """The folder of everything swerve caches (module docstring); not created here."""
    if os.environ.get("SWERVE_CACHE_DIR"):
        return Path(os.environ["SWERVE_CACHE_DIR"])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "swerve"
    return Path.home() / ".cache" / "swerve"


def use_for_matplotlib() -> None:
    """In a swerve command (not when swerve is imported into someone's own program): matplotlib's folder is
    `cache_root()/matplotlib` unless $MPLCONFIGDIR names one.

    matplotlib otherwise creates ~/.config/matplotlib and writes its font list to ~/.cache/matplotlib; and a
    matplotlibrc of the user's would change the look of the figures a command writes, which are results.
    Set before matplotlib is imported (it reads the variable once); children (workers) inherit it.
    """
    os.environ.setdefault("MPLCONFIGDIR", str(cache_root() / "matplotlib"))
