"""Oracle training the authors' way on the real Reaching-Sim: sparse reward, their task rules,
and a run that stops resumes from its last evaluation with its replay buffer."""

from __future__ import annotations

import dataclasses
import gzip
import json
import shutil

import numpy as np
import pytest

from experiments.evaluative.oracle_training import AUTHORS_ORACLE_PRESETS, WideStarts, train_oracle
from learners.evaluative.tasks import make_env


def tiny(total_steps: int):
    return dataclasses.replace(
        AUTHORS_ORACLE_PRESETS["reaching-sim"],
        total_steps=total_steps,
        net_arch=(8,),
        batch_size=16,
        eval_every=20,
        eval_episodes=1,
        eval_max_steps=5,
    )


def test_authors_preset_is_their_recipe():
    c = AUTHORS_ORACLE_PRESETS["reaching-sim"]
    assert (c.total_steps, c.learning_rate, c.batch_size, c.tau) == (150_000, 7.5e-4, 512, 0.01)
    assert (c.learning_starts, c.gradient_steps, c.reward_scale) == (0, 1, 10.0)
    assert not c.shaped and c.task_rules == "authors" and c.target_success is None
    assert AUTHORS_ORACLE_PRESETS["placing-sim"].reward_scale == 100.0


def test_a_stopped_run_resumes_with_its_buffer(tmp_path):
    out = tmp_path / "reaching-sim-authors"
    first = train_oracle("reaching-sim", out, tiny(40), seed=0)
    assert first["trained_steps"] == 40
    assert (out / "last.zip").exists() and (out / "last_buffer.pkl").exists()
    # the committed form of a training state: the buffer gzipped
    with (
        open(out / "last_buffer.pkl", "rb") as src,
        gzip.open(out / "last_buffer.pkl.gz", "wb") as dst,
    ):
        shutil.copyfileobj(src, dst)
    (out / "last_buffer.pkl").unlink()
    second = train_oracle("reaching-sim", out, tiny(60), seed=0)
    assert second["trained_steps"] == 60
    steps = [json.loads(line)["step"] for line in (out / "log.jsonl").read_text().splitlines()]
    assert steps == [20, 40, 60]


def test_wide_starts_spread_over_p_outside_the_target():
    env = WideStarts(make_env("reaching-sim", rules="authors"), 1.0, seed=0)
    lay = env.unwrapped.layout
    starts = np.array([env.reset(seed=i)[0] for i in range(12)])
    assert all(lay.in_workspace(s) and not lay.in_target(s) for s in starts)
    assert np.all(np.std(starts, axis=0) > 0.05)  # the task's own start: sd 3 mm
    narrow = WideStarts(env.env, 0.0, seed=0)
    own = np.array([narrow.reset(seed=i)[0] for i in range(4)])
    assert np.all(np.abs(own - env.unwrapped.home_xy) < 0.02)
    with pytest.raises(ValueError, match="within"):
        WideStarts(env.env, 1.5, seed=0)
    env.close()


def test_a_wide_start_run_trains(tmp_path):
    config = dataclasses.replace(tiny(20), wide_starts=0.5)
    result = train_oracle("reaching-sim", tmp_path / "wide", config, seed=0)
    assert result["trained_steps"] == 20 and result["config"]["wide_starts"] == 0.5


def test_full_budget_trains_past_the_target(tmp_path):
    from experiments.evaluative.commands import oracle_config

    preset, folder = oracle_config("lunar-lander", tmp_path)
    assert preset.target_return == 250.0 and folder == tmp_path / "lunar-lander"
    full, folder = oracle_config("lunar-lander", tmp_path, full_budget=True)
    assert (full.target_return, full.target_success) == (None, None)
    assert full.total_steps == preset.total_steps and folder == tmp_path / "lunar-lander-full"
    wide, folder = oracle_config("reaching-sim", tmp_path, "authors", 10, 0.5, True)
    assert (wide.total_steps, wide.wide_starts) == (10, 0.5)
    assert folder == tmp_path / "reaching-sim-authors-wide50-full"
    with pytest.raises(ValueError, match="reaching-sim only"):
        oracle_config("lunar-lander", tmp_path, wide_starts=0.5)
    with pytest.raises(ValueError, match="no authors' oracle preset"):
        oracle_config("lunar-lander", tmp_path, "authors")
    # a run that stops nowhere trains its whole budget though every evaluation succeeds
    tiny_full = dataclasses.replace(tiny(40), target_success=0.0)
    stopped = train_oracle("reaching-sim", tmp_path / "stops", tiny_full, seed=0)
    assert stopped["trained_steps"] == 20  # the first evaluation reached the target
    unstopped = dataclasses.replace(tiny_full, target_success=None)
    assert (
        train_oracle("reaching-sim", tmp_path / "goes-on", unstopped, seed=0)["trained_steps"] == 40
    )
