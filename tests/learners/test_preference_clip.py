"""A fragment of a pooled Reaching-Sim trajectory renders to a playable H.264 clip."""

import av
import numpy as np

import sim
from learners.preference import load_or_collect_pool
from learners.preference.clips import fragment_clip, render_fragment


def test_pool_fragment_renders_to_clip(tmp_path):
    pool = load_or_collect_pool(
        "reaching-sim", n=2, seed=0, cache_dir=tmp_path / "pools", horizon=8, progress=False
    )
    # the cached pool (pickled snapshots) is what a server process loads later
    pool = load_or_collect_pool(
        "reaching-sim", n=2, seed=0, cache_dir=tmp_path / "pools", horizon=8, progress=False
    )
    traj = max(range(len(pool)), key=lambda i: len(pool.trajectories[i]))
    end = min(4, len(pool.trajectories[traj]))
    env = sim.make("reaching-sim", render_size=(160, 120))
    frames = render_fragment(env, pool, traj, 0, end)
    assert frames.shape == (end, 120, 160, 3)
    if end > 1:  # the gripper moves between steps, so the frames differ
        assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0
    path = fragment_clip(env, pool, traj, 0, end, tmp_path / "clip.mp4")
    with av.open(str(path)) as f:
        stream = f.streams.video[0]
        assert stream.codec_context.name == "h264"
        decoded = [fr.to_ndarray(format="rgb24") for fr in f.decode(stream)]
    assert len(decoded) == end
    assert decoded[0].shape == (120, 160, 3)
    env.close()
