"""The contracts of the study server: what the guidance types, services, workers and analysis
share, below all of them (they import nothing of ``app`` but ``app.contracts``).

- ``spec``: a trial's specification, the trial-learner protocol, catch queries, results;
- ``protocol``: the study protocol's texts and survey questions (appendix section 4);
- ``measures``: the trial measures the analysis reports per guidance type;
- ``transitions``: the per-step log a trial writes and the dataset export reads;
- ``trial_files``: a trial folder's files (resuming, JSON, packed archives).

The errors every layer raises are ``app.core.errors``.
"""
