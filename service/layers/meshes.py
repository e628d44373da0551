"""Each worker's navigation meshes: one per layer version, built once, bounded in bytes.

A layer's mesh is the constrained triangulation (:func:`ston_plan.mesh`) of
its whole free space: a box round all its features less every one of them,
in the layer's own gnomonic plane, centred on its data, whose straight lines
are geodesics.  A plan through the layer then searches the mesh alone (no
corridor, no triangulation per query) and fetches only the obstacles along
the paths it found, to tighten them.

On its version's first use a worker loads the mesh stored beside the version
(:meth:`Store.put_mesh`: a sidecar file in GeoPackage, a table in PostGIS),
which another worker or replica built; when there is none, it builds it in
the background, never twice at once, and stores it.  Until it is ready, plans
take their corridors as before.  Keys carry the version, so a
replaced layer's mesh is never used again and ages out of the LRU, as the
tile cache's tiles do.  A layer that one gnomonic plane does not hold well
(a world coastline) is not meshed: :meth:`Meshes.state` says why, and plans
through it keep their corridors.

Inline obstacles that plans send again as they were (a map client at every
drag) get a mesh too (:meth:`Meshes.recent`), in the same way but never
stored: built in the background the second time they come, kept with what
they were parsed into, in a bound of their own.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pyproj import CRS

import ston_plan

from ..geo.projection import Working, around, choose, lonlat_plane
from .model import LayerMeta
from .store import Store

# The farthest a layer's data may lie from its plane's centre to be meshed: the gnomonic's scale
# there is 1.33 (``gnomonic_stretch(30)``), and a channel's guide drawn in that plane is still a
# fine start for the tightening.
MESH_REACH_DEG = 30.0
# The box round the data grows by this share of its diagonal, and this many metres more: every
# shortest path between two points within the data's box lies in the hull of the data and the two.
MARGIN, MARGIN_M = 0.25, 100.0
WGS84 = CRS.from_epsg(4326)
RETRY_S = 60.0  # a build that failed (the store unreachable, say) is not tried again for so long
REMEMBER = 1024  # versions refused or failed kept in mind at most, the oldest forgotten first
INLINE = ""  # the name a mesh of inline obstacles is kept under (a layer's name is never empty)
# The bytes a parsed inline vertex holds, about: its row in the request's CRS, in lon/lat, and more.
PARSED_PER_VERTEX = 48


@dataclass(frozen=True, eq=False)
class LayerMesh:
    """A layer version's mesh, and the plane it is drawn in."""

    name: str
    version: str
    plane: Working  # WGS 84 lon/lat -> the layer's gnomonic plane
    mesh: ston_plan.Mesh
    graph: ston_plan.Graph  # the mesh's tangent graph, which one path is searched over
    build_s: float
    # Inline obstacles' (:meth:`Meshes.recent`): what they were parsed into, by pointer, which the
    # requests that send them again take as they are, and its bytes, about.
    parsed: Any = None
    parsed_bytes: int = 0

    @property
    def nbytes(self) -> int:
        return self.mesh.nbytes + self.graph.nbytes + self.parsed_bytes

    def forward(self, ll: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lon/lat to the mesh's plane."""
        return self.plane.forward(ll, ll=ll)

    def lonlat(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """The mesh's plane to lon/lat."""
        return self.plane.lonlat(xy)


class NotMeshed(Exception):
    """A layer version that is not to be meshed; the message says why, for :meth:`Meshes.state`."""


def build(store: Store, meta: LayerMeta, max_vertices: int) -> LayerMesh:
    """The mesh of ``meta``'s version, from every one of its features; :class:`NotMeshed` when the
    layer is not to be meshed."""
    t0 = time.perf_counter()
    if meta.vertices > max_vertices:
        raise NotMeshed(f"{meta.vertices} vertices, above the mesh limit of {max_vertices}")
    if not meta.features:
        raise NotMeshed("the layer is empty")
    x0, y0, x1, y1 = meta.bbox
    rows = store.rows(meta, (x0, y0, x1, y1))
    return mesh_of(meta.name, meta.version, rows.shapes(), t0)


def mesh_of(name: str, version: str, geoms: NDArray[np.object_], t0: float | None = None) -> LayerMesh:
    """The mesh of the free space round ``geoms`` (lon/lat shapely geometries); :class:`NotMeshed`
    when they reach too far for one plane.  ``t0``: when the build began (now when None).

    Data within :data:`MESH_REACH_DEG` of their centre are within the gnomonic's reach, so
    :func:`choose` draws them in a gnomonic plane centred on them, its scale at most
    ``gnomonic_stretch(MESH_REACH_DEG)``."""
    t0 = time.perf_counter() if t0 is None else t0
    ll = shapely.get_coordinates(geoms)
    on = around(ll)
    if on.reach > MESH_REACH_DEG:
        raise NotMeshed(f"its data reach beyond {MESH_REACH_DEG:g} degrees of one gnomonic plane")
    w = choose(WGS84, ll, where_on=on)
    flat = shapely.transform(geoms, lambda xy: w.forward(xy, ll=xy))
    walls = [ston_plan.wall(g) for g in flat]
    bx0, by0, bx1, by1 = shapely.total_bounds(flat)
    grow = MARGIN * float(np.hypot(bx1 - bx0, by1 - by0)) + MARGIN_M
    box = shapely.box(bx0 - grow, by0 - grow, bx1 + grow, by1 + grow)
    mesh = ston_plan.mesh(ston_plan.free_space(box, walls))
    graph = ston_plan.graph(mesh)
    return LayerMesh(name, version, w, mesh, graph, time.perf_counter() - t0)


def _remember(d: dict[Any, Any], key: Any, value: Any) -> None:
    """``d[key] = value``, ``d`` holding at most :data:`REMEMBER` entries (the oldest go first)."""
    d.pop(key, None)
    d[key] = value
    while len(d) > REMEMBER:
        d.pop(next(iter(d)))


# The tangent graph's arrays, as a stored mesh keeps them (beside the mesh's, each as ``g_<name>``).
GRAPH_ARRAYS = ston_plan.Graph.STORED


def dump(lm: LayerMesh) -> bytes:
    """The mesh as a store keeps it: numpy's .npz of its arrays and its graph's, its plane and its
    version."""
    m, gr, buf = lm.mesh, lm.graph, io.BytesIO()
    np.savez(
        buf,
        **{f"g_{name}": getattr(gr, name) for name in GRAPH_ARRAYS},
        verts=m.verts,
        tris=m.tris,
        across=m.across,
        starts=m.starts,
        items=m.items,
        grid=np.array([m.origin[0], m.origin[1], m.cell, lm.plane.stretch, lm.build_s]),
        shape=np.array(m.shape, dtype=np.int64),
        text=np.array([lm.name, lm.version, lm.plane.label, lm.plane.reason]),
    )
    return buf.getvalue()


def load(blob: bytes, meta: LayerMeta) -> LayerMesh:
    """A stored mesh; ValueError when it is not ``meta``'s version's (a mesh is never used for a
    version it was not built for) or is not a mesh at all."""
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            name, version, label, reason = (str(t) for t in z["text"])
            ox, oy, cell, stretch, build_s = (float(v) for v in z["grid"])
            nx, ny = (int(v) for v in z["shape"])
            mesh = ston_plan.Mesh(
                z["verts"], z["tris"], z["across"], (ox, oy), cell, (nx, ny), z["starts"], z["items"]
            )
            graph = ston_plan.Graph.of(mesh, **{n: z[f"g_{n}"] for n in GRAPH_ARRAYS})
    except (OSError, EOFError, KeyError, ValueError) as e:
        raise ValueError(f"the stored mesh is unreadable ({e})") from None
    if (name, version) != (meta.name, meta.version):
        raise ValueError(f"the stored mesh is of {name!r} version {version}, not {meta.version}")
    return LayerMesh(name, version, lonlat_plane(label, reason, stretch), mesh, graph, build_s)


class Meshes:
    """The meshes of one worker, built in the background, never twice, bounded by ``max_bytes``."""

    def __init__(
        self,
        store: Store,
        max_bytes: int,
        max_vertices: int,
        on_ready: Callable[[LayerMeta], Any] | None = None,
    ) -> None:
        """``on_ready(meta)`` is called once a version's mesh is ready here, built (in the build's
        thread, before those waiting on it are told) or loaded (in a thread of its own)."""
        self.store, self.max_bytes, self.max_vertices = store, max_bytes, max_vertices
        self.on_ready = on_ready
        self._ready: OrderedDict[tuple[str, str], LayerMesh] = OrderedDict()
        self._building: dict[tuple[str, str], threading.Event] = {}
        self._refused: dict[tuple[str, str], str] = {}
        self._failed: dict[tuple[str, str], tuple[float, str]] = {}
        self._sent: dict[tuple[str, str], None] = {}  # inline obstacles sent once (:meth:`recent`)
        self._lock = threading.Lock()
        self.bytes = self.built = self.loaded = self.hits = self.misses = 0

    def get(self, meta: LayerMeta, wait: float = 0.0) -> LayerMesh | None:
        """The mesh of ``meta``'s version when it is ready (after up to ``wait`` seconds); else
        None, its build begun in the background unless it is under way or refused already."""
        return self._get(
            (meta.name, meta.version), lambda: build(self.store, meta, self.max_vertices), meta, wait
        )

    def recent(
        self, digest: str, shapes: Callable[[], tuple[NDArray[np.object_], Any]], wait: float = 0.0
    ) -> LayerMesh | None:
        """As :meth:`get`, for inline obstacles: the mesh of those a request sent, ``digest`` their
        values' and their CRS's, built in the background from ``shapes()`` (their lon/lat shapely
        geometries, and what they were parsed into, kept with the mesh) on their first use, so that a client
        that sends them again (a map at every drag) plans on it.  Never stored.  Obstacles sent once
        are only remembered, their build begun when they come again: a client whose every request
        brings other obstacles costs no build.  One such build runs at a time: obstacles sent again
        while another's is under way are built when they come once it is over, so that many sets
        of obstacles each sent twice cost one build's CPU and memory at a time, not all at once."""
        key = (INLINE, digest)
        with self._lock:
            if key not in self._ready and key not in self._building and key not in self._sent:
                _remember(self._sent, key, None)
                return None

        def make() -> LayerMesh:
            try:
                geoms, parsed = shapes()
            except Exception as e:  # what the plan's own parse refuses, or mends (a polygon not valid)
                raise NotMeshed(f"its obstacles are not meshed as they are: {e}"[:200]) from None
            if not len(geoms):
                raise NotMeshed("no obstacles")
            n = int(shapely.get_num_coordinates(geoms).sum())
            if n > self.max_vertices:
                raise NotMeshed(f"{n} vertices, above the mesh limit of {self.max_vertices}")
            lm = mesh_of(INLINE, digest, geoms)
            return replace(lm, parsed=parsed, parsed_bytes=PARSED_PER_VERTEX * n)

        return self._get(key, make, None, wait, alone=True)

    def _get(
        self,
        key: tuple[str, str],
        make: Callable[[], LayerMesh],
        meta: LayerMeta | None,
        wait: float,
        alone: bool = False,
    ) -> LayerMesh | None:
        """The mesh kept under ``key``, else its build by ``make()`` begun; a layer's (``meta``)
        is loaded from the store first, and stored once built.  ``alone``: not begun while
        another build here is under way."""
        with self._lock:
            m = self._ready.get(key)
            if m is not None:
                self._ready.move_to_end(key)
                self.hits += 1
                return m
            self.misses += 1
            done = self._building.get(key)
            failed = self._failed.get(key)
            if failed is not None and time.monotonic() - failed[0] > RETRY_S:
                del self._failed[key]
                failed = None
            mine = done is None and key not in self._refused and failed is None
            if mine and alone and self._building:
                return None  # its turn comes when it is sent again after that build
            if mine:
                done = self._building[key] = threading.Event()
        if mine:
            assert done is not None
            stored = None if meta is None else self._stored(meta)  # another worker's: loaded, not built
            if stored is not None:
                assert meta is not None
                self._put(key, stored, loaded=True)
                with self._lock:
                    self._building.pop(key, None)
                    kept = self._ready.get(key)  # None when it is larger than the whole cache
                done.set()
                if self.on_ready is not None:
                    threading.Thread(target=self._ready_hook, args=(meta,), daemon=True).start()
                return kept
            threading.Thread(
                target=self._build, args=(key, make, meta, done), name=f"mesh-{key[0]}", daemon=True
            ).start()
        if done is not None and wait > 0 and done.wait(wait):
            with self._lock:
                return self._ready.get(key)
        return None

    def settle(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds for the builds under way here; whether they are over."""
        end = time.monotonic() + timeout
        while True:
            with self._lock:
                under_way = list(self._building.values())
            if not under_way:
                return True
            for done in under_way:
                if not done.wait(max(0.0, end - time.monotonic())):
                    return False

    def state(self, meta: LayerMeta) -> str:
        """``ready``, ``building``, ``not built`` or ``not meshed: <why>``, for the diagnostics."""
        return self.state_of((meta.name, meta.version))

    def state_of(self, key: tuple[str, str]) -> str:
        """:meth:`state` of the mesh kept under ``key`` (``(INLINE, digest)`` for inline obstacles)."""
        with self._lock:
            if key in self._ready:
                return "ready"
            if key in self._building:
                return "building"
            if key in self._refused:
                return f"not meshed: {self._refused[key]}"
            if key in self._failed:
                return (
                    f"not built: its build failed ({self._failed[key][1]}), tried again within {RETRY_S:g} s"
                )
            if key in self._sent:
                if self._building:  # one set at a time (:meth:`recent`)
                    return (
                        "not built: other inline obstacles are being meshed here, one set at a time; "
                        "built when these are sent again after that"
                    )
                return "not built: these obstacles were sent once; built when they are sent again"
        return "not built"

    def _build(
        self,
        key: tuple[str, str],
        make: Callable[[], LayerMesh],
        meta: LayerMeta | None,
        done: threading.Event,
    ) -> None:
        """Build and keep one mesh.  One not to be meshed is remembered as refused; any other
        failure (the store unreachable, the version replaced while it was read) for
        :data:`RETRY_S`, after which a use tries again."""
        try:
            lm = make()
            # Stored before it is used here, so that a mesh this worker plans on is one the other
            # workers and replicas on the store can load (a store that cannot keep it: they build theirs).
            if meta is not None:
                with contextlib.suppress(Exception):
                    self.store.put_mesh(meta, dump(lm))
            self._put(key, lm)
            if meta is not None:
                self._ready_hook(meta)
        except NotMeshed as e:
            with self._lock:
                _remember(self._refused, key, str(e))
        except Exception as e:  # plans keep their corridors meanwhile; a later use tries again
            with self._lock:
                _remember(self._failed, key, (time.monotonic(), f"{type(e).__name__}: {e}"[:200]))
        finally:
            with self._lock:
                self._building.pop(key, None)
            done.set()

    def _ready_hook(self, meta: LayerMeta) -> None:
        if self.on_ready is not None:
            with contextlib.suppress(Exception):  # a warm-up that fails costs only its speed-up
                self.on_ready(meta)

    def _stored(self, meta: LayerMeta) -> LayerMesh | None:
        """The mesh of ``meta``'s version from the store, or None (none stored, an unreadable one,
        the store unreachable: this worker then builds its own)."""
        try:
            blob = self.store.mesh(meta)
            return None if blob is None else load(blob, meta)
        except Exception:
            return None

    def _put(self, key: tuple[str, str], m: LayerMesh, loaded: bool = False) -> None:
        with self._lock:
            if loaded:
                self.loaded += 1
            else:
                self.built += 1
            if m.nbytes > self.max_bytes:
                _remember(
                    self._refused, key, f"its mesh of {m.nbytes} bytes is above the cache's {self.max_bytes}"
                )
                return
            self._ready[key] = m
            self.bytes += m.nbytes
            while self.bytes > self.max_bytes:
                _, gone = self._ready.popitem(last=False)
                self.bytes -= gone.nbytes

    def stats(self) -> dict[str, Any]:
        with self._lock:
            return {
                "meshes": len(self._ready),
                "bytes": self.bytes,
                "max_bytes": self.max_bytes,
                "building": len(self._building),
                "built": self.built,
                "loaded": self.loaded,
                "hits": self.hits,
                "misses": self.misses,
            }
