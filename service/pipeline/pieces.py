"""Routes beyond one gnomonic plane: solved a piece at a time, each piece in its own plane.

A route reaching more than :data:`~service.geo.projection.GNOMONIC_REACH_DEG`
from its centre has no gnomonic plane, the one plane where every geodesic is
a straight line.  Such a route is cut at *anchors*, points on it every
:data:`PIECE_M` of its length.  Each piece between two anchors is solved
with its ends held, in the gnomonic plane centred on it, against the
obstacles cut to its own cap, and checked on geodesics as every answer is.
The pieces are joined back at their anchors.

Tightened, each anchor is then moved onto the geodesic between the positions
either side of it (a run of anchors with no bend between them all at once),
where every piece of that geodesic is clear of the obstacles: the way
through it is then straight.  Where it is not clear the path bends near the
anchor, and the anchors move on half a piece instead, so that the next pass
lets that bend go free inside a piece.  The pieces are solved again, and
the passes end when no anchor moves: each piece is the shortest path of its
class with its ends held, and the way through every anchor is straight, so
the path is locally shortest everywhere, on geodesics.

Smoothed, there is no such fixpoint to reach: one pass, then one with the
anchors half a piece on, so that every anchor of the first lies inside a
piece of the second and is smoothed there.

The answer gives every piece of the last pass in ``diagnostics.pieces``
(its plane, sweeps, length and, with ``verify``, its gap against the exact
reference of its own class).  Its positions are the last pass's bends and
anchors; ``properties.bends`` counts an anchor only where the path turns
there.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import Deadline
from ..geo import geojson, plane
from ..geo.projection import GEOD, GNOMONIC_REACH_DEG, around, from_lonlat
from ..problems import Problem, invalid
from ..settings import Settings
from . import output, solve
from .parse import PathRecord

PIECE_M = 6_000_000.0  # the length of a piece along the path: its own reach stays near 30 degrees
MAX_PASSES = 12
SETTLED_M = 1e-3  # an anchor less than this off the geodesic through its neighbours stays where it is
STRAIGHT_DEG = 1e-7  # an anchor where the path turns by less than this is no bend
NUDGE_M = 0.01  # how far a bend is moved off its obstacle before it is solved again


def needed(req: PathRecord) -> bool:
    """Whether the route reaches beyond one gnomonic plane."""
    ll = req.route.lonlat_rows()
    return around(ll, len(ll)).own > GNOMONIC_REACH_DEG


def _cut(
    ll: NDArray[np.float64], xy: NDArray[np.float64], at_m: list[float], crs: Any
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[int]]:
    """The path with an anchor at each distance ``at_m`` along it (on its geodesics), and the
    anchors' rows."""
    _, _, seg = GEOD.inv(ll[:-1, 0], ll[:-1, 1], ll[1:, 0], ll[1:, 1])
    cum = np.r_[0.0, np.cumsum(seg)]
    out_ll, out_xy, rows = [ll[:1]], [xy[:1]], []
    n = 1
    cuts = sorted(at_m)
    c = 0
    for k in range(len(ll) - 1):
        while c < len(cuts) and cuts[c] < cum[k + 1]:
            into = cuts[c] - cum[k]
            if into > 0:
                az, _, _ = GEOD.inv(ll[k, 0], ll[k, 1], ll[k + 1, 0], ll[k + 1, 1])
                lon, lat, _ = GEOD.fwd(ll[k, 0], ll[k, 1], az, into)
                p = np.array([[lon, lat]])
                out_ll.append(p)
                out_xy.append(from_lonlat(crs, p))
                rows.append(n)
                n += 1
            elif not rows or rows[-1] != n - 1:
                rows.append(n - 1)  # the anchor is the vertex itself
            c += 1
        out_ll.append(ll[k + 1 : k + 2])
        out_xy.append(xy[k + 1 : k + 2])
        n += 1
    return np.vstack(out_ll), np.vstack(out_xy), rows


def _length(ll: NDArray[np.float64]) -> float:
    return float(GEOD.line_length(ll[:, 0], ll[:, 1]))


def _solve(
    req: PathRecord,
    sub_xy: NDArray[np.float64],
    sub_ll: NDArray[np.float64],
    settings: Settings,
    solver: solve.Solver,
    stop: solve.Stop | None,
) -> tuple[PathRecord, plane.Plane, solve.SolvedPath]:
    """One piece, its ends held, in the gnomonic plane centred on it."""
    sub_xy = np.ascontiguousarray(sub_xy)
    src = geojson.Source(sub_xy, req.route.ptr, ll=sub_ll)
    rec = replace(req, route=src, warnings=[])
    pl = plane.place(req.crs, src, req.layer, req.clearance_m)
    solved = solve.path(rec, pl, settings, solver, None, stop)
    if isinstance(solved, solve.Reaches):
        raise invalid(
            req.option_at("on_crossing"),
            "a way round an obstacle ran beyond the obstacles taken for a route tightened in pieces; "
            "send a route nearer the path wanted",
            "Detour too wide",
        )
    return rec, pl, solved


class _Pieces:
    """The path, its anchors, and the pieces of the last pass."""

    def __init__(self, req: PathRecord, settings: Settings, solver: solve.Solver, stop: solve.Stop | None):
        self.req, self.settings, self.solver, self.stop = req, settings, solver, stop
        self.ll = req.route.lonlat_rows()
        self.xy = req.route.arr
        self.rows: list[int] = []
        self.final: list[tuple[PathRecord, plane.Plane, solve.SolvedPath]] = []
        self.sweeps = 0
        self.solved = False  # the positions are an answer's, not the route as sent
        self.cut_short = False  # the deadline ended a pass, or the straightening, part way
        # The positions and anchors before the last cut, while no pass has solved its pieces: the
        # path the last pass's pieces (``final``) describe.
        self.uncut: tuple[NDArray[np.float64], NDArray[np.float64], list[int]] | None = None

    def nudged(self, rows: NDArray[np.intp] | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The positions (``rows`` of them, or all) with every bend of an answer, but the ends and
        the anchors, moved :data:`NUDGE_M` to the outside of its turn.

        A bend is an obstacle's vertex, but it comes back from its piece's plane through PROJ's
        inverse, a fraction of a millimetre off, on either side: sent on as a route, it could
        touch or enter the obstacle it turns round.  Moved to the outside it clears it, and
        the next solve pulls it back onto the vertex."""
        ll, xy = self.ll.copy(), self.xy.copy()
        if self.solved and len(ll) > 2:
            inner = np.ones(len(ll), dtype=bool)
            inner[[0, -1]] = False
            inner[self.rows] = False
            k = np.nonzero(inner)[0]
            heading, turn = _turns(ll, k)
            bend = np.abs(turn) >= STRAIGHT_DEG
            k, heading, turn = k[bend], heading[bend], turn[bend]
            if len(k):
                out = heading + turn / 2 - 90.0 * np.sign(turn)
                lon, lat, _ = GEOD.fwd(ll[k, 0], ll[k, 1], out, np.full(len(k), NUDGE_M))
                ll[k] = np.column_stack([lon, lat])
                xy[k] = from_lonlat(self.req.crs, ll[k])
        return (ll, xy) if rows is None else (ll[rows], xy[rows])

    def cut(self, shift: float) -> None:
        """Anchors every piece's length along the path, starting ``shift`` of a piece on."""
        total = _length(self.ll)
        count = max(2, math.ceil(total / PIECE_M))
        step = total / count
        at = [(k + shift) * step for k in range(count + 1)]
        at = [d for d in at if 0.01 * step < d < total - 0.01 * step]
        if self.solved and self.uncut is None:
            self.uncut = (self.ll, self.xy, self.rows)
        self.ll, self.xy, self.rows = _cut(self.ll, self.xy, at, self.req.crs)

    def solve(self) -> None:
        """Every piece between two anchors (or an end) solved with its ends held.

        The deadline is asked before each piece.  Past it in the first pass, :class:`Deadline`:
        a piece not solved is not known to be clear of the obstacles, and there is no answer
        yet.  Past it in a later pass, the pass is left, and the path stays as the pass before
        left it (``cut_short``)."""
        bounds = [0, *self.rows, len(self.ll) - 1]
        parts_ll: list[NDArray[np.float64]] = []
        parts_xy: list[NDArray[np.float64]] = []
        final, rows = [], []
        route_ll, route_xy = self.nudged()
        for k, (i0, i1) in enumerate(itertools.pairwise(bounds)):
            if self.req.budget.expired():
                if not self.solved:
                    raise Deadline(
                        f"the deadline of {self.req.budget.ms} ms passed when {k} of the route's "
                        f"{len(bounds) - 1} pieces were solved; a route in pieces is answered once "
                        "each piece is; send a longer options.deadline_ms"
                    )
                self.cut_short = True
                return
            sub_ll = route_ll[i0 : i1 + 1]
            rec, pl, solved = _solve(
                self.req, route_xy[i0 : i1 + 1], sub_ll, self.settings, self.solver, self.stop
            )
            res = solved.result
            self.sweeps += res.sweeps
            piece_xy = output.back(pl.w, res.path, pl.route, rec.route.arr)
            piece_ll = pl.w.lonlat(res.path)
            piece_ll[0], piece_ll[-1] = sub_ll[0], sub_ll[-1]  # the anchors, bit for bit
            parts_xy.append(piece_xy if not parts_xy else piece_xy[1:])
            parts_ll.append(piece_ll if not parts_ll else piece_ll[1:])
            final.append((rec, pl, solved))
            rows.append(sum(len(p) for p in parts_ll) - 1)
        self.ll, self.xy, self.rows = np.vstack(parts_ll), np.vstack(parts_xy), rows[:-1]
        self.final = final
        self.solved = True
        self.uncut = None

    def straighten(self) -> tuple[float, int]:
        """Anchors moved onto the geodesic between the positions either side of them, where that
        is clear of every obstacle, so that the way through them is straight: a run of anchors
        next to each other all at once (so a path with no bends between them is straightened in
        one step), else each on its own.  Gives the farthest an anchor moved (m) and how many
        could not be moved."""
        moved, blocked = 0.0, 0
        runs: list[list[int]] = []
        for r in self.rows:
            if runs and runs[-1][-1] == r - 1:
                runs[-1].append(r)
            else:
                runs.append([r])
        for run in runs:
            if self.req.budget.expired():  # each anchor moved is checked, so the path holds as it is
                self.cut_short = True
                break
            tries = [run] if len(run) == 1 else [run, *([r] for r in run)]
            for k, rows in enumerate(tries):
                off = self._onto_geodesic(rows[0] - 1, rows[-1] + 1)
                if off is not None:
                    moved = max(moved, off)
                    if k == 0:
                        break
                elif k > 0 or len(tries) == 1:
                    blocked += 1
        return moved, blocked

    def _onto_geodesic(self, a: int, b: int) -> float | None:
        """The positions strictly between rows ``a`` and ``b`` moved onto the geodesic from ``a`` to
        ``b``, keeping their shares of the way, when every piece of it is clear of the obstacles:
        how far the farthest moved (0 when none had to), or None when it is not clear."""
        chain = self.ll[a : b + 1]
        _, _, seg = GEOD.inv(chain[:-1, 0], chain[:-1, 1], chain[1:, 0], chain[1:, 1])
        frac = np.cumsum(seg)[:-1] / float(np.sum(seg))
        p, q = self.ll[a], self.ll[b]
        az, _, d = GEOD.inv(p[0], p[1], q[0], q[1])
        n = len(frac)
        lon, lat, _ = GEOD.fwd(np.full(n, p[0]), np.full(n, p[1]), np.full(n, az), d * frac)
        onto = np.column_stack([lon, lat])
        _, _, off = GEOD.inv(chain[1:-1, 0], chain[1:-1, 1], lon, lat)
        if float(np.max(off)) < SETTLED_M:
            return 0.0
        onto_xy = from_lonlat(self.req.crs, onto)
        # Checked from the neighbours as the next solve takes them: moved off their obstacles.
        ends_ll, ends_xy = self.nudged(np.array([a, b]))
        line_ll = np.vstack([ends_ll[0], onto, ends_ll[1]])
        line_xy = np.vstack([ends_xy[0], onto_xy, ends_xy[1]])
        try:
            for k in range(len(line_ll) - 1):  # each piece of the geodesic checked on its own
                _solve(
                    self.req, line_xy[k : k + 2], line_ll[k : k + 2], self.settings, self.solver, self.stop
                )
        except Problem:
            return None  # the geodesic meets an obstacle: the path bends near these anchors
        self.ll = np.vstack([self.ll[: a + 1], onto, self.ll[b:]])
        self.xy = np.vstack([self.xy[: a + 1], onto_xy, self.xy[b:]])
        return float(np.max(off))


def path(
    req: PathRecord,
    settings: Settings,
    solver: solve.Solver,
    stop: solve.Stop | None = None,
    *,
    smooth: bool = False,
) -> dict[str, Any]:
    """The answer Feature for a route beyond one gnomonic plane, in pieces.

    Tightened (``smooth`` false), the passes go on until every piece is taut
    and the way through every cut straight.  Smoothing has no such end: it
    takes one pass, then one with the cuts half a piece on, so every cut of
    the first lies inside a piece of the second and is smoothed there."""
    if req.opts.snapshots:
        raise invalid(
            req.option_at("snapshots"),
            f"the route reaches more than {GNOMONIC_REACH_DEG:g} degrees from its centre, so it is "
            "solved in pieces, each in its own plane, which have no sweeps in common to show",
        )
    before = _length(req.route.lonlat_rows())
    work = _Pieces(req, settings, solver, stop)
    work.cut(0.0)
    if smooth:
        work.solve()
        work.cut(0.5)
        work.solve()
        passes, settled = 1 if work.cut_short else 2, True
    else:
        settled, passes, shift = False, 0, 0.0
        # Past the deadline no pass is begun: each would stop its pieces at once, and the path,
        # never settling, would be passed over again up to MAX_PASSES times.
        while not settled and passes < MAX_PASSES and not (passes and req.budget.expired()):
            passes += 1
            work.solve()
            if work.cut_short:  # the pass was left: the path is the last one's
                passes -= 1
                break
            moved, blocked = work.straighten()
            if work.cut_short:
                break
            # Settled when every piece is taut and the way through every anchor straight.
            settled = not blocked and not moved
            if blocked:
                # Where the path bends near an anchor, the anchors move on half a piece, so
                # that the next pass lets the bend go free inside a piece.
                shift = 0.5 - shift
                work.cut(shift)
    if work.uncut is not None:  # cut for a pass the deadline did not let run
        work.ll, work.xy, work.rows = work.uncut
    length = _length(work.ll)  # of the path answered
    late = work.cut_short or (not settled and req.budget.expired())
    return _feature(
        req, work.ll, work.xy, work.final, before, work.sweeps, passes, settled, length, smooth, late
    )


def _turns(ll: NDArray[np.float64], k: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At the path's inner vertices ``k``: the azimuth it arrives on, and how far it turns there,
    in degrees (> 0 to the right)."""
    a, b, c = ll[k - 1], ll[k], ll[k + 1]
    _, back, _ = GEOD.inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    on, _, _ = GEOD.inv(b[:, 0], b[:, 1], c[:, 0], c[:, 1])
    heading = np.asarray(back) + 180.0
    return heading, (np.asarray(on) - heading + 540.0) % 360.0 - 180.0


def _feature(
    req: PathRecord,
    ll: NDArray[np.float64],
    xy: NDArray[np.float64],
    final: list[tuple[PathRecord, plane.Plane, solve.SolvedPath]],
    before_m: float,
    sweeps: int,
    passes: int,
    settled: bool,
    length_m: float,
    smooth: bool,
    late: bool = False,
) -> dict[str, Any]:
    """``late``: the deadline passed before the pieces settled."""
    opts = req.opts
    w = final[0][1].w  # any piece's: the drawing and the cut work in the request's CRS
    warnings = list(req.warnings)
    for _, _, s in final:
        warnings += [m for m in s.warnings if m not in warnings]
    results = [s.result for _, _, s in final]
    converged = settled and all(r.converged for r in results)
    reasons = {r.stop_reason for r in results} - {"converged"}
    if converged:
        stop_reason = "converged"
    elif late or "deadline" in reasons:
        stop_reason = "deadline"
    else:  # a piece's sweeps, or the passes, ran out
        stop_reason = "max_sweeps"
    if late:
        warnings.append(
            f"the deadline of {req.budget.ms} ms passed before the pieces settled, after {passes} "
            f"pass{'es' if passes > 1 else ''} over them"
        )
    elif not settled:
        warnings.append(f"the pieces had not settled after {MAX_PASSES} passes")
    geometry, bends = output.drawn(w, xy, opts, warnings)
    # The anchors of the last pass are positions, but bends only where the path turns there.
    inner = np.ones(len(ll), dtype=bool)
    if len(ll) > 2:
        inner[1:-1] = np.abs(_turns(ll, np.arange(1, len(ll) - 1))[1]) >= STRAIGHT_DEG
    anchors = set(np.cumsum([len(s.result.path) - 1 for _, _, s in final])[:-1].tolist())
    kept = [b for k, b in enumerate(bends) if k not in anchors or inner[k]]
    pieces = []
    for _, pl, s in final:
        r = s.result
        piece: dict[str, Any] = {
            "working_crs": pl.w.label,
            "length_m": r.length,
            "sweeps": r.sweeps,
            "stop_reason": r.stop_reason,
            "obstacle_points": s.obstacle_points,
        }
        if opts.verify:
            piece.update(output.verified(r))
        pieces.append(piece)
    checked = None
    if opts.verify:
        gaps = [p["optimality_gap"] for p in pieces]
        verified = [p["homotopy_verified"] for p in pieces]
        checked = {
            "optimality_gap": None if None in gaps else max(gaps, key=abs),
            "homotopy_verified": None if None in verified else all(verified),
        }
    n0, n1 = len(req.route.arr), len(ll)
    run = output.Run(
        sweeps,
        converged,
        stop_reason,
        {"initial": n0, "final": n1, "inserted": max(0, n1 - n0), "deleted": max(0, n0 - n1)},
        [before_m, length_m],
        f"{len(final)} gnomonic pieces",
        f"the route reaches more than {GNOMONIC_REACH_DEG:g} degrees from its centre, beyond any one "
        f"gnomonic plane: it was {'smoothed' if smooth else 'tightened'} in pieces of up to "
        f"{PIECE_M / 1e3:.0f} km, each in the gnomonic plane centred on it, over {passes} passes "
        + (
            "with the cuts moved half a piece for the second"
            if smooth
            else "with each cut moved onto the geodesic between its neighbours, or half a piece on"
        )
        + " (diagnostics.pieces)",
    )
    return output.path_answer(
        req,
        w.crs,
        run,
        geometry,
        kept,
        (length_m, before_m),
        warnings,
        sum(s.obstacle_points for _, _, s in final),
        checked,
        pieces=pieces,
        passes=passes,
    )
