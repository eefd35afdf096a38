"""What a physical arm offers the real tasks: the backend interface and its errors.

A backend speaks to one arm in the *task frame* (the simulated tasks' world frame: the
table centre at the origin, metres), converting to its robot's base frame through the
robot's ``Calibration``. It is deliberately small so that another arm (a UR through
``ur_rtde``, a Kinova through ``kortex_api``) is one more class: ``sim.real.franky_backend``
is the Franka one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


class RealArmError(RuntimeError):
    """Base class of the errors a real arm reports."""


class RobotConnectionError(RealArmError):
    """The robot (or the simulated arm) cannot be reached or stopped answering."""


class RobotFault(RealArmError):
    """The robot stopped itself (a reflex: collision, joint limit, ...); ``recover()`` it."""


class ArmStopped(RealArmError):
    """The arm was stopped (experimenter STOP); nothing moves until the next reset."""


@dataclass(frozen=True)
class ArmState:
    """One reading of the arm.

    Attributes:
        position: end-effector (x, y, z) in the task frame, metres
        gripper_width: distance between the fingers, metres
        grasped: whether the gripper holds an object (its last grasp succeeded)
        errors: the robot's active errors ("" when none)
        time: when it was read (``time.monotonic()`` of this process), seconds
    """

    position: np.ndarray
    gripper_width: float
    grasped: bool
    errors: str = ""
    time: float = 0.0
    extra: dict = field(default_factory=dict)


@runtime_checkable
class ArmBackend(Protocol):
    """One arm, in task-frame metres. Targets replace each other (no queue of motions)."""

    def connect(self) -> None:
        """Open the connection and set slow dynamics and collision thresholds."""
        ...

    def read_state(self) -> ArmState:
        """The present state; raises ``RobotConnectionError`` if the arm does not answer."""
        ...

    def move_to(self, target: np.ndarray) -> None:
        """Start moving the end effector to ``target`` (x, y, z), replacing any target."""
        ...

    def go_to(self, target: np.ndarray, timeout: float = 10.0) -> None:
        """Move to ``target`` and wait until it is reached (resets, ``place``)."""
        ...

    def hold(self) -> None:
        """Hold the end effector where it is now (the watchdog's action)."""
        ...

    def gripper_open(self) -> None:
        """Open the gripper fully (waits until it has opened)."""
        ...

    def gripper_close(self) -> bool:
        """Close the gripper on an object; returns whether it grasped one."""
        ...

    def stop(self) -> None:
        """Stop any motion now (experimenter STOP)."""
        ...

    def recover(self) -> None:
        """Clear the robot's errors after a reflex so it can move again."""
        ...

    def close(self) -> None:
        """Stop and release the connection."""
        ...
