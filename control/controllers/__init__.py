"""The controllers a scenario can run, by name, and the one function that resolves a name: `resolve_controller`.

A name is a built-in one below, one an installed package declares in the
entry-point group `swerve.controllers`, or a "module:Class" path to any
importable `Controller` subclass (docs/controller-api.md). A name is resolved
once, where it enters (a spec's `controller.kind`, a command's
`--controller`, a campaign's `controllers`), into a `ControllerRef`; from
there on the object is passed, never the name: the spec, the episode, the
containment (`contained.contain`), the identities in summaries, campaign
hashes and JUnit properties all take it. An episode, `swerve roa` and
`swerve maneuver` create their controller inside the containment: a failure
of the controller's code becomes a `contained.ControllerFault`. To add a
built-in controller: a module here with a `Controller` subclass (base.py),
and one `register` line below; the lists the CLI, the spec and the tests
show are read from `CONTROLLERS`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import sys
from pathlib import Path

from swerve.common.registry import Registry

CONTROLLERS = Registry(
    "controller", group="swerve.controllers", base="swerve.control.controllers.base:Controller", paths=True
)
CONTROLLERS.register("lpv", "swerve.control.controllers.lpv:LpvController")
CONTROLLERS.register("lqr", "swerve.control.controllers.lqr:LqrController")
CONTROLLERS.register("stanley", "swerve.control.controllers.stanley:StanleyController")
CONTROLLERS.register("mpc", "swerve.control.controllers.mpc:MpcController")
CONTROLLERS.register("open-loop", "swerve.control.controllers.open_loop:OpenLoopController")
CONTROLLERS.register("none", "swerve.control.controllers.open_loop:NoAvoidance")

__all__ = ["CONTROLLERS", "Controller", "ControllerRef", "resolve_controller"]

_MAX_SOURCE_FILES = 5000


@dataclasses.dataclass(frozen=True)
class ControllerRef:
    """A controller resolved from its name: the class, how it was found, and (on first use) what its code is.

    Made by `resolve_controller` only. Equal refs name the same class found
    the same way; a ref pickles with its class by reference (a worker process
    imports the class's module, it does not look the name up again) and with
    the digests computed so far.

    Attributes
    ----------
    name : str
        The name as the user wrote it: a registry name or a "module:Class" path.
    cls : type
        The `Controller` subclass it resolves to.
    selected : str
        "built-in", "entry point" or "path".
    path : str
        The "module:Class" the name stands for.
    distribution : tuple of (str, str) or None
        (name, version) of the installed package that declares the entry
        point; None for a built-in controller or a path.
    """

    name: str
    cls: type
    selected: str
    path: str
    distribution: tuple[str, str] | None = None

    def __str__(self) -> str:
        return self.name

    @property
    def builtin(self) -> bool:
        """Whether it is one of swerve's own controllers, whose code swerve's software identity covers."""
        return self.selected == "built-in"

    @functools.cached_property
    def _digests(self) -> tuple[str | None, str | None, str | None]:
        # read once per ref: an episode, a campaign's thousand identities and a JUnit file share the hashes
        return (
            *_source_digest(self.cls),
            None if self.cls.__module__.split(".")[0] == "swerve" else _package_digest(self.cls),
        )

    @property
    def source_file(self) -> str | None:
        """The class's source file (`inspect.getsourcefile`); None when it has none or it cannot be read."""
        return self._digests[0]

    @property
    def source_sha256(self) -> str | None:
        """SHA-256 of the class's source file; None when it has none."""
        return self._digests[1]

    @property
    def package_sha256(self) -> str | None:
        """SHA-256 of the source of the package that defines the class; None for one of swerve's own.

        swerve's software identity covers swerve's source only; this covers a
        plug-in's. The package is the top-level package of the class's module:
        every .py file under its folders (the first 5000, sorted), each with
        its relative path, or the module's file alone when it is a plain
        module. A class without a source file hashes its "module:Class" only.
        """
        return self._digests[2]

    @property
    def identity(self) -> dict:
        """How it was selected and what it is, JSON-ready: the summaries' and JUnit's `controller_identity`.

        Returns
        -------
        dict
            A new dict each call: "name" (as given), "selected", "path",
            "distribution" ({"name", "version"} or None), "source_file",
            "source_sha256" and "package_sha256" (the properties of the same names).
        """
        distribution = (
            None if self.distribution is None else {"name": self.distribution[0], "version": self.distribution[1]}
        )
        return {
            "name": self.name,
            "selected": self.selected,
            "path": self.path,
            "distribution": distribution,
            "source_file": self.source_file,
            "source_sha256": self.source_sha256,
            "package_sha256": self.package_sha256,
        }


def resolve_controller(name: str | ControllerRef) -> ControllerRef:
    """The controller `name` stands for, resolved (and its class imported) now.

    Parameters
    ----------
    name : str or ControllerRef
        A built-in name, an installed plug-in's name or a "module:Class" path.
        A `ControllerRef` is returned as it is: a function that takes either
        resolves a name once and passes a resolved controller on untouched.

    Returns
    -------
    ControllerRef

    Raises
    ------
    ValueError
        One line naming the problem: an unknown name (the available ones
        listed), a module that cannot be imported or raises on import, an
        attribute that is missing or not a `Controller` subclass (`CONTROLLERS.get`).
    """
    if isinstance(name, ControllerRef):
        return name
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r} (available: {CONTROLLERS.describe()})")
    cls = CONTROLLERS.get(name)
    origin = CONTROLLERS.origin(name)
    dist = origin["distribution"]
    return ControllerRef(
        name, cls, origin["selected"], origin["path"], None if dist is None else (dist["name"], dist["version"])
    )


def _source_digest(cls: type) -> tuple[str | None, str | None]:
    """(the class's source file, its SHA-256); (None, None) when it has none or it cannot be read."""
    try:
        source = inspect.getsourcefile(cls)
    except TypeError:  # a class of a compiled extension or of the interpreter
        return None, None
    if source is None:
        return None, None
    try:
        with open(source, "rb") as handle:
            return source, hashlib.sha256(handle.read()).hexdigest()
    except OSError:
        return None, None


def _package_digest(cls: type) -> str:
    """SHA-256 of the source of the top-level package of `cls`'s module (`ControllerRef.package_sha256`)."""
    top = sys.modules.get(cls.__module__.split(".")[0])
    folders = [Path(folder) for folder in (getattr(top, "__path__", None) or [])]
    files = [(folder, p) for folder in folders for p in sorted(folder.rglob("*.py")) if "__pycache__" not in p.parts]
    if not folders and getattr(top, "__file__", None):
        files = [(Path(top.__file__).parent, Path(top.__file__))]
    digest = hashlib.sha256(f"{cls.__module__}:{cls.__qualname__}\n".encode())
    for folder, path in files[:_MAX_SOURCE_FILES]:
        try:
            data = path.read_bytes()
        except OSError:
            continue
        digest.update(f"{path.relative_to(folder).as_posix()}\n".encode())
        digest.update(hashlib.sha256(data).digest())
    return digest.hexdigest()


def __getattr__(name: str):
    # `Controller` on first use: listing the names (a spec's choices, --help) imports no model or solver
    if name == "Controller":
        from swerve.control.controllers.base import Controller

        return Controller
    raise AttributeError(f"module 'swerve.control.controllers' has no attribute {name!r}")
