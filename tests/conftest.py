import os
import tempfile

from hypothesis import HealthCheck, settings

# Layers written by tests go to a directory of their own, never ./data.
os.environ.setdefault("STON_DATA_DIR", tempfile.mkdtemp(prefix="ston-test-data-"))

# A solve in the suite ends by its sweep count (max_sweeps) or a deadline it asks
# for, never by the machine's clock: the default deadline, here and in every server
# the suite starts, is far beyond any solve, so a busy machine only makes it slower.
os.environ.setdefault("STON_DEFAULT_DEADLINE_MS", "600000")
os.environ.setdefault("STON_MAX_DEADLINE_MS", "600000")
# The suite's apps plan inline obstacles by corridors, whatever the tests before sent: a test that
# sends the same ones again sees what it asks of the corridors.  tests/service/test_recent_meshes.py
# plans on their meshes.
os.environ.setdefault("STON_RECENT_MESH_BYTES", "0")

# CI runs are derandomised so a failure reproduces; locally, explore more.
settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.register_profile(
    "dev",
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))
