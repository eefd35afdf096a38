"""Lunar-Lander (appendix 1.1): gymnasium's LunarLanderContinuous and its scene graph (Table 1).

The appendix names ``LunarLanderContinuous-v2``; gymnasium 1.x ships the same task as v3.
We hold gymnasium's unwrapped ``LunarLander(continuous=True)`` and run the horizon
ourselves (1000 steps, gymnasium's own limit for the task), reported as ``truncated``.

Scene graph (Table 1). The table lists **12** predicates (dimensions 0-11) although its
caption says 11: all 12 are implemented. They are computed from the env's normalised
observation ``s = (x, y, vx, vy, angle, angular velocity, leg contact, leg contact)`` and
the action, with the flags and the pad read from the gymnasium env (``helipad_x1``,
``helipad_x2``, ``helipad_y``; the flag poles stand at ``helipad_x1/x2`` and are 50 px
tall). gymnasium's world -> observation conversion (``W = 600/30``, ``H = 400/30`` world
units, ``LEG_DOWN = 18/30``)::

    x_obs = (x_world - W/2) / (W/2)
    y_obs = (y_world - (helipad_y + LEG_DOWN)) / (H/2)

so flag1 is at ``x_obs = -0.2``, flag2 at ``+0.2``, the flag tops at ``y_obs = 0.16``, the
pad surface at ``y_obs = -0.09`` and the pad centre at ``x_obs = 0``. Our readings:

- ``left(lander, flag1|flag2)``: ``x_obs`` < the flag's ``x_obs``;
- ``above(lander, flags)``: ``y_obs`` > the flag tops;
- ``left(lander, pad)``: ``x_obs`` < the pad's centre (left of the flags' midpoint);
- ``above(lander, pad)``: between the two flags and higher than the pad surface;
- ``upright(lander)``: ``|angle| <= 0.5`` rad;
- ``on(mainEngine)``: ``a[0] > 0``; ``on(leftEngine)``: ``a[1] < -0.5``;
  ``on(rightEngine)``: ``a[1] > 0.5`` (the appendix's action description);
- ``contact(leftLeg|rightLeg, ground)``: the leg that is on the left (right) of the
  screen. gymnasium's ``legs[0]`` (observation index 6) hangs on the screen's *right*
  side, so leftLeg reads index 7 and rightLeg index 6;
- ``fast(lander)``: the norm of the normalised velocity ``(vx, vy)`` exceeds 1.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d import lunar_lander as ll

from sim import catalog
from sim.base import DEFAULT_RENDER_SIZE, TaskEnv, TaskError, check_action

LUNAR_LANDER_SCENE_GRAPH_NAMES: list[str] = list(catalog.LUNAR_LANDER.scene_graph_names)
_W = ll.VIEWPORT_W / ll.SCALE
_H = ll.VIEWPORT_H / ll.SCALE
_FLAG_HEIGHT = 50 / ll.SCALE  # gymnasium draws the poles 50 px tall


@dataclass(frozen=True)
class LanderLandmarks:
    """Flags and pad of the env, in the normalised observation coordinates."""

    flag1_x: float
    flag2_x: float
    flags_top_y: float
    pad_y: float

    @property
    def pad_centre_x(self) -> float:
        return 0.5 * (self.flag1_x + self.flag2_x)


@dataclass
class _BodyState:
    position: tuple[float, float]
    angle: float
    linear_velocity: tuple[float, float]
    angular_velocity: float


@dataclass
class LunarLanderSnapshot:
    """A moment of a Lunar-Lander episode: the terrain seed and the bodies' states."""

    episode_seed: int
    bodies: list[_BodyState]  # lander, legs[0], legs[1]
    ground_contact: tuple[bool, bool]
    game_over: bool
    prev_shaping: float | None
    rng_state: dict[str, Any]
    elapsed_steps: int
    last_action: np.ndarray


def _fit(frame: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Scale gymnasium's 600x400 frame into ``size`` keeping its aspect; the spare rows go
    above it (black, like the sky), spare columns evenly to both sides."""
    width, height = size
    scale = min(width / frame.shape[1], height / frame.shape[0])
    w, h = max(1, round(frame.shape[1] * scale)), max(1, round(frame.shape[0] * scale))
    resized = cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA)
    out = np.zeros((height, width, 3), dtype=np.uint8)
    left = (width - w) // 2
    out[height - h :, left : left + w] = resized
    return out


def _to_world(x_obs: float, y_obs: float, helipad_y: float) -> tuple[float, float]:
    return x_obs * (_W / 2) + _W / 2, y_obs * (_H / 2) + helipad_y + ll.LEG_DOWN / ll.SCALE


class LunarLanderEnv(TaskEnv):
    """Lunar-Lander of the appendix: gymnasium's continuous lander plus its Table 1 scene graph.

    Parameters:
        max_episode_steps: horizon, reported as ``truncated`` (gymnasium's 1000 by default)
        render_size: (width, height) of ``render()`` frames (gymnasium's 600x400 scaled
            to fit, aspect kept: 320x240 shows it at 320x213 under a strip of sky)
    """

    name = catalog.LUNAR_LANDER.name
    decision_hz = ll.FPS  # 50 Hz: one decision per physics step

    def __init__(
        self,
        max_episode_steps: int = 1000,
        render_size: tuple[int, int] = DEFAULT_RENDER_SIZE,
    ) -> None:
        super().__init__(max_episode_steps, render_size)
        # Stepped without a render mode: gymnasium then makes no exhaust particles, which
        # would pile up as bodies when nobody renders (they only age in render()).
        self._lander = ll.LunarLander(continuous=True, render_mode=None)
        self.observation_space = self._lander.observation_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.scene_graph_names = list(LUNAR_LANDER_SCENE_GRAPH_NAMES)
        self._seeds = np.random.default_rng()
        self._episode_seed = -1
        self._state = np.zeros(8, dtype=np.float32)
        self.last_action = np.zeros(2)
        self.landmarks = self._read_landmarks()

    # -- gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._seeds = np.random.default_rng(seed)
        self._episode_seed = int(self._seeds.integers(2**31 - 1))
        self._state, _ = self._lander.reset(seed=self._episode_seed)
        self.landmarks = self._read_landmarks()
        self.elapsed_steps = 0
        self.last_action = np.zeros(2)
        return self._state.copy(), {"is_success": False}

    def step(self, action):
        a = check_action(self.action_space, action)
        state, reward, terminated, _, info = self._lander.step(a.astype(np.float32))
        self._state = state
        self.last_action = a
        self.elapsed_steps += 1
        landed = bool(terminated and not self._lander.lander.awake and not self._lander.game_over)
        info = {**info, "is_success": landed}
        return state.copy(), float(reward), bool(terminated), self._truncated(terminated), info

    def render(self) -> np.ndarray:
        self._lander.render_mode = "rgb_array"
        try:
            frame = self._lander.render()
        finally:
            self._lander.render_mode = None
        if (frame.shape[1], frame.shape[0]) != self.render_size:
            frame = _fit(frame, self.render_size)
        return np.ascontiguousarray(frame, dtype=np.uint8)

    def close(self) -> None:
        self._lander.close()

    # -- scene graph --------------------------------------------------------------------
    def _read_landmarks(self) -> LanderLandmarks:
        env = self._lander
        if env.moon is None:  # landmarks exist after the first reset
            env.reset(seed=0)
        x_obs = [(x - _W / 2) / (_W / 2) for x in (env.helipad_x1, env.helipad_x2)]
        y0 = env.helipad_y + ll.LEG_DOWN / ll.SCALE
        return LanderLandmarks(
            flag1_x=x_obs[0],
            flag2_x=x_obs[1],
            flags_top_y=(env.helipad_y + _FLAG_HEIGHT - y0) / (_H / 2),
            pad_y=(env.helipad_y - y0) / (_H / 2),
        )

    def scene_graph(
        self, state: np.ndarray | None = None, action: np.ndarray | None = None
    ) -> np.ndarray:
        """Table 1's 12 predicates of a (normalised observation, action) pair."""
        s = self._state if state is None else np.asarray(state, dtype=np.float64)
        a = self.last_action if action is None else np.asarray(action, dtype=np.float64)
        lm = self.landmarks
        x, y = s[0], s[1]
        return np.array(
            [
                x < lm.flag1_x,
                x < lm.flag2_x,
                y > lm.flags_top_y,
                x < lm.pad_centre_x,
                lm.flag1_x <= x <= lm.flag2_x and y > lm.pad_y,
                abs(s[4]) <= 0.5,
                a[0] > 0.0,
                a[1] < -0.5,
                a[1] > 0.5,
                s[7] > 0.5,  # legs[1]: the leg on the screen's left
                s[6] > 0.5,  # legs[0]: the leg on the screen's right
                math.hypot(s[2], s[3]) > 1.0,
            ],
            dtype=bool,
        )

    # -- moments ------------------------------------------------------------------------
    def _bodies(self) -> list[Any]:
        return [self._lander.lander, *self._lander.legs]

    def snapshot(self) -> LunarLanderSnapshot:
        env = self._lander
        return LunarLanderSnapshot(
            episode_seed=self._episode_seed,
            bodies=[
                _BodyState(
                    (b.position[0], b.position[1]),
                    float(b.angle),
                    (b.linearVelocity[0], b.linearVelocity[1]),
                    float(b.angularVelocity),
                )
                for b in self._bodies()
            ],
            ground_contact=(bool(env.legs[0].ground_contact), bool(env.legs[1].ground_contact)),
            game_over=bool(env.game_over),
            prev_shaping=env.prev_shaping,
            rng_state=env.np_random.bit_generator.state,
            elapsed_steps=self.elapsed_steps,
            last_action=self.last_action.copy(),
        )

    def restore(self, snapshot: LunarLanderSnapshot) -> None:
        """Return to a snapshot: the frame is identical; stepping on from it matches the
        original run to ~1e-6 (Box2D's contact warm-start caches are not captured)."""
        env = self._lander
        if snapshot.episode_seed != self._episode_seed or env.moon is None:
            env.reset(seed=snapshot.episode_seed)  # rebuilds that episode's terrain
            self._episode_seed = snapshot.episode_seed
        for body, st in zip(self._bodies(), snapshot.bodies, strict=True):
            body.position = st.position
            body.angle = st.angle
            body.linearVelocity = st.linear_velocity
            body.angularVelocity = st.angular_velocity
            body.awake = True
        env.legs[0].ground_contact, env.legs[1].ground_contact = snapshot.ground_contact
        env.game_over = snapshot.game_over
        env.prev_shaping = snapshot.prev_shaping
        env.np_random.bit_generator.state = snapshot.rng_state
        self.elapsed_steps = snapshot.elapsed_steps
        self.last_action = snapshot.last_action.copy()
        self._state = self._observe()

    def place(self, position: np.ndarray | list[float]) -> np.ndarray:
        """Put the lander at ``(x_obs, y_obs[, angle])`` at rest; returns the observation.

        Meant for positions in the air: leg contacts read False until a step detects them.
        """
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        if p.shape[0] not in (2, 3):
            raise TaskError(f"place() takes (x, y) or (x, y, angle) in observation units, got {p}")
        env = self._lander
        body = env.lander
        angle = float(p[2]) if p.shape[0] == 3 else 0.0
        legs = [(body.GetLocalPoint(leg.position), leg.angle - body.angle) for leg in env.legs]
        body.position = _to_world(p[0], p[1], env.helipad_y)
        body.angle = angle
        for leg, (local, rel_angle) in zip(env.legs, legs, strict=True):
            leg.position = body.GetWorldPoint(local)
            leg.angle = angle + rel_angle
        for b in self._bodies():
            b.linearVelocity = (0.0, 0.0)
            b.angularVelocity = 0.0
            b.awake = True
        env.legs[0].ground_contact = env.legs[1].ground_contact = False
        env.game_over = False
        env.prev_shaping = None
        self._state = self._observe()
        return self._state.copy()

    def _observe(self) -> np.ndarray:
        """gymnasium's observation formula, for a state we set rather than stepped to."""
        env = self._lander
        pos, vel = env.lander.position, env.lander.linearVelocity
        return np.array(
            [
                (pos.x - _W / 2) / (_W / 2),
                (pos.y - (env.helipad_y + ll.LEG_DOWN / ll.SCALE)) / (_H / 2),
                vel.x * (_W / 2) / ll.FPS,
                vel.y * (_H / 2) / ll.FPS,
                env.lander.angle,
                20.0 * env.lander.angularVelocity / ll.FPS,
                1.0 if env.legs[0].ground_contact else 0.0,
                1.0 if env.legs[1].ground_contact else 0.0,
            ],
            dtype=np.float32,
        )
