"""The shape of the code: three packages, imports one way, and no import cycle."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ston_core", "ston_plan", "service")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports, at any depth of its code (lazy imports count)."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            pkg = ".".join(base[: len(base) - node.level + 1]) if node.level else ""
            mod = ".".join(p for p in (pkg, node.module or "") if p)
            # ``from pkg import sub`` imports the submodule; ``from mod import name``, the module.
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def _graph() -> dict[str, set[str]]:
    known = _modules()
    return {name: _imports(name, path, known) for name, path in known.items()}


def _service_imports(package: str) -> dict[str, list[str]]:
    """The modules of ``package`` that import the service, and what they import of it (after
    checking there are modules of it to read)."""
    graph = _graph()
    assert any(m.startswith(package) for m in graph), package
    leaks = {
        m: sorted(t for t in ts if t.startswith("service"))
        for m, ts in graph.items()
        if m.startswith(package)
    }
    return {m: ts for m, ts in leaks.items() if ts}


def test_the_core_never_imports_the_service():
    leaks = _service_imports("ston_core")
    assert not leaks, leaks


def test_the_planner_engine_imports_neither_the_service_nor_a_framework():
    """``ston_plan`` stands on numpy, shapely and numba: the service uses it, never the other way."""
    leaks = _service_imports("ston_plan")
    assert not leaks, leaks
    for path in (ROOT / "ston_plan").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or ""]
            bad = [n for n in names if n.split(".")[0] in (*FRAMEWORKS, "pyproj", "pydantic")]
            assert not bad, f"{path.name} imports {bad}"


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` as the path round it, or None (depth-first, with the path kept)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return [*path[path.index(t) :], t]
            if t not in state and (cycle := visit(t)) is not None:
                return cycle
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m)) is not None:
            return cycle
    return None


def test_the_import_graph_has_no_cycle():
    graph = _graph()
    assert len(graph) > 40  # both packages were read
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle or [])


def test_the_cycle_check_sees_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


# The service's packages by audience, each importing only those below it:
# shared models (errors, problems, settings) at the root, then geometry, the
# stores, the pipeline, and the web service and the CLI on top.
LAYERS = {
    "service.geo": {"service.geo", "service.root"},
    "service.layers": {"service.layers", "service.geo", "service.root"},
    "service.pipeline": {"service.pipeline", "service.layers", "service.geo", "service.root"},
    "service.cli": {"service.cli", "service.pipeline", "service.layers", "service.geo", "service.root"},
    "service.web": {"service.web", "service.pipeline", "service.layers", "service.geo", "service.root"},
}
ENTRY_POINTS = {"service.main", "service.__main__"}  # the ASGI app and ``python -m service``, for the web
FRAMEWORKS = ("fastapi", "starlette", "uvicorn", "psycopg", "psycopg_pool", "httpx")


def _package(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "service":
        return parts[0]
    if len(parts) == 1:
        return "service.root"
    return f"service.{parts[1]}" if len(parts) > 2 or f"service.{parts[1]}" in LAYERS else "service.root"


def test_each_package_imports_only_those_below_it():
    graph = _graph()
    wrong = {}
    for m, ts in graph.items():
        if not m.startswith("service") or m in ENTRY_POINTS:
            continue
        allowed = LAYERS.get(_package(m), {"service.root"})
        bad = sorted(t for t in ts if t.startswith("service") and _package(t) not in allowed)
        if m == "service.cli.commands":
            bad = [t for t in bad if t != "service.web.launcher"]  # ``ston serve`` (checked below)
        if bad:
            wrong[m] = bad
    assert not wrong, wrong


def test_the_cli_reaches_the_web_only_to_serve():
    tree = ast.parse((ROOT / "service/cli/commands.py").read_text())
    at_top = [n for n in tree.body if isinstance(n, ast.ImportFrom) and "web" in (n.module or "")]
    assert not at_top
    serving = [
        n
        for f in ast.walk(tree)
        if isinstance(f, ast.FunctionDef)
        for n in ast.walk(f)
        if isinstance(n, ast.ImportFrom) and "web" in (n.module or "")
    ]
    assert len(serving) == 1 and [a.name for a in serving[0].names] == ["launcher"]


def _third_party(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_geometry_and_the_pipeline_are_framework_free():
    """No web framework or database driver below the web layer (the stores keep theirs)."""
    found = {
        m: sorted(_third_party(p) & set(FRAMEWORKS))
        for m, p in _modules().items()
        if _package(m) in ("service.geo", "service.pipeline", "service.root") and m not in ENTRY_POINTS
    }
    assert not any(found.values()), {m: f for m, f in found.items() if f}


def test_the_layering_check_sees_a_wrong_import():
    assert _package("service.geo.plane") == "service.geo"
    assert _package("service.settings") == "service.root"
    assert _package("service.web.routes.ogc") == "service.web"
    assert "service.web" not in LAYERS["service.pipeline"]


def _named_problems() -> dict[str, set[str]]:
    """Each title the service's code passes to ``problem(...)`` as a literal, and where."""
    found: dict[str, set[str]] = {}
    for m, path in _modules().items():
        if not m.startswith("service"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id == "problem"
                and node.args
                and isinstance(node.args[0], ast.Constant)
            ):
                found.setdefault(node.args[0].value, set()).add(m)
    return found


def test_every_problem_the_code_names_has_one_row_of_the_table():
    from service.problems import KINDS

    named = _named_problems()
    assert len(named) > 30  # the code was read
    unknown = {t: sorted(ms) for t, ms in named.items() if t not in KINDS}
    assert not unknown, unknown  # a title missing from KINDS would be a 500 where a 4xx was meant
    unused = sorted(set(KINDS) - set(named))
    assert not unused, unused
    assert all(400 <= s < 600 for s in KINDS.values())


def _identity_lookups(source: str) -> list[int]:
    """The lines that call the builtin ``id()``: arrays found again by their identity."""
    return [
        n.lineno
        for n in ast.walk(ast.parse(source))
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "id"
    ]


def test_no_array_is_found_again_by_its_identity():
    # Coordinates travel with their source (``Source.ll``) and a layer's plane
    # rows by source index (``Plane.xy``): no stage looks an array up by id().
    found = {
        str(path.relative_to(ROOT)): lines
        for path in (ROOT / "service").rglob("*.py")
        if (lines := _identity_lookups(path.read_text()))
    }
    assert found == {}


def test_the_identity_check_sees_a_lookup():
    assert _identity_lookups("ll = {id(a): a for a in arrays}\nx = ll[id(b)]\nobj.id(3)\n") == [1, 2]


def _member_pointers(source: str) -> list[str]:
    """String constants that are pointers to a request's own members (its options, CRS, from or
    to); not the parts of an f-string, which are pointers below one the caller gave."""
    tree = ast.parse(source)
    parts = {id(v) for n in ast.walk(tree) if isinstance(n, ast.JoinedStr) for v in n.values}
    return [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant)
        and id(n) not in parts
        and isinstance(n.value, str)
        and (n.value.startswith("/options") or n.value in ("/crs", "/from", "/to"))
    ]


def test_geometry_names_no_member_of_a_request():
    """Geometry says what is wrong; the reader of the request, which knows where each member sits
    (a batch route's own options are not the batch's), says where."""
    found = {
        str(path.relative_to(ROOT)): ptrs
        for path in (ROOT / "service" / "geo").rglob("*.py")
        if (ptrs := _member_pointers(path.read_text()))
    }
    assert found == {}
    sample = 'raise invalid("/options/clearance_m", "m")\nx = "/crs"\ny = f"{p}/crs"'
    assert sorted(_member_pointers(sample)) == ["/crs", "/options/clearance_m"]
