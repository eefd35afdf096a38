"""Clips: the MP4 is H.264 a browser can play, has every frame, and shows the robot moving."""

from __future__ import annotations

import av
import numpy as np
import pytest
from typer.testing import CliRunner

import sim
from app.cli import cli
from sim.clips import ClipError, clip_of_snapshots, encode_mp4, render_snapshots, rollout_frames


class Decoded:
    """What a player sees of an MP4: its video stream's codec, format, size, rate."""

    def __init__(self, stream) -> None:
        self.codec = stream.codec_context.name
        self.pix_fmt = stream.codec_context.pix_fmt
        self.width, self.height = stream.width, stream.height
        self.rate = float(stream.average_rate)


def decode(path) -> tuple[Decoded, list[np.ndarray]]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
        return Decoded(stream), frames


@pytest.fixture(scope="module")
def reaching():
    e = sim.make("reaching-sim")
    yield e
    e.close()


def test_reaching_clip_decodes_as_h264_with_every_frame(reaching, tmp_path):
    frames = rollout_frames(reaching, steps=10, seed=4)
    path = encode_mp4(frames, tmp_path / "reach.mp4", fps=reaching.decision_hz)
    stream, decoded = decode(path)
    assert stream.codec == "h264"
    assert stream.pix_fmt == "yuv420p"
    assert (stream.width, stream.height) == (320, 240)
    assert stream.rate == pytest.approx(5.0)
    assert len(decoded) == 11
    assert all(f.std() > 10 for f in decoded)  # not blank
    moved = [
        np.abs(a.astype(int) - b.astype(int)).mean()
        for a, b in zip(decoded[:-1], decoded[1:], strict=True)
    ]
    assert max(moved) > 0.5  # the robot moves between frames
    # faithful to the rendered frames (lossy, but close)
    assert np.abs(decoded[0].astype(int) - frames[0].astype(int)).mean() < 6
    data = path.read_bytes()
    assert data.index(b"moov") < data.index(b"mdat")  # +faststart: playable while loading


def test_render_snapshots_replays_stored_moments(reaching):
    reaching.reset(seed=5)
    snaps, frames = [], []
    for a in ([1, 0], [1, 0], [0, 1]):
        reaching.step(a)
        snaps.append(reaching.snapshot())
        frames.append(reaching.render())
    reaching.step([-1, -1])
    now = reaching.render()
    replayed = render_snapshots(reaching, snaps)
    assert all(np.array_equal(a, b) for a, b in zip(replayed, frames, strict=True))
    assert np.array_equal(reaching.render(), now)  # the present moment is back


def test_clip_of_snapshots_plays_in_real_time(tmp_path):
    env = sim.make("lunar-lander")
    env.reset(seed=2)
    snaps = []
    for _ in range(12):
        env.step([0.6, 0.0])
        snaps.append(env.snapshot())
    stream, decoded = decode(clip_of_snapshots(env, snaps, tmp_path / "fragment.mp4"))
    assert stream.codec == "h264" and stream.rate == pytest.approx(50.0)
    assert len(decoded) == 12
    assert np.abs(decoded[0].astype(int) - decoded[-1].astype(int)).mean() > 0.05


def test_odd_frame_sizes_are_made_even(tmp_path):
    frames = [np.full((241, 321, 3), i * 20, dtype=np.uint8) for i in range(5)]
    stream, decoded = decode(encode_mp4(frames, tmp_path / "odd.mp4", fps=10))
    assert (stream.width, stream.height) == (320, 240) and len(decoded) == 5


def test_bad_frames_raise_clip_error(tmp_path):
    with pytest.raises(ClipError):
        encode_mp4([], tmp_path / "none.mp4", fps=10)
    with pytest.raises(ClipError):
        encode_mp4([np.zeros((10, 10), dtype=np.uint8)], tmp_path / "gray.mp4", fps=10)


def test_clip_command_writes_a_playable_clip(tmp_path):
    out = tmp_path / "ll.mp4"
    result = CliRunner().invoke(
        cli, ["clip", "--task", "lunar-lander", "--steps", "25", "--out", str(out), "--seed", "3"]
    )
    assert result.exit_code == 0, result.output
    stream, decoded = decode(out)
    assert stream.codec == "h264" and len(decoded) == 26
    assert stream.rate == pytest.approx(50.0)
    assert np.abs(decoded[0].astype(int) - decoded[-1].astype(int)).mean() > 0.1


def test_clip_command_rejects_an_unknown_task(tmp_path):
    result = CliRunner().invoke(cli, ["clip", "--task", "pong", "--out", str(tmp_path / "x.mp4")])
    assert result.exit_code != 0
    assert "unknown task" in result.output
