"""Counterbalancing: appendix 4.1's six orders for three conditions, Latin squares otherwise."""

from __future__ import annotations

import itertools
import sqlite3

from experimenter_login import login
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app
from app.services.counterbalance import balanced_latin_square, order_for
from app.services.studies import create_experimenter

APPENDIX = [
    ["DREF", "EF-50%", "EF-25%"],
    ["DREF", "EF-25%", "EF-50%"],
    ["EF-50%", "DREF", "EF-25%"],
    ["EF-50%", "EF-25%", "DREF"],
    ["EF-25%", "DREF", "EF-50%"],
    ["EF-25%", "EF-50%", "DREF"],
]


def test_twelve_participants_get_the_appendix_orders_in_turn_and_they_are_stored(tmp_path) -> None:
    web = create_app(Settings(data_dir=tmp_path), start_workers=False)
    with web.state.sessions() as db:
        create_experimenter(db, "exp", "password1")
        db.commit()
    with TestClient(web) as client:
        login(client, "exp", "password1")
        res = client.post("/admin/api/studies", json={"name": "cb", "n_participants": 12})
        assert res.status_code == 200, res.text
        study = res.json()["id"]
        people = client.get(f"/admin/api/studies/{study}/progress").json()["participants"]
        assert [p["order"] for p in people] == APPENDIX + APPENDIX
        # trials were created in that order
        con = sqlite3.connect(tmp_path / "dualguide.db")
        rows = con.execute(
            "select p.number, t.position, c.label from trial t join participant p on p.id = t.participant_id "
            "join condition c on c.id = t.condition_id order by p.number, t.position"
        ).fetchall()
        assert [r[2] for r in rows if r[0] == 7] == APPENDIX[1]
        # stored, never recomputed: an edited order in the database is what the server shows
        con.execute("update participant set \"order\" = '[1, 0, 2]' where number = 0")
        con.commit()
        first = client.get(f"/admin/api/studies/{study}/progress").json()["participants"][0]
        assert first["order"] == ["EF-25%", "EF-50%", "DREF"]


def test_latin_squares_balance_positions_and_neighbours() -> None:
    for n in (2, 4, 5):
        rows = balanced_latin_square(n)
        assert len(rows) == (n if n % 2 == 0 else 2 * n)
        for pos in range(n):  # every condition equally often in every position
            counts = [sum(1 for r in rows if r[pos] == c) for c in range(n)]
            assert len(set(counts)) == 1
        pairs = [p for r in rows for p in itertools.pairwise(r)]  # ordered neighbours balanced
        counts = [pairs.count(p) for p in itertools.permutations(range(n), 2)]
        assert len(set(counts)) == 1
    assert [order_for(i, 4) for i in range(5)][4] == order_for(0, 4)
