"""Section V (experimental implementation), Table 6, flown through the ground-station interface.

The paper's lab experiment, as a ground station would fly it against `autopilot sitl` (the
default simulation: the "actual" model (28)-(29) and the Table 3 sensor noise), once with
LARS (the default) and once with RGTC selected by PARAM_SET CTRL_TYPE = 1 while disarmed
(the set is refused while armed: checked too).

Table 6 (world frame, m):       LARS                      RGTC
    (i)  set-point              (0.4, 0, 0.5)             (0.4, 0, 0.75)
    (ii) circle, 1 rad/s        (0.4 + cos t, sin t, 0.5) (0.4 + cos t, sin t, 0.75)
RGTC's z_d is 0.75 m in the paper ("the steady state error for RGTC requires us to command a
higher height for sufficient ground clearance"); we fly each controller at its column's z_d.

Timeline (section V and V-B; the paper's times for LARS in brackets):
 1. take off to z_d ("the Qball lifts off from the initial position at the desired height
    z_d"): NAV_TAKEOFF with param7 = home AMSL + z_d; hover until settled;
 2. "once the height has settled, the robot is commanded to the point (0.4, 0, z_d)" [31 s]:
    DO_REPOSITION as COMMAND_INT in MAV_FRAME_LOCAL_NED (x, y = metres * 1e4, z = -z_d);
    settle, then the steady mean error e = desired - actual from LOCAL_POSITION_NED over
    STAT_WINDOW_S of simulation time (Table 4's statistic, on the estimate: what a ground
    station sees);
 3. "the command is then switched to the circular trajectory" [49 s]: OFFBOARD, with
    SET_POSITION_TARGET_LOCAL_NED at 50 Hz of simulation time carrying the analytic circle's
    position, velocity and acceleration. The switch is a step, as in the lab ("the step
    command results in the error shooting up"): at t = 0 the circle is at (1.4, 0), 1 m from
    the hover point. CIRCLE_TURNS periods; the first SKIP_TURNS are the step's transient, the
    flown circle's centre is the time mean of the position over the remaining whole periods;
 4. "at t = 105 s the desired trajectory is switched to a set-point along the tangent to the
    circle at that instant" [105 s]. Our reading: the set-point is a fixed point ON the
    tangent line at the switching instant, ahead of the current circle point in the
    direction of motion, p(t_s) + TANGENT_LEAD_S * v(t_s), i.e. where the vehicle would be
    TANGENT_LEAD_S later had it gone straight on. The paper gives no distance; we take the
    same authors' rule for leaving a moving trajectory for a fixed point, Appendix B's
    landing point "predicted ... based on" the position and velocity, with its 0.5 s
    (QB_SET_LAND prediction_s default): 0.5 m ahead at the circle's 1 m/s. The reference
    stops there, position only (no feed-forward), held TANGENT_HOLD_S [10 s];
 5. "at t = 115 s the Qball is commanded to return to (0.4, 0, 0.5), resulting in a jump in
    errors due to the step command ... the height error does not increase, as expected due to
    the LARS control design" [115 s]. From our tangent point (1.4, 0.5, z_d) that step is
    (-1, -0.5) m, flown here as a step of the streamed set-point (LARS used to flip on it:
    its tilt command is now slewed, LARS_TILT_RATE, docs/model.md); test_table6_return_step
    flies the same step from a hover and bounds its tilt;
 6. land: NAV_LAND, wait for ON_GROUND and the disarm.

Frames: set-points are stated in the world frame (x North, y West, z Up) and go through
vehicle.world_to_ned; LOCAL_POSITION_NED comes back through ned_to_world (the only place).

Speed: TABLE6_SPEED (default 1, real time). The stream is clocked by the vehicle's own
telemetry (vehicle.py), so it is 50 Hz of simulation time at any speed; real time keeps the
margins to the 0.5 s off-board loss timeout wide on a loaded 2-core machine.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from vehicle import NAN, Setpoint, Vehicle, VehicleError, mavlink, result_name, time_mean, world_to_ned

SPEED = os.environ.get("TABLE6_SPEED", "1")
ARTIFACTS = Path(__file__).resolve().parents[2] / "target" / "artifacts" / "table6"

CENTRE_XY = (0.4, 0.0)
RADIUS_M = 1.0
OMEGA = 1.0  # rad/s
PERIOD_S = 2 * math.pi / OMEGA
CIRCLE_TURNS = 5
SKIP_TURNS = 2
STAT_WINDOW_S = 20.0
STREAM_HZ = 50.0
TANGENT_LEAD_S = 0.5
TANGENT_HOLD_S = 10.0

# Bounds (justified in the test docstrings).
LARS_SETPOINT_MEAN_M = 0.010
LARS_CENTRE_M = 0.005
STEP_MAX_TILT_DEG = 45.0  # the controllers limit the commanded tilt to 35 deg (LARS_TILT_MAX)
RGTC_OFFSET_MIN_M = 0.02


@dataclass
class Table6Run:
    controller: str
    z_d: float
    setpoint_mean_e: np.ndarray = None  # world, e = desired - actual, m
    setpoint_std_e: np.ndarray = None
    setpoint_samples: int = 0
    circle_centre: np.ndarray = None  # world, m
    circle_mean_e: np.ndarray = None
    circle_std_e: np.ndarray = None
    circle_radius_rms_m: float = 0.0
    tangent_point: tuple = ()
    return_max_height_err_m: float = 0.0
    stream_max_gap_ms: int = 0
    setpoint_lag_ms: tuple = (0.0, 0.0)  # (mean, max) of the flown reference behind the circle
    phases: dict = field(default_factory=dict)  # phase -> simulation time, s

    def summary(self) -> dict:
        f = lambda a: [round(float(x), 5) for x in a]  # noqa: E731
        return {
            "controller": self.controller,
            "z_d": self.z_d,
            "setpoint_mean_e_m": f(self.setpoint_mean_e),
            "setpoint_std_e_m": f(self.setpoint_std_e),
            "setpoint_samples": self.setpoint_samples,
            "circle_centre_m": f(self.circle_centre),
            "circle_mean_e_m": f(self.circle_mean_e),
            "circle_std_e_m": f(self.circle_std_e),
            "circle_radius_rms_err_m": round(self.circle_radius_rms_m, 5),
            "tangent_point_m": f(self.tangent_point),
            "return_max_height_err_m": round(self.return_max_height_err_m, 5),
            "stream_max_gap_ms": self.stream_max_gap_ms,
            "setpoint_lag_ms_mean_max": [round(x, 1) for x in self.setpoint_lag_ms],
            "phases_s": {k: round(v, 2) for k, v in self.phases.items()},
        }


def circle(t: float, z_d: float) -> Setpoint:
    """Table 6 (ii) at circle time t (world frame) with its analytic derivatives."""
    c, s = math.cos(OMEGA * t), math.sin(OMEGA * t)
    r, w = RADIUS_M, OMEGA
    return Setpoint(
        pos=(CENTRE_XY[0] + r * c, CENTRE_XY[1] + r * s, z_d),
        vel=(-r * w * s, r * w * c, 0.0),
        acc=(-r * w * w * c, -r * w * w * s, 0.0),
        yaw=0.0,
    )


def circle_pos(t, z_d: float):
    t = np.asarray(t)
    return np.stack(
        [CENTRE_XY[0] + RADIUS_M * np.cos(OMEGA * t), CENTRE_XY[1] + RADIUS_M * np.sin(OMEGA * t), np.full_like(t, z_d)],
        axis=1,
    )


def fly_table6(v: Vehicle, controller: str, z_d: float) -> Table6Run:
    run = Table6Run(controller, z_d)
    ctrl_type = {"lars": 0, "rgtc": 1}[controller]
    # RGTC hovers off its set-point: |Table 4 offset| with noise ~0.17 m at the paper's rates.
    hover_tol = 0.05 if controller == "lars" else 0.25

    # Telemetry for the statistics and the stream's clock (simulation time).
    v.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, STREAM_HZ)
    v.set_message_interval(mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 10.0)

    # The controller, chosen while disarmed.
    if ctrl_type != 0:
        echoed = v.set_parameter("CTRL_TYPE", ctrl_type)
        assert echoed == ctrl_type, f"PARAM_SET CTRL_TYPE={ctrl_type} while disarmed echoed {echoed}"
    assert v.get_parameter("CTRL_TYPE") == ctrl_type

    # 1. Arm and take off to z_d.
    v.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    v.wait_armed(True, timeout=5)
    echoed = v.set_parameter("CTRL_TYPE", 1 - ctrl_type)
    assert echoed == ctrl_type, f"CTRL_TYPE must be refused while armed (docs/mavlink.md); echoed {echoed}"
    if not any("CTRL_TYPE" in txt for _, _, txt in v.statustexts):
        v.wait_until(
            "STATUSTEXT",
            lambda m: "CTRL_TYPE" in m.text,
            timeout=3,
            what="a STATUSTEXT naming CTRL_TYPE (the refused set)",
            describe=lambda m: repr(m.text),
        )
    home = v.home_position()
    v.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, home.altitude / 1000.0 + z_d)
    run.phases["takeoff"] = v.sim_time_s
    v.wait_mode("LOITER", timeout=30)
    v.wait_position(world_to_ned((0.0, 0.0, z_d)), hover_tol, timeout_s=20, hold_s=2.0)

    # 2. The set-point (0.4, 0, z_d) by DO_REPOSITION (COMMAND_INT, MAV_FRAME_LOCAL_NED).
    sp = (CENTRE_XY[0], CENTRE_XY[1], z_d)
    n, e, d = world_to_ned(sp)
    result = v.command_int(
        mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_LOCAL_NED, -1, 1, 0, NAN, round(n * 1e4), round(e * 1e4), d
    )
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"DO_REPOSITION: {result_name(result)}"
    run.phases["setpoint"] = v.sim_time_s
    v.wait_mode("LOITER", timeout=5)
    v.wait_position(world_to_ned(sp), hover_tol, timeout_s=20, hold_s=5.0)
    c = v.collect_for(STAT_WINDOW_S)
    t, p = c.positions_world()
    run.setpoint_samples = len(t)
    assert len(t) >= 0.9 * STAT_WINDOW_S * STREAM_HZ, f"only {len(t)} LOCAL_POSITION_NED in {STAT_WINDOW_S} s"
    err = np.array(sp) - p
    run.setpoint_mean_e = err.mean(axis=0)
    run.setpoint_std_e = err.std(axis=0)
    tt, tgt = c.targets_world()
    assert len(tt) > 0 and np.abs(tgt - np.array(sp)).max() < 1e-3, (
        f"POSITION_TARGET_LOCAL_NED is not the commanded set-point {sp}: {tgt[-1] if len(tgt) else 'none'}"
    )

    # 3. OFFBOARD: a stream first (PX4: >= 2 Hz before the switch), then the circle.
    v.start_stream(lambda _t: Setpoint(pos=sp, yaw=0.0), STREAM_HZ)
    v.wait_sim(1.0)
    result = v.set_mode("OFFBOARD")
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"OFFBOARD: {result_name(result)}"
    t0 = (v.sim_ms + 100) / 1000.0  # circle time 0, on the sim clock
    t_end = t0 + CIRCLE_TURNS * PERIOD_S
    v.start_stream(lambda ts: Setpoint(pos=sp, yaw=0.0) if ts < t0 else circle(min(ts, t_end) - t0, z_d), STREAM_HZ)
    run.phases["circle"] = t0
    with v.collect(("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED")) as c:
        v.wait_until(
            "LOCAL_POSITION_NED",
            lambda m: m.time_boot_ms / 1000.0 >= t_end,
            timeout=t_end - v.sim_time_s + 5,
            what=f"the end of {CIRCLE_TURNS} turns at t = {t_end:.2f} s",
            describe=lambda m: f"t = {m.time_boot_ms / 1000:.2f} s",
        )
    assert v.flightmode() == "OFFBOARD", f"left OFFBOARD during the circle: {v.flightmode()}; {list(v.statustexts)[-3:]}"
    w0, w1 = t0 + SKIP_TURNS * PERIOD_S, t_end
    t, p = c.positions_world()
    inwin = (t >= w0) & (t <= w1)
    assert inwin.sum() >= 0.9 * (w1 - w0) * STREAM_HZ, f"only {inwin.sum()} samples over the circle window"
    run.circle_centre = time_mean(t, p, w0, w1)
    desired = circle_pos(t - t0, z_d)
    run.circle_mean_e = time_mean(t, desired - p, w0, w1)
    run.circle_std_e = (desired - p)[inwin].std(axis=0)
    radius = np.hypot(p[inwin, 0] - CENTRE_XY[0], p[inwin, 1] - CENTRE_XY[1])
    run.circle_radius_rms_m = float(np.sqrt(np.mean((radius - RADIUS_M) ** 2)))
    # How late the flown reference is, in simulation time: the phase of the echoed target
    # against the circle's at the echo's time. The 50 Hz stream's hold gives 0-20 ms; more
    # means set-points reached the vehicle late (a host stall, then the simulator's catch-up).
    tt, tgt = c.targets_world(t0 + 0.5, t_end)
    theta = np.arctan2(tgt[:, 1] - CENTRE_XY[1], tgt[:, 0] - CENTRE_XY[0])
    lag = np.angle(np.exp(1j * (OMEGA * (tt - t0) - theta))) / OMEGA
    run.setpoint_lag_ms = (float(1000 * lag.mean()), float(1000 * lag.max())) if len(lag) else (NAN, NAN)

    # 4. The tangent set-point: p(t_s) + TANGENT_LEAD_S * v(t_s), position only.
    ts = t_end - t0
    at = circle(ts, z_d)
    tangent = tuple(at.pos[k] + TANGENT_LEAD_S * at.vel[k] for k in range(3))
    run.tangent_point = tangent
    v.start_stream(lambda _t: Setpoint(pos=tangent, yaw=0.0), STREAM_HZ)
    run.phases["tangent"] = v.sim_time_s
    v.wait_sim(TANGENT_HOLD_S - 3.0)
    v.wait_position(world_to_ned(tangent), hover_tol, timeout_s=3.0, hold_s=2.0)

    # 5. Return to (0.4, 0, z_d) as the paper did: the set-point steps back, a (-1, -0.5) m
    #    step from the tangent point, still in OFFBOARD (test_table6_return_step flies the
    #    same step from a hover and bounds its tilt).
    v.start_stream(lambda _t: Setpoint(pos=sp, yaw=0.0), STREAM_HZ)
    run.phases["return"] = v.sim_time_s
    with v.collect(("LOCAL_POSITION_NED",)) as c:
        v.wait_position(world_to_ned(sp), hover_tol, timeout_s=20, hold_s=3.0)
    _, p = c.positions_world()
    run.return_max_height_err_m = float(np.abs(p[:, 2] - z_d).max())

    # 6. Land where it is (NAV_LAND leaves OFFBOARD; then the stream stops).
    v.command_ok(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
    run.phases["land"] = v.sim_time_s
    v.wait_mode("LAND", timeout=5)
    stream = v.stop_stream()
    run.stream_max_gap_ms = stream.max_gap_ms
    v.wait_landed(timeout=60)
    run.phases["landed"] = v.sim_time_s
    assert not any(sev <= mavlink.MAV_SEVERITY_CRITICAL for _, sev, _ in v.statustexts), (
        f"a CRITICAL STATUSTEXT (off-board loss?) during the flight: {list(v.statustexts)}"
    )
    return run


def save_figures(request, name: str, figures: dict) -> None:
    """Figures as a test property, on stdout (pytest -s) and in target/artifacts/table6/NAME.json."""
    request.node.user_properties.append((name, json.dumps(figures)))
    print(f"\n{name} {json.dumps(figures)}")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / f"{name}.json").write_text(json.dumps(figures, indent=1) + "\n")


def _report(request, run: Table6Run) -> None:
    save_figures(request, f"table6-{run.controller}", run.summary())


@pytest.mark.gcs
@pytest.mark.wall_limit(400)
def test_table6_lars(vehicles, request):
    """LARS, Table 6's LARS column (z_d = 0.5 m).

    Set-point: |mean e| < 1 cm per axis over 20 s. docs/reproduction.md, task S with noise
    (in-process, truth, 90 s window): mean about 1e-3 m per axis, sigma about 7.5 mm. Over a
    20 s window the mean's sampling error, sigma * sqrt(tau_c / T) (0.7 mm at 90 s), grows to
    about 1.5 mm; LOCAL_POSITION_NED is the estimate, whose error against the truth has zero
    mean at rest (Table 3 noise is zero-mean). 1 cm is mean + > 5 sampling sigmas, and still
    several times below RGTC's offsets (6-13 cm), so it separates the controllers.

    Circle: the flown centre (time mean over the last 3 whole periods) within 5 mm of
    (0.4, 0) per axis, and the height's mean error within 5 mm. In-process without noise the
    mean error over whole periods is about 1e-6 m (a concentric circle), with noise about
    1.2 mm (reproduction.md task C). Over 3 periods (18.8 s) the noise leaves about 1.5 mm of
    sampling error of the mean; the 50 Hz off-board stream holds each set-point 20 ms (a
    staircase of points on the circle, whose time mean over whole periods is the centre).
    5 mm is the 1.2 mm + about 2.5 sampling sigmas.
    """
    v = vehicles(speed=SPEED)
    run = fly_table6(v, "lars", 0.5)
    _report(request, run)
    for k, axis in enumerate("xyz"):
        assert abs(run.setpoint_mean_e[k]) < LARS_SETPOINT_MEAN_M, (
            f"LARS set-point mean e_{axis} = {run.setpoint_mean_e[k]:.4f} m, bound {LARS_SETPOINT_MEAN_M} m"
        )
    centre_err = run.circle_centre - np.array([CENTRE_XY[0], CENTRE_XY[1], run.z_d])
    for k, axis in enumerate("xyz"):
        assert abs(centre_err[k]) < LARS_CENTRE_M, (
            f"LARS circle centre {axis} = {run.circle_centre[k]:.4f} m, off by {centre_err[k]:.4f} m, bound {LARS_CENTRE_M} m "
            f"(the flown reference lagged the circle by {run.setpoint_lag_ms[1]:.0f} ms at most: > 20 ms means the host "
            f"stalled the simulation)"
        )


@pytest.mark.gcs
@pytest.mark.wall_limit(400)
def test_table6_rgtc(vehicles, request):
    """RGTC (CTRL_TYPE = 1, set while disarmed), Table 6's RGTC column (z_d = 0.75 m).

    The paper's finding (Tables 4 and 5, Figures 10-12): RGTC's steady errors keep a
    non-zero mean, and its circle "has a shifted center ... in the negative y direction".
    In-process (reproduction.md) RGTC's task-S offsets are (0.067, 0.030, 0.072) m without
    noise and (0.099, 0.049, 0.132) m with it; task C (0.073, 0.033, 0.075) / (0.103, 0.050,
    0.134) m. Asserted: the set-point's |mean e| > 2 cm on at least one axis, and the
    circle's centre off (0.4, 0, z_d) by > 2 cm on at least one axis, while LARS's stay
    under 1 cm and 5 mm (test_table6_lars): 2 cm is a clear margin from both (3x below
    RGTC's smallest axis offset, 2x above LARS's bound). The y shift's sign is the paper's
    (centre y < 0: e_y = desired - actual > 0).
    """
    v = vehicles(speed=SPEED)
    run = fly_table6(v, "rgtc", 0.75)
    _report(request, run)
    assert np.abs(run.setpoint_mean_e).max() > RGTC_OFFSET_MIN_M, (
        f"RGTC's set-point mean error {run.setpoint_mean_e} m should stay off zero by > {RGTC_OFFSET_MIN_M} m on some axis"
    )
    centre_err = run.circle_centre - np.array([CENTRE_XY[0], CENTRE_XY[1], run.z_d])
    assert np.abs(centre_err).max() > RGTC_OFFSET_MIN_M, (
        f"RGTC's circle centre {run.circle_centre} m should be off (0.4, 0, z_d) by > {RGTC_OFFSET_MIN_M} m on some axis"
    )
    assert run.circle_centre[1] < 0, f"the paper's shift is towards negative y; centre y = {run.circle_centre[1]:.4f} m"


@pytest.mark.gcs
@pytest.mark.wall_limit(300)
@pytest.mark.parametrize(
    "controller,z_d",
    [
        ("lars", 0.5),
        ("rgtc", 0.75),
    ],
)
def test_table6_return_step(vehicles, request, controller, z_d):
    """Section V-B, t = 115 s, as the paper flew it: the set-point steps from the tangent point
    (1.4, 0.5, z_d) (test_table6_*: the point 0.5 s ahead on the tangent after 5 turns) back to
    (0.4, 0, z_d), a (-1, -0.5) m step in OFFBOARD, position only.

    Asserted: the vehicle stays upright (largest tilt from ATTITUDE <= 45 deg: the commanded
    tilt is limited to 35 deg, the margin is the attitude loop's overshoot) and settles at the
    set-point (within the hover tolerance for 3 s, within 15 s). The paper's "the height error
    does not increase" is reported (max |z - z_hover| during the step), not asserted: with the
    actual model's hover loading rotors 1-2 at ~4.8 N of 6 N, a 1 m step saturates them and the
    height dips (about 10 cm on a +x step of 1 m that LARS flies well).
    """
    v = vehicles(speed=SPEED)
    hover_tol = 0.05 if controller == "lars" else 0.25
    v.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, STREAM_HZ)
    if controller == "rgtc":
        assert v.set_parameter("CTRL_TYPE", 1) == 1
    v.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home = v.home_position()
    v.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, home.altitude / 1000.0 + z_d)
    v.wait_mode("LOITER", timeout=30)
    v.wait_position(world_to_ned((0.0, 0.0, z_d)), hover_tol, timeout_s=20, hold_s=2.0)
    tangent = (CENTRE_XY[0] + RADIUS_M, CENTRE_XY[1] + TANGENT_LEAD_S * OMEGA * RADIUS_M, z_d)
    n, e, d = world_to_ned(tangent)
    result = v.command_int(
        mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_LOCAL_NED, -1, 1, 0, NAN, round(n * 1e4), round(e * 1e4), d
    )
    assert result == mavlink.MAV_RESULT_ACCEPTED, f"DO_REPOSITION: {result_name(result)}"
    v.wait_position(world_to_ned(tangent), hover_tol, timeout_s=20, hold_s=3.0)
    hover_z = float(np.mean(v.collect_for(2.0).positions_world()[1][:, 2]))
    v.start_stream(lambda _t: Setpoint(pos=tangent, yaw=0.0), STREAM_HZ)
    v.wait_sim(1.0)
    assert v.set_mode("OFFBOARD") == mavlink.MAV_RESULT_ACCEPTED
    v.wait_sim(2.0)
    sp = (CENTRE_XY[0], CENTRE_XY[1], z_d)
    v.start_stream(lambda _t: Setpoint(pos=sp, yaw=0.0), STREAM_HZ)
    settled = None
    with v.collect(("LOCAL_POSITION_NED", "ATTITUDE")) as c:
        try:
            v.wait_position(world_to_ned(sp), hover_tol, timeout_s=15, hold_s=3.0)
        except VehicleError as err:
            settled = err
    _, att = c.series("ATTITUDE", ("roll", "pitch"))
    tilt = np.degrees(np.arccos(np.clip(np.cos(att[:, 0]) * np.cos(att[:, 1]), -1, 1)))
    _, p = c.positions_world()
    figures = {
        "controller": controller,
        "max_tilt_deg": round(float(tilt.max()), 1),
        "hover_z_m": round(hover_z, 4),
        "min_z_m": round(float(p[:, 2].min()), 4),
        "max_height_dip_m": round(float(np.abs(p[:, 2] - hover_z).max()), 4),
    }
    save_figures(request, f"return-step-{controller}", figures)
    assert tilt.max() <= STEP_MAX_TILT_DEG, (
        f"{controller}: tilt reached {tilt.max():.0f} deg on the (-1, -0.5) m step (limit 35 deg); "
        f"lowest z {p[:, 2].min():.3f} m; last STATUSTEXTs {list(v.statustexts)[-3:]}"
    )
    if settled is not None:
        raise settled
    v.command_ok(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
    v.stop_stream()
    v.wait_landed(timeout=60)
