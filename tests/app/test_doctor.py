"""``dualguide doctor`` and ``dualguide --version`` on this machine: what they find, what
they tell a lab to fix, and their exit status."""

from __future__ import annotations

import re
import socket
from pathlib import Path

from conftest import ROOT, server_env

from app.core.config import Settings
from app.core.version import code_version
from app.db import alembic_config, migration_head, upgrade_to_head
from app.services import doctor


def _lines(output: str) -> dict[str, str]:
    """Each check's line (status and detail) by its name, with its fix line appended."""
    found: dict[str, str] = {}
    last = ""
    for line in output.splitlines():
        m = re.match(r"(OK|WARN|SKIP|FAIL)\s+(.+?)\s{2,}(.*)", line)
        if m:
            last = m.group(2)
            found[last] = f"{m.group(1)} {m.group(3)}"
        elif line.strip().startswith("fix:") and last:
            found[last] += " | " + line.strip()
    return found


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_version_prints_the_exports_code_version(run_cli) -> None:
    done = run_cli("--version")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"dualguide {code_version()}"
    assert re.fullmatch(r"dualguide 0\.1\.0\+g[0-9a-f]{12}(\+dirty)?\n", done.stdout)


def test_doctor_finds_everything_here(tmp_path: Path, run_cli) -> None:
    data = tmp_path / "data"
    data.mkdir()
    upgrade_to_head(f"sqlite:///{data / 'dualguide.db'}")
    env = server_env()
    env.pop("DUALGUIDE_DATABASE_URL", None)
    done = run_cli("doctor", "--data-dir", str(data), env=env, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    checks = _lines(done.stdout)
    assert set(checks) == {
        "package data", "EGL rendering", "OpenCV", "H.264 encoding", "database", "free disk",
        "Ray",
    }  # fmt: skip
    for name, line in checks.items():
        assert line.startswith("SKIP" if name == "Ray" else "OK "), (name, line)
    assert f"schema at migration {migration_head()}" in checks["database"]
    assert "3 oracles, 3 pools" in checks["package data"]
    assert "off-screen frame drawn" in checks["EGL rendering"]
    assert done.stdout.startswith(f"dualguide {code_version()} ")
    assert "everything a study needs is here" in done.stdout


def test_doctor_reports_a_bad_database_and_too_little_disk_with_their_fixes(
    tmp_path: Path, run_cli
) -> None:
    env = server_env()
    env["DUALGUIDE_DATABASE_URL"] = (
        f"postgresql+psycopg://nobody:secret@127.0.0.1:{_closed_port()}/study"
    )
    done = run_cli("doctor", "--data-dir", str(tmp_path / "data"), "--min-free-gb", "1e9", env=env)
    assert done.returncode == 1, done.stdout + done.stderr
    checks = _lines(done.stdout)
    database = checks["database"]
    assert database.startswith("FAIL cannot connect to postgresql+psycopg://nobody:***@127.0.0.1")
    assert "secret" not in done.stdout
    assert "fix: check DUALGUIDE_DATABASE_URL (postgresql+psycopg://USER:PASSWORD@HOST" in database
    disk = checks["free disk"]
    assert disk.startswith("FAIL ") and "under the 1e+09 GB needed" in disk
    assert "fix: free some space there, or choose a data folder on a larger disk" in disk
    # the rest is still checked, and found
    assert checks["H.264 encoding"].startswith("OK ") and checks["EGL rendering"].startswith("OK ")
    assert "2 missing: database, free disk" in done.stderr


def test_doctor_database_states(tmp_path: Path) -> None:
    from alembic import command

    url = f"sqlite:///{tmp_path / 'old.db'}"
    settings = Settings(data_dir=tmp_path, database_url=url)
    fresh = doctor.check_database(settings, tmp_path)
    assert fresh.status == "OK" and "not created yet" in fresh.detail
    assert not (tmp_path / "old.db").exists()  # looking creates nothing

    command.upgrade(alembic_config(url), "0001")
    behind = doctor.check_database(settings, tmp_path)
    assert behind.status == "WARN" and "at migration 0001," in behind.detail
    assert "migrates it on start" in behind.fix

    from sqlalchemy import create_engine, text

    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("update alembic_version set version_num = '9999_future'"))
    engine.dispose()
    future = doctor.check_database(settings, tmp_path)
    assert future.failed and "unknown to this code" in future.detail

    no_driver = doctor.check_database(
        Settings(data_dir=tmp_path, database_url="postgresql+nodriver://u@127.0.0.1/x"), tmp_path
    )
    assert no_driver.failed and "postgresql+psycopg://" in no_driver.fix


def test_doctor_disk_threshold(tmp_path: Path) -> None:
    assert doctor.check_disk(tmp_path, 0.001).status == "OK"
    low = doctor.check_disk(tmp_path / "not-yet", 1e12)
    assert low.failed and "(not created yet)" in low.detail and "under the 1e+12 GB" in low.detail


def test_doctor_ray_unreachable_and_unconfigured(tmp_path: Path) -> None:
    assert doctor.check_ray(Settings(data_dir=tmp_path)).status == "SKIP"
    address = f"127.0.0.1:{_closed_port()}"
    settings = Settings(
        data_dir=tmp_path,
        executor="ray",
        ray_address=address,
        database_url="postgresql+psycopg://u@127.0.0.1/x",
    )
    result = doctor.check_ray(settings)
    assert result.failed and f"the Ray cluster at {address} does not answer" in result.detail
    assert "ray start --head" in result.fix


def test_doctor_names_the_debian_packages_dev_sh_installs() -> None:
    dev_sh = (ROOT / "scripts" / "dev.sh").read_text()
    listed = set(re.search(r"apt_pkgs=\(([^)]*)\)", dev_sh).group(1).split())
    assert set(doctor.EGL_PACKAGES) | set(doctor.OPENCV_PACKAGES) <= listed
