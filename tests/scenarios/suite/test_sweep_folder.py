"""A results folder is matched by what it holds (software identity, campaign content), never by a file's path."""

from __future__ import annotations

import shutil

import pytest

from swerve.common import provenance
from swerve.scenarios.suite import results
from swerve.scenarios.suite import sweep as sweep_module
from swerve.scenarios.suite.campaign import CAMPAIGNS, load_campaign


@pytest.fixture
def store(tmp_path):
    db = results.open_db(results.db_path(tmp_path / "out"))
    yield db
    db.close()


def _checked(db, path):
    campaign = load_campaign(path)
    sweep_module.check_folder(db, campaign, campaign.episodes())


def test_the_same_campaign_from_another_place_or_name_resumes_the_folder(store, tmp_path):
    _checked(store, "smoke")
    for place in ("copy/smoke.toml", "elsewhere/renamed.toml"):
        copy = tmp_path / place
        copy.parent.mkdir()
        shutil.copy(CAMPAIGNS / "smoke.toml", copy)
        _checked(store, copy)  # no refusal: the same episodes
    assert results.campaign_info(store)["file"].endswith("renamed.toml")  # the folder says where it was last run from


def test_another_campaign_is_refused_naming_both_sides(store, tmp_path):
    _checked(store, "smoke")
    other = tmp_path / "smoke.toml"  # the same name, one seed more: other episodes
    other.write_text((CAMPAIGNS / "smoke.toml").read_text().replace("seeds = [0]", "seeds = [0, 1]"))
    with pytest.raises(ValueError) as refusal:
        _checked(store, other)
    words = str(refusal.value)
    assert len(words.splitlines()) == 1
    assert str(CAMPAIGNS / "smoke.toml") in words and str(other) in words  # both files
    assert "4 episodes" in words and "8 episodes" in words


def test_other_software_is_refused_naming_both_identities(store, monkeypatch):
    _checked(store, "smoke")
    real = provenance.software_identity()
    other = {**real, "source_sha256": "f" * 16}
    monkeypatch.setattr(provenance, "software_identity", lambda: other)
    with pytest.raises(ValueError) as refusal:
        _checked(store, "smoke")
    words = str(refusal.value)
    assert len(words.splitlines()) == 1 and real["source_sha256"] in words and "f" * 16 in words


HOLDER = """
import sys, time
from swerve.scenarios.suite import results
with results.writer_lock(sys.argv[1], "swerve sweep elsewhere"):
    print("held", flush=True)
    time.sleep(600)
"""


@pytest.fixture
def held_elsewhere(tmp_path):
    """The results folder tmp_path/out, held by another process; yields (folder, that process)."""
    import subprocess
    import sys

    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield out, holder
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("argv", [["sweep", "smoke", "--out", "{out}"], ["test", "--out", "{out}"]])
def test_a_second_writer_of_a_results_folder_is_refused_naming_the_first(argv, held_elsewhere, capsys):
    from swerve.cli import main

    out, holder = held_elsewhere
    assert main([word.format(out=out) for word in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"pid {holder.pid}" in err and "swerve sweep elsewhere" in err, err
    assert not (out / results.DB_NAME).exists()


def test_the_lock_of_a_writer_that_died_is_taken_over(held_elsewhere):
    out, holder = held_elsewhere
    holder.kill()
    holder.wait()
    with results.writer_lock(out, "swerve test"):  # the kernel released the dead writer's lock
        assert "swerve test" in (out / results.LOCK_NAME).read_text()
        with results.writer_lock(out, "swerve sweep"):  # the same process again: reentrant
            pass
