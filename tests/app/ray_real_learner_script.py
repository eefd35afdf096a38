"""TEST-ONLY script: one preference participant whose trials run the real DRPL learner as Ray
actors (a local one-node Ray, 2 CPUs), with look-ahead and the clips stored in the database.

Run by ``tests/app/test_app_ray_executor.py`` in a private network namespace:
``python tests/app/ray_real_learner_script.py OUT_DIR`` prints one JSON line. The server
runs in-process (``TestClient``, its real supervisor with ``executor=ray``) on a throwaway
PostgreSQL cluster; the learners are the real ones (``learner_factory=""``: Reaching-Sim,
the shipped pool, the real renderer). The scripted participant answers each query the
moment it is stored, so the look-ahead has little time; it waits ``look_s`` on some queries
so that the look-ahead can finish and its clips are taken.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import ray
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.main import create_app
from app.services.studies import StudySpec, create_study
from tests import pg

SURVEY = {
    "ratings": [{"trial": t, "question": q, "value": 4} for t in (1, 2, 3) for q in "EIC"],
    "comment": "",
}


def main(out: Path) -> dict:
    ray.init(num_cpus=2, namespace="dualguide", log_to_driver=False)
    database = pg.PgCluster().start()
    try:
        url = database.create_database("ray_real")
        upgrade_to_head(url)
        with make_sessionmaker(make_engine(url))() as db:
            spec = StudySpec(
                name="real on ray", task="reaching-sim", guidance="preference", budget=4,
                n_participants=1,
            )  # fmt: skip
            study = create_study(db, spec)
            token = study.participants[0].token
            db.commit()
        settings = Settings(
            data_dir=out / "web", database_url=url, executor="ray", learner_factory="",
            look_ahead="both", clip_cache=False, prepare_clips=False,
        )  # fmt: skip
        answered: list[int] = []
        clips_ok = 0
        waits: list[float] = []
        with TestClient(create_app(settings)) as client:
            assert client.post(f"/p/{token}/api/start").status_code == 200
            deadline = time.monotonic() + 400
            asked_at = None
            while time.monotonic() < deadline:
                state = client.get(f"/p/{token}/api/state").json()
                query = state.get("query")
                if state["phase"] == "trial" and query and query["id"] not in answered:
                    if asked_at is not None:
                        waits.append(time.monotonic() - asked_at)
                    for url_ in query["clips"]:
                        clip = client.get(url_)
                        clips_ok += clip.status_code == 200 and clip.content[4:8] == b"ftyp"
                    time.sleep(3.0 if query["seq"] % 2 == 0 else 0.0)  # some time to look ahead
                    res = client.post(
                        f"/p/{token}/api/answer", json={"query_id": query["id"], "key": "1"}
                    )
                    assert res.status_code == 200, res.text
                    answered.append(query["id"])
                    asked_at = time.monotonic()
                elif state["phase"] == "trial_done":
                    asked_at = None
                    client.post(f"/p/{token}/api/next")
                elif state["phase"] == "survey":
                    assert client.post(f"/p/{token}/api/survey", json=SURVEY).status_code == 200
                elif state["phase"] == "done":
                    break
                time.sleep(0.05)
        con = pg.connect_url(url)
        trials = con.execute("select id, status, worker_node, restarts from trial").fetchall()
        stored_clips = con.execute("select count(*) from stored_clip").fetchone()[0]
        responses = con.execute("select count(*) from response").fetchone()[0]
        con.close()
        return {
            "answered": len(answered),
            "responses": responses,
            "clips_ok": clips_ok,
            "stored_clips": stored_clips,
            "trials": [list(t) for t in trials],
            "waits": waits,
            "phase": state["phase"],
        }
    finally:
        ray.shutdown()
        database.stop()


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    print(json.dumps(main(Path(sys.argv[1]))))
