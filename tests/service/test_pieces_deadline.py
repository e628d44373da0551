"""A route in pieces keeps its deadline: once it has passed, no pass over the pieces is begun
(issue 42, M2).  Before, a deadline that let each piece move a little but not settle had the
path passed over again up to MAX_PASSES times: twice round the world in 20 000 vertices, a
200 ms deadline took 7.9 s in 12 passes, then 1.1 s in one.  No piece is begun past it
either: in the first pass that is a 503 (a piece not solved is not known to be clear of the
obstacles), in a later one the path the pass before left.  Which deadline does that depends on
the machine, so here the clock and the settling are faked."""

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


def _late(monkeypatch, when, after_first_pass=False):
    """The deadline faked: passed once ``when(passes, pieces)`` says so, ``passes`` the passes begun
    and ``pieces`` the pieces solved in the pass under way, or as the first pass ends.  The path
    never settles."""
    seen = {"passes": 0, "pieces": 0, "late": False}

    def straighten(self):
        seen["late"] = seen["late"] or after_first_pass
        return 1.0, 0

    monkeypatch.setattr(pieces._Pieces, "straighten", straighten)
    solve_pass, solve_piece = pieces._Pieces.solve, pieces._solve

    def one_pass(self):
        seen["passes"] += 1
        seen["pieces"] = 0
        return solve_pass(self)

    def one_piece(*args, **kwargs):
        out = solve_piece(*args, **kwargs)
        seen["pieces"] += 1
        seen["late"] = seen["late"] or when(seen["passes"], seen["pieces"])
        return out

    monkeypatch.setattr(pieces._Pieces, "solve", one_pass)
    monkeypatch.setattr(pieces, "_solve", one_piece)
    monkeypatch.setattr(clock.TimeBudget, "expired", lambda self: seen["late"])
    return seen


def _answer(client, monkeypatch, when, after_first_pass=False):
    with monkeypatch.context() as m:
        _late(m, when, after_first_pass)
        return client.post("/v1/tighten", json=_body())


def never(passes, solved):
    return False


@pytest.mark.parametrize("late", [True, False])
def test_no_pass_over_the_pieces_begins_past_the_deadline(client, monkeypatch, late):
    _late(monkeypatch, never, after_first_pass=late)
    r = client.post("/v1/tighten", json=_body())
    assert r.status_code == 200, r.text
    d = r.json()["properties"]["diagnostics"]
    assert len(d["pieces"]) > 1
    assert d["passes"] == (1 if late else pieces.MAX_PASSES)
    assert d["stop_reason"] == ("deadline" if late else "max_sweeps")


def test_a_first_pass_the_deadline_ends_is_no_answer(client, monkeypatch):
    """Past the deadline in the first pass, the pieces not solved yet are not known to be clear of
    the obstacles: 503, said of the pieces solved, and no piece more is begun."""
    seen = _late(monkeypatch, lambda passes, solved: solved >= 2)
    r = client.post("/v1/tighten", json=_body())
    assert r.status_code == 503, r.text
    assert r.json()["title"] == "Deadline passed"
    assert "passed when 2 of the route's" in r.json()["detail"], r.json()["detail"]
    assert seen["pieces"] == 2


def test_a_later_pass_the_deadline_ends_leaves_the_path_of_the_pass_before(client, monkeypatch):
    """Past the deadline in the second pass, its pieces solved so far are let go: the answer is the
    first pass's, with its pieces, said to be cut short by the deadline."""
    first = _answer(client, monkeypatch, never, after_first_pass=True).json()
    # Above the deadline passes before the second pass begins; here, after its first piece.
    cut = _answer(client, monkeypatch, lambda passes, solved: passes == 2 and solved >= 1)
    assert cut.status_code == 200, cut.text
    got = cut.json()
    d = got["properties"]["diagnostics"]
    assert d["passes"] == 1 and d["stop_reason"] == "deadline"
    assert any("passed before the pieces settled, after 1 pass over them" in w for w in d["warnings"])
    assert got["geometry"] == first["geometry"]
    assert d["pieces"] == first["properties"]["diagnostics"]["pieces"]
