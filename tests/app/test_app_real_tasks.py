"""Real tasks in the study server: offered only where a robot arm is configured."""

from __future__ import annotations

from experimenter_login import login
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app
from app.services.studies import create_experimenter
from sim.real import Calibration


def _client(tmp_path, **settings):
    web = create_app(Settings(data_dir=tmp_path / "data", **settings), start_workers=False)
    with web.state.sessions() as db:
        create_experimenter(db, "exp", "password1")
        db.commit()
    client = TestClient(web)
    client.__enter__()
    login(client, "exp", "password1")
    return client


def test_without_a_robot_the_real_tasks_are_neither_offered_nor_accepted(tmp_path):
    client = _client(tmp_path)
    try:
        form = client.get("/admin/studies/new").text
        assert 'value="reaching-sim"' in form
        assert "reaching-real" not in form and "Placing-Real" not in form
        res = client.post("/admin/api/studies", json={"name": "r", "task": "reaching-real"})
        assert res.status_code == 422
        assert "DUALGUIDE_ROBOT" in res.text
    finally:
        client.__exit__(None, None, None)


def _robot_pool(task: str, robot: str, cache) -> None:
    """A stand-in for a pool collected on the arm: the twin's shipped trajectories.

    (The real collection against the simulated arm is tests/e2e/test_e2e_real_arm_preference.py;
    this test is about the study form's rules, so it saves a few of Reaching-Sim's.)
    """
    from learners.preference import load_or_collect_pool
    from learners.preference.pool import POOL_VERSION
    from learners.preference.robot_pool import robot_pool_path
    from learners.preference.trajectory import TrajectoryPool

    twin = load_or_collect_pool("reaching-sim")
    TrajectoryPool(
        task,
        twin.trajectories[:6],
        twin.feature_names,
        twin.scene_graph_names,
        {**twin.meta, "version": POOL_VERSION, "robot": robot},
    ).save(robot_pool_path(task, robot, cache))


def test_with_a_robot_they_are_offered_with_table_4_and_5_budgets(tmp_path):
    cal = Calibration(hostname="127.0.0.1", name="lab-arm").save(tmp_path / "arm.json")
    cache = tmp_path / "cache"
    client = _client(tmp_path, robot=str(cal), cache=cache)
    try:
        form = client.get("/admin/studies/new").text
        assert 'value="reaching-real"' in form and 'value="placing-real"' in form
        res = client.post("/admin/api/studies", json={"name": "r", "task": "placing-real"})
        assert res.status_code == 200, res.text
        study = res.json()["id"]
        page = client.get(f"/admin/studies/{study}").text
        assert "Placing-Real" in page
        assert "2500" in page or "2,500" in page  # Table 4's Placing-Real budget
        # catch clips are scripted rollouts: on the arm they would move it between steps
        res = client.post(
            "/admin/api/studies",
            json={"name": "c", "task": "reaching-real", "catch_rate": 0.1},
        )
        assert res.status_code == 422 and "catch" in res.text and "move the arm" in res.text
        res = client.post(
            "/admin/api/studies",
            json={"name": "p", "task": "reaching-real", "guidance": "preference"},
        )
        # no pool collected on this arm yet: refused, saying what to run
        assert res.status_code == 422, res.text
        assert "dualguide robot-pool --task reaching-real" in res.text and "lab-arm" in res.text
        _robot_pool("reaching-real", "lab-arm", cache)
        res = client.post(
            "/admin/api/studies",
            json={"name": "p", "task": "reaching-real", "guidance": "preference"},
        )
        assert res.status_code == 200, res.text
        page = client.get(f"/admin/studies/{res.json()['id']}").text
        assert "<td>30 queries</td>" in page  # Table 5's Reaching-Real budget
        # another arm has no pool of its own
        other = Calibration(hostname="127.0.0.1", name="other-arm").save(tmp_path / "b.json")
        client.app.state.settings.robot = str(other)
        res = client.post(
            "/admin/api/studies",
            json={"name": "q", "task": "reaching-real", "guidance": "preference"},
        )
        assert res.status_code == 422 and "other-arm" in res.text
    finally:
        client.__exit__(None, None, None)


def test_robot_stop_latch_from_the_study_page(tmp_path):
    from app.services import robot

    cal = Calibration(hostname="127.0.0.1").save(tmp_path / "arm.json")
    client = _client(tmp_path, robot=str(cal))
    try:
        study = client.post(
            "/admin/api/studies", json={"name": "s", "task": "reaching-real"}
        ).json()["id"]
        page = client.get(f"/admin/studies/{study}").text
        assert 'id="robot-stop"' in page and "STOP the robot" in page
        settings = client.app.state.settings
        assert not robot.is_stopped(settings)
        assert client.post("/admin/api/robot/stop").json()["stopped"] is True
        assert robot.is_stopped(settings)  # the latch the trial worker watches
        page = client.get(f"/admin/studies/{study}").text
        assert 'id="robot-resume" >' in page or 'id="robot-resume">' in page  # shown
        assert client.post("/admin/api/robot/resume").json()["stopped"] is False
        assert not robot.is_stopped(settings)
    finally:
        client.__exit__(None, None, None)
    # a server without an arm has nothing to stop (an admin is told so; others get 404)
    plain = _client(tmp_path / "plain")
    try:
        assert plain.post("/admin/api/robot/stop").status_code == 404
        with plain.app.state.sessions() as db:
            create_experimenter(db, "exp", "password1", admin=True)
            db.commit()
        login(plain, "exp", "password1")
        assert plain.post("/admin/api/robot/stop").status_code == 422
    finally:
        plain.__exit__(None, None, None)
