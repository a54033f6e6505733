"""The Appendix B flights of Satici, Poonawala & Spong (2013) through a ground station.

Appendix B: (i) a horizontal circle with a sinusoidal height command whose frequency is
doubled during the flight, (ii) a vertical circle, (iii) a 3-D Lissajous curve; each in
three phases (take-off and transfer to the start at the same height; tracking; landing at
the point predicted from position and velocity at the end of tracking, height lowered in
steps). Shapes: mission/missions/appendix-b-*.toml (the paper gives no numbers).

Each shape flies twice:
(a) test_mission_*: uploaded with the MAVLink mission protocol (the items of `autopilot
    mission-items`), AUTO.MISSION, arm; simulated at MISSION_SPEED x real time.
(b) test_offboard_*: NAV_TAKEOFF to the file's height, then SET_POSITION_TARGET_LOCAL_NED
    at 50 Hz, real time (--speed 1; the stream on the vehicle's clock, AB_STREAM_CLOCK),
    every row of `autopilot reference` with its feed-forward (velocity, acceleration, yaw,
    yaw rate), the first row streamed PRESTREAM_S before OFFBOARD; then AUTO.LAND.
And the Lissajous once more by mission with RGTC (CTRL_TYPE = 1 before arming): the paper's
persistent offset of the comparison controller (test_mission_rgtc_lissajous).

What is checked, with the bounds' reasons next to them below: the phases in order; the
tracking error during Track (telemetry and log); the touchdown against the predicted
landing point; landed and disarmed at the end; no failsafe text; no NaN in any field of
any received message; the client kept up (no MAVLink sequence gaps). All checks run and a
failure lists every one that failed (appendix_b.Checks).

Figures (tools/plot_flight.py) and each flight's measured figures (summary.json) go to
ARTIFACTS_DIR (default target/artifacts/appendix-b/), one folder per flight.
Env: AB_MISSION_SPEED (default 8), AB_STREAM_CLOCK (vehicle | wall, default vehicle), ARTIFACTS_DIR.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from appendix_b import (
    MISSIONS,
    REPO,
    Checks,
    MessageLog,
    Reference,
    Streamer,
    do_set_mode,
    leg_items,
    log_dir_of,
    log_reference_errors,
    mission_file,
    mission_items,
    paired_target_position,
    plot_flight,
    reference_errors,
    rms_max,
    row_timing,
    set_interval,
    set_intervals_together,
    stall_windows,
    outside,
    upload_mission,
    wait_for,
)
from vehicle import NAN, Vehicle, mavlink, result_name

SHAPES = ["horizontal-circle", "vertical-circle", "lissajous"]

MISSION_SPEED = os.environ.get("AB_MISSION_SPEED", "8")
# The off-board stream's clock (appendix_b.Streamer): "vehicle" (50 Hz of the vehicle's
# simulation time, at --speed 1 real time) or "wall" (time.monotonic(), as a script flying
# a real vehicle). On a host that stalls, sitl's simulation time falls behind the wall
# clock (it drops the backlog rather than bursting), so a wall-clock stream runs ahead of
# the vehicle: 4-9 % on the machine these bounds come from, which doubles the error.
STREAM_CLOCK = os.environ.get("AB_STREAM_CLOCK", "vehicle")
ARTIFACTS = Path(os.environ.get("ARTIFACTS_DIR") or REPO / "target" / "artifacts" / "appendix-b")

# ---- bounds -------------------------------------------------------------------------------
#
# Reference figures: `autopilot fly FILE --json` (the same two processes, no ground station,
# set-points from the mission file in f64, LARS, Table 3 noise, seed 1): Track RMS / max of
# |set-point - truth| = 1.98 / 3.91 cm (horizontal circle), 1.37 / 2.85 cm (vertical circle),
# 1.42 / 2.64 cm (Lissajous); touchdown 0.84 / 0.31 / 0.80 cm from the predicted point.
#
# (a) Mission upload: the same plan through the items (f32 parameters), so the same flight
# up to rounding; the bounds are the worst fly figure x 1.5 (margin for the f32 items and
# the estimate's noise in the telemetry version), the same for all shapes.
MISSION_TRACK_RMS_M = 0.03
MISSION_TRACK_MAX_M = 0.06
# (b) Off-board stream: the vehicle holds each 50 Hz set-point for 20 ms (zero-order hold,
# as PX4 does; velocity and acceleration are feed-forward, not extrapolated), so the flown
# set-point lags the continuous reference by 0-20 ms: up to v_max x 20 ms = 1.6 cm on the
# Lissajous (|v| <= 0.82 m/s), 10 ms x v on average. Against the continuous reference the
# error is the fly figure plus that lag; bounds: RMS 1.5 x (worst fly RMS + 10 ms x v_max),
# max 1.5 x (worst fly max + 20 ms x v_max), rounded up.
STREAM_TRACK_RMS_M = 0.045
STREAM_TRACK_MAX_M = 0.085
# (The held set-point against truth, from the log, is reported but not bounded: a stream
# thread woken 100 ms late holds a set-point 8 cm behind a vehicle that flies on with the
# feed-forward, so it measures the script's pace more than the tracking.)
# RGTC (test_mission_rgtc_lissajous), from `autopilot fly ... --controller rgtc --json`:
# Track RMS / max 16.98 / 19.46 cm, mean error (9.4, 5.1, 13.1) cm (the paper's Table 4 RGTC
# circle: (7.9, 3.4, 7.5) cm), touchdown 10.4 cm from the landing point. Bounds: a mean of
# at least 5 cm (the persistent offset; LARS's is < 0.3 cm), RMS and max x 1.5, touchdown
# within 15 cm.
RGTC_MIN_MEAN_M = 0.05
RGTC_TRACK_RMS_M = 0.25
RGTC_TRACK_MAX_M = 0.30
RGTC_LANDING_TOL_M = 0.15
# Touchdown within 5 cm of the predicted landing point (the requirement; fly: < 1 cm).
LANDING_TOL_M = 0.05
# The vehicle's landing set-point must be p_xy + v_xy * prediction_s of its estimate at the
# end of tracking (docs/mission.md): computed here from autopilot.csv's est_* at the first
# landing tick, so only float rounding separates them.
PREDICTION_TOL_M = 1e-6
# Mission phase events (MISSION_ITEM_REACHED) against the log's phase changes: the event is
# sent at the tick of the change and tagged here with the newest time_boot_ms seen (50 Hz
# streams), so within 2 stream periods.
EVENT_TIME_TOL_S = 0.05
# The stream's pace is the script's, not the vehicle's. On a loaded machine this process
# is descheduled for up to ~250 ms now and then (measured here with other builds running:
# 10 % of 50 Hz wake-ups > 20 ms late), and while it is, the vehicle gets no row; it then
# serves the newest row due and skips the stale ones (Streamer). The tracking bounds above
# hold the whole Track window, stalls included; the figures outside the stalls (each gap
# > 60 ms between rows at the vehicle and the 0.5 s after it, appendix_b.stall_windows) are
# reported beside. These only catch a run that was no real-time stream any more: >= 90 % of
# the rows sent seen as the vehicle's set-point (each is it for ~10 control ticks, echoed
# every tick; two sent in one tick after a stall count once), <= 25 % skipped (idle
# machine: none), no gap at the vehicle reaching COM_OF_LOSS_T (0.5 s: the off-board loss
# failsafe never began), and the rows at the vehicle on the stream's grid (clock ratio 1 +-
# 1 %; with AB_STREAM_CLOCK=wall this is what a host stall breaks, as sitl's simulation
# time then falls behind the wall clock).
STALL_GAP_MS = 60.0
STALL_SETTLE_S = 0.5
STREAM_MIN_SEEN = 0.90
STREAM_MAX_SKIPPED = 0.25
STREAM_MAX_GAP_MS = 500.0
PRESTREAM_S = 1.2  # >= 1 s before OFFBOARD (the requirement)


# ---- fixtures -----------------------------------------------------------------------------


@pytest.fixture
def make_vehicle(request, tmp_path):
    """Vehicle(speed) started with its logs under tmp_path; stopped after the test."""
    made = []

    def make(speed):
        v = Vehicle(speed=speed, log_root=str(tmp_path / "logs"))
        made.append(v)
        request.node._vehicle = v  # conftest adds its report to a failure
        v.start()
        return v

    yield make
    for v in made:
        v.stop()


def artifacts_dir(name: str) -> Path:
    d = ARTIFACTS / name
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    return d


def finish(v: Vehicle, log: MessageLog) -> Path:
    """Stop the vehicle (its logs are flushed on exit) and return the log folder."""
    log.close()
    logdir = log_dir_of(v)
    v.stop()
    assert (logdir / "autopilot.csv").is_file(), f"no autopilot.csv in {logdir}"
    return logdir


def common_checks(c: Checks, log: MessageLog, land: dict | None, flight, landing: bool = True) -> None:
    """Landing, landed/disarmed, failsafe, NaN and link checks shared by (a) and (b)."""
    if landing and c.check(land is not None and land["touchdown_m"] is not None, "a landing with motors-off in the log"):
        c.check(
            land["vehicle_vs_predicted_m"] <= PREDICTION_TOL_M,
            f"landing point = est p_xy + v_xy*0.5 s at the end of tracking: vehicle "
            f"{land['vehicle_point_m']}, predicted {land['predicted_m']} "
            f"({land['vehicle_vs_predicted_m']:.2e} m apart, tol {PREDICTION_TOL_M:g})",
        )
        c.check(
            land["landing_error_m"] <= LANDING_TOL_M,
            f"touchdown {100 * land['landing_error_m']:.2f} cm from the predicted landing point "
            f"(tol {100 * LANDING_TOL_M:g} cm)",
        )
    ess = log.of("EXTENDED_SYS_STATE")
    c.check(
        bool(ess) and ess[-1].msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
        f"last EXTENDED_SYS_STATE ON_GROUND (got {ess[-1].msg.landed_state if ess else None})",
    )
    c.check(bool(log.modes) and not log.modes[-1][3], f"disarmed at the end (modes {log.modes[-3:]})")
    c.check(not log.failsafe_texts(), f"no STATUSTEXT of severity <= CRITICAL: {log.failsafe_texts()}")
    c.check(flight.recovery.sum() == 0, f"the level-recovery law never flew ({int(flight.recovery.sum())} ticks)")
    c.check(log.loss == 0, f"client kept up: {log.loss} MAVLink messages lost (sequence gaps)")
    c.check(log.bad_data == 0, f"{log.bad_data} unparsable datagrams")
    c.check(not log.nan_fields, "no NaN in any received message field:\n      " + "\n      ".join(log.nan_report()))


def save(out: Path, summary: dict) -> None:
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))


def phase_runs(flight) -> list[int]:
    """The log's phases while armed, collapsed."""
    out = []
    for ph, s, e in flight.segments():
        if flight.armed[s:e].any() and (not out or out[-1] != ph):
            out.append(ph)
    return out


def phase_start_s(flight, phase: int) -> float:
    i = np.flatnonzero((flight.phase == phase) & flight.armed)
    return float(flight.t[i[0]]) if len(i) else NAN


def phase_end_s(flight, phase: int) -> float:
    i = np.flatnonzero((flight.phase == phase) & flight.armed)
    return float(flight.t[i[-1]]) if len(i) else NAN


# ---- (a) mission upload -------------------------------------------------------------------


def fly_mission(shape: str, make_vehicle, controller: str = "lars") -> dict:
    """(a): upload, AUTO.MISSION, arm, fly to the disarm; the generic checks (phases in
    order, tracking figures, landing, end state) are left to the caller's bounds."""
    wall0 = time.monotonic()
    path = MISSIONS[shape]
    items = mission_items(path)
    legs = leg_items(items)
    assert len(legs) == 3, f"{shape}: expected take-off, track and land legs, got items {legs}"
    v = make_vehicle(MISSION_SPEED)
    log = MessageLog(v)
    if controller != "lars":
        # CTRL_TYPE (INT32, 1 = RGTC) before arming; the echo is bytewise (PX4 style).
        echo = v.param_set("CTRL_TYPE", 1, mavlink.MAV_PARAM_TYPE_INT32)
        as_int = struct.unpack("<i", struct.pack("<f", echo))[0]
        assert 1 in (as_int, echo), f"CTRL_TYPE echo {echo!r} (bytewise {as_int})"
    # Target and estimate at 50 Hz of simulation time, on the same ticks (paired by time_boot_ms).
    set_intervals_together(
        v, log,
        {mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 20_000, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20_000},
    )
    ack, requested = upload_mission(v, items)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED, f"MISSION_ACK type {ack.type} (0 = ACCEPTED)"
    r = do_set_mode(v, "MISSION")
    assert r == mavlink.MAV_RESULT_ACCEPTED, f"AUTO.MISSION: {result_name(r)}"
    r = v.arm()
    assert r == mavlink.MAV_RESULT_ACCEPTED, f"arm: {result_name(r)}"
    wall_armed = time.monotonic()
    wait_for(
        v, log,
        lambda e: e.msg.get_type() == "MISSION_CURRENT" and e.msg.mission_state == mavlink.MISSION_STATE_COMPLETE,
        timeout=60, what="MISSION_CURRENT mission_state COMPLETE",
    )
    wait_for(
        v, log,
        lambda e: e.msg.get_type() == "EXTENDED_SYS_STATE" and e.msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
        timeout=10, what="EXTENDED_SYS_STATE ON_GROUND after the mission",
    )
    wait_for(
        v, log,
        lambda e: e.msg.get_type() == "HEARTBEAT" and not e.msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
        timeout=10, what="a disarmed HEARTBEAT",
    )
    wall_flight = time.monotonic() - wall_armed
    logdir = finish(v, log)
    flight = plot_flight.Flight(logdir)
    c = Checks()

    # Mission protocol.
    c.check(requested == list(range(len(items))), f"each item requested once, in order: {requested}")

    # Phases in order: the mission's own reports, then the log.
    cur = []
    for e in log.of("MISSION_CURRENT"):
        if e.msg.mission_state == mavlink.MISSION_STATE_ACTIVE and (not cur or cur[-1] != e.msg.seq):
            cur.append(e.msg.seq)
    c.check(cur == legs, f"MISSION_CURRENT while active: {cur}, expected the legs {legs}")
    reached = log.of("MISSION_ITEM_REACHED")
    c.check([e.msg.seq for e in reached] == legs, f"MISSION_ITEM_REACHED {[e.msg.seq for e in reached]}, expected {legs}")
    texts = [e.msg.text for e in log.statustexts()]
    i_start = next((i for i, t in enumerate(texts) if t.lower().startswith("mission started")), None)
    i_done = next((i for i, t in enumerate(texts) if t.lower().startswith("mission complete")), None)
    c.check(
        i_start is not None and i_done is not None and i_start < i_done,
        f"STATUSTEXT 'Mission started' then 'Mission complete': {texts}",
    )
    runs = phase_runs(flight)
    c.check(runs == [0, 1, 2, 3], f"log phases while armed {runs}, expected take-off 0, transfer 1, track 2, land 3")
    # The reports happen when the log's phases change.
    t_transfer, t_land = phase_start_s(flight, 1), phase_start_s(flight, 3)
    if len(reached) == 3:
        for e, t_log, name in ((reached[0], t_transfer, "take-off reached / transfer start"),
                               (reached[1], t_land, "track reached / land start")):
            c.check(
                e.tb_ms is not None and abs(e.tb_ms / 1000 - t_log) <= EVENT_TIME_TOL_S,
                f"{name}: MISSION_ITEM_REACHED at ~{(e.tb_ms or 0) / 1000:.3f} s, log {t_log:.3f} s",
            )

    # Tracking during Track (phase 2): telemetry target - estimate, and log set-point - truth.
    t0, t1 = phase_start_s(flight, 2), phase_end_s(flight, 2)
    _, e_tel = paired_target_position(log, 1000 * t0, 1000 * t1)
    tel = rms_max(e_tel)
    expected_pairs = int((t1 - t0) * 50)
    c.check(tel["n"] >= 0.95 * expected_pairs, f"{tel['n']} target/position pairs in Track, expected ~{expected_pairs}")
    m = (flight.phase == 2) & flight.armed
    lg = rms_max(flight.e[m])
    lg["mean_m"] = [float(x) for x in flight.e[m].mean(axis=0)]
    return dict(
        shape=shape, controller=controller, c=c, log=log, logdir=logdir, flight=flight, tel=tel, lg=lg,
        track=(t0, t1), wall0=wall0, wall_flight=wall_flight,
    )


def report_mission(r: dict, name: str, title: str) -> None:
    """Figures and summary.json of a mission flight, then every check's verdict."""
    c, log, flight, logdir = r["c"], r["log"], r["flight"], r["logdir"]
    out = artifacts_dir(name)
    pw = time.monotonic()
    figs = plot_flight.plot_flight(logdir, out, title=title, flight=flight)
    wall_plot = time.monotonic() - pw
    summary = {
        "flight": name,
        "controller": r["controller"],
        "speed": MISSION_SPEED,
        "logdir": str(logdir),
        "track_window_s": list(r["track"]),
        "telemetry_track": r["tel"],
        "log_track": r["lg"],
        "landing": flight.landing(),
        "phases": figs["summary"]["phases"],
        "track_heading_rms_rad": figs["summary"]["track_heading_rms_rad"],
        "messages": len(log.entries) + len(log.targets),
        "lost": log.loss,
        "nan_fields": log.nan_report(),
        "wall_s": {"flight": r["wall_flight"], "plot": wall_plot, "test": time.monotonic() - r["wall0"]},
        "sim_s": float(flight.t[-1]),
        "checks_failed": c.failed,
    }
    save(out, summary)
    c.assert_all(f"{name}, logs {logdir}, figures {out}")


@pytest.mark.gcs
@pytest.mark.parametrize("shape", SHAPES)
def test_mission(shape, make_vehicle):
    r = fly_mission(shape, make_vehicle)
    c, tel, lg = r["c"], r["tel"], r["lg"]
    c.check(tel["rms_m"] <= MISSION_TRACK_RMS_M, f"telemetry Track RMS {100 * tel['rms_m']:.2f} cm <= {100 * MISSION_TRACK_RMS_M:g}")
    c.check(tel["max_m"] <= MISSION_TRACK_MAX_M, f"telemetry Track max {100 * tel['max_m']:.2f} cm <= {100 * MISSION_TRACK_MAX_M:g}")
    c.check(lg["rms_m"] <= MISSION_TRACK_RMS_M, f"log Track RMS {100 * lg['rms_m']:.2f} cm <= {100 * MISSION_TRACK_RMS_M:g}")
    c.check(lg["max_m"] <= MISSION_TRACK_MAX_M, f"log Track max {100 * lg['max_m']:.2f} cm <= {100 * MISSION_TRACK_MAX_M:g}")
    common_checks(c, r["log"], r["flight"].landing(), r["flight"])
    report_mission(r, f"mission-{shape}", f"{shape} (mission, LARS)")


@pytest.mark.gcs
def test_mission_rgtc_lissajous(make_vehicle):
    """The comparison controller through the same route (CTRL_TYPE = 1 before arming), and
    the paper's qualitative claim (Figs. 5, 6, 11, 12): RGTC's tracking errors have a
    persistent non-zero mean (a shifted path), LARS's do not. RGTC's mean offset
    shifts its touchdown by the same ~10 cm, so the 5 cm landing bound is LARS's only; the
    landing rule (the landing point) is checked for both."""
    r = fly_mission("lissajous", make_vehicle, controller="rgtc")
    c, lg, flight = r["c"], r["lg"], r["flight"]
    mean = float(np.linalg.norm(lg["mean_m"]))
    c.check(mean >= RGTC_MIN_MEAN_M, f"RGTC Track mean error |{np.round(lg['mean_m'], 4).tolist()}| = "
            f"{100 * mean:.1f} cm >= {100 * RGTC_MIN_MEAN_M:g} cm (persistent offset)")
    c.check(lg["rms_m"] <= RGTC_TRACK_RMS_M, f"RGTC log Track RMS {100 * lg['rms_m']:.2f} cm <= {100 * RGTC_TRACK_RMS_M:g}")
    c.check(lg["max_m"] <= RGTC_TRACK_MAX_M, f"RGTC log Track max {100 * lg['max_m']:.2f} cm <= {100 * RGTC_TRACK_MAX_M:g}")
    land = flight.landing()
    if c.check(land is not None and land["touchdown_m"] is not None, "a landing with motors-off in the log"):
        c.check(land["vehicle_vs_predicted_m"] <= PREDICTION_TOL_M,
                f"landing point = est p_xy + v_xy*0.5 s ({land['vehicle_vs_predicted_m']:.2e} m apart)")
        c.check(land["landing_error_m"] <= RGTC_LANDING_TOL_M,
                f"RGTC touchdown {100 * land['landing_error_m']:.1f} cm from the landing point <= {100 * RGTC_LANDING_TOL_M:g}")
    common_checks(c, r["log"], None, flight, landing=False)
    report_mission(r, "mission-lissajous-rgtc", "lissajous (mission, RGTC)")


# ---- (b) off-board stream at real time ----------------------------------------------------


@pytest.mark.gcs
@pytest.mark.parametrize("shape", SHAPES)
def test_offboard(shape, make_vehicle):
    wall0 = time.monotonic()
    path = MISSIONS[shape]
    plan = mission_file(path)
    height = plan["plan"]["takeoff"]["height_m"]
    start = plan.get("start_m", [0.0, 0.0, 0.0])
    ref = Reference.of(path, rate_hz=50)
    v = make_vehicle(1)
    log = MessageLog(v)
    # The target every control tick (to see when each streamed row became the set-point),
    # the estimate at 50 Hz.
    set_interval(v, mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 2_000)
    set_interval(v, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000)
    timeline: list[tuple[str, float, int | None]] = []

    def mark(name: str) -> None:
        timeline.append((name, time.monotonic(), log.tb_ms))

    home = v.home_position()
    hover_ned = np.array([home.x + start[0], home.y - start[1], home.z - (height - start[2])])
    r = v.arm()
    assert r == mavlink.MAV_RESULT_ACCEPTED, f"arm: {result_name(r)}"
    mark("armed")
    # param7 is AMSL (PX4): home altitude + the file's take-off height above the start.
    r = v.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, home.altitude / 1000.0 + height - start[2])
    assert r == mavlink.MAV_RESULT_ACCEPTED, f"NAV_TAKEOFF: {result_name(r)}"
    mark("takeoff accepted")
    wait_for(v, log, lambda e: e.msg.get_type() == "HEARTBEAT" and _mode(e) == "LOITER", 30, "AUTO.LOITER after the take-off")
    mark("loiter")
    wait_for(
        v, log,
        lambda e: e.msg.get_type() == "LOCAL_POSITION_NED"
        and np.linalg.norm(np.array([e.msg.x, e.msg.y, e.msg.z]) - hover_ned) < 0.05
        and np.linalg.norm([e.msg.vx, e.msg.vy, e.msg.vz]) < 0.1,
        30, f"hover within 5 cm of {hover_ned}",
    )
    mark("hover")
    row0_off = float(np.linalg.norm(ref.pos[0] - hover_ned))
    streamer = Streamer(v, ref, log, clock=STREAM_CLOCK)
    streamer.start()
    mark("prestream")
    end = time.monotonic() + PRESTREAM_S
    wait_for(v, log, lambda e: time.monotonic() >= end, PRESTREAM_S + 5, "the pre-stream")
    try:
        r = do_set_mode(v, "OFFBOARD")
        streamer.go()
        mark("offboard accepted")
        assert r == mavlink.MAV_RESULT_ACCEPTED, f"OFFBOARD: {result_name(r)}"
        wait_for(v, log, lambda e: streamer.done.is_set(), ref.end_s + 10, "the end of the stream")
    finally:
        streamer.stop()
    mark("stream end")
    assert streamer.error is None, f"streamer failed: {streamer.error!r}"
    r = do_set_mode(v, "LAND")
    mark("land accepted")
    assert r == mavlink.MAV_RESULT_ACCEPTED, f"AUTO.LAND: {result_name(r)}"
    wait_for(
        v, log,
        lambda e: e.msg.get_type() == "EXTENDED_SYS_STATE" and e.msg.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
        40, "EXTENDED_SYS_STATE ON_GROUND after AUTO.LAND",
    )
    mark("on ground")
    wait_for(
        v, log,
        lambda e: e.msg.get_type() == "HEARTBEAT" and not e.msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
        15, "a disarmed HEARTBEAT",
    )
    mark("disarmed")
    wall_flight = time.monotonic() - timeline[0][1]
    logdir = finish(v, log)
    flight = plot_flight.Flight(logdir)
    c = Checks()

    # Our timeline in order, in wall time and in the vehicle's time.
    names = [n for n, _, _ in timeline]
    walls = [w for _, w, _ in timeline]
    tbs = [t for _, _, t in timeline]
    c.check(all(a < b for a, b in zip(walls, walls[1:])), f"timeline in order: {names}")
    c.check(
        all(a is not None and b is not None and a <= b for a, b in zip(tbs, tbs[1:])),
        f"timeline in the vehicle's time: {list(zip(names, tbs))}",
    )
    pre = dict((n, w) for n, w, _ in timeline)
    pre_tb = dict((n, t) for n, _, t in timeline)
    c.check(
        pre["offboard accepted"] - pre["prestream"] >= 1.0 and pre_tb["offboard accepted"] - pre_tb["prestream"] >= 1000,
        f"first row streamed {pre['offboard accepted'] - pre['prestream']:.2f} s of wall time, "
        f"{(pre_tb['offboard accepted'] - pre_tb['prestream']) / 1000:.2f} s of the vehicle's (>= 1 s) before OFFBOARD",
    )
    c.check(row0_off < 0.01, f"first reference row {row0_off * 100:.2f} cm from the take-off hover point")
    # Modes between arming and disarming: take-off, hold, off-board, land, nothing else
    # (a LOITER after OFFBOARD would be the off-board loss hold).
    armed_modes = []
    for _, _, mode, armed in log.modes:
        if armed and (not armed_modes or armed_modes[-1] != mode):
            armed_modes.append(mode)
    if armed_modes and armed_modes[0] == "POSCTL":
        armed_modes = armed_modes[1:]
    c.check(armed_modes == ["TAKEOFF", "LOITER", "OFFBOARD", "LAND"], f"modes while armed {armed_modes}")
    # The log's phases: a commanded take-off is a Takeoff leg (0, its hover logged as 2),
    # then the hold (5), off-board (6), land (3), each once from the hold on.
    runs = phase_runs(flight)
    c.check(0 in runs and runs[runs.index(0):][-3:] == [5, 6, 3] and runs.count(6) == 1,
            f"log phases while armed {runs}: take-off 0, hold 5, off-board 6, land 3")

    # When each row became the set-point: the stream's pace, and reference time <-> vehicle time.
    go_tb = next(t for n, _, t in timeline if n == "offboard accepted") or 0
    timing = row_timing(log, ref, after_ms=go_tb - 100)
    sent = int(np.isfinite(streamer.sent_wall).sum())
    c.check(timing.seen >= STREAM_MIN_SEEN * sent, f"{timing.seen} of the {sent} rows sent reached the vehicle")
    c.check(streamer.skipped <= STREAM_MAX_SKIPPED * len(ref),
            f"{streamer.skipped} of {len(ref)} rows skipped (the stream thread woke late)")
    c.check(timing.max_gap_ms < STREAM_MAX_GAP_MS, f"largest gap between rows at the vehicle {timing.max_gap_ms:.0f} ms")
    c.check(abs(timing.b - 1) < 0.01, f"stream/vehicle clock ratio {timing.b:.4f} (speed 1)")

    # Tracking during Track: reference(t) - LOCAL_POSITION_NED (the definition), the
    # log's held set-point - truth, and reference - truth.
    # Bounded over the whole Track window; the samples outside the stream's stalls are
    # reported beside (`*_steady`).
    t0, t1 = ref.track_start_s, ref.end_s
    stalls = stall_windows(timing, STALL_GAP_MS, STALL_SETTLE_S)
    tb_tel, e_ref = reference_errors(log, ref, timing, t0, t1)
    tel, tel_steady = rms_max(e_ref), rms_max(e_ref[outside(stalls, tb_tel)])
    c.check(tel["n"] >= 0.95 * (t1 - t0) * 50, f"{tel['n']} LOCAL_POSITION_NED in Track, expected ~{(t1 - t0) * 50:.0f}")
    c.check(tel["rms_m"] <= STREAM_TRACK_RMS_M, f"reference - LOCAL_POSITION_NED Track RMS {100 * tel['rms_m']:.2f} cm <= {100 * STREAM_TRACK_RMS_M:g}")
    c.check(tel["max_m"] <= STREAM_TRACK_MAX_M, f"reference - LOCAL_POSITION_NED Track max {100 * tel['max_m']:.2f} cm <= {100 * STREAM_TRACK_MAX_M:g}")
    # The vehicle's Track window: from the first track row to the last one's hold, which
    # ends where the landing begins.
    tb0 = timing.tb_of(t0) / 1000
    tb1 = min(timing.tb_of(t1) / 1000 + 0.02, phase_start_s(flight, 3) - 0.001)
    m = flight.window(tb0, tb1) & flight.armed
    lg = rms_max(flight.e[m])  # reported, not bounded: it measures the stream's pace as much as the tracking
    tb_log, e_log = log_reference_errors(flight, ref, timing, t0, t1)
    rt, rt_steady = rms_max(e_log), rms_max(e_log[outside(stalls, tb_log)])
    c.check(rt["rms_m"] <= STREAM_TRACK_RMS_M, f"log reference - truth Track RMS {100 * rt['rms_m']:.2f} cm <= {100 * STREAM_TRACK_RMS_M:g}")
    c.check(rt["max_m"] <= STREAM_TRACK_MAX_M, f"log reference - truth Track max {100 * rt['max_m']:.2f} cm <= {100 * STREAM_TRACK_MAX_M:g}")

    land = flight.landing()
    common_checks(c, log, land, flight)

    out = artifacts_dir(f"offboard-{shape}")
    pw = time.monotonic()
    # Figures against the continuous reference (not the 50 Hz set-points as held).
    (out / "reference.csv").write_text(ref.csv_text)
    shown = plot_flight.Flight(logdir)
    shown.use_reference(out / "reference.csv", timing.a_ms / 1000, timing.b)
    figs = plot_flight.plot_flight(
        logdir, out, title=f"{shape} (off-board stream, LARS)", track=(tb0, tb1),
        marks=[(tb0, "track"), (tb1, "AUTO.LAND")], flight=shown,
    )
    wall_plot = time.monotonic() - pw
    late = np.array(streamer.late_s)
    summary = {
        "flight": f"offboard-{shape}",
        "speed": 1,
        "logdir": str(logdir),
        "timeline": [(n, w - timeline[0][1], t) for n, w, t in timeline],
        "track_window_vehicle_s": [tb0, tb1],
        "reference_minus_local_position": tel,
        "reference_minus_local_position_steady": tel_steady,
        "log_held_setpoint_minus_truth": lg,
        "log_reference_minus_truth": rt,
        "log_reference_minus_truth_steady": rt_steady,
        "stalls_vehicle_ms": stalls,
        "stream": {
            "clock": STREAM_CLOCK,
            # The vehicle's simulation time over wall time, arming to disarming (1 = the
            # host kept real time; less: sitl dropped the time of host stalls).
            "sim_over_wall": (tbs[-1] - tbs[0]) / 1000 / (walls[-1] - walls[0]),
            "rows": len(ref),
            "seen": timing.seen,
            "max_gap_ms": timing.max_gap_ms,
            "clock_ratio": timing.b,
            "fit_residual_ms": timing.residual_ms,
            "late_ms_p50_p99_max": [float(np.percentile(late, 50) * 1e3), float(np.percentile(late, 99) * 1e3), float(late.max() * 1e3)],
            "prestream_rows": streamer.prestream_sent,
            "skipped": streamer.skipped,
        },
        "landing": land,
        "phases": figs["summary"]["phases"],
        "track_heading_rms_rad": figs["summary"]["track_heading_rms_rad"],
        "messages": len(log.entries),
        "lost": log.loss,
        "nan_fields": log.nan_report(),
        "wall_s": {"flight": wall_flight, "plot": wall_plot, "test": time.monotonic() - wall0},
        "sim_s": float(flight.t[-1]),
        "checks_failed": c.failed,
    }
    save(out, summary)
    c.assert_all(f"off-board {shape}, logs {logdir}, figures {out}")


def _mode(e) -> str:
    from vehicle import mavutil

    return mavutil.mode_string_v10(e.msg)
