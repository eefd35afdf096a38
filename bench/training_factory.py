"""The real trial learners, training from step ``N``: ``bench.browser_wait --learning-starts N``.

A human-study trial of Reaching-Sim acts at random for its preset's ``learning_starts``
(500) steps and then makes 8 gradient steps (batch 512) after every step, so from then
on every answer waits for them too. The browser bench's 30-step trials never get there;
this factory (``DUALGUIDE_LEARNER_FACTORY=bench/training_factory.py``) is the real one with
``learning_starts`` set to ``DUALGUIDE_BENCH_LEARNING_STARTS``, so the same short trials
measure that part of a trial. Everything else is the real factory's.
"""

from __future__ import annotations

import os
from typing import Any

from app.workers import learners as _real


def build(spec: Any, teacher: Any) -> Any:
    """The real learner of ``spec``, with its task's ``learning_starts`` set from the env."""
    from learners.evaluative.config import PRESETS

    starts = int(os.environ.get("DUALGUIDE_BENCH_LEARNING_STARTS", "0"))
    if spec.task in PRESETS:
        PRESETS[spec.task] = PRESETS[spec.task].replace(learning_starts=starts)
    return _real.build(spec, teacher)


def __getattr__(name: str) -> Any:  # renderer, clip_cache_salt, catch_source: the real ones
    return getattr(_real, name)
