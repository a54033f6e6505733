"""pytest fixtures: a fresh SITL vehicle per test, its stderr in every failure report.

Env: AUTOPILOT_BIN (default target/release/autopilot), VEHICLE_SPEED (default 2),
TEST_WALL_LIMIT_S (a whole test's wall-clock bound, default 180).
"""

import os
import signal
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))
from vehicle import Vehicle  # noqa: E402

SPEED = os.environ.get("VEHICLE_SPEED", "2")
WALL_LIMIT_S = int(os.environ.get("TEST_WALL_LIMIT_S", "180"))


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "gcs: needs the ground-station interface (commands, telemetry, params); "
        "runs and fails until the vehicle has it (never skipped)",
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    v = getattr(item, "_vehicle", None)
    if v is not None and rep.failed:
        rep.sections.append((f"vehicle ({rep.when})", v.describe()))


@pytest.fixture(autouse=True)
def _wall_limit():
    """Every helper wait is bounded; this is the net under them (SIGALRM, main thread)."""

    def expired(signum, frame):
        raise TimeoutError(f"test exceeded TEST_WALL_LIMIT_S={WALL_LIMIT_S} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(WALL_LIMIT_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.fixture
def vehicle(request, tmp_path):
    v = Vehicle(speed=SPEED, log_root=str(tmp_path / "logs"))
    request.node._vehicle = v
    try:
        v.start()
        yield v
    finally:
        v.stop()
