"""Studies from files with 2-6 conditions and their own parameters, end to end.

``dualguide study create --file`` with four conditions (one DREF with k = 3, c = 0.5):
the four participants get a Williams order; the real learner in its worker process runs
with k = 3, c = 0.5 (read back from the running learner by a recording factory); the
trials export's ``params`` column carries them; ``study show`` prints the file back.
Unknown or out-of-range parameters and condition counts outside 2-6 get a clear 422.
"""

from __future__ import annotations

import csv
import json
from itertools import pairwise
from pathlib import Path

import pytest
from experimenter_login import add_experimenter, login
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.models import Participant, Study

ROOT = Path(__file__).resolve().parents[2]
RECORDING = str(ROOT / "tests" / "app" / "recording_learners.py")

STUDY = {
    "name": "four conditions",
    "task": "reaching-sim",
    "guidance": "evaluative",
    "conditions": [
        {"label": "EF-50%", "algo": "ef-50", "budget": 6},
        {"label": "EF-25%", "algo": "ef-25", "budget": 6},
        {"label": "DREF k3", "algo": "dref", "budget": 6, "params": {"k": 3, "c": 0.5}},
        {"label": "SAC", "algo": "sac", "budget": 6},
    ],
    "n_participants": 4,
    "seed": 3,
}


def _orders(data: Path) -> dict[str, list[int]]:
    engine = create_engine(f"sqlite:///{data / 'dualguide.db'}")
    with Session(engine) as db:
        rows = db.scalars(select(Participant).order_by(Participant.number)).all()
        out = {p.token: list(p.order) for p in rows}
        assert db.scalar(select(Study.name)) == STUDY["name"]
    engine.dispose()
    return out


def test_study_file_four_conditions_williams_orders_and_dref_params(
    tmp_path: Path, run_cli, live_server
) -> None:
    data, file = tmp_path / "data", tmp_path / "study.json"
    file.write_text(json.dumps(STUDY))
    add_experimenter(data, "lab", "password1")
    made = run_cli(
        "study", "create", "--data-dir", str(data), "--file", str(file), "--owner", "lab"
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    assert made.stdout.startswith("study 1 'four conditions': 4 participants")
    links = [w for w in made.stdout.split() if "/p/" in w]
    assert len(links) == 4

    orders = _orders(data)
    assert sorted(o[0] for o in orders.values()) == [0, 1, 2, 3]  # each condition first once
    assert all(sorted(o) == [0, 1, 2, 3] for o in orders.values())
    neighbours = [pair for o in orders.values() for pair in pairwise(o)]
    assert len(set(neighbours)) == len(neighbours) == 12  # Williams: each ordered pair once

    shown = run_cli("study", "show", "--data-dir", str(data), "--study", "1")
    assert shown.returncode == 0, shown.stderr
    doc = json.loads(shown.stdout)
    assert [c["params"] for c in doc["conditions"]] == [
        {"p": 50.0, "lambda": 9.0},
        {"p": 25.0, "lambda": 9.0},
        {"k": 3, "c": 0.5, "lambda": 9.0},
        {},
    ]
    assert {k: doc[k] for k in ("name", "task", "guidance", "n_participants", "seed")} == {
        k: STUDY[k] for k in ("name", "task", "guidance", "n_participants", "seed")
    }

    # the participant who trains DREF first, with the real learners in worker processes
    server = live_server(data, learner_factory=RECORDING, eval_episodes=0)
    token = next(t for t, o in orders.items() if o[0] == 2)
    assert any(link.endswith(f"/p/{token}") for link in links)
    done = run_cli("bot", "--url", server.url, "--link", token, "--timeout", "400", timeout=450)
    assert done.returncode == 0, done.stdout + done.stderr

    out = tmp_path / "trials.csv"
    res = run_cli("export", "--data-dir", str(data), "--what", "trials", "--out", str(out))
    assert res.returncode == 0, res.stderr
    trials = list(csv.DictReader(out.open()))
    mine = [t for t in trials if t["order"].startswith("DREF k3")]
    assert [t["status"] for t in mine] == ["done"] * 4
    by_label = {t["condition"]: t for t in mine}
    assert json.loads(by_label["DREF k3"]["params"]) == {"k": 3, "c": 0.5, "lambda": 9.0}
    assert json.loads(by_label["EF-25%"]["params"]) == {"p": 25.0, "lambda": 9.0}
    assert {json.loads(t["params"])["k"] for t in trials if t["condition"] == "DREF k3"} == {3}

    # what the running learners used, recorded inside the worker processes
    engine = create_engine(f"sqlite:///{data / 'dualguide.db'}")
    with Session(engine) as db:
        participant = db.scalar(select(Participant).where(Participant.token == token))
        ids = {t.condition.label: t.id for t in participant.trials}
    engine.dispose()
    seen = {
        label: json.loads((data / "checkpoints" / str(i) / "running.json").read_text())
        for label, i in ids.items()
    }
    dref = seen["DREF k3"]
    assert dref["strategy"] == "dref" and dref["rank_threshold"] == 3
    assert dref["ucb_c"] == pytest.approx(0.5) and dref["config_ucb_c"] == pytest.approx(0.5)
    assert dref["config_rank_threshold"] == 3 and dref["lambda_h"] == pytest.approx(9.0)
    assert seen["EF-25%"]["probability"] == pytest.approx(0.25)
    assert seen["SAC"]["strategy"] == "sac"
    # the other conditions kept Table 4's Reaching k and c
    assert seen["EF-50%"]["config_rank_threshold"] == 2
    assert seen["EF-50%"]["config_ucb_c"] == pytest.approx(0.1)


@pytest.fixture
def admin(tmp_path: Path):  # noqa: ANN201 (a logged-in TestClient)
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from app.services.studies import create_experimenter

    web = create_app(Settings(data_dir=tmp_path / "web"), start_workers=False)
    with web.state.sessions() as db:
        create_experimenter(db, "exp", "password1")
        db.commit()
    with TestClient(web) as client:
        login(client, "exp", "password1")
        yield client


def _conditions(n: int, **params: object) -> list[dict]:
    return [{"label": f"c{i}", "algo": "dref", "budget": 5, "params": params} for i in range(n)]


@pytest.mark.parametrize(
    ("conditions", "message"),
    [
        (_conditions(2, k=3, d=1), "dref has no parameter d; it has k, c, lambda"),
        (_conditions(2, k=2.5), "k must be a whole number"),
        (_conditions(2, c=-1), "c = -1 is out of range [0, 100]"),
        (_conditions(2, k="many"), "k must be a number"),
        (_conditions(1), "at least 2 items"),
        (_conditions(7), "at most 6 items"),
        ([{"label": "x", "algo": "sac", "budget": 5, "params": {"p": 5}}] * 2, "sac has no"),
        (
            [{"label": f"e{i}", "algo": "ef-50", "budget": 5, "params": {"p": 0}} for i in (1, 2)],
            "p = 0 is out of range (0, 100]",
        ),
        (
            [{"label": f"e{i}", "algo": "ef-50", "budget": 5, "params": {"p": 25}} for i in (1, 2)],
            "ef-50 asks at 50 % by its name, but p = 25",
        ),
    ],
)
def test_api_rejects_bad_parameters_and_condition_counts(admin, conditions, message) -> None:
    res = admin.post(
        "/admin/api/studies",
        json={"name": "bad", "guidance": "evaluative", "conditions": conditions},
    )
    assert res.status_code == 422
    assert message in json.dumps(res.json())


def test_api_stores_typed_params_with_defaults_and_six_conditions(admin) -> None:
    conditions = [
        {"label": "EF-1.6%", "algo": "ef-1.6", "budget": 5},
        {"label": "EF at 30", "algo": "ef-30", "budget": 5, "params": {"p": "30", "lambda": 4}},
        {"label": "DREF", "algo": "dref", "budget": 5, "params": {"k": "3"}},
        {"label": "SAC", "algo": "sac", "budget": 5},
        {"label": "EF-100%", "algo": "ef-100", "budget": 5},
        {"label": "EF-25%", "algo": "ef-25", "budget": 5},
    ]
    res = admin.post(
        "/admin/api/studies",
        json={"name": "six", "task": "placing-sim", "conditions": conditions, "n_participants": 6},
    )
    assert res.status_code == 200, res.text
    page = admin.get(f"/admin/studies/{res.json()['id']}").text
    assert "k=3, c=0.2, lambda=9" in page  # Placing's Table 4 c, the given k, typed
    assert "p=30, lambda=4" in page and "p=1.6, lambda=9" in page
    assert page.count('<td class="params">') == 6


def test_form_creates_four_conditions_with_params_and_rejects_bad_ones(admin) -> None:
    form = {
        "name": "form study",
        "task": "reaching-sim",
        "guidance": "evaluative",
        "n_participants": "4",
        "instructions": "",
    }
    rows = [
        ("A", "ef-50", ""),
        ("B", "ef-20", "p=20"),
        ("C", "dref", "k=3, c=0.5"),
        ("D", "sac", ""),
    ]
    for i, (label, algo, params) in enumerate(rows):
        form |= {f"label_{i}": label, f"algo_{i}": algo, f"budget_{i}": "7", f"params_{i}": params}
    res = admin.post("/admin/studies", data=form, follow_redirects=False)
    assert res.status_code == 303, res.text
    page = admin.get(res.headers["location"]).text
    assert "k=3, c=0.5, lambda=9" in page and "p=20, lambda=9" in page
    assert "4 conditions" in page

    res = admin.post("/admin/studies", data={**form, "name": "bad", "params_2": "k=3, q=1"})
    assert res.status_code == 422 and "dref has no parameter q" in res.text
    res = admin.post("/admin/studies", data={**form, "name": "bad", "params_2": "k3"})
    assert res.status_code == 422 and "name=value" in res.text
