"""A small on-disk cache of numpy arrays, keyed by a hash of everything that determines them.

Entries are plain .npz files (loaded with allow_pickle=False), written atomically
(a temporary file renamed into place), so a crash never leaves a half entry.
The folder is `swerve.common.cache_folder.cache_root()`: $SWERVE_CACHE_DIR, else
$XDG_CACHE_HOME/swerve, else ~/.cache/swerve.

Every entry carries the SHA-256 of its own arrays (`CONTENT_KEY`, `content_digest`):
an entry whose numbers were changed after it was written (a zeroed gain) no
longer matches it. An entry is checked when it is loaded, for that hash and
against what the caller needs (`Field`s: keys, shapes, kinds, finiteness);
an unreadable, changed or bad entry is named in one
warning line (logger "swerve.control.cache"), deleted, and reported as missing,
so the caller recomputes it. Temporaries left by a writer that was killed
(`*.npz.tmp`) are removed by the next `store`: those older than `ORPHAN_AGE_S`
that no live writer holds locked.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

try:
    import fcntl
except ImportError:  # not POSIX: a live writer is told from an orphan by age alone
    fcntl = None

from swerve.common.atomic import open_written_whole
from swerve.common.cache_folder import cache_root
from swerve.common.digest import kernel_digest

#: Bump to invalidate every entry by hand; the code itself is also hashed into each key.
#: 2: entries carry the hash of their arrays (`CONTENT_KEY`).
CACHE_VERSION = 2

#: The array of an entry that holds the SHA-256 (hex) of all its other arrays (`content_digest`).
CONTENT_KEY = "content_sha256"


def content_digest(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 (hex) over the names, dtypes, shapes and bytes of `arrays` (name -> array), in name order,
    the `CONTENT_KEY` entry left out: what an entry's numbers are, independent of how the file packs them."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        if name == CONTENT_KEY:
            continue
        value = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}\0{value.dtype.str}\0{value.shape}\0".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def cache_dir() -> Path:
    return cache_root()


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
        {"kind": kind, "version": CACHE_VERSION, "code": kernel_digest(), "parts": _canonical(parts)}, sort_keys=True
    )
    return f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:20]}"


KINDS = ("number", "text", "json")

#: [s] A temporary this old, and not locked by its writer, is an orphan (a writer killed mid-write).
ORPHAN_AGE_S = 600.0

_TEMPORARY_SUFFIX = ".npz.tmp"
_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Field:
    """What one array of a cache entry must be for its caller to use it.

    Attributes
    ----------
    shape : tuple or None
        The array's shape, an axis None for any length, () for a scalar; None for any shape.
    kind : "number" (bool, integer, floating or complex), "text" (a string)
        or "json" (a string holding JSON)
    finite : bool
        Numbers only: no NaN and no infinity.
    json_keys : tuple of str
        "json" only: the object must be a mapping with these keys.
    """

    shape: tuple | None = None
    kind: str = "number"
    finite: bool = True
    json_keys: tuple = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")

    def problem(self, value: np.ndarray) -> str | None:
        """What is wrong with `value`, or None."""
        if self.shape is not None and (
            value.ndim != len(self.shape) or any(n not in (None, m) for n, m in zip(self.shape, value.shape))
        ):
            expected = ", ".join("any" if n is None else str(n) for n in self.shape)
            return f"has shape {value.shape}, expected ({expected})"
        if self.kind == "number":
            if not (value.dtype == bool or np.issubdtype(value.dtype, np.number)):
                return f"holds {value.dtype}, expected numbers"
            bad = np.size(value) - np.count_nonzero(np.isfinite(value)) if self.finite else 0
            return f"has {bad} non-finite values of {np.size(value)}" if bad else None
        if value.dtype.kind != "U":
            return f"holds {value.dtype}, expected text"
        if self.kind == "json":
            for text in value.flat:
                try:
                    parsed = json.loads(str(text))
                except ValueError as error:
                    return f"is not JSON ({error})"
                missing = [k for k in self.json_keys if not isinstance(parsed, dict) or k not in parsed]
                if missing:
                    return f"lacks {', '.join(missing)}"
        return None


#: What an entry must hold: for each required key, a `Field` (or a shape, for finite numbers of that shape).
Schema = Mapping[str, Field | tuple]


def _field(rule) -> Field:
    return rule if isinstance(rule, Field) else Field(shape=tuple(rule))


def load(key: str, required: Schema | None = None) -> dict[str, np.ndarray] | None:
    """The arrays stored under `key`, or None if there is no usable entry.

    `required` maps each key the caller needs to its `Field` (a tuple is short
    for finite numbers of that shape); other keys are allowed. An entry that
    cannot be read or does not satisfy `required` is named in a warning,
    deleted, and None is returned: the caller recomputes and stores it again.
    """
    path = cache_dir() / f"{key}.npz"
    schema = {name: _field(rule) for name, rule in (required or {}).items()}
    try:
        stream = open(path, "rb")
    except FileNotFoundError:
        return None
    except OSError as error:
        _log.warning("swerve cache: cannot read %s (%s); recomputing", path, error)
        return None
    with stream:
        identity = _identity(os.fstat(stream.fileno()))
        try:
            with np.load(stream, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except Exception as error:  # whatever numpy or zipfile make of damaged bytes (a .npy has no `files`)
            problem = f"unreadable ({type(error).__name__}: {error})"
        else:
            problem = _problem(arrays, schema)
    if problem is None:
        return arrays
    _discard(path, identity, problem)
    return None


def _problem(arrays: dict[str, np.ndarray], schema: dict[str, Field]) -> str | None:
    if CONTENT_KEY not in arrays:
        return f"has no {CONTENT_KEY} (the hash of its numbers)"
    if str(arrays.pop(CONTENT_KEY)) != content_digest(arrays):
        return "its numbers do not match their hash: changed after they were written"
    missing = [name for name in schema if name not in arrays]
    if missing:
        return f"lacks {', '.join(missing)}"
    for name, field in schema.items():
        problem = field.problem(arrays[name])
        if problem is not None:
            return f"{name} {problem}"
    return None


def discard(key: str, problem: str) -> None:
    """Delete the entry under `key`, which its caller found wrong (`problem`, named in the warning line)."""
    path = cache_dir() / f"{key}.npz"
    try:
        identity = _identity(path.stat())
    except OSError:
        return
    _discard(path, identity, problem)


def _identity(stat: os.stat_result) -> tuple:
    return stat.st_ino, stat.st_size, stat.st_mtime_ns


def _discard(path: Path, identity: tuple, problem: str) -> None:
    """Delete the bad entry at `path`, unless a writer has meanwhile replaced it (it is not the file read)."""
    try:
        if _identity(path.stat()) == identity:
            path.unlink()
        else:
            problem += " (a newer entry written meanwhile is kept)"
    except FileNotFoundError:
        pass
    except OSError as error:
        problem += f" (not deleted: {error})"
    _log.warning("swerve cache: discarded %s: %s; recomputing", path, problem)


def store(key: str, arrays: dict[str, np.ndarray]) -> Path:
    """Write `arrays` under `key` atomically, with their hash (`CONTENT_KEY`); returns the file's path.

    The temporary is locked while it is written (where the platform has
    `fcntl.flock`), so that another process's `remove_orphans` leaves it alone.
    """
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    remove_orphans(folder)
    path = folder / f"{key}.npz"
    if CONTENT_KEY in arrays:
        raise ValueError(f"{CONTENT_KEY} is the cache's own key")
    with open_written_whole(path, lock=True, suffix=_TEMPORARY_SUFFIX) as stream:
        np.savez(stream, **arrays, **{CONTENT_KEY: np.array(content_digest(arrays))})
    return path


def remove_orphans(folder: Path | None = None, age_s: float = ORPHAN_AGE_S) -> list[Path]:
    """Delete the temporaries of killed writers in `folder` (default `cache_dir()`); returns them.

    A temporary is an orphan when it was last modified more than `age_s` [s]
    ago and no process holds its lock: a live writer's (another process
    storing, possibly the same entry) is kept, however slow it is.
    """
    folder = cache_dir() if folder is None else folder
    removed = []
    now = time.time()
    for temporary in folder.glob(f"*{_TEMPORARY_SUFFIX}"):
        try:
            if now - temporary.stat().st_mtime < age_s:
                continue
            with open(temporary, "rb") as probe:
                if fcntl is not None:
                    try:
                        fcntl.flock(probe.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                    except OSError:
                        continue  # a writer holds it
                temporary.unlink()
        except OSError:  # gone meanwhile (renamed into place or removed by another process)
            continue
        removed.append(temporary)
    return removed
