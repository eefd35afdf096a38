"""The real tasks' pure parts: safety screening, the step clock, the watchdog, calibration."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sim.placing import PLACING_LAYOUT, placing_scene_graph
from sim.reaching import REACHING_LAYOUT, reaching_scene_graph
from sim.real import (
    PLACING_REAL_LIMITS,
    REACHING_REAL_LIMITS,
    ArmBackend,
    Calibration,
    CalibrationError,
    make_real_task,
    real_tasks_available,
)
from sim.real.franky_backend import FrankyBackend
from sim.real.safety import StepClock, Watchdog, scale_action, screen_action


def reach_allowed(p):
    return REACHING_LAYOUT.in_workspace(p[:2])


def test_deltas_are_scaled_to_the_real_ranges():
    assert scale_action([1, -1], REACHING_REAL_LIMITS) == pytest.approx([0.05, -0.05, 0.0])
    assert scale_action([1, 1, -1, 0.3], PLACING_REAL_LIMITS) == pytest.approx([0.04, 0.04, -0.08])
    # clipped to [-1, 1] first: a huge action is one unit
    assert scale_action([7, 0], REACHING_REAL_LIMITS) == pytest.approx([0.05, 0.0, 0.0])


def test_an_action_leaving_the_workspace_is_ignored():
    edge = np.array([REACHING_LAYOUT.workspace_high[0] - 0.01, 0.0, 0.9])
    out = screen_action(edge, edge, [1, 0], REACHING_REAL_LIMITS, reach_allowed)
    assert out.blocked and out.target == pytest.approx(edge)
    inward = screen_action(edge, edge, [-1, 0], REACHING_REAL_LIMITS, reach_allowed)
    assert not inward.blocked
    assert inward.target == pytest.approx(edge + [-0.05, 0, 0])


def test_an_action_entering_the_no_entry_zone_is_ignored():
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    beside = np.array([hx - PLACING_LAYOUT.outer_radius - 0.06, hy, PLACING_LAYOUT.hoop_top])
    assert PLACING_LAYOUT.allowed(beside)
    out = screen_action(beside, beside, [1, 0, 0, 1], PLACING_REAL_LIMITS, PLACING_LAYOUT.allowed)
    assert out.blocked and out.target == pytest.approx(beside)
    up = screen_action(beside, beside, [0, 0, 1, 1], PLACING_REAL_LIMITS, PLACING_LAYOUT.allowed)
    assert not up.blocked and up.target[2] == pytest.approx(beside[2] + 0.08)


def test_targets_do_not_run_ahead_of_a_lagging_arm():
    measured = np.array([0.0, -0.2, 0.9])
    target = measured + [0.0, 0.06, 0.0]  # the arm lags 6 cm behind its target
    out = screen_action(target, measured, [0, 1], REACHING_REAL_LIMITS, reach_allowed)
    assert out.capped and not out.blocked
    assert np.linalg.norm(out.target - measured) == pytest.approx(REACHING_REAL_LIMITS.max_lead)


class FakeTime:
    def __init__(self):
        self.t = 100.0
        self.slept = []

    def now(self):
        return self.t

    def sleep(self, dt):
        self.slept.append(dt)
        self.t += dt


def test_steps_hold_200_ms_and_are_never_faster_than_5_hz():
    ft = FakeTime()
    clock = StepClock(0.2, now=ft.now, sleep=ft.sleep)
    starts = []
    for _ in range(5):
        starts.append(clock.begin())
        ft.t += 0.01  # the step's own work
        clock.end()
    assert np.diff(starts) == pytest.approx([0.2] * 4)
    assert clock.late == 0
    ft.t += 0.5  # a slow learner: the next step starts at once, and is counted late
    late_start = clock.begin()
    assert late_start == pytest.approx(ft.t) and clock.late == 1
    assert clock.late_s == pytest.approx(0.5)  # its slot was 0.5 s before it began
    clock.end()
    assert ft.t - late_start == pytest.approx(0.2)
    # a caller that calls begin() twice in a row still waits a full period
    ft2 = FakeTime()
    c2 = StepClock(0.2, now=ft2.now, sleep=ft2.sleep)
    a, b = c2.begin(), c2.begin()
    assert b - a == pytest.approx(0.2)


def test_watchdog_fires_once_per_starvation():
    calls = []
    dog = Watchdog(1.0, lambda: calls.append(time.monotonic()))
    try:
        time.sleep(1.2)
        assert calls == []  # not armed before the first step
        fed = time.monotonic()
        dog.feed()
        time.sleep(2.0)
        assert len(calls) == 1 and calls[0] - fed >= 1.0
        for _ in range(5):  # steps arriving in time keep it quiet
            dog.feed()
            time.sleep(0.05)
        dog.disarm()
        time.sleep(1.2)
        assert len(calls) == 1 and dog.fired == 1
    finally:
        dog.close()


def test_watchdog_keeps_a_failed_hold_for_the_next_step():
    def boom():
        raise RuntimeError("robot gone")

    dog = Watchdog(0.1, boom)
    try:
        dog.feed()
        time.sleep(0.4)
        assert isinstance(dog.error, RuntimeError) and dog.fired == 1
    finally:
        dog.close()


def test_calibration_round_trip_and_transform(tmp_path):
    cal = Calibration(hostname="10.0.0.2", translation=(0.5, 0.1, -0.8), yaw_deg=90.0)
    loaded = Calibration.load(cal.save(tmp_path / "arm.json"))
    assert loaded == cal
    p = np.array([0.1, 0.0, 0.9])
    # yaw 90: task +x is base +y
    assert loaded.to_base(p) == pytest.approx([0.5, 0.2, 0.1])
    assert loaded.to_task(loaded.to_base(p)) == pytest.approx(p)


def test_calibration_errors_say_what_is_wrong(tmp_path):
    with pytest.raises(CalibrationError, match="no calibration file"):
        Calibration.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text('{"robot": "franka", "yaw": 3}')
    with pytest.raises(CalibrationError, match="unknown keys"):
        Calibration.load(tmp_path / "bad.json")
    with pytest.raises(CalibrationError, match="unknown robot kind"):
        Calibration(robot="kuka")


def test_real_tasks_need_a_configured_robot(monkeypatch):
    monkeypatch.delenv("DUALGUIDE_ROBOT", raising=False)
    assert not real_tasks_available()
    with pytest.raises(CalibrationError, match="DUALGUIDE_ROBOT"):
        make_real_task("reaching-real")
    with pytest.raises(CalibrationError, match="unknown real task"):
        make_real_task("stacking-real", calibration=Calibration())


def test_franky_backend_keeps_the_interface():
    assert isinstance(FrankyBackend(Calibration()), ArmBackend)


def test_scene_graph_functions_are_the_simulated_tasks_own():
    rng = np.random.default_rng(0)
    for s in rng.uniform([-0.25, -0.35], [0.2, 0.35], size=(50, 2)):
        expected = [
            s[0] < REACHING_LAYOUT.red_x,
            s[0] < REACHING_LAYOUT.green_x,
            s[1] < REACHING_LAYOUT.blue_y,
            s[1] < REACHING_LAYOUT.black_y,
        ]
        assert reaching_scene_graph(s).tolist() == expected
    b1, b2, b3, b4 = PLACING_LAYOUT.beams()
    hx, hy, _ = PLACING_LAYOUT.hoop_centre
    over = np.array([hx, hy, PLACING_LAYOUT.hoop_top + 0.05, 1.0])
    assert placing_scene_graph(over).tolist() == [False, True, False, True, True, True]
    below = np.array([b1 - 0.01, hy, PLACING_LAYOUT.hoop_top + 0.05, -1.0])
    assert placing_scene_graph(below).tolist() == [True, True, False, True, False, False]
