"""The server's own log lines (``dualguide.*`` loggers) on standard error, from INFO up.

However the server is started (``dualguide serve``, ``uvicorn --factory
app.main:create_app``), uvicorn configures only its own loggers; without a handler of
their own the server's INFO lines (who STOPped the robot arm, a trial paused or
restored) would be dropped by Python's last-resort handler, which passes warnings only.
"""

from __future__ import annotations

import logging

#: the parent of every logger of the server (``dualguide.supervisor``, ``dualguide.robot``)
LOGGER = "dualguide"
FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def log_to_stderr() -> None:
    """Send the server's log lines from INFO up to standard error (once per process)."""
    logger = logging.getLogger(LOGGER)
    if logger.handlers:
        return
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter(FORMAT))
    logger.addHandler(handler)
    if logger.level == logging.NOTSET or logger.level > logging.INFO:
        logger.setLevel(logging.INFO)
