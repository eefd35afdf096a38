"""Shared pieces of the Sim task tests: a module-wide task env and its geoms' places.

from tests.sim_env import geom_pos, task_env_fixture
env = task_env_fixture("placing-sim")   # the module's ``env`` fixture
geom_pos(env, "beam1")                   # the geom's world position (x, y, z)
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import sim


def task_env_fixture(task: str):  # noqa: ANN201 (a pytest fixture)
    """A module-scoped fixture: ``sim.make(task)`` reset with seed 0, closed at the end."""

    @pytest.fixture(scope="module")
    def env():
        e = sim.make(task)
        e.reset(seed=0)
        yield e
        e.close()

    return env


def geom_pos(env, name: str) -> np.ndarray:
    """Where the geom ``name`` is in the env's MuJoCo model (world x, y, z; a copy)."""
    gid = mujoco.mj_name2id(env._model, mujoco.mjtObj.mjOBJ_GEOM, name)
    return env._data.geom_xpos[gid].copy()
