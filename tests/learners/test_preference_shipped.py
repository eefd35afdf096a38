"""Shipped trajectory pools: lossless encoding, checked checksums, and no collection when shipped."""

import dataclasses
import json

import numpy as np
import pytest

import sim
from learners.preference import pool as pool_module
from learners.preference import preset
from learners.preference.features import feature_spec
from learners.preference.pool import POOL_VERSION, collect_pool, load_or_collect_pool
from learners.preference.shipped import (
    SHIPPED_DIR,
    ShippedPoolError,
    decode,
    encode,
    load_shipped,
    pool_name,
    read_manifest,
    sha256,
    ship,
)

TASK = "lunar-lander"


def same(x, y, where="snapshot"):
    """Field-by-field equality (NumPy scalars may come back as equal Python scalars)."""
    if dataclasses.is_dataclass(x):
        assert type(x) is type(y), where
        for f in dataclasses.fields(x):
            same(getattr(x, f.name), getattr(y, f.name), f"{where}.{f.name}")
    elif isinstance(x, dict):
        assert list(x) == list(y), where
        for k in x:
            same(x[k], y[k], f"{where}[{k!r}]")
    elif isinstance(x, (tuple, list)):
        assert type(x) is type(y) and len(x) == len(y), where
        for i, (a, b) in enumerate(zip(x, y, strict=True)):
            same(a, b, f"{where}[{i}]")
    elif isinstance(x, np.ndarray):
        assert x.dtype == y.dtype and np.array_equal(x, y), where
    else:
        assert x == y, where


@pytest.fixture(scope="module")
def small_pool():
    return collect_pool(TASK, n=3, seed=4, horizon=40, progress=False)


def test_encoding_is_lossless_and_restores_the_same_moment(small_pool):
    back = decode(encode(small_pool))
    assert back.task == TASK and back.meta == small_pool.meta
    assert back.feature_names == small_pool.feature_names
    for a, b in zip(small_pool.trajectories, back.trajectories, strict=True):
        for k in ("states", "actions", "abstract_states", "phi", "env_rewards"):
            assert getattr(a, k).dtype == getattr(b, k).dtype
            assert np.array_equal(getattr(a, k), getattr(b, k))
        assert (a.success, a.policy) == (b.success, b.policy)
        for s, t in zip(a.snapshots, b.snapshots, strict=True):
            same(s, t)
    # A decoded snapshot is a real one: the environment restored from it is at that moment.
    env = sim.make(TASK)
    env.reset(seed=0)
    original = small_pool.trajectories[0].snapshots[5]
    env.restore(back.trajectories[0].snapshots[5])
    same(original, env.snapshot())
    env.close()


def test_ship_checks_checksum_and_features(small_pool, tmp_path):
    name = pool_name(TASK, 3, 4, 40, POOL_VERSION)
    entry = ship(small_pool, name, tmp_path)
    assert entry["sha256"] == sha256(tmp_path / entry["file"])
    assert entry["steps"] == sum(len(t) for t in small_pool.trajectories)
    names = list(feature_spec(TASK).names)
    assert len(load_shipped(name, names, tmp_path)) == 3
    with pytest.raises(ShippedPoolError, match="features"):
        load_shipped(name, names[::-1], tmp_path)
    data = bytearray((tmp_path / entry["file"]).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (tmp_path / entry["file"]).write_bytes(bytes(data))
    with pytest.raises(ShippedPoolError, match="SHA-256.*preference-pool --task lunar-lander"):
        load_shipped(name, names, tmp_path)


def test_manifest_matches_the_shipped_files():
    manifest = read_manifest()
    assert manifest["pools"], "no shipped pools"
    for task in ("lunar-lander", "reaching-sim", "placing-sim"):
        cfg = preset(task)
        name = pool_name(task, cfg.pool_size, cfg.pool_seed, cfg.pool_horizon, POOL_VERSION)
        entry = manifest["pools"][name]
        path = SHIPPED_DIR / entry["file"]
        assert path.stat().st_size == entry["bytes"] < 4_000_000
        assert sha256(path) == entry["sha256"]
        assert entry["feature_names"] == list(feature_spec(task).names)
        assert (entry["n"], entry["seed"], entry["horizon"]) == (
            cfg.pool_size,
            cfg.pool_seed,
            cfg.pool_horizon,
        )
    assert json.loads((SHIPPED_DIR / "manifest.json").read_text()) == manifest


def test_a_shipped_pool_is_loaded_not_collected(tmp_path, monkeypatch):
    def no_collection(*args, **kwargs):
        raise AssertionError("a shipped pool must not be collected")

    monkeypatch.setattr(pool_module, "collect_pool", no_collection)
    cfg = preset(TASK)
    pool = load_or_collect_pool(TASK, cfg.pool_size, cfg.pool_seed, tmp_path, cfg.pool_horizon)
    assert len(pool) == 120 and pool.meta["version"] == POOL_VERSION
    assert not any(tmp_path.iterdir())  # nothing cached: it came from the package
    # any other pool is still collected (here: refused by the stand-in)
    with pytest.raises(AssertionError, match="must not be collected"):
        load_or_collect_pool(TASK, 5, cfg.pool_seed, tmp_path, cfg.pool_horizon)
