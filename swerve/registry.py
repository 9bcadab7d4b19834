"""Name -> class registries for the project's seams: controllers, actor behaviours, traffic engines.

An entry is a class or a "module:Class" path imported on first use, so that
listing the names (for a spec's choices, a CLI's --help) imports nothing heavy
and an entry's module may import the package that registers it.
"""

from __future__ import annotations

import importlib


class Registry:
    """Named classes of one kind ("controller", "engine", ...)."""

    def __init__(self, kind: str, entries: dict[str, str | type] | None = None):
        self.kind = kind
        self._entries: dict[str, str | type] = dict(entries or {})

    def register(self, name: str, target: str | type) -> None:
        """Add `name` -> a class or a "module:Class" path; a name is registered once."""
        if name in self._entries and self._entries[name] is not target:
            raise ValueError(f"{self.kind} {name!r} is registered already")
        self._entries[name] = target

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def get(self, name: str) -> type:
        """The class registered as `name`; ValueError naming the choices for an unknown name."""
        try:
            target = self._entries[name]
        except KeyError:
            raise ValueError(f"unknown {self.kind} {name!r} (available: {', '.join(self._entries)})") from None
        if isinstance(target, str):
            module, _, attribute = target.partition(":")
            target = getattr(importlib.import_module(module), attribute)
            self._entries[name] = target
        return target
