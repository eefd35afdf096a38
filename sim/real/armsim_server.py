"""The simulated arm: franky-sim's MuJoCo FR3 with a task's scene and an MJPEG camera.

For tests and demos of Reaching-Real / Placing-Real without a robot. Runs in its own
virtual environment (``.venv-armsim``: franky-sim needs numpy 2 and pinocchio, the
project is held at numpy 1.26), so it imports nothing of this project: the scene comes
as JSON on the command line, already in the robot's base frame (``sim.real.armsim``
writes it from the tasks' layouts and the calibration).

It answers the libfranka protocol (TCP 1337 / 1338 and UDP) on ``--hostname`` and serves
on ``127.0.0.1:--http-port``:

- ``GET /health``: JSON (sim time, hand width, ball position, whether the ball is held);
- ``GET /frame.jpg``: the newest camera frame; ``GET /stream.mjpg``: an MJPEG stream;
- ``POST /ball``: the operator's part of Placing-Real's reset: the ball is put between
  the fingers (and held there until the gripper has closed on it).

The ball never collides with the robot (only with the hoop and the table), so the
fingers close to the grasp width on it; it is welded to the hand while the hand is
narrower than ``HOLD_WIDTH`` and falls when the gripper opens.

Prints ``READY <json>`` on stdout once both servers listen; SIGTERM ends it (the
launcher sends SIGKILL after a grace period should it hang).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import threading
import time
import xml.etree.ElementTree as ET
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import mujoco
import numpy as np
from franky_sim import SimulationServer
from franky_sim.mujoco_simulator import MujocoSimulator
from PIL import Image

TCP_OFFSET = 0.1034  # metres from the hand's frame to the fingertip centre (Franka Hand)
HOLD_WIDTH = 0.05  # metres: the hand holds the ball while it is narrower than this
BOUNDARY = b"armsimframe"


def build_scene(sim: MujocoSimulator, scene: dict) -> None:
    """Add the task's table lines, hoop and ball to franky-sim's scene (base frame)."""
    root = sim.scene
    quality = root.find("visual/quality")
    if quality is not None:  # shadows and multisampling off: 30-40 ms renders, not 100+
        quality.set("shadowsize", "0")
        quality.set("offsamples", "0")
    for light in root.iter("light"):
        light.set("castshadow", "false")
    headlight = root.find("visual/headlight")
    if headlight is not None:  # franky-sim's scene is dim without its shadows
        headlight.set("diffuse", "0.6 0.6 0.6")
        headlight.set("ambient", "0.3 0.3 0.3")
    world = sim.worldbody
    ground = world.find("geom[@name='ground']")
    ground.set("contype", "3")
    ground.set("conaffinity", "3")
    for i, box in enumerate(scene.get("boxes", [])):
        ET.SubElement(
            world,
            "geom",
            name=f"mark{i}",
            type="box",
            pos=" ".join(map(str, box["pos"])),
            size=" ".join(map(str, box["size"])),
            euler=f"0 0 {box.get('yaw', 0.0)}",
            rgba=box["rgba"],
            contype="0",
            conaffinity="0",
        )
    hoop = scene.get("hoop")
    if hoop:
        body = ET.SubElement(world, "body", name="hoop", pos=" ".join(map(str, hoop["centre"])))
        n, r = 16, hoop["ring_radius"]
        pts = [(r * np.cos(2 * np.pi * i / n), r * np.sin(2 * np.pi * i / n)) for i in range(n + 1)]
        for i in range(n):
            (x1, y1), (x2, y2) = pts[i], pts[i + 1]
            ET.SubElement(
                body,
                "geom",
                name=f"hoop_ring{i}",
                type="capsule",
                size=str(hoop["tube_radius"]),
                fromto=f"{x1} {y1} 0 {x2} {y2} 0",
                rgba="0.95 0.45 0.05 1",
                contype="3",
                conaffinity="3",
            )
        h = hoop["centre"][2]
        px = r + hoop["tube_radius"] + 0.01
        ET.SubElement(
            body,
            "geom",
            name="hoop_post",
            type="cylinder",
            size=f"0.008 {h / 2}",
            pos=f"{px} 0 {-h / 2}",
            rgba="0.3 0.3 0.3 1",
            contype="3",
            conaffinity="3",
        )
    ball = scene.get("ball")
    if ball:
        body = ET.SubElement(world, "body", name="ball", pos=" ".join(map(str, ball["rest"])))
        ET.SubElement(body, "freejoint", name="ball_joint")
        ET.SubElement(
            body,
            "geom",
            name="ball_geom",
            type="sphere",
            size=str(ball["radius"]),
            mass="0.05",
            rgba="0.95 0.85 0.1 1",
            contype="2",
            conaffinity="2",
        )
        eq = sim.scene.find("equality")
        ET.SubElement(eq, "weld", name="grasp", body1="ball", body2="robot0_hand", active="false")


class Arm:
    """The running simulation: the ball's grasp logic, frames and the shared state."""

    def __init__(self, sim: MujocoSimulator, robot, scene: dict, size: tuple[int, int]):
        self.sim, self.robot, self.scene = sim, robot, scene
        self.lock = threading.Lock()
        self.frame_jpeg: bytes | None = None
        self.frame_stamp = 0.0
        self.demand = 0.0  # when a client last asked for frames: renders only then
        self.frame_cond = threading.Condition()
        self.place_ball = threading.Event()
        self.holding = False
        self.fresh_place = False
        self.size = size
        m = sim.model
        self.hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot0_hand")
        self.has_ball = "ball" in scene
        if self.has_ball:
            self.ball_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "ball_joint")
            self.ball_qpos, self.ball_dof = int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid])
            self.grasp_eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp")
            self.tip_offset = float(scene["ball"].get("tip_offset", TCP_OFFSET))
        self.ticks = 0

    def after_step(self, _sim) -> None:
        """Physics-thread hook: the operator's ball placement and the grasp weld."""
        self.ticks += 1
        if not self.has_ball or self.ticks % 5:
            return
        d = self.sim.data
        width = self.robot.hand_width
        if self.place_ball.is_set():
            self.place_ball.clear()
            rot = d.xmat[self.hand].reshape(3, 3)
            tip = d.xpos[self.hand] + rot @ np.array([0.0, 0.0, self.tip_offset])
            d.qpos[self.ball_qpos : self.ball_qpos + 3] = tip
            d.qpos[self.ball_qpos + 3 : self.ball_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
            d.qvel[self.ball_dof : self.ball_dof + 6] = 0.0
            # welded at the present relative pose: the "operator" holds it there
            self._weld_here()
            self.holding = True
            self.fresh_place = True
            return
        if self.holding and width > HOLD_WIDTH and not self.fresh_place:
            d.eq_active[self.grasp_eq] = 0
            self.holding = False
        if self.fresh_place and width < HOLD_WIDTH:
            self.fresh_place = False  # the gripper has closed on it: now it is held

    def _weld_here(self) -> None:
        """Weld the ball to the hand at their present relative pose."""
        m, d = self.sim.model, self.sim.data
        mujoco.mj_kinematics(m, d)
        rot_h = d.xmat[self.hand].reshape(3, 3)
        ball_p = d.xpos[self.ball_body]
        # relpose of body2 (hand) in body1 (ball) frame; the ball's frame is upright
        m.eq_data[self.grasp_eq, 0:3] = 0.0
        m.eq_data[self.grasp_eq, 3:6] = d.xpos[self.hand] - ball_p
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot_h.reshape(-1))
        m.eq_data[self.grasp_eq, 6:10] = quat
        m.eq_data[self.grasp_eq, 10] = 1.0
        d.eq_active[self.grasp_eq] = 1

    def health(self) -> dict:
        d = self.sim.data
        rot = d.xmat[self.hand].reshape(3, 3)
        tcp = d.xpos[self.hand] + rot @ np.array([0.0, 0.0, TCP_OFFSET])
        out = {
            "time": float(d.time),
            "hand_width": float(self.robot.hand_width),
            "tcp": [float(v) for v in tcp],  # the end effector (base frame), as franky's
        }
        if self.has_ball:
            out["ball"] = [float(v) for v in d.xpos[self.ball_body]]
            out["holding"] = bool(self.holding)
        return out

    def render_loop(self, fps: float) -> None:
        """Camera thread: copy the physics state into its own MjData and render it."""
        m = self.sim.model
        data = mujoco.MjData(m)
        w, h = self.size
        renderer = mujoco.Renderer(m, height=h, width=w)
        cam = mujoco.MjvCamera()
        c = self.scene["camera"]
        cam.lookat[:] = c["lookat"]
        cam.distance, cam.azimuth, cam.elevation = c["distance"], c["azimuth"], c["elevation"]
        period = 1.0 / fps
        while True:
            t0 = time.monotonic()
            if t0 - self.demand > 2.0:  # nobody watching: leave the CPU to the physics
                time.sleep(0.02)
                continue
            src = self.sim.data
            data.qpos[:] = src.qpos
            data.time = src.time
            mujoco.mj_kinematics(m, data)
            renderer.update_scene(data, camera=cam)
            rgb = renderer.render()
            buf = io.BytesIO()
            Image.fromarray(rgb).save(buf, format="JPEG", quality=80)
            with self.frame_cond:
                self.frame_jpeg, self.frame_stamp = buf.getvalue(), t0
                self.frame_cond.notify_all()
            time.sleep(max(0.0, period - (time.monotonic() - t0)))


def make_handler(arm: Arm):
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:  # quiet
            pass

        def _send(self, code: int, body: bytes, ctype: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self) -> None:
            if self.path == "/health":
                self._send(200, json.dumps(arm.health()).encode(), "application/json")
            elif self.path == "/frame.jpg":
                asked = time.monotonic()
                arm.demand = asked
                with arm.frame_cond:  # a frame rendered after the request
                    arm.frame_cond.wait_for(lambda: arm.frame_stamp >= asked, timeout=5)
                    jpeg = arm.frame_jpeg
                self._send(200, jpeg or b"", "image/jpeg")
            elif self.path == "/stream.mjpg":
                self.send_response(200)
                self.send_header(
                    "Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY.decode()}"
                )
                self.end_headers()
                last = None
                try:
                    while True:
                        arm.demand = time.monotonic()
                        with arm.frame_cond:
                            arm.frame_cond.wait_for(
                                lambda seen=last: arm.frame_jpeg is not seen, timeout=5
                            )
                            jpeg = arm.frame_jpeg
                        if jpeg is None or jpeg is last:
                            continue
                        last = jpeg
                        self.wfile.write(
                            b"--"
                            + BOUNDARY
                            + b"\r\nContent-Type: image/jpeg\r\n"
                            + f"Content-Length: {len(jpeg)}\r\n\r\n".encode()
                            + jpeg
                            + b"\r\n"
                        )
                except (BrokenPipeError, ConnectionResetError):
                    return
            else:
                self._send(404, b"not found", "text/plain")

        def do_POST(self) -> None:
            if self.path == "/ball" and arm.has_ball:
                arm.place_ball.set()
                deadline = time.monotonic() + 5
                while arm.place_ball.is_set() and time.monotonic() < deadline:
                    time.sleep(0.005)
                self._send(200, json.dumps(arm.health()).encode(), "application/json")
            else:
                self._send(404, b"no ball in this scene", "text/plain")

    return Handler


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hostname", default="127.0.0.1")
    parser.add_argument("--http-port", type=int, required=True)
    parser.add_argument("--scene", required=True, help="the scene as JSON (base frame)")
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--fps", type=float, default=10.0)
    args = parser.parse_args()
    scene = json.loads(args.scene)
    w, h = (int(v) for v in args.size.lower().split("x"))

    sim = MujocoSimulator(enable_visualization=False)
    robot = sim.add_robot()
    build_scene(sim, scene)
    with sim:
        server = SimulationServer(sim, hostname_candidates=[args.hostname])
        server.init()  # binds 1337/1338 on the hostname, starts the physics
        arm = Arm(sim, robot, scene, (w, h))
        sim.register_post_step_callback(arm.after_step)
        http = ThreadingHTTPServer(("127.0.0.1", args.http_port), make_handler(arm))
        http.daemon_threads = True
        threading.Thread(target=http.serve_forever, daemon=True).start()
        threading.Thread(target=arm.render_loop, args=(args.fps,), daemon=True).start()
        print("READY " + json.dumps({"hostname": args.hostname, "http_port": args.http_port}))
        sys.stdout.flush()
        server.run_forever()


if __name__ == "__main__":
    main()
