"""Start, wait for and stop the simulated arm (franky-sim with a task's scene and a camera).

``SimulatedArm("reaching")`` runs ``sim/real/armsim_server.py`` with the Python of
``.venv-armsim`` (franky-sim needs numpy 2; ``scripts/dev.sh armsim`` installs it), on a
loopback address of its own (``127.x.y.z``: libfranka's ports 1337 / 1338 are fixed, so
two arms need two addresses) and an HTTP port for its camera:

    with SimulatedArm("placing") as arm:
        env = sim.real.make_real_task(PLACING_REAL.name, calibration=arm.calibration,
                                      camera=arm.stream_url, operator=arm.operator)

(``PLACING_REAL`` from ``sim.catalog``.)

The scene (lines; hoop and ball) comes from the simulated tasks' layouts through the
calibration, so it lies where the real tasks' scene graphs say it does. The server uses
about one CPU core while it runs: start it only for the tests or the demo that need it.
Its process dies with this one (``PR_SET_PDEATHSIG``); ``stop()`` sends SIGTERM and then
SIGKILL after a grace period, should it hang in the physics loop.
"""

from __future__ import annotations

import ctypes
import json
import os
import random
import signal
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np

from sim.real.calibration import Calibration

REPO = Path(__file__).resolve().parents[2]
SERVER_SCRIPT = Path(__file__).with_name("armsim_server.py")
DEFAULT_CALIBRATION = Calibration(
    robot="franka",
    hostname="127.0.0.1",
    translation=(0.56, 0.0, -0.80),
    yaw_deg=0.0,
    name="simulated-arm",
)
TASK_SCENES = ("reaching", "placing")


class ArmSimError(RuntimeError):
    """The simulated arm cannot be started (not installed, port taken, crashed)."""


def armsim_python() -> Path:
    """The Python of the simulated arm's virtual environment (``ARMSIM_PYTHON`` overrides)."""
    return Path(os.environ.get("ARMSIM_PYTHON", REPO / ".venv-armsim" / "bin" / "python"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _die_with_parent() -> None:
    """In the child: get SIGKILL when the parent dies (no orphaned simulators)."""
    try:
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _box(cal: Calibration, centre, half, rgba: str, z: float) -> dict:
    c = cal.to_base(np.array([centre[0], centre[1], z]))
    return {
        "pos": [float(c[0]), float(c[1]), 0.0008],
        "size": [float(half[0]), float(half[1]), 0.0008],
        "rgba": rgba,
        "yaw": float(np.radians(cal.yaw_deg)),
    }


def task_scene(task: str, cal: Calibration) -> dict:
    """The scene of ``task`` in the robot's base frame: boxes (lines), hoop, ball, camera."""
    from sim._robosuite import TABLE_TOP_Z

    table = _box(cal, (0.0, 0.0), (0.40, 0.45), "0.82 0.74 0.62 1", TABLE_TOP_Z)
    table["pos"][2], table["size"][2] = 0.0004, 0.0004

    if task == "reaching":
        from sim.reaching import REACHING_LAYOUT as lay

        w, half = lay.line_width / 2, 0.40
        boxes = [
            table,
            _box(cal, (lay.red_x, 0.0), (w, half), "0.9 0.1 0.1 1", TABLE_TOP_Z),
            _box(cal, (lay.green_x, 0.0), (w, half), "0.1 0.75 0.2 1", TABLE_TOP_Z),
            _box(cal, (0.0, lay.blue_y), (half, w), "0.1 0.3 0.95 1", TABLE_TOP_Z),
            _box(cal, (0.0, lay.black_y), (half, w), "0.02 0.02 0.02 1", TABLE_TOP_Z),
        ]
        lookat = cal.to_base(np.array([-0.08, 0.0, 0.86]))
        camera = {"distance": 1.45, "azimuth": 90.0, "elevation": -42.0}
        scene: dict = {"boxes": boxes}
    elif task == "placing":
        from sim.placing import PLACING_LAYOUT as lay

        hc = cal.to_base(np.asarray(lay.hoop_centre))
        scene = {
            "boxes": [table],
            "hoop": {
                "centre": [float(v) for v in hc],
                "ring_radius": lay.ring_radius,
                "tube_radius": lay.tube_radius,
            },
            "ball": {"radius": lay.ball_radius, "rest": [0.2, 0.45, lay.ball_radius]},
        }
        lookat = cal.to_base(np.array([-0.06, 0.0, 1.02]))
        camera = {"distance": 1.1, "azimuth": 90.0, "elevation": -14.0}
    else:
        raise ArmSimError(f"unknown scene {task!r}; choose one of {', '.join(TASK_SCENES)}")
    camera["azimuth"] += cal.yaw_deg
    scene["camera"] = {"lookat": [float(v) for v in lookat], **camera}
    return scene


class SimulatedArm:
    """A franky-sim server with ``task``'s scene, on loopback (see the module doc).

    Parameters:
        task: "reaching" or "placing" (the scene; the robot is the same)
        hostname: the loopback address the robot answers on (random 127.x.y.z if None)
        size: (width, height) of the camera's frames
        fps: camera frames per second
        start_timeout: seconds to wait for the server to answer
    """

    def __init__(
        self,
        task: str = "reaching",
        hostname: str | None = None,
        size: tuple[int, int] = (320, 240),
        fps: float = 10.0,
        start_timeout: float = 60.0,
    ) -> None:
        if task not in TASK_SCENES:
            raise ArmSimError(f"unknown scene {task!r}; choose one of {', '.join(TASK_SCENES)}")
        self.task = task
        host = hostname or f"127.{random.randint(1, 254)}.{random.randint(0, 255)}.1"
        self.calibration = Calibration(
            robot="franka",
            hostname=host,
            translation=DEFAULT_CALIBRATION.translation,
            yaw_deg=DEFAULT_CALIBRATION.yaw_deg,
            name=f"simulated-arm-{host}",
        )
        self.size, self.fps, self.start_timeout = size, float(fps), float(start_timeout)
        self.http_port = _free_port()
        self.proc: subprocess.Popen | None = None
        self.log: list[str] = []
        self._reader: threading.Thread | None = None

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.http_port}"

    @property
    def stream_url(self) -> str:
        """The MJPEG stream of the arm's camera (what ``cv2.VideoCapture`` opens)."""
        return f"{self.base_url}/stream.mjpg"

    def start(self) -> SimulatedArm:
        """Start the server and wait until the robot and the camera answer."""
        py = armsim_python()
        if not py.exists():
            raise ArmSimError(
                f"the simulated arm's Python is missing ({py}); install it with "
                "`bash scripts/dev.sh armsim` (or set ARMSIM_PYTHON)"
            )
        scene = task_scene(self.task, self.calibration)
        cmd = [
            str(py),
            str(SERVER_SCRIPT),
            "--hostname",
            self.calibration.hostname,
            "--http-port",
            str(self.http_port),
            "--scene",
            json.dumps(scene),
            "--size",
            f"{self.size[0]}x{self.size[1]}",
            "--fps",
            str(self.fps),
        ]
        env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
        env.pop("PYTHONPATH", None)  # nothing of this project (numpy 1.26) in there
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            preexec_fn=_die_with_parent,
            cwd=str(REPO),
        )
        ready = threading.Event()

        def _read() -> None:
            assert self.proc is not None and self.proc.stdout is not None
            for line in self.proc.stdout:
                self.log.append(line.rstrip())
                del self.log[:-200]
                if line.startswith("READY"):
                    ready.set()

        self._reader = threading.Thread(target=_read, name="armsim-log", daemon=True)
        self._reader.start()
        deadline = time.monotonic() + self.start_timeout
        while not ready.wait(0.1):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                tail = "\n".join(self.log[-15:])
                self.stop()
                raise ArmSimError(f"the simulated arm did not start:\n{tail}")
        self._wait_answering(deadline)
        return self

    def _wait_answering(self, deadline: float) -> None:
        """Until the robot's TCP port accepts and the camera has a frame."""
        while True:
            try:
                with socket.create_connection((self.calibration.hostname, 1337), timeout=1):
                    pass
                with urllib.request.urlopen(f"{self.base_url}/frame.jpg", timeout=5) as r:
                    if r.status == 200 and r.read(3):
                        return
            except OSError:
                pass
            if time.monotonic() > deadline or (self.proc and self.proc.poll() is not None):
                self.stop()
                raise ArmSimError("the simulated arm started but does not answer")
            time.sleep(0.1)

    def health(self) -> dict:
        """The server's view: sim time, hand width, end effector (base frame), the ball."""
        with urllib.request.urlopen(f"{self.base_url}/health", timeout=5) as r:
            return json.loads(r.read())

    def operator(self, prompt: str = "") -> None:
        """The operator's part of a reset (Placing-Real): put the ball in the gripper."""
        req = urllib.request.Request(f"{self.base_url}/ball", method="POST", data=b"")
        with urllib.request.urlopen(req, timeout=10) as r:
            r.read()

    def frame_jpeg(self) -> bytes:
        with urllib.request.urlopen(f"{self.base_url}/frame.jpg", timeout=5) as r:
            return r.read()

    def kill(self) -> None:
        """SIGKILL at once (a crashed robot, for tests)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)

    def stop(self, grace: float = 2.0) -> None:
        """SIGTERM, then SIGKILL after ``grace`` seconds; waits for the process to end."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self._reader is not None:
            self._reader.join(timeout=2)  # EOF once the process has ended

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def __enter__(self) -> SimulatedArm:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
