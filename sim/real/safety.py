"""The real tasks' safety rules, as pure parts that tests can drive without an arm.

- ``SafetyLimits`` / ``screen_action``: a normalised action becomes a displacement in the
  appendix's real ranges (Reaching-Real +-5 cm; Placing-Real +-4 / +-4 / +-8 cm); the new
  target is the previous target plus it; a target that leaves the workspace box or enters
  the hoop's no-entry zone (the simulated tasks' layouts, reused) is ignored, and a
  target never leads the measured position by more than ``max_lead`` (the per-step cap:
  when the arm lags, targets do not pile up ahead of it).
- ``StepClock``: each decision holds its action for a fixed 200 ms, never faster than
  5 Hz.
- ``Watchdog``: holds the arm when no step arrives for 1 s.
- ``ROBOT_SAFETY``: slow dynamics and collision thresholds that a backend sets on its
  robot.

None of this replaces a physical emergency stop or the robot's own safety settings.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SafetyLimits:
    """Per-task limits (metres, seconds).

    Attributes:
        max_delta: displacement of a unit action per axis (x, y, z)
        max_lead: the most a target may lie ahead of the measured position
        step_period: the decision grid (0.2 s = 5 Hz)
        watchdog_timeout: hold the arm when no step arrives for this long
    """

    max_delta: tuple[float, float, float]
    max_lead: float
    step_period: float = 0.2
    watchdog_timeout: float = 1.0

    @property
    def decision_hz(self) -> float:
        return 1.0 / self.step_period


REACHING_REAL_LIMITS = SafetyLimits(max_delta=(0.05, 0.05, 0.0), max_lead=0.075)
PLACING_REAL_LIMITS = SafetyLimits(max_delta=(0.04, 0.04, 0.08), max_lead=0.10)


@dataclass(frozen=True)
class RobotSafety:
    """What a backend sets on the robot itself.

    Attributes:
        dynamics_factor: fraction of the robot's velocity / acceleration / jerk limits
        torque_threshold: joint torques (Nm) above which the robot stops (collision)
        force_threshold: Cartesian forces (N) above which the robot stops (collision)
    """

    dynamics_factor: float = 0.25
    torque_threshold: float = 20.0
    force_threshold: float = 25.0


ROBOT_SAFETY = RobotSafety()


@dataclass(frozen=True)
class Screened:
    """The outcome of screening one action."""

    target: np.ndarray
    blocked: bool
    capped: bool
    reason: str = ""


def scale_action(action: np.ndarray, limits: SafetyLimits) -> np.ndarray:
    """A normalised action's (x, y, z) displacement in metres (clipped to [-1, 1] first)."""
    a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
    xyz = np.zeros(3)
    xyz[: min(3, a.shape[0])] = a[:3]
    return xyz * np.asarray(limits.max_delta)


def screen_action(
    target: np.ndarray,
    measured: np.ndarray,
    action: np.ndarray,
    limits: SafetyLimits,
    allowed: Callable[[np.ndarray], bool],
) -> Screened:
    """The next target for ``action`` from the previous ``target`` (task frame).

    ``allowed(p)`` is the task's workspace test (box, and no-entry zone where there is
    one). An action whose target is not allowed is ignored (the target stays); a target
    more than ``max_lead`` from ``measured`` is pulled back towards it (``capped``).
    """
    target = np.asarray(target, dtype=np.float64)
    measured = np.asarray(measured, dtype=np.float64)
    candidate = target + scale_action(action, limits)
    capped = False
    lead = candidate - measured
    dist = float(np.linalg.norm(lead))
    if dist > limits.max_lead:
        candidate = measured + lead * (limits.max_lead / dist)
        capped = True
    if not allowed(candidate):
        return Screened(target.copy(), blocked=True, capped=False, reason="outside the workspace")
    return Screened(candidate, blocked=False, capped=capped)


class StepClock:
    """Fixed 200 ms decisions: each step holds its action for exactly one ``period``.

    ``begin()`` returns when the previous step's period has run out (at once if the
    caller is late: the grid then moves by the lateness, it never squeezes a step), and
    ``end()`` sleeps until the present step's period has run out. So decisions are never
    closer than ``period`` (never faster than 5 Hz) and each observation is read one
    period after its action was commanded. ``now`` / ``sleep`` are injectable for tests.
    """

    def __init__(
        self,
        period: float,
        now: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if period <= 0:
            raise ValueError(f"period must be positive, got {period}")
        self.period = float(period)
        self._now, self._sleep = now, sleep
        self._start: float | None = None
        self.late = 0  # steps that began after their slot (the learner was slow)
        self.late_s = 0.0  # by how much, in all

    def reset(self) -> None:
        """Forget the previous step (an episode's start): the next one begins at once."""
        self._start = None

    def begin(self) -> float:
        """Wait for the next slot; returns the step's start time."""
        now = self._now()
        if self._start is not None:
            due = self._start + self.period
            if due > now:
                self._sleep(due - now)
                now = due
            elif now - due > 0.1 * self.period:
                self.late += 1
                self.late_s += now - due
        self._start = now
        return now

    def end(self) -> float:
        """Sleep until the present step's period has run out; returns that time."""
        if self._start is None:
            raise RuntimeError("end() before begin()")
        due = self._start + self.period
        now = self._now()
        if due > now:
            self._sleep(due - now)
        return max(due, now)


class Watchdog:
    """Calls ``on_expire`` once when ``feed()`` has not been called for ``timeout`` s.

    Armed by ``feed()`` (every step), disarmed by ``disarm()`` (reset, close). A thread
    of its own checks every ``timeout / 10``; ``fired`` counts the expiries.
    """

    def __init__(self, timeout: float, on_expire: Callable[[], None]) -> None:
        self.timeout = float(timeout)
        self.on_expire = on_expire
        self.fired = 0
        self.fired_at: float | None = None
        self.error: Exception | None = None
        self._last: float | None = None
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._run, name="arm-watchdog", daemon=True)
        self._thread.start()

    def feed(self) -> None:
        with self._lock:
            self._last = time.monotonic()

    def disarm(self) -> None:
        with self._lock:
            self._last = None

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=2)

    def _run(self) -> None:
        while not self._closed.wait(self.timeout / 10):
            with self._lock:
                expired = self._last is not None and time.monotonic() - self._last > self.timeout
                if expired:
                    self._last = None  # once per starvation
            if expired:
                self.fired += 1
                self.fired_at = time.monotonic()
                try:
                    self.on_expire()
                except Exception as exc:  # noqa: BLE001 - kept for the next step to raise
                    self.error = exc
