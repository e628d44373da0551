"""Every path's answer comes from one builder (``output.path_answer``): tightened or smoothed, in one
plane or in pieces, with a detour, or as one of a plan's paths, it is the document's ``PathFeature``
(a plan's, its ``RouteAnswer``), checked here against the models the OpenAPI document is made of."""

from __future__ import annotations

import tempfile

import pytest
from fastapi.testclient import TestClient

from service.settings import Settings
from service.web import schemas
from service.web.app import create_app

LINE = {"type": "LineString", "coordinates": [[14.0, 50.0], [14.005, 50.004], [14.01, 50.0]]}
BLOCK = {
    "type": "Polygon",
    "coordinates": [
        [[14.004, 50.001], [14.006, 50.001], [14.006, 50.003], [14.004, 50.003], [14.004, 50.001]]
    ],
}
ACROSS = {"type": "LineString", "coordinates": [[14.0, 50.002], [14.01, 50.002]]}
OCEAN = {"type": "LineString", "coordinates": [[-70.0, 10.0], [0.0, 35.0], [100.0, 10.0]]}  # in pieces


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app(Settings(data_dir=tempfile.mkdtemp(prefix="ston-answers-")))) as c:
        yield c


PATHS = {
    "tighten": (
        "/v1/tighten",
        {"route": LINE, "obstacles": BLOCK, "options": {"verify": True, "snapshots": [0, 1]}},
    ),
    "smooth": (
        "/v1/smooth",
        {"route": LINE, "obstacles": BLOCK, "options": {"clearance_m": 5, "max_sweeps": 200}},
    ),
    "detour": ("/v1/tighten", {"route": ACROSS, "obstacles": BLOCK, "options": {"on_crossing": "detour"}}),
    "pieces": ("/v1/tighten", {"route": OCEAN, "obstacles": {"type": "Point", "coordinates": [0, 30]}}),
    "pieces, verified": (
        "/v1/smooth",
        {"route": OCEAN, "obstacles": {"type": "Point", "coordinates": [0, 30]}, "options": {"verify": True}},
    ),
}


@pytest.mark.parametrize("case", PATHS)
def test_every_path_answer_is_the_documents_path_feature(client, case):
    path, body = PATHS[case]
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    schemas.PathFeature.model_validate(doc)
    d = doc["properties"]["diagnostics"]
    assert d["crs"] == "EPSG:4326" and d["warnings"] is not None
    if body.get("options", {}).get("verify"):
        assert "optimality_gap" in d and "homotopy_verified" in d
    if case.startswith("pieces"):
        assert d["working_crs"].endswith("gnomonic pieces") and d["passes"] >= 1 and d["pieces"]
    if case == "detour":
        assert d["detours"]


def test_each_of_a_plans_paths_is_the_documents_route_feature(client):
    r = client.post(
        "/v1/route",
        json={
            "from": [14.0, 50.002],
            "to": [14.01, 50.002],
            "obstacles": BLOCK,
            "options": {"alternatives": 2},
        },
    )
    assert r.status_code == 200, r.text
    answer = schemas.RouteAnswer.model_validate(r.json())
    assert len(answer.features) == 2  # north and south of the block
    for f in r.json()["features"]:
        assert "input_length_m" not in f["properties"]  # a guide's length says nothing to a user
