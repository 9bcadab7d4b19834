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
- Hypothesis's example database: .test-cache/hypothesis (else .hypothesis/ in
  the working folder); its profile "swerve" checks no wall time.
- SWERVE_CACHE_DIR: a fresh folder per session in .test-cache/tmp, removed at
  its end (`pytest_unconfigure`), so the tests never read or write the user's cache.
  It starts with the entries (designs, references, track fits) that earlier
  sessions made with this version of everything that makes them, kept in
  .test-cache/designs-<digest> (`store_identity`): a second session designs
  nothing it designed before, and a new version of the code, its data or any
  installed package starts from nothing. What a session adds is kept there at
  its end; other versions' folders are removed after a day.

  With pytest-xdist's workers (pyproject's addopts), the session's folder is the
  controller's: it seeds it and keeps what the workers added once they are done;
  a design one worker made is there for the other.

  Why a folder per version, and not the cache's own keys alone: a key
  (`swerve.control.cache.cache_key`) hashes what the design is asked for and
  the source of swerve.vehicle and swerve.control, not the versions of the
  solver and the numerical libraries (cvxpy, CLARABEL, numpy, scipy, numba),
  the shipped maneuver library (its stored amplitudes make the references the
  planner designs on) or the scenario code that builds references. The
  folder's digest adds all of those, so an entry is only ever read by the
  code, data and packages that made it.
"""

import hashlib
import json
import os
import platform
import shutil
import signal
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
from threadpoolctl import threadpool_limits  # noqa: E402

# BLAS on one thread, as in the CLI's process (`swerve.cli.main`) and its workers: every matrix here is small, and
# a second thread only contends with the other test worker's on two cores (and a test's speed depended on
# whether an earlier test in its worker had run `main`, which sets the limit for good)
threadpool_limits(1)
from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis.database import DirectoryBasedExampleDatabase  # noqa: E402

# Hypothesis: no wall-clock check (its deadline per example and its "too slow" health check fail a test on a
# loaded machine, not a wrong one), and its example database below .test-cache like everything else.
settings.register_profile(
    "swerve",
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    database=DirectoryBasedExampleDatabase(str(TEST_CACHE / "hypothesis")),
)
settings.load_profile("swerve")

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

    def count(self, what: str, here: bool | None = None) -> int:
        """How many "import" or "lookup" lines the log holds: of this process (`here` True), of others (False:
        the child processes that resolve and run it), of all (None)."""
        if not self.log.is_file():
            return 0
        lines = [line.split() for line in self.log.read_text().splitlines()]
        mine = str(os.getpid())
        return sum(1 for kind, pid in lines if kind == what and (here is None or (pid == mine) == here))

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
_STORE = pytest.StashKey[dict]()


#: The packages whose files (source and data) make the cached entries; with the installed distributions.
STORE_PACKAGES = ("swerve", "swerve.vehicle", "swerve.control", "swerve.scenarios")
STORE_SUFFIXES = (".py", ".npz", ".toml")


def store_identity() -> dict:
    """Everything a cache entry of the tests can depend on besides its key (module docstring): a digest of
    swerve's source and data files, every installed distribution's name and version, the Python, the machine."""
    import sysconfig
    from importlib import metadata

    from swerve.common.digest import folder_digest, package_folder

    source = folder_digest({name: package_folder(name) for name in STORE_PACKAGES}, STORE_SUFFIXES)
    # the interpreter's site-packages, not sys.path: tests put dist-infos of their own on it for a while
    sites = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    installed = sorted(f"{d.metadata['Name']}=={d.version}" for d in metadata.distributions(path=sites))
    return {"source": source, "installed": installed, "python": sys.version, "machine": platform.machine()}


def store_folder(identity: dict) -> Path:
    """Where the cache entries of the sessions of `identity` are kept (.test-cache/designs-<digest>)."""
    return TEST_CACHE / f"designs-{hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]}"


def pytest_generate_tests(metafunc):
    """`@pytest.mark.each_engine("backend")`: the test runs once per engine of the registry, its name in `backend`.

    The list is the registry's (`swerve.scenarios.engines.ENGINES`), so a new engine is tested by every such test;
    an engine whose name is also a marker (sumo) carries that marker, so that `-m "not sumo"` leaves it out.
    """
    marker = metafunc.definition.get_closest_marker("each_engine")
    if marker is None:
        return
    from swerve.scenarios.engines import ENGINES

    markers = {line.split(":")[0].split("(")[0].strip() for line in metafunc.config.getini("markers")}
    engines = [
        pytest.param(name, marks=getattr(pytest.mark, name)) if name in markers else name for name in ENGINES.names()
    ]
    metafunc.parametrize(marker.args[0], engines)


def _xdist_worker(config) -> bool:
    return hasattr(config, "workerinput")


def pytest_configure(config):
    if _xdist_worker(config):  # SWERVE_CACHE_DIR is the controller's session folder (inherited): shared
        return
    # Tests never read or write the user's cache; one fresh folder per test session, seeded from the store.
    session = Path(tempfile.mkdtemp(prefix="swerve-test-cache-", dir=TEST_TMP))
    config.stash[_SESSION_CACHE] = str(session)
    os.environ["SWERVE_CACHE_DIR"] = str(session)
    config.stash[_STORE] = identity = store_identity()
    store = store_folder(identity)
    _remove_stale_folders(store)
    for entry in store.glob("*.npz") if store.is_dir() else ():
        try:
            shutil.copyfile(entry, session / entry.name)  # a copy: nothing a session does reaches the store
        except OSError:  # removed meanwhile (another session's clean-up)
            pass


def pytest_sessionfinish(session):
    config = session.config
    if _SESSION_CACHE not in config.stash:
        return
    before, after = config.stash[_STORE], store_identity()
    if before == after:
        _keep_new_entries(Path(config.stash[_SESSION_CACHE]), store_folder(before))
        return
    changed = ", ".join(part for part in before if before[part] != after[part])
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:  # the session's entries may come from two versions: none is kept
        reporter.write_line(
            f"design cache: nothing kept in .test-cache/designs-*, the {changed} changed during the session"
        )


def pytest_unconfigure(config):
    if _SESSION_CACHE in config.stash:
        shutil.rmtree(config.stash[_SESSION_CACHE], ignore_errors=True)


def _keep_new_entries(session: Path, store: Path) -> None:
    """Copy the entries of `session` that `store` lacks into it, each whole (a temporary renamed into place).

    Only whole entries exist under their names (`swerve.control.cache.store` writes them so; a writer's
    temporary ends in .npz.tmp), and each is read once here before it is kept.
    """

    for entry in session.glob("*.npz"):
        kept = store / entry.name
        if kept.exists():
            continue
        store.mkdir(parents=True, exist_ok=True)
        try:
            with np.load(entry, allow_pickle=False) as data:
                data.files  # noqa: B018 - a readable archive
        except Exception:  # noqa: BLE001 - whatever a damaged file raises: not kept
            continue
        temporary = store / f".{entry.name}.{os.getpid()}.part"
        try:
            shutil.copyfile(entry, temporary)
            os.replace(temporary, kept)
        except OSError:
            temporary.unlink(missing_ok=True)


def _remove_stale_folders(store: Path):
    """Kernels and stores (`store` is this version's) of other versions, and caches of killed sessions,
    untouched for `STALE_AGE_S`."""
    from swerve.common.digest import kernel_digest

    current = {TEST_CACHE / f"numba-{kernel_digest()}", store}
    stale = [*TEST_CACHE.glob("numba-*"), *TEST_CACHE.glob("designs-*"), *TEST_TMP.glob("swerve-test-cache-*")]
    for folder in stale:
        try:
            if folder not in current and folder.is_dir() and time.time() - folder.stat().st_mtime > STALE_AGE_S:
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


#: With pytest-xdist, these test files are handed out first (`--dist loadfile --no-loadscope-reorder`): they
#: take the longest (on 2 idle cores, 2026-12-24, from a fresh .test-cache: test_compare 180-260 s, test_sweep
#: about 250 s, test_axle_torques about 120 s, test_following 100 s, test_sandbox and test_testing about 80 s
#: each), and started last they would leave one worker running alone at the end. A file missing here only
#: costs some parallelism.
LONGEST_FIRST = (
    "scenarios/suite/test_compare.py",
    "scenarios/suite/test_sweep.py",
    "scenarios/episode/test_axle_torques.py",
    "scenarios/drive/test_following.py",
    "scenarios/suite/test_sandbox.py",
    "scenarios/suite/test_testing.py",
)


def pytest_collection_modifyitems(config, items):
    if not _xdist_worker(config):  # in one process the order stays the files' own
        return
    rank = {name: index for index, name in enumerate(LONGEST_FIRST)}
    here = Path(__file__).resolve().parent
    items.sort(key=lambda item: rank.get(Path(item.path).resolve().relative_to(here).as_posix(), len(rank)))


def _handles_sigterm(pid: int) -> bool:
    """Whether process `pid` has its own SIGTERM handler yet (Linux: the caught-signals mask of /proc/PID/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught, 16) >> (signal.SIGTERM - 1) & 1)


@pytest.fixture
def handles_sigterm():
    """`_handles_sigterm`: the signal tests of swerve test and swerve sweep send SIGTERM once a child can take it."""
    return _handles_sigterm
