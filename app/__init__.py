"""The study server: routes, models, learner workers, exports, analysis and command line."""
