"""pytest fixtures: a fresh SITL vehicle per test, its stderr in every failure report.

Env: AUTOPILOT_BIN (default target/release/autopilot), VEHICLE_SPEED (default 2),
TEST_WALL_LIMIT_S (a whole test's wall-clock bound, default 180; a test marked
`@pytest.mark.wall_limit(S)` gets S instead).

Each vehicle leases its own instance number and TCP port (vehicle.py), so tests run side
by side (`pytest -n 2` with pytest-xdist: every test its own vehicle).

Fixtures:
- `vehicle`: one started Vehicle(speed=VEHICLE_SPEED), stopped after the test.
- `vehicles`: a factory, `vehicles(speed=1, extra_args=(...))` -> a started Vehicle; every
  vehicle it made is stopped after the test (stop one earlier with v.stop(), e.g. to
  restart with the same --param-file), and each one's report goes into a failure's.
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
    config.addinivalue_line(
        "markers", "wall_limit(seconds): this test's wall-clock bound instead of TEST_WALL_LIMIT_S"
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if not rep.failed:
        return
    v = getattr(item, "_vehicle", None)
    if v is not None:
        rep.sections.append((f"vehicle ({rep.when})", v.describe()))
    for k, w in enumerate(getattr(item, "_vehicles", [])):
        rep.sections.append((f"vehicle {k} ({rep.when})", w.describe()))


@pytest.fixture(autouse=True)
def _wall_limit(request):
    """Every helper wait is bounded; this is the net under them (SIGALRM, main thread)."""
    marker = request.node.get_closest_marker("wall_limit")
    limit = max(int(marker.args[0]), WALL_LIMIT_S) if marker is not None else WALL_LIMIT_S

    def expired(signum, frame):
        raise TimeoutError(f"test exceeded its wall-clock limit of {limit} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(limit)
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


@pytest.fixture
def vehicles(request, tmp_path):
    made = []
    request.node._vehicles = made

    def make(speed=SPEED, log_root=None, **kw):
        v = Vehicle(speed=speed, log_root=log_root or str(tmp_path / f"logs{len(made)}"), **kw)
        made.append(v)
        v.start()
        return v

    try:
        yield make
    finally:
        for v in made:
            v.stop()
