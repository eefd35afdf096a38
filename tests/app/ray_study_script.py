"""TEST-ONLY script: a 4-participant study on a two-node Ray cluster, one node killed mid-trial.

Run by ``tests/app/test_app_ray_executor.py`` in a private network namespace (Ray listens
on loopback only): ``python tests/app/ray_study_script.py OUT_DIR`` prints one JSON line
with what happened. The server runs in-process (``TestClient``, its real supervisor with
``executor=ray``) on a throwaway PostgreSQL cluster; the trials run the TEST-ONLY
scripted learners as Ray actors, each node with its own folder (no shared files).
"""

from __future__ import annotations

import json
import logging
import statistics
import sys
import time
from pathlib import Path

import ray
from fastapi.testclient import TestClient
from ray.cluster_utils import Cluster

from app.core.config import Settings
from app.db import make_engine, make_sessionmaker, upgrade_to_head
from app.main import create_app
from app.services.studies import StudySpec, create_experimenter, create_study
from tests import pg
from tests.experimenter_login import login

ROOT = Path(__file__).resolve().parents[2]
FACTORY = str(ROOT / "tests" / "app" / "scripted_learners.py")
# a waiting trial reads the database only this often: its answers must come by call
RECHECK_S = 30.0
SURVEY = {
    "ratings": [{"trial": t, "question": q, "value": 4} for t in (1, 2, 3) for q in "EIC"],
    "comment": "",
}


def running_by_node(con) -> dict[str, list[int]]:  # noqa: ANN001
    """Running trials by node ("starting": given a worker that has not said where yet)."""
    out: dict[str, list[int]] = {}
    for trial_id, node in con.execute(
        "select id, worker_node from trial where status = 'running'"
    ).fetchall():
        out.setdefault(node or "starting", []).append(trial_id)
    return out


def main(out: Path) -> dict:
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 2})
    doomed = cluster.add_node(num_cpus=2)
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, namespace="dualguide", log_to_driver=False)
    database = pg.PgCluster().start()
    try:
        return run_study(out, cluster, doomed, database)
    finally:
        ray.shutdown()
        cluster.shutdown()
        database.stop()


def run_study(out: Path, cluster: Cluster, doomed, database: pg.PgCluster) -> dict:  # noqa: ANN001
    url = database.create_database("ray")
    upgrade_to_head(url)
    with make_sessionmaker(make_engine(url))() as db:
        create_experimenter(db, "exp", "password1")
        study = create_study(db, StudySpec(name="on ray", budget=20, n_participants=4))
        tokens = [p.token for p in study.participants]
        db.commit()
    settings = Settings(
        data_dir=out / "web",
        database_url=url,
        executor="ray",
        learner_factory=FACTORY,
        answer_recheck_s=RECHECK_S,
    )
    con = pg.connect_url(url)
    acked: dict[int, str] = {}
    latencies: list[float] = []
    answered_at: dict[str, float] = {}
    most_running, nodes_seen = 0, set()
    killed_at, victims, resumed_s = None, [], None
    doomed_node = doomed.node_id[:8]
    with TestClient(create_app(settings)) as client:
        for token in tokens:
            assert client.post(f"/p/{token}/api/start").status_code == 200
        deadline = time.monotonic() + 480
        while time.monotonic() < deadline:
            phases = []
            for i, token in enumerate(tokens):
                state = client.get(f"/p/{token}/api/state").json()
                phases.append(state["phase"])
                query = state.get("query")
                if state["phase"] == "trial" and query and query["id"] not in acked:
                    if token in answered_at:
                        latencies.append(time.monotonic() - answered_at.pop(token))
                    clip = client.get(query["clips"][0])
                    assert clip.status_code == 200 and clip.content[4:8] == b"ftyp", (
                        clip.status_code
                    )
                    key = "UTY"[(query["seq"] + i) % 3]
                    res = client.post(
                        f"/p/{token}/api/answer", json={"query_id": query["id"], "key": key}
                    )
                    assert res.status_code == 200, res.text
                    acked[query["id"]] = key
                    answered_at[token] = time.monotonic()
                elif state["phase"] == "trial_done":
                    answered_at.pop(token, None)
                    client.post(f"/p/{token}/api/next")
                elif state["phase"] == "survey":
                    assert client.post(f"/p/{token}/api/survey", json=SURVEY).status_code == 200
            if all(p == "done" for p in phases):
                break
            by_node = running_by_node(con)
            most_running = max(most_running, sum(len(v) for v in by_node.values()))
            by_node.pop("starting", None)
            nodes_seen |= set(by_node)
            on_doomed = [t for node, ids in by_node.items() if doomed_node in node for t in ids]
            # kill once answers are committed and the doomed node runs a trial (whether the
            # other node runs one at that moment is timing: requiring it made the kill
            # miss in about one run of three; nodes_seen shows both nodes were used)
            if killed_at is None and on_doomed and len(acked) >= 6:
                cluster.remove_node(doomed, allow_graceful=False)  # the node dies mid-trial
                killed_at = time.monotonic()
                # a trial that stored "done" between the read above and the node's death
                # had finished there: not a victim (its workers are gone now, so nothing
                # commits for them after this read)
                finished = {t for (t,) in con.execute("select id from trial where status = 'done'")}
                victims = [t for t in on_doomed if t not in finished]
            if killed_at is not None and resumed_s is None:
                # back: running on the other node, or already finished there
                back = [t for node, ids in by_node.items() if doomed_node not in node for t in ids]
                back += [t for (t,) in con.execute("select id from trial where status = 'done'")]
                if all(t in back for t in victims):
                    resumed_s = time.monotonic() - killed_at
            time.sleep(0.05)
        progress = None
        login(client, "exp", "password1")
        progress = client.get(f"/admin/api/studies/{study.id}/progress").json()["learners"]
    stored = dict(con.execute("select query_id, key from response").fetchall())
    trials = con.execute("select id, status, restarts, worker_node from trial").fetchall()
    seqs = con.execute(
        "select trial_id, count(*), count(distinct seq), max(seq) from query group by trial_id"
    ).fetchall()
    phases = [r[0] for r in con.execute("select phase from participant").fetchall()]
    con.close()
    return {
        "acked": {str(k): v for k, v in acked.items()},
        "stored": {str(k): v for k, v in stored.items()},
        "trials": [list(t) for t in trials],
        "seqs": [list(s) for s in seqs],
        "phases": phases,
        "victims": victims,
        "doomed_node": doomed_node,
        "nodes_seen": sorted(nodes_seen),
        "most_running": most_running,
        "killed": killed_at is not None,
        "resumed_s": resumed_s,
        "answer_to_next_query_s": statistics.median(latencies) if latencies else None,
        "recheck_s": RECHECK_S,
        "learners_at_end": progress,
    }


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)  # the supervisor's story
    print(json.dumps(main(Path(sys.argv[1]))))
