"""One software identity however swerve is installed: a checkout's editable install and a wheel of it agree.

The wheel is built from this checkout (setuptools, without build isolation: no download) and unpacked; a
child Python with no site-packages (`-S`) imports swerve from the unpacked wheel alone and prints its
identity. A namesake package on the child's path (python-control is imported as `control`) must not enter
the hash; one changed byte of a packaged file must (the negative control: the comparison can fail).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from swerve.common import digest, provenance

REPOSITORY = Path(__file__).resolve().parents[2]
#: what pyproject.toml packages: the package folders (its [tool.setuptools.package-dir]) and the project files
PACKAGED = ("pyproject.toml", "README.md", "swerve", "vehicle", "control", "scenarios")
IGNORE = {"ignore": shutil.ignore_patterns("__pycache__")}
IDENTITY_OF_THE_PATH = (
    "import json; from swerve.common import digest, provenance; "
    "print(json.dumps({'software': provenance.software_identity(), 'kernels': digest.kernel_digest(), "
    "'vehicle': digest.package_folder('swerve.vehicle').as_posix()}))"
)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """This checkout built as a wheel, from a copy of what it packages (a build in the checkout would leave a
    build/ folder there, whose stale files a later wheel would take)."""
    source = tmp_path_factory.mktemp("source")
    for name in PACKAGED:
        copy = shutil.copytree if (REPOSITORY / name).is_dir() else shutil.copy2
        copy(REPOSITORY / name, source / name, **IGNORE if (REPOSITORY / name).is_dir() else {})
    built = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(built), "."],
        cwd=source,
        check=True,
        capture_output=True,
        env={**os.environ, "PIP_NO_INDEX": "1"},
    )
    (wheel,) = built.glob("swerve-*.whl")
    return wheel


def unpack(wheel: Path, folder: Path) -> Path:
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(folder)
    return folder


@pytest.fixture(scope="module")
def unpacked_wheel(wheel, tmp_path_factory) -> Path:
    """The wheel unpacked into a folder of its own."""
    return unpack(wheel, tmp_path_factory.mktemp("unpacked"))


def identity_from(*path: Path, cwd: Path) -> dict:
    """The identity a Python without site-packages computes with only `path` to import from."""
    result = subprocess.run(
        [sys.executable, "-S", "-c", IDENTITY_OF_THE_PATH],
        cwd=cwd,
        env={"PATH": os.environ.get("PATH", ""), "PYTHONPATH": os.pathsep.join(map(str, path))},
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(result.stdout)


def test_a_wheel_and_the_editable_install_share_the_source_identity(unpacked_wheel, tmp_path):
    from_wheel = identity_from(unpacked_wheel, cwd=tmp_path)
    assert Path(from_wheel["vehicle"]).is_relative_to(unpacked_wheel.resolve())  # the wheel's files were hashed
    assert from_wheel["software"] == provenance.software_identity()
    assert from_wheel["kernels"] == digest.kernel_digest()


def test_a_namesake_package_on_the_path_leaves_the_identity_alone(unpacked_wheel, tmp_path):
    namesake = tmp_path / "elsewhere" / "control"
    namesake.mkdir(parents=True)
    (namesake / "__init__.py").write_text("'''a package that is not swerve's control'''\n")
    (namesake / "statesp.py").write_text("x = 1\n")
    assert identity_from(tmp_path / "elsewhere", unpacked_wheel, cwd=tmp_path) == identity_from(
        unpacked_wheel, cwd=tmp_path
    )


def test_one_changed_byte_of_a_packaged_file_changes_the_identity(wheel, tmp_path):
    scenario = unpack(wheel, tmp_path / "scenario")
    library = next((scenario / "swerve" / "scenarios" / "library").glob("*.toml"))
    library.write_bytes(library.read_bytes() + b"\n")
    assert identity_from(scenario, cwd=tmp_path)["software"] != provenance.software_identity()
    kernel = unpack(wheel, tmp_path / "kernel")
    dynamics = kernel / "swerve" / "vehicle" / "dynamics.py"
    dynamics.write_bytes(dynamics.read_bytes() + b"\n")
    changed = identity_from(kernel, cwd=tmp_path)
    assert changed["kernels"] != digest.kernel_digest() and changed["software"] != provenance.software_identity()
