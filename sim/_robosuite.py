"""Shared machinery of the robosuite tasks: the tabletop task base, the arm, rendering, moments.

Both Reaching-Sim and Placing-Sim are robosuite tasks of our own (``ManipulationEnv``
subclasses, as robosuite's ``lift.py``) wrapped by a gymnasium env that owns the MDP of
the appendix (state, action, boundary P, reward, horizon).

The arm: a Panda under robosuite's operational-space position controller (OSC_POSITION,
delta input), decisions at 5 Hz (``control_freq=5``), ``lite_physics=True``. The gym env
keeps a *commanded* end-effector position (the goal); each decision moves the goal by the
action times the task's step size (the appendix's ±0.1 cm is read as the normalised
range [-1, 1], see each task), unless the boundary P rejects it, and sends the controller
the delta from the measured end-effector position to the goal, so tracking errors never
accumulate. The state is the *measured* end-effector position.

Speed (robosuite's default at control_freq 5 costs ~30 ms or more per decision, most of
it robosuite's Python OSC update at every physics substep): the physics timestep is 4 ms
instead of robosuite's 2 ms (50 substeps per 0.2 s decision instead of 100); the OSC
torques are recomputed every 4th substep (62.5 Hz) and held in between; the controller's
stiffness is raised (kp 600, critically damped) so the arm settles on the goal within one
decision (mean tracking error ~2 mm, the same at every update rate tried); robosuite's
observables are switched off (the gym env reads the few numbers it needs itself).
"""

from __future__ import annotations

import abc
import atexit
import os
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from robosuite.controllers import load_part_controller_config  # noqa: E402
from robosuite.controllers.composite.composite_controller_factory import (  # noqa: E402
    refactor_composite_controller_config,
)
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv  # noqa: E402
from robosuite.models.arenas import TableArena  # noqa: E402
from robosuite.models.tasks import ManipulationTask  # noqa: E402

from sim.base import TaskEnv, TaskError  # noqa: E402

TABLE_TOP_Z = 0.8
"""World height of the table surface (robosuite's TableArena with offset (0, 0, 0.8))."""
CONTROL_FREQ = 5


@dataclass(frozen=True)
class RobotPhysics:
    """How the arm is simulated: physics timestep, OSC stiffness, substeps per OSC update."""

    physics_timestep: float = 0.004
    controller_kp: float = 600.0
    control_every: int = 4


FAST_PHYSICS = RobotPhysics()
"""This project's settings (see the module doc): about 3x fewer controller updates."""
ROBOSUITE_STOCK_PHYSICS = RobotPhysics(physics_timestep=0.002, controller_kp=150.0, control_every=1)
"""robosuite's defaults, the baseline of bench/sim.py (the arm lags its goal more)."""


def panda_osc_position_config(kp: float = FAST_PHYSICS.controller_kp) -> dict[str, Any]:
    """robosuite's composite controller config for a Panda's right arm under OSC_POSITION."""
    part = load_part_controller_config(default_controller="OSC_POSITION")
    part["kp"] = kp
    part["kp_limits"] = [0, max(300.0, kp)]
    return refactor_composite_controller_config(part, "Panda", ["right"])


class TabletopTask(ManipulationEnv):
    """A robosuite task: a Panda at a table, with task-specific things added by ``_add_scene``.

    Parameters:
        physics: timestep, OSC stiffness and update rate (``FAST_PHYSICS`` by default)
        table_full_size: table extent (x, y, z) in metres
        seed: robosuite's seed (initial joint noise)
    """

    def __init__(
        self,
        physics: RobotPhysics = FAST_PHYSICS,
        table_full_size: tuple[float, float, float] = (0.8, 0.8, 0.05),
        seed: int | None = None,
    ) -> None:
        self.physics = physics
        self.control_every = max(1, int(physics.control_every))
        self._substep = 0
        self.table_full_size = table_full_size
        self.table_offset = np.array((0.0, 0.0, TABLE_TOP_Z))
        self._physics_timestep = physics.physics_timestep
        super().__init__(
            robots="Panda",
            controller_configs=panda_osc_position_config(physics.controller_kp),
            gripper_types="default",
            initialization_noise=None,
            use_camera_obs=False,
            has_renderer=False,
            has_offscreen_renderer=False,
            control_freq=CONTROL_FREQ,
            lite_physics=True,
            horizon=10**9,
            ignore_done=True,
            hard_reset=False,
            seed=seed,
        )

    def initialize_time(self, control_freq: float) -> None:
        super().initialize_time(control_freq)
        self.model_timestep = self._physics_timestep

    @abc.abstractmethod
    def _add_scene(self, arena: TableArena) -> None:
        """Add the task's visual marks and objects to the arena's XML."""

    def _load_model(self) -> None:
        super()._load_model()
        robot = self.robots[0]
        robot.robot_model.set_base_xpos(
            robot.robot_model.base_xpos_offset["table"](self.table_full_size[0])
        )
        arena = TableArena(table_full_size=self.table_full_size, table_offset=self.table_offset)
        arena.set_origin([0, 0, 0])
        self._add_scene(arena)
        self.model = ManipulationTask(
            mujoco_arena=arena, mujoco_robots=[r.robot_model for r in self.robots]
        )
        self.model.root.find("option").set("timestep", str(self._physics_timestep))

    def _pre_action(self, action: Any, policy_step: bool = False) -> None:
        # robosuite recomputes the OSC torques at every physics substep, in Python: most
        # of a decision's cost. Holding them for ``control_every`` substeps halves it.
        self._substep = 0 if policy_step else self._substep + 1
        if self._substep % self.control_every == 0:
            super()._pre_action(action, policy_step)

    def _setup_observables(self) -> OrderedDict:
        return OrderedDict()  # the gym env reads what it needs from sim.data directly

    def reward(self, action: Any = None) -> float:
        return 0.0  # the MDP (and its reward) lives in the gym env


@dataclass
class RobotSnapshot:
    """A moment of a robosuite task: the MuJoCo state plus the gym env's own bookkeeping."""

    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    goal: np.ndarray
    elapsed_steps: int
    last_action: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FreeCamera:
    """A fixed MuJoCo free camera (look-at point, distance, azimuth, elevation in degrees)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float


_OPEN_FRAMES: weakref.WeakSet[MujocoFrames] = weakref.WeakSet()


def _ensure_egl() -> None:
    """Use EGL even when mujoco was imported before ``MUJOCO_GL`` was set (it reads it once).

    An explicit ``MUJOCO_GL`` at mujoco's import is respected; an unset one would mean GLFW,
    which needs a display this machine kind does not have.
    """
    from mujoco import gl_context

    if getattr(gl_context, "_MUJOCO_GL", None) == "" and os.environ.get("MUJOCO_GL") == "egl":
        from mujoco.egl import GLContext as EGLContext

        gl_context.GLContext = EGLContext


def _close_open_frames() -> None:
    # Renderers left to interpreter teardown raise EGL errors from Renderer.__del__.
    for frames in list(_OPEN_FRAMES):
        frames.close()


def simplify_visual_meshes(model: mujoco.MjModel, cell: float) -> tuple[int, int]:
    """Coarsen the visual-only meshes (vertex clustering on a ``cell``-metre grid), in place.

    On Mesa's CPU rasteriser the Panda's ~170k visual triangles are most of a frame's cost;
    clustered to ~2 pixels per cell the arm looks the same in a clip and draws ~1.7x faster.
    Faces keep original vertices, normals and texture coordinates; meshes that any
    colliding geom uses are left alone, so physics is untouched. Returns (faces before, after).
    """
    visual: set[int] = set()
    colliding: set[int] = set()
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            solid = model.geom_contype[g] or model.geom_conaffinity[g]
            (colliding if solid else visual).add(int(model.geom_dataid[g]))
    before = after = 0
    for i in sorted(visual - colliding):
        va, vn = model.mesh_vertadr[i], model.mesh_vertnum[i]
        fa, fn = model.mesh_faceadr[i], model.mesh_facenum[i]
        cells = np.floor(model.mesh_vert[va : va + vn] / cell).astype(np.int64)
        _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
        faces = first[inverse.reshape(-1)][model.mesh_face[fa : fa + fn]]
        keep = (
            (faces[:, 0] != faces[:, 1])
            & (faces[:, 1] != faces[:, 2])
            & (faces[:, 0] != faces[:, 2])
        )
        k = int(keep.sum())
        if k < 12:  # a small part would vanish: leave it whole
            before, after = before + int(fn), after + int(fn)
            continue
        model.mesh_face[fa : fa + k] = faces[keep]
        model.mesh_facenormal[fa : fa + k] = model.mesh_facenormal[fa : fa + fn][keep]
        if model.mesh_texcoordadr[i] >= 0:
            model.mesh_facetexcoord[fa : fa + k] = model.mesh_facetexcoord[fa : fa + fn][keep]
        model.mesh_facenum[i] = k
        before, after = before + int(fn), after + k
    return before, after


class MujocoFrames:
    """One off-screen ``mujoco.Renderer`` kept open for the env's life, with a fixed camera.

    ``mesh_cell`` (metres, 0 = full detail) coarsens the visual meshes before the renderer
    uploads them (see ``simplify_visual_meshes``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        size: tuple[int, int],
        camera: FreeCamera,
        samples: int = 0,
        mesh_cell: float = 0.0,
    ) -> None:
        width, height = size
        if mesh_cell > 0:
            simplify_visual_meshes(model, mesh_cell)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        _ensure_egl()
        model.vis.quality.offsamples = samples  # multisampling: 4 costs ~2.5x a frame on Mesa
        self._lock = threading.Lock()
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        # Shadows and reflections cost most of a CPU (Mesa) frame and add little to a clip.
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._option.geomgroup[0] = 0  # robosuite's collision geoms; visuals are group 1
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = camera.lookat
        self._camera.distance = camera.distance
        self._camera.azimuth = camera.azimuth
        self._camera.elevation = camera.elevation
        self._release_context()
        if not _OPEN_FRAMES:
            # Registered after mujoco.egl's own exit hook, so it runs before EGL shuts down.
            atexit.unregister(_close_open_frames)
            atexit.register(_close_open_frames)
        _OPEN_FRAMES.add(self)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """One frame; callable from any thread (one at a time: the GL context is shared)."""
        with self._lock:
            self._renderer.update_scene(data, camera=self._camera, scene_option=self._option)
            frame = self._renderer.render().copy()
            self._release_context()
            return frame

    def _release_context(self) -> None:
        # An EGL context stays current to the thread that used it last, and no other thread
        # can then take it: let go after each frame so e.g. a server's worker threads can.
        context = getattr(self._renderer, "_gl_context", None)
        if type(context).__module__.startswith("mujoco.egl"):
            from mujoco import egl

            egl.EGL.eglMakeCurrent(
                egl.EGL_DISPLAY,
                egl.EGL.EGL_NO_SURFACE,
                egl.EGL.EGL_NO_SURFACE,
                egl.EGL.EGL_NO_CONTEXT,
            )

    def close(self) -> None:
        if self._renderer is not None:
            with self._lock:
                context = getattr(self._renderer, "_gl_context", None)
                if context is not None:
                    context.make_current()  # free() releases the context of this thread
                self._renderer.close()
                self._renderer = None


class RobotTaskEnv(TaskEnv):
    """Base of the robosuite-backed gym envs: goal tracking, teleporting, rendering, moments."""

    decision_hz = CONTROL_FREQ
    camera: FreeCamera

    def __init__(
        self, task: TabletopTask, max_episode_steps: int, render_size: tuple[int, int]
    ) -> None:
        super().__init__(max_episode_steps, render_size)
        self.task = task
        self.task.reset()
        self._model: mujoco.MjModel = task.sim.model._model
        self._data: mujoco.MjData = task.sim.data._data
        robot = task.robots[0]
        self._site_id = int(robot.eef_site_id["right"])
        self._arm_qpos = np.array(robot._ref_arm_joint_pos_indexes)
        self._arm_dof = np.array(
            [task.sim.model.get_joint_qvel_addr(j) for j in robot.robot_arm_joints]
        )
        m = self._model
        joints = [m.joint(task.sim.model.joint_name2id(j)).id for j in robot.robot_arm_joints]
        self._arm_range = m.jnt_range[joints].copy()
        self._down_quat = self._site_quat()
        self._home_qpos = self._data.qpos.copy()
        self.goal = self.eef_pos()
        self._frames: MujocoFrames | None = None
        self._np_random_seeded = False

    # -- reading the arm ----------------------------------------------------------------
    def eef_pos(self) -> np.ndarray:
        """Measured end-effector (grip site) position in world coordinates."""
        return self._data.site_xpos[self._site_id].copy()

    def _site_quat(self) -> np.ndarray:
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, self._data.site_xmat[self._site_id])
        return q

    # -- moving the arm -----------------------------------------------------------------
    def _drive(self, gripper: float) -> None:
        """One decision: send the controller the delta from the measured position to the goal."""
        output_max = 0.05  # OSC_POSITION's default output range (m per decision)
        delta = np.clip((self.goal - self.eef_pos()) / output_max, -1.0, 1.0)
        self.task.step(np.concatenate([delta, [gripper]]))
        # After mj_step, positions (xpos, site_xpos) lag qpos by one substep: sync them so
        # the state read and the frame drawn are those of the state a snapshot captures.
        mujoco.mj_kinematics(self._model, self._data)

    def _teleport(self, position: np.ndarray, iterations: int = 200) -> None:
        """Put the grip site at ``position`` (pointing down) by inverse kinematics, at rest."""
        m, d = self._model, self._data
        d.qpos[:] = self._home_qpos
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        for _ in range(iterations):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err_p = position - d.site_xpos[self._site_id]
            err_r = np.zeros(3)
            mujoco.mju_subQuat(err_r, self._down_quat, self._site_quat())
            err_r = d.site_xmat[self._site_id].reshape(3, 3) @ err_r  # local -> world frame
            err = np.concatenate([err_p, err_r])
            if np.linalg.norm(err_p) < 1e-5 and np.linalg.norm(err_r) < 1e-4:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, self._site_id)
            jac = np.vstack([jacp, jacr])[:, self._arm_dof]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
            d.qpos[self._arm_qpos] = np.clip(
                d.qpos[self._arm_qpos] + dq, self._arm_range[:, 0], self._arm_range[:, 1]
            )
        else:
            raise TaskError(f"the arm cannot reach {np.round(position, 3)} (inverse kinematics)")
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = 0.0
        self._after_teleport()
        mujoco.mj_forward(m, d)
        # the gripper's command integrates sign(action): back to half open (around the ball)
        self._gripper_model().current_action = np.zeros_like(self._gripper_model().current_action)
        self._sync_controllers()
        self.goal = np.asarray(position, dtype=np.float64).copy()

    def _gripper_model(self) -> Any:
        return self.task.robots[0].gripper["right"]

    def _sync_controllers(self) -> None:
        """Tell robosuite's controllers the arm moved (they cache its state and posture)."""
        robot = self.task.robots[0]
        for part in robot.composite_controller.part_controllers.values():
            part.update(force=True)
            part.reset_goal()
        arm = robot.composite_controller.part_controllers["right"]
        arm.update_initial_joints(self._data.qpos[self._arm_qpos].copy())

    def _after_teleport(self) -> None:
        """Hook: move what the arm carries along with it."""

    # -- rendering ----------------------------------------------------------------------
    def render(self) -> np.ndarray:
        if self._frames is None:
            # ~2 pixels per cell at the scene's scale: 6 mm at 320 px wide, 3 mm at 640.
            cell = 0.006 * 320 / self.render_size[0]
            self._frames = MujocoFrames(self._model, self.render_size, self.camera, mesh_cell=cell)
        return self._frames.render(self._data)

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()
            self._frames = None
        self.task.close()

    # -- moments ------------------------------------------------------------------------
    def _extra_snapshot(self) -> dict[str, Any]:
        return {}

    def _restore_extra(self, extra: dict[str, Any]) -> None:
        pass

    def snapshot(self) -> RobotSnapshot:
        return RobotSnapshot(
            time=float(self._data.time),
            qpos=self._data.qpos.copy(),
            qvel=self._data.qvel.copy(),
            goal=self.goal.copy(),
            elapsed_steps=self.elapsed_steps,
            last_action=self.last_action.copy(),
            extra={
                "gripper": self._gripper_model().current_action.copy(),
                **self._extra_snapshot(),
            },
        )

    def restore(self, snapshot: RobotSnapshot) -> None:
        d = self._data
        d.time = snapshot.time
        d.qpos[:] = snapshot.qpos
        d.qvel[:] = snapshot.qvel
        d.qacc_warmstart[:] = 0.0
        self._gripper_model().current_action = snapshot.extra["gripper"].copy()
        self._restore_extra(snapshot.extra)
        mujoco.mj_forward(self._model, d)
        self._sync_controllers()
        self.goal = snapshot.goal.copy()
        self.elapsed_steps = snapshot.elapsed_steps
        self.last_action = snapshot.last_action.copy()
