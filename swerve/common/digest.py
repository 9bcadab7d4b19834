"""Hashes of swerve's own source, the version of the code behind a compiled kernel, a cached design or a result.

Folders are found by their import names (`swerve.vehicle`, ...), not by where a
checkout or a wheel happens to put them, and each file enters the hash under its
package-relative name: an editable install and a wheel of one commit hash the
same bytes under the same names, and a namesake elsewhere on the path (python-control
is imported as `control`) never enters.
"""

from __future__ import annotations

import hashlib
import importlib.util
from functools import lru_cache
from pathlib import Path

#: The packages whose numba kernels call one another across files (vehicle/jit.py says why that matters).
KERNEL_PACKAGES = ("swerve.vehicle", "swerve.control")


def package_folder(package: str) -> Path:
    """The folder of the installed package `package` (e.g. "swerve.control"), found without importing it."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"{package} is not an installed package")
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def folder_digest(folders: dict[str, Path], suffixes=(".py",)) -> str:
    """16 hex digits of SHA-256 over the names and contents of the files below each folder of `folders`
    (package name -> folder) whose names end in one of `suffixes`, in a fixed order; a file enters under
    "package/relative/path", so the hash does not depend on where the folders are."""
    digest = hashlib.sha256()
    for package, folder in sorted(folders.items()):
        # in a wheel the sub-packages sit inside swerve/: each file is hashed once, under its own package
        nested = [other for other in folders.values() if other != folder and other.is_relative_to(folder)]
        files = sorted(
            p
            for p in folder.rglob("*")
            if p.suffix in suffixes and "__pycache__" not in p.parts and not any(p.is_relative_to(n) for n in nested)
        )
        for path in files:
            digest.update(f"{package}/{path.relative_to(folder).as_posix()}".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def source_digest(packages=KERNEL_PACKAGES, suffixes=(".py",)) -> str:
    """`folder_digest` of the installed `packages` (import names), wherever they are installed, over the files
    whose names end in one of `suffixes`."""
    return folder_digest({package: package_folder(package) for package in packages}, suffixes)


@lru_cache(maxsize=1)
def kernel_digest() -> str:
    """`source_digest` of the kernel packages: the version of the code behind compiled kernels and cached designs."""
    return source_digest(KERNEL_PACKAGES)
