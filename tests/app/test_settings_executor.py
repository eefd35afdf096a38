"""Settings refuse a Ray cluster on SQLite (its nodes cannot open this machine's file)."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from app.core.config import Settings


def test_ray_cluster_with_sqlite_is_refused_with_the_fix_in_the_message(tmp_path):
    with pytest.raises(ValidationError, match="DUALGUIDE_DATABASE_URL=postgresql"):
        Settings(data_dir=tmp_path, executor="ray", ray_address="10.0.0.5:6379")
    with pytest.raises(ValidationError, match="needs a database every node can reach"):
        Settings(
            data_dir=tmp_path,
            executor="ray",
            ray_address="auto",
            database_url=f"sqlite:///{tmp_path}/x.db",
        )


def test_local_ray_on_sqlite_and_a_cluster_on_postgresql_are_accepted(tmp_path):
    local = Settings(data_dir=tmp_path, executor="ray").resolved()
    assert local.executor == "ray" and local.database_url.startswith("sqlite")
    cluster = Settings(
        data_dir=tmp_path,
        executor="ray",
        ray_address="10.0.0.5:6379",
        database_url="postgresql+psycopg://dg@127.0.0.1:5432/dg",
    )
    assert cluster.ray_address == "10.0.0.5:6379"
    # the default executor never asks for a shared database
    assert Settings(data_dir=tmp_path, ray_address="10.0.0.5:6379").executor == "local"
