"""Reaching-Sim (real robosuite Panda): Table 2 against the drawn lines, boundary P, reward."""

from __future__ import annotations

import pickle

import mujoco
import numpy as np
import pytest

from sim.reaching import REACHING_SCENE_GRAPH_NAMES
from tests.sim_env import geom_pos, task_env_fixture

NAMES = REACHING_SCENE_GRAPH_NAMES


env = task_env_fixture("reaching-sim")


def line_pos(env, name: str) -> np.ndarray:
    """Where the coloured line is drawn in the MuJoCo model (world xy)."""
    return geom_pos(env, name)[:2]


def test_lines_are_the_edges_of_the_target_area(env):
    assert line_pos(env, "red_line")[0] == pytest.approx(-0.05)
    assert line_pos(env, "green_line")[0] == pytest.approx(0.05)
    assert line_pos(env, "blue_line")[1] == pytest.approx(-0.125)
    assert line_pos(env, "black_line")[1] == pytest.approx(0.125)
    colours = {
        n: env._model.geom_rgba[mujoco.mj_name2id(env._model, mujoco.mjtObj.mjOBJ_GEOM, n)][:3]
        for n in ("red_line", "green_line", "blue_line", "black_line")
    }
    assert np.argmax(colours["red_line"]) == 0
    assert np.argmax(colours["green_line"]) == 1
    assert np.argmax(colours["blue_line"]) == 2
    assert colours["black_line"].max() < 0.1


@pytest.mark.parametrize("x", [-0.15, -0.02, 0.03, 0.12])
@pytest.mark.parametrize("y", [-0.25, -0.05, 0.2])
def test_every_dimension_against_the_drawn_lines(env, x, y):
    s = env.place([x, y])
    assert np.allclose(s, [x, y], atol=1e-3)
    g = env.scene_graph()
    # "left" is -x and "in front of" is -y (the viewer stands on the table's -y side)
    assert g[NAMES.index("left(gripper, redLine)")] == (s[0] < line_pos(env, "red_line")[0])
    assert g[NAMES.index("left(gripper, greenLine)")] == (s[0] < line_pos(env, "green_line")[0])
    assert g[NAMES.index("inFront(gripper, blueLine)")] == (s[1] < line_pos(env, "blue_line")[1])
    assert g[NAMES.index("inFront(gripper, blackLine)")] == (s[1] < line_pos(env, "black_line")[1])


def test_left_and_in_front_as_the_viewer_sees_them(env):
    """In the rendered view the red line is left of the green, the blue nearer than the black."""
    env.place([-0.15, 0.25])  # keep the arm off the lines' visible ends
    frame = env.render().astype(int)

    def where(rgb):
        mask = np.all(np.abs(frame - np.array(rgb)) < 70, axis=2)
        assert mask.sum() > 20, f"line of colour {rgb} not visible"
        rows, cols = np.nonzero(mask)
        return rows.mean(), cols.mean()

    red, green = where((230, 26, 26)), where((26, 190, 50))
    blue, black = where((26, 77, 242)), where((5, 5, 5))
    assert red[1] < green[1]  # red (x = -5 cm) on the left
    assert blue[0] > black[0]  # blue (y = -12.5 cm) lower in the image = nearer the viewer


def test_start_strip_between_red_and_green_beyond_blue(env):
    for seed in range(6):
        s, info = env.reset(seed=seed)
        assert info["is_success"] is False
        assert -0.05 - 5e-3 <= s[0] <= 0.05 + 5e-3
        assert -0.30 - 5e-3 <= s[1] < -0.125
        assert env.scene_graph().tolist() == [False, True, True, True]
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    assert np.allclose(a, b)


def test_action_moves_the_gripper_by_the_step_size(env):
    env.reset(seed=0)
    s0 = env.place([-0.1, -0.2])
    s1, reward, terminated, truncated, info = env.step([1.0, 0.0])
    assert s1[0] - s0[0] == pytest.approx(env.step_size, abs=0.006)
    assert abs(s1[1] - s0[1]) < 0.006
    assert env.eef_pos()[2] == pytest.approx(env.height, abs=0.006)  # height held
    assert info["blocked"] is False and reward == 0.0 and not terminated


@pytest.mark.parametrize(
    "start, action",
    [
        ([0.15, 0.0], [1.0, 0.0]),
        ([-0.2, 0.0], [-1.0, 0.0]),
        ([0.0, -0.3], [0.0, -1.0]),
        ([0.1, 0.3], [0.5, 1.0]),
    ],
)
def test_action_leaving_the_boundary_is_ignored(env, start, action):
    env.reset(seed=0)
    s0 = env.place(start)
    goal0 = env.goal.copy()
    s1, reward, terminated, truncated, info = env.step(action)
    assert info["blocked"] is True
    assert np.array_equal(env.goal, goal0)
    assert np.linalg.norm(s1 - s0) < 0.004


def test_arm_holds_still_at_the_workspace_corners(env):
    (x0, y0), (x1, y1) = env.layout.workspace_low, env.layout.workspace_high
    for corner in ([x0, y0], [x0, y1], [x1, y0], [x1, y1]):
        s0 = env.place(corner)
        s1, *_ = env.step([0.0, 0.0])
        assert np.linalg.norm(s1 - s0) < 0.004, corner


def test_reward_plus_one_inside_the_target(env):
    env.reset(seed=0)
    env.place([0.0, -0.14])
    s, reward, terminated, truncated, info = env.step([0.0, 1.0])
    assert -0.125 <= s[1] and reward == 1.0 and terminated and not truncated
    assert info["is_success"] is True


def test_reward_zero_outside_the_target(env):
    env.reset(seed=0)
    env.place([0.1, 0.0])  # right of the green line, level with the target
    s, reward, terminated, truncated, info = env.step([1.0, 0.0])
    assert reward == 0.0 and not terminated and info["is_success"] is False


def test_horizon_is_truncation(env):
    env.reset(seed=0)
    env.max_episode_steps = 3
    try:
        env.place([-0.15, -0.25])
        out = [env.step([-0.2, -0.2]) for _ in range(3)]
    finally:
        env.max_episode_steps = 50
    assert [o[2] for o in out] == [False] * 3
    assert [o[3] for o in out] == [False, False, True]


def test_snapshot_restore_renders_the_same_frame(env):
    env.reset(seed=2)
    for _ in range(3):
        env.step([0.8, 0.3])
    snap = pickle.loads(pickle.dumps(env.snapshot()))
    frame, state = env.render(), env.state()
    for _ in range(3):
        env.step([-1.0, -0.3])
    assert not np.array_equal(frame, env.render())
    env.restore(snap)
    assert np.array_equal(frame, env.render())
    assert np.allclose(env.state(), state)
    # the arm goes on from the restored moment under control
    s, *_ = env.step([0.0, 0.0])
    assert np.linalg.norm(s - state) < 0.01


def test_render_is_an_rgb_frame_of_the_configured_size(env):
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 10
    assert env.decision_hz == 5 and env.max_episode_steps == 50


def test_visual_mesh_simplification_leaves_colliding_meshes_alone(env):
    from sim.mujoco_frames import simplify_visual_meshes

    m = env._model
    env.render()  # the renderer coarsened the visual meshes when it was made
    colliding = {
        int(m.geom_dataid[g])
        for g in range(m.ngeom)
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
        and (m.geom_contype[g] or m.geom_conaffinity[g])
    }
    faces = m.mesh_facenum.copy()
    before, after = simplify_visual_meshes(m, 0.02)
    assert 0 < after < before
    assert all(m.mesh_facenum[i] == faces[i] for i in colliding)
    assert all(m.mesh_facenum[i] > 0 for i in range(m.nmesh))


def test_render_from_another_thread(env):
    """A server renders clips in worker threads: the kept GL context must follow them."""
    import threading

    env.place([0.0, -0.2])
    here = env.render()
    out: dict = {}
    worker = threading.Thread(target=lambda: out.setdefault("frame", env.render()))
    worker.start()
    worker.join()
    assert np.array_equal(out["frame"], here)
    assert np.array_equal(env.render(), here)


def test_visual_meshes_cluster_each_vertex_to_the_first_of_its_cell():
    """The integer cell keys cluster as row-wise np.unique does: the same faces kept."""
    import sim
    from sim.mujoco_frames import simplify_visual_meshes

    fast = sim.make("reaching-sim", render_size=(160, 120)).unwrapped._model
    rows = sim.make("reaching-sim", render_size=(160, 120)).unwrapped._model
    cell = 0.006
    simplify_visual_meshes(fast, cell)
    for i in range(rows.nmesh):  # the reference: unique rows of cell indices
        va, vn = rows.mesh_vertadr[i], rows.mesh_vertnum[i]
        fa, fn = rows.mesh_faceadr[i], rows.mesh_facenum[i]
        cells = np.floor(rows.mesh_vert[va : va + vn] / cell).astype(np.int64)
        _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
        faces = first[inverse.reshape(-1)][rows.mesh_face[fa : fa + fn]]
        keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
        keep &= faces[:, 0] != faces[:, 2]
        if int(fast.mesh_facenum[i]) == fn:  # left whole: colliding, or too few faces
            continue
        assert int(fast.mesh_facenum[i]) == int(keep.sum())
        assert np.array_equal(fast.mesh_face[fa : fa + int(keep.sum())], faces[keep])
    assert int(fast.mesh_facenum.sum()) < int(rows.mesh_facenum.sum())
