"""Reaching-Real and Placing-Real: the simulated tasks' contract on a physical arm.

Same state, action and scene graph as Reaching-Sim / Placing-Sim (their layouts and their
pure scene-graph functions are reused; the task frame is their world frame), with the
appendix's real ranges: a unit action moves the target by 5 cm (Reaching-Real) or by
4 / 4 / 8 cm (Placing-Real). Every step goes through ``sim.real.safety``:

- the target is screened (workspace box, hoop no-entry zone, lead cap); a blocked action
  leaves it where it was (``info["blocked"]``);
- each step holds its action for exactly 200 ms (``StepClock``), never faster than 5 Hz;
  the observation is measured at the end of the step;
- a watchdog holds the arm when no step arrives for 1 s (``info["watchdog_holds"]``);
- a robot error (a reflex: collision, limits) ends the episode (``terminated``,
  ``info["robot_error"]``) and the arm is recovered;
- ``stop()`` (experimenter STOP, from any thread) stops the arm at once; the next step
  ends the episode (``truncated``, ``info["stopped"]``) and ``reset()`` refuses with
  ``ArmStopped`` until ``clear_stop()``.

Placing-Real's reward comes at release (a gripper command < 0 while holding): +1 when the
gripper is over the hoop (inside its inner radius, higher than its top), -1 elsewhere;
the camera, not the robot, shows where the ball went. Its reset asks the operator to put
the ball in the gripper (``operator(prompt)``; the simulated arm answers it itself) and
closes the gripper on it.

``render()`` is the camera's newest frame (resized to ``render_size``), or a schematic
top view where no camera is configured; ``snapshot()`` stores the frame with the state,
so a query's clip (``sim.clips.clip_of_snapshots``) shows what the arm did.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import cv2
import gymnasium as gym
import numpy as np

from sim import catalog
from sim.base import DEFAULT_RENDER_SIZE, TaskEnv, TaskError, check_action
from sim.real.backend import ArmBackend, ArmState, ArmStopped, RealArmError, RobotFault
from sim.real.camera import Camera, decode_jpeg, encode_jpeg
from sim.real.safety import (
    PLACING_REAL_LIMITS,
    REACHING_REAL_LIMITS,
    SafetyLimits,
    StepClock,
    Watchdog,
    screen_action,
)

Operator = Callable[[str], None]
_LIVE: weakref.WeakSet = weakref.WeakSet()  # every real-task env of this process


def stop_all() -> int:
    """Experimenter STOP for this process: stop every live real-task env's arm now.

    Envs already stopped are left alone; returns how many were stopped by this call.
    """
    envs = [env for env in list(_LIVE) if not env.stopped]
    for env in envs:
        env.stop()
    return len(envs)


def frames_of_snapshots(snapshots: list[dict], size: tuple[int, int]) -> list[np.ndarray]:
    """The camera frames stored in real-task snapshots (no connection to the robot)."""
    w, h = size
    out = []
    for snap in snapshots:
        if snap.get("frame") is not None:
            frame = decode_jpeg(snap["frame"])
            if (frame.shape[1], frame.shape[0]) != (w, h):
                frame = cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA)
        else:  # no camera: a blank frame (the clip still has the moment's length)
            frame = np.full((h, w, 3), 235, np.uint8)
        out.append(frame)
    return out


BALL_PROMPT = "Put the ball between the open gripper's fingers, then confirm."


def console_operator(prompt: str) -> None:
    """Ask the person at the robot on this process's terminal."""
    input(f"{prompt} [Enter] ")


class RealTaskEnv(TaskEnv):
    """The shared machinery of the real tasks (see the module doc)."""

    decision_hz: ClassVar[int] = 5
    limits: ClassVar[SafetyLimits]
    position_axes: ClassVar[int]  # action dimensions that move the arm (the rest: gripper)

    def __init__(
        self,
        backend: ArmBackend,
        camera: Camera | None = None,
        operator: Operator | None = None,
        max_episode_steps: int = 50,
        render_size: tuple[int, int] = DEFAULT_RENDER_SIZE,
        limits: SafetyLimits | None = None,
    ) -> None:
        super().__init__(max_episode_steps, render_size)
        self.backend = backend
        self.camera = camera
        self.operator = operator or console_operator
        if limits is not None:
            self.limits = limits
        self.clock = StepClock(self.limits.step_period)
        self.watchdog = Watchdog(self.limits.watchdog_timeout, self._watchdog_hold)
        self.target: np.ndarray | None = None
        self.arm_state: ArmState | None = None
        self._stopped = threading.Event()
        self._motion_lock = threading.Lock()  # no new target after a STOP
        self._held = False
        self._restored: dict | None = None
        self.last_action = np.zeros(self.action_space.shape)
        _LIVE.add(self)

    def _set_spaces(
        self, low: np.ndarray, high: np.ndarray, n_actions: int, names: Sequence[str]
    ) -> None:
        """A task's spaces (states in ``low..high``, actions in [-1, 1]^n) and predicates.

        Called by a task's ``__init__`` before this class's (which sizes ``last_action``).
        """
        self.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32))
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(n_actions,), dtype=np.float32)
        self.scene_graph_names = list(names)

    # -- the contract's pieces each task fills in ----------------------------------------
    def allowed(self, p: np.ndarray) -> bool:
        raise NotImplementedError

    def _state_of(self, arm: ArmState) -> np.ndarray:
        raise NotImplementedError

    def state(self) -> np.ndarray:
        """The low-level state of the latest reading (read now if there is none)."""
        if self.arm_state is None:
            self.arm_state = self.backend.read_state()
        return self._state_of(self.arm_state)

    # -- safety hooks --------------------------------------------------------------------
    def _watchdog_hold(self) -> None:
        with self._motion_lock:
            if self.stopped:
                return
            self._held = True
            self.backend.hold()

    def stop(self) -> None:
        """Experimenter STOP: stop the arm now; the episode ends at the next step.

        Safe from any thread: it takes the motion lock, so a step that is about to
        command a target either does so before the stop or not at all.
        """
        with self._motion_lock:
            self._stopped.set()
            self.watchdog.disarm()
            self.backend.stop()

    def clear_stop(self) -> None:
        """Allow motion again after ``stop()`` (the next ``reset()`` may move the arm)."""
        self._stopped.clear()

    @property
    def stopped(self) -> bool:
        return self._stopped.is_set()

    # -- episode -------------------------------------------------------------------------
    def _begin_episode(self, start: np.ndarray) -> None:
        if self.stopped:
            raise ArmStopped("the arm was stopped by the experimenter; clear_stop() first")
        self.watchdog.disarm()
        self._restored = None
        self.backend.go_to(start)
        self.target = np.asarray(start, dtype=np.float64).copy()
        self.arm_state = self.backend.read_state()
        self.elapsed_steps = 0
        self.last_action = np.zeros(self.action_space.shape)
        self.clock.reset()
        self._held = False

    def _fault(self, message: str) -> tuple[np.ndarray, float, bool, bool, dict]:
        """A robot error ends the episode; recover the arm so the next one can start."""
        self.watchdog.disarm()
        self.backend.recover()
        self.arm_state = self.backend.read_state()
        self.target = self.arm_state.position.copy()
        info = {
            "is_success": False,
            "blocked": False,
            "collision": True,
            "robot_error": message,
            "watchdog_holds": self.watchdog.fired,
        }
        return self.state(), 0.0, True, False, info

    def _move_step(
        self, a: np.ndarray
    ) -> tuple[dict, ArmState] | tuple[np.ndarray, float, bool, bool, dict]:
        """Screen and command one step's motion; wait out its 200 ms; read the arm."""
        self.clock.begin()
        if self.watchdog.error is not None:
            err, self.watchdog.error = self.watchdog.error, None
            raise RealArmError(f"the watchdog could not hold the arm: {err}") from err
        now = self.backend.read_state()
        if now.errors:
            return self._fault(now.errors)
        if self._held or self.target is None:
            self.target, self._held = now.position.copy(), False
        scr = screen_action(self.target, now.position, a, self.limits, self.allowed)
        try:
            with self._motion_lock:
                if self.stopped:  # STOP came during this step: command nothing more
                    return self._stopped_step()
                if not scr.blocked:
                    self.target = scr.target
                    self.backend.move_to(self.target)
            self.watchdog.feed()
            self.clock.end()
            self.arm_state = self.backend.read_state()
        except RobotFault as exc:
            return self._fault(str(exc))
        if self.arm_state.errors:
            return self._fault(self.arm_state.errors)
        info = {
            "is_success": False,
            "blocked": scr.blocked,
            "capped": scr.capped,
            "collision": False,
            "watchdog_holds": self.watchdog.fired,
        }
        return info, self.arm_state

    def step(self, action: Any):
        if self.stopped:
            check_action(self.action_space, action)
            return self._stopped_step()
        return self._act(self._next_decision(action))

    def _act(self, a: np.ndarray):
        """One decision ``a`` (checked and counted) on the arm: the task's ``step`` result."""
        raise NotImplementedError

    def _stopped_step(self):
        info = {
            "is_success": False,
            "blocked": False,
            "collision": False,
            "stopped": True,
            "watchdog_holds": self.watchdog.fired,
        }
        return self.state(), 0.0, False, True, info

    # -- rendering and moments -----------------------------------------------------------
    def render(self) -> np.ndarray:
        if self._restored is not None:
            return self._frame_of(self._restored)
        if self.camera is not None:
            frame = self.camera.latest(timeout=2.0)
            if frame is not None:
                return self._fit(frame)
        return self._schematic(self.state())

    def _fit(self, frame: np.ndarray) -> np.ndarray:
        w, h = self.render_size
        if (frame.shape[1], frame.shape[0]) != (w, h):
            frame = cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA)
        return frame

    def _frame_of(self, snap: dict) -> np.ndarray:
        if snap.get("frame") is not None:
            return self._fit(decode_jpeg(snap["frame"]))
        return self._schematic(np.asarray(snap["state"]))

    def _schematic(self, state: np.ndarray) -> np.ndarray:
        """A top view of the workspace with the end effector (no camera configured)."""
        w, h = self.render_size
        img = np.full((h, w, 3), 235, np.uint8)
        lo, hi = self._view_box()
        u = int((state[0] - lo[0]) / (hi[0] - lo[0]) * (w - 1))
        v = int((hi[1] - state[1]) / (hi[1] - lo[1]) * (h - 1))
        cv2.circle(img, (u, v), max(3, w // 40), (40, 40, 40), -1)
        return img

    def _view_box(self) -> tuple[np.ndarray, np.ndarray]:
        lo = self.observation_space.low[:2].astype(np.float64)
        hi = self.observation_space.high[:2].astype(np.float64)
        return lo, hi

    @property
    def step_size(self) -> np.ndarray:
        """Metres a unit action moves the target, per position axis (the goal seeker's)."""
        return np.asarray(self.limits.max_delta[: self.position_axes], dtype=np.float64)

    def snapshot(self) -> dict[str, Any]:
        """The present state and the camera's frame of it (JPEG), picklable."""
        frame = None
        if self.camera is not None:
            f = self.camera.latest(timeout=2.0)
            frame = encode_jpeg(self._fit(f)) if f is not None else None
        arm = self.arm_state
        return {
            "state": self.state().copy(),
            "frame": frame,
            "time": arm.time if arm is not None else 0.0,
            "elapsed_steps": self.elapsed_steps,
        }

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Show a stored moment: ``render()`` returns its frame (the arm does not move)."""
        self._restored = snapshot

    def place(self, position: np.ndarray | list[float]) -> np.ndarray:
        p = self._placement(np.asarray(position, dtype=np.float64).reshape(-1))
        if not self.allowed(p):
            raise TaskError(f"place(): {position} is outside the task's workspace")
        self._begin_episode(p)
        return self.state()

    def _placement(self, p: np.ndarray) -> np.ndarray:
        return p

    def close(self) -> None:
        self.watchdog.close()
        try:
            self.backend.close()
        finally:
            if self.camera is not None:
                self.camera.close()


class ReachingRealEnv(RealTaskEnv):
    """Reaching-Real: Reaching-Sim's MDP on an arm, dx, dy of a unit action = 5 cm."""

    name = catalog.REACHING_REAL.name
    limits = REACHING_REAL_LIMITS
    position_axes = 2  # (dx, dy)

    def __init__(self, backend: ArmBackend, **kwargs: Any) -> None:
        from sim._robosuite import TABLE_TOP_Z
        from sim.reaching import EEF_HEIGHT, REACHING_LAYOUT, REACHING_SCENE_GRAPH_NAMES

        self.layout = REACHING_LAYOUT
        self.height = TABLE_TOP_Z + EEF_HEIGHT
        lo = np.asarray(self.layout.workspace_low) - 0.05
        hi = np.asarray(self.layout.workspace_high) + 0.05
        self._set_spaces(lo, hi, 2, REACHING_SCENE_GRAPH_NAMES)
        super().__init__(backend, **kwargs)

    def allowed(self, p: np.ndarray) -> bool:
        return self.layout.in_workspace(p[:2])

    def _state_of(self, arm: ArmState) -> np.ndarray:
        return arm.position[:2].astype(np.float32)

    def _placement(self, p: np.ndarray) -> np.ndarray:
        if p.shape[0] != 2:
            raise TaskError(f"place() takes (x, y), got {p}")
        return np.array([p[0], p[1], self.height])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        x = self.np_random.uniform(self.layout.red_x, self.layout.green_x)
        y = self.np_random.uniform(*self.layout.start_y)
        self._begin_episode(np.array([x, y, self.height]))
        return self.state(), {"is_success": False}

    def _act(self, a: np.ndarray):
        out = self._move_step(np.array([a[0], a[1], 0.0]))
        if len(out) == 5:
            return out
        info, _ = out
        s = self.state()
        success = self.layout.in_target(s)
        info["is_success"] = success
        return s, float(success), success, self._truncated(success), info

    def scene_graph(self, state: np.ndarray | None = None, action: np.ndarray | None = None):
        """Table 2's 4 predicates (the function Reaching-Sim uses)."""
        from sim.reaching import reaching_scene_graph

        return reaching_scene_graph(self.state() if state is None else state, self.layout)


class PlacingRealEnv(RealTaskEnv):
    """Placing-Real: Placing-Sim's MDP on an arm, a unit action = 4 / 4 / 8 cm."""

    name = catalog.PLACING_REAL.name
    limits = PLACING_REAL_LIMITS
    position_axes = 3  # (dx, dy, dz); the fourth dimension is the gripper

    def __init__(self, backend: ArmBackend, **kwargs: Any) -> None:
        from sim.placing import PLACING_LAYOUT, PLACING_SCENE_GRAPH_NAMES

        self.layout = PLACING_LAYOUT
        lo = np.asarray([*self.layout.workspace_low, -1.0]) - [0.05, 0.05, 0.05, 0.0]
        hi = np.asarray([*self.layout.workspace_high, 1.0]) + [0.05, 0.05, 0.05, 0.0]
        self._set_spaces(lo, hi, 4, PLACING_SCENE_GRAPH_NAMES)
        super().__init__(backend, **kwargs)

    def allowed(self, p: np.ndarray) -> bool:
        return self.layout.allowed(p[:3])

    def _state_of(self, arm: ArmState) -> np.ndarray:
        return np.array([*arm.position[:3], 1.0 if arm.grasped else -1.0], dtype=np.float32)

    def over_hoop(self, p: np.ndarray) -> bool:
        """Whether a release at ``p`` drops the ball through the ring."""
        hx, hy, _ = self.layout.hoop_centre
        inside = float(np.hypot(p[0] - hx, p[1] - hy)) < self.layout.inner_radius
        return bool(inside and p[2] > self.layout.hoop_top)

    def _placement(self, p: np.ndarray) -> np.ndarray:
        if p.shape[0] != 3:
            raise TaskError(f"place() takes (x, y, z), got {p}")
        return p

    def _begin_episode(self, start: np.ndarray) -> None:
        super()._begin_episode(start)
        if not self.arm_state.grasped:
            self.backend.gripper_open()
            self.operator(BALL_PROMPT)
            if not self.backend.gripper_close():
                self.backend.gripper_open()
                raise RealArmError(
                    "the gripper closed on nothing: put the ball between the fingers and reset"
                )
            self.arm_state = self.backend.read_state()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._begin_episode(self.layout.draw_start(self.np_random))
        return self.state(), {"is_success": False}

    def _act(self, a: np.ndarray):
        holding = self.arm_state is not None and self.arm_state.grasped
        if holding and a[3] < 0.0:
            return self._release()
        out = self._move_step(a[:3])
        if len(out) == 5:
            return out
        info, _ = out
        return self.state(), 0.0, False, self._truncated(False), info

    def _release(self):
        """Open the gripper; the reward is decided by where the gripper is."""
        self.clock.begin()
        self.watchdog.disarm()
        at = self.backend.read_state().position
        through = self.over_hoop(at)
        self.backend.gripper_open()
        self.arm_state = self.backend.read_state()
        info = {
            "is_success": through,
            "blocked": False,
            "collision": False,
            "released": True,
            "release_position": at.copy(),
            "watchdog_holds": self.watchdog.fired,
        }
        return self.state(), 1.0 if through else -1.0, True, False, info

    def scene_graph(self, state: np.ndarray | None = None, action: np.ndarray | None = None):
        """Table 3's 6 predicates (the function Placing-Sim uses)."""
        from sim.placing import placing_scene_graph

        return placing_scene_graph(self.state() if state is None else state, self.layout)
