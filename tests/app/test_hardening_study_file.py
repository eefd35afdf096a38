"""Study files and the study API: clear errors, unknown keys refused, owners and their names.

- ``dualguide study create --file`` (a subprocess on a real database): a 400-digit number
  and one of 5,000 digits give an error message, never a traceback; an unknown key is
  refused; without ``--owner`` the study belongs to the first admin, or is refused when
  there is none.
- The API (in-process ``TestClient``): unknown keys are refused (422), a ``study.json``
  export is accepted back; study names are unique per owner (two experimenters may both
  have a "pilot", and a 409 never tells another's names), slugs stay unique.
- The migration to names unique per owner, up and down, on SQLite and (``--db
  postgresql``) PostgreSQL.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import pytest
from alembic import command
from experimenter_login import app_with_experimenters, login
from fastapi.testclient import TestClient
from sqlalchemy import select, text
from sqlalchemy.exc import IntegrityError

from app.core.errors import Conflict
from app.db import alembic_config, make_engine, make_sessionmaker, upgrade_to_head
from app.models import Experimenter, Study
from app.services.studies import StudySpec, create_experimenter, create_study, find_study
from tests import pg

TWO = [
    {"label": "A", "algo": "ef-10", "budget": 5},
    {"label": "B", "algo": "dref", "budget": 5},
]


def _create(run_cli, data, path, document: object, *extra: str):  # noqa: ANN001, ANN202
    """``study create --file`` of ``document``; its stderr unwrapped from rich's error box."""
    path.write_text(document if isinstance(document, str) else json.dumps(document))
    done = run_cli("study", "create", "--file", str(path), "--data-dir", str(data), *extra)
    done.stderr = " ".join(re.sub("[│╭╮╰╯─]", " ", done.stderr).split())
    return done


def _add(data, username: str, admin: bool) -> None:  # noqa: ANN001
    """An experimenter (an admin or not) in the database of ``data``."""
    data.mkdir(parents=True, exist_ok=True)
    upgrade_to_head(pg.url_for(data))
    engine = make_engine(pg.url_for(data))
    with make_sessionmaker(engine)() as db:
        create_experimenter(db, username, "password1", admin=admin)
        db.commit()
    engine.dispose()


def test_study_file_errors_owner_and_first_admin(tmp_path, run_cli) -> None:
    data, path = tmp_path / "data", tmp_path / "study.json"
    huge = "9" * 400
    conditions = json.dumps([{**TWO[0], "params": {"p": "HUGE"}}, TWO[1]]).replace('"HUGE"', huge)
    done = _create(run_cli, data, path, f'{{"name": "n", "conditions": {conditions}}}')
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert "out of range [0, 100]" in done.stderr and huge not in done.stderr
    done = _create(run_cli, data, path, '{"name": "n", "seed": ' + "9" * 5000 + "}")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert "digits" in done.stderr
    document = {"name": "n", "n_participant": 3, "conditions": [{**TWO[0], "x": 1}, TWO[1]]}
    done = _create(run_cli, data, path, document)
    assert done.returncode == 2 and "Extra inputs are not permitted" in done.stderr, done.stderr
    assert "n_participant" in done.stderr and "conditions.0.x" in done.stderr

    # no admin yet: refused (an experimenter who is not one does not count)
    _add(data, "ann", admin=False)
    done = _create(run_cli, data, path, {"name": "mine", "n_participants": 1})
    assert done.returncode == 2 and "no admin to own the study" in done.stderr, done.stderr
    _add(data, "boss", admin=True)
    _add(data, "deputy", admin=True)
    done = _create(run_cli, data, path, {"name": "mine", "n_participants": 1})
    assert done.returncode == 0, done.stderr
    done = _create(run_cli, data, path, {"name": "mine", "n_participants": 1}, "--owner", "ann")
    assert done.returncode == 0, done.stderr  # the same name, another owner
    engine = make_engine(pg.url_for(data))
    with make_sessionmaker(engine)() as db:
        owners = db.execute(
            select(Study.name, Experimenter.username)
            .join(Experimenter, Study.owner_id == Experimenter.id)
            .order_by(Study.id)
        ).all()
    engine.dispose()
    assert [tuple(row) for row in owners] == [("mine", "boss"), ("mine", "ann")]
    shown = run_cli("study", "show", "--data-dir", str(data), "--study", "mine")
    said = " ".join(re.sub("[│╭╮╰╯─]", " ", shown.stderr).split())
    assert shown.returncode == 2 and "several studies are named 'mine'" in said, said


@pytest.fixture(scope="module")
def clients(tmp_path_factory) -> Iterator[tuple[TestClient, TestClient]]:
    """One app for the module; ann and ben logged in (tests make distinct studies)."""
    web = app_with_experimenters(
        tmp_path_factory.mktemp("studyfile") / "data", {"ann": "password1", "ben": "password2"}
    )
    with TestClient(web) as ann, TestClient(web) as ben:
        login(ann, "ann", "password1")
        login(ben, "ben", "password2")
        yield ann, ben


def test_api_refuses_unknown_keys_and_takes_a_study_json_back(clients) -> None:
    ann, _ = clients
    res = ann.post("/admin/api/studies", json={"name": "typo", "n_participant": 3})
    assert res.status_code == 422 and "n_participant" in res.json()["detail"], res.text
    res = ann.post(
        "/admin/api/studies",
        json={"name": "typo", "conditions": [{**TWO[0], "param": {"p": 5}}, TWO[1]]},
    )
    assert res.status_code == 422 and "conditions.0.param" in res.json()["detail"], res.text
    res = ann.post("/admin/api/studies", json={"name": "exported", "conditions": TWO})
    assert res.status_code == 200, res.text
    document = ann.get(f"/admin/studies/{res.json()['id']}/export/study.json").json()
    assert document["code_version"]
    again = ann.post("/admin/api/studies", json={**document, "name": "again", "slug": None})
    assert again.status_code == 200, again.text
    copy = ann.get(f"/admin/studies/{again.json()['id']}/export/study.json").json()
    assert {k: v for k, v in copy.items() if k not in ("name", "slug")} == {
        k: v for k, v in document.items() if k not in ("name", "slug")
    }


def test_names_are_unique_per_owner_and_slugs_across_the_server(clients) -> None:
    ann, ben = clients
    first = ann.post("/admin/api/studies", json={"name": "pilot", "budget": 5})
    assert first.status_code == 200, first.text
    theirs = ben.post("/admin/api/studies", json={"name": "pilot", "budget": 5})
    assert theirs.status_code == 200, theirs.text  # another owner's name tells nothing
    res = ann.post("/admin/api/studies", json={"name": "pilot", "budget": 5})
    assert res.status_code == 409
    assert res.json()["detail"] == "you have a study named 'pilot' already; pick another name"
    slugs = [
        client.get(f"/admin/studies/{res.json()['id']}/export/study.json").json()["slug"]
        for client, res in ((ann, first), (ben, theirs))
    ]
    assert slugs == ["pilot", "pilot-2"]
    res = ann.post("/admin/api/studies", json={"name": "own", "slug": "pilot-2", "budget": 5})
    assert res.status_code == 409 and "/s/pilot-2" in res.json()["detail"]
    with ann.app.state.sessions() as db, pytest.raises(Conflict, match="several studies"):
        find_study(db, "pilot")


def test_the_migration_moves_name_uniqueness_to_each_owner(tmp_path) -> None:
    url = pg.url_for(tmp_path / "migrated")
    (tmp_path / "migrated").mkdir()
    upgrade_to_head(url)
    engine = make_engine(url)
    sessions = make_sessionmaker(engine)
    with sessions() as db:
        ann = create_experimenter(db, "ann", "password1")
        ben = create_experimenter(db, "ben", "password1")
        create_study(db, StudySpec(name="shared name", budget=5, n_participants=0), owner=ann)
        create_study(db, StudySpec(name="shared name", budget=5, n_participants=0), owner=ben)
        db.commit()
        ids = (ann.id, ben.id)
    with engine.connect() as con, pytest.raises(IntegrityError):
        con.execute(  # the database itself refuses a second "shared name" of ann's
            text(
                "insert into study (name, task, guidance, instructions, seed, owner_id, "
                "created_at, trust_external_ids) values ('shared name', 'reaching-sim', "
                "'evaluative', '', 0, :owner, CURRENT_TIMESTAMP, false)"
            ),
            {"owner": ids[0]},
        )
    # down (the names must differ then) and up again: the studies are kept
    with sessions() as db:
        db.scalars(select(Study).order_by(Study.id)).all()[1].name = "other name"
        db.commit()
    engine.dispose()
    command.downgrade(alembic_config(url), "0005_access")
    engine = make_engine(url)
    with engine.connect() as con:
        names = con.execute(text("select name from study order by id")).scalars().all()
        assert names == ["shared name", "other name"]
        with pytest.raises(IntegrityError):  # names unique across the server again
            con.execute(text("update study set name = 'shared name'"))
    engine.dispose()
    upgrade_to_head(url)
    engine = make_engine(url)
    with make_sessionmaker(engine)() as db:
        assert [s.name for s in db.scalars(select(Study).order_by(Study.id))] == names
    engine.dispose()
