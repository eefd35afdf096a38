"""Reaching-Real against the simulated arm: franky-control -> libfranka protocol -> franky-sim.

One simulator start for the module (it uses about one core); every motion goes through
the real driver's code path, nothing is mocked.
"""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from sim.clips import clip_of_snapshots, encode_mp4
from sim.reaching import REACHING_LAYOUT, reaching_scene_graph
from sim.real import ArmStopped, make_real_task
from sim.real.armsim import SimulatedArm
from sim.real.camera import Camera
from tests.arm_settled import settled

pytestmark = [pytest.mark.armsim, pytest.mark.timeout(240)]


@pytest.fixture(scope="module")
def arm():
    with SimulatedArm("reaching") as a:
        yield a


@pytest.fixture(scope="module")
def env(arm):
    e = make_real_task("reaching-real", calibration=arm.calibration, camera=arm.stream_url)
    e.test_arm = arm  # the simulator, for its clock (settled)
    yield e
    e.close()


def test_reset_and_contract(env):
    s, info = env.reset(seed=3)
    assert env.observation_space.contains(s)
    assert REACHING_LAYOUT.red_x - 0.01 <= s[0] <= REACHING_LAYOUT.green_x + 0.01
    assert REACHING_LAYOUT.start_y[0] - 0.01 <= s[1] <= REACHING_LAYOUT.start_y[1] + 0.01
    assert env.scene_graph().tolist() == reaching_scene_graph(s).tolist()
    assert env.scene_graph_names[0] == "left(gripper, redLine)"
    assert info == {"is_success": False}


def test_a_unit_action_moves_the_end_effector_5_cm(env):
    env.place([-0.05, -0.2])
    p0 = settled(env)
    _, _, _, _, info = env.step([1.0, 0.0])
    assert not info["blocked"]
    # no next step comes while we watch: keep the watchdog (its own test) from holding
    # the arm short of its target when the simulator runs slower than the wall clock
    env.watchdog.disarm()
    p1 = settled(env)
    assert p1[0] - p0[0] == pytest.approx(0.05, abs=0.005)
    assert p1[1] - p0[1] == pytest.approx(0.0, abs=0.005)
    assert p1[2] == pytest.approx(env.height, abs=0.005)  # the height is held


def test_actions_leaving_the_workspace_do_not_move_it(env):
    hi_x = REACHING_LAYOUT.workspace_high[0]
    lo_y = REACHING_LAYOUT.workspace_low[1]
    env.place([hi_x - 0.01, lo_y + 0.01])
    p0 = settled(env)
    for action in ([1.0, 0.0], [0.0, -1.0], [1.0, -1.0]):
        _, _, _, _, info = env.step(action)
        assert info["blocked"]
    p1 = settled(env)
    assert np.linalg.norm(p1 - p0) < 0.002
    _, _, _, _, info = env.step([-1.0, 0.0])  # inwards is allowed
    assert not info["blocked"]
    env.watchdog.disarm()  # (as above: we watch, no next step comes)
    assert settled(env)[0] < p0[0] - 0.04


def test_slow_dynamics_are_set_and_unreachable_targets_are_refused(env):
    from sim.real import RobotFault
    from sim.real.safety import ROBOT_SAFETY

    assert env.backend.robot.relative_dynamics_factor.velocity == pytest.approx(
        ROBOT_SAFETY.dynamics_factor
    )
    env.place([0.0, -0.2])
    p0 = settled(env)
    for far in ([1.5, 0.0, 0.9], [0.0, 0.0, 0.0]):  # out of reach; under the table
        with pytest.raises(RobotFault, match="calibration"):
            env.backend.go_to(np.array(far))
    assert np.linalg.norm(settled(env) - p0) < 0.002


def test_a_robot_error_ends_the_episode_and_the_arm_recovers(env):
    import dataclasses

    right = env.backend.calibration
    # a calibration 14 cm off: the task's far corner is out of the arm's reach
    env.backend.calibration = dataclasses.replace(right, translation=(0.70, 0.0, -0.80))
    try:
        env.place([0.0, 0.25])
        out = None
        for _ in range(4):
            out = env.step([1.0, 0.2])
            if out[2]:
                break
        s, r, terminated, truncated, info = out
        assert terminated and not truncated and r == 0.0
        assert "reach" in info["robot_error"] and info["collision"]
    finally:
        env.backend.calibration = right
    s, _ = env.reset(seed=2)  # recovered: the next episode runs
    _, _, _, _, info = env.step([0.0, 0.5])
    assert "robot_error" not in info


def test_25_steps_take_5_s(env):
    env.place([0.0, -0.2])
    late_s = env.clock.late_s
    start = time.monotonic()
    for i in range(25):
        env.step([0.0, 0.3 if i % 2 else -0.3])
    took = time.monotonic() - start
    assert took >= 25 * 0.2 - 1e-3  # never faster than 5 Hz
    # on time, 5 s; a step the machine was too slow for starts late (the clock adds it up)
    assert took <= 6.0 + (env.clock.late_s - late_s), (took, env.clock.late_s - late_s)


def test_reaching_the_target_area_is_rewarded(env):
    env.place([0.0, REACHING_LAYOUT.blue_y - 0.03])
    s, r, terminated, truncated, info = env.step([0.0, 1.0])
    s = settled(env)[:2]
    if not info["is_success"]:  # the observation is read 200 ms in: take one more look
        s, r, terminated, truncated, info = env.step([0.0, 0.0])
    assert REACHING_LAYOUT.in_target(s)
    assert (r, terminated, truncated, info["is_success"]) == (1.0, True, False, True)


def test_the_watchdog_holds_the_arm(env):
    env.place([0.0, -0.2])
    fired = env.watchdog.fired
    env.step([0.0, 1.0])
    stepped = time.monotonic()
    time.sleep(1.6)
    assert env.watchdog.fired == fired + 1
    assert env.watchdog.fired_at - stepped == pytest.approx(1.0, abs=0.3)
    p0 = env.backend.read_state().position
    time.sleep(0.5)
    assert np.linalg.norm(env.backend.read_state().position - p0) < 0.001  # held
    # the next step starts from where the arm is held, not from a stale target
    env.step([0.0, 0.0])
    assert np.linalg.norm(env.target - p0) < 0.002


def test_stop_stops_the_arm_within_one_step(env):
    env.place([-0.15, -0.25])
    results = []

    def learner():
        try:
            for _ in range(20):
                out = env.step([1.0, 0.2])
                results.append(out)
                if out[3]:
                    return
        except Exception as exc:  # noqa: BLE001 - the test asserts on it
            results.append(exc)

    t = threading.Thread(target=learner)
    t.start()
    time.sleep(0.5)
    env.stop()
    stopped_at = time.monotonic()
    time.sleep(0.2)  # one step
    p_after_step = env.backend.read_state().position
    t.join(timeout=5)
    time.sleep(0.5)
    p_later = env.backend.read_state().position
    assert not t.is_alive()
    assert np.linalg.norm(p_later - p_after_step) < 0.003, "the arm kept moving after STOP"
    last = results[-1]
    assert not isinstance(last, Exception), last
    assert last[3] is True and last[4]["stopped"], "the episode ends at the step after STOP"
    assert len(results) < 5 and time.monotonic() - stopped_at < 2
    with pytest.raises(ArmStopped):
        env.reset()
    env.clear_stop()
    s, _ = env.reset(seed=1)
    assert env.observation_space.contains(s)


def frames_of(path):
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))
    cap.release()
    return out


def test_a_clip_from_the_camera_stream_shows_what_the_arm_did(env, tmp_path):
    env.place([-0.15, -0.2])
    snaps = [env.snapshot()]
    for _ in range(6):
        env.step([1.0, 0.0])
        snaps.append(env.snapshot())
    assert all(s["frame"] is not None for s in snaps)
    path = clip_of_snapshots(env, snaps, tmp_path / "stream.mp4")
    frames = frames_of(path)
    assert len(frames) == len(snaps)
    assert frames[0].shape == (240, 320, 3)
    # the arm moved 30 cm across the view: the first and last frames differ clearly
    diff = np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean()
    assert diff > 2.0
    # and a restored moment renders its own frame, not the live one
    env.restore(snaps[0])
    assert np.abs(env.render().astype(int) - frames[0].astype(int)).mean() < 8.0


def test_a_clip_from_a_camera_file(env, tmp_path):
    # a "camera" recording: a white square moving left to right over 40 frames
    rec = []
    for i in range(40):
        f = np.zeros((240, 320, 3), np.uint8)
        f[100:140, 5 + 7 * i : 45 + 7 * i] = 255
        rec.append(f)
    video = encode_mp4(rec, tmp_path / "camera.mp4", fps=20)
    live = env.camera
    cam = Camera(str(video), size=(320, 240))
    try:
        env.camera = cam
        env.place([0.0, -0.2])
        snaps = []
        for _ in range(4):
            env.step([0.0, 0.2])
            snaps.append(env.snapshot())
        frames = frames_of(clip_of_snapshots(env, snaps, tmp_path / "file.mp4"))
    finally:
        env.camera = live
        cam.close()
    assert len(frames) == 4
    cols = [np.argmax(f[120, :, 0] > 128) for f in frames]  # the square's left edge
    assert len(set(cols)) == len(cols), cols  # time went on in the file
    assert all(f[120, :, 0].max() > 200 for f in frames)
