"""A study on Reaching-Real against the simulated arm: the setup and what the study leaves.

with arm_with_experimenter(run_cli, data, tmp_path) as (arm, cal, cal_path):
    server = live_server(data, learner_factory=None, robot=cal_path)
    ... login(http, "exp", "arm-pass-1") ...
    rows = export_rows(http, study_id, "responses")
ok, frame = first_clip_frame(data)
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import httpx
import numpy as np

from sim.real.armsim import SimulatedArm
from sim.real.calibration import Calibration


@contextmanager
def arm_with_experimenter(
    run_cli: Callable, data: Path, tmp_path: Path
) -> Iterator[tuple[SimulatedArm, Calibration, Path]]:
    """The experimenter ``exp`` (password ``arm-pass-1``) made by ``dualguide admin create``
    in ``data``, then the simulated Reaching arm: (arm, its calibration with the arm's
    camera stream, that calibration saved as ``tmp_path/arm.json``)."""
    made = run_cli(
        "admin", "create", "--data-dir", str(data), "--username", "exp", "--password", "arm-pass-1"
    )
    assert made.returncode == 0, made.stderr
    with SimulatedArm("reaching") as arm:
        cal = dataclasses.replace(arm.calibration, camera=arm.stream_url)
        yield arm, cal, cal.save(tmp_path / "arm.json")


def export_rows(http: httpx.Client, study_id: int, what: str) -> list[dict[str, str]]:
    """The rows of a study's CSV export ``what`` (``trials``, ``responses``)."""
    text = http.get(f"/admin/studies/{study_id}/export/{what}.csv").text
    return list(csv.DictReader(io.StringIO(text)))


def first_clip_frame(data: Path) -> tuple[bool, np.ndarray | None]:
    """The first frame of the first query clip in the data folder: (read, frame)."""
    clips = sorted((data / "clips").rglob("*.mp4"))
    assert clips, "no query clip was written"
    cap = cv2.VideoCapture(str(clips[0]))
    ok, frame = cap.read()
    cap.release()
    return ok, frame
