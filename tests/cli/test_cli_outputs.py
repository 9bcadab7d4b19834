"""Outputs never touch swerve's own package nor the kernel's file systems, and never replace a file without --force:
each refused in one line, exit 2, before anything is computed or created."""

from __future__ import annotations

from pathlib import Path

import pytest

from swerve.cli import main
from swerve.cli.common import place_problem, swerve_folders

PACKAGE = {folder.name: folder for folder in swerve_folders()}
CONTROL = next(folder for folder in swerve_folders() if (folder / "controllers").is_dir())
SCENARIOS = next(folder for folder in swerve_folders() if (folder / "library").is_dir())


def _refused(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err, err


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--out", str(SCENARIOS / "library" / "evil.toml")],
        ["synth", "--json", str(CONTROL / "controllers" / "__init__.py")],
        ["roa", "--json", str(CONTROL / "roa.json")],
        ["precompute", "--out", str(CONTROL / "data" / "maneuver-library.npz"), "--force"],
        ["sweep", "smoke", "--out", str(SCENARIOS / "campaigns" / "out")],
        ["test", "--junit", str(SCENARIOS / "junit.xml")],
    ],
    ids=["run --out", "synth --json", "roa --json", "precompute --out", "sweep --out", "test --junit"],
)
def test_no_output_goes_into_swerve_package(argv, capsys):
    before = {folder: sorted(folder.rglob("*")) for folder in (CONTROL, SCENARIOS)}
    _refused(argv, "inside swerve's own package", capsys)
    assert {folder: sorted(folder.rglob("*")) for folder in (CONTROL, SCENARIOS)} == before


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["roa", "--json", "/proc/roa.json"], "below /proc"),
        (["compare", "--json", "/dev/compare.json"], "below /dev"),
        (["run", "--out", "/dev/shm/swerve-run"], "below /dev"),
        (["sweep", "smoke", "--out", "/sys/sweep"], "below /sys"),
        (["test", "--junit", "/proc/self/junit.xml"], "below /proc"),
    ],
)
def test_special_file_systems_are_refused(argv, fragment, capsys):
    _refused(argv, fragment, capsys)
    assert not Path("/dev/shm/swerve-run").exists()


MOUNTS = """\
/dev/root / ext4 rw,relatime 0 0
tmpfs /tmp tmpfs rw,nosuid 0 0
/dev/sdb1 /mnt/results ext4 ro,relatime 0 0
proc /srv/kernel proc rw 0 0
"""


def test_read_only_and_special_mounts_are_named_from_the_mounts_table():
    assert "/mnt/results, a read-only file system" in place_problem(Path("/mnt/results/sweep"), MOUNTS)
    assert "a proc file system" in place_problem(Path("/srv/kernel/x.json"), MOUNTS)
    assert place_problem(Path("/tmp/swerve-out"), MOUNTS) is None


@pytest.mark.parametrize(
    "option, argv",
    [
        ("--json", ["synth", "--json", "{file}"]),
        ("--export", ["synth", "--export", "{file}"]),
        ("--json", ["roa", "--json", "{file}"]),
        ("--json", ["compare", "--json", "{file}"]),
        ("--csv", ["sweep", "smoke", "--out", "{tmp}/sweep", "--csv", "{file}"]),
        ("--junit", ["test", "--junit", "{file}"]),
        ("--out", ["precompute", "--out", "{file}"]),
    ],
)
def test_an_existing_file_is_replaced_only_with_force(option, argv, tmp_path, capsys):
    existing = tmp_path / "existing"
    existing.write_text("kept")
    argv = [word.format(file=existing, tmp=tmp_path) for word in argv]
    fragment = f"{existing} exists" if option != "--out" else f"{existing} exists (--force replaces it)"
    _refused(argv, fragment, capsys)
    assert existing.read_text() == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing"]  # nothing created, nothing computed


def test_force_replaces_an_existing_output_file(tmp_path, capsys):
    existing = tmp_path / "report.json"
    existing.write_text("old")
    assert main(["synth", "--json", str(existing), "--force"]) == 0
    capsys.readouterr()
    assert existing.read_text().lstrip().startswith("{")


def test_only_the_junit_file_of_the_results_folder_being_resumed_is_rewritten_without_force(tmp_path):
    import argparse

    from swerve.cli.test_commands import junit_of_this_store
    from swerve.scenarios.suite import results

    out = tmp_path / "out"
    args = argparse.Namespace(out=out)
    own = tmp_path / "own.xml"
    record = f'<testsuites><testsuite name="s" tests="0" failures="0" errors="0"><properties><property name="results" value="{results.db_path(out.resolve())}"/></properties></testsuite></testsuites>'  # noqa: E501
    own.write_text(record)
    assert junit_of_this_store(args, "--junit", own)
    assert not junit_of_this_store(argparse.Namespace(out=tmp_path / "elsewhere"), "--junit", own)
    assert not junit_of_this_store(argparse.Namespace(out=None), "--junit", own)
    declared = tmp_path / "declared.xml"
    declared.write_text('<!DOCTYPE x [<!ENTITY e "e">]>' + record)  # a document that declares entities is not read
    assert not junit_of_this_store(args, "--junit", declared)
    garbage = tmp_path / "garbage.xml"
    garbage.write_text("not xml")
    assert not junit_of_this_store(args, "--junit", garbage)
