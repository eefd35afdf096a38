"""Per-robot calibration: where the task frame lies in the robot's base frame.

The real tasks reuse the simulated tasks' layouts (lines, hoop, workspace boxes) in the
task frame, so the scene-graph functions apply unchanged; a calibration says where that
frame sits for one robot: ``p_base = Rz(yaw) @ p_task + translation``. It is a small JSON
file per robot, e.g. ``robots/franka-lab1.json``::

    {"robot": "franka", "hostname": "172.16.0.2", "translation": [0.56, 0.0, -0.80],
     "yaw_deg": 0.0, "camera": "0"}

Measure it by jogging the gripper to the table centre (the task frame's origin is the
table centre at the table-top height 0.80 m) and reading the robot's end-effector
position: the translation is that position minus (0, 0, 0.80) rotated by the yaw; the
yaw is the angle of the robot's x axis to the task's +x (the side away from the robot).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sim.base import TaskError


class CalibrationError(TaskError):
    """A calibration file that cannot be used (missing, malformed, unknown robot)."""


ROBOT_KINDS = ("franka",)


@dataclass(frozen=True)
class Calibration:
    """The transform task frame -> robot base frame, and how to reach the robot.

    Attributes:
        robot: the backend kind ("franka")
        hostname: the robot's control address (FCI for a Franka)
        translation: the task frame's origin in the base frame, metres
        yaw_deg: rotation about the vertical axis from the task frame to the base frame
        camera: the camera source for clips ("0" a device index, a stream URL or a file);
            "" for none
        name: a label for this robot (the study server's lease key)
    """

    robot: str = "franka"
    hostname: str = "127.0.0.1"
    translation: tuple[float, float, float] = (0.56, 0.0, -0.80)
    yaw_deg: float = 0.0
    camera: str = ""
    name: str = "arm"

    def __post_init__(self) -> None:
        if self.robot not in ROBOT_KINDS:
            raise CalibrationError(
                f"unknown robot kind {self.robot!r}; this project has backends for "
                f"{', '.join(ROBOT_KINDS)}"
            )
        t = tuple(float(v) for v in self.translation)
        if len(t) != 3 or not all(math.isfinite(v) for v in t):
            raise CalibrationError(f"translation must be 3 finite numbers, got {self.translation}")
        object.__setattr__(self, "translation", t)
        if not math.isfinite(float(self.yaw_deg)):
            raise CalibrationError(f"yaw_deg must be finite, got {self.yaw_deg}")

    @property
    def rotation(self) -> np.ndarray:
        """Rz(yaw): task-frame directions in the base frame."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_base(self, p_task: np.ndarray) -> np.ndarray:
        """A task-frame point in the robot's base frame."""
        return self.rotation @ np.asarray(p_task, dtype=np.float64) + np.asarray(self.translation)

    def to_task(self, p_base: np.ndarray) -> np.ndarray:
        """A base-frame point in the task frame."""
        return self.rotation.T @ (np.asarray(p_base, dtype=np.float64) - self.translation)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(asdict(self), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration file; raises ``CalibrationError`` saying what is wrong."""
        path = Path(path)
        try:
            raw = json.loads(path.read_text())
        except FileNotFoundError as exc:
            raise CalibrationError(f"no calibration file at {path}") from exc
        except json.JSONDecodeError as exc:
            raise CalibrationError(f"{path} is not JSON: {exc}") from exc
        if not isinstance(raw, dict):
            raise CalibrationError(f"{path} must hold a JSON object")
        known = set(cls.__dataclass_fields__)
        unknown = set(raw) - known
        if unknown:
            raise CalibrationError(
                f"{path}: unknown keys {sorted(unknown)}; known are {sorted(known)}"
            )
        try:
            return cls(**raw)
        except TypeError as exc:
            raise CalibrationError(f"{path}: {exc}") from exc
