"""What a worker needs to build a trial's learner, and what it reports back."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from learners.teacher import Teacher


@dataclass(frozen=True)
class TrialSpec:
    """One trial to train: task, guidance type, algorithm, budget and seed.

    budget: environment steps (evaluative) or queries (preference).
    checkpoint_dir: a folder the learner may write checkpoints into.
    eval_episodes: episodes of the final policy evaluation (evaluative trials).
    pool_size: trajectories in a preference trial's pool (0: the Table 5 preset, 120).
    """

    task: str
    guidance: str
    algo: str
    budget: int
    seed: int
    checkpoint_dir: Path
    eval_episodes: int = 2
    pool_size: int = 0


@dataclass
class TrialResult:
    """Metrics of a finished trial (None where the guidance type has no such metric)."""

    final_return: float | None = None
    final_success: float | None = None
    theta: list[float] | None = None
    feature_names: list[str] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


Progress = Callable[[dict[str, Any]], None]


class TrialLearner(Protocol):
    """A learner as a worker runs it: train within the budget, asking ``teacher``."""

    def run(self, progress: Progress) -> TrialResult:
        """Train to the end of the budget and report the trial's metrics."""
        ...


class ClipRenderer(Protocol):
    """Turns what a learner sends (environment snapshots) into video frames."""

    fps: float

    def frames(self, snapshots: list[Any]) -> list[np.ndarray]:
        """RGB frames (H x W x 3, uint8), one per snapshot."""
        ...


class LearnerFactory(Protocol):
    """A module that builds trial learners and clip renderers (the real one or a test's)."""

    def build(self, spec: TrialSpec, teacher: Teacher) -> TrialLearner: ...

    def renderer(self, spec: TrialSpec) -> ClipRenderer: ...


def load_factory(name: str) -> ModuleType:
    """The factory module ``name``: a module path or a ``.py`` file path ('' = the real one)."""
    if not name:
        return importlib.import_module("app.workers.learners")
    if name.endswith(".py"):
        path = Path(name).resolve()
        module_spec = importlib.util.spec_from_file_location(f"_factory_{path.stem}", path)
        if module_spec is None or module_spec.loader is None:
            raise ImportError(f"cannot load learner factory {name}")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[module_spec.name] = module
        module_spec.loader.exec_module(module)
        return module
    return importlib.import_module(name)
