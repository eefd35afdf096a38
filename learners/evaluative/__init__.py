"""Learning from evaluative feedback (appendix section 2): SAC + human critic, EF-p%, DREF.

Public interface (used by the study server's workers and by ``dualguide simulate``)::

    from learners.evaluative import EvaluativeConfig, PRESETS, build_learner, load_learner
    learner = build_learner(task, algo, teacher, config=None, seed=0)
    learner.learn(total_steps, progress=None)
    learner.save(path); learner = load_learner(path, teacher)
    learner.stats(); learner.evaluate_policy(episodes)
"""

from learners.evaluative.config import (
    ALGOS,
    CPU_PRESETS,
    PRESETS,
    TASKS,
    ConfigError,
    EvaluativeConfig,
)
from learners.evaluative.learner import (
    CheckpointError,
    EvaluativeLearner,
    build_learner,
    load_learner,
)
from learners.evaluative.teachers import EFOracle, NoisyTeacher, alpha_schedule

__all__ = [
    "ALGOS",
    "CPU_PRESETS",
    "PRESETS",
    "TASKS",
    "CheckpointError",
    "ConfigError",
    "EFOracle",
    "EvaluativeConfig",
    "EvaluativeLearner",
    "NoisyTeacher",
    "alpha_schedule",
    "build_learner",
    "load_learner",
]
