"""Text from outside swerve (a user's exception message, a path) made safe to print and to write as UTF-8.

A Python string may hold a lone surrogate (U+D800-U+DFFF: from `"\\ud800"` in a user's code, or a file name
that is not UTF-8, decoded with surrogateescape), which no UTF-8 stream or file can take: printing it or
writing it raises, and a run would lose what it had computed. `escaped_surrogates` writes each as its
escape sequence, so the message stays readable and every output can carry it.
"""

from __future__ import annotations

import re

_LONE_SURROGATE = re.compile("[\ud800-\udfff]")


def escaped_surrogates(text: str) -> str:
    """`text` with every lone surrogate written as its escape (the six characters \\udXXX)."""
    return _LONE_SURROGATE.sub(lambda found: f"\\u{ord(found.group()):04x}", text)


def described(error: BaseException) -> str:
    """`str(error)` made safe (`escaped_surrogates`); a placeholder when the user's `__str__` itself fails."""
    try:
        text = str(error)
    except Exception:  # noqa: BLE001 - a user's exception whose __str__ raises still gets a message
        return f"<{type(error).__name__} whose message cannot be shown>"
    return escaped_surrogates(text)


def shortened(text: str, limit: int = 200) -> str:
    """`text` cut to its first `limit` characters, with its length said, when it is longer: a message names a huge
    input (a 100 000-character name) without repeating all of it."""
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text)} characters)"
