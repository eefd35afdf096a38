"""Lunar-Lander: Table 1's 12 predicates against their meaning, horizon, snapshots."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from gymnasium.envs.box2d import lunar_lander as ll

import sim

NAMES = sim.make("lunar-lander").scene_graph_names


def dim(name: str) -> int:
    return NAMES.index(name)


@pytest.fixture()
def env():
    e = sim.make("lunar-lander", render_size=(600, 400))
    e.reset(seed=0)
    yield e
    e.close()


def test_twelve_predicates_named_as_table_1(env):
    assert env.scene_graph().shape == (12,)
    assert env.scene_graph().dtype == bool
    assert NAMES[0] == "left(lander, flag1)" and NAMES[11] == "fast(lander)"
    assert len(set(NAMES)) == 12


def test_landmarks_come_from_the_gymnasium_env(env):
    inner = env._lander
    half_w = ll.VIEWPORT_W / ll.SCALE / 2
    assert env.landmarks.flag1_x == pytest.approx((inner.helipad_x1 - half_w) / half_w)
    assert env.landmarks.flag2_x == pytest.approx((inner.helipad_x2 - half_w) / half_w)
    assert env.landmarks.flag1_x < 0 < env.landmarks.flag2_x


def _columns(frame: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> np.ndarray:
    mask = np.all(np.abs(frame.astype(int) - np.array(rgb)) < tol, axis=2)
    return np.nonzero(mask.any(axis=0))[0]


@pytest.mark.parametrize("x", [-0.6, -0.25, -0.1, 0.1, 0.25, 0.6])
def test_left_of_flags_and_pad_match_the_rendered_scene(env, x):
    env.place([x, 0.05])
    frame = env.render()
    flag_cols = _columns(frame, (204, 204, 0))  # the yellow flags; poles at their left edge
    flag1_col = flag_cols[flag_cols < 300].min()
    flag2_col = flag_cols[flag_cols > 300].min()
    lander_col = _columns(frame, (128, 102, 230)).mean()  # the purple lander body
    g = env.scene_graph()
    assert g[dim("left(lander, flag1)")] == (lander_col < flag1_col)
    assert g[dim("left(lander, flag2)")] == (lander_col < flag2_col)
    assert g[dim("left(lander, pad)")] == (lander_col < (flag1_col + flag2_col) / 2)
    assert g[dim("above(lander, pad)")] == (flag1_col <= lander_col <= flag2_col)


@pytest.mark.parametrize("y, above", [(0.9, True), (0.3, True), (0.1, False), (0.02, False)])
def test_above_flags_means_higher_than_the_flag_tops(env, y, above):
    env.place([0.0, y])
    frame = env.render()
    rows = np.nonzero(np.all(np.abs(frame.astype(int) - (204, 204, 0)) < 40, axis=2).any(axis=1))[0]
    lander_rows = np.nonzero(
        np.all(np.abs(frame.astype(int) - (128, 102, 230)) < 40, axis=2).any(axis=1)
    )[0]
    lander_bottom_is_higher = lander_rows.mean() < rows.min()  # image rows grow downwards
    assert env.scene_graph()[dim("above(lander, flags)")] == above
    if above:
        assert lander_bottom_is_higher


def test_above_pad_needs_to_be_between_the_flags(env):
    assert env.scene_graph(np.array([0.0, 0.5, 0, 0, 0, 0, 0, 0]))[dim("above(lander, pad)")]
    assert not env.scene_graph(np.array([0.5, 0.5, 0, 0, 0, 0, 0, 0]))[dim("above(lander, pad)")]
    below = np.array([0.0, env.landmarks.pad_y - 0.05, 0, 0, 0, 0, 0, 0])
    assert not env.scene_graph(below)[dim("above(lander, pad)")]


@pytest.mark.parametrize(
    "angle, upright", [(0.0, True), (0.45, True), (-0.45, True), (0.7, False), (-0.7, False)]
)
def test_upright_within_half_a_radian(env, angle, upright):
    env.place([0.0, 0.8, angle])
    assert env.scene_graph()[dim("upright(lander)")] == upright


def test_engine_predicates_follow_the_action_ranges(env):
    s = env.place([0.0, 0.8])
    on = {
        n: env.scene_graph(s, a)
        for n, a in {
            "main": [0.3, 0.0],
            "idle": [-0.3, 0.2],
            "left": [0.0, -0.8],
            "right": [0.0, 0.8],
        }.items()
    }
    assert on["main"][dim("on(mainEngine)")] and not on["idle"][dim("on(mainEngine)")]
    assert on["left"][dim("on(leftEngine)")] and not on["left"][dim("on(rightEngine)")]
    assert on["right"][dim("on(rightEngine)")] and not on["right"][dim("on(leftEngine)")]
    assert not on["idle"][dim("on(leftEngine)")] and not on["idle"][dim("on(rightEngine)")]


def test_main_engine_on_pushes_the_lander_up(env):
    env.place([0.0, 0.8])
    snap = env.snapshot()
    vy_on = env.step([1.0, 0.0])[0][3]
    assert env.scene_graph()[dim("on(mainEngine)")]  # defaults to the last action
    env.restore(snap)
    vy_off = env.step([-1.0, 0.0])[0][3]
    assert not env.scene_graph()[dim("on(mainEngine)")]
    assert vy_on > vy_off


def test_side_engines_turn_the_lander_opposite_ways(env):
    env.place([0.0, 0.8])
    snap = env.snapshot()
    spin_left = env.step([-1.0, -1.0])[0][5]
    env.restore(snap)
    spin_right = env.step([-1.0, 1.0])[0][5]
    assert np.sign(spin_left) == -np.sign(spin_right) != 0


@pytest.mark.parametrize("angle", [0.35, -0.35])
def test_leg_contact_names_the_leg_on_the_screen_side(env, angle):
    env.place([0.0, 0.12, angle])  # tilted just above the pad: the lower leg lands first
    for _ in range(100):
        s, *_ = env.step([-1.0, 0.0])
        if s[6] or s[7]:
            break
    g = env.scene_graph()
    inner = env._lander
    touching = [leg for leg in inner.legs if leg.ground_contact]
    assert touching, "a leg should touch the ground"
    left_touch = any(leg.position.x < inner.lander.position.x for leg in touching)
    right_touch = any(leg.position.x > inner.lander.position.x for leg in touching)
    assert g[dim("contact(leftLeg, ground)")] == left_touch
    assert g[dim("contact(rightLeg, ground)")] == right_touch
    # a positive (counter-clockwise) tilt lowers the screen-left leg
    assert (g[dim("contact(leftLeg, ground)")], g[dim("contact(rightLeg, ground)")]) == (
        (True, False) if angle > 0 else (False, True)
    )


@pytest.mark.parametrize(
    "v, fast", [((1.2, 0.0), True), ((0.0, -1.1), True), ((0.6, 0.6), False), ((0.0, 0.0), False)]
)
def test_fast_means_speed_above_one(env, v, fast):
    s = np.array([0.0, 0.5, v[0], v[1], 0, 0, 0, 0])
    assert env.scene_graph(s, np.zeros(2))[dim("fast(lander)")] == fast


def test_scene_graph_is_a_pure_function_of_state_and_action(env):
    s = np.array([-0.5, 0.9, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    a = np.array([0.5, -0.9])
    before = env.scene_graph(s, a)
    for _ in range(5):
        env.step(env.action_space.sample())
    assert np.array_equal(before, env.scene_graph(s, a))


def test_horizon_is_truncation_not_termination():
    env = sim.make("lunar-lander", max_episode_steps=5)
    env.reset(seed=1)
    out = [env.step([0.0, 0.0]) for _ in range(5)]
    assert [o[2] for o in out] == [False] * 5  # not terminated
    assert [o[3] for o in out] == [False] * 4 + [True]
    assert all(isinstance(o[4]["is_success"], bool) for o in out)


def test_snapshot_restore_renders_the_same_frame(env):
    for _ in range(20):
        env.step(env.action_space.sample())
    snap = pickle.loads(pickle.dumps(env.snapshot()))
    frame = env.render()
    state = env._state.copy()
    for _ in range(20):
        env.step(env.action_space.sample())
    assert not np.array_equal(frame, env.render())
    env.restore(snap)
    assert np.array_equal(frame, env.render())
    # the restored episode goes on as the original did (up to Box2D's warm-start caches)
    a = np.array([0.5, 0.0])
    env.restore(snap)
    s1 = env.step(a)[0]
    env.restore(snap)
    s2 = env.step(a)[0]
    assert np.allclose(s1, s2, atol=1e-4)
    env.restore(snap)
    assert np.allclose(env._state, state)


def test_render_size_is_configurable():
    env = sim.make("lunar-lander", render_size=(320, 240))
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert env.decision_hz == 50
