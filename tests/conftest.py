import os
import tempfile

from hypothesis import HealthCheck, settings

# Layers written by tests go to a directory of their own, never ./data.
os.environ.setdefault("STON_DATA_DIR", tempfile.mkdtemp(prefix="ston-test-data-"))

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
