"""Everything swerve caches goes where the user says (SWERVE_CACHE_DIR), compiled kernels included; nothing under HOME.

The episode runs as a user's `swerve run` would, with video, in a child whose HOME is an empty folder and
which has no XDG_CACHE_HOME or MPLCONFIGDIR of its own. The compiled kernels stay in the tests' numba folder
(NUMBA_CACHE_DIR, set by conftest: a user's explicit choice for numba, which wins) so the episode does not
compile anew; where numba's folder goes without it is checked apart, in a child that only configures numba.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

SWERVE = [sys.executable, "-m", "swerve"]
OWN_FOLDERS = ("XDG_CACHE_HOME", "MPLCONFIGDIR", "NUMBA_CACHE_DIR", "SWERVE_CACHE_DIR")


def _child_environment(home: Path, **more) -> dict:
    environment = {key: value for key, value in os.environ.items() if key not in OWN_FOLDERS}
    return {**environment, "HOME": str(home), "MPLBACKEND": "Agg", **more}


def test_an_episode_with_video_writes_nothing_under_home(tmp_path):
    home, cache = tmp_path / "home", tmp_path / "cache"
    home.mkdir()
    environment = _child_environment(home, SWERVE_CACHE_DIR=str(cache), NUMBA_CACHE_DIR=os.environ["NUMBA_CACHE_DIR"])
    out = tmp_path / "run"
    command = [*SWERVE, "run", "highway-obstacle", "--set", "duration_s=3", "--out", str(out)]
    subprocess.run(command, env=environment, cwd=tmp_path, check=True, capture_output=True, timeout=600)
    assert (out / "episode.mp4").stat().st_size > 0 and (out / "summary.png").stat().st_size > 0
    assert sorted(p.relative_to(home).as_posix() for p in home.rglob("*")) == []
    assert any((cache / "matplotlib").iterdir())  # matplotlib's font list, in swerve's cache


def _numba_folder(home: Path, **more) -> Path:
    probe = "from swerve.vehicle.jit import numba; print(numba.config.CACHE_DIR)"
    environment = _child_environment(home, **more)
    result = subprocess.run([sys.executable, "-c", probe], env=environment, check=True, capture_output=True, text=True)
    return Path(result.stdout.strip())


def test_compiled_kernels_go_to_swerve_cache_folder_unless_numba_is_told(tmp_path):
    home = tmp_path / "home"
    assert _numba_folder(home, SWERVE_CACHE_DIR=str(tmp_path / "mine")).parent == tmp_path / "mine"
    assert _numba_folder(home, XDG_CACHE_HOME=str(tmp_path / "xdg")).parent == tmp_path / "xdg" / "swerve"
    assert _numba_folder(home).parent == home / ".cache" / "swerve"
    told = _numba_folder(home, SWERVE_CACHE_DIR=str(tmp_path / "mine"), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    assert told.parent == tmp_path / "numba"
    assert _numba_folder(home).name.startswith("numba-")
