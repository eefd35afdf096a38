"""APA-style numbers for the report sentences: p values, F statistics and degrees of freedom.

p values follow APA 7: three decimals, no leading zero (a p cannot exceed 1), and "< .001"
below .001. The appendix prints "p = .000" for its smallest p (SPSS shows a p below .0005
as .000); a p is never zero, so this module prints "p < .001" there instead, as the
appendix itself does in section 4.4 ("F(2, 10) = 30.45, p < .001"). A p that rounds to 1
prints "p > .999".
"""

from __future__ import annotations

import math


def format_p(p: float, *, prefix: bool = True) -> str:
    """``p`` as APA text: "p = .047", "p < .001", "p > .999"; for tables (prefix=False) ".047", "< .001"."""
    if p is None or not math.isfinite(p) or p < 0 or p > 1:
        raise ValueError(f"a p value must lie in [0, 1], got {p!r}")
    if p < 0.001:
        text = "< .001"
    elif round(p, 3) >= 1.0:
        text = "> .999"
    else:
        value = f"{p:.3f}".lstrip("0")
        return f"p = {value}" if prefix else value
    return f"p {text}" if prefix else text


def format_df(df: float, *, corrected: bool = False) -> str:
    """A degree of freedom: an integer as is, a corrected (or fractional) one with 2 decimals."""
    if float(df).is_integer() and not corrected:
        return str(int(df))
    return f"{df:.2f}"


def format_f(f: float, df1: float, df2: float, *, corrected: bool = False) -> str:
    """An F statistic with its degrees of freedom: "F(2, 10) = 21.62", "F(1.60, 11.19) = 3.79"."""
    return (
        f"F({format_df(df1, corrected=corrected)}, {format_df(df2, corrected=corrected)}) = {f:.2f}"
    )


def format_number(x: float, digits: int = 2) -> str:
    """A plain number for tables; "–" for a missing one."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "\u2013"
    return f"{x:.{digits}f}"


NUMBER_WORDS = (
    "zero",
    "one",
    "two",
    "three",
    "four",
    "five",
    "six",
    "seven",
    "eight",
    "nine",
    "ten",
)


def number_word(n: int) -> str:
    """A count in words up to ten ("three algorithms"), in digits above."""
    return NUMBER_WORDS[n] if 0 <= n < len(NUMBER_WORDS) else str(n)


def ordinal(n: int) -> str:
    """1 -> "1st", 2 -> "2nd", 11 -> "11th": trial positions in the order check."""
    if 10 <= n % 100 <= 20:
        suffix = "th"
    else:
        suffix = {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"
