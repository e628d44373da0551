"""A route in pieces keeps its deadline: once it has passed, no pass over the pieces is begun
(issue 42, M2).  Before, a deadline that let each piece move a little but not settle had the
path passed over again up to MAX_PASSES times: twice round the world in 20 000 vertices, a
200 ms deadline took 7.9 s in 12 passes, and now 1.1 s in one.  Which deadline does that
depends on the machine, so here the clock and the settling are faked."""

from __future__ import annotations

import numpy as np
import pytest

from service.pipeline import clock, pieces


def _body() -> dict:
    lon = np.linspace(-180, 540, 1000)  # twice round the world, weaving 20 degrees either side
    route = [[float((x + 180) % 360 - 180), float(20 * np.sin(x / 7))] for x in lon]
    return {
        "route": {"type": "LineString", "coordinates": route},
        "obstacles": {"type": "Point", "coordinates": [0.0, 80.0]},
    }


@pytest.mark.parametrize("expired", [True, False])
def test_no_pass_over_the_pieces_begins_past_the_deadline(client, monkeypatch, expired):
    monkeypatch.setattr(pieces._Pieces, "straighten", lambda self: (1.0, 0))  # it never settles
    monkeypatch.setattr(clock.TimeBudget, "expired", lambda self: expired)
    r = client.post("/v1/tighten", json=_body())
    assert r.status_code == 200, r.text
    d = r.json()["properties"]["diagnostics"]
    assert len(d["pieces"]) > 1
    assert d["passes"] == (1 if expired else pieces.MAX_PASSES)
