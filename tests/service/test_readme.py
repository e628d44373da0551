"""Every example in the README and the guides runs as pasted, against a real server.

Each ```sh and ```python block of a page is run in order, in a scratch
directory of its own that holds the repository's ``examples``, with
``localhost:8000`` and ``127.0.0.1:8000`` pointed at the suite's own uvicorn
(one server with an empty store for all the pages, so each page makes the
layers it reads), whose admin token is ``STON_ADMIN_TOKEN`` in the
environment.  So the lines that start a server of its own (``export
STON_ADMIN_TOKEN=...`` and ``make serve &``) are left out, and nothing else
is changed.  ``curl`` fails on an HTTP error (``--fail-with-body``), so a
4xx is a failed example.  A block the suite cannot run here says why, in a
``<!-- readme-test: skip (...) -->`` line just above it; an unmarked block
that cannot run is a failure.  A ```json block under a
``<!-- readme-test: answer -->`` line is what the block before it prints:
the same JSON values, one a line.  ``ston`` is on PATH as ``source
.venv/bin/activate`` puts it.  Needs curl, jq and openssl (``make
readme-tools``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import orjson
import pytest

from ._server import start

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "readme-token"
_FENCE = re.compile(r"^( *)```(sh|python|json)\s*$")
_SETUP = ("export STON_ADMIN_TOKEN=", "make serve &")


def blocks(text: str) -> list[tuple[int, str, str, str | None]]:
    """(line, language, code, why skipped or None) of each fenced sh or python block, and of
    each json block marked as the answer of the block before it (language ``answer``)."""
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
        if lang == "json":
            if before != "<!-- readme-test: answer -->":
                k += 1
                while not lines[k].strip().startswith("```"):
                    k += 1
                k += 1
                continue
            lang = "answer"
        body = []
        k += 1
        while not lines[k].strip().startswith("```"):
            body.append(lines[k][indent:])
            k += 1
        out.append((k - len(body), lang, "\n".join(body) + "\n", skip.group(1) if skip else None))
        k += 1
    return out


def _pages() -> list[Path]:
    """The README, then the site's pages in the order of its navigation."""
    import yaml

    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]

    def walk(items: list) -> list[str]:
        out = []
        for item in items:
            for value in item.values():
                out += walk(value) if isinstance(value, list) else [value]
        return out

    return [ROOT / "README.md", *(ROOT / "docs" / name for name in walk(nav))]


PAGES = _pages()
BLOCKS = {page: blocks(page.read_text()) for page in PAGES}
RUN = [
    (page, line, lang, code, answer)
    for page, found in BLOCKS.items()
    for k, (line, lang, code, why) in enumerate(found)
    if why is None and lang != "answer"
    for answer in [found[k + 1][2] if k + 1 < len(found) and found[k + 1][1] == "answer" else None]
]


def test_every_block_is_run_or_says_why_not():
    every = [b for found in BLOCKS.values() for b in found]
    assert len(every) >= 25
    skipped = [(line, why) for line, _, _, why in every if why]
    assert all(len(why) > 10 for _, why in skipped)
    assert len(RUN) >= 15  # most are run
    # Every answer shown follows a block that is run.
    for found in BLOCKS.values():
        for k, (line, lang, _, _) in enumerate(found):
            if lang == "answer":
                assert k > 0 and found[k - 1][1] in ("sh", "python") and found[k - 1][3] is None, line
    # The README shows five requests with their answers.
    assert sum(1 for b in BLOCKS[ROOT / "README.md"] if b[1] == "answer") >= 5


def test_every_page_of_the_site_is_in_its_navigation():
    pages = {p.resolve() for p in PAGES[1:]}
    assert {p.resolve() for p in (ROOT / "docs").rglob("*.md")} == pages


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    for tool in ("curl", "jq", "openssl"):
        assert shutil.which(tool), f"{tool} is required: run `make readme-tools`"
    data = tmp_path_factory.mktemp("readme-data")
    srv = start({"STON_ADMIN_TOKEN": TOKEN, "STON_DATA_DIR": str(data)})
    yield srv
    srv.stop()


_SCRATCH: dict[Path, Path] = {}


def _scratch(page: Path, tmp_path_factory) -> Path:
    """One scratch directory a page, kept across its blocks: they run in order and chain."""
    if page not in _SCRATCH:
        d = tmp_path_factory.mktemp("docs-run")
        (d / "examples").symlink_to(ROOT / "examples")
        _SCRATCH[page] = d
    return _SCRATCH[page]


def _pointed(code: str, base: str) -> str:
    host = base.removeprefix("http://")
    return code.replace("localhost:8000", host).replace("127.0.0.1:8000", host)


@pytest.mark.parametrize(
    ("page", "line", "lang", "code", "answer"),
    [
        pytest.param(page, line, lang, code, answer, id=f"{page.relative_to(ROOT)}:{line}")
        for page, line, lang, code, answer in RUN
    ],
)
def test_the_example_runs_as_pasted(server, tmp_path_factory, page, line, lang, code, answer):
    scratch = _scratch(page, tmp_path_factory)
    where = f"{page.relative_to(ROOT)}:{line}"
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
    assert r.returncode == 0, f"{where} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    if answer is not None:
        printed = [orjson.loads(x) for x in r.stdout.splitlines() if x.strip()]
        shown = [orjson.loads(x) for x in answer.splitlines() if x.strip()]
        assert printed == shown, f"{where} printed\n{r.stdout}\nbut the page shows\n{answer}"
    # Whatever JSON an example printed holds no problem document.
    for text in re.split(r"[\n\x1e]", r.stdout):
        text = text.strip()
        if text.startswith("{"):
            try:
                doc = orjson.loads(text)
            except orjson.JSONDecodeError:
                continue
            assert not (isinstance(doc.get("status"), int) and doc["status"] >= 400), (where, text[:500])
