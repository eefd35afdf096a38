"""Placing-Real against the simulated arm (hoop and ball), and a simulator that dies.

One simulator start for the module; the last test kills it.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from sim.placing import PLACING_LAYOUT, placing_scene_graph
from sim.real import RobotConnectionError, make_real_task
from sim.real.armsim import SimulatedArm
from tests.arm_settled import settled

pytestmark = [pytest.mark.armsim, pytest.mark.timeout(240)]
LAY = PLACING_LAYOUT
HX, HY, HZ = LAY.hoop_centre


@pytest.fixture(scope="module")
def arm():
    with SimulatedArm("placing") as a:
        yield a


@pytest.fixture(scope="module")
def asked():
    return []


@pytest.fixture(scope="module")
def env(arm, asked):
    def operator(prompt):
        asked.append(prompt)
        arm.operator(prompt)  # the simulated arm puts the ball between the fingers

    e = make_real_task(
        "placing-real", calibration=arm.calibration, camera=arm.stream_url, operator=operator
    )
    e.test_arm = arm  # the simulator, for its clock (settled)
    yield e
    e.close()


def test_reset_asks_the_operator_for_the_ball_and_grasps_it(env, arm, asked):
    s, info = env.reset(seed=2)
    assert len(asked) == 1 and "ball" in asked[0]
    assert s[3] == 1.0 and env.observation_space.contains(s)
    assert s[0] == pytest.approx(HX + LAY.start_offset_x, abs=0.01)
    assert arm.health()["holding"]
    assert env.scene_graph().tolist() == placing_scene_graph(s).tolist()
    assert env.scene_graph()[5]  # inside(gripper, ball)
    # a second reset while the ball is held does not ask again
    env.reset(seed=4)
    assert len(asked) == 1


def test_a_unit_action_moves_4_4_8_cm(env):
    env.place([-0.15, -0.1, 1.0])
    p0 = settled(env)
    env.step([1.0, 1.0, 1.0, 1.0])
    # no next step comes while we watch: keep the watchdog (its own test) from holding
    # the arm short of its target when the simulator runs slower than the wall clock
    env.watchdog.disarm()
    p1 = settled(env)
    assert p1 - p0 == pytest.approx([0.04, 0.04, 0.08], abs=0.005)


def test_actions_into_the_no_entry_zone_do_not_move_it(env):
    half = LAY.outer_radius + LAY.zone_margin
    beside = [HX - half - 0.02, HY, LAY.hoop_top + 0.03]  # left of the zone, below its top
    env.place(beside)
    p0 = settled(env)
    _, _, _, _, info = env.step([1.0, 0.0, 0.0, 1.0])  # +4 cm: into the zone
    assert info["blocked"]
    _, _, _, _, info = env.step([0.75, 0.0, 0.0, 1.0])  # +3 cm: into the zone too
    assert info["blocked"]
    assert np.linalg.norm(settled(env) - p0) < 0.002
    floor = LAY.workspace_low[2]
    env.place([beside[0], HY, floor + 0.03])
    p0 = settled(env)
    _, _, _, _, info = env.step([0.0, 0.0, -1.0, 1.0])  # -8 cm: under the box's floor
    assert info["blocked"]
    assert np.linalg.norm(settled(env) - p0) < 0.002


def test_release_over_the_hoop_is_rewarded_and_the_ball_goes_through(env, arm):
    env.place([HX - 0.2, HY, LAY.hoop_top + 0.12])
    env.place([HX, HY, LAY.hoop_top + 0.12])  # over the zone, above its top
    s, r, terminated, truncated, info = env.step([0.0, 0.0, 0.0, -1.0])
    assert info["released"] and info["is_success"]
    assert (r, terminated, truncated) == (1.0, True, False)
    assert s[3] == -1.0 and not env.scene_graph()[5]
    # the ball falls: wait on the simulator's clock (on a loaded machine it runs slower
    # than the wall clock), 1.5 s of simulated time at most
    start = arm.health()["time"]
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        h = arm.health()
        ball = arm.calibration.to_task(np.array(h["ball"]))
        if ball[2] < HZ - 0.1 or h["time"] > start + 1.5:
            break
        time.sleep(0.05)
    assert ball[2] < HZ - 0.1, "the ball fell"
    assert np.hypot(ball[0] - HX, ball[1] - HY) < LAY.inner_radius, "through the ring"


def test_release_elsewhere_costs_one(env, asked):
    n = len(asked)
    env.reset(seed=5)  # the ball was dropped: the operator is asked again
    assert len(asked) == n + 1
    env.place([HX - 0.25, HY + 0.1, 1.0])
    s, r, terminated, _, info = env.step([0.0, 0.0, 0.0, -1.0])
    assert (r, terminated, info["is_success"]) == (-1.0, True, False)


def test_a_dead_simulator_gives_a_clear_error_not_a_hang(env, arm):
    env.reset(seed=6)
    arm.kill()
    start = time.monotonic()
    with pytest.raises(RobotConnectionError, match=arm.calibration.hostname):
        env.step([0.0, 0.0, 0.1, 1.0])
    assert time.monotonic() - start < 5.0
    with pytest.raises(RobotConnectionError, match="reconnect"):
        env.step([0.0, 0.0, 0.1, 1.0])
