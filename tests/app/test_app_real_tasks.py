"""Real tasks in the study server: offered only where a robot arm is configured."""

from __future__ import annotations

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
    client.post("/admin/login", data={"username": "exp", "password": "password1"})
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


def test_with_a_robot_they_are_offered_with_table_4_and_5_budgets(tmp_path):
    cal = Calibration(hostname="127.0.0.1", name="lab-arm").save(tmp_path / "arm.json")
    client = _client(tmp_path, robot=str(cal))
    try:
        form = client.get("/admin/studies/new").text
        assert 'value="reaching-real"' in form and 'value="placing-real"' in form
        res = client.post("/admin/api/studies", json={"name": "r", "task": "placing-real"})
        assert res.status_code == 200, res.text
        study = res.json()["id"]
        page = client.get(f"/admin/studies/{study}").text
        assert "Placing-Real" in page
        assert "2500" in page or "2,500" in page  # Table 4's Placing-Real budget
    finally:
        client.__exit__(None, None, None)
