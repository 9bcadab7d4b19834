"""The tests write below the repository's .test-cache/ only, and the processes they start do the same."""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())
TEST_CACHE = ROOT / ".test-cache"

PROBE = """
import json, os, tempfile
import numba
from swerve.vehicle import derivatives  # the model: importing it sets numba's cache folder (vehicle/jit.py)
from swerve.control.cache import cache_dir
print(json.dumps({
    "numba": numba.config.CACHE_DIR, "swerve": str(cache_dir()), "tmp": tempfile.gettempdir(),
    "xdg": os.environ.get("XDG_CACHE_HOME"),
}))
"""


def _places():
    import os

    import numba

    from swerve.control.cache import cache_dir

    return {
        "numba": numba.config.CACHE_DIR,
        "swerve": str(cache_dir()),
        "tmp": tempfile.gettempdir(),
        "xdg": os.environ.get("XDG_CACHE_HOME"),
    }


def test_the_session_writes_below_the_repository_and_its_subprocesses_inherit_that(tmp_path, request):
    here = _places()
    for name, place in here.items():
        assert Path(place).resolve().is_relative_to(TEST_CACHE), (name, place)
    assert Path(here["swerve"]).exists() and Path(here["numba"]).name.startswith("numba-")
    if request.config.option.basetemp is None:
        assert tmp_path.resolve().is_relative_to(TEST_CACHE / "tmp")
    # A child started as the CLI tests start theirs (`sys.executable`, the inherited environment).
    done = subprocess.run([sys.executable, "-c", PROBE], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert json.loads(done.stdout) == here
