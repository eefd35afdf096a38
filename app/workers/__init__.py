"""Trial learners in background processes: the supervisor, the worker and the web teacher."""
