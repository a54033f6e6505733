#!/usr/bin/env python3
"""MAVSDK against the SITL vehicle: connect, health, arm, take off to 1 m, upload (and fly)
a 3-waypoint mission near home, land, disarmed. A manual check, not in CI.

    tests/python/gcs_tools.sh                       # once: .venv-gcs with mavsdk 4.x, MAVProxy
    .venv-gcs/bin/python tests/python/check_mavsdk.py [--speed 2] [--no-fly-mission]
    .venv-gcs/bin/python tests/python/check_mavsdk.py --no-start --url udpin://0.0.0.0:14540

By default it starts `autopilot sitl --speed N --gcs udpout:127.0.0.1:PORT` itself
(sitl_process.py; env AUTOPILOT_BIN) and listens on udpin://127.0.0.1:PORT. With
--no-start it only connects to --url (MAVSDK's own default is udpin://0.0.0.0:14540,
where PX4 SITL sends its onboard/API link).

mavsdk 4.x is the native binding (Mavsdk + Configuration, plugins built from a System);
the 3.x gRPC API (`System().connect(system_address=...)`, mavsdk_server) is now the
`mavsdk-grpc` package. URLs: udpin:// / udpout:// / tcpin:// / tcpout:// (udp:// and
tcp:// are deprecated in 4.x).

Each step prints PASS/FAIL with the time it took; the first failure ends the run
(exit 1), printing the vehicle's stderr.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sitl_process import SitlProcess, free_udp_port  # noqa: E402

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import LandedState, TelemetryAsync  # noqa: E402

EARTH_R = 6_378_137.0
TAKEOFF_ALT_M = 1.0


class StepFailed(Exception):
    pass


async def first(gen, cond, timeout, what):
    """The first item of async generator `gen` with cond(item), within `timeout` s."""
    last = None

    async def scan():
        nonlocal last
        async for item in gen:
            last = item
            if cond(item):
                return item

    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        raise StepFailed(f"timed out after {timeout:g} s waiting for {what}; last: {last}") from None
    finally:
        await gen.aclose()


async def step(name, coro, timeout):
    t0 = time.monotonic()
    try:
        result = await asyncio.wait_for(coro, timeout)
    except asyncio.TimeoutError:
        print(f"FAIL {name}: no answer within {timeout:g} s", flush=True)
        raise StepFailed(name) from None
    except Exception as e:  # ActionError, MissionError, StepFailed, ...
        print(f"FAIL {name}: {type(e).__name__}: {e}", flush=True)
        raise StepFailed(name) from None
    print(f"PASS {name} ({time.monotonic() - t0:.1f} s){'' if result is None else f': {result}'}", flush=True)
    return result


def offset(lat, lon, north_m, east_m):
    dlat = math.degrees(north_m / EARTH_R)
    dlon = math.degrees(east_m / (EARTH_R * math.cos(math.radians(lat))))
    return lat + dlat, lon + dlon


async def run(url: str, fly_mission: bool) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        print(f"mavsdk {await mavsdk.version()}, listening on {url}", flush=True)
        await mavsdk.add_any_connection(url)

        async def connect():
            system = await mavsdk.first_autopilot(timeout_s=30.0)
            if system is None:
                raise StepFailed("no autopilot (a HEARTBEAT from component 1 with autopilot != INVALID)")
            return system

        system = await step("connect (first_autopilot)", connect(), 35)
        print(
            f"     system {await system.get_system_id()}, autopilot {await system.autopilot_type()!r}, "
            f"vehicle {await system.vehicle_type()!r}, connected {await system.is_connected()}",
            flush=True,
        )
        telemetry = TelemetryAsync(system)
        action = ActionAsync(system)
        mission = MissionAsync(system)

        async def health():
            h = await first(telemetry.subscribe_health(), lambda h: h.is_armable and h.is_home_position_ok
                            and h.is_local_position_ok and h.is_global_position_ok, 20,
                            "health: armable, home, local and global position ok")
            all_ok = await telemetry.health_all_ok()
            return f"health_all_ok={all_ok} ({h})"

        await step("health (armable, home/local/global position ok)", health(), 25)

        home = await telemetry.home()
        print(f"     home {home.latitude_deg:.7f}, {home.longitude_deg:.7f}, {home.absolute_altitude_m:.2f} m AMSL", flush=True)

        async def arm():
            await action.arm()
            await first(telemetry.subscribe_armed(), lambda a: a, 5, "armed")

        await step("arm", arm(), 15)

        async def takeoff_alt():
            await action.set_takeoff_altitude(TAKEOFF_ALT_M)
            got = await action.get_takeoff_altitude()
            if abs(got - TAKEOFF_ALT_M) > 1e-3:
                raise StepFailed(f"MIS_TAKEOFF_ALT reads back {got}")
            return got

        await step("set_takeoff_altitude(1.0) (PARAM_SET MIS_TAKEOFF_ALT)", takeoff_alt(), 10)

        async def takeoff():
            await action.takeoff()
            p = await first(
                telemetry.subscribe_position(),
                lambda p: abs(p.relative_altitude_m - TAKEOFF_ALT_M) < 0.1,
                40,
                f"relative altitude {TAKEOFF_ALT_M} +- 0.1 m",
            )
            await first(telemetry.subscribe_in_air(), lambda a: a, 5, "in_air")
            return f"relative altitude {p.relative_altitude_m:.3f} m"

        await step("takeoff to 1 m", takeoff(), 50)

        lat0, lon0 = home.latitude_deg, home.longitude_deg
        items = [
            MissionItem(
                latitude_deg=lat,
                longitude_deg=lon,
                relative_altitude_m=TAKEOFF_ALT_M,
                is_fly_through=False,
                acceptance_radius_m=0.15,
            )
            for lat, lon in (offset(lat0, lon0, 0.5, 0.0), offset(lat0, lon0, 0.5, 0.5), offset(lat0, lon0, 0.0, 0.0))
        ]

        async def upload():
            await mission.upload_mission(MissionPlan(items))
            plan = await mission.download_mission()
            if len(plan.mission_items) != len(items):
                raise StepFailed(f"downloaded {len(plan.mission_items)} items, uploaded {len(items)}")
            return f"{len(items)} waypoints (MISSION_ITEM_INT, GLOBAL_RELATIVE_ALT_INT), downloaded back"

        await step("mission upload + download", upload(), 30)

        if fly_mission:
            async def fly():
                await mission.start_mission()
                deadline = time.monotonic() + 60
                while not await mission.is_mission_finished():
                    if time.monotonic() > deadline:
                        raise StepFailed(f"mission not finished after 60 s: {await mission.mission_progress()}")
                    await asyncio.sleep(0.5)

            await step("mission start + finished (MISSION_ITEM_REACHED)", fly(), 70)

        async def land():
            await action.land()
            await first(telemetry.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 60, "ON_GROUND")
            await first(telemetry.subscribe_armed(), lambda a: not a, 30, "disarmed")

        await step("land, on ground, disarmed", land(), 100)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed", default="2", help="vehicle --speed (default 2)")
    ap.add_argument("--no-start", action="store_true", help="do not start the vehicle; connect to --url")
    ap.add_argument("--url", default=None, help="MAVSDK connection URL (default with --no-start: udpin://0.0.0.0:14540)")
    ap.add_argument("--no-fly-mission", action="store_true", help="upload the mission but do not fly it")
    args = ap.parse_args()

    vehicle = None
    if args.no_start:
        url = args.url or "udpin://0.0.0.0:14540"
    else:
        port = free_udp_port()
        url = args.url or f"udpin://127.0.0.1:{port}"
        vehicle = SitlProcess(gcs_port=port, speed=args.speed).start()
        print(f"vehicle: {' '.join(vehicle.cmdline)}", flush=True)
    code = 0
    try:
        asyncio.run(run(url, not args.no_fly_mission))
        print("check_mavsdk.py: all steps passed")
    except StepFailed:
        code = 1
    finally:
        if vehicle is not None:
            vehicle.stop()
            if code:
                print(vehicle.describe())
            vehicle.cleanup()
    if code:
        print("check_mavsdk.py: FAILED", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
