"""Preference learning: a linear reward r = theta^T phi(s, a) from "which clip is better?".

Appendix section 3 and Table 5; modules named as in APReL:

- :mod:`features`: phi from the scene graph, Phi (Eq. 2), the true theta per task;
- :mod:`trajectory`, :mod:`pool`: the pool of 120 collected trajectories and its fragments;
- :mod:`shipped`: the presets' pools shipped in ``pools/`` (the same on every machine);
- :mod:`numerics`: dot products and norms that do not depend on the CPU or BLAS;
- :mod:`user_models`, :mod:`belief_models`: the softmax user model and the sampled belief;
- :mod:`acquisition_functions`, :mod:`query_strategies`: random_fragment, full_trajectory,
  drpl, drpl-ss;
- :mod:`teachers`: the synthetic oracle and a B-Pref style scripted teacher;
- :mod:`learner`: :class:`PreferenceLearner`, the one object the study server runs.
"""

from learners.preference.config import METHODS, PRESETS, TASKS, PreferenceConfig, preset
from learners.preference.features import FEATURES, TRUE_THETA, feature_spec
from learners.preference.learner import PreferenceLearner, true_theta
from learners.preference.metrics import alignment
from learners.preference.pool import load_or_collect_pool
from learners.preference.shipped import ShippedPoolError
from learners.preference.teachers import PreferenceOracle, QuerySkipped, ScriptedPreferenceTeacher
from learners.preference.trajectory import Trajectory, TrajectoryPool

__all__ = [
    "FEATURES",
    "METHODS",
    "PRESETS",
    "TASKS",
    "TRUE_THETA",
    "PreferenceConfig",
    "PreferenceLearner",
    "PreferenceOracle",
    "QuerySkipped",
    "ScriptedPreferenceTeacher",
    "ShippedPoolError",
    "Trajectory",
    "TrajectoryPool",
    "alignment",
    "feature_spec",
    "load_or_collect_pool",
    "preset",
    "true_theta",
]
