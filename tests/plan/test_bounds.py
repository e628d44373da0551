"""The compiled searches stay within their arrays.

numba checks no index unless told to, so a write past an array's end
corrupts memory silently (a free() that aborts the process, later).  The
searches are run here compiled afresh with ``NUMBA_BOUNDSCHECK=1``, in a
process of its own with a numba cache of its own, starting with room for 8
nodes so that every array is outgrown: the channel search for one path and
for alternatives (whose waiting prefixes all go back on the queue at once),
the interval search, the tangent graph's build and search, and the pull of
each path's guide.  An index
out of bounds raises there, and the test fails."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

CODE = textwrap.dedent(
    """
    import numpy as np, shapely
    import ston_plan
    from ston_plan import _search
    from tests.service import _polygons

    from ston_plan import _interval

    _search.START = 8  # every array outgrown at once, the queue too small for the waiting prefixes
    _interval.START = 8
    for seed in range(4):
        rng = np.random.default_rng(seed)
        nx, ny = 14, 12
        c = _polygons.city(rng, nx, ny)
        x0, y0 = _polygons.block_origin(0, 0)
        box = shapely.box(x0 - 6, y0 - 6, *_polygons.block_origin(nx, ny))
        m = ston_plan.mesh(ston_plan.free_space(box, c.polygons))
        s, g = _polygons.street_point(0, 0) + 0.5, _polygons.street_point(nx, ny) - 0.5
        for k in (1, 3):
            got, want = _search.by_channels(m, s, g, k), _search.channels_python(m, s, g, k)
            assert [x.triangles for x in got.found] == [x.triangles for x in want.found], (seed, k)
            assert got.expanded == want.expanded, (seed, k)
        # The interval search and the tangent graph (its sweeps, landmarks and search) too.
        one, graphed = ston_plan.channels(m, s, g), ston_plan.channels(m, s, g, graph=ston_plan.graph(m))
        assert abs(one.found[0].length - graphed.found[0].length) <= 1e-9 * one.found[0].length, seed
    # Far more prefixes waiting than the queue has room for: all go back on it, in heap order.
    from ston_plan import _kernel

    st = _search._State(8, 10, 10)
    c = st.cnt
    for i, f in enumerate(np.random.default_rng(0).uniform(0, 1, 5)):
        c[_kernel.C_HEAP] = _kernel.heap_push(st.hf, st.hc, st.hn, st.hd, c[_kernel.C_HEAP], f, i, i, False)
    st.wf, st.wc = np.zeros(64), np.zeros(64, dtype=np.int64)  # the waiting list alone outgrew the queue
    st.wn, st.wd = np.zeros(64, dtype=np.int64), np.zeros(64, dtype=np.bool_)
    st.wf[:50], st.wc[:50], st.wn[:50] = np.linspace(1, 2, 50), np.arange(5, 55), np.arange(5, 55)
    c[_kernel.C_WAIT] = 50
    st.release()
    n = int(c[_kernel.C_HEAP])
    assert n == 55 and c[_kernel.C_WAIT] == 0
    assert all(st.hf[(i - 1) // 2] <= st.hf[i] for i in range(1, n))
    print("within bounds")
    """
)


def test_the_compiled_searches_stay_within_their_arrays(tmp_path):
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", CODE], env=env, cwd=ROOT, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0 and "within bounds" in out.stdout, out.stderr[-3000:]
