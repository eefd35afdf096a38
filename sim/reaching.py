"""Reaching-Sim (appendix 1.2): move the gripper into the target area marked on the table.

Coordinates are robosuite's world frame: the table centre is at (0, 0), the robot stands
at x = -0.56 and faces +x. The scene is viewed (and its relations named) from a camera on
the table's -y side looking towards +y, so *left* is -x and *in front of* is -y:

- red line x = -5 cm, green line x = +5 cm, blue line y = -12.5 cm, black line
  y = +12.5 cm; the four lines are the edges of the 10 cm x 25 cm target area at the
  table centre (drawn as visual-only boxes on the table, in their colours);
- scene graph (Table 2): ``left(gripper, redLine)`` = x < -0.05,
  ``left(gripper, greenLine)`` = x < 0.05, ``inFront(gripper, blueLine)`` = y < -0.125,
  ``inFront(gripper, blackLine)`` = y < 0.125, of the end-effector state (x, y).

MDP choices where the appendix is silent or literal reading fails:

- state: the measured end-effector (grip site) position (x, y); its height is held at
  ``EEF_HEIGHT`` above the table by the controller;
- action (dx, dy) in [-1, 1]: the appendix's ±0.1 cm per step is read as this normalised
  range; one unit is ``STEP_SIZE`` = 2.5 cm per decision (12.5 cm/s at 5 Hz), so the arm
  crosses the 60 cm workspace in 24 decisions;
- s0: "in the area surrounded by the red, green and blue lines" is read as the strip
  between the red and green lines on the far side of the blue line (the table edge,
  here the workspace edge, closes it): x ~ U(-5, 5) cm, y ~ U(-30, -13.5) cm;
- boundary P: the rectangle x in [-0.20, 0.15], y in [-0.30, 0.30] (inside the table and
  the Panda's reach); an action whose commanded position would leave it is ignored;
- reward +1 when the end effector is inside the target area, which completes the episode
  (``terminated``, ``is_success``); otherwise 0. Horizon: 50 decisions (10 s), reported
  as ``truncated``.

The authors' rules (``rules="authors"``, their ``reaching_saywerEF.py`` in
misoshiruseijin/robosuite, run as their scripts run it: a Sawyer under OSC_POSITION at
``control_freq=20``) change the geometry of a decision, the start and the horizon:

- a decision moves the gripper by up to ``AUTHORS_STEP_SIZE`` = 1 cm per axis. Their
  controller re-anchors its goal at the measured position every 50 ms decision and the
  arm (kp 150) gets about 1.1 cm of the commanded 5 cm per decision at full speed,
  ramping up from 0.46 cm over about ten decisions from rest (measured on robosuite 1.5.2
  with their Sawyer, controller and base offset). This project keeps its point-mass arm
  (the goal moves by the step, the arm settles on it within the decision, so the state
  stays Markov in (x, y)) with their mean speed: a greedy policy needs 18 decisions from
  their start into the target area, as theirs does (the minimum of their episode lengths
  in their logs, 18.2-18.8; their oracle's last 100 training episodes took 20.4);
- s0: their arm's home, the grip site at ``AUTHORS_HOME_XY`` (17.9 cm left of the red
  line, on the target's centre line in y), moved by 100 random steps, each drawn
  U(-1, 1) x 0.05 per axis in the controller's normalised units, i.e. up to 0.5 mm here; a
  step that would leave the boundary P is ignored, as in any decision. The end point has
  a standard deviation of about 2.9 mm per axis (theirs, measured: about 2 mm);
- boundary P widened to x in [-0.30, 0.15] so that it holds their start (theirs is the
  table's edge, tested 15 cm ahead of the action; this Panda reaches no further than
  x = -0.30 at the gripper's height);
- horizon ``AUTHORS_REACHING_HORIZON`` = 900 decisions: their env's 1000 counts the 100
  start steps, which go through its ``step`` (their logs' episode lengths stop at 900);
  the episode ends on success, as under the appendix rules;
- what stays this project's: the Panda, the gripper's height held by the controller, so
  the action is (dx, dy): the authors' 4-d action with dz locked and a gripper dimension
  that does nothing (SB3's automatic target entropy is then -2 here against their -4).

The reward stays 1 per success in the env; the authors' 100 per success is the learner's
``reward_scale`` (``learners.evaluative.config.AUTHORS_REWARD_SCALE``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from robosuite.models.arenas import TableArena

from sim import catalog
from sim._robosuite import (
    AUTHORS_STEP_SIZE,
    STEP_SIZE,
    TABLE_TOP_Z,
    FreeCamera,
    RobotTaskEnv,
    TabletopTask,
    bounded_random_walk,
)
from sim.base import TaskError

REACHING_SCENE_GRAPH_NAMES: list[str] = list(catalog.REACHING_SIM.scene_graph_names)
EEF_HEIGHT = 0.10
AUTHORS_HOME_XY = (-0.229, 0.001)
"""Their Sawyer's grip site at its home pose (world x, y; robosuite 1.5.2, their base offset)."""
AUTHORS_START_STEPS = 100
AUTHORS_START_NOISE = 0.05 * AUTHORS_STEP_SIZE
"""Largest displacement per axis of one start step under the authors' rules (metres):
their noise strength 0.05 in the controller's normalised units."""
AUTHORS_REACHING_HORIZON = 900
"""Decisions per episode under the authors' rules (their 1000 less the 100 start steps)."""


@dataclass(frozen=True)
class ReachingLayout:
    """Where the lines, the target, the start strip and the boundary P lie (metres, world)."""

    red_x: float = -0.05
    green_x: float = 0.05
    blue_y: float = -0.125
    black_y: float = 0.125
    workspace_low: tuple[float, float] = (-0.20, -0.30)
    workspace_high: tuple[float, float] = (0.15, 0.30)
    start_y: tuple[float, float] = (-0.30, -0.135)
    line_width: float = 0.008

    def in_target(self, xy: np.ndarray) -> bool:
        x, y = xy[0], xy[1]
        return bool(self.red_x <= x <= self.green_x and self.blue_y <= y <= self.black_y)

    def in_workspace(self, xy: np.ndarray) -> bool:
        lo, hi = np.asarray(self.workspace_low), np.asarray(self.workspace_high)
        return bool(np.all(xy[:2] >= lo - 1e-9) and np.all(xy[:2] <= hi + 1e-9))


REACHING_LAYOUT = ReachingLayout()
AUTHORS_REACHING_LAYOUT = ReachingLayout(workspace_low=(-0.30, -0.30))
"""The layout under the authors' rules: P widened to hold their start (the module doc)."""


def reaching_geometry(rules: str) -> tuple[ReachingLayout, float]:
    """The layout and the metres per unit action of Reaching-Sim under ``rules``."""
    return (
        (AUTHORS_REACHING_LAYOUT, AUTHORS_STEP_SIZE)
        if rules == "authors"
        else (
            REACHING_LAYOUT,
            STEP_SIZE,
        )
    )


def reaching_scene_graph(state: np.ndarray, layout: ReachingLayout = REACHING_LAYOUT) -> np.ndarray:
    """Table 2's 4 predicates of an end-effector state (x, y): Reaching-Sim and -Real."""
    s = np.asarray(state, dtype=np.float64)
    return np.array(
        [s[0] < layout.red_x, s[0] < layout.green_x, s[1] < layout.blue_y, s[1] < layout.black_y],
        dtype=bool,
    )


def steps_to_go(
    xy: np.ndarray, layout: ReachingLayout = REACHING_LAYOUT, step_size: float = STEP_SIZE
) -> int:
    """The fewest decisions that bring the gripper from ``xy`` into the target area.

    The model: under the OSC position controller the arm moves like a point whose
    commanded position changes by up to ``step_size`` per axis per decision (the action is
    a box, so x and y move independently) and whose measured position settles on it within
    the decision (tracking error about 2 mm). The target area is convex and inside the
    boundary P, so no optimal path meets P, and the fewest decisions are
    ``ceil(max(dx, dy) / step_size)``, with dx, dy the distances from ``xy`` to the target
    area along each axis (0 inside it). ``tests/sim/test_sim_reaching.py`` checks the model
    against the env.
    """
    x, y = float(xy[0]), float(xy[1])
    dx = max(layout.red_x - x, 0.0, x - layout.green_x)
    dy = max(layout.blue_y - y, 0.0, y - layout.black_y)
    # a hair below an exact multiple of the step counts as reached by that many steps
    return int(np.ceil(max(dx, dy) / step_size - 1e-9))


class ReachingTask(TabletopTask):
    """robosuite task of Reaching-Sim: the Panda, the table and its four coloured lines."""

    layout = REACHING_LAYOUT

    def _add_scene(self, arena: TableArena) -> None:
        half = np.asarray(self.table_full_size) / 2
        z = TABLE_TOP_Z + 0.0008
        w = self.layout.line_width / 2
        lines = {
            "red_line": ((self.layout.red_x, 0.0), (w, half[1]), "0.9 0.1 0.1 1"),
            "green_line": ((self.layout.green_x, 0.0), (w, half[1]), "0.1 0.75 0.2 1"),
            "blue_line": ((0.0, self.layout.blue_y), (half[0], w), "0.1 0.3 0.95 1"),
            "black_line": ((0.0, self.layout.black_y), (half[0], w), "0.02 0.02 0.02 1"),
        }
        for name, ((x, y), (sx, sy), rgba) in lines.items():
            arena.worldbody.append(
                ET.Element(
                    "geom",
                    name=name,
                    type="box",
                    pos=f"{x} {y} {z}",
                    size=f"{sx} {sy} 0.0008",
                    rgba=rgba,
                    contype="0",
                    conaffinity="0",
                    group="1",
                )
            )


class ReachingSimEnv(RobotTaskEnv):
    """Reaching-Sim as a gymnasium env (see the module doc for the MDP).

    Parameters: those of :class:`sim._robosuite.RobotTaskEnv`; ``rules="authors"`` changes
    the step, the start, the boundary and the horizon (the module doc), and ``scene_graph="authors"`` is the same partition here (the
    authors' one-hot 3 x 3 cells of the post-step position are Table 2's four lines).
    """

    name = catalog.REACHING_SIM.name
    camera = FreeCamera(lookat=(-0.08, 0.0, 0.86), distance=1.45, azimuth=90.0, elevation=-42.0)
    task_class = ReachingTask

    def __init__(self, **options: Any) -> None:
        rules = options.get("rules", "appendix")
        layout, step_size = reaching_geometry(rules)
        options.setdefault("step_size", step_size)
        if rules == "authors" and options.get("max_episode_steps") is None:
            options["max_episode_steps"] = AUTHORS_REACHING_HORIZON
        super().__init__(**options)
        self.home_xy = (
            np.array(AUTHORS_HOME_XY) if rules == "authors" else self.eef_pos()[:2].copy()
        )
        self.layout = layout
        self.height = TABLE_TOP_Z + EEF_HEIGHT
        lo = np.asarray(self.layout.workspace_low) - 0.05
        hi = np.asarray(self.layout.workspace_high) + 0.05
        self.observation_space = gym.spaces.Box(lo.astype(np.float32), hi.astype(np.float32))
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.scene_graph_names = list(REACHING_SCENE_GRAPH_NAMES)
        self.last_action = np.zeros(2)

    def state(self) -> np.ndarray:
        """The low-level state: the measured end-effector (x, y)."""
        return self.eef_pos()[:2].astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.rules == "authors":
            x, y = self.authors_start()
        else:
            x = self.np_random.uniform(self.layout.red_x, self.layout.green_x)
            y = self.np_random.uniform(*self.layout.start_y)
        self._teleport(np.array([x, y, self.height]))
        self.elapsed_steps = 0
        self.last_action = np.zeros(2)
        return self.state(), {"is_success": False}

    def authors_start(self) -> np.ndarray:
        """The authors' s0: home moved by 100 random steps, each kept only inside P (drawn
        again in the rare case that it ends inside the target)."""
        while True:
            xy = bounded_random_walk(
                self.np_random,
                self.home_xy,
                AUTHORS_START_STEPS,
                AUTHORS_START_NOISE,
                self.layout.in_workspace,
            )
            if not self.layout.in_target(xy):
                return xy

    def step(self, action: Any):
        a = self._next_decision(action)
        candidate = self.goal + np.array([a[0], a[1], 0.0]) * self.step_size
        blocked = not self.layout.in_workspace(candidate)
        if not blocked:
            self.goal = candidate
        self._drive(gripper=1.0)
        s = self.state()
        success = self.layout.in_target(s)
        info = {"is_success": success, "blocked": blocked}
        return s, float(success), success, self._truncated(success), info

    def scene_graph(
        self, state: np.ndarray | None = None, action: np.ndarray | None = None
    ) -> np.ndarray:
        """Table 2's 4 predicates of an end-effector state (x, y); the action plays no part."""
        s = self.state() if state is None else state
        return reaching_scene_graph(s, self.layout)

    def place(self, position: np.ndarray | list[float]) -> np.ndarray:
        """Put the gripper at (x, y) (world metres, inside the boundary P), at rest."""
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        if p.shape[0] != 2 or not self.layout.in_workspace(p):
            raise TaskError(
                f"place() takes (x, y) inside the workspace {self.layout.workspace_low}"
                f"..{self.layout.workspace_high}, got {p}"
            )
        self._teleport(np.array([p[0], p[1], self.height]))
        return self.state()
