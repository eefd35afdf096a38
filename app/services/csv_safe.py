"""Spreadsheet-formula neutralisation of CSV cells (OWASP "CSV injection").

A spreadsheet runs a cell that starts with ``=``, ``+``, ``-``, ``@``, a tab or a carriage
return as a formula (``=HYPERLINK(...)`` in a participant's comment would be a live link in
the experimenter's sheet), and so does one whose first characters after leading whitespace
are ``=``, ``+``, ``-`` or ``@`` (``"  =1+1"``: spreadsheets skip the spaces). Such a text
cell gets a leading apostrophe, which spreadsheets
show as text and hide. Numbers are left alone (a -1 answer stays a number); only text
values are changed, so a text that merely looks like a number ("-1" typed in a comment)
is neutralised as well. Every CSV the server or the command line writes goes through here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

#: The first characters that make a spreadsheet read a cell as a formula.
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
#: Those that still do after leading whitespace.
FORMULA_SIGNS = ("=", "+", "-", "@")


def neutralise(value: Any) -> Any:
    """``value`` with a leading ``'`` if it is text a spreadsheet would run as a formula."""
    if isinstance(value, str) and (
        value.startswith(FORMULA_STARTS) or value.lstrip().startswith(FORMULA_SIGNS)
    ):
        return "'" + value
    return value


def safe_row(row: dict[str, Any]) -> dict[str, Any]:
    """A CSV row (column -> value) with every text cell neutralised."""
    return {k: neutralise(v) for k, v in row.items()}


def safe_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``frame`` with every text cell neutralised (numeric columns untouched)."""
    out = frame.copy()
    for column in out.columns:
        if out[column].dtype == object or str(out[column].dtype) in ("string", "str"):
            out[column] = out[column].map(neutralise)
    out.columns = [neutralise(c) for c in out.columns]
    return out
