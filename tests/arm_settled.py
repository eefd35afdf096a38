"""Wait for the simulated arm to come to rest (tests of the real tasks on ``SimulatedArm``).

from tests.arm_settled import settled
position = settled(env)   # env.test_arm is the SimulatedArm behind env
"""

from __future__ import annotations

import time

import numpy as np


def settled(env, timeout=20.0):
    """The arm's position once it has stopped: < 0.3 mm over 0.3 s of simulated time.

    Timed on the simulator's clock (``SimulatedArm.health``): on a loaded machine it runs
    slower than the wall clock, and a motion's slow start must not look like rest.
    """
    arm = env.test_arm
    prev, t_prev = env.backend.read_state().position, arm.health()["time"]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(0.1)
        t = arm.health()["time"]
        if t - t_prev < 0.3:
            continue
        now = env.backend.read_state().position
        if np.linalg.norm(now - prev) < 3e-4:
            return now
        prev, t_prev = now, t
    raise AssertionError(f"the arm did not come to rest in {timeout} s")
