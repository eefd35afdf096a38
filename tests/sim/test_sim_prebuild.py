"""Envs built ahead (``sim.registry.prebuild``): handed out once each, the same as a fresh
build, and each forked child gets its own copy (the trial workers' fork server builds them)."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest

import sim
from sim import registry


@pytest.fixture
def clean_stash():
    saved = {k: list(v) for k, v in registry._PREBUILT.items()}
    registry._PREBUILT.clear()
    yield registry._PREBUILT
    for envs in registry._PREBUILT.values():
        for env in envs:
            env.close()
    registry._PREBUILT.clear()
    registry._PREBUILT.update(saved)


def _rollout(env, seed: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(5):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(obs)
    return np.stack(out)


def test_prebuilt_envs_are_handed_out_once_and_behave_as_fresh_ones(clean_stash) -> None:
    assert registry.prebuild("reaching-sim", 2) == 2
    ahead = list(clean_stash["reaching-sim"])
    with_kwargs = sim.make("reaching-sim", render_size=(160, 120))  # kwargs: never a prebuilt one
    assert all(with_kwargs is not env for env in ahead)
    first, second = sim.make("reaching"), sim.make("reaching-sim")  # aliases share the stash
    assert {id(first), id(second)} == {id(env) for env in ahead}
    fresh = sim.make("reaching-sim")
    assert all(fresh is not env for env in ahead) and clean_stash["reaching-sim"] == []
    np.testing.assert_allclose(_rollout(first, 3), _rollout(fresh, 3), rtol=0, atol=1e-9)
    for env in (with_kwargs, first, second, fresh):
        env.close()


def test_a_real_task_cannot_be_built_ahead(clean_stash) -> None:
    with pytest.raises(sim.TaskError, match="not ahead"):
        registry.prebuild("reaching-real", 1)


def _child_takes_one(queue) -> None:  # noqa: ANN001
    env = sim.make("reaching-sim")
    queue.put((len(registry._PREBUILT["reaching-sim"]), _rollout(env, 4).tolist()))


def test_each_forked_child_gets_its_own_copy(clean_stash) -> None:
    registry.prebuild("reaching-sim", 1)
    ctx = mp.get_context("fork")
    results = []
    for _ in range(2):
        queue = ctx.Queue()
        child = ctx.Process(target=_child_takes_one, args=(queue,))
        child.start()
        results.append(queue.get(timeout=120))
        child.join(timeout=60)
        assert child.exitcode == 0
    # each child took the prebuilt env (none left in it); the parent still has its own
    assert [left for left, _ in results] == [0, 0]
    assert len(clean_stash["reaching-sim"]) == 1
    np.testing.assert_allclose(results[0][1], results[1][1], rtol=0, atol=1e-9)
    fresh = sim.make("reaching-sim", render_size=(320, 240))
    np.testing.assert_allclose(results[0][1], _rollout(fresh, 4), rtol=0, atol=1e-9)
    fresh.close()


def test_a_prebuilt_env_has_its_first_frames_gl_free_work_done(clean_stash) -> None:
    """prebuild coarsens the visual meshes ahead (``prepare_frames``, no GL context): the
    prebuilt env's frames equal a fresh env's, whose first frame does that work itself."""
    registry.prebuild("reaching-sim", 1)
    ahead = sim.make("reaching-sim")
    fresh = sim.make("reaching-sim")
    assert ahead.unwrapped._meshes_cell is not None and fresh.unwrapped._meshes_cell is None
    faces_ahead = int(ahead.unwrapped._model.mesh_facenum.sum())
    assert faces_ahead < int(fresh.unwrapped._model.mesh_facenum.sum())
    ahead.unwrapped.prepare_frames()  # idempotent: nothing coarsened twice
    assert int(ahead.unwrapped._model.mesh_facenum.sum()) == faces_ahead
    frames = []
    for env in (ahead, fresh):
        env.reset(seed=2)
        env.step(np.full(env.action_space.shape, 0.5))
        frames.append(np.asarray(env.render()))
    assert int(fresh.unwrapped._model.mesh_facenum.sum()) == faces_ahead
    assert frames[0].std() > 0 and np.array_equal(frames[0], frames[1])
    for env in (ahead, fresh):
        env.close()
