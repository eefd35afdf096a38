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
import os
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

from sim.base import DEFAULT_RENDER_SIZE, TaskEnv, TaskError, check_rules  # noqa: E402
from sim.mujoco_frames import FreeCamera, MujocoFrames, simplify_visual_meshes  # noqa: E402

TABLE_TOP_Z = 0.8
"""World height of the table surface (robosuite's TableArena with offset (0, 0, 0.8))."""
CONTROL_FREQ = 5
STEP_SIZE = 0.025
"""Metres per decision for a unit action of the arm tasks (12.5 cm/s at 5 Hz)."""
AUTHORS_STEP_SIZE = 0.01
"""Metres per decision for a unit action under the authors' rules: their arm's mean speed
(robosuite's OSC_POSITION at control_freq 20, kp 150: about 1.1 cm per 50 ms decision at
full speed, from 0.46 cm at rest; see ``sim.reaching``)."""
APPENDIX_HORIZON = 50
"""Decisions per episode under the appendix rules (10 s at 5 Hz)."""
AUTHORS_HORIZON = 1000
"""Decisions per episode under the authors' rules (their robosuite fork's horizon)."""


def bounded_random_walk(
    rng: np.random.Generator, start: np.ndarray, steps: int, scale: float, keep: Any
) -> np.ndarray:
    """The authors' start noise: ``steps`` moves of up to ``scale`` per axis (uniform), each
    kept only where ``keep(point)`` holds (their start steps go through their env's bounds)."""
    p = np.asarray(start, dtype=float).copy()
    for d in rng.uniform(-1.0, 1.0, size=(steps, p.size)) * scale:
        if keep(p + d):
            p = p + d
    return p


@dataclass(frozen=True)
class RobotPhysics:
    """How the arm is simulated: physics timestep, OSC stiffness, substeps per OSC update."""

    physics_timestep: float = 0.004
    controller_kp: float = 600.0
    control_every: int = 4


FAST_PHYSICS = RobotPhysics()
"""This project's settings (see the module doc): 8x fewer OSC updates per decision."""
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


class RobotTaskEnv(TaskEnv):
    """Base of the robosuite-backed gym envs: goal tracking, teleporting, rendering, moments.

    Parameters (the same for every arm task):
        max_episode_steps: horizon in decisions (None: 50 = 10 s at 5 Hz under the
            appendix rules, ``AUTHORS_HORIZON`` under the authors')
        render_size: (width, height) of ``render()`` frames
        step_size: metres per decision for a unit action
        physics: how the arm is simulated (``FAST_PHYSICS`` by default)
        rules: ``appendix`` or ``authors`` (what each changes: the task module's doc)
        scene_graph: ``appendix`` or ``authors`` (the task module's doc)

    A subclass names its robosuite task (``task_class``) and sets up its spaces after
    ``super().__init__``.
    """

    decision_hz = CONTROL_FREQ
    camera: FreeCamera
    renders_beside_python = True
    task_class: type[TabletopTask]

    def __init__(
        self,
        max_episode_steps: int | None = None,
        render_size: tuple[int, int] = DEFAULT_RENDER_SIZE,
        step_size: float = STEP_SIZE,
        physics: RobotPhysics = FAST_PHYSICS,
        rules: str = "appendix",
        scene_graph: str = "appendix",
    ) -> None:
        self.rules, self.scene_graph_kind = check_rules(rules, scene_graph)
        if max_episode_steps is None:
            max_episode_steps = AUTHORS_HORIZON if rules == "authors" else APPENDIX_HORIZON
        self.step_size = float(step_size)
        task = self.task_class(physics)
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
        self._meshes_cell: float | None = None  # the cell the visual meshes are coarsened to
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
            self.prepare_frames()
            self._frames = MujocoFrames(self._model, self.render_size, self.camera)
        return self._frames.render(self._data)

    def prepare_frames(self) -> None:
        """The first frame's work that needs no GL context, done now: the visual meshes
        coarsened for the offscreen renderer (``simplify_visual_meshes``, 0.04-0.07 s of
        NumPy for the Panda scenes on the 2-core machine). Idempotent; physics untouched
        (only meshes no colliding geom uses). ``sim.registry.prebuild`` calls it, so that a
        forked trial worker's first clip does not pay it."""
        # ~2 pixels per cell at the scene's scale: 6 mm at 320 px wide, 3 mm at 640.
        cell = 0.006 * 320 / self.render_size[0]
        if self._meshes_cell is None:
            simplify_visual_meshes(self._model, cell)
            self._meshes_cell = cell
        elif self._meshes_cell != cell:  # (render_size is fixed when the env is built)
            raise RuntimeError(f"meshes coarsened for {self._meshes_cell} m, not {cell} m")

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

    # -- exact copies (look-ahead branches) ---------------------------------------------
    def exact_state(self) -> dict[str, Any]:
        """What the next steps depend on beyond :meth:`snapshot`, for another env of the task.

        A restored snapshot replays the same picture, but not bit for bit the same motion:
        MuJoCo's solver warm start and robosuite's controllers (the null-space posture
        target, the goal orientation) are not in it. This holds MuJoCo's whole integration
        state (``mj_getState``) and the plain values (arrays, numbers, flags) of this env,
        its robosuite task, robot, controllers and grippers. :meth:`load_exact_state`, after
        :meth:`restore` of the snapshot taken with it, makes another env of the same task
        step exactly as this one would (``tests/sim/test_sim_exact_state.py``).
        """
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mujoco.mj_stateSize(self._model, spec))
        mujoco.mj_getState(self._model, self._data, physics, spec)
        return {"physics": physics, "values": [_plain_values(o) for o in self._stateful()]}

    def load_exact_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`exact_state` (call it after restoring the snapshot)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        mujoco.mj_setState(self._model, self._data, state["physics"], spec)
        mujoco.mj_forward(self._model, self._data)
        for obj, values in zip(self._stateful(), state["values"], strict=True):
            for name, value in values.items():
                setattr(obj, name, value.copy() if isinstance(value, np.ndarray) else value)

    def _stateful(self) -> list[Any]:
        robot = self.task.robots[0]
        controller = robot.composite_controller
        return [
            self,
            self.task,
            robot,
            controller,
            *controller.part_controllers.values(),
            *robot.gripper.values(),
        ]


# attributes that describe how an env draws, not where it is: never copied between envs
_NOT_STATE = frozenset({"_meshes_cell", "_np_random_seeded"})


def _plain_values(obj: Any) -> dict[str, Any]:
    """Copies of an object's array, number, flag and None attributes."""
    out: dict[str, Any] = {}
    for name, value in vars(obj).items():
        if name in _NOT_STATE:
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
        elif value is None or isinstance(value, bool | int | float | np.generic):
            out[name] = value
    return out
