"""A preference study on Reaching-Real: the pool collected on the (simulated) arm, then a study.

Nothing faked but the arm itself: franky-sim on loopback speaks the Franka protocol and
streams its camera (MJPEG); ``dualguide robot-pool`` drives it through the real task's
safety layer and keeps each step's camera frame. An interrupted collection goes on where it
stopped. Then the real server refuses a preference study on the task until the pool is
there, accepts it after, and two bot participants answer at the same time: a preference
trial only shows recorded clips, so it does not hold the arm and nobody waits for it.
"""

from __future__ import annotations

import threading
import time

import cv2
import httpx
import numpy as np
import pytest
from experimenter_login import link_tokens, login, new_study

from app.bot import run_bot
from learners.preference.robot_pool import (
    collect_robot_pool,
    load_robot_pool,
    partial_path,
    robot_pool_path,
)
from sim.reaching import REACHING_LAYOUT, reaching_scene_graph
from tests.arm_study import arm_with_experimenter, export_rows, first_clip_frame

pytestmark = [pytest.mark.armsim, pytest.mark.timeout(600)]

EPISODES, HORIZON = 3, 6


class Interrupted(Exception):
    pass


def test_pool_on_the_arm_then_a_preference_study(tmp_path, live_server, run_cli):
    import sim.real

    data, cache = tmp_path / "data", tmp_path / "cache"
    with arm_with_experimenter(run_cli, data, tmp_path) as (_, cal, cal_path):
        target = robot_pool_path("reaching-real", cal.name, cache)

        # An interrupted collection keeps what it had and goes on from there.
        env = sim.real.make_real_task("reaching-real", calibration=cal, max_episode_steps=HORIZON)

        def stop_after_one(done: int, total: int) -> None:
            if done == 1:
                raise Interrupted

        try:
            with pytest.raises(Interrupted):
                collect_robot_pool(
                    "reaching-real",
                    env,
                    EPISODES,
                    cal.name,
                    horizon=HORIZON,
                    cache_dir=cache,
                    progress=stop_after_one,
                )
        finally:
            env.close()
        assert partial_path(target).exists() and not target.exists()

        # the server refuses the study while the pool is unfinished, naming the command
        server = live_server(
            data, learner_factory=None, robot=cal_path, cache=cache, max_concurrent_learners=2
        )
        study = {
            "name": "arm preferences",
            "task": "reaching-real",
            "guidance": "preference",
            "n_participants": 2,
            "conditions": [
                {"label": "DRPL", "algo": "drpl", "budget": 3},
                {"label": "random", "algo": "random_fragment", "budget": 3},
            ],
        }
        with httpx.Client(base_url=server.url, timeout=30) as http:
            login(http, "exp", "arm-pass-1")
            refused = http.post("/admin/api/studies", json=study)
            assert refused.status_code == 422, refused.text
            assert "dualguide robot-pool --task reaching-real" in refused.text
            assert "unfinished" in refused.text

            # the command line finishes the collection (resuming: two more episodes)
            out = run_cli(
                "robot-pool",
                "--task",
                "reaching-real",
                "--robot",
                str(cal_path),
                "--episodes",
                str(EPISODES),
                "--horizon",
                str(HORIZON),
                "--cache-dir",
                str(cache),
            )
            assert out.returncode == 0, out.stdout + out.stderr
            assert f"{EPISODES} trajectories" in out.stdout
            assert target.exists() and not partial_path(target).exists()
            again = run_cli(
                "robot-pool",
                "--task",
                "reaching-real",
                "--robot",
                str(cal_path),
                "--cache-dir",
                str(cache),
            )
            assert again.returncode == 0 and "already" in again.stdout  # nothing moved

            pool = load_robot_pool("reaching-real", cal.name, cache)
            assert len(pool) == EPISODES and pool.meta["robot"] == cal.name
            for trajectory in pool.trajectories:
                assert 2 <= len(trajectory) <= HORIZON + 1
                # the recorded scene graph is the task's, of the measured states
                expected = [reaching_scene_graph(s, REACHING_LAYOUT) for s in trajectory.states]
                assert np.array_equal(trajectory.abstract_states, np.array(expected, dtype=bool))
                # every step carries the camera's frame of it (not blank)
                for snap in trajectory.snapshots:
                    frame = cv2.imdecode(np.frombuffer(snap["frame"], np.uint8), cv2.IMREAD_COLOR)
                    assert frame.shape[:2] == (240, 320) and frame.std() > 20
            moved = [np.linalg.norm(t.states[-1] - t.states[0]) for t in pool.trajectories]
            assert max(moved) > 0.03, moved  # the arm did move while collecting

            made = new_study(http, **study)
            sid, links = made["id"], made["links"]

            # Preference trials never hold the arm: both participants' trials run at once.
            tokens = link_tokens(links)
            for token in tokens:
                http.post(f"/p/{token}/api/start")

            def both_running() -> bool:
                states = [http.get(f"/p/{t}/api/state").json()["trial"] for t in tokens]
                assert all(s["waiting_on"] != "arm" for s in states), states
                return all(s["status"] == "running" for s in states)

            deadline = time.monotonic() + 120
            while not both_running():
                assert time.monotonic() < deadline, "the two preference trials did not both start"
                time.sleep(0.1)

        reports: dict[int, object] = {}

        def participant(i: int) -> None:
            reports[i] = run_bot(server.url, links[i], teacher="random", timeout_s=400, seed=i)

        bots = [threading.Thread(target=participant, args=(i,)) for i in range(2)]
        for bot in bots:
            bot.start()
        for bot in bots:
            bot.join(timeout=450)
        assert set(reports) == {0, 1}, reports
        assert all(r.trials == 2 and r.clips_fetched > 0 for r in reports.values()), reports

        with httpx.Client(base_url=server.url, timeout=30) as http:
            login(http, "exp", "arm-pass-1")
            rows = export_rows(http, sid, "responses")
        assert len(rows) == 2 * 2 * 3, len(rows)  # 2 participants x 2 trials x 3 queries
        ok, frame = first_clip_frame(data)
        assert ok and frame.shape[:2] == (240, 320) and frame.std() > 20  # the camera's view
