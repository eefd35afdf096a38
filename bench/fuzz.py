"""Fuzzing the study server's OpenAPI schema with schemathesis: no input may cause a 5xx.

    .venv/bin/python bench/fuzz.py --cases 1000      # the benchmark figure (>= 1,000 cases)

Every operation of ``/openapi.json`` gets generated cases (schemathesis 4, property-based
via Hypothesis, positive and negative data), called in-process through the ASGI app
(``schemathesis.openapi.from_asgi``) on a real SQLite file seeded with studies, tokens,
queries and clip files. So that cases reach past "unknown token", each case may swap
in a real participant token, a real query / study / participant id and the experimenter's
session cookie (drawn by Hypothesis alongside the case). A case fails when the server
answers 5xx or raises. The suite runs the same fuzzer with a small budget
(``tests/app/test_fuzz_schema.py``); this script runs >= 1,000 cases and records them in
``bench/results.json`` and BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

USERNAME, PASSWORD = "fuzzer", "fuzz-password-1"
ARM = "arm.json"  # the seeded robot arm's calibration, in the data folder


@dataclass
class Seeded:
    """What the seeded data folder holds, for cases to draw real identifiers from."""

    data_dir: Path
    tokens: list[str]
    query_ids: list[int]
    study_ids: list[int]
    participant_ids: list[int]
    slugs: list[str] = field(default_factory=list)  # the public study links /s/<slug>
    cookie: dict[str, str] = field(default_factory=dict)
    csrf: str = ""  # the login's CSRF token, sent with the cookie (X-CSRF-Token)


@dataclass
class FuzzReport:
    """Cases run, statuses seen and every server error (with a curl line to replay it)."""

    cases: int = 0
    statuses: Counter = field(default_factory=Counter)
    server_errors: list[str] = field(default_factory=list)
    per_operation: dict[str, int] = field(default_factory=dict)
    operation_statuses: dict[str, Counter] = field(default_factory=dict)
    seconds: float = 0.0


def seed(data_dir: Path) -> Seeded:
    """A data folder with an experimenter, two studies, started participants and query clips.

    Also the robot arm's calibration (``arm.json``, which ``make_app`` configures) and a
    study of a real task owned by the experimenter, so that the arm's STOP and release
    answer the fuzzer's login, and every study's public link (``slugs``).
    """
    import numpy as np

    from app.core.config import load_settings
    from app.db import make_engine, make_sessionmaker, session_scope, upgrade_to_head
    from app.models import Query
    from app.services import flow
    from app.services.studies import StudySpec, create_experimenter, create_study
    from app.workers.clips import write_clip
    from sim.catalog import REACHING_REAL
    from sim.real import Calibration

    settings = load_settings(data_dir=data_dir)
    Calibration(hostname="127.0.0.1").save(settings.data_dir / ARM)
    upgrade_to_head(settings.database_url)
    engine = make_engine(settings.database_url)
    frames = [np.full((48, 64, 3), 40 * i, dtype=np.uint8) for i in range(3)]
    tokens, query_ids, study_ids, participant_ids, slugs = [], [], [], [], []
    with session_scope(make_sessionmaker(engine)) as db:
        user = create_experimenter(db, USERNAME, PASSWORD)
        arm = create_study(
            db,
            StudySpec(name="fuzz arm", task=REACHING_REAL.name, n_participants=1),
            owner=user,
            robot_configured=True,
        )
        study_ids.append(arm.id)
        slugs.append(arm.slug)
        for guidance, budget in (("evaluative", 10), ("preference", 2)):
            study = create_study(
                db,
                StudySpec(
                    name=f"fuzz {guidance}", guidance=guidance, budget=budget, n_participants=3
                ),
            )
            study_ids.append(study.id)
            slugs.append(study.slug)
            for number, participant in enumerate(study.participants):
                tokens.append(participant.token)
                participant_ids.append(participant.id)
                if number == 2:
                    continue  # one participant stays on the instructions
                flow.start(db, participant)
                trial = participant.trials[0]
                trial.status = "running"
                for seq in range(2):
                    rel_a = f"{trial.id}/{seq:05d}-a.mp4"
                    write_clip(frames, settings.clips_dir / rel_a, 5.0)
                    rel_b = None
                    if guidance == "preference":
                        rel_b = f"{trial.id}/{seq:05d}-b.mp4"
                        write_clip(frames, settings.clips_dir / rel_b, 5.0)
                    query = Query(
                        trial_id=trial.id,
                        seq=seq,
                        kind=guidance,
                        step=seq,
                        abstract_state=[0, 1],
                        info={},
                        clip_path=rel_a,
                        clip_path_b=rel_b,
                    )
                    db.add(query)
                    db.flush()
                    query_ids.append(query.id)
    engine.dispose()
    return Seeded(data_dir, tokens, query_ids, study_ids, participant_ids, slugs)


def make_app(data_dir: Path):  # noqa: ANN201 (FastAPI)
    """The study server's ASGI app on ``data_dir``, without learner workers."""
    from app.core.config import Settings
    from app.main import create_app

    arm = Path(data_dir) / ARM
    robot = str(arm) if arm.exists() else ""
    return create_app(Settings(data_dir=data_dir, robot=robot), start_workers=False)


_CSRF_FIELD = re.compile(r'name="csrf_token" value="([^"]+)"')


def login_cookie(app: Any) -> tuple[dict[str, str], str]:
    """The experimenter's session cookie and CSRF token (logged in through the real form)."""
    from schemathesis.python import asgi

    with asgi.get_client(app) as client:
        page = client.get("/admin/login")
        res = client.post(
            "/admin/login",
            data={
                "username": USERNAME,
                "password": PASSWORD,
                "csrf_token": _CSRF_FIELD.search(page.text).group(1),
            },
            allow_redirects=False,
        )
        if res.status_code != 303:
            raise RuntimeError(f"fuzz login failed: {res.status_code} {res.text[:200]}")
        cookie = {"dualguide_session": client.cookies.get("dualguide_session")}
        token = _CSRF_FIELD.search(client.get("/admin", cookies=cookie).text).group(1)
        return cookie, token


def fuzz(
    app: Any,
    seeded: Seeded,
    cases_per_operation: int,
    seed_value: int = 0,
    only: set[str] | None = None,
) -> FuzzReport:
    """Run ``cases_per_operation`` generated cases against every operation of the schema
    (``only``: just these, named ``"GET /s/{slug}"``)."""
    import schemathesis
    from hypothesis import strategies as st

    if not seeded.cookie:
        seeded.cookie, seeded.csrf = login_cookie(app)
    # the schema is for logged-in experimenters only
    schema = schemathesis.openapi.from_asgi("/openapi.json", app, cookies=seeded.cookie)
    report = FuzzReport()
    began = time.monotonic()
    real = {
        "token": st.sampled_from(seeded.tokens),
        "query_id": st.sampled_from(seeded.query_ids),
        "study_id": st.sampled_from(seeded.study_ids),
        "participant_id": st.sampled_from(seeded.participant_ids),
        "which": st.sampled_from(["a", "b"]),
        "what": st.sampled_from(["survey", "responses", "trials"]),
        "slug": st.sampled_from(seeded.slugs or ["none"]),
    }
    swaps = st.fixed_dictionaries({k: st.one_of(st.none(), v) for k, v in real.items()})
    for result in schema.get_all_operations():
        operation = result.ok()
        label = f"{operation.method.upper()} {operation.path}"
        if only is not None and label not in only:
            continue
        done = _fuzz_operation(operation, label, swaps, seeded, report, cases_per_operation)
        report.per_operation[label] = done
        report.cases += done
    report.seconds = time.monotonic() - began
    return report


def _fuzz_operation(
    operation: Any, label: str, swaps: Any, seeded: Seeded, report: FuzzReport, n: int
) -> int:
    """Run ``n`` generated cases of one operation; returns how many ran."""
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import strategies as st

    done = [0]
    # the public link reads the recruiter's id under the study's own name (not in the schema)
    recruiter_id = st.one_of(st.none(), st.sampled_from(["alice", "bob"]), st.text(max_size=40))

    @settings(
        max_examples=n,
        deadline=None,
        database=None,
        derandomize=True,
        phases=[Phase.explicit, Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(
        case=operation.as_strategy(),
        swap=swaps,
        logged_in=st.booleans(),
        external_id=recruiter_id,
    )
    def one(case: Any, swap: dict[str, Any], logged_in: bool, external_id: str | None) -> None:
        params = case.path_parameters or {}
        for name, value in swap.items():
            if value is not None and name in params:
                params[name] = value
        if label == "GET /s/{slug}" and external_id is not None:
            case.query = {**(case.query or {}), "PROLIFIC_PID": external_id}
        # a logout would revoke the seeded login for every later case: it goes without it
        logged_in = logged_in and label != "POST /admin/logout"
        cookies = seeded.cookie if logged_in else None
        headers = {"X-CSRF-Token": seeded.csrf} if logged_in else None
        done[0] += 1
        try:
            response = case.call(cookies=cookies, headers=headers)
        except Exception as exc:  # noqa: BLE001 (an exception out of the app is a failure)
            report.server_errors.append(f"{label}: raised {exc!r}\n{_curl(case)}")
            return
        report.statuses[response.status_code] += 1
        report.operation_statuses.setdefault(label, Counter())[response.status_code] += 1
        if response.status_code >= 500:
            report.server_errors.append(
                f"{label}: {response.status_code} {response.text[:300]}\n{_curl(case)}"
            )

    one()
    return done[0]


def _curl(case: Any) -> str:
    try:
        return case.as_curl_command()
    except Exception:  # noqa: BLE001
        return repr(case)


def main(argv: list[str] | None = None) -> int:
    """Run the fuzzer with >= ``--cases`` cases in all and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=1000, help="cases in all (at least)")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="dualguide-fuzz-") as tmp:
        data = Path(tmp) / "data"
        seeded = seed(data)
        app = make_app(data)
        import schemathesis

        seeded.cookie, seeded.csrf = login_cookie(app)
        loaded = schemathesis.openapi.from_asgi("/openapi.json", app, cookies=seeded.cookie)
        n_ops = len(list(loaded.get_all_operations()))
        per_op = -(-args.cases // n_ops)
        report = fuzz(app, seeded, per_op)
    print(f"{report.cases} cases over {n_ops} operations in {report.seconds:.0f} s")
    print(f"statuses: {dict(sorted(report.statuses.items()))}")
    print(f"server errors (5xx or raised): {len(report.server_errors)}")
    for line in report.server_errors[:20]:
        print("  " + line.replace("\n", "\n    "))
    if not args.no_write:
        from bench.report import machine, update_results, write_rows

        update_results(
            {"fuzz_cases": report.cases, "fuzz_server_errors": len(report.server_errors)}
        )
        statuses = ", ".join(f"{k}: {v}" for k, v in sorted(report.statuses.items()))
        write_rows(
            "fuzz",
            [
                f"| Fuzzing (schemathesis 4, OpenAPI, {n_ops} operations) | cases | "
                f"{report.cases} | 0 server errors | **{len(report.server_errors)} server errors** "
                f"(statuses {statuses}); {report.seconds:.0f} s | `.venv/bin/python bench/fuzz.py "
                f"--cases {args.cases}` | {machine()} |"
            ],
        )
    return 1 if report.server_errors else 0


if __name__ == "__main__":
    sys.exit(main())
