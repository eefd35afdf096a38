"""Experiments with the learners: sweeps, oracle training, reports and plots (not the library).

A user of :mod:`sim` and :mod:`learners`, as rl-baselines3-zoo is of stable-baselines3: it
imports them and never :mod:`app`. The study server does not need it; the ``dualguide``
command line adds its commands (:data:`experiments.cli.cli`).

- :mod:`experiments.evaluative`: EF/DREF/SAC sweeps against the synthetic humans
  (``simulate``), RESULTS.md's tables and the fidelity comparison with the authors' runs
  (``report``, ``fidelity``), plots, and training the SAC oracles that play the synthetic
  human (``oracle_training``; Placing-Sim's with SAC from demonstrations: ``sacfd``,
  ``placing_oracle``, ``placing_curriculum``);
- :mod:`experiments.preference`: alignment sweeps (``sweep``) and the downstream check,
  SAC on the learned reward (``downstream``).
"""
