"""The search of :mod:`._search`, compiled: the same prefixes, prunings and order, with numba.

Points are vertex ids (the mesh's vertices, then the start and the goal),
a funnel's two chains are runs of ids in one pool array, and the queue is a
binary heap of arrays.  :func:`run` goes on from where it stopped until it
must hand over to Python: its arrays are full (``GROW``), it is time to ask
whether to stop (``ASK``), a complete channel came off the queue
(``COMPLETE``), or the search is over (``DONE``, ``BUDGET``, ``STRETCH``).
Python keeps what needs shapely (an alternative's share of a shorter path)
and the answers' drawing.

The state lives in arrays indexed by the ``C_*`` counters and ``N_*`` node
fields below, grown by the caller when :func:`run` says ``GROW``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# What run() answers.
DONE, COMPLETE, GROW, ASK, BUDGET, STRETCH = range(6)
# The counters (an int64 array).
(
    C_NODES,
    C_POOL,
    C_HEAP,
    C_WAIT,
    C_COUNTER,
    C_EXPANDED,
    C_COMPLETE,
    C_FOUND,
    C_BUDGET,
    C_PENDING,
    C_OUT,
    C_SETS,
) = range(12)
N_COUNTERS = 12
# A node's int fields (an int64 array of rows): triangle, parent, portal's left and right, depth,
# apex, its chains' starts and lengths in the pool, and where its channel's triangles start in the
# sets (a node whose depth is a multiple of CHECKPOINT keeps them there, sorted; others -1).
N_TRI, N_PARENT, N_LEFT, N_RIGHT, N_DEPTH, N_APEX, N_LS, N_LL, N_RS, N_RL, N_SET = range(11)
N_FIELDS = 11
CHECKPOINT = 32


@njit(cache=True, inline="always")
def _x(verts, ends, i):
    return verts[i, 0] if i < len(verts) else ends[i - len(verts), 0]


@njit(cache=True, inline="always")
def _y(verts, ends, i):
    return verts[i, 1] if i < len(verts) else ends[i - len(verts), 1]


@njit(cache=True)
def _push(verts, ends, pool, at, apex, length, ls, ll, rs, rl, pl, pr):
    """The funnel of (apex, left chain, right chain, length) on through the portal (pl, pr), as
    ``_funnel._push``: its chains copied to ``pool[at:]`` first (left, then right, each with room
    for one more), then worked on there.  Returns the new apex, length, and chains."""
    apex, length, ls, ll, rs, rl, _ = _push_bends(
        verts, ends, pool, at, apex, length, ls, ll, rs, rl, pl, pr, pool, -1
    )  # no bends kept: the pool stands in for their array, never written
    return apex, length, ls, ll, rs, rl


@njit(cache=True)
def funnel(verts, ends, lefts, rights):
    """The bends of the shortest path from the start (id ``len(verts)``) through the portals
    (``lefts[i]``, ``rights[i]``: ids, the last the goal's twice), as ``_funnel._funnel`` answers
    of the same portals: each new apex in turn, from the start.  The chains are worked on in
    two halves of one pool, in turn."""
    m = len(lefts)
    half = 2 * m + 4
    pool = np.empty(2 * half, dtype=np.int64)
    bends = np.empty(2 * m + 2, dtype=np.int64)
    bends[0] = len(verts)
    nb = 1
    apex, length, ls, ll, rs, rl = len(verts), 0.0, 0, 0, 0, 0
    for i in range(m):
        apex, length, ls, ll, rs, rl, nb = _push_bends(
            verts, ends, pool, half * (i % 2), apex, length, ls, ll, rs, rl, lefts[i], rights[i], bends, nb
        )
    return bends[:nb]


@njit(cache=True, inline="always")
def _push_bends(verts, ends, pool, at, apex, length, ls, ll, rs, rl, pl, pr, bends, nb):
    """:func:`_push`, each new apex put on ``bends`` at ``nb`` on (unless ``nb`` is negative);
    returns ``nb`` after them too."""
    nl0, nr0 = at, at + ll + 1
    for i in range(ll):
        pool[nl0 + i] = pool[ls + i]
    for i in range(rl):
        pool[nr0 + i] = pool[rs + i]
    lst, lln, rst, rln = nl0, ll, nr0, rl
    ax, ay = _x(verts, ends, apex), _y(verts, ends, apex)
    if pr != apex and (rln == 0 or pr != pool[rst + rln - 1]):
        px, py = _x(verts, ends, pr), _y(verts, ends, pr)
        n = rln
        while n:
            q = pool[rst + n - 2] if n > 1 else apex
            t = pool[rst + n - 1]
            qx, qy = _x(verts, ends, q), _y(verts, ends, q)
            tx, ty = _x(verts, ends, t), _y(verts, ends, t)
            if (tx - qx) * (py - qy) - (ty - qy) * (px - qx) < 0:
                break
            n -= 1
        if n or rln == 0:
            pool[rst + n] = pr
            rln = n + 1
        else:
            k = 0
            while k < lln:
                v = pool[lst + k]
                lx, ly = _x(verts, ends, v), _y(verts, ends, v)
                if (lx - ax) * (py - ay) - (ly - ay) * (px - ax) < 0:
                    break
                length += math.hypot(lx - ax, ly - ay)
                apex = v
                ax, ay = lx, ly
                if nb >= 0:
                    bends[nb] = v
                    nb += 1
                k += 1
            lst, lln = lst + k, lln - k
            pool[rst] = pr
            rln = 1
    if pl != apex and (lln == 0 or pl != pool[lst + lln - 1]):
        px, py = _x(verts, ends, pl), _y(verts, ends, pl)
        n = lln
        while n:
            q = pool[lst + n - 2] if n > 1 else apex
            t = pool[lst + n - 1]
            qx, qy = _x(verts, ends, q), _y(verts, ends, q)
            tx, ty = _x(verts, ends, t), _y(verts, ends, t)
            if (tx - qx) * (py - qy) - (ty - qy) * (px - qx) > 0:
                break
            n -= 1
        if n or lln == 0:
            pool[lst + n] = pl
            lln = n + 1
        else:
            k = 0
            while k < rln:
                v = pool[rst + k]
                rx, ry = _x(verts, ends, v), _y(verts, ends, v)
                if (rx - ax) * (py - ay) - (ry - ay) * (px - ax) > 0:
                    break
                length += math.hypot(rx - ax, ry - ay)
                apex = v
                ax, ay = rx, ry
                if nb >= 0:
                    bends[nb] = v
                    nb += 1
                k += 1
            rst, rln = rst + k, rln - k
            pool[nl0] = pl  # the left chain starts afresh at its copy's place
            lst, lln = nl0, 1
    return apex, length, lst, lln, rst, rln, nb


@njit(cache=True)
def _chain_length(verts, ends, pool, apex, st, ln):
    x, y = _x(verts, ends, apex), _y(verts, ends, apex)
    total = 0.0
    for i in range(ln):
        v = pool[st + i]
        px, py = _x(verts, ends, v), _y(verts, ends, v)
        total += math.hypot(px - x, py - y)
        x, y = px, py
    return total


@njit(cache=True)
def _to_segment(ax, ay, px, py, qx, qy):
    dx, dy = qx - px, qy - py
    u = ((ax - px) * dx + (ay - py) * dy) / max(dx * dx + dy * dy, 1e-300)
    u = min(1.0, max(0.0, u))
    return math.hypot(px + u * dx - ax, py + u * dy - ay)


@njit(cache=True)
def _via_segment(ax, ay, px, py, qx, qy, gx, gy):
    dx, dy = qx - px, qy - py
    nx, ny = -dy, dx
    side_a = (ax - px) * nx + (ay - py) * ny
    side_g = (gx - px) * nx + (gy - py) * ny
    if side_a * side_g <= 0:
        tx, ty = gx, gy
    else:
        k = 2 * side_g / (nx * nx + ny * ny)
        tx, ty = gx - k * nx, gy - k * ny
    denom = (tx - ax) * nx + (ty - ay) * ny
    if abs(denom) > 1e-300:
        t = ((px - ax) * nx + (py - ay) * ny) / denom
        x, y = ax + t * (tx - ax), ay + t * (ty - ay)
        u = ((x - px) * dx + (y - py) * dy) / max(dx * dx + dy * dy, 1e-300)
        if 0.0 <= u <= 1.0:
            return math.hypot(tx - ax, ty - ay)
    return min(
        math.hypot(px - ax, py - ay) + math.hypot(gx - px, gy - py),
        math.hypot(qx - ax, qy - ay) + math.hypot(gx - qx, gy - qy),
    )


@njit(cache=True)
def _less(hf, hc, i, j):
    return hf[i] < hf[j] or (hf[i] == hf[j] and hc[i] < hc[j])


@njit(cache=True)
def heap_push(hf, hc, hn, hd, size, f, c, n, d):
    """Push (f, c, n, d) on the heap of ``size`` entries, ordered by (f, c) as heapq orders the
    Python search's tuples (the counters are unique, so n and d never decide)."""
    i = size
    hf[i], hc[i], hn[i], hd[i] = f, c, n, d
    while i > 0:
        p = (i - 1) // 2
        if not _less(hf, hc, i, p):
            break
        hf[i], hf[p] = hf[p], hf[i]
        hc[i], hc[p] = hc[p], hc[i]
        hn[i], hn[p] = hn[p], hn[i]
        hd[i], hd[p] = hd[p], hd[i]
        i = p
    return size + 1


@njit(cache=True)
def _heap_pop(hf, hc, hn, hd, size):
    f, c, n, d = hf[0], hc[0], hn[0], hd[0]
    size -= 1
    hf[0], hc[0], hn[0], hd[0] = hf[size], hc[size], hn[size], hd[size]
    i = 0
    while True:
        a, b, m = 2 * i + 1, 2 * i + 2, i
        if a < size and _less(hf, hc, a, m):
            m = a
        if b < size and _less(hf, hc, b, m):
            m = b
        if m == i:
            break
        hf[i], hf[m] = hf[m], hf[i]
        hc[i], hc[m] = hc[m], hc[i]
        hn[i], hn[m] = hn[m], hn[i]
        hd[i], hd[m] = hd[m], hd[i]
        i = m
    return f, c, n, d, size


@njit(cache=True)
def release(hf, hc, hn, hd, wf, wc, wn, wd, cnt):
    """The waiting prefixes back on the queue (once the best path is found); the caller has made
    room for them all."""
    size = cnt[C_HEAP]
    for i in range(cnt[C_WAIT]):
        size = heap_push(hf, hc, hn, hd, size, wf[i], wc[i], wn[i], wd[i])
    cnt[C_HEAP] = size
    cnt[C_WAIT] = 0


@njit(cache=True)
def _on_channel(nodes, sets, n, tri):
    """Whether the channel up to node ``n`` has passed triangle ``tri``: the nodes since its last
    checkpoint one by one, then that checkpoint's sorted triangles."""
    while n >= 0:
        if nodes[n, N_TRI] == tri:
            return True
        at = nodes[n, N_SET]
        if at >= 0:
            k = nodes[n, N_DEPTH] + 1
            i = np.searchsorted(sets[at : at + k], tri)
            return i < k and sets[at + i] == tri
        n = nodes[n, N_PARENT]
    return False


@njit(cache=True)
def _checkpoint(nodes, sets, m, at):
    """Node ``m``'s channel's triangles into ``sets[at:]``, sorted; returns where they end."""
    k, n = at, m
    while n >= 0:
        sets[k] = nodes[n, N_TRI]
        k += 1
        n = nodes[n, N_PARENT]
    sets[at:k].sort()
    return k


@njit(cache=True)
def run(
    verts,
    tris,
    across,
    ends,
    t1,
    goal,
    single,
    prune,
    stop_every,
    stretch_of,
    nodes,
    nlen,
    pool,
    sets,
    hf,
    hc,
    hn,
    hd,
    wf,
    wc,
    wn,
    wd,
    roots,
    known,
    visits,
    cnt,
    visits_cap,
    tie,
):
    """Go on with the search until it must hand over (see the module's opening).  ``ends``: the
    start and the goal; ``goal`` the goal's id; ``t1`` its triangle; ``single`` whether one path is
    asked for; ``stretch_of`` the most an entry's value may be once a path is found (infinite
    before).  ``roots`` (the shortest way found to each apex) and ``known`` (to each vertex) are
    arrays over the vertex ids, infinite where none is found; ``visits`` counts the prefixes kept
    per (triangle, entry side), over ``3 * triangle + side``."""
    gx, gy = ends[1, 0], ends[1, 1]
    while True:
        # Room for what one expansion can add: three nodes (the root's three sides), their chains
        # and the goal's, two entries each.
        if cnt[C_PENDING] < 0 and cnt[C_HEAP] == 0:
            return DONE
        if cnt[C_NODES] + 4 > len(nlen) or cnt[C_HEAP] + 7 > len(hf) or cnt[C_WAIT] + 7 > len(wf):
            return GROW
        if cnt[C_PENDING] >= 0:
            n = cnt[C_PENDING]
            cnt[C_PENDING] = -1
        else:
            f, _, n, done, cnt[C_HEAP] = _heap_pop(hf, hc, hn, hd, cnt[C_HEAP])
            if cnt[C_FOUND] > 0 and f > stretch_of:
                return STRETCH
            if done:
                cnt[C_COMPLETE] += 1
                cnt[C_OUT] = n
                return COMPLETE
            apex, to_apex = nodes[n, N_APEX], nlen[n]
            if prune and to_apex > roots[apex] * tie:
                continue
            cnt[C_EXPANDED] += 1
            if cnt[C_EXPANDED] > cnt[C_BUDGET]:
                return BUDGET
            if stop_every > 0 and cnt[C_EXPANDED] % stop_every == 0:
                cnt[C_PENDING] = n
                return ASK
        span = nodes[n, N_LL] + nodes[n, N_RL] + 2  # a child's chains in the pool, at most
        if cnt[C_POOL] + 4 * (span + 2) > len(pool) or cnt[C_SETS] + 3 * (nodes[n, N_DEPTH] + 2) > len(sets):
            cnt[C_PENDING] = n
            return GROW
        t = nodes[n, N_TRI]
        apex = nodes[n, N_APEX]
        for e in range(3):
            nxt = across[t, e]
            if nxt < 0:
                continue
            if _on_channel(nodes, sets, n, nxt):
                continue
            right, left = tris[t, e], tris[t, (e + 1) % 3]
            # The prefix's (triangle, entry edge): the side of nxt that faces t.
            seen = 3 * nxt + (0 if across[nxt, 0] == t else 1 if across[nxt, 1] == t else 2)
            if cnt[C_FOUND] > 0 and visits[seen] >= visits_cap:
                continue
            m = cnt[C_NODES]
            at = cnt[C_POOL]
            new_apex, to_b, ls, ll, rs, rl = _push(
                verts,
                ends,
                pool,
                at,
                apex,
                nlen[n],
                nodes[n, N_LS],
                nodes[n, N_LL],
                nodes[n, N_RS],
                nodes[n, N_RL],
                left,
                right,
            )
            long_way = False
            aside = False
            if prune and new_apex != apex:
                best = roots[new_apex]
                long_way = to_b > best * tie
                if not long_way:
                    roots[new_apex] = min(best, to_b)
            if prune and cnt[C_FOUND] == 0 and not long_way:
                dl = min(known[left], to_b + _chain_length(verts, ends, pool, new_apex, ls, ll))
                dr = min(known[right], to_b + _chain_length(verts, ends, pool, new_apex, rs, rl))
                known[left] = dl
                known[right] = dr
                lx, ly = verts[left, 0], verts[left, 1]
                rx, ry = verts[right, 0], verts[right, 1]
                w = math.hypot(lx - rx, ly - ry)
                worst = min(dl + w, dr + w, (dl + dr + w) / 2)
                ax, ay = _x(verts, ends, new_apex), _y(verts, ends, new_apex)
                aside = to_b + _to_segment(ax, ay, lx, ly, rx, ry) > worst * tie
                long_way = aside and single
            if long_way:
                continue
            if not aside:
                visits[seen] += 1
            nodes[m, N_TRI], nodes[m, N_PARENT] = nxt, n
            nodes[m, N_LEFT], nodes[m, N_RIGHT] = left, right
            nodes[m, N_DEPTH] = nodes[n, N_DEPTH] + 1
            nodes[m, N_APEX] = new_apex
            nodes[m, N_LS], nodes[m, N_LL], nodes[m, N_RS], nodes[m, N_RL] = ls, ll, rs, rl
            nodes[m, N_SET] = -1
            if nodes[m, N_DEPTH] % CHECKPOINT == 0:
                nodes[m, N_SET] = cnt[C_SETS]
                cnt[C_SETS] = _checkpoint(nodes, sets, m, cnt[C_SETS])
            nlen[m] = to_b
            cnt[C_NODES] = m + 1
            cnt[C_POOL] = at + span
            lx, ly = verts[left, 0], verts[left, 1]
            rx, ry = verts[right, 0], verts[right, 1]
            ax, ay = _x(verts, ends, new_apex), _y(verts, ends, new_apex)
            bound = to_b + _via_segment(ax, ay, lx, ly, rx, ry, gx, gy)
            c = cnt[C_COUNTER]
            cnt[C_COUNTER] = c + 2
            whole = math.inf
            if nxt == t1:
                at2 = cnt[C_POOL]
                e_apex, e_len, _, _, _, _ = _push(
                    verts, ends, pool, at2, new_apex, to_b, ls, ll, rs, rl, goal, goal
                )
                whole = e_len + math.hypot(gx - _x(verts, ends, e_apex), gy - _y(verts, ends, e_apex))
            if aside:
                k = cnt[C_WAIT]
                wf[k], wc[k], wn[k], wd[k] = bound, c, m, False
                k += 1
                if nxt == t1:
                    wf[k], wc[k], wn[k], wd[k] = whole, c + 1, m, True
                    k += 1
                cnt[C_WAIT] = k
            else:
                size = heap_push(hf, hc, hn, hd, cnt[C_HEAP], bound, c, m, False)
                if nxt == t1:
                    size = heap_push(hf, hc, hn, hd, size, whole, c + 1, m, True)
                cnt[C_HEAP] = size
