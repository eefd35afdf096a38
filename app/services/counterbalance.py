"""Counterbalanced orders of a study's conditions (appendix 4.1).

With three conditions listed as (EF-50%, EF-25%, DREF) the appendix gives six orders for
six trainers; participant i (0-based) gets order ``i mod 6``. They are written here by
condition index so that any three-condition study (e.g. DRPL, random_fragment, DRPL-SS)
uses the same pattern. Other condition counts use a balanced Latin square (Williams
design: n rows for even n, 2n for odd n, each condition in each position and each
ordered pair of neighbours equally often).
"""

from __future__ import annotations

#: Appendix 4.1's orders, as indexes into (EF-50%, EF-25%, DREF):
#: DREF,EF-50,EF-25 / DREF,EF-25,EF-50 / EF-50,DREF,EF-25 / EF-50,EF-25,DREF /
#: EF-25,DREF,EF-50 / EF-25,EF-50,DREF.
APPENDIX_ORDERS: tuple[tuple[int, int, int], ...] = (
    (2, 0, 1),
    (2, 1, 0),
    (0, 2, 1),
    (0, 1, 2),
    (1, 2, 0),
    (1, 0, 2),
)


def balanced_latin_square(n: int) -> list[list[int]]:
    """The rows of a Williams balanced Latin square for ``n`` conditions."""
    if n < 1:
        raise ValueError("a study needs at least one condition")
    first, low, high = [], 0, n - 1
    for j in range(n):
        if j % 2 == 0:
            first.append(low)
            low += 1
        else:
            first.append(high)
            high -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2 == 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def order_for(participant_number: int, n_conditions: int) -> list[int]:
    """The condition order of participant ``participant_number`` (0-based)."""
    if n_conditions == 3:
        return list(APPENDIX_ORDERS[participant_number % len(APPENDIX_ORDERS)])
    rows = balanced_latin_square(n_conditions)
    return rows[participant_number % len(rows)]
