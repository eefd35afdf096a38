"""An evaluative Reaching-Real study on the simulated arm, end to end.

The real server (subprocess, real learners: DREF and EF-50 at 8 steps per trial) on
the simulated Franka arm (franky-sim on loopback, its MJPEG camera for the clips): a bot
participant goes from the instructions to the thanks page while a second participant
waits for the robot; then the second one's trial holds the arm, the experimenter's STOP
(clicked on the study page in Chromium) stops it within one step and pauses the trial, and
resume lets it go on to the end.
"""

from __future__ import annotations

import threading
import time

import httpx
import numpy as np
import pytest
from experimenter_login import link_tokens, login, new_study
from playwright.sync_api import expect

from app.bot import run_bot
from sim.real.armsim import SimulatedArm
from tests.arm_study import arm_with_experimenter, export_rows, first_clip_frame

pytestmark = [pytest.mark.armsim, pytest.mark.timeout(600)]


def _state(http: httpx.Client, token: str) -> dict:
    return http.get(f"/p/{token}/api/state").json()


def _wait(what, timeout: float = 120.0, period: float = 0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = what()
        if out:
            return out
        time.sleep(period)
    raise AssertionError(f"timed out waiting for {what.__doc__ or what}")


def _tcp(arm: SimulatedArm) -> np.ndarray:
    return np.asarray(arm.health()["tcp"])


def _sim_wait(arm: SimulatedArm, sim_time: float) -> np.ndarray:
    """The end effector once the simulator's clock has reached ``sim_time``."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        h = arm.health()
        if h["time"] >= sim_time:
            return np.asarray(h["tcp"])
        time.sleep(0.02)
    raise AssertionError("the simulator's clock stopped")


def _diagnosis(data, arm: SimulatedArm) -> str:
    """What the server and the arm were doing (for a failure message: CI shows only it)."""
    import sqlite3

    lines = []
    try:
        with sqlite3.connect(data / "dualguide.db") as db:
            for row in db.execute(
                "SELECT p.id, p.phase, p.current_position, t.id, t.position, t.status, "
                "t.steps_done, c.budget, t.restarts, t.error FROM trial t "
                "JOIN participant p ON p.id = t.participant_id "
                "JOIN condition c ON c.id = t.condition_id ORDER BY t.id"
            ):
                who, phase, at, trial, pos, status, done, total, restarts, error = row
                lines.append(
                    f"participant {who} {phase} at {at} | trial {trial} pos {pos} {status} "
                    f"{done}/{total} restarts {restarts} {error}"
                )
            queries = db.execute(
                "SELECT q.trial_id, count(q.id), count(r.id) FROM query q "
                "LEFT JOIN response r ON r.query_id = q.id GROUP BY q.trial_id"
            ).fetchall()
            lines.append(f"queries (trial, asked, answered): {queries}")
    except sqlite3.Error as exc:
        lines.append(f"database: {exc}")
    for log in sorted((data / "logs").glob("trial-*.log")):
        tail = [x for x in log.read_text(errors="replace").splitlines() if "robosuite" not in x]
        lines.append(f"{log.name}: " + " / ".join(tail[-6:]))
    server_log = data.parent / f"{data.name}-server.log"
    if server_log.exists():
        tail = [
            x for x in server_log.read_text(errors="replace").splitlines() if "robosuite" not in x
        ]
        lines.append("server: " + " / ".join(tail[-10:]))
    try:
        lines.append(f"arm: {arm.health()}")
    except Exception as exc:  # noqa: BLE001 (a diagnosis: say what failed)
        lines.append(f"arm health: {exc!r}")
    return "\n".join(lines)


def test_reaching_real_study_on_the_simulated_arm(tmp_path, live_server, run_cli, browser):
    data = tmp_path / "data"
    with arm_with_experimenter(run_cli, data, tmp_path) as (arm, _, cal_path):
        server = live_server(
            data, learner_factory=None, eval_episodes=0, robot=cal_path, max_concurrent_learners=2
        )
        with httpx.Client(base_url=server.url, timeout=30) as http:
            login(http, "exp", "arm-pass-1")
            form = http.get("/admin/studies/new").text
            assert 'value="reaching-real"' in form  # offered: a robot is configured
            conditions = [
                {"label": "DREF", "algo": "dref", "budget": 8},
                {"label": "EF-50%", "algo": "ef-50", "budget": 8},
            ]
            made = new_study(
                http, name="arm demo", task="reaching-real", n_participants=2, conditions=conditions
            )
            study, links = made["id"], made["links"]
            first, second = link_tokens(links)
            # the experimenter watches the study page in Chromium
            page = browser.new_page()
            page.goto(f"{server.url}/admin/login")
            page.fill("#username", "exp")
            page.fill("#password", "arm-pass-1")
            page.click("#login")
            page.goto(f"{server.url}/admin/studies/{study}")
            expect(page.locator("#robot-stop")).to_be_visible()

            # participant 1 takes the robot; participant 2 waits for it
            http.post(f"/p/{first}/api/start")
            _wait(lambda: _state(http, first)["trial"]["status"] == "running")
            http.post(f"/p/{second}/api/start")
            time.sleep(1.5)  # several supervisor ticks: it must stay queued
            waiting = _state(http, second)["trial"]
            assert waiting["status"] == "queued" and waiting["waiting_on"] == "arm"

            bot = {}
            t = threading.Thread(
                target=lambda: bot.update(
                    out=run_bot(server.url, links[0], teacher="random", timeout_s=400, seed=1)
                )
            )
            t.start()
            # while participant 1 is at it, participant 2 still waits for the robot
            time.sleep(3)
            assert _state(http, second)["trial"]["waiting_on"] == "arm"
            t.join(timeout=420)
            assert not t.is_alive() and "out" in bot, _diagnosis(data, arm)
            assert bot["out"].trials == 2, bot
            assert bot["out"].clips_fetched > 0
            assert _state(http, first)["phase"] == "done"

            # the clips show the camera's view of the arm (not a blank or schematic frame)
            ok, frame = first_clip_frame(data)
            assert ok and frame.shape[:2] == (240, 320) and frame.std() > 20

            # the lease passed on: participant 2's trial runs on the arm now
            _wait(lambda: _state(http, second)["trial"]["status"] == "running", timeout=60)
            second_bot = {}
            t2 = threading.Thread(
                target=lambda: second_bot.update(
                    out=run_bot(server.url, links[1], teacher="random", timeout_s=400, seed=2)
                )
            )
            t2.start()
            _wait(lambda: _state(http, second)["trial"]["steps_done"] >= 2, timeout=60)

            # the experimenter's STOP: the arm stops within one step, the trial pauses
            page.click("#robot-stop")  # the experimenter's STOP on the study page
            expect(page.locator("#robot-resume")).to_be_visible()
            # measured on the simulator's clock: on a loaded machine it runs slower than
            # the wall clock, and a stop takes the robot's own deceleration time
            t0 = arm.health()["time"]
            here = _sim_wait(arm, t0 + 0.25)  # one 200 ms step (and the watcher's 50 ms)
            later = _sim_wait(arm, t0 + 1.25)
            assert np.linalg.norm(later - here) < 0.003, "the arm moved after STOP"
            _wait(lambda: _state(http, second)["trial"]["waiting_on"] == "arm", timeout=60)
            time.sleep(1.0)
            assert _state(http, second)["trial"]["status"] in ("queued", "paused")
            assert np.linalg.norm(_tcp(arm) - here) < 0.003, "a trial moved the stopped arm"

            page.click("#robot-resume")
            expect(page.locator("#robot-stop")).to_be_visible()
            t2.join(timeout=420)
            assert not t2.is_alive() and "out" in second_bot, _diagnosis(data, arm)
            assert second_bot["out"].trials == 2, second_bot
            assert _state(http, second)["phase"] == "done"

            rows = export_rows(http, study, "trials")
            assert len(rows) == 4
            responses = export_rows(http, study, "responses")
            assert responses, "the bots' answers are exported"
