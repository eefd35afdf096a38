"""Text that people type: no control characters, no bidirectional overrides (``Text``).

Every text field of the API's schemas (study names, condition labels, instructions, survey
comments, usernames, ...) is a ``Text``: a value with a control character (C0 but tab and
newline, DEL, C1; a NUL above all, which PostgreSQL cannot store) or a bidirectional
formatting character (U+200E/F, U+202A-202E, U+2066-2069, which can make a name read as
another on a dashboard or in an export) is refused with a message naming the character and
its position (a 422 from the API). A CR-LF line end, as browsers send a textarea's lines,
is kept as LF; a lone CR is refused.

``check_text(value)`` is the same check for code that takes text outside a schema.
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import BeforeValidator

_REFUSED = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def check_text(value: str) -> str:
    """``value`` with CR-LF as LF; ValueError if it holds a refused character."""
    value = value.replace("\r\n", "\n")
    found = _REFUSED.search(value)
    if found is not None:
        char = found.group()
        kind = "a bidirectional formatting" if ord(char) >= 0x200E else "a control"
        raise ValueError(
            f"contains {kind} character (U+{ord(char):04X}) at position {found.start() + 1}; "
            "text may hold no control characters but tab and newline, and no "
            "bidirectional overrides"
        )
    return value


def _checked(value: object) -> object:
    return check_text(value) if isinstance(value, str) else value


#: A ``str`` field that refuses control and bidirectional formatting characters.
Text = Annotated[str, BeforeValidator(_checked)]
