"""TOML documents read as data (scenario and campaign files): bounded in size and depth, one-line errors.

The standard library's `tomllib` runs no code and expands nothing, but it recurses once per level of
nesting: a document nested a few thousand levels deep ends in a RecursionError, which is not bad input to
Python and was reported as a numerical failure. No swerve document is nested more than a few levels.
"""

from __future__ import annotations

import tomllib

#: [characters] The largest document read; the scenario library's files are about 1-3 thousand.
MAX_CHARACTERS = 1_000_000
#: The deepest nesting of tables and arrays taken (a scenario's deepest is 3: [[actors]], a table, a list).
MAX_NESTING = 16


class TomlDataError(ValueError):
    """A document that is not TOML, or more of it than swerve takes; the message is one line."""


def parse_toml(text: str) -> dict:
    """The TOML document `text` as a dict; TomlDataError when it is too long, not TOML, or nested too deep."""
    if len(text) > MAX_CHARACTERS:
        raise TomlDataError(f"{len(text)} characters, more than the {MAX_CHARACTERS} a document may have")
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise TomlDataError(f"nested deeper than the TOML reader can follow (at most {MAX_NESTING} levels)") from None
    except tomllib.TOMLDecodeError as error:
        raise TomlDataError(f"not valid TOML: {error}") from None
    depth = nesting_depth(data)
    if depth > MAX_NESTING:
        raise TomlDataError(f"nested {depth} levels deep, at most {MAX_NESTING} are taken")
    return data


def nesting_depth(value) -> int:
    """How many tables and arrays deep `value` goes (a scalar 0, {} or [] 1), without recursion."""
    deepest, pending = 0, [(value, 0)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            item = list(item.values())
        if isinstance(item, list):
            deepest = max(deepest, depth + 1)
            pending.extend((child, depth + 1) for child in item)
    return deepest
