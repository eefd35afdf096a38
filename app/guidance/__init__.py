"""The guidance types the study server offers, one module each (see :mod:`app.guidance.base`).

``get(name)`` is the type of a stored study (``study.guidance``); ``TYPES`` lists them in
the order the study form offers them. Adding a type is adding a module here, a learner
package and a template partial; nothing else in the server names a type.
"""

from __future__ import annotations

from app.core.errors import Invalid
from app.guidance import evaluative, preference
from app.guidance.base import ConditionPreset, GuidanceType, Key

TYPES: dict[str, GuidanceType] = {g.name: g for g in (evaluative.GUIDANCE, preference.GUIDANCE)}


def get(name: str) -> GuidanceType:
    """The guidance type called ``name`` (Invalid, a 422, for an unknown one)."""
    try:
        return TYPES[name]
    except KeyError:
        raise Invalid(f"unknown guidance type {name!r}; choose one of {', '.join(TYPES)}") from None


__all__ = ["TYPES", "ConditionPreset", "GuidanceType", "Key", "get"]
