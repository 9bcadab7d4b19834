"""TOML documents are read as bounded data: a one-line error for what is too long, too deep or not TOML."""

import pytest

from swerve.cli import main
from swerve.common.toml_data import MAX_CHARACTERS, MAX_NESTING, TomlDataError, nesting_depth, parse_toml


def nested(levels: int) -> str:
    return "a = " + "[" * levels + "]" * levels


def test_nesting_depth_counts_tables_and_arrays():
    assert nesting_depth(1) == 0 and nesting_depth({}) == 1 and nesting_depth([]) == 1
    assert nesting_depth({"a": [{"b": [1, 2]}]}) == 4
    assert nesting_depth(parse_toml(nested(MAX_NESTING - 1))) == MAX_NESTING  # the document's table is a level


@pytest.mark.parametrize(
    "text, problem",
    [
        (nested(MAX_NESTING), f"at most {MAX_NESTING}"),
        (nested(5000), "nested deeper than the TOML reader can follow"),  # tomllib's RecursionError
        ("a = 1\n" + "#" * MAX_CHARACTERS, "more than the"),
        ("a = [1,", "not valid TOML"),
    ],
    ids=["one level too deep", "5000 deep", "too long", "not TOML"],
)
def test_what_is_not_taken_is_named_in_one_line(text, problem):
    with pytest.raises(TomlDataError) as refusal:
        parse_toml(text)
    assert problem in str(refusal.value) and len(str(refusal.value).splitlines()) == 1


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_deep_document_is_bad_input_not_a_numerical_failure(command, tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text(nested(5000) + "\n")
    assert main([command, str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nested deeper" in err
    assert not (tmp_path / "out").exists()
