"""``FrankyBackend``: a Franka arm (FR3 protocol) through ``franky-control``.

Targets are absolute Cartesian poses (the orientation the gripper had at connect time:
pointing down), sent asynchronously so that each one replaces the previous; the robot
runs them under its Cartesian impedance controller with the slow dynamics factor and the
collision thresholds of ``sim.real.safety.ROBOT_SAFETY``. The same code path drives the
simulated arm (``sim.real.armsim``), which answers the same network protocol.

libfranka reports a lost connection as a ``NetworkException`` after its own timeouts;
every call here turns franky's exceptions into ``RobotConnectionError`` / ``RobotFault``
with what to do about them, and reads are bounded by ``read_timeout`` so a dead robot
gives an error, never a hang.
"""

from __future__ import annotations

import concurrent.futures
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from sim.real.backend import ArmState, RobotConnectionError, RobotFault
from sim.real.calibration import Calibration
from sim.real.safety import ROBOT_SAFETY, RobotSafety

T = TypeVar("T")
GRIPPER_OPEN_WIDTH = 0.08
GRIPPER_SPEED = 0.05
GRASP_WIDTH = 0.04  # the ball's diameter
GRASP_FORCE = 20.0
GRASP_EPSILON = 0.01
SHOULDER_HEIGHT = 0.333  # FR3: joint 2 above the base
MAX_REACH = 0.85  # metres from the shoulder (FR3: 0.855 m)
MIN_BASE_Z = 0.02  # metres above the base plane, where the arm stands on the table


class FrankyBackend:
    """One Franka arm at ``calibration.hostname`` (see the module doc).

    Parameters:
        calibration: task frame -> base frame, and the robot's address
        safety: dynamics factor and collision thresholds set on the robot
        read_timeout: seconds a state read may take before the robot counts as lost
        gripper: whether the arm has a Franka Hand (Placing-Real needs one)
    """

    def __init__(
        self,
        calibration: Calibration,
        safety: RobotSafety = ROBOT_SAFETY,
        read_timeout: float = 2.0,
        gripper: bool = True,
    ) -> None:
        self.calibration = calibration
        self.safety = safety
        self.read_timeout = float(read_timeout)
        self.use_gripper = gripper
        self.robot: Any = None
        self.gripper: Any = None
        self._orientation: Any = None
        self._grasped = False
        self._lock = threading.RLock()
        self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="franky")
        self._lost: str | None = None

    # -- plumbing ------------------------------------------------------------------------
    def _call(self, what: str, fn: Callable[[], T], timeout: float | None = None) -> T:
        """Run one franky call, bounded in time, its errors made ours."""
        import franky

        if self._lost is not None:
            raise RobotConnectionError(self._lost)
        if self.robot is None and what != "connect":
            raise RobotConnectionError("not connected: call connect() first")
        future = self._pool.submit(fn)
        try:
            return future.result(timeout=timeout or self.read_timeout)
        except concurrent.futures.TimeoutError as exc:
            self._lost = (
                f"the robot at {self.calibration.hostname} did not answer {what} within "
                f"{timeout or self.read_timeout:.1f} s: check that it is on, in FCI mode and "
                "reachable (or that the simulated arm is running), then reconnect"
            )
            raise RobotConnectionError(self._lost) from exc
        except franky.NetworkException as exc:
            self._lost = (
                f"lost the connection to the robot at {self.calibration.hostname} during "
                f"{what} ({exc}); check the network / the simulated arm, then reconnect"
            )
            raise RobotConnectionError(self._lost) from exc
        except franky.IncompatibleVersionException as exc:
            raise RobotConnectionError(
                f"the robot at {self.calibration.hostname} speaks another libfranka "
                f"protocol version ({exc}); franky-control 2.0.0 needs an FR3"
            ) from exc
        except (franky.ControlException, franky.CommandException) as exc:
            raise RobotFault(
                f"the robot stopped during {what}: {exc}; it must be recovered"
            ) from exc
        except (franky.Exception, RuntimeError) as exc:  # e.g. its motion planner failing
            raise RobotFault(f"the robot refused {what}: {exc}") from exc

    # -- the interface -------------------------------------------------------------------
    def connect(self) -> None:
        import franky

        host = self.calibration.hostname

        def _open() -> None:
            # The simulated arm and most lab PCs run no real-time kernel; libfranka then
            # refuses to connect unless told to ignore it.
            robot = franky.Robot(host, realtime_config=franky.RealtimeConfig.Ignore)
            robot.relative_dynamics_factor = self.safety.dynamics_factor
            robot.set_collision_behavior(self.safety.torque_threshold, self.safety.force_threshold)
            if robot.has_errors:
                robot.recover_from_errors()
            self.robot = robot
            self._orientation = robot.current_cartesian_state.pose.end_effector_pose.quaternion
            if self.use_gripper:
                self.gripper = franky.Gripper(host)

        try:
            self._call("connect", _open, timeout=15.0)
        except RobotConnectionError:
            raise
        except franky.Exception as exc:
            raise RobotConnectionError(
                f"cannot connect to the robot at {host}: {exc}; check that it is on, in FCI "
                "mode and reachable (or start the simulated arm)"
            ) from exc

    def _base_position(self) -> np.ndarray:
        return np.asarray(self.robot.current_cartesian_state.pose.end_effector_pose.translation)

    def read_state(self) -> ArmState:
        def _read() -> ArmState:
            p = self.calibration.to_task(self._base_position())
            errors = str(self.robot.state.current_errors) if self.robot.has_errors else ""
            width = float(self.gripper.width) if self.gripper is not None else 0.0
            return ArmState(
                position=p,
                gripper_width=width,
                grasped=self._grasped,
                errors=errors,
                time=time.monotonic(),
            )

        return self._call("a state read", _read)

    def _motion(self, target_task: np.ndarray) -> Any:
        import franky

        base = self.calibration.to_base(np.asarray(target_task, dtype=np.float64))
        # The last line of defence under the tasks' workspace screening: a target out of
        # the arm's reach or below its base plane (the table) means a wrong calibration.
        shoulder = np.array([0.0, 0.0, SHOULDER_HEIGHT])
        if np.linalg.norm(base - shoulder) > MAX_REACH or base[2] < MIN_BASE_Z:
            raise RobotFault(
                f"target {np.round(target_task, 3).tolist()} (task frame) is "
                f"{np.round(base, 3).tolist()} in the robot's base frame: outside the arm's "
                f"reach ({MAX_REACH} m from the shoulder, above z = {MIN_BASE_Z} m); check "
                "the calibration"
            )
        return franky.CartesianMotion(
            franky.Affine(base, self._orientation), franky.ReferenceType.Absolute
        )

    def move_to(self, target: np.ndarray) -> None:
        motion = self._motion(target)
        self._call("a move", lambda: self.robot.move(motion, asynchronous=True))

    def go_to(self, target: np.ndarray, timeout: float = 10.0) -> None:
        motion = self._motion(target)

        def _go() -> None:
            self.robot.move(motion, asynchronous=True)
            if not self.robot.join_motion(timeout=timeout):
                raise TimeoutError

        try:
            self._call("a move", _go, timeout=timeout + 2.0)
        except TimeoutError as exc:
            raise RobotFault(f"the arm did not reach {target} within {timeout} s") from exc

    def hold(self) -> None:
        def _hold() -> None:
            here = self.calibration.to_task(self._base_position())
            self.robot.move(self._motion(here), asynchronous=True)

        self._call("a hold", _hold)

    def gripper_open(self) -> None:
        if self.gripper is None:
            return
        self._grasped = False
        self._call(
            "opening the gripper",
            lambda: self.gripper.move(GRIPPER_OPEN_WIDTH, GRIPPER_SPEED),
            timeout=10.0,
        )

    def gripper_close(self) -> bool:
        if self.gripper is None:
            return False
        ok = self._call(
            "a grasp",
            lambda: self.gripper.grasp(
                GRASP_WIDTH, GRIPPER_SPEED, GRASP_FORCE, GRASP_EPSILON, GRASP_EPSILON
            ),
            timeout=10.0,
        )
        self._grasped = bool(ok)
        return self._grasped

    def stop(self) -> None:
        import franky

        def _stop() -> None:
            self.robot.stop()
            # robot.stop() ends the running motion; join it so the next move is clean
            # (the stopped motion reports itself as preempted: that is the stop).
            try:
                self.robot.join_motion(timeout=1.0)
            except franky.ControlException as exc:
                if "preempted" not in str(exc):
                    raise

        self._call("a stop", _stop)

    def recover(self) -> None:
        def _recover() -> None:
            try:
                self.robot.join_motion(timeout=1.0)
            except Exception:  # noqa: BLE001 - the failed motion's own exception
                pass
            self.robot.recover_from_errors()

        self._call("recovering from errors", _recover, timeout=10.0)

    def close(self) -> None:
        with self._lock:
            if self.robot is not None and self._lost is None:
                try:
                    self._call("a stop", self.robot.stop, timeout=2.0)
                except Exception:  # noqa: BLE001 - closing: the robot may be gone already
                    pass
            self.robot = None
            self.gripper = None
            self._pool.shutdown(wait=False, cancel_futures=True)
