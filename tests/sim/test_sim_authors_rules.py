"""The authors' task rules on the real robosuite envs: Reaching's start and horizon, Placing's
success on release above the hoop's footprint, its 36-cell scene graph, the reward scale."""

from __future__ import annotations

import numpy as np
import pytest

from learners.evaluative.config import AUTHORS_REWARD_SCALE
from learners.evaluative.feedback_env import FeedbackEnv
from learners.evaluative.strategies import make_strategy
from learners.evaluative.tasks import make_env, scene_graph_fn
from sim.base import TaskError
from sim.placing import (
    AUTHORS_PLACING_LAYOUT,
    PLACING_LAYOUT,
    placing_authors_scene_graph,
)
from sim.reaching import (
    AUTHORS_HOME_XY,
    AUTHORS_REACHING_LAYOUT,
    AUTHORS_START_NOISE,
    AUTHORS_START_STEPS,
    AUTHORS_STEP_SIZE,
    steps_to_go,
)


@pytest.fixture(scope="module")
def reaching():
    env = make_env("reaching-sim", rules="authors")
    yield env
    env.close()


@pytest.fixture(scope="module")
def placing():
    env = make_env("placing-sim", rules="authors", scene_graph="authors")
    yield env
    env.close()


def test_reaching_authors_start_is_a_random_walk_around_their_home(reaching):
    assert reaching.max_episode_steps == 900  # their 1000 less the 100 start steps
    assert reaching.step_size == AUTHORS_STEP_SIZE == 0.01
    home = reaching.home_xy
    assert tuple(home) == AUTHORS_HOME_XY
    assert AUTHORS_REACHING_LAYOUT.red_x - home[0] == pytest.approx(0.179)  # 17.9 cm left
    starts = np.array([reaching.reset(seed=s)[0] for s in range(40)])
    # a sum of 100 uniform steps of half-width 0.5 mm: sd 0.5 mm * sqrt(100 / 3) = 2.9 mm
    sd = AUTHORS_START_NOISE * np.sqrt(AUTHORS_START_STEPS / 3)
    assert sd == pytest.approx(0.00289, abs=1e-5)
    assert np.all(np.abs(starts - home) < 5 * sd + 0.003)  # + the arm's settling error
    assert np.std(starts, axis=0) == pytest.approx([sd, sd], rel=0.35)
    assert not any(AUTHORS_REACHING_LAYOUT.in_target(s) for s in starts)
    again = reaching.reset(seed=7)[0]
    assert again == pytest.approx(starts[7], abs=1e-6)  # seeded


def test_reaching_authors_full_speed_takes_18_decisions_as_theirs(reaching):
    """Their greedy policy needs 18 decisions from their start (their logs' shortest
    episodes: 18.2-18.8 on average); 17.9 cm at 1 cm per decision here."""
    for seed in range(3):
        reaching.reset(seed=seed)
        n, terminated = 0, False
        while not terminated and n < 40:
            _, r, terminated, _, _ = reaching.step([1.0, 0.0])
            n += 1
        assert terminated and r == 1.0 and n == 18


def test_reaching_authors_episode_runs_to_900_and_ends_on_success(reaching):
    reaching.reset(seed=0)
    for _ in range(899):
        _, r, terminated, truncated, _ = reaching.step([-1.0, 0.0])  # away, then held at P
        assert not terminated and not truncated and r == 0.0
    # held at P's edge (the arm lags its goal by about 5 mm at the end of its reach)
    assert reaching.state()[0] == pytest.approx(AUTHORS_REACHING_LAYOUT.workspace_low[0], abs=0.01)
    _, _, terminated, truncated, _ = reaching.step([-1.0, 0.0])
    assert truncated and not terminated
    reaching.reset(seed=0)
    reaching.place([-0.055, 0.0])  # 5 mm from the target: one decision
    _, r, terminated, _, info = reaching.step([1.0, 0.0])
    assert r == 1.0 and terminated and info["is_success"]


def open_until_released(env, most: int = 20) -> tuple[int, float, dict]:
    """Send opening commands with no motion until the episode ends: (decisions, reward, info)."""
    for n in range(1, most + 1):
        _, r, terminated, _, info = env.step([0, 0, 0, -1.0])
        if terminated:
            return n, r, info
    raise AssertionError(f"no release after {most} opening decisions")


def test_placing_authors_start_step_and_horizon(placing):
    assert placing.max_episode_steps == 950  # their 1000 less the 50 start steps
    assert placing.step_size == 0.01
    lay = AUTHORS_PLACING_LAYOUT
    starts = np.array([placing.reset(seed=s)[0] for s in range(20)])
    expected = [lay.workspace_low[0], lay.hoop_centre[1], lay.hoop_top + 0.019]
    # 50 uniform steps of half-width 0.5 mm (sd 2 mm); in x half of them leave P (ignored)
    assert np.abs(starts[:, :3] - expected).max() < 0.012
    assert np.all(starts[:, 3] == 1.0)  # no gripper command yet: closed
    assert lay.hoop_top + lay.zone_clearance == pytest.approx(1.038)  # their roof: 3 cm
    # 19.4 cm to the footprint at 1 cm per decision (theirs: 21 cm)
    assert lay.beams()[0] - lay.workspace_low[0] == pytest.approx(0.194)


def test_placing_authors_ball_comes_loose_after_seven_opening_decisions(placing):
    placing.reset(seed=0)
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    r_out = PLACING_LAYOUT.outer_radius
    # near the footprint's corner, inside it: no ring to pass (the appendix rule needs one)
    placing.place([hx + r_out - 0.01, hy - r_out + 0.01, 1.10])
    for _ in range(6):  # the level: 1 - 0.25 k > -0.7 for k <= 6
        s, r, terminated, _, info = placing.step([0, 0, 0, -1.0])
        assert not terminated and r == 0.0 and s[3] == -1.0  # the last command's sign
    _, r, terminated, _, info = placing.step([0, 0, 0, -1.0])  # 1 - 1.75 = -0.75: loose
    assert r == 1.0 and terminated and info["is_success"] and info["released"]


def test_placing_authors_closing_commands_undo_opening(placing):
    placing.reset(seed=0)
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    placing.place([hx, hy, 1.10])
    for _ in range(4):  # the level 1 -> 0
        placing.step([0, 0, 0, -1.0])
    s, *_ = placing.step([0, 0, 0, 1.0])  # 0 -> 0.25
    assert s[3] == 1.0
    n, r, info = open_until_released(placing)  # 0.25 - 0.25 n < -0.7: n = 4
    assert n == 4 and r == 1.0 and info["is_success"]


def test_placing_authors_release_beside_the_footprint_pays_zero(placing):
    placing.reset(seed=0)
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    placing.place([hx - PLACING_LAYOUT.outer_radius - 0.06, hy, 1.10])
    n, r, info = open_until_released(placing)
    assert n == 7 and r == 0.0 and not info["is_success"]


def test_placing_authors_snapshot_keeps_the_gripper_level(placing):
    placing.reset(seed=0)
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    placing.place([hx, hy, 1.10])
    for _ in range(5):
        placing.step([0, 0, 0, -1.0])
    snap = placing.snapshot()
    placing.step([0, 0, 0, 1.0])
    placing.step([0, 0, 0, 1.0])
    placing.restore(snap)
    n, _, _ = open_until_released(placing)  # the level -0.25 again: 2 more
    assert n == 2


def test_placing_appendix_release_beside_pays_minus_one():
    env = make_env("placing-sim")
    env.reset(seed=0)
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    env.place([hx - PLACING_LAYOUT.outer_radius - 0.06, hy, 1.10])
    _, r, terminated, _, _ = env.step([0, 0, 0, -1.0])
    assert r == -1.0 and terminated and env.max_episode_steps == 50
    env.close()


def test_placing_authors_scene_graph_cells():
    b1, b2, b3, b4 = PLACING_LAYOUT.beams()
    top = PLACING_LAYOUT.hoop_top
    closed, opened = np.array([0, 0, 0, 1.0]), np.array([0, 0, 0, -1.0])
    g = placing_authors_scene_graph(np.array([b1 - 0.01, b4 + 0.01, top + 0.01, 1]), closed)
    assert g.tolist() == [True, False, False, False, False, True, True, True]
    g = placing_authors_scene_graph(np.array([(b1 + b2) / 2, b3 - 0.01, top - 0.01, 1]), opened)
    assert g.tolist() == [False, True, False, True, False, False, False, False]
    g = placing_authors_scene_graph(np.array([b2 + 0.01, (b3 + b4) / 2, top + 0.1, 1]), closed)
    assert g.tolist() == [False, False, True, False, True, False, True, True]
    cells = {
        tuple(placing_authors_scene_graph(np.array([x, y, z, 1]), np.array([0, 0, 0, c])))
        for x in (b1 - 0.01, 0.05, b2 + 0.01)
        for y in (b3 - 0.01, 0.0, b4 + 0.01)
        for z in (top - 0.01, top + 0.01)
        for c in (-1.0, 1.0)
    }
    assert len(cells) == 36


def test_placing_authors_scene_graph_names(placing):
    assert len(placing.scene_graph_names) == 8
    assert placing.scene_graph().shape == (8,)


def test_unknown_rules_are_refused():
    with pytest.raises(TaskError, match="unknown task rules"):
        make_env("reaching-sim", rules="paper")
    with pytest.raises(ValueError, match="lunar-lander"):
        make_env("lunar-lander", rules="authors")


def test_authors_scale_pays_100_per_success(reaching):
    assert AUTHORS_REWARD_SCALE["reaching-sim"] == 100.0
    assert AUTHORS_REWARD_SCALE["placing-sim"] == 100.0
    env = FeedbackEnv(
        reaching,
        task="reaching-sim",
        teacher=None,
        strategy=make_strategy("sac", None, 0),
        scene_graph=scene_graph_fn(reaching),
        reward_scale=AUTHORS_REWARD_SCALE["reaching-sim"],
    )
    env.reset(seed=1)
    reaching.place([-0.055, 0.0])  # 5 mm from the target: one decision
    env.last_obs = reaching.state()
    _, r, terminated, _, _ = env.step(np.array([1.0, 0.0]))
    assert terminated and r == 100.0
    assert env.counts.cumulative_reward == 1.0  # logs stay in task units


@pytest.mark.parametrize(
    "start", [(-0.229, 0.0), (-0.14, 0.0), (-0.11, -0.24), (0.12, 0.28), (-0.29, 0.2), (0.0, -0.29)]
)
def test_steps_to_go_model_matches_the_env(reaching, start):
    """The point-mass model's fewest decisions equal what the env takes with the greedy
    controller (move each axis by up to one step toward the target area)."""
    reaching.reset(seed=0)
    s = reaching.place(list(start))
    lay, step = AUTHORS_REACHING_LAYOUT, AUTHORS_STEP_SIZE
    expected = steps_to_go(s, lay, step)
    n = 0
    while n < 60:
        n += 1
        goal = np.clip(
            s, [lay.red_x + 0.004, lay.blue_y + 0.004], [lay.green_x - 0.004, lay.black_y - 0.004]
        )
        s, _, terminated, _, _ = reaching.step(np.clip((goal - s) / step, -1, 1))
        if terminated:
            break
    assert n == expected
