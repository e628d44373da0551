from __future__ import annotations

import pytest

from service.layers.gpkg import GeoPackageStore

from ._postgres import Cluster


@pytest.fixture(scope="session")
def postgres():
    cluster = Cluster()
    yield cluster
    cluster.destroy()


@pytest.fixture(params=["geopackage", "postgis"])
def store(request, tmp_path):
    """Each store test runs against both backends; each gets an empty store."""
    if request.param == "geopackage":
        s = GeoPackageStore(tmp_path)
        yield s
        return
    from service.layers.postgis import PostGISStore

    cluster = request.getfixturevalue("postgres")
    s = PostGISStore(cluster.url)
    for meta in s.list():
        s.delete(meta.name)
    yield s
    s.close()


TOKEN = "test-admin-token"


@pytest.fixture(params=["geopackage", "postgis"])
def make_app(request, tmp_path):
    """Apps on one store (GeoPackage in a temporary directory, or the suite's
    PostGIS), as two workers or two replicas of a service would share it."""
    from fastapi.testclient import TestClient

    from service.settings import Settings
    from service.web.app import create_app

    kind = request.param
    url = request.getfixturevalue("postgres").url if kind == "postgis" else None
    clients: list[TestClient] = []

    def make(**overrides):
        s = Settings(**{"data_dir": str(tmp_path), "database_url": url, "admin_token": TOKEN, **overrides})
        c = TestClient(create_app(s))
        c.__enter__()
        clients.append(c)
        return c

    first = make()
    for meta in first.app.state.layers.store.list():
        first.app.state.layers.store.delete(meta.name)
    make.kind = kind
    yield make
    for c in clients:
        c.__exit__(None, None, None)
