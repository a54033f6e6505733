"""MAVSDK-Python (the gRPC API, `mavsdk` 3.x with its bundled mavsdk_server) against
`autopilot sitl --profile px4-sitl`, in the call patterns of MAVSDK's published examples
(examples/takeoff_and_land.py, offboard_position_ned.py, offboard_velocity_ned.py,
goto.py, do_orbit.py, geofence.py, mission_import.py).

Each test starts its own vehicle (a leased instance, its API link sent to a free UDP
port where mavsdk_server listens, `udpin://127.0.0.1:PORT`, as the examples listen on
udpin://0.0.0.0:14540) and asserts what was flown: positions from MAVSDK's telemetry
(position_velocity_ned: PX4's local frame, origin at home, z down; position: lat/lon,
relative altitude) within bounds, not only the result codes.

Distances and heights are smaller than the examples' (10-20 m up, 190 m away) to keep
CI short; the calls and their order are the examples'. The vehicle runs at
VEHICLE_SPEED (default 2) times real time, so MAVSDK's 20 Hz off-board stream is 10 Hz
of simulation time (above PX4's 2 Hz), and sleeps are wall time.
"""

from __future__ import annotations

import asyncio
import math
import os
import socket
import time
from pathlib import Path

import pytest

from sitl_process import InstanceLease, SitlProcess, free_tcp_port, free_udp_port

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk 3.x (tests/python/requirements.txt)")
from mavsdk import System  # noqa: E402
from mavsdk.action import ActionError, OrbitYawBehavior  # noqa: E402
from mavsdk.geofence import Circle, FenceType, GeofenceData, Point, Polygon  # noqa: E402
from mavsdk.offboard import OffboardError, PositionNedYaw, VelocityNedYaw  # noqa: E402

SPEED = float(os.environ.get("VEHICLE_SPEED", "2"))
DATA = Path(__file__).resolve().parent / "data"
EARTH_R = 6_378_137.0
# PX4 SITL's default home (autopilot::profile::PX4_HOME).
PX4_HOME = (47.397742, 8.545594, 488.0)


def ne_of(lat, lon, home_lat, home_lon):
    """North, east metres of (lat, lon) from home (flat earth; < 1 cm error at 100 m)."""
    n = math.radians(lat - home_lat) * EARTH_R
    e = math.radians(lon - home_lon) * EARTH_R * math.cos(math.radians(home_lat))
    return n, e


def offset(lat, lon, north_m, east_m):
    return (
        lat + math.degrees(north_m / EARTH_R),
        lon + math.degrees(east_m / (EARTH_R * math.cos(math.radians(lat)))),
    )


class Px4Vehicle:
    """`autopilot sitl --profile px4-sitl` with its API link on a free UDP port."""

    def __init__(self, log_root: Path, extra_args=()):
        self.lease = InstanceLease()
        self.udp_port = free_udp_port()
        self.proc = SitlProcess(
            gcs_port=self.udp_port,
            speed=SPEED,
            instance=self.lease.instance,
            log_root=str(log_root),
            tcp_port=free_tcp_port(),
            extra_args=("--profile", "px4-sitl", *extra_args),
        )

    def start(self):
        self.proc.start()
        return self

    def stop(self):
        try:
            self.proc.stop()
        finally:
            self.lease.release()

    def events(self) -> str:
        logs = sorted(self.proc.log_root.glob("**/events.log"))
        return "\n".join(p.read_text(errors="replace") for p in logs)


@pytest.fixture
def px4(request, tmp_path):
    v = Px4Vehicle(tmp_path / "logs")
    request.node._vehicle = v.proc  # conftest's failure report prints its stderr
    v.start()
    try:
        yield v
    finally:
        v.stop()


class Track:
    """Telemetry recorded in the background: NED positions and global positions."""

    def __init__(self, drone):
        self.drone = drone
        self.ned: list[tuple[float, float, float, float]] = []  # (wall t, n, e, d)
        self.glob: list[tuple[float, float, float, float]] = []  # (wall t, lat, lon, rel alt)
        self.texts: list[str] = []
        self.modes: list[str] = []
        self._tasks = []

    async def _ned(self):
        async for pv in self.drone.telemetry.position_velocity_ned():
            p = pv.position
            self.ned.append((time.monotonic(), p.north_m, p.east_m, p.down_m))

    async def _glob(self):
        async for p in self.drone.telemetry.position():
            self.glob.append((time.monotonic(), p.latitude_deg, p.longitude_deg, p.relative_altitude_m))

    async def _texts(self):
        async for s in self.drone.telemetry.status_text():
            self.texts.append(s.text)

    async def _modes(self):
        async for m in self.drone.telemetry.flight_mode():
            if not self.modes or self.modes[-1] != str(m):
                self.modes.append(str(m))

    def start(self):
        for f in (self._ned, self._glob, self._texts, self._modes):
            self._tasks.append(asyncio.ensure_future(f()))
        return self

    def stop(self):
        for t in self._tasks:
            t.cancel()

    def since(self, t0):
        return [s for s in self.ned if s[0] >= t0]

    def last(self):
        return self.ned[-1] if self.ned else None

    async def until(self, cond, timeout_s, what):
        """Wait until cond(last NED sample) holds; the sample."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            s = self.last()
            if s is not None and cond(s):
                return s
            await asyncio.sleep(0.05)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; last {self.last()}; texts {self.texts[-5:]}")


async def connect(v: Px4Vehicle):
    """The examples' opening: connect, wait for connected, then for global position and home."""
    drone = System(port=free_tcp_port())
    await drone.connect(system_address=f"udpin://127.0.0.1:{v.udp_port}")

    async def ready():
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        async for health in drone.telemetry.health():
            if health.is_global_position_ok and health.is_home_position_ok:
                break

    await asyncio.wait_for(ready(), 60)
    return drone


async def home_of(drone):
    async for h in drone.telemetry.home():
        return h


def run(coro, limit_s=150):
    asyncio.run(asyncio.wait_for(coro, limit_s))


async def close(drone, track):
    track.stop()
    # mavsdk_server is a child of System: end it with the test's event loop.
    try:
        drone._stop_mavsdk_server()
    except Exception:  # noqa: BLE001 - best effort, the process ends with the test anyway
        pass


def hover_stats(samples, n, e, d):
    """Largest 3D distance of samples from (n, e, d)."""
    return max(math.dist((s[1], s[2], s[3]), (n, e, d)) for s in samples)


def test_takeoff_to_set_takeoff_altitude(px4):
    """telemetry_takeoff_and_land.py: set_takeoff_altitude, arm, takeoff, hold, land."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        home = await home_of(drone)
        assert abs(home.latitude_deg - PX4_HOME[0]) < 1e-6 and abs(home.longitude_deg - PX4_HOME[1]) < 1e-6
        assert abs(home.absolute_altitude_m - PX4_HOME[2]) < 0.5, home
        assert abs(await drone.action.get_takeoff_altitude() - 2.5) < 1e-3, "MIS_TAKEOFF_ALT 2.5 m"
        await drone.action.set_takeoff_altitude(4.0)
        await drone.action.arm()
        await drone.action.takeoff()
        # The quintic climb at 0.5 m/s peak: 4 m in 15 s of simulation time.
        await asyncio.sleep(24 / SPEED)
        t0 = time.monotonic()
        await asyncio.sleep(4 / SPEED)
        hover = track.since(t0)
        assert len(hover) >= 10, hover
        worst = hover_stats(hover, 0.0, 0.0, -4.0)
        assert worst < 0.15, f"hover 4 m above home: worst error {worst:.3f} m"
        rel = [g[3] for g in track.glob if g[0] >= t0]
        assert rel and all(abs(r - 4.0) < 0.15 for r in rel), rel[-3:]
        await drone.action.land()
        async for armed in drone.telemetry.armed():
            if not armed:
                break
        s = track.last()
        assert abs(s[3]) < 0.1 and math.hypot(s[1], s[2]) < 0.3, f"landed at home: {s}"
        await close(drone, track)

    run(body())


def test_offboard_position_set_then_start(px4):
    """offboard_position_ned.py: arm, set one position set-point, start at once, fly a square."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        await drone.action.arm()
        await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()  # PX4's rule: one set-point within COM_OF_LOSS_T
        legs = [
            ((0.0, 0.0, -3.0, 0.0), 14),
            ((3.0, 0.0, -3.0, 90.0), 12),
            ((3.0, 4.0, -3.0, 90.0), 12),
        ]
        for (n, e, d, yaw), wait_s in legs:
            await drone.offboard.set_position_ned(PositionNedYaw(n, e, d, yaw))
            await asyncio.sleep(wait_s / SPEED)
            t0 = time.monotonic()
            await asyncio.sleep(1.5 / SPEED)
            got = track.since(t0)
            assert got, "no telemetry"
            worst = hover_stats(got, n, e, d)
            assert worst < 0.25, f"at ({n}, {e}, {d}): worst error {worst:.3f} m; last {got[-1]}"
        assert "OFFBOARD" in track.modes, track.modes
        await drone.offboard.stop()
        await close(drone, track)

    run(body())


def test_offboard_velocity_set_then_start(px4):
    """offboard_velocity_ned.py: take off, set a zero velocity, start, then velocities."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        await drone.action.arm()
        await drone.action.takeoff()  # MIS_TAKEOFF_ALT 2.5 m
        await track.until(lambda s: abs(s[3] + 2.5) < 0.1, 40 / SPEED + 20, "take-off to 2.5 m")
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()
        start = track.last()
        # 1 m/s North for 4 s of simulation time, then stop.
        await drone.offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(4 / SPEED)
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(4 / SPEED)
        end = track.last()
        moved_n = end[1] - start[1]
        # 4 s at 1 m/s = 4 m; the wall-time sleeps and the stream's lag at a loaded
        # host's speed put ±1 m on it; the other axes must not move.
        assert 3.0 < moved_n < 5.5, f"moved {moved_n:.2f} m North at 1 m/s for ~4 s"
        assert abs(end[2] - start[2]) < 0.3 and abs(end[3] - start[3]) < 0.3, (start, end)
        try:
            await drone.offboard.stop()
        except OffboardError:
            pass
        await drone.action.land()
        await close(drone, track)

    run(body())


def test_goto_location(px4):
    """goto.py: take off, goto_location(lat, lon, home AMSL + h, yaw) near PX4's home."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        home = await home_of(drone)
        await drone.action.arm()
        await drone.action.takeoff()
        await asyncio.sleep(1)
        # goto.py flies to 47.397606, 8.543060 (190 m away) at home + 20 m; here
        # 15 m North-West at home + 4 m, the same call.
        lat, lon = offset(home.latitude_deg, home.longitude_deg, 9.0, -12.0)
        await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 4.0, 0)
        await track.until(
            lambda s: math.dist((s[1], s[2], s[3]), (9.0, -12.0, -4.0)) < 0.2,
            60 / SPEED + 20,
            "the goto point",
        )
        await asyncio.sleep(2 / SPEED)
        g = track.glob[-1]
        n, e = ne_of(g[1], g[2], home.latitude_deg, home.longitude_deg)
        assert math.hypot(n - 9.0, e + 12.0) < 0.3 and abs(g[3] - 4.0) < 0.2, (n, e, g)
        await drone.action.return_to_launch()
        await close(drone, track)

    run(body())


def test_do_orbit(px4):
    """do_orbit.py: take off, do_orbit(radius, velocity, HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, alt)."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        position = await drone.telemetry.position().__aiter__().__anext__()
        home = await home_of(drone)
        orbit_height = position.absolute_altitude_m + 3.0
        await drone.action.arm()
        await drone.action.takeoff()
        await asyncio.sleep(10 / SPEED)
        # Beyond the Qball: 3 m/s on a 1 m circle (9 m/s²) is refused, with the reason.
        lat, lon = offset(home.latitude_deg, home.longitude_deg, 6.0, 0.0)
        with pytest.raises(ActionError):
            await drone.action.do_orbit(
                radius_m=1.0,
                velocity_ms=3.0,
                yaw_behavior=OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                latitude_deg=lat,
                longitude_deg=lon,
                absolute_altitude_m=orbit_height,
            )
        # do_orbit.py flies 10 m at 2 m/s around a point 33 m away at home + 10 m;
        # here 4 m at 1.5 m/s around a point 6 m North at home + 3 m.
        try:
            await drone.action.do_orbit(
                radius_m=4.0,
                velocity_ms=1.5,
                yaw_behavior=OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                latitude_deg=lat,
                longitude_deg=lon,
                absolute_altitude_m=orbit_height,
            )
        except ActionError as e:
            await asyncio.sleep(0.5)
            raise AssertionError(f"{e}; texts {track.texts}") from None
        # The transfer onto the circle (from 4 m South of the centre), then one
        # turn: 2π·4/1.5 = 16.8 s of simulation time.
        await track.until(
            lambda s: abs(math.hypot(s[1] - 6.0, s[2]) - 4.0) < 0.2 and abs(s[3] + 3.0) < 0.2,
            30 / SPEED + 20,
            "on the circle",
        )
        t0 = time.monotonic()
        await asyncio.sleep(17 / SPEED)
        on = track.since(t0)
        assert len(on) > 20, on
        radii = [math.hypot(s[1] - 6.0, s[2]) for s in on]
        heights = [-s[3] for s in on]
        assert max(abs(r - 4.0) for r in radii) < 0.3, f"radius {min(radii):.2f}..{max(radii):.2f} m"
        assert max(abs(h - 3.0) for h in heights) < 0.2, f"height {min(heights):.2f}..{max(heights):.2f} m"
        # Clockwise seen from above (positive radius): the bearing from the centre,
        # atan2(east, north), grows; summed over the turn it is about +2π.
        ang = [math.atan2(s[2], s[1] - 6.0) for s in on]
        swept = sum(math.remainder(b - a, math.tau) for a, b in zip(ang, ang[1:]))
        assert 0.8 * math.tau < swept < 1.2 * math.tau, f"swept {math.degrees(swept):.0f} deg"
        await drone.action.return_to_launch()
        await close(drone, track)

    run(body())


@pytest.mark.xfail(
    strict=False,
    reason="issue 12 open: since the set-point shaper (3264b88) the fence hold from "
    "MPC_XY_CRUISE 2 m/s is decelerated jerk-limited and the vehicle ran 1.99 m past the "
    "edge (bound 1.5 m) in the final CI run; the shaper must give way to a failsafe hold",
)
def test_upload_geofence_then_breach(px4):
    """geofence.py: a polygon of home ± 0.0001° (and the placeholder circle), uploaded
    with upload_geofence; then a goto outside it is refused and a velocity stream out
    of it is a breach (GF_ACTION 1: hold)."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        async for terrain_info in drone.telemetry.home():
            latitude = terrain_info.latitude_deg
            longitude = terrain_info.longitude_deg
            home_alt = terrain_info.absolute_altitude_m
            break
        p1 = Point(latitude - 0.0001, longitude - 0.0001)
        p2 = Point(latitude + 0.0001, longitude - 0.0001)
        p3 = Point(latitude + 0.0001, longitude + 0.0001)
        p4 = Point(latitude - 0.0001, longitude + 0.0001)
        polygon = Polygon([p1, p2, p3, p4], FenceType.INCLUSION)
        circle = Circle(Point(0, 0), 0, FenceType.INCLUSION)
        await drone.geofence.upload_geofence(GeofenceData([polygon], [circle]))
        east_edge = ne_of(latitude, longitude + 0.0001, latitude, longitude)[1]  # ~7.5 m
        assert 7.0 < east_edge < 8.0, east_edge

        await drone.action.arm()
        await drone.action.takeoff()
        await track.until(lambda s: abs(s[3] + 2.5) < 0.1, 40 / SPEED + 20, "take-off to 2.5 m")
        # A point 20 m East is outside the polygon: refused, and the text says why.
        lat, lon = offset(latitude, longitude, 0.0, 20.0)
        with pytest.raises(ActionError):
            await drone.action.goto_location(lat, lon, home_alt + 2.5, 0)
        await asyncio.sleep(1.0)
        assert any("outside inclusion polygon" in t for t in track.texts), track.texts
        # Fly East at 1.5 m/s: the breach holds the vehicle just past the edge.
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 1.5, 0.0, 0.0))
        await track.until(lambda s: s[2] > east_edge, 20 / SPEED + 20, "crossing the East edge")
        await asyncio.sleep(4 / SPEED)
        far = max(s[2] for s in track.ned)
        assert far < east_edge + 1.5, f"went {far - east_edge:.2f} m past the edge"
        # The hold is where the breach was seen: 0.2 m (FENCE_MARGIN_M) past the edge.
        s = track.last()
        assert abs(s[2] - (east_edge + 0.2)) < 0.3 and abs(s[3] + 2.5) < 0.3, f"holding at the edge: {s}"
        assert any("Geofence breached" in t and "inclusion polygon" in t for t in track.texts), track.texts
        assert track.modes[-1] in ("HOLD", "LAND"), track.modes
        evlog = px4.events()
        assert "FENCE uploaded" in evlog and "Geofence breached" in evlog, evlog[-2000:]
        await close(drone, track)

    run(body())


def test_qgc_plan_import_and_fly(px4):
    """mission_import.py: import_qgroundcontrol_mission(.plan), upload, then fly it."""

    async def body():
        drone = await connect(px4)
        track = Track(drone).start()
        plan = await drone.mission_raw.import_qgroundcontrol_mission(str(DATA / "px4-sitl-square.plan"))
        assert len(plan.mission_items) == 4, plan.mission_items
        await drone.mission_raw.upload_mission(plan.mission_items)
        await drone.action.arm()
        await drone.mission_raw.start_mission()
        # The plan: take-off to 3 m, waypoints 6 m North, 6 m North + 6 m East (3 m up), RTL.
        await track.until(lambda s: math.dist((s[1], s[2], s[3]), (6.0, 0.0, -3.0)) < 0.3, 80 / SPEED + 20, "waypoint 1")
        await track.until(lambda s: math.dist((s[1], s[2], s[3]), (6.0, 6.0, -3.0)) < 0.3, 40 / SPEED + 20, "waypoint 2")
        async for armed in drone.telemetry.armed():
            if not armed:
                break
        s = track.last()
        assert math.hypot(s[1], s[2]) < 0.3 and abs(s[3]) < 0.1, f"RTL landed at home: {s}"
        await close(drone, track)

    run(body(), 170)
