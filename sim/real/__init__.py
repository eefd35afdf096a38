"""Reaching-Real / Placing-Real on a physical arm (a Franka through franky-control).

The appendix's real tasks run an arm under an impedance controller (Reaching-Real: dx, dy
in +-5 cm; Placing-Real: dx, dy in +-4 cm, dz in +-8 cm, plus the gripper; decisions at
5 Hz) with the simulated tasks' scene graphs. Here:

- ``backend``: the interface an arm implements (``ArmBackend``: connect, read_state,
  move_to / go_to, hold, gripper_open / gripper_close, stop, recover, close) and its
  errors; ``franky_backend.FrankyBackend`` is the Franka one;
- ``calibration``: the per-robot file (task frame -> robot base: translation and yaw);
- ``safety``: scaled deltas, workspace / no-entry screening, the per-step cap, the 200 ms
  step clock, the watchdog and the robot's slow dynamics / collision thresholds, pure;
- ``tasks``: ``ReachingRealEnv`` / ``PlacingRealEnv`` (the ``sim.base.TaskEnv`` contract);
- ``camera``: clips of the arm from a camera (device index, stream URL or file);
- ``armsim``: the simulated arm for tests and demos (franky-sim in ``.venv-armsim``).

A robot is *configured* when the setting ``DUALGUIDE_ROBOT`` names a calibration file;
only then do the real tasks appear as choices (``real_tasks_available``).

None of this replaces a physical emergency stop or the robot's own safety settings.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from sim import catalog
from sim.catalog import REAL_TASK_NAMES  # the names live in the catalog
from sim.real.backend import (
    ArmBackend,
    ArmState,
    ArmStopped,
    RealArmError,
    RobotConnectionError,
    RobotFault,
)
from sim.real.calibration import Calibration, CalibrationError
from sim.real.safety import PLACING_REAL_LIMITS, REACHING_REAL_LIMITS, SafetyLimits

ROBOT_SETTING = "DUALGUIDE_ROBOT"


def configured_calibration(path: str | Path | None = None) -> Calibration | None:
    """The configured robot's calibration (``path`` or the ``DUALGUIDE_ROBOT`` setting)."""
    where = path or os.environ.get(ROBOT_SETTING, "")
    if not where:
        return None
    return Calibration.load(where)


def real_tasks_available() -> bool:
    """Whether a robot is configured, i.e. whether the real tasks may be offered."""
    return bool(os.environ.get(ROBOT_SETTING, ""))


def make_real_task(
    name: str,
    calibration: Calibration | str | Path | None = None,
    backend: ArmBackend | None = None,
    camera: Any = None,
    operator: Any = None,
    **kwargs: Any,
):
    """Build Reaching-Real / Placing-Real on a connected arm.

    Parameters:
        name: one of ``sim.catalog.REAL_TASK_NAMES``
        calibration: a ``Calibration``, a calibration file, or None for the configured robot
        backend: an ``ArmBackend`` (default: ``FrankyBackend`` on the calibration), connected
            here
        camera: a ``sim.real.camera.Camera``, a source for one (device index, URL, file),
            or None for the calibration's camera (none if it names none)
        operator: ``operator(prompt)`` for the steps a person does at reset (default: a
            console prompt; the simulated arm's ``SimulatedArm.operator`` answers itself)
        kwargs: ``max_episode_steps``, ``render_size``, ``limits``
    """
    key = name.strip().lower().replace("_", "-")
    if key not in REAL_TASK_NAMES:
        raise CalibrationError(f"unknown real task {name!r}; choose one of {REAL_TASK_NAMES}")
    if isinstance(calibration, (str, Path)):
        calibration = Calibration.load(calibration)
    if calibration is None and backend is None:
        calibration = configured_calibration()
        if calibration is None:
            raise CalibrationError(
                f"{key} needs a robot: set {ROBOT_SETTING} to its calibration file "
                "(see the README's 'A real arm'), or pass calibration= / backend="
            )
    if backend is None:
        from sim.real.franky_backend import FrankyBackend

        backend = FrankyBackend(calibration, gripper=catalog.task(key).gripper)
    source = camera if camera is not None else (calibration.camera if calibration else "")
    cam = None
    backend.connect()
    try:
        if source is not None and source != "":
            from sim.real.camera import Camera

            cam = (
                source
                if isinstance(source, Camera)
                else Camera(source, size=kwargs.get("render_size"))
            )
        return catalog.env_class(key)(backend, camera=cam, operator=operator, **kwargs)
    except BaseException:
        backend.close()
        if cam is not None:
            cam.close()
        raise


__all__ = [
    "ArmBackend",
    "ArmState",
    "ArmStopped",
    "Calibration",
    "CalibrationError",
    "PLACING_REAL_LIMITS",
    "REACHING_REAL_LIMITS",
    "REAL_TASK_NAMES",
    "RealArmError",
    "RobotConnectionError",
    "RobotFault",
    "SafetyLimits",
    "configured_calibration",
    "make_real_task",
    "real_tasks_available",
]
