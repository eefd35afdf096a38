"""Goal-seeking controllers of the pool's ``biased`` and ``scripted`` collection policies.

A :class:`GoalSeeker` returns a unit-range action toward the task's goal. With
``waypoint=True`` it first heads for a random point of the workspace, so that scripted
episodes also visit the far sides of the scene-graph's lines before reaching the goal
(the reaching target ends the episode, so the region beyond it is only reached around it).
"""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np

from learners.preference.features import sim_twin
from learners.profiles import profile

# gymnasium's heuristic lander only reads env.unwrapped.continuous
_CONTINUOUS = SimpleNamespace(unwrapped=SimpleNamespace(continuous=True))


class GoalSeeker:
    """Moves toward the task's goal, optionally through random waypoints first.

    task: the task name; env: its environment (for the layout); rng: randomness of the
    waypoints and the goal point; waypoint: whether to visit random points first.

    Reaching: the target area ends the episode, so a path through it would never reach
    the far side of the black line. The route is axis-aligned legs: to each waypoint
    (outside the target's columns) sideways first, then along y, and to the goal along y
    first, then sideways, entering the target from the side.
    """

    def __init__(self, task: str, env: Any, rng: np.random.Generator, waypoint: bool) -> None:
        self.task, self.env = sim_twin(task), env  # a real task moves like its twin
        self.goal = profile(self.task).goal
        self.gripper = profile(self.task).entry.gripper
        if self.goal != HEURISTIC and self.goal not in ROUTES:
            raise ValueError(
                f"{self.task}: unknown goal {self.goal!r}; known: {HEURISTIC}, {', '.join(ROUTES)}"
            )
        self.route: list[np.ndarray] = (
            ROUTES[self.goal](self, rng, waypoint) if self.goal in ROUTES else []
        )

    def _reaching_route(self, rng: np.random.Generator, waypoint: bool) -> list[np.ndarray]:
        lay = self.env.layout
        lo, hi = np.asarray(lay.workspace_low), np.asarray(lay.workspace_high)
        goal = np.array([rng.uniform(lay.red_x + 0.01, lay.green_x - 0.01), rng.uniform(-0.1, 0.1)])
        if not waypoint:
            return [goal]
        x, y = self.env.state()[:2]
        route = []
        for _ in range(int(rng.integers(1, 3))):
            side = rng.choice([-1, 1])
            wx = (
                rng.uniform(lo[0], lay.red_x - 0.02)
                if side < 0
                else rng.uniform(lay.green_x + 0.02, hi[0])
            )
            wy = rng.uniform(lo[1], hi[1])
            route += [np.array([wx, y]), np.array([wx, wy])]
            x, y = wx, wy
        return [*route, np.array([x, goal[1]]), goal]

    def _placing_route(self, rng: np.random.Generator, waypoint: bool) -> list[np.ndarray]:
        # Legs at a safe height over the hoop's no-entry zone, then straight over the hoop.
        lay = self.env.layout
        hx, hy, _ = lay.hoop_centre
        safe_z = lay.hoop_top + lay.zone_clearance + 0.03
        above = np.array([hx, hy, safe_z])
        x, y, _ = self.env.state()[:3]
        route = [np.array([x, y, safe_z])]
        if waypoint:
            lo, hi = np.asarray(lay.workspace_low), np.asarray(lay.workspace_high)
            w = rng.uniform(lo, hi)
            while not lay.allowed(w):
                w = rng.uniform(lo, hi)
            route += [np.array([w[0], w[1], safe_z]), w, np.array([w[0], w[1], safe_z])]
        return [*route, above]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action toward the next point of the route (Lunar-Lander: the heuristic)."""
        obs = np.asarray(obs, dtype=float)
        if self.goal == HEURISTIC:
            from gymnasium.envs.box2d.lunar_lander import heuristic

            return np.asarray(heuristic(_CONTINUOUS, obs), dtype=float)
        dims = len(self.route[-1])
        pos = obs[:dims]
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - pos) < 0.015:
            self.route.pop(0)
        step = getattr(self.env, "step_size", 0.025)  # a real arm's: per axis (metres)
        move = np.clip((self.route[0] - pos) / step, -1.0, 1.0)
        if self.gripper:  # closed until over the goal, then open
            arrived = len(self.route) == 1 and np.linalg.norm(self.route[0] - pos) < 0.02
            return np.append(move, -1.0 if arrived else 1.0)
        return move


#: A profile's ``goal`` that steers by gymnasium's heuristic lander (no route).
HEURISTIC = "heuristic"
#: The route of each other ``goal`` (learners.profiles): the points to visit in turn.
ROUTES: dict[str, Callable[[GoalSeeker, np.random.Generator, bool], list[np.ndarray]]] = {
    "target-area": GoalSeeker._reaching_route,
    "hoop": GoalSeeker._placing_route,
}
