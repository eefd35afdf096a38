"""Placing-Sim (real robosuite Panda): Table 3 against the hoop, boundary P, no-entry, rewards."""

from __future__ import annotations

import pickle

import mujoco
import numpy as np
import pytest

from sim.placing import PLACING_LAYOUT, PLACING_SCENE_GRAPH_NAMES
from tests.sim_env import geom_pos, task_env_fixture

NAMES = PLACING_SCENE_GRAPH_NAMES
HX = PLACING_LAYOUT.hoop_centre[0]


env = task_env_fixture("placing-sim")


def hoop_centre(env) -> np.ndarray:
    return env._data.xpos[mujoco.mj_name2id(env._model, mujoco.mjtObj.mjOBJ_BODY, "hoop")].copy()


def test_beams_bound_the_hoop(env):
    c = hoop_centre(env)
    ring = np.array([geom_pos(env, f"hoop_ring{i}") for i in range(16)])
    assert np.allclose(ring[:, 2], c[2])
    b1, b2 = geom_pos(env, "beam1")[0], geom_pos(env, "beam2")[0]
    b3, b4 = geom_pos(env, "beam3")[1], geom_pos(env, "beam4")[1]
    assert b1 < ring[:, 0].min() < ring[:, 0].max() < b2
    assert b3 < ring[:, 1].min() < ring[:, 1].max() < b4
    assert np.allclose(env.layout.beams(), (b1, b2, b3, b4))


@pytest.mark.parametrize(
    "p",
    [
        (-0.25, -0.15, 0.95),
        (-0.25, 0.15, 1.10),
        (-0.25, 0.0, 1.00),
        (0.00, -0.15, 0.95),
        (0.00, 0.15, 1.15),
        (0.00, 0.00, 1.10),
        (0.04, 0.03, 1.12),
        (0.11, 0.00, 1.15),
        (0.11, -0.18, 0.92),
    ],
)
def test_every_dimension_against_the_hoop(env, p):
    p = (HX + p[0], p[1], p[2])
    s = env.place(p)
    assert np.allclose(s[:3], p, atol=1e-3) and s[3] == 1.0
    g = env.scene_graph()
    b1, b2 = geom_pos(env, "beam1")[0], geom_pos(env, "beam2")[0]
    b3, b4 = geom_pos(env, "beam3")[1], geom_pos(env, "beam4")[1]
    ring_top = geom_pos(env, "hoop_ring0")[2] + env.layout.tube_radius
    x, y, z = s[:3]
    assert g[NAMES.index("left(gripper, beam1)")] == (x < b1)
    assert g[NAMES.index("left(gripper, beam2)")] == (x < b2)
    assert g[NAMES.index("inFront(gripper, beam3)")] == (y < b3)
    assert g[NAMES.index("inFront(gripper, beam4)")] == (y < b4)
    assert g[NAMES.index("above(gripper, hoop)")] == (
        b1 <= x <= b2 and b3 <= y <= b4 and z > ring_top
    )
    # inside(gripper, ball): the ball is really between the fingers
    assert g[NAMES.index("inside(gripper, ball)")]
    assert np.linalg.norm(env.ball_pos() - env.eef_pos()) < 0.01


def test_start_is_25cm_from_the_hoop_in_x_holding_the_ball(env):
    c = hoop_centre(env)
    ys, zs = [], []
    for seed in range(5):
        s, _ = env.reset(seed=seed)
        assert s[0] == pytest.approx(c[0] - 0.25, abs=2e-3)
        assert s[3] == 1.0 and env.scene_graph()[NAMES.index("inside(gripper, ball)")]
        ys.append(s[1])
        zs.append(s[2])
    assert np.ptp(ys) > 0.02 and np.ptp(zs) > 0.02  # random y and z


def test_ball_stays_in_the_gripper_while_moving(env):
    env.reset(seed=1)
    env.place([-0.2, 0.0, 1.0])
    for a in ([1, 0, 0, 1], [0, 1, 1, 1], [0, -1, -1, 0.5], [1, 0, 1, 1]):
        s, reward, terminated, *_ = env.step(a)
        assert not terminated and reward == 0.0
        assert np.linalg.norm(env.ball_pos() - env.eef_pos()) < 0.01


@pytest.mark.parametrize(
    "start, action",
    [
        ([HX - 0.145, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]),  # sideways into the hoop's column
        ([HX, 0.0, 1.09], [0.0, 0.0, -1.0, 1.0]),  # down onto the hoop
        ([HX, -0.14, 1.0], [0.0, 1.0, 0.0, 1.0]),  # from the front into the column
    ],
)
def test_action_into_the_no_entry_zone_is_ignored(env, start, action):
    env.reset(seed=0)
    s0 = env.place(start)
    goal0 = env.goal.copy()
    s1, reward, terminated, truncated, info = env.step(action)
    assert info["blocked"] is True and np.array_equal(env.goal, goal0)
    assert np.linalg.norm(s1[:3] - s0[:3]) < 0.005
    assert env.layout.in_no_entry_zone(goal0 + np.asarray(action[:3]) * env.step_size)


@pytest.mark.parametrize(
    "start, action",
    [
        ([-0.22, 0.0, 1.0], [-1, 0, 0, 1]),
        ([-0.2, 0.2, 1.0], [0, 1, 0, 1]),
        ([-0.2, 0.0, 1.2], [0, 0, 1, 1]),
        ([-0.2, 0.0, 0.9], [0, 0, -1, 1]),
        ([0.17, 0.2, 1.2], [1, 1, 1, 1]),
    ],
)
def test_action_leaving_the_workspace_is_ignored(env, start, action):
    env.reset(seed=0)
    s0 = env.place(start)
    s1, reward, terminated, truncated, info = env.step(action)
    assert info["blocked"] is True
    assert np.linalg.norm(s1[:3] - s0[:3]) < 0.005


def test_arm_holds_still_at_the_workspace_corners(env):
    lo, hi = np.array(env.layout.workspace_low), np.array(env.layout.workspace_high)
    for corner in np.array(np.meshgrid(*zip(lo, hi, strict=True))).T.reshape(-1, 3):
        s0 = env.place(corner)
        s1, *_ = env.step([0.0, 0.0, 0.0, 1.0])
        assert np.linalg.norm(s1[:3] - s0[:3]) < 0.005, corner


def test_allowed_step_moves_by_the_step_size(env):
    env.reset(seed=0)
    s0 = env.place([HX, 0.0, 1.10])
    s1, *_, info = env.step([0.0, 0.0, -1.0, 1.0])  # 1.075 stays above the zone
    assert info["blocked"] is False
    assert s1[2] - s0[2] == pytest.approx(-env.step_size, abs=0.006)


def test_release_above_the_hoop_goes_through_for_plus_one(env):
    env.reset(seed=0)
    env.place([HX, 0.0, 1.10])
    s, reward, terminated, truncated, info = env.step([0.0, 0.0, 0.0, -1.0])
    assert reward == 1.0 and terminated and not truncated and info["is_success"] is True
    assert env.ball_pos()[2] < hoop_centre(env)[2]  # it fell below the ring
    assert s[3] == -1.0 and not env.scene_graph()[NAMES.index("inside(gripper, ball)")]


@pytest.mark.parametrize("p", [(-0.2, 0.1, 1.0), (HX + 0.11, 0.15, 1.15), (HX, -0.16, 1.0)])
def test_release_elsewhere_is_minus_one(env, p):
    env.reset(seed=0)
    env.place(p)
    s, reward, terminated, truncated, info = env.step([0.0, 0.0, 0.0, -1.0])
    assert reward == -1.0 and terminated and info["is_success"] is False
    assert np.linalg.norm(env.ball_pos()[:2] - hoop_centre(env)[:2]) > env.layout.inner_radius


def test_unexpected_collision_ends_the_episode(env):
    """The zone keeps the arm off the hoop; bypass it (private teleport) to force a contact."""
    env.reset(seed=0)
    ring0 = geom_pos(env, "hoop_ring0")
    env._teleport(np.array([ring0[0], ring0[1], ring0[2] + 0.024]))  # ball resting on the ring
    s, reward, terminated, truncated, info = env.step([0.0, 0.0, 0.0, 1.0])
    assert info["collision"] is True and terminated and reward == 0.0


def test_horizon_is_truncation(env):
    env.reset(seed=0)
    env.max_episode_steps = 2
    try:
        env.place([-0.2, 0.0, 1.0])
        out = [env.step([0.0, 0.0, 0.2, 1.0]) for _ in range(2)]
    finally:
        env.max_episode_steps = 50
    assert [o[2] for o in out] == [False, False]
    assert [o[3] for o in out] == [False, True]


def test_snapshot_restore_brings_the_ball_back(env):
    env.reset(seed=0)
    env.place([HX, 0.0, 1.10])
    snap = pickle.loads(pickle.dumps(env.snapshot()))
    frame, state = env.render(), env.state()
    env.step([0.0, 0.0, 0.0, -1.0])  # drop it through
    after = env.render()
    assert not np.array_equal(frame, after)
    env.restore(snap)
    assert np.array_equal(frame, env.render())
    assert np.allclose(env.state(), state) and env.holding
    s, *_ = env.step([-1.0, 0.0, 0.0, 1.0])  # goes on holding the ball
    assert np.linalg.norm(env.ball_pos() - env.eef_pos()) < 0.01


def test_render_shows_hoop_and_ball(env):
    env.reset(seed=0)
    env.place([-0.2, 0.0, 1.05])
    frame = env.render().astype(int)
    orange = np.all(np.abs(frame - (242, 115, 13)) < 60, axis=2)
    yellow = np.all(np.abs(frame - (242, 217, 26)) < 60, axis=2)
    assert orange.sum() > 30 and yellow.sum() > 5
    assert env.decision_hz == 5


def test_fingers_close_around_the_ball_again_after_a_release(env):
    joint = mujoco.mj_name2id(env._model, mujoco.mjtObj.mjOBJ_JOINT, "gripper0_right_finger_joint1")
    adr = env._model.jnt_qposadr[joint]
    env.reset(seed=0)
    env.place([-0.2, 0.0, 1.0])
    env.step([0.0, 0.0, 0.0, -1.0])  # release: the fingers open
    opened = env._data.qpos[adr]
    env.reset(seed=1)
    for _ in range(2):
        env.step([0.0, 0.0, 0.0, 1.0])
    assert opened > 0.03
    assert env._data.qpos[adr] == pytest.approx(0.0208, abs=0.004)  # half open, at the ball
