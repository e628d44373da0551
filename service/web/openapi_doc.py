"""Write the app's OpenAPI document: ``python -m service.web.openapi_doc [PATH]``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .app import app

DEFAULT = Path(__file__).resolve().parents[2] / "openapi" / "openapi.json"


def render() -> str:
    return json.dumps(app.openapi(), indent=2, sort_keys=True) + "\n"


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render())
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
