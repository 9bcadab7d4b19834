"""The docs site's generated reference and the README's links, checked without mkdocs (the test extras lack it).

The hook `docs/hooks/reference_pages.py` imports nothing from mkdocs, so its
generators run here on the installed swerve: every key of every scenario
section and every summary field must reach the pages. `mkdocs build --strict`
(in .ci/run) checks the links between the site's pages; the README is not a
page of the site, so its links are checked here.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())
HOOK = ROOT / "docs" / "hooks" / "reference_pages.py"


@pytest.fixture(scope="module")
def hook():
    spec = importlib.util.spec_from_file_location("swerve_docs_reference_pages", HOOK)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def test_every_scenario_key_is_on_the_reference_page(hook):
    from swerve.scenarios import ScenarioSpec
    from swerve.scenarios.world.actors import ACTORS

    page = hook.scenario_keys_markdown()
    expected = []
    for field in dataclasses.fields(ScenarioSpec):
        default = field.default
        if isinstance(default, tuple):  # [[actors]]: an array of tables, the common keys then each kind's own
            expected += [f"`{field.name}.N.{f.name}`" for f in dataclasses.fields(type(default[0])) if f.name != "own"]
            expected += [
                f"`{field.name}.N.{f.name}`"
                for kind in ACTORS.names()
                for f in dataclasses.fields(ACTORS.get(kind).Keys)
            ]
        elif dataclasses.is_dataclass(default):
            expected += [f"`{field.name}.{f.name}`" for f in dataclasses.fields(type(default))]
        else:
            expected.append(f"`{field.name}`")
    missing = [key for key in expected if f"| {key} |" not in page]
    assert not missing and len(expected) > 60, missing
    assert "| `road.lanes` | integer in [2, 6] | `3` |" in page  # rule and default in words, from the metadata
    assert '"ego" or a lane number 0-5' in page and "## `[[actors]]`" in page


def test_a_field_without_its_metadata_fails_the_build(hook):
    # Negative control: a section field with no "doc" must not slip through as an empty row.
    @dataclasses.dataclass(frozen=True)
    class Section:
        speed_kmh: float = dataclasses.field(default=1.0, metadata={"rule": {"kind": float, "low": 0, "high": 2}})

    with pytest.raises(ValueError, match="Section.speed_kmh has no 'rule' and 'doc' metadata"):
        hook.section_keys(Section)


def test_every_summary_field_is_on_the_reference_page(hook):
    fields = hook.summary_fields()
    page = hook.summary_fields_markdown()
    names = [field.name for field in fields]
    assert len(names) == len(set(names)) and len(names) >= 20
    for field in fields:
        assert f"| `{field.name}` |" in page and isinstance(field.unit, str) and field.doc


def test_readme_is_short_and_its_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    assert any(t.startswith("docs/") for t in targets)
    missing = [t for t in targets if not t.startswith(("http://", "https://")) and not (ROOT / t).exists()]
    assert not missing, missing


def test_readme_keeps_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert "python3 -m venv .venv && .venv/bin/pip install -q -e . && .venv/bin/swerve run\n" in text
    assert "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/python -m pytest -q\n" in text
