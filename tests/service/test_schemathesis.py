"""The OpenAPI document as an exact contract: schemathesis runs every check it has against a
real uvicorn on loopback, with writes authorised, and finds nothing.

The checks include, besides no 5xx and answers shaped as documented, that a request the
document calls invalid is refused (strict types, patterns, enums, bounds) and that one it calls
valid is accepted (see ``schemathesis.toml`` beside this file for the refusals no schema can
state).  The run is bounded and reproducible: a fixed seed, the phases that need no links
between operations, and a fixed number of examples per operation.  The server runs two workers
with short deadlines (20 ms), so that generated options asking for millions of sweeps stay
quick; that changes no check.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from . import _server

HERE = Path(__file__).resolve().parent
TOKEN = "contract-token"


def test_the_server_keeps_every_promise_of_its_openapi_document(tmp_path):
    cli = Path(sys.executable).with_name("schemathesis")
    assert cli.exists() or shutil.which("schemathesis"), "schemathesis is a dev dependency"
    srv = _server.start(
        {
            "STON_ADMIN_TOKEN": TOKEN,
            "STON_DATA_DIR": str(tmp_path / "data"),
            "STON_MAX_DEADLINE_MS": "20",
            "STON_DEFAULT_DEADLINE_MS": "20",
            "STON_WORKERS": "2",
            "STON_MESH_ON_WRITE": "false",
        }
    )
    try:
        run = subprocess.run(
            [
                str(cli) if cli.exists() else "schemathesis",
                "--config-file",
                str(HERE / "schemathesis.toml"),
                "run",
                srv.base + "/openapi.json",
                "--checks",
                "all",
                "--max-examples",
                "10",
                "--seed",
                "1",
                "--phases",
                "examples,coverage,fuzzing",
                "--request-timeout",
                "120",
                "--header",
                f"Authorization: Bearer {TOKEN}",
                "--no-color",
            ],
            capture_output=True,
            text=True,
            timeout=1800,
            cwd=tmp_path,
        )
    finally:
        log = srv.stop()
    summary = run.stdout[run.stdout.rfind("SUMMARY") :] if "SUMMARY" in run.stdout else run.stdout[-3000:]
    assert run.returncode == 0, f"{summary}\n{run.stdout[:6000]}\n{run.stderr[-2000:]}\n{log[-2000:]}"
    generated = re.search(r"(\d+) generated", summary)
    assert generated is not None and int(generated.group(1)) >= 1000, summary  # the run was not vacuous
