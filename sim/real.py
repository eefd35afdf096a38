"""Reaching-Real / Placing-Real: the interface a physical arm would implement. NOT IMPLEMENTED.

The appendix's real tasks run a Kinova/Franka-class arm under an impedance controller
(Reaching-Real: dx, dy in [-5, 5] cm; Placing-Real: dx, dy in [-4, 4] cm, dz in [-8, 8]
cm; decisions at 5 Hz). No arm is reachable from this project's machines, so no backend
exists here; this module fixes the seam so one can be added later without touching
``learners/``: a backend implements ``RealArmBackend``, and a task env built on it keeps
the contract of ``sim.base.TaskEnv`` (same state, action, scene graph as the simulated
task, whose ``scene_graph`` functions are pure and can be reused as they are).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class RealTaskLimits:
    """Per-decision displacement limits of the real tasks (metres), from the appendix."""

    max_delta_xyz: tuple[float, float, float]
    decision_hz: int = 5


REACHING_REAL_LIMITS = RealTaskLimits(max_delta_xyz=(0.05, 0.05, 0.0))
PLACING_REAL_LIMITS = RealTaskLimits(max_delta_xyz=(0.04, 0.04, 0.08))


@runtime_checkable
class RealArmBackend(Protocol):
    """What a physical arm must offer for Reaching-Real / Placing-Real (not implemented)."""

    def read_state(self) -> np.ndarray:
        """End-effector position (x, y, z) in the task frame, metres."""
        ...

    def send_delta(self, delta_xyz: np.ndarray) -> None:
        """Command an end-effector displacement (metres) to the impedance controller."""
        ...

    def gripper(self, close: bool) -> None:
        """Close (True) or open (False) the gripper."""
        ...

    def gripper_closed(self) -> bool:
        """Whether the gripper is closed (holding)."""
        ...

    def stop(self) -> None:
        """Hold the arm where it is (end of episode, emergency)."""
        ...


class RealBackendNotAvailable(NotImplementedError):
    """Raised by ``make_real_task``: no physical arm backend exists in this project."""


def make_real_task(name: str, backend: RealArmBackend | None = None) -> None:
    """Build Reaching-Real / Placing-Real on a backend: not implemented (no arm here)."""
    raise RealBackendNotAvailable(
        f"{name}: the real-robot tasks need a physical arm; implement sim.real.RealArmBackend "
        "for it and a TaskEnv on top (see this module's docstring)"
    )
