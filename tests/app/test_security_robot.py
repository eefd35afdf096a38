"""The robot arm's STOP and release: for an admin and the experimenters of a study on it.

Against ``dualguide serve`` on loopback with a configured arm: an experimenter who can
open no study of a real task gets 404 for both (as for a route that does not exist) and
the latch stays as it was; the study's owner, its collaborator and an admin (``dualguide
admin create --admin``) may; the server log names who set and who released the latch.
"""

from __future__ import annotations

import re
from types import SimpleNamespace

from experimenter_login import add_experimenter, logged_in, page_token

from app.services import robot
from sim.real import Calibration
from tests import pg

STOP, RELEASE = "/admin/api/robot/stop", "/admin/api/robot/resume"


def _log_lines(server) -> list[str]:  # noqa: ANN001
    return [line for line in server.log_path.read_text().splitlines() if "dualguide.robot" in line]


def test_only_the_arms_experimenters_and_admins_stop_and_release_it(
    tmp_path, live_server, run_cli
) -> None:  # noqa: ANN001
    data = tmp_path / "data"
    cal = Calibration(hostname="127.0.0.1").save(tmp_path / "arm.json")
    for name in ("owner", "helper", "stranger", "simmer"):
        add_experimenter(data, name, "password1")
    made = run_cli(
        "admin", "create", "--data-dir", str(data), "--username", "boss", "--admin",
        "--password-stdin", input_text="password1\n",
    )  # fmt: skip
    assert made.returncode == 0 and "admin 'boss' ready" in made.stdout, made.stderr
    server = live_server(data, robot=str(cal))
    settings = SimpleNamespace(data_dir=data)  # where robot.stop_file finds the latch
    with (
        logged_in(server.url, "owner", "password1") as owner,
        logged_in(server.url, "helper", "password1") as helper,
        logged_in(server.url, "stranger", "password1") as stranger,
        logged_in(server.url, "simmer", "password1") as simmer,
        logged_in(server.url, "boss", "password1") as boss,
    ):
        res = owner.post("/admin/api/studies", json={"name": "arm", "task": "reaching-real"})
        assert res.status_code == 200, res.text
        study = res.json()["id"]
        res = simmer.post("/admin/api/studies", json={"name": "sim", "task": "reaching-sim"})
        assert res.status_code == 200, res.text
        unknown = stranger.post("/admin/api/robot/nothing-here")

        # nobody else: 404 like an unknown route, the latch untouched
        for client in (stranger, simmer, helper):
            for path in (STOP, RELEASE):
                res = client.post(path)
                assert res.status_code == 404, (path, res.text)
                assert path in res.json()["detail"]
                assert res.json()["detail"].replace(path, "") == unknown.json()["detail"].replace(
                    "/admin/api/robot/nothing-here", ""
                )
        assert not robot.is_stopped(settings)

        assert owner.post(STOP).json()["stopped"] is True
        assert robot.is_stopped(settings)
        assert stranger.post(RELEASE).status_code == 404
        assert robot.is_stopped(settings)  # still set

        # a collaborator of the study on the arm may, once added
        dashboard = owner.get(f"/admin/studies/{study}").text
        res = owner.post(
            f"/admin/studies/{study}/collaborators",
            data={"username": "helper", "csrf_token": page_token(dashboard)},
        )
        assert res.status_code in (200, 303), res.text
        assert helper.post(RELEASE).json()["stopped"] is False
        assert not robot.is_stopped(settings)

        # an admin sees no study on the arm and may still
        assert boss.get(f"/admin/studies/{study}").status_code == 404
        assert boss.post(STOP).json()["stopped"] is True
        assert boss.post(RELEASE).json()["stopped"] is False
        assert not robot.is_stopped(settings)
    server.stop()
    lines = _log_lines(server)
    said = [re.search(r"robot (STOP|release) by (\w+) '(\w+)'", line).groups() for line in lines]
    assert said == [
        ("STOP", "experimenter", "owner"),
        ("release", "experimenter", "helper"),
        ("STOP", "admin", "boss"),
        ("release", "admin", "boss"),
    ], lines
    assert all(" INFO " in line for line in lines)


def test_admin_role_is_kept_unless_changed(tmp_path, run_cli) -> None:  # noqa: ANN001
    """``admin create`` without --admin keeps an admin's role; --no-admin takes it away."""
    data = tmp_path / "data"

    def create(*flags: str) -> str:
        done = run_cli(
            "admin", "create", "--data-dir", str(data), "--username", "ann", *flags,
            "--password-stdin", input_text="password1\n",
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        return done.stdout

    def is_admin() -> bool:
        con = pg.connect(data)
        try:
            sql = "select is_admin from experimenter where username = ?"
            return bool(con.execute(sql, ("ann",)).fetchone()[0])
        finally:
            con.close()

    assert "experimenter 'ann' ready" in create()
    assert not is_admin()
    assert "admin 'ann' ready" in create("--admin")
    assert is_admin()
    assert "admin 'ann' ready" in create()  # a new password keeps the role
    assert is_admin()
    assert "experimenter 'ann' ready" in create("--no-admin")
    assert not is_admin()
