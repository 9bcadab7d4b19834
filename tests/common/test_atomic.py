"""Files and folders are written whole or not at all: a failure mid-write leaves the old target and no temporary."""

import os
import stat

import pytest

from swerve.common.atomic import FolderWrittenWhole, open_written_whole, path_written_whole


class Planted(Exception):
    pass


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("lock", [False, True])
def test_a_file_appears_only_when_complete(tmp_path, lock):
    target = tmp_path / "deep" / "result.bin"
    with open_written_whole(target, lock=lock) as stream:
        stream.write(b"half")
        assert not target.exists()  # a reader sees nothing until the block ends
        stream.write(b" and the rest")
    assert target.read_bytes() == b"half and the rest"
    assert leftovers(target.parent) == []


@pytest.mark.parametrize("lock", [False, True])
def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, lock):
    target = tmp_path / "result.txt"
    target.write_text("old")
    with pytest.raises(Planted), open_written_whole(target, "w", lock=lock, fsync=True) as stream:
        stream.write("new, but never finished")
        raise Planted
    assert target.read_text() == "old"
    assert leftovers(tmp_path) == []


def test_an_interrupt_counts_as_a_failure(tmp_path):
    target = tmp_path / "result.txt"
    with pytest.raises(KeyboardInterrupt), open_written_whole(target, "w") as stream:
        stream.write("x")
        raise KeyboardInterrupt
    assert not target.exists() and leftovers(tmp_path) == []


def test_a_path_for_a_tool_is_renamed_into_place_or_removed(tmp_path):
    target = tmp_path / "road.net.xml"
    with path_written_whole(target, suffix=".net.xml") as partial:
        assert partial.parent == tmp_path and partial.name.endswith(".net.xml") and partial.name.startswith(".")
        partial.write_text("<net/>")
    assert target.read_text() == "<net/>"
    with pytest.raises(Planted), path_written_whole(target) as partial:
        partial.write_text("<broken")
        raise Planted
    assert target.read_text() == "<net/>" and leftovers(tmp_path) == []


def test_only_binary_and_text_writes_are_taken(tmp_path):
    with pytest.raises(ValueError, match="mode must be"), open_written_whole(tmp_path / "x", "a"):
        pass


def test_a_folder_replaces_the_old_one_only_when_complete(tmp_path):
    target = tmp_path / "run"
    target.mkdir()
    (target / "summary.json").write_text("old")
    with pytest.raises(Planted), FolderWrittenWhole(target) as work:
        (work / "summary.json").write_text("new")
        assert work.name == f".run.partial-{os.getpid()}"
        raise Planted
    assert (target / "summary.json").read_text() == "old"
    assert leftovers(tmp_path) == []
    folder = FolderWrittenWhole(target)
    with folder as work:
        (work / "summary.json").write_text("new")
        (work / "episode.npz").write_bytes(b"")
    assert (target / "summary.json").read_text() == "new"
    assert [p.name for p in folder.written] == ["episode.npz", "summary.json"]
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_a_file_written_whole_has_the_permissions_a_plain_open_gives(tmp_path, umask):
    before = os.umask(umask)
    try:
        plain = tmp_path / "plain"
        plain.write_bytes(b"x")
        with open_written_whole(tmp_path / "whole") as stream:
            stream.write(b"x")
        with path_written_whole(tmp_path / "by-a-tool") as temporary:
            temporary.write_bytes(b"x")
    finally:
        os.umask(before)
    expected = stat.S_IMODE(plain.stat().st_mode)
    assert expected == 0o666 & ~umask
    for name in ("whole", "by-a-tool"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == expected, name
