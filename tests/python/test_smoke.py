"""Ground-station smoke tests with pymavlink against `autopilot sitl` (PX4 conventions).

Take-off altitude (MAV_CMD_NAV_TAKEOFF param7): we assume PX4's semantics, which
QGroundControl and MAVSDK rely on: param7 is an altitude AMSL in metres (so "1 m up"
is HOME_POSITION.altitude + 1.0), and NaN means "MIS_TAKEOFF_ALT above home".
param4 (yaw) and param5/6 (lat/lon) are NaN: keep the current heading and position.
The local frame (LOCAL_POSITION_NED) is PX4's: origin at the start point on the floor,
z down, so a hover 1 m above home reads z = home.z - 1.0 (home.z ~ 0).

Tests marked `gcs` need the ground-station interface (commands, telemetry, params);
until the vehicle has it they fail (never skipped): `pytest -m "not gcs"` runs the rest.
"""

import math

import pytest

from vehicle import NAN, VehicleError, mavlink, mavutil, result_name

HOVER_TOL_M = 0.05
HOVER_HOLD_S = 3.0  # of vehicle time (LOCAL_POSITION_NED.time_boot_ms)


def test_heartbeat(vehicle):
    hbs = [vehicle.wait_msg("HEARTBEAT", timeout=5) for _ in range(3)]
    for hb in hbs:
        assert hb.get_srcSystem() == vehicle.sysid and hb.get_srcComponent() == 1  # 1 + instance
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "armed at boot"
        assert hb.system_status in (mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE)
        assert hb.mavlink_version == 3
    mode = mavutil.mode_string_v10(hbs[-1])
    assert mode in mavutil.px4_map, f"pymavlink decodes custom_mode {hbs[-1].custom_mode:#x} as {mode!r}"
    # pymavlink's own bookkeeping agrees (what MAVProxy shows in its prompt).
    assert vehicle.master.flightmode == mode
    assert vehicle.master.mode_mapping() is mavutil.px4_map


def _arm(v):
    result = v.arm(True)
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"ARM: {result_name(result)}"
    v.wait_armed(True, timeout=5)
    # Still on the floor: PX4's local origin is the start point, and the vehicle knows it has not flown.
    z = v.local_position()[2]
    assert abs(z) < 0.1, f"on the floor the local z should be ~0 (PX4: origin at the start point), got {z:.3f}"
    state = v.landed_state()
    assert state == mavlink.MAV_LANDED_STATE_ON_GROUND, f"landed_state after arming, before take-off: {state}"


def _hover(v, target_z):
    """Reach target_z (|vz| small), then stay within HOVER_TOL_M for HOVER_HOLD_S of vehicle time."""
    first = v.wait_msg(
        "LOCAL_POSITION_NED",
        lambda m: abs(m.z - target_z) < HOVER_TOL_M and abs(m.vz) < 0.1,
        timeout=40,
        what=f"LOCAL_POSITION_NED z within {HOVER_TOL_M} m of {target_z:.3f} and |vz| < 0.1",
    )
    t0 = first.time_boot_ms
    samples = [first]
    while samples[-1].time_boot_ms - t0 < HOVER_HOLD_S * 1000:
        samples.append(v.wait_msg("LOCAL_POSITION_NED", timeout=5))
    worst = max(samples, key=lambda m: abs(m.z - target_z))
    assert len(samples) >= 3 * HOVER_HOLD_S, f"only {len(samples)} LOCAL_POSITION_NED in {HOVER_HOLD_S} s"
    assert abs(worst.z - target_z) < HOVER_TOL_M, (
        f"hover: z = {worst.z:.3f} at t = {worst.time_boot_ms / 1000:.2f} s, "
        f"target {target_z:.3f} +- {HOVER_TOL_M}"
    )
    for m in samples:
        assert math.hypot(m.x - first.x, m.y - first.y) < 0.1, f"drifted to ({m.x:.3f}, {m.y:.3f})"
    state = v.landed_state()
    assert state == mavlink.MAV_LANDED_STATE_IN_AIR, f"landed_state while hovering: {state}"
    return samples


def _land(v):
    result = v.command_long(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"NAV_LAND: {result_name(result)}"
    v.wait_mode("LAND", timeout=5)
    v.wait_landed_state(mavlink.MAV_LANDED_STATE_ON_GROUND, timeout=60)
    v.wait_armed(False, timeout=30)  # PX4 disarms by itself after landing


def _takeoff(v, param7):
    result = v.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, param7)
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"NAV_TAKEOFF(param7={param7}): {result_name(result)}"
    v.wait_mode({"TAKEOFF", "LOITER"}, timeout=5)


@pytest.mark.gcs
def test_arm_takeoff_amsl_hover_land(vehicle):
    v = vehicle
    _arm(v)
    home = v.home_position()
    home_amsl = home.altitude / 1000.0
    _takeoff(v, home_amsl + 1.0)
    _hover(v, home.z - 1.0)
    g = v.wait_msg("GLOBAL_POSITION_INT", timeout=5)
    assert abs(g.relative_alt - 1000) < 1000 * HOVER_TOL_M + 10, f"relative_alt {g.relative_alt} mm"
    assert abs(g.alt - (home.altitude + 1000)) < 1000 * HOVER_TOL_M + 10, f"alt {g.alt} mm, home {home.altitude} mm"
    _land(v)


@pytest.mark.gcs
def test_takeoff_nan_uses_mis_takeoff_alt(vehicle):
    v = vehicle
    alt = v.param_get("MIS_TAKEOFF_ALT")
    assert alt == pytest.approx(1.0), "MIS_TAKEOFF_ALT default (docs/parameters.md)"
    _arm(v)
    home = v.home_position()
    _takeoff(v, NAN)
    _hover(v, home.z - alt)
    _land(v)


@pytest.mark.gcs
def test_set_mode_px4_mapping(vehicle):
    """DO_SET_MODE as pymavlink's set_mode_px4 sends it, on the ground: a mode the vehicle
    can hold on the ground is accepted and shows in the heartbeat."""
    v = vehicle
    result = v.set_mode("POSCTL")
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"POSCTL: {result_name(result)}"
    assert v.flightmode() == "POSCTL"


def test_vehicle_error_reports_exit(tmp_path):
    """The helper itself: a vehicle that exits at once fails with its stderr, not a hang."""
    from vehicle import Vehicle

    v = Vehicle(extra_args=("--controller", "no-such-controller"), log_root=str(tmp_path), connect_timeout=15)
    with pytest.raises(VehicleError, match="exited"):
        v.start()
    assert "no-such-controller" in v.stderr()
    v.stop()
