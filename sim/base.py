"""The contract every task environment of ``sim`` implements (what ``sim.make`` returns).

Learners, the study server and the clip maker code against these names only:

- a ``gymnasium.Env`` with ``observation_space`` / ``action_space`` (``Box``, actions
  normalised to ``[-1, 1]``), ``reset(seed=...)`` and ``step(action)``; the horizon is
  handled inside and reported as ``truncated=True`` (never as a termination), and every
  step's ``info`` carries ``info["is_success"]`` (bool);
- ``scene_graph(state=None, action=None)``: the abstract state g, a pure function of a
  low-level (state, action) pair (defaults: the current state and the last action), so a
  learner can compute it for rows of its replay buffer; ``scene_graph_names`` names each
  dimension (``left(gripper, redLine)`` ...);
- ``render()``: an RGB frame ``(H, W, 3) uint8`` of ``render_size = (width, height)``,
  drawn by one off-screen renderer kept for the life of the env;
- ``snapshot()`` / ``restore(snapshot)``: a picklable capture of the present moment, and
  its restoration, after which ``render()`` shows that moment (used to render clips of
  past steps and of stored trajectory fragments);
- ``decision_hz`` (decisions per second = the fps of a real-time clip) and
  ``max_episode_steps`` (the horizon);
- ``place(position)``: put the robot (gripper or lander) at a chosen position, for tests
  and for demonstrations; returns the new observation.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

DEFAULT_RENDER_SIZE: tuple[int, int] = (320, 240)
"""Default (width, height) of rendered frames: what clips are made of."""


class TaskError(ValueError):
    """A task was asked for something it cannot do (unknown name, bad position ...)."""


TASK_RULES: tuple[str, ...] = ("appendix", "authors")
"""The task rules a robot task can run on: ``appendix`` (this project's reading of appendix
section 1, the default everywhere) and ``authors`` (the rules of the authors' robosuite
envs, misoshiruseijin/robosuite: start, horizon, success and reward as their learners had
them; each task module documents what changes)."""

SCENE_GRAPHS: tuple[str, ...] = ("appendix", "authors")
"""The abstract-state encodings a task offers: ``appendix`` (Tables 1-3) and, where the
authors' code used another partition, ``authors`` (Placing-Sim; Reaching's is the same)."""


def check_rules(rules: str, scene_graph: str = "appendix") -> tuple[str, str]:
    """``(rules, scene_graph)`` if both are known, else a :class:`TaskError` naming them."""
    if rules not in TASK_RULES:
        raise TaskError(f"unknown task rules {rules!r}; choose one of {', '.join(TASK_RULES)}")
    if scene_graph not in SCENE_GRAPHS:
        raise TaskError(
            f"unknown scene graph {scene_graph!r}; choose one of {', '.join(SCENE_GRAPHS)}"
        )
    return rules, scene_graph


class TaskEnv(gym.Env, abc.ABC):
    """Base class of the three simulated tasks: the shared contract, see the module doc."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"]}
    name: ClassVar[str]
    decision_hz: ClassVar[int]
    #: render() leaves Python's lock free for most of a frame (MuJoCo on EGL), so a frame
    #: drawn in a second thread runs beside the learner's steps (Box2D + pygame does not)
    renders_beside_python: ClassVar[bool] = False
    scene_graph_names: list[str]

    def __init__(self, max_episode_steps: int, render_size: tuple[int, int]) -> None:
        width, height = (int(v) for v in render_size)
        if width < 16 or height < 16:
            raise TaskError(
                f"render_size must be at least 16x16 (width, height), got {render_size}"
            )
        self.max_episode_steps = int(max_episode_steps)
        self.render_size = (width, height)
        self.render_mode = "rgb_array"
        self.metadata = {**self.metadata, "render_fps": self.decision_hz}
        self.elapsed_steps = 0

    @abc.abstractmethod
    def scene_graph(
        self, state: np.ndarray | None = None, action: np.ndarray | None = None
    ) -> np.ndarray:
        """The abstract state g of (state, action) as a boolean vector."""

    @abc.abstractmethod
    def snapshot(self) -> Any:
        """A picklable capture of the present moment (see ``restore``)."""

    @abc.abstractmethod
    def restore(self, snapshot: Any) -> None:
        """Return to a moment captured by ``snapshot`` so that ``render()`` shows it."""

    @abc.abstractmethod
    def place(self, position: np.ndarray | list[float]) -> np.ndarray:
        """Put the robot at ``position`` (task coordinates); returns the new observation."""

    def _next_decision(self, action: Any) -> np.ndarray:
        """``action`` checked (:func:`check_action`) and counted as the episode's next
        decision (``last_action``, ``elapsed_steps``)."""
        a = check_action(self.action_space, action)
        self.last_action = a
        self.elapsed_steps += 1
        return a

    def _truncated(self, terminated: bool) -> bool:
        """The horizon: truncated (never terminated) once ``max_episode_steps`` are taken."""
        return (not terminated) and self.elapsed_steps >= self.max_episode_steps


def check_action(space: gym.spaces.Box, action: Any) -> np.ndarray:
    """The action as a float vector of the space's shape, clipped to [-1, 1]."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != space.shape:
        raise TaskError(f"action must have shape {space.shape}, got {np.shape(action)}")
    if not np.all(np.isfinite(a)):
        raise TaskError(f"action must be finite, got {a}")
    return np.clip(a, -1.0, 1.0)
