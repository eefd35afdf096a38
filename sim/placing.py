"""Placing-Sim (appendix 1.3): carry a ball to a hoop and drop it through.

World frame as in Reaching-Sim (table centre at the origin, robot at x = -0.56 facing +x,
viewed from the -y side: *left* is -x, *in front of* is -y). The hoop is a horizontal
ring (16 capsules) on a post, at a fixed known position 20 cm above the table, its centre
at (0.05, 0, 1.0); four thin
visual-only beams at the hoop's height form its bounding square and name the relations
of Table 3 (beam1 x = hx - R, beam2 x = hx + R, beam3 y = hy - R, beam4 y = hy + R, with
R the ring's outer radius):

- ``left(gripper, beam1|beam2)``: x < the beam's x; ``inFront(gripper, beam3|beam4)``:
  y < the beam's y;
- ``above(gripper, hoop)``: inside the beams' square and higher than the hoop's top;
- ``inside(gripper, ball)``: the ball is grasped (the state's gripper dimension > 0).

MDP choices where the appendix is silent:

- state (x, y, z, g): the measured grip-site position and the gripper state
  (+1 holding the ball, -1 open);
- action (dx, dy, dz, gripper) in [-1, 1]: one unit of dx/dy/dz is ``STEP_SIZE`` = 2.5 cm
  per decision (the appendix's ±0.1 cm read as the normalised range); a gripper command
  < 0 opens the gripper, which releases the ball;
- the grasp: the ball (2 cm radius, 50 g) is welded to the hand by a MuJoCo weld
  equality that is switched off on release (contacts between ball and robot are
  excluded, so the fingers neither push nor pinch it);
- s0: x = hoop x - 25 cm, y ~ U(-15, 15) cm, z ~ U over the workspace's heights;
- boundary P: the box x in [-0.22, 0.17], y in [-0.20, 0.20], z in [0.90, 1.20] (table
  top at 0.80; nearer the robot the Panda's elbow reaches its joint limit) and a no-entry zone, the column around the hoop (its square plus 5 cm,
  from the table up to 6 cm above the hoop); an action whose commanded position would
  leave the box or enter the zone is ignored;
- a contact between the arm (or the held ball) and the hoop, its post or the table ends
  the episode (``terminated``, reward 0, ``info["collision"]``);
- release: the step that opens the gripper lets the ball fall (up to 1 s of physics
  inside that step) and ends the episode: +1 if the ball passes down through the ring
  (it crosses the hoop's plane inside the inner radius) after a release above the hoop,
  -1 otherwise (dropped elsewhere). Horizon: 50 decisions (10 s), ``truncated``.

The authors' rules (``rules="authors"``, their ``ball_basket.py`` in
misoshiruseijin/robosuite, as their learners ran it: a Sawyer under OSC_POSITION at
``control_freq=20``, the ball in the hand at the start):

- the gripper opens gradually: their gripper's command moves the fingers by 0.01 of their
  range per 2 ms substep (0.25 per 50 ms decision) in the command's direction, and the ball
  comes loose once the fingers have opened past its diameter, about 7 opening decisions in a
  row from closed (more with the fingers' lag). Here a gripper level starts at +1, moves by
  ``AUTHORS_GRIP_RATE`` = 0.25 times the sign of each decision's gripper command (clipped to
  [-1, 1]), and the ball is released on the decision it falls below
  ``AUTHORS_RELEASE_LEVEL`` = -0.7: 7 opening decisions from closed. The state's gripper
  dimension is, as theirs, the sign of the last gripper command (+1 closed or none yet;
  -1 after the release);
- a decision moves the grip site by up to ``AUTHORS_STEP_SIZE`` = 1 cm per axis (their arm's
  mean speed, as in Reaching-Sim: ``sim.reaching``);
- s0: their start, the gripper on the hoop's centre line in y, 1.9 cm above the hoop's top,
  as far back in x as this Panda reaches (x = -0.22, 19.4 cm from the hoop's footprint; theirs
  21 cm), moved by 50 random steps of up to 0.05 x 1 cm per axis, each kept only inside P;
- the no-entry zone reaches 3 cm above the hoop's top (theirs: 3 cm; 6 cm under the
  appendix rules);
- success is counted as the ball leaves the hand: a release while the grip site is above
  the hoop's footprint (inside the beams' square, i.e. the hoop's half size in x and y,
  and higher than its top) succeeds, reward +1; there is no ring to pass;
- a release anywhere else pays 0 (their drop penalty is commented out);
- the episode ends on success, on a release elsewhere or on a collision, as here;
  horizon 950 decisions (their 1000 counts the 50 start steps, which go through their
  env's ``step``);
- the ball still falls for up to 1 s inside the release step, so clips show it.

Kept this project's: the hoop (a 15.2 cm square footprint; theirs 20 cm), the boundary P
checked on the commanded position (theirs: the measured one plus 7 cm times the action),
and a held ball touching the hoop ending the episode.

``scene_graph="authors"`` is their abstract state: one-hot 3 x-cells (left of beam1,
between, right of beam2) x 3 y-cells (in front of beam3, between, behind beam4) of Table
3's thresholds, x whether the grip site is higher than the hoop's top, x the sign of the
last gripper command (closed >= 0): 8 booleans, 36 abstract states in principle. Their
height split is z = 0.875 m with their table top at 0.75 m (12.5 cm above the table, about
their hoop's top); here the split is this hoop's top (20.8 cm above the table): a split
at 12.5 cm would lie 2.5 cm above the bottom of this task's boundary P and split off
almost nothing.

The reward stays 1 per success in the env; the authors' 100 per success is the learner's
``reward_scale`` (``learners.evaluative.config.AUTHORS_REWARD_SCALE``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from robosuite.models.arenas import TableArena

from sim import catalog
from sim._robosuite import (
    AUTHORS_STEP_SIZE,
    TABLE_TOP_Z,
    FreeCamera,
    RobotTaskEnv,
    TabletopTask,
    bounded_random_walk,
)
from sim.base import TaskError

PLACING_SCENE_GRAPH_NAMES: list[str] = list(catalog.PLACING_SIM.scene_graph_names)
PLACING_AUTHORS_SCENE_GRAPH_NAMES: list[str] = [
    "left(gripper, beam1)",
    "between(gripper, beam1, beam2)",
    "right(gripper, beam2)",
    "inFront(gripper, beam3)",
    "between(gripper, beam3, beam4)",
    "behind(gripper, beam4)",
    "above(gripper, hoopTop)",
    "closed(gripperCommand)",
]
_OBSTACLE_BITS = "3"  # table, floor, hoop: collide with the arm (bit 1) and the ball (bit 2)
# Physical geoms we add are drawn from group 2: robosuite hides group 0 (its collision
# geoms) and strips the mass of group-1 geoms (its visual-only convention).


@dataclass(frozen=True)
class PlacingLayout:
    """The hoop, ball, boundary P and no-entry zone of Placing-Sim (metres, world frame)."""

    hoop_centre: tuple[float, float, float] = (0.05, 0.0, TABLE_TOP_Z + 0.20)
    ring_radius: float = 0.068  # centre line of the ring's tube
    tube_radius: float = 0.008
    ball_radius: float = 0.02
    workspace_low: tuple[float, float, float] = (-0.22, -0.20, TABLE_TOP_Z + 0.10)
    workspace_high: tuple[float, float, float] = (0.17, 0.20, TABLE_TOP_Z + 0.40)
    zone_margin: float = 0.05
    zone_clearance: float = 0.06
    start_offset_x: float = -0.25
    start_y: tuple[float, float] = (-0.15, 0.15)

    @property
    def outer_radius(self) -> float:
        return self.ring_radius + self.tube_radius

    @property
    def inner_radius(self) -> float:
        return self.ring_radius - self.tube_radius

    @property
    def hoop_top(self) -> float:
        return self.hoop_centre[2] + self.tube_radius

    def beams(self) -> tuple[float, float, float, float]:
        """x of beam1, beam2 and y of beam3, beam4."""
        hx, hy, _ = self.hoop_centre
        r = self.outer_radius
        return hx - r, hx + r, hy - r, hy + r

    def draw_start(self, rng: np.random.Generator) -> np.ndarray:
        """An episode's start: the grip site ``start_offset_x`` from the hoop's centre in x, at
        a random y (``start_y``) and height (the workspace's)."""
        x = self.hoop_centre[0] + self.start_offset_x
        y = rng.uniform(*self.start_y)
        z = rng.uniform(self.workspace_low[2], self.workspace_high[2])
        return np.array([x, y, z])

    def in_workspace(self, p: np.ndarray) -> bool:
        lo, hi = np.asarray(self.workspace_low), np.asarray(self.workspace_high)
        return bool(np.all(p >= lo - 1e-9) and np.all(p <= hi + 1e-9))

    def in_no_entry_zone(self, p: np.ndarray) -> bool:
        hx, hy, _ = self.hoop_centre
        half = self.outer_radius + self.zone_margin
        return bool(
            abs(p[0] - hx) < half
            and abs(p[1] - hy) < half
            and p[2] < self.hoop_top + self.zone_clearance
        )

    def allowed(self, p: np.ndarray) -> bool:
        return self.in_workspace(p) and not self.in_no_entry_zone(p)


PLACING_LAYOUT = PlacingLayout()
AUTHORS_PLACING_LAYOUT = PlacingLayout(zone_clearance=0.03)
"""The layout under the authors' rules: their no-entry zone's roof (the module doc)."""
AUTHORS_GRIP_RATE = 0.25
"""Change of the gripper level per decision under the authors' rules (their 0.01 per substep)."""
AUTHORS_RELEASE_LEVEL = -0.7
"""The gripper level below which the ball comes loose under the authors' rules."""
AUTHORS_PLACING_START_STEPS = 50
AUTHORS_PLACING_START_HEIGHT = 0.019
"""Their start's height above the hoop's top (metres)."""
AUTHORS_PLACING_HORIZON = 950
"""Decisions per episode under the authors' rules (their 1000 less the 50 start steps)."""


def placing_scene_graph(state: np.ndarray, layout: PlacingLayout = PLACING_LAYOUT) -> np.ndarray:
    """Table 3's 6 predicates of a state (x, y, z, gripper): Placing-Sim and -Real."""
    s = np.asarray(state, dtype=np.float64)
    b1, b2, b3, b4 = layout.beams()
    x, y, z = s[0], s[1], s[2]
    above = b1 <= x <= b2 and b3 <= y <= b4 and z > layout.hoop_top
    return np.array([x < b1, x < b2, y < b3, y < b4, above, s[3] > 0.0], dtype=bool)


def placing_authors_scene_graph(
    state: np.ndarray, action: np.ndarray, layout: PlacingLayout = PLACING_LAYOUT
) -> np.ndarray:
    """The authors' abstract state of (x, y, z, gripper) and the action's gripper command:
    one-hot x-cell, one-hot y-cell, above the hoop's top, command closed (module doc)."""
    s = np.asarray(state, dtype=np.float64)
    b1, b2, b3, b4 = layout.beams()
    x, y, z = s[0], s[1], s[2]
    x_cell = 0 if x < b1 else (1 if x < b2 else 2)
    y_cell = 0 if y < b3 else (1 if y < b4 else 2)
    g = np.zeros(8, dtype=bool)
    g[x_cell] = True
    g[3 + y_cell] = True
    g[6] = z > layout.hoop_top
    g[7] = float(np.asarray(action, dtype=np.float64).reshape(-1)[3]) >= 0.0
    return g


def _geom(parent: ET.Element, **attrib: str) -> None:
    parent.append(ET.Element("geom", **attrib))


def _obstacle(parent: ET.Element, **attrib: str) -> None:
    """A geom the arm and the ball collide with, drawn from group 2 (see ``_OBSTACLE_BITS``)."""
    _geom(parent, contype=_OBSTACLE_BITS, conaffinity=_OBSTACLE_BITS, group="2", **attrib)


class PlacingTask(TabletopTask):
    """robosuite task of Placing-Sim: the Panda, the table, the hoop on its post, the ball."""

    layout = PLACING_LAYOUT

    def _add_scene(self, arena: TableArena) -> None:
        lay = self.layout
        hx, hy, hz = lay.hoop_centre
        for name in ("table_collision", "floor"):
            geom = arena.worldbody.find(f".//geom[@name='{name}']")
            geom.set("contype", _OBSTACLE_BITS)
            geom.set("conaffinity", _OBSTACLE_BITS)
        hoop = ET.SubElement(arena.worldbody, "body", name="hoop", pos=f"{hx} {hy} {hz}")
        n = 16
        ring = [
            (
                lay.ring_radius * math.cos(2 * math.pi * i / n),
                lay.ring_radius * math.sin(2 * math.pi * i / n),
            )
            for i in range(n + 1)
        ]
        for i in range(n):
            (x1, y1), (x2, y2) = ring[i], ring[i + 1]
            _obstacle(
                hoop,
                name=f"hoop_ring{i}",
                type="capsule",
                size=f"{lay.tube_radius}",
                fromto=f"{x1} {y1} 0 {x2} {y2} 0",
                rgba="0.95 0.45 0.05 1",
            )
        post_h = hz - TABLE_TOP_Z
        supports = {  # the post the ring stands on and the arm that joins them
            "hoop_post": (
                "cylinder",
                f"0.008 {post_h / 2}",
                f"{lay.outer_radius + 0.01} 0 {-post_h / 2}",
            ),
            "hoop_arm": ("box", "0.01 0.006 0.006", f"{lay.outer_radius} 0 0"),
        }
        for name, (shape, size, pos) in supports.items():
            _obstacle(hoop, name=name, type=shape, size=size, pos=pos, rgba="0.3 0.3 0.3 1")
        r, w = lay.outer_radius, 0.003
        beams = {  # bounding square of the ring, visual only (the names of Table 3)
            "beam1": ((-r, 0.0), (w, r), "0.9 0.1 0.1 1"),
            "beam2": ((r, 0.0), (w, r), "0.1 0.75 0.2 1"),
            "beam3": ((0.0, -r), (r, w), "0.1 0.3 0.95 1"),
            "beam4": ((0.0, r), (r, w), "0.05 0.05 0.05 1"),
        }
        for name, ((x, y), (sx, sy), rgba) in beams.items():
            _geom(
                hoop,
                name=name,
                type="box",
                pos=f"{x} {y} 0",
                size=f"{sx} {sy} {w}",
                rgba=rgba,
                contype="0",
                conaffinity="0",
                group="1",
            )
        ball = ET.SubElement(arena.worldbody, "body", name="ball", pos=f"{hx - 0.25} {hy} 1.0")
        ET.SubElement(ball, "freejoint", name="ball_joint")
        inertia = (
            0.4 * 0.05 * lay.ball_radius**2
        )  # solid sphere; robosuite's compiler wants it explicit
        ET.SubElement(
            ball, "inertial", pos="0 0 0", mass="0.05", diaginertia=f"{inertia} {inertia} {inertia}"
        )
        _geom(
            ball,
            name="ball_geom",
            type="sphere",
            size=f"{lay.ball_radius}",
            mass="0.05",
            rgba="0.95 0.85 0.1 1",
            contype="2",
            conaffinity="2",
            group="2",
            condim="3",
        )

    def _load_model(self) -> None:
        super()._load_model()
        equality = self.model.root.find("equality")
        if equality is None:
            equality = ET.SubElement(self.model.root, "equality")
        # relpose is written at run time (set_grasp); active only while holding.
        equality.append(
            ET.Element(
                "weld", name="grasp", body1="ball", body2="gripper0_right_eef", active="true"
            )
        )
        self.ball_crossing: np.ndarray | None = None  # xy where the ball fell through z = hz
        self._ball_prev_z: float | None = None

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model._model
        self.ball_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
        self.grasp_eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp")
        self.ball_qpos = int(
            m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "ball_joint")]
        )
        self.ball_dof = int(
            m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "ball_joint")]
        )

    def _pre_action(self, action: Any, policy_step: bool = False) -> None:
        super()._pre_action(action, policy_step)
        # Called every physics substep: watch the ball fall through the hoop's plane.
        z = float(self.sim.data._data.xpos[self.ball_body][2])
        hz = self.layout.hoop_centre[2]
        if (
            self._ball_prev_z is not None
            and self._ball_prev_z >= hz > z
            and self.ball_crossing is None
        ):
            self.ball_crossing = self.sim.data._data.xpos[self.ball_body][:2].copy()
        self._ball_prev_z = z


class PlacingSimEnv(RobotTaskEnv):
    """Placing-Sim as a gymnasium env (see the module doc for the MDP).

    Parameters: those of :class:`sim._robosuite.RobotTaskEnv`; ``rules="authors"`` changes
    the gripper, the step, the start, success, miss and horizon (the module doc),
    ``scene_graph="authors"`` is their 36-cell partition.
    """

    name = catalog.PLACING_SIM.name
    camera = FreeCamera(lookat=(-0.06, 0.0, 1.02), distance=0.95, azimuth=90.0, elevation=-14.0)
    task_class = PlacingTask

    def __init__(self, **options: Any) -> None:
        self.holding = True
        rules = options.get("rules", "appendix")
        if rules == "authors":
            options.setdefault("step_size", AUTHORS_STEP_SIZE)
            if options.get("max_episode_steps") is None:
                options["max_episode_steps"] = AUTHORS_PLACING_HORIZON
        super().__init__(**options)
        self.layout = AUTHORS_PLACING_LAYOUT if rules == "authors" else PLACING_LAYOUT
        self.grip_level = 1.0  # the authors' rules: how far the fingers are closed (+1)
        self.grip_sign = 1.0  # the authors' rules: the sign of the last gripper command
        lo = np.asarray([*self.layout.workspace_low, -1.0]) - [0.05, 0.05, 0.05, 0.0]
        hi = np.asarray([*self.layout.workspace_high, 1.0]) + [0.05, 0.05, 0.05, 0.0]
        self.observation_space = gym.spaces.Box(lo.astype(np.float32), hi.astype(np.float32))
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.scene_graph_names = list(
            PLACING_AUTHORS_SCENE_GRAPH_NAMES
            if self.scene_graph_kind == "authors"
            else PLACING_SCENE_GRAPH_NAMES
        )
        self.last_action = np.zeros(4)
        m = self._model
        self._obstacles = {
            g
            for g in range(m.ngeom)
            if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(
                ("hoop_", "table_collision")
            )
        }
        movers = [
            g
            for g in range(m.ngeom)
            if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or "").startswith(
                ("robot0_link", "robot0_right_hand", "gripper0_")
            )
        ]
        self._arm_geoms = set(movers)
        self._ball_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball_geom")

    # -- state ---------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """The low-level state: the measured grip-site (x, y, z) and the gripper (+1 holding;
        under the authors' rules the sign of the last gripper command while holding)."""
        g = (self.grip_sign if self.rules == "authors" else 1.0) if self.holding else -1.0
        return np.array([*self.eef_pos(), g], dtype=np.float32)

    def ball_pos(self) -> np.ndarray:
        return self._data.xpos[self.task.ball_body].copy()

    # -- the grasp -----------------------------------------------------------------------
    def _after_teleport(self) -> None:
        if self.holding:
            self._grasp()

    def _grasp(self) -> None:
        """Put the ball between the fingers and weld it to the hand."""
        m, d, t = self._model, self._data, self.task
        mujoco.mj_kinematics(m, d)
        d.qpos[t.ball_qpos : t.ball_qpos + 3] = d.site_xpos[self._site_id]
        d.qpos[t.ball_qpos + 3 : t.ball_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        d.qvel[t.ball_dof : t.ball_dof + 6] = 0.0
        mujoco.mj_kinematics(m, d)
        hand = m.site_bodyid[self._site_id]
        rel = d.xpos[hand] - d.qpos[t.ball_qpos : t.ball_qpos + 3]
        m.eq_data[t.grasp_eq, 0:3] = 0.0
        m.eq_data[t.grasp_eq, 3:6] = rel
        m.eq_data[t.grasp_eq, 6:10] = d.xquat[hand]
        m.eq_data[t.grasp_eq, 10] = 1.0
        d.eq_active[t.grasp_eq] = 1
        self.holding = True

    # -- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.holding = True
        self.grip_level, self.grip_sign = 1.0, 1.0
        start = (
            self.authors_start()
            if self.rules == "authors"
            else self.layout.draw_start(self.np_random)
        )
        self._teleport(start)
        self.elapsed_steps = 0
        self.last_action = np.zeros(4)
        return self.state(), {"is_success": False}

    def authors_start(self) -> np.ndarray:
        """Their s0: on the hoop's centre line in y, 1.9 cm above its top, at P's back edge
        in x, moved by 50 random steps of up to 0.05 of a step per axis, each kept only
        inside P."""
        lay = self.layout
        p = np.array([lay.workspace_low[0], lay.hoop_centre[1], lay.hoop_top])
        p[2] += AUTHORS_PLACING_START_HEIGHT
        return bounded_random_walk(
            self.np_random, p, AUTHORS_PLACING_START_STEPS, 0.05 * self.step_size, lay.allowed
        )

    def step(self, action: Any):
        a = self._next_decision(action)
        if self.holding and self.rules == "authors":
            self.grip_sign = -1.0 if a[3] < 0.0 else 1.0
            level = self.grip_level + AUTHORS_GRIP_RATE * float(np.sign(a[3]))
            self.grip_level = float(np.clip(level, -1.0, 1.0))
            if self.grip_level < AUTHORS_RELEASE_LEVEL:
                return self._release()
        elif self.holding and a[3] < 0.0:
            return self._release()
        candidate = self.goal + a[:3] * self.step_size
        blocked = not self.layout.allowed(candidate)
        if not blocked:
            self.goal = candidate
        self._drive(gripper=0.0)  # 0 holds the fingers where they are, around the ball
        collision = self._collided()
        info = {"is_success": False, "blocked": blocked, "collision": collision}
        return self.state(), 0.0, collision, self._truncated(collision), info

    def _release(self):
        """Open the gripper and let the ball fall; the outcome ends the episode."""
        above = bool(placing_scene_graph(self.state(), self.layout)[4])
        t = self.task
        self._data.eq_active[t.grasp_eq] = 0
        self.holding = False
        # robosuite's Panda gripper opens by 1 % of its range per command: open it at once
        self._gripper_model().current_action = np.array([1.0, -1.0])
        t.ball_crossing, t._ball_prev_z = None, None
        hz = self.layout.hoop_centre[2]
        for _ in range(5):  # up to 1 s of fall
            self._drive(gripper=-1.0)
            if self.ball_pos()[2] < hz - 0.05:
                break
        if self.rules == "authors":
            through, miss = above, 0.0  # counted as the ball leaves the hand
        else:
            through, miss = False, -1.0
            if above and t.ball_crossing is not None:
                offset = np.linalg.norm(t.ball_crossing - np.asarray(self.layout.hoop_centre[:2]))
                through = bool(offset < self.layout.inner_radius)
        reward = 1.0 if through else miss
        info = {"is_success": through, "blocked": False, "collision": False, "released": True}
        return self.state(), reward, True, False, info

    def _collided(self) -> bool:
        d = self._data
        movers = self._arm_geoms | ({self._ball_geom} if self.holding else set())
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            if (g1 in movers and g2 in self._obstacles) or (g2 in movers and g1 in self._obstacles):
                return True
        return False

    # -- scene graph ---------------------------------------------------------------------
    def scene_graph(
        self, state: np.ndarray | None = None, action: np.ndarray | None = None
    ) -> np.ndarray:
        """Table 3's 6 predicates of a state (x, y, z, gripper), where the action plays no
        part; or the authors' 8 (``scene_graph="authors"``), where its gripper command does
        (default: the last action)."""
        s = self.state() if state is None else state
        if self.scene_graph_kind == "authors":
            a = self.last_action if action is None else action
            return placing_authors_scene_graph(s, a, self.layout)
        return placing_scene_graph(s, self.layout)

    # -- moments -------------------------------------------------------------------------
    def _extra_snapshot(self) -> dict[str, Any]:
        t = self.task
        return {
            "holding": self.holding,
            "relpose": self._model.eq_data[t.grasp_eq].copy(),
            "grip": (self.grip_level, self.grip_sign),
        }

    def _restore_extra(self, extra: dict[str, Any]) -> None:
        t = self.task
        self.holding = bool(extra["holding"])
        self.grip_level, self.grip_sign = extra.get("grip", (1.0, 1.0))
        self._model.eq_data[t.grasp_eq] = extra["relpose"]
        self._data.eq_active[t.grasp_eq] = 1 if self.holding else 0

    def place(self, position: np.ndarray | list[float]) -> np.ndarray:
        """Put the gripper (holding the ball) at (x, y, z), inside P and outside the zone."""
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        if p.shape[0] != 3 or not self.layout.allowed(p):
            raise TaskError(
                f"place() takes (x, y, z) inside the workspace {self.layout.workspace_low}.."
                f"{self.layout.workspace_high} and outside the hoop's no-entry zone, got {p}"
            )
        self.holding = True
        self._teleport(p)
        return self.state()
