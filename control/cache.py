"""A small on-disk cache of numpy arrays, keyed by a hash of everything that determines them.

Entries are plain .npz files (loaded with allow_pickle=False), written atomically
(a temporary file renamed into place), so a crash never leaves a half entry.
The folder is $SWERVE_CACHE_DIR, else ~/.cache/swerve.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from swerve.vehicle._jit_cache import code_digest

#: Bump to invalidate every entry by hand; the code itself is also hashed into each key.
CACHE_VERSION = 1


def cache_dir() -> Path:
    return Path(os.environ.get("SWERVE_CACHE_DIR", Path.home() / ".cache" / "swerve"))


def _canonical(value):
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest() + str(value.shape)
    if isinstance(value, float):
        return repr(value)
    return value


def cache_key(kind: str, **parts) -> str:
    """A hex digest of `kind`, the cache version, the code and `parts` (dataclasses, numbers, arrays)."""
    text = json.dumps(
        {"kind": kind, "version": CACHE_VERSION, "code": code_digest(), "parts": _canonical(parts)}, sort_keys=True
    )
    return f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:20]}"


def load(key: str) -> dict[str, np.ndarray] | None:
    """The arrays stored under `key`, or None if there is no readable entry."""
    path = cache_dir() / f"{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError):
        return None


def store(key: str, arrays: dict[str, np.ndarray]) -> Path:
    """Write `arrays` under `key` atomically; returns the file's path."""
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{key}.npz"
    handle, temporary = tempfile.mkstemp(dir=folder, suffix=".npz.tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, **arrays)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path
