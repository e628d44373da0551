"""MkDocs hooks: pages written from the repository's own records.

- ``<!-- generated: readme -->`` becomes the README, its links into
  ``docs/`` made relative to the site, so the front page has one home.
- ``<!-- generated: openapi -->`` becomes the API reference, read from
  ``openapi/openapi.json`` (the contract ``make openapi`` writes).
- ``<!-- generated: bench-results -->`` becomes a table per file of
  ``bench/results``, as the benchmarks last wrote them.

Both are read at build time, so the site never says what the files do not.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
OPENAPI = ROOT / "openapi" / "openapi.json"
RESULTS = ROOT / "bench" / "results"
METHODS = ("get", "head", "post", "put", "delete", "patch")


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if "<!-- generated: readme -->" in markdown:
        readme = (ROOT / "README.md").read_text().replace("](docs/", "](")
        markdown = markdown.replace("<!-- generated: readme -->", readme)
    if "<!-- generated: openapi -->" in markdown:
        markdown = markdown.replace("<!-- generated: openapi -->", openapi_reference(OPENAPI))
    if "<!-- generated: bench-results -->" in markdown:
        markdown = markdown.replace("<!-- generated: bench-results -->", bench_tables(RESULTS))
    return markdown


def _cell(value: Any) -> str:
    if isinstance(value, float):
        text = f"{value:.4g}"
    elif isinstance(value, (dict, list)):
        text = json.dumps(value, ensure_ascii=False)
        text = text if len(text) <= 80 else text[:77] + "..."
    else:
        text = str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def _table(rows: list[dict[str, Any]]) -> str:
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    out = ["| " + " | ".join(_cell(k) for k in keys) + " |", "|" + "---|" * len(keys)]
    out += ["| " + " | ".join(_cell(row.get(k, "")) for k in keys) + " |" for row in rows]
    return "\n".join(out)


def _tables(doc: dict[str, Any], prefix: str = "") -> tuple[list[str], list[tuple[str, Any]]]:
    """The doc's lists of records as tables, and its other members as (key, value)."""
    tables, scalars = [], []
    for key, value in doc.items():
        name = f"{prefix}{key}"
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            tables.append(f"`{name}`\n\n{_table(value)}")
        elif isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
            if all(not isinstance(x, (dict, list)) for v in value.values() for x in v.values()):
                tables.append(f"`{name}`\n\n{_table([{'': k, **v} for k, v in value.items()])}")
            else:
                for sub, inner in value.items():
                    t, s = _tables(inner, f"{name}.{sub}.")
                    tables += t
                    scalars += s
        else:
            scalars.append((name, value))
    return tables, scalars


def bench_tables(results: Path) -> str:
    parts = []
    for path in sorted(results.glob("*.json")):
        doc = json.loads(path.read_text())
        tables, scalars = _tables(doc if isinstance(doc, dict) else {"rows": doc})
        part = [f"### `{path.name}`"]
        if scalars:
            part.append(" · ".join(f"{k}: `{_cell(v)}`" for k, v in scalars))
        part += tables
        parts.append("\n\n".join(part))
    return "\n\n".join(parts)


def _schema_name(schema: dict[str, Any] | None) -> str:
    if not schema:
        return ""
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        return f"[`{name}`](#{name.lower()})"
    for key in ("anyOf", "oneOf"):
        if key in schema:
            return " or ".join(_schema_name(s) for s in schema[key])
    return f"`{schema.get('type', 'any')}`"


def openapi_reference(path: Path) -> str:
    doc = json.loads(path.read_text())
    out = [f"Version {doc['info']['version']} of `{path.relative_to(ROOT)}`."]
    for route, item in doc["paths"].items():
        for method in METHODS:
            op = item.get(method)
            if op is None:
                continue
            out.append(f"### `{method.upper()} {route}`")
            if op.get("summary"):
                out.append(f"**{op['summary']}**")
            if op.get("description"):
                out.append(op["description"].replace("``", "`"))
            params = op.get("parameters", [])
            if params:
                rows = [
                    {
                        "parameter": p["name"],
                        "in": p["in"],
                        "required": "yes" if p.get("required") else "no",
                        "schema": _schema_name(p.get("schema")),
                    }
                    for p in params
                ]
                out.append(_table(rows))
            body = op.get("requestBody", {}).get("content", {})
            if body:
                out.append(
                    "Body: "
                    + "; ".join(f"`{kind}` {_schema_name(c.get('schema'))}" for kind, c in body.items())
                )
            answers = [
                {
                    "status": code,
                    "meaning": r.get("description", ""),
                    "types": ", ".join(f"`{k}`" for k in r.get("content", {})),
                }
                for code, r in op.get("responses", {}).items()
            ]
            out.append(_table(answers))
    out.append("## Schemas")
    for name, schema in doc.get("components", {}).get("schemas", {}).items():
        out.append(f"### {name}")
        if schema.get("description"):
            out.append(schema["description"].replace("``", "`"))
        props = schema.get("properties", {})
        if props:
            need = set(schema.get("required", []))
            rows = [
                {
                    "member": k,
                    "required": "yes" if k in need else "no",
                    "schema": _schema_name(v),
                    "description": (v.get("description") or "").split("\n\n")[0],
                }
                for k, v in props.items()
            ]
            out.append(_table(rows))
    return "\n\n".join(out)
