"""Name -> class registries for the project's seams: controllers, actor behaviours, traffic engines.

An entry is a class or a "module:Class" path imported on first use, so that
listing the names (for a spec's choices, a CLI's --help) imports nothing heavy
and an entry's module may import the package that registers it. A registry
with an entry-point `group` also lists what other installed packages declare
in that group (`importlib.metadata`), and one that takes `paths` resolves any
"module:Class" path given as a name: this is how a user's own controller
reaches every command (docs/controller-api.md).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import re

from swerve.common.text import described

# a dotted module name, a colon, a dotted attribute path: "mypkg.avoid:MyController"
_PATH = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")


def is_class_path(name: str) -> bool:
    """Whether `name` is written as a "module:Class" path."""
    return isinstance(name, str) and bool(_PATH.match(name))


class Registry:
    """Named classes of one kind ("controller", "engine", ...).

    Parameters
    ----------
    kind : str
        What the entries are, for messages.
    entries : dict, optional
        Built-in names -> class or "module:Class" path.
    group : str, optional
        An entry-point group: each installed entry point in it adds a name. A
        plug-in cannot take a built-in name; such an entry point is listed by
        `shadowed` and never loaded.
    base : str or type, optional
        The class (or its "module:Class" path) every resolved entry must subclass.
    paths : bool
        Whether a "module:Class" path is accepted as a name.
    """

    def __init__(
        self,
        kind: str,
        entries: dict[str, str | type] | None = None,
        *,
        group: str | None = None,
        base: str | type | None = None,
        paths: bool = False,
    ):
        self.kind = kind
        self.group = group
        self.paths = paths
        self._base = base
        self._entries: dict[str, str | type] = dict(entries or {})
        self._plugins: dict[str, str] | None = None  # read from the installed metadata on first use
        self._points: dict[str, importlib.metadata.EntryPoint] = {}
        self._shadowed: list[str] = []

    def register(self, name: str, target: str | type) -> None:
        """Add `name` -> a class or a "module:Class" path; a name is registered once."""
        if name in self._entries and self._entries[name] is not target:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self._entries[name] = target

    def refresh(self) -> None:
        """Read the installed entry points again (after a package was installed in this process)."""
        importlib.invalidate_caches()  # importlib.metadata's view of each sys.path folder, and the import system's
        self._plugins = None

    def _installed(self) -> dict[str, str]:
        if self._plugins is None:
            self._plugins, self._points, self._shadowed = {}, {}, []
            if self.group is not None:
                for point in sorted(importlib.metadata.entry_points(group=self.group), key=lambda p: p.name):
                    if point.name in self._entries:
                        self._shadowed.append(f"{point.name} = {point.value}")
                    elif point.name not in self._plugins:
                        self._plugins[point.name] = point.value
                        self._points[point.name] = point
        return self._plugins

    @property
    def shadowed(self) -> tuple[str, ...]:
        """Installed entry points ignored because their name is a built-in one ("name = module:Class")."""
        self._installed()
        return tuple(self._shadowed)

    def builtin_names(self) -> tuple[str, ...]:
        """The names registered in code, in registration order."""
        return tuple(self._entries)

    def plugin_names(self) -> tuple[str, ...]:
        """The names installed packages declare in the entry-point group, sorted."""
        return tuple(self._installed())

    def names(self) -> tuple[str, ...]:
        """Every name: the built-in ones in registration order, then the installed plug-ins."""
        return self.builtin_names() + self.plugin_names()

    def __contains__(self, name: str) -> bool:
        """Whether `name` is a known name or, where paths are accepted, written as one (not imported here)."""
        return name in self._entries or name in self._installed() or (self.paths and is_class_path(name))

    def describe(self) -> str:
        """The choices, for messages: the names, and "module:Class" where paths are accepted."""
        return ", ".join(self.names()) + (", or a module:Class path" if self.paths else "")

    def get(self, name: str) -> type:
        """The class `name` stands for; ValueError with one line naming the
        problem (unknown, not importable, wrong base).
        """
        if name in self._entries:
            target = self._entries[name]
        elif name in self._installed():
            target = self._installed()[name]
        elif self.paths and is_class_path(name):
            target = name
        else:
            raise ValueError(f"unknown {self.kind} {name!r} (available: {self.describe()})")
        if isinstance(target, str):
            target = self._load(name, target)
            if name in self._entries:
                self._entries[name] = target
        return target

    def origin(self, name: str) -> dict:
        """How `name` is resolved, JSON-ready (imports nothing; ValueError for an unknown name, as `get`).

        Returns
        -------
        dict
            "selected": "built-in", "entry point" or "path"; "path": the
            "module:Class" it stands for; "distribution": {"name", "version"} of
            the installed package that declares the entry point (None otherwise).
        """
        if name in self._entries:
            target = self._entries[name]
            path = target if isinstance(target, str) else f"{target.__module__}:{target.__qualname__}"
            return {"selected": "built-in", "path": path, "distribution": None}
        if name in self._installed():
            dist = getattr(self._points[name], "dist", None)
            distribution = None if dist is None else {"name": dist.metadata["Name"], "version": dist.version}
            return {"selected": "entry point", "path": self._plugins[name], "distribution": distribution}
        if self.paths and is_class_path(name):
            return {"selected": "path", "path": name, "distribution": None}
        raise ValueError(f"unknown {self.kind} {name!r} (available: {self.describe()})")

    def load(self, name: str, path: str) -> type:
        """The class at the "module:Class" `path` that `name` stands for, imported now (not kept): ValueError with
        one line naming the problem (not importable, raised or exited on import, wrong base)."""
        return self._load(name, path)

    def _load(self, name: str, path: str) -> type:
        module, _, attribute = path.partition(":")
        try:
            target = importlib.import_module(module)
            for part in attribute.split("."):
                target = getattr(target, part)
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001 - user code: whatever it raises on import (sys.exit too)
            detail = described(error).splitlines()[0] if described(error) else ""
            raise ValueError(
                f"cannot load {self.kind} {name!r} from {path}: {type(error).__name__}: {detail}"
            ) from None
        base = self._base
        if isinstance(base, str):
            base_module, _, base_name = base.partition(":")
            base = self._base = getattr(importlib.import_module(base_module), base_name)
        if not isinstance(target, type) or (base is not None and not issubclass(target, base)):
            wanted = f"a subclass of {base.__module__}.{base.__qualname__}" if base is not None else "a class"
            raise ValueError(f"{self.kind} {name!r} ({path}) is not {wanted}")
        return target
