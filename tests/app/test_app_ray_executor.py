"""Study trials as Ray actors on a two-node cluster; one node killed mid-trial.

``DUALGUIDE_EXECUTOR=ray``: four participants' trials spread over both nodes (as many at
once as the cluster has CPUs, not ``max_concurrent_learners``); one node is killed while
its trials wait on their participants; every committed answer is kept, the killed
node's trials resume on the other node, and every trial finishes. The cluster runs in a
private network namespace (tests/netns.py), the study in ``ray_study_script.py``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tests.netns import run_in_netns

SCRIPT = Path(__file__).with_name("ray_study_script.py")


def test_trials_spread_over_two_nodes_and_survive_a_node_kill(tmp_path: Path) -> None:
    done = run_in_netns([sys.executable, str(SCRIPT), str(tmp_path)], timeout=560)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    print(
        f"node killed: its trials {report['victims']} running elsewhere "
        f"{report['resumed_s']} s later; answer -> next query median "
        f"{report['answer_to_next_query_s']} s"
    )
    assert report["killed"] and report["victims"], report
    # trials ran on both nodes, four at once (2 + 2 CPUs; max_concurrent_learners is 2)
    assert len(report["nodes_seen"]) == 2 and report["most_running"] == 4
    # every committed answer is in the database, and nothing else
    assert report["stored"] == report["acked"]
    # no query asked twice; every trial of every participant finished
    assert all(n == distinct == last + 1 for _, n, distinct, last in report["seqs"])
    assert len(report["trials"]) == 12 and {t[1] for t in report["trials"]} == {"done"}, report
    assert report["phases"] == ["done"] * 4
    restarted = {t[0]: t for t in report["trials"] if t[0] in report["victims"]}
    assert all(t[2] >= 1 for t in restarted.values())  # resumed after the node died
    assert all(report["doomed_node"] not in t[3] for t in restarted.values())
    assert report["resumed_s"] is not None and report["resumed_s"] < 60
    assert report["learners_at_end"] == {"running": 0, "where": {}}
    # answers reach the actors by call: far sooner than the database re-read
    assert report["answer_to_next_query_s"] < report["recheck_s"] / 3


REAL_SCRIPT = Path(__file__).with_name("ray_real_learner_script.py")


def test_real_preference_learners_with_look_ahead_run_as_ray_actors(tmp_path: Path) -> None:
    """The real learner stack (Reaching-Sim, DRPL and the other methods, the shipped pool,
    look-ahead on both answers, the real renderer) inside Ray actors: every query asked and
    answered, every clip a real MP4 from the database, every trial finished on Ray."""
    done = run_in_netns([sys.executable, str(REAL_SCRIPT), str(tmp_path)], timeout=560)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-5000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"real learners on Ray: answer -> next query {report['waits']}")
    assert report["phase"] == "done", report
    assert report["answered"] == report["responses"] == 4 * len(report["trials"]), report
    assert report["clips_ok"] == 2 * report["answered"]  # two real clips per query
    assert report["stored_clips"] >= 2 * report["answered"]  # in the database, not a folder
    assert {t[1] for t in report["trials"]} == {"done"}, report
    assert all(t[2] for t in report["trials"])  # each said which node ran it
