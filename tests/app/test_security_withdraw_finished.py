"""A participant who finished the study cannot be withdrawn (through the
API that would turn complete data into a withdrawal).

Against ``dualguide serve`` on loopback, with one scripted participant (``run_bot``).
"""

from __future__ import annotations

from experimenter_login import logged_in, new_study, serve

from app.bot import run_bot
from tests import pg


def test_finished_participant_cannot_be_withdrawn(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    with logged_in(server.url, "exp", "password1") as admin:
        links = new_study(admin, name="w", budget=10, n_participants=2)["links"]
        run_bot(server.url, links[0], teacher="random", timeout_s=120)
        people = admin.get("/admin/api/studies/1/progress").json()["participants"]
        done, waiting = people
        assert done["phase"] == "done" and waiting["phase"] == "instructions"

        res = admin.post(f"/admin/api/participants/{done['id']}/withdraw")
        assert res.status_code == 409 and "finished" in res.json()["detail"]
        assert admin.post(f"/admin/api/participants/{waiting['id']}/withdraw").status_code == 200
    con = pg.connect(data)
    phases = [r[0] for r in con.execute("select phase from participant order by number")]
    statuses = {
        r[0]
        for r in con.execute("select status from trial where participant_id = ?", (done["id"],))
    }
    con.close()
    assert phases == ["done", "withdrawn"] and statuses == {"done"}
