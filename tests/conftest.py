"""Shared fixtures, and where a test session writes: nowhere but the repository's .test-cache/.

Set before swerve is imported, and inherited by every subprocess the tests start:

- NUMBA_CACHE_DIR = .test-cache: the compiled kernels of the tests
  (.test-cache/numba-<digest>, see vehicle/jit.py), kept between
  sessions so that a second run does not compile again; other versions' folders
  are removed after a day.
- TMPDIR = .test-cache/tmp: pytest's `tmp_path` folders (kept only for the
  failed tests of the last session, see [tool.pytest.ini_options]) and
  anything else that asks `tempfile` for a place.
- XDG_CACHE_HOME = .test-cache/xdg: the caches of libraries (matplotlib's
  font list, Mesa's shaders, ...), which would otherwise go to ~/.cache;
  MPLCONFIGDIR = .test-cache/matplotlib, which would otherwise be ~/.config.
- SWERVE_CACHE_DIR: a fresh folder per session in .test-cache/tmp, removed at
  its end (`pytest_unconfigure`), so the tests never read or write the user's cache.
"""

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

TEST_CACHE = Path(__file__).resolve().parents[1] / ".test-cache"
TEST_TMP = TEST_CACHE / "tmp"
#: [s] Folders of other kernel versions, and session caches left by killed sessions, older than this are removed.
STALE_AGE_S = 24 * 3600.0

TEST_TMP.mkdir(parents=True, exist_ok=True)
os.environ["NUMBA_CACHE_DIR"] = str(TEST_CACHE)
os.environ["TMPDIR"] = str(TEST_TMP)
os.environ["XDG_CACHE_HOME"] = str(TEST_CACHE / "xdg")
os.environ["MPLCONFIGDIR"] = str(TEST_CACHE / "matplotlib")  # else matplotlib creates ~/.config/matplotlib
tempfile.tempdir = None  # `tempfile.gettempdir()` reads TMPDIR again

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from swerve.vehicle import VehicleParams, free_rolling_state  # noqa: E402


@pytest.fixture(scope="session")
def params():
    return VehicleParams()


@pytest.fixture(scope="session")
def cruise(params):
    """Free rolling straight ahead at 70 km/h."""
    return free_rolling_state(70.0 / 3.6, params)


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def write_dist_info(site: Path, name: str, version: str, points: dict) -> Path:
    """What pip writes for a package declaring `points` in the group swerve.controllers (METADATA, entry_points.txt)."""
    info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = "".join(f"{key} = {value}\n" for key, value in points.items())
    (info / "entry_points.txt").write_text(f"[swerve.controllers]\n{lines}")
    return info


@pytest.fixture(scope="session")
def dist_info_writer():
    """`write_dist_info`, for tests that declare entry points of their own."""
    return write_dist_info


@pytest.fixture(scope="module")
def example_plugin(tmp_path_factory):
    """examples/swerve-pure-pursuit 'installed' without pip, for a test module: its src/, a dist-info with its
    entry point and examples/ (the broken controllers) on sys.path; yields those three folders."""
    import tomllib

    from swerve.control.controllers import CONTROLLERS

    package = EXAMPLES / "swerve-pure-pursuit"
    project = tomllib.loads((package / "pyproject.toml").read_text())["project"]
    site = tmp_path_factory.mktemp("site")
    write_dist_info(site, project["name"], project["version"], project["entry-points"]["swerve.controllers"])
    added = [str(site), str(package / "src"), str(EXAMPLES)]
    sys.path[:0] = added
    CONTROLLERS.refresh()
    try:
        yield added
    finally:
        for entry in added:
            sys.path.remove(entry)
        CONTROLLERS.refresh()


COUNTED_MODULE = """\"\"\"A controller whose resolutions are counted (conftest `counted_controller`).

Every import of this module and every look-up of `Counted` by name (what
resolving "counted_controller:Counted" does: `getattr(module, "Counted")`,
served by the module's __getattr__) appends a line to LOG; pickling the class
goes by its own name, `_Counted`, and counts nothing.
\"\"\"

import os

from swerve.control.controllers.open_loop import OpenLoopController

LOG = {log!r}


def _note(what):
    with open(LOG, "a") as handle:
        handle.write(f"{{what}} {{os.getpid()}}\\n")


class _Counted(OpenLoopController):
    name = "counted"
    avoids = False  # an episode designs nothing: cheap to run


def __getattr__(name):
    if name == "Counted":
        _note("lookup")
        return _Counted
    raise AttributeError(name)


_note("import")
"""


class CountedController:
    """The `counted_controller` fixture's value: the "module:Class" path and what its log counted so far."""

    module = "counted_controller"
    path = "counted_controller:Counted"

    def __init__(self, folder: Path):
        self.folder = folder
        self.log = folder / "counted.log"

    def count(self, what: str) -> int:
        """How many "import" or "lookup" lines the log holds."""
        if not self.log.is_file():
            return 0
        return sum(1 for line in self.log.read_text().splitlines() if line.split()[0] == what)

    def reset(self) -> None:
        self.log.unlink(missing_ok=True)


@pytest.fixture
def counted_controller(tmp_path, monkeypatch):
    """A module:Class controller on sys.path whose imports and look-ups by name are counted (`COUNTED_MODULE`)."""
    folder = tmp_path / "counted"
    folder.mkdir()
    counted = CountedController(folder)
    (folder / f"{counted.module}.py").write_text(COUNTED_MODULE.format(log=str(counted.log)))
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.delitem(sys.modules, counted.module, raising=False)
    yield counted
    sys.modules.pop(counted.module, None)


_SESSION_CACHE = pytest.StashKey[str]()


def pytest_configure(config):
    # Tests never read or write the user's cache; one fresh folder per test session.
    config.stash[_SESSION_CACHE] = tempfile.mkdtemp(prefix="swerve-test-cache-", dir=TEST_TMP)
    os.environ["SWERVE_CACHE_DIR"] = config.stash[_SESSION_CACHE]
    _remove_stale_folders()


def pytest_unconfigure(config):
    if _SESSION_CACHE in config.stash:
        shutil.rmtree(config.stash[_SESSION_CACHE], ignore_errors=True)


def _remove_stale_folders():
    """Kernels of other code versions and caches of killed sessions, untouched for `STALE_AGE_S`."""
    from swerve.common.digest import kernel_digest

    current = TEST_CACHE / f"numba-{kernel_digest()}"
    stale = [*TEST_CACHE.glob("numba-*"), *TEST_TMP.glob("swerve-test-cache-*")]
    for folder in stale:
        try:
            if folder != current and folder.is_dir() and time.time() - folder.stat().st_mtime > STALE_AGE_S:
                shutil.rmtree(folder, ignore_errors=True)
        except OSError:  # removed meanwhile by another session
            pass


@pytest.fixture(scope="session")
def paper_reference(params):
    from swerve.control.reference import reference_maneuver

    return reference_maneuver(params=params)


@pytest.fixture(scope="session")
def default_design(params):
    from swerve.control.design import design_controller

    return design_controller(params=params)


