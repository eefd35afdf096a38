"""STOP while a real-task query waits: the trial pauses then, not after the answer.

The watcher thread (``watch_robot_stop``) is the worker's own, on a real latch file; the
web teacher is the worker's. Its database is not reached: the STOP is seen first.
"""

from __future__ import annotations

import threading
import time

from app.workers.run_trial import watch_robot_stop
from app.workers.web_teacher import RobotStopped, WebTeacher


def test_a_waiting_query_ends_when_the_latch_appears(tmp_path):
    latch = tmp_path / "robot-stop"
    seen = watch_robot_stop(latch, period=0.01)
    teacher = WebTeacher(None, 1, "token", tmp_path, renderer=lambda: None, poll_s=0.01)
    teacher.robot_stopped = seen
    errors: list[BaseException] = []

    def wait() -> None:
        try:
            teacher._wait(query_id=1, look_ahead=False)
        except BaseException as exc:  # noqa: BLE001 (what the test checks)
            errors.append(exc)

    # nothing pending in the database is read once the latch is seen: set it first
    latch.write_text("1\n")
    try:
        assert seen.wait(1.0)
        stopped_at = time.monotonic()
        waiter = threading.Thread(target=wait)
        waiter.start()
        waiter.join(2.0)
    finally:
        # the watcher thread lives as long as this process and stops every real-task env
        # of it while the latch exists: the later tests' arms must not see it
        latch.unlink()
    assert not waiter.is_alive()
    assert len(errors) == 1 and isinstance(errors[0], RobotStopped)
    assert time.monotonic() - stopped_at < 0.2  # within one 200 ms step
