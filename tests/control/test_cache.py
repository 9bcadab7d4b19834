"""The disk cache: entries are checked on load (a bad one is named, deleted, recomputed); orphans are swept."""

import os
import shutil
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from swerve.control import cache
from swerve.control.design import NOMINAL_DESIGN, design_controller
from swerve.control.reference import ManeuverSpec

LOGGER = "swerve.control.cache"


def _design(params):
    """The design whose entry the tests below damage and have recomputed: the paper's case on the nominal car
    alone (the cache treats every design alike; a fresh one verifies one car, the robust design nine)."""
    return design_controller(params=params, options=NOMINAL_DESIGN, check_paper_case=False)


@pytest.fixture(scope="module")
def pristine_entries(params, tmp_path_factory):
    """Copies of the cache files of the design and of its reference (from the session's cache)."""
    design = _design(params)
    reference = cache.cache_key("reference", spec=ManeuverSpec(), params=params)
    copies = tmp_path_factory.mktemp("pristine")
    for name in (design.report["cache_key"], reference):
        shutil.copy(cache.cache_dir() / f"{name}.npz", copies)
    return [copies / f"{design.report['cache_key']}.npz", copies / f"{reference}.npz"]


def _tampered(arrays, change):
    """`arrays` changed; the entry's hash made anew for them (so that the other checks are what is tested),
    except where the change is the hash's own business."""
    arrays = dict(arrays)
    if change == "K zeroed, its hash left":
        arrays["K"] = np.zeros_like(arrays["K"])
        return arrays
    if change == "no hash":
        del arrays[cache.CONTENT_KEY]
        return arrays
    if change == "no report":
        del arrays["report_json"]
    elif change == "K of the wrong shape":
        arrays["K"] = arrays["K"][:, :7]
    elif change == "K all NaN":
        arrays["K"] = np.full_like(arrays["K"], np.nan)
    elif change == "K zeroed, hashed anew":
        arrays["K"] = np.zeros_like(arrays["K"])
    return _hashed(arrays)


def _hashed(arrays):
    return {**arrays, cache.CONTENT_KEY: np.array(cache.content_digest(arrays))}


@pytest.mark.parametrize(
    "change, problem",
    [
        ("none", None),
        ("K zeroed, its hash left", "its numbers do not match their hash"),
        ("no hash", "has no content_sha256"),
        ("K zeroed, hashed anew", "its verification report is not of its gain"),
        ("no report", "lacks report_json"),
        ("K of the wrong shape", "K has shape (3, 7), expected (3, 8)"),
        ("K all NaN", "K has 24 non-finite values of 24"),
    ],
)
def test_a_tampered_design_entry_is_named_discarded_and_recomputed(
    change, problem, pristine_entries, params, tmp_path, monkeypatch, caplog
):
    monkeypatch.setenv("SWERVE_CACHE_DIR", str(tmp_path))
    for entry in pristine_entries:
        shutil.copy(entry, tmp_path)
    entry = tmp_path / pristine_entries[0].name
    with np.load(entry, allow_pickle=False) as data:
        arrays = _tampered({name: data[name] for name in data.files}, change)
    entry.unlink()
    np.savez(entry, **arrays)

    with caplog.at_level("WARNING", logger=LOGGER):
        design = _design(params)
    named = [record.getMessage() for record in caplog.records if record.name == LOGGER]
    assert design.report["from_cache"] is (problem is None)
    assert np.all(np.isfinite(design.K)) and design.K.shape == (3, 8) and design.verified
    if problem is None:
        assert named == []
        return
    (line,) = named
    assert str(entry) in line and problem in line and "\n" not in line
    # The recomputed design replaced the bad entry: the next run takes it from the cache, silently.
    caplog.clear()
    again = _design(params)
    assert again.report["from_cache"] and not [r for r in caplog.records if r.name == LOGGER]
    np.testing.assert_array_equal(again.K, design.K)
    assert list(tmp_path.glob("*.npz.tmp")) == []


def _npy(array) -> bytes:
    import io

    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _savez(path, **arrays):
    np.savez(path, **_hashed(arrays))


def _change_a_number(path):
    """The good entry's arrays with one number changed, its stored hash left as it was."""
    with np.load(cache.store("good", {"x": np.arange(3.0), "note": np.array("{}")})) as data:
        arrays = {name: data[name] for name in data.files}
    arrays["x"] = np.array([0.0, 1.0, 2.5])
    np.savez(path, **arrays)


def test_unreadable_and_misshapen_entries_are_named_and_deleted(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("SWERVE_CACHE_DIR", str(tmp_path))
    cache.store("good", {"x": np.arange(3.0), "note": np.array('{"a": 1}')})
    schema = {"x": (3,), "note": cache.Field((), kind="json")}
    assert cache.load("good", schema)["x"].tolist() == [0.0, 1.0, 2.0]
    assert cache.load("absent", schema) is None and caplog.records == []
    cases = {
        "garbage": (lambda path: path.write_bytes(b"not a zip file"), "unreadable"),
        "npy": (lambda path: path.write_bytes(_npy(np.zeros(3))), "unreadable"),
        "words": (lambda path: _savez(path, x=np.array(["a", "b", "c"]), note=np.array("t")), "x holds <U1"),
        "inf": (lambda path: _savez(path, x=np.array([0, np.inf, 1]), note=np.array("t")), "x has 1 non-finite"),
        "number": (lambda path: _savez(path, x=np.zeros(3), note=np.array(1.0)), "note holds float64"),
        "json": (lambda path: _savez(path, x=np.zeros(3), note=np.array('{"a": ')), "note is not JSON"),
        "unhashed": (lambda path: np.savez(path, x=np.zeros(3), note=np.array("{}")), "has no content_sha256"),
        "changed": (lambda path: _change_a_number(path), "its numbers do not match their hash"),
    }
    for key, (write, problem) in cases.items():
        path = tmp_path / f"{key}.npz"
        write(path)
        caplog.clear()
        with caplog.at_level("WARNING", logger=LOGGER):
            assert cache.load(key, schema) is None
        (record,) = caplog.records
        assert str(path) in record.getMessage() and problem in record.getMessage(), key
        assert not path.exists()
    # What the schema does not constrain is not checked; an axis given as None takes any length.
    cache.store("free", {"x": np.full((2, 5), np.nan)})
    assert cache.load("free", {"x": cache.Field((2, None), finite=False)}) is not None
    with pytest.raises(ValueError, match="kind must be one of"):
        cache.Field(kind="pickle")


def _age(path, seconds):
    then = time.time() - seconds
    os.utime(path, (then, then))


def test_orphan_temporaries_are_removed_but_not_a_live_writers(tmp_path, monkeypatch):
    """Two processes write one entry; one is killed mid-write and leaves its temporary behind."""
    monkeypatch.setenv("SWERVE_CACHE_DIR", str(tmp_path))
    writer = textwrap.dedent(
        """
        import time
        import numpy as np
        from swerve.control import cache

        savez = np.savez

        def savez_then_hang(stream, **arrays):
            savez(stream, **arrays)
            print("writing", flush=True)
            time.sleep(600)

        np.savez = savez_then_hang
        cache.store("design-shared", {"K": np.ones((3, 8))})
        """
    )
    process = subprocess.Popen([sys.executable, "-c", writer], stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == "writing"
        (live,) = tmp_path.glob("*.npz.tmp")
        # Paused far longer than an orphan's age, but alive: it holds its temporary's lock.
        _age(live, 2 * cache.ORPHAN_AGE_S)
        # A writer that has just created its temporary (not yet locked) is told by its age.
        young = tmp_path / "design-other-just-created.npz.tmp"
        young.write_bytes(b"")
        cache.store("design-shared", {"K": np.zeros((3, 8))})  # the second writer of the same entry
        assert live.exists() and young.exists()
        np.testing.assert_array_equal(cache.load("design-shared", {"K": (3, 8)})["K"], 0.0)
        assert process.poll() is None
    finally:
        process.kill()
        process.wait()
    # Killed mid-write: its temporary is now an orphan, removed by the next store.
    cache.store("design-next", {"K": np.zeros((3, 8))})
    assert not live.exists() and young.exists()
    _age(young, 2 * cache.ORPHAN_AGE_S)
    assert cache.remove_orphans() == [young]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design-next.npz", "design-shared.npz"]
