"""Log a test client in as an experimenter the way a browser does (with the CSRF tokens).

    from experimenter_login import login
    res = login(client, "exp", "password1")   # the login's answer (redirects followed)
    made = new_study(client, name="s", budget=10, n_participants=2)   # its id, links...

The login page's form carries a token bound to a pre-login cookie; after the login, the
client sends the login's own token in ``X-CSRF-Token`` on every request (as admin.js
does), so the state-changing experimenter calls work as before.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

_TOKEN = re.compile(r'name="csrf_token" value="([^"]+)"')


def page_token(html: str) -> str:
    """The CSRF token a page's forms carry."""
    found = _TOKEN.search(html)
    if found is None:
        raise AssertionError("no csrf_token in the page")
    return found.group(1)


def login(client: httpx.Client, username: str, password: str, **fields: str) -> httpx.Response:
    """Log ``client`` in (form post with the login token) and keep the login's token."""
    client.headers.pop("X-CSRF-Token", None)
    token = page_token(client.get("/admin/login").text)
    res = client.post(
        "/admin/login",
        data={"username": username, "password": password, "csrf_token": token, **fields},
        follow_redirects=True,
    )
    if res.status_code == 200 and "csrf_token" in res.text:
        client.headers["X-CSRF-Token"] = page_token(res.text)
    return res


def add_experimenter(data_dir: Path, username: str, password: str) -> None:
    """Create an experimenter in the database of ``data_dir`` (before or while it serves)."""
    from app.core.config import load_settings
    from app.db import make_engine, make_sessionmaker, session_scope, upgrade_to_head
    from app.services.studies import create_experimenter
    from tests import pg

    settings = load_settings(data_dir=Path(data_dir), database_url=pg.url_for(data_dir))
    upgrade_to_head(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with session_scope(make_sessionmaker(engine)) as db:
            create_experimenter(db, username, password)
    finally:
        engine.dispose()


def new_study(client: httpx.Client, **fields: object) -> dict:
    """Create a study through the experimenter API as ``client`` (``fields``: the JSON body);
    the answer's JSON (``id``, ``links``...). A refused study raises AssertionError."""
    res = client.post("/admin/api/studies", json=fields)
    if res.status_code != 200:
        raise AssertionError(f"the study was refused: {res.status_code} {res.text[:500]}")
    return res.json()


def link_tokens(links: list[str]) -> list[str]:
    """The participants' tokens in their links (``.../p/<token>``)."""
    return [link.rsplit("/p/", 1)[1] for link in links]


@contextmanager
def logged_in(url: str, username: str, password: str) -> Iterator[httpx.Client]:
    """``with logged_in(url, user, password) as client``: an HTTP client logged in there."""
    with httpx.Client(base_url=url, timeout=30.0) as client:
        res = login(client, username, password)
        if res.status_code != 200:
            raise AssertionError(f"login failed: {res.status_code} {res.text[:300]}")
        yield client


def serve(live_server, tmp_path: Path, **settings: object):  # noqa: ANN001, ANN201
    """``server, data = serve(live_server, tmp_path, **settings)``: ``dualguide serve`` on
    a fresh data folder with the experimenter ``exp`` (password ``password1``)."""
    data = tmp_path / "data"
    add_experimenter(data, "exp", "password1")
    return live_server(data, **settings), data


def app_with_experimenters(data_dir: Path, users: dict[str, str]):  # noqa: ANN201
    """An app on a fresh data folder (the session's database: SQLite or PostgreSQL) with
    these experimenters (username -> password), workers off: for TestClient modules."""
    from app.core.config import Settings
    from app.main import create_app
    from app.services.studies import create_experimenter
    from tests import pg

    data_dir.mkdir(parents=True)
    web = create_app(
        Settings(data_dir=data_dir, database_url=pg.url_for(data_dir)), start_workers=False
    )
    with web.state.sessions() as db:
        for username, password in users.items():
            create_experimenter(db, username, password)
        db.commit()
    return web
