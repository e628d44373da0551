"""Every example in the README runs as pasted, against a real server.

Each ```sh and ```python block is run in order, in a scratch directory that
holds the repository's ``examples``, with ``localhost:8000`` and
``127.0.0.1:8000`` pointed at the suite's own uvicorn, whose admin token is
``STON_ADMIN_TOKEN`` in the environment.  So the two lines of the layers
example that start a server of its own (``export STON_ADMIN_TOKEN=...`` and
``make serve &``) are left out, and nothing else is changed.  ``curl``
fails on an HTTP error (``--fail-with-body``), so a 4xx is a failed
example.  A block the suite cannot run here says why, in a
``<!-- readme-test: skip (...) -->`` line just above it; an unmarked block
that cannot run is a failure.  Needs curl, jq and openssl (``make
readme-tools``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import orjson
import pytest
import shapely
from pyproj import Transformer

from .. import datasets
from ._server import start

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "readme-token"
_FENCE = re.compile(r"^( *)```(sh|python)\s*$")
_SETUP = ("export STON_ADMIN_TOKEN=", "make serve &")


def blocks(text: str) -> list[tuple[int, str, str, str | None]]:
    """(line, language, code, why skipped or None) of each fenced sh or python block."""
    lines = text.splitlines()
    out = []
    k = 0
    while k < len(lines):
        m = _FENCE.match(lines[k])
        if not m:
            k += 1
            continue
        indent, lang = len(m.group(1)), m.group(2)
        before = next((lines[j].strip() for j in range(k - 1, -1, -1) if lines[j].strip()), "")
        skip = re.fullmatch(r"<!-- readme-test: skip \((.+)\) -->", before)
        body = []
        k += 1
        while not lines[k].strip().startswith("```"):
            body.append(lines[k][indent:])
            k += 1
        out.append((k - len(body), lang, "\n".join(body) + "\n", skip.group(1) if skip else None))
        k += 1
    return out


README = (ROOT / "README.md").read_text()
BLOCKS = blocks(README)


def test_every_block_is_run_or_says_why_not():
    assert len(BLOCKS) >= 15
    skipped = [(line, why) for line, _, _, why in BLOCKS if why]
    assert all(len(why) > 10 for _, why in skipped)
    assert sum(1 for *_, why in BLOCKS if why is None) >= 8  # most are run


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    for tool in ("curl", "jq", "openssl"):
        assert shutil.which(tool), f"{tool} is required: run `make readme-tools`"
    data = tmp_path_factory.mktemp("readme-data")
    srv = start({"STON_ADMIN_TOKEN": TOKEN, "STON_DATA_DIR": str(data)})
    # The OGC examples read a layer "city": Bubeneč's footprints (momepy's), no one's drawing.
    b, _ = datasets.bubenec()
    to_ll = Transformer.from_crs(3857, 4326, always_xy=True).transform
    feats = [
        {"type": "Feature", "properties": {"n": i}, "geometry": orjson.loads(shapely.to_geojson(g))}
        for i, g in enumerate(shapely.transform(b, to_ll, interleaved=False))
    ]
    r = httpx.put(
        f"{srv.base}/v1/layers/city",
        content=orjson.dumps({"type": "FeatureCollection", "features": feats}),
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/geo+json"},
        timeout=60,
    )
    assert r.status_code == 201, r.text
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    d = tmp_path_factory.mktemp("readme-run")
    (d / "examples").symlink_to(ROOT / "examples")
    return d


def _pointed(code: str, base: str) -> str:
    host = base.removeprefix("http://")
    return code.replace("localhost:8000", host).replace("127.0.0.1:8000", host)


@pytest.mark.parametrize(
    ("line", "lang", "code"),
    [
        pytest.param(line, lang, code, id=f"README.md:{line}")
        for line, lang, code, why in BLOCKS
        if why is None
    ],
)
def test_the_example_runs_as_pasted(server, scratch, line, lang, code):
    env = {
        **os.environ,
        "STON_ADMIN_TOKEN": TOKEN,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        "STON_DATA_DIR": str(scratch / "local-data"),
    }
    code = _pointed(code, server.base)
    if lang == "sh":
        kept = [ln for ln in code.splitlines() if not ln.strip().startswith(_SETUP)]
        script = 'set -euo pipefail\ncurl() { command curl --fail-with-body "$@"; }\n' + "\n".join(kept)
        r = subprocess.run(
            ["bash", "-c", script], cwd=scratch, env=env, capture_output=True, text=True, timeout=300
        )
    else:
        r = subprocess.run(
            [sys.executable, "-c", code], cwd=scratch, env=env, capture_output=True, text=True, timeout=300
        )
    assert r.returncode == 0, (
        f"README.md:{line} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    )
    # Whatever JSON an example printed holds no problem document.
    for text in re.split(r"[\n\x1e]", r.stdout):
        text = text.strip()
        if text.startswith("{"):
            try:
                doc = orjson.loads(text)
            except orjson.JSONDecodeError:
                continue
            assert not (isinstance(doc.get("status"), int) and doc["status"] >= 400), (line, text[:500])
