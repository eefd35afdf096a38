"""The JSON API validates a study like the form does: a name of spaces, too many
conditions, blank labels and over-long texts are 422 with a short message (the API must
not store a study named "   " or any number of conditions).

Against ``dualguide serve`` on loopback.
"""

from __future__ import annotations

from experimenter_login import logged_in, serve


def test_study_api_validates_like_the_form(tmp_path, live_server) -> None:
    server, data = serve(live_server, tmp_path)
    cond = {"algo": "dref", "budget": 5}
    bad = [
        ({"name": "   "}, "name"),
        ({"name": "\t\n"}, "name"),
        ({"name": "x", "conditions": [{**cond, "label": f"c{i}"} for i in range(7)]}, "conditions"),
        ({"name": "x", "conditions": [{**cond, "label": "  "}, {**cond, "label": "b"}]}, "label"),
        ({"name": "x", "instructions": "i" * 20_001}, "instructions"),
        ({"name": "x", "task": "t" * 5000}, "task"),
        ({"name": "x", "seed": -1}, "seed"),
    ]
    with logged_in(server.url, "exp", "password1") as admin:
        for body, where in bad:
            res = admin.post("/admin/api/studies", json=body)
            assert res.status_code == 422, (where, res.text)
            assert where in res.json()["detail"] and len(res.content) < 600, res.text
        # the form says the same about a name of spaces
        page = admin.get("/admin/studies/new").text
        token = page.split('name="csrf_token" value="', 1)[1].split('"', 1)[0]
        res = admin.post(
            "/admin/studies",
            data={
                "name": "   ",
                "task": "reaching-sim",
                "guidance": "evaluative",
                "csrf_token": token,
            },
        )
        assert res.status_code == 422 and 'id="form-error"' in res.text
        assert admin.get("/admin/api/studies/1/progress").status_code == 404  # nothing stored
        # six conditions and a padded name are fine (the name is stored stripped)
        six = [{**cond, "label": f"c{i}"} for i in range(6)]
        res = admin.post(
            "/admin/api/studies", json={"name": "  six  ", "conditions": six, "n_participants": 1}
        )
        assert res.status_code == 200, res.text
        assert "<h1>six</h1>" in admin.get(f"/admin/studies/{res.json()['id']}").text
