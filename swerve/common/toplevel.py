"""A root folder found as a top-level package steps aside for the package of that name that is installed.

The folders vehicle/, control/ and scenarios/ are the packages swerve.vehicle,
swerve.control and swerve.scenarios. When the repository root itself is on
sys.path (`python -c` or `python -m` run from it), `import control` would find
the folder control/ before python-control, whose import name it is, and mix
the two. Each folder's __init__ therefore hands a top-level import over to the
installed package of that name, or fails as if the folder were not there.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from pathlib import Path


def yield_to_installed(name: str, init_file: str) -> None:
    """Replace `sys.modules[name]` (this folder, imported as `name`) by the installed package `name`.

    Raises ImportError, as for a missing module, when no other package of that name is installed.
    """
    root = Path(init_file).resolve().parents[1]
    elsewhere = [entry for entry in sys.path if Path(entry or ".").resolve() != root]
    spec = importlib.machinery.PathFinder.find_spec(name, elsewhere)
    if spec is None:
        raise ImportError(
            f"No module named {name!r} (the folder {name}/ of swerve's repository is imported as swerve.{name})",
            name=name,
        )
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # the import statement returns what sys.modules holds once this file has run
    spec.loader.exec_module(module)
