"""The deployment files say what a production deployment needs, and agree with the image and settings."""

from __future__ import annotations

import math
import re
from pathlib import Path

import yaml

from service.settings import Settings

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def _k8s() -> dict[str, dict]:
    docs = [d for d in yaml.safe_load_all((DOCKER / "k8s" / "deployment.yaml").read_text()) if d]
    return {d["kind"]: d for d in docs}


def test_k8s_deployment_is_locked_down():
    pod = _k8s()["Deployment"]["spec"]["template"]["spec"]
    assert pod["securityContext"]["runAsNonRoot"] is True
    assert pod["securityContext"]["seccompProfile"] == {"type": "RuntimeDefault"}
    (c,) = pod["containers"]
    assert c["imagePullPolicy"] in ("IfNotPresent", "Always")
    assert not c["image"].endswith(":latest") and c["image"].startswith("REGISTRY/")
    sc = c["securityContext"]
    assert sc["readOnlyRootFilesystem"] is True and sc["allowPrivilegeEscalation"] is False
    assert sc["capabilities"]["drop"] == ["ALL"]
    assert c["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert c["livenessProbe"]["httpGet"]["path"] == "/healthz"


def test_k8s_termination_outlasts_the_longest_deadline_and_memory_fits_the_workers():
    kinds = _k8s()
    pod = kinds["Deployment"]["spec"]["template"]["spec"]
    assert pod["terminationGracePeriodSeconds"] > Settings.model_fields["max_deadline_ms"].default / 1000
    (c,) = pod["containers"]
    env = {e["name"]: e.get("value") for e in c["env"]}
    limit = c["resources"]["limits"]["memory"]
    mib = int(re.fullmatch(r"(\d+)(Mi|Gi)", limit)[1]) * (1024 if limit.endswith("Gi") else 1)
    # One worker per core of the CPU limit unless STON_WORKERS says; 300 MB each at the
    # body limit (measured), plus the supervisor.
    cpu = c["resources"]["limits"]["cpu"]
    cores = math.ceil(int(cpu[:-1]) / 1000) if cpu.endswith("m") else math.ceil(float(cpu))
    workers = int(env.get("STON_WORKERS") or cores)
    assert mib >= 300 * workers + 150
    assert kinds["PodDisruptionBudget"]["spec"]["minAvailable"] >= 1
    assert env["STON_CORS_ORIGINS"] == "[]"


def test_compose_binds_loopback_without_wildcard_cors():
    svc = yaml.safe_load((DOCKER / "compose.yaml").read_text())["services"]["ston"]
    assert all(p.startswith("127.0.0.1:") for p in svc["ports"])
    assert "*" not in svc["environment"]["STON_CORS_ORIGINS"]
    assert svc["read_only"] is True and svc["cap_drop"] == ["ALL"]


def test_dockerfile_is_multi_stage_from_the_lock_as_non_root():
    text = (DOCKER / "Dockerfile").read_text()
    froms = re.findall(r"^FROM (\S+)", text, flags=re.M)
    assert froms[0].startswith("node:") and froms[-1].startswith("python:") and len(froms) == 3
    assert "requirements.lock" in text and "npm ci" in text
    final = text[text.rindex("\nFROM ") :]
    assert "npm" not in final and "pip install" not in final
    assert re.search(r"^USER 10001", final, flags=re.M)
    assert 'CMD ["python", "-m", "service"]' in final and "HEALTHCHECK" in final
    ignore = (DOCKER.parent / ".dockerignore").read_text().split()
    assert {".git", ".venv", "node_modules"} <= set(ignore)


def test_layer_store_wiring():
    """k8s takes the PostGIS URL and the admin token from a Secret, never a
    literal; compose keeps the embedded store on a volume and its PostGIS
    override points the service at the database it starts."""
    (c,) = _k8s()["Deployment"]["spec"]["template"]["spec"]["containers"]
    env = {e["name"]: e for e in c["env"]}
    for name, key in (("STON_DATABASE_URL", "database-url"), ("STON_ADMIN_TOKEN", "admin-token")):
        assert "value" not in env[name]
        assert env[name]["valueFrom"]["secretKeyRef"] == {"name": "ston", "key": key, "optional": True}
    assert {"name": "layers", "mountPath": "/var/lib/ston"} in c["volumeMounts"]
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    assert "ston-layers:/var/lib/ston" in compose["services"]["ston"]["volumes"]
    pg = yaml.safe_load((DOCKER / "compose.postgis.yaml").read_text())["services"]
    assert pg["ston"]["environment"]["STON_DATABASE_URL"].startswith("postgresql://ston:")
    assert pg["ston"]["depends_on"]["postgis"]["condition"] == "service_healthy"
    assert "STON_DATA_DIR=/var/lib/ston" in (DOCKER / "Dockerfile").read_text()
