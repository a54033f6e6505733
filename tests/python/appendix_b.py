"""Helpers for the Appendix B flights (test_appendix_b.py): mission upload with the
pymavlink mission protocol, off-board streaming of `autopilot reference`, a log of every
received message, and the analysis of a flight (telemetry and log folder).

Built on vehicle.py (Vehicle.send / command_long / wait_msg); nothing here changes it.

    items = mission_items(MISSION)                 # `autopilot mission-items` (JSON)
    ref = Reference.of(MISSION)                    # `autopilot reference` (NED CSV)
    log = MessageLog(v)                            # every message from the vehicle from now on
    ack, requested = upload_mission(v, items)      # MISSION_COUNT / REQUEST_INT / ITEM_INT / ACK
    s = Streamer(v, ref); s.start(); s.go(); ...   # SET_POSITION_TARGET_LOCAL_NED at 50 Hz

Times: `wall` is time.monotonic() of the test process; `tb` is the vehicle's simulation
time (ms) as last seen in any message carrying time_boot_ms (every stream does, at 50 Hz
once raised with SET_MESSAGE_INTERVAL, so it is at most one period stale).
"""

from __future__ import annotations

import json
import math
import re
import select
import socket
import subprocess
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from vehicle import NAN, Vehicle, VehicleError, mavlink, mavutil, result_name

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
import plot_flight  # noqa: E402  (tools/plot_flight.py: log join, statistics, figures)

MISSIONS = {
    "horizontal-circle": REPO / "mission" / "missions" / "appendix-b-horizontal-circle.toml",
    "vertical-circle": REPO / "mission" / "missions" / "appendix-b-vertical-circle.toml",
    "lissajous": REPO / "mission" / "missions" / "appendix-b-lissajous.toml",
}

CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND
QB_TRACK = range(31000, 31005)  # QB_TRACK_HOLD .. QB_TRACK_LISSAJOUS (docs/mavlink.md)


def autopilot_bin() -> Path:
    import os

    return Path(os.environ.get("AUTOPILOT_BIN") or REPO / "target" / "release" / "autopilot")


def run_autopilot(*args: str, timeout: float = 60) -> str:
    r = subprocess.run(
        [str(autopilot_bin()), *args], capture_output=True, text=True, timeout=timeout, cwd=str(REPO)
    )
    if r.returncode != 0:
        raise RuntimeError(f"autopilot {' '.join(args)} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout


def mission_file(path: Path) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


def mission_items(path: Path) -> list[dict]:
    """`autopilot mission-items FILE`: the MISSION_ITEM_INT list (frames chosen; null = NaN)."""
    items = json.loads(run_autopilot("mission-items", str(path)))
    for it in items:
        for k in ("param1", "param2", "param3", "param4", "z"):
            if it[k] is None:
                it[k] = NAN
    return items


def leg_items(items: list[dict]) -> list[int]:
    """The seqs that make legs (take-off, track, land): what MISSION_CURRENT and
    MISSION_ITEM_REACHED report (settings and QB_PARAMS continuations make none)."""
    return [
        it["seq"] for it in items if it["command"] in (CMD_NAV_TAKEOFF, CMD_NAV_LAND) or it["command"] in QB_TRACK
    ]


@dataclass
class Reference:
    """`autopilot reference FILE --rate-hz R`: NED set-points from the transfer start."""

    t: np.ndarray
    phase: np.ndarray  # "transfer" / "track"
    pos: np.ndarray  # (N, 3) NED, m
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    csv_text: str = ""

    @classmethod
    def of(cls, path: Path, rate_hz: float = 50) -> "Reference":
        text = run_autopilot("reference", str(path), "--rate-hz", f"{rate_hz:g}")
        lines = text.strip().splitlines()
        header = lines[0].split(",")
        assert header[:2] == ["t_s", "phase"], header
        rows = [ln.split(",") for ln in lines[1:]]
        num = np.array([[float(x) for i, x in enumerate(r) if i != 1] for r in rows])
        col = {name: num[:, i] for i, name in enumerate(h for h in header if h != "phase")}
        return cls(
            t=col["t_s"],
            phase=np.array([r[1] for r in rows]),
            pos=np.column_stack([col["x_m"], col["y_m"], col["z_m"]]),
            vel=np.column_stack([col["vx_mps"], col["vy_mps"], col["vz_mps"]]),
            acc=np.column_stack([col["afx_mps2"], col["afy_mps2"], col["afz_mps2"]]),
            yaw=col["yaw_rad"],
            yaw_rate=col["yaw_rate_radps"],
            csv_text=text,
        )

    def __len__(self) -> int:
        return len(self.t)

    @property
    def track_start_s(self) -> float:
        return float(self.t[np.flatnonzero(self.phase == "track")[0]])

    @property
    def end_s(self) -> float:
        return float(self.t[-1])

    def at(self, t: np.ndarray) -> np.ndarray:
        """Position (NED) at times t (s from the transfer start): cubic Hermite between
        rows from position and velocity (exact to ~1e-6 m at 50 Hz for these shapes)."""
        t = np.asarray(t, float)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[i + 1] - self.t[i]
        s = np.clip((t - self.t[i]) / h, 0.0, 1.0)[:, None]
        p0, p1, v0, v1 = self.pos[i], self.pos[i + 1], self.vel[i] * h[:, None], self.vel[i + 1] * h[:, None]
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        return h00 * p0 + h10 * v0 + h01 * p1 + h11 * v1

    def f32_key(self, i: int) -> tuple:
        """Row i as the vehicle echoes it in POSITION_TARGET_LOCAL_NED (float32 fields)."""
        v = np.concatenate([self.pos[i], self.vel[i], self.acc[i]]).astype(np.float32)
        return tuple(float(x) + 0.0 for x in v)  # + 0.0: -0 == 0 as a key


def f32_key_of(row: tuple) -> tuple:
    """A MessageLog.targets row's position, velocity and acceleration as a Reference key."""
    v = np.array(row[1:10], dtype=np.float32)
    return tuple(float(x) + 0.0 for x in v)


# ---- every message from the vehicle ---------------------------------------------------


def _floats(value):
    if isinstance(value, float):
        yield value
    elif isinstance(value, (list, tuple)):
        for x in value:
            if isinstance(x, float):
                yield x


@dataclass
class Entry:
    wall: float
    tb_ms: Optional[int]
    msg: object


class MessageLog:
    """Every message the vehicle sends us from construction on (a pymavlink message hook,
    so the messages Vehicle.wait_msg consumes are seen too), with a NaN scan of every
    float field, the STATUSTEXTs, the heartbeat mode/armed changes and parse errors."""

    def __init__(self, v: Vehicle):
        self.v = v
        self.entries: list[Entry] = []  # every message but POSITION_TARGET_LOCAL_NED
        # POSITION_TARGET_LOCAL_NED as (time_boot_ms, x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate)
        self.targets: list[tuple] = []
        self.nan_fields: dict[tuple[str, str], list] = {}  # (type, field) -> [count, first example]
        self.bad_data = 0
        self.tb_ms: Optional[int] = None
        self.modes: list[tuple[float, Optional[int], str, bool]] = []  # (wall, tb, mode, armed) changes
        self.listeners: list[Callable[[int], None]] = []  # called with each time_boot_ms not older
        # A larger receive buffer (4 MB where net.core.rmem_max allows): a test process
        # descheduled for a moment on a loaded machine then loses nothing (the default
        # ~200 kB holds about 0.4 s of this vehicle's telemetry at --speed 1).
        try:
            v.master.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        except OSError:
            pass
        self.rcvbuf = v.master.port.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        self.loss_at_start = v.master.mav_loss
        self.count_at_start = v.master.mav_count
        self._lock = threading.Lock()
        v.master.message_hooks.append(self._hook)

    def close(self) -> None:
        if self.v.master is not None and self._hook in self.v.master.message_hooks:
            self.v.master.message_hooks.remove(self._hook)
        self.loss = self.v.master.mav_loss - self.loss_at_start if self.v.master else None

    def _hook(self, _mav, m) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            self.bad_data += 1
            return
        if m.get_srcSystem() != self.v.sysid:
            return
        tb = getattr(m, "time_boot_ms", None)
        if tb is not None and (self.tb_ms is None or tb >= self.tb_ms):
            self.tb_ms = tb
            for f in list(self.listeners):
                f(tb)
        wall = time.monotonic()
        for f in m.get_fieldnames():
            for x in _floats(getattr(m, f)):
                if math.isnan(x):
                    rec = self.nan_fields.setdefault((t, f), [0, str(m)])
                    rec[0] += 1
        if t == "POSITION_TARGET_LOCAL_NED":
            # Up to 500 Hz: kept as plain tuples (thousands of live message objects make
            # the cyclic GC's pauses long enough to delay the 50 Hz stream thread).
            self.targets.append(
                (m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy, m.afz, m.yaw, m.yaw_rate)
            )
            return
        with self._lock:
            self.entries.append(Entry(wall, self.tb_ms, m))
        if t == "HEARTBEAT":
            mode = mavutil.mode_string_v10(m)
            armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if not self.modes or self.modes[-1][2:] != (mode, armed):
                self.modes.append((wall, self.tb_ms, mode, armed))

    # queries
    def of(self, *types: str) -> list[Entry]:
        with self._lock:
            return [e for e in self.entries if e.msg.get_type() in types]

    def statustexts(self) -> list[Entry]:
        return self.of("STATUSTEXT")

    def failsafe_texts(self) -> list[str]:
        """STATUSTEXTs of severity <= CRITICAL (EMERGENCY, ALERT, CRITICAL)."""
        return [
            f"[{e.msg.severity}] {e.msg.text}"
            for e in self.statustexts()
            if e.msg.severity <= mavlink.MAV_SEVERITY_CRITICAL
        ]

    def mode_sequence(self) -> list[str]:
        out = []
        for _, _, mode, _ in self.modes:
            if not out or out[-1] != mode:
                out.append(mode)
        return out

    def nan_report(self) -> list[str]:
        return [f"{t}.{f}: {n} messages, e.g. {ex}" for (t, f), (n, ex) in sorted(self.nan_fields.items())]


def pump(v: Vehicle, until: Callable[[], bool], timeout: float, what: str, heartbeat_s: float = 0.1) -> None:
    """Read messages until until() is true, sending a GCS HEARTBEAT every heartbeat_s of
    wall time (the vehicle's COM_DL_LOSS_T is simulation time: at --speed 8 the helper's 2 Hz
    thread alone would be one heartbeat per 4 s of the vehicle's time)."""
    deadline = time.monotonic() + timeout
    next_hb = 0.0
    while not until():
        now = time.monotonic()
        if now > deadline:
            raise VehicleError(f"timed out after {timeout:g} s waiting for {what}")
        if now >= next_hb:
            v.send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = now + heartbeat_s
        v._check_alive(what)
        recv = getattr(v, "_recv", None)  # vehicle.py's receive path, where it has one
        if recv is not None:
            recv(0.02)
        else:
            m = v.master.recv_match(blocking=True, timeout=0.02)
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == v.sysid:
                v.heartbeat = m


def wait_for(v: Vehicle, log: MessageLog, cond: Callable[[Entry], bool], timeout: float, what: str) -> Entry:
    """The first logged entry (from now on) with cond(entry) true."""
    pos = [len(log.entries)]
    found: list[Entry] = []

    def check() -> bool:
        with log._lock:
            n = len(log.entries)
        while pos[0] < n:
            e = log.entries[pos[0]]
            pos[0] += 1
            if cond(e):
                found.append(e)
                return True
        return False

    pump(v, check, timeout, what)
    return found[0]


def set_interval(v: Vehicle, msg_id: int, interval_us: float) -> None:
    r = v.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
    if r != mavlink.MAV_RESULT_ACCEPTED:
        raise VehicleError(f"SET_MESSAGE_INTERVAL {msg_id}: {result_name(r)}")


def set_intervals_together(v: Vehicle, log: MessageLog, intervals_us: dict[int, float], tries: int = 4) -> int:
    """SET_MESSAGE_INTERVAL for several messages in one burst, so that they arrive in the
    same control tick and their schedules share a phase (a changed stream restarts at the
    tick its command arrives): streams of equal intervals then carry the same time_boot_ms.
    Checked on the next messages and re-sent if the phases differ. Returns the tries used."""
    names = [mavlink.mavlink_map[i].msgname for i in intervals_us]
    for attempt in range(1, tries + 1):
        n0 = len(log.entries)
        for i, us in intervals_us.items():
            v.send("command_long_send", v.sysid, v.compid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, i, us, 0, 0, 0, 0, 0)

        def acks() -> list[int]:
            return [
                e.msg.result for e in log.entries[n0:]
                if e.msg.get_type() == "COMMAND_ACK" and e.msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
            ]

        pump(v, lambda: len(acks()) >= len(intervals_us), 5, "SET_MESSAGE_INTERVAL ACKs")
        if any(r != mavlink.MAV_RESULT_ACCEPTED for r in acks()):
            raise VehicleError(f"SET_MESSAGE_INTERVAL refused: {[result_name(r) for r in acks()]}")
        n1, t_after = len(log.entries), (log.tb_ms or 0) + 2 * max(intervals_us.values()) / 1000.0

        k1 = len(log.targets)

        def times() -> dict[str, set[int]]:
            out: dict[str, set[int]] = {n: set() for n in names}
            for e in log.entries[n1:]:
                t = e.msg.get_type()
                if t in out and e.msg.time_boot_ms > t_after:
                    out[t].add(e.msg.time_boot_ms)
            if "POSITION_TARGET_LOCAL_NED" in out:
                out["POSITION_TARGET_LOCAL_NED"] = {r[0] for r in log.targets[k1:] if r[0] > t_after}
            return out

        pump(v, lambda: all(len(x) >= 4 for x in times().values()), 5, f"{'/'.join(names)} after the change")
        common = set.intersection(*times().values())
        if len(common) >= 2:
            return attempt
    raise VehicleError(f"could not put {names} on the same ticks in {tries} tries")


def do_set_mode(v: Vehicle, name: str) -> int:
    """DO_SET_MODE with pymavlink's PX4 map; returns at the ACK (not at the next heartbeat,
    as Vehicle.set_mode does: a stream must not wait a second for the mode to show)."""
    base, main, sub = mavutil.px4_map[name]
    return v.command_long(mavlink.MAV_CMD_DO_SET_MODE, base, main, sub)


def log_dir_of(v: Vehicle) -> Path:
    """The flight's log folder, from the vehicle's "autopilot: logs in DIR" on stderr."""
    m = re.search(r"autopilot: logs in (\S+)", v.stderr(200_000))
    if not m:
        raise VehicleError(f"no 'autopilot: logs in DIR' on the vehicle's stderr\n{v.describe()}")
    return Path(m.group(1))


# ---- mission protocol -----------------------------------------------------------------


def upload_mission(v: Vehicle, items: list[dict], timeout: float = 10.0) -> tuple[object, list[int]]:
    """MISSION_COUNT, then each MISSION_REQUEST_INT (or legacy MISSION_REQUEST) answered with
    its MISSION_ITEM_INT, until the MISSION_ACK. Returns (ack, the seqs requested, in order)."""
    v.send("mission_count_send", v.sysid, v.compid, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    requested: list[int] = []
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise VehicleError(f"mission upload: no MISSION_ACK within {timeout:g} s (requested {requested})")
        m = v.wait_msg(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=left, what="mission protocol")
        if m.get_type() == "MISSION_ACK":
            return m, requested
        if getattr(m, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            continue
        requested.append(m.seq)
        it = items[m.seq]
        v.send(
            "mission_item_int_send",
            v.sysid,
            v.compid,
            it["seq"],
            it["frame"],
            it["command"],
            0,
            it["autocontinue"],
            it["param1"],
            it["param2"],
            it["param3"],
            it["param4"],
            int(it["x"]),
            int(it["y"]),
            float(it["z"]),
            mavlink.MAV_MISSION_TYPE_MISSION,
        )


# ---- off-board stream -------------------------------------------------------------------


class Streamer:
    """SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED, type_mask 0: position, velocity,
    acceleration, yaw and yaw rate all given), one row of the reference every 1/rate_hz.

    Until go(): row 0 repeated (the pre-stream that lets OFFBOARD be entered). After go():
    row i at go + i / rate_hz; then `done` is set and the stream stops. Whenever it is late
    it sends the row due now and skips the stale ones rather than bursting them (`skipped`
    counts them), so the vehicle always gets the reference of the present.

    clock "vehicle" (default): the grid is the vehicle's simulation time, the newest
    time_boot_ms of the telemetry (POSITION_TARGET_LOCAL_NED every tick: 2 ms steps), and
    the rows go out from the MessageLog hook as that time passes each grid instant, so
    they are served while the test receives (every wait here does). At --speed 1 this is
    50 Hz of real time for as long as the host keeps real time; when the host stalls, the
    vehicle's simulation time stops with it (sitl drops the backlog instead of catching
    up), and a wall-clock stream would then run ahead of the vehicle.
    clock "wall": a thread on time.monotonic(), the way a script flying a real vehicle
    streams; its grid drifts from the vehicle's by the time the host stalls lose."""

    def __init__(self, v: Vehicle, ref: Reference, log: "MessageLog", rate_hz: float = 50.0, clock: str = "vehicle"):
        if clock not in ("vehicle", "wall"):
            raise ValueError(f"clock must be 'vehicle' or 'wall', not {clock!r}")
        self.v, self.ref, self.log, self.clock = v, ref, log, clock
        self.period = 1.0 / rate_hz
        self.period_ms = 1000.0 / rate_hz
        self.started_wall: Optional[float] = None
        self.go_wall: Optional[float] = None
        self.go_tb: Optional[int] = None
        self.sent_wall = np.full(len(ref), np.nan)  # when each row went out (after go), wall
        self.sent_tb = np.full(len(ref), np.nan)  # ... and the vehicle's time then, ms
        self.late_s: list[float] = []  # how late each send was against its grid instant
        self.prestream_sent = 0
        self.skipped = 0
        self.done = threading.Event()
        self.error: Optional[BaseException] = None
        self._go = threading.Event()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._next_tb: Optional[float] = None
        self._i = 0

    # ---- common -----------------------------------------------------------------------

    def _send(self, i: int) -> None:
        r = self.ref
        p, vel, a = r.pos[i], r.vel[i], r.acc[i]
        self.v.send(
            "set_position_target_local_ned_send",
            int((time.monotonic() - self.started_wall) * 1000) & 0xFFFFFFFF,
            self.v.sysid,
            self.v.compid,
            mavlink.MAV_FRAME_LOCAL_NED,
            0,
            *map(float, p),
            *map(float, vel),
            *map(float, a),
            float(r.yaw[i]),
            float(r.yaw_rate[i]),
        )

    def start(self) -> None:
        self.started_wall = time.monotonic()
        if self.clock == "wall":
            self._thread = threading.Thread(target=self._run_wall, daemon=True)
            self._thread.start()
        else:
            self.log.listeners.append(self._on_time)
            if self.log.tb_ms is not None:
                self._on_time(self.log.tb_ms)

    def go(self) -> None:
        self.go_wall = time.monotonic()
        self.go_tb = self.log.tb_ms
        self._go.set()

    def stop(self) -> None:
        self._stop.set()
        if self._on_time in self.log.listeners:
            self.log.listeners.remove(self._on_time)

    # ---- on the vehicle's clock (from the message hook) ----------------------------------

    def _on_time(self, tb: int) -> None:
        if self._stop.is_set() or self.done.is_set():
            return
        try:
            # A backlog (this process was descheduled while the vehicle ran on): serve at
            # its newest message, skipping the rows it passed, instead of a burst of them.
            port = getattr(self.v.master, "port", None)
            if port is not None and select.select([port], [], [], 0)[0]:
                return
            if not self._go.is_set():
                if self._next_tb is None or tb >= self._next_tb:
                    self._send(0)
                    self.prestream_sent += 1
                    self._next_tb = tb + self.period_ms
                return
            n, t0 = len(self.ref), self.go_tb
            due = t0 + self._i * self.period_ms
            if tb < due:
                return
            newest = min(n - 1, int((tb - t0) / self.period_ms))
            if newest > self._i:
                self.skipped += newest - self._i
                self._i = newest
                due = t0 + self._i * self.period_ms
            self.late_s.append((tb - due) / 1000.0)
            self._send(self._i)
            self.sent_wall[self._i] = time.monotonic()
            self.sent_tb[self._i] = tb
            self._i += 1
            if self._i >= n:
                self.done.set()
        except BaseException as e:  # noqa: BLE001 - reported by the test
            self.error = e
            self.done.set()

    # ---- on the wall clock (a thread) ------------------------------------------------------

    def _run_wall(self) -> None:
        try:
            nxt = self.started_wall
            while not self._go.is_set():
                if self._stop.is_set():
                    return
                self._send(0)
                self.prestream_sent += 1
                nxt += self.period
                self._go.wait(max(0.0, nxt - time.monotonic()))
            t0 = self.go_wall
            n, i = len(self.ref), 0
            while i < n:
                if self._stop.is_set():
                    return
                due = t0 + i * self.period
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                now = time.monotonic()
                newest = min(n - 1, int((now - t0) / self.period))
                if newest > i:
                    self.skipped += newest - i
                    i = newest
                    due = t0 + i * self.period
                self.late_s.append(now - due)
                self._send(i)
                self.sent_wall[i] = now
                self.sent_tb[i] = self.log.tb_ms if self.log.tb_ms is not None else np.nan
                i += 1
            self.done.set()
        except BaseException as e:  # noqa: BLE001 - reported by the test
            self.error = e
            self.done.set()


# ---- analysis ---------------------------------------------------------------------------


def rms_max(e: np.ndarray) -> dict:
    if len(e) == 0:
        return {"n": 0, "rms_m": NAN, "max_m": NAN}
    n = np.linalg.norm(e, axis=1)
    return {"n": int(len(e)), "rms_m": float(np.sqrt(np.mean(n * n))), "max_m": float(n.max())}


def paired_target_position(log: MessageLog, t0_ms: float, t1_ms: float) -> tuple[np.ndarray, np.ndarray]:
    """POSITION_TARGET_LOCAL_NED and LOCAL_POSITION_NED with the same time_boot_ms in
    [t0, t1]: (times ms, target - position NED)."""
    pt = {row[0]: row for row in log.targets}
    ts, err = [], []
    for e in log.of("LOCAL_POSITION_NED"):
        m = e.msg
        if t0_ms <= m.time_boot_ms <= t1_ms and m.time_boot_ms in pt:
            s = pt[m.time_boot_ms]
            ts.append(m.time_boot_ms)
            err.append((s[1] - m.x, s[2] - m.y, s[3] - m.z))
    return np.array(ts, float), np.array(err, float).reshape(-1, 3)


@dataclass
class RowTiming:
    """When each streamed row became the vehicle's set-point (from the per-tick
    POSITION_TARGET_LOCAL_NED echo), and the fit T_vehicle = a + b * t_ref."""

    active_ms: np.ndarray  # per row, NaN if never seen
    a_ms: float
    b: float
    residual_ms: float
    seen: int
    max_gap_ms: float

    def t_ref(self, tb_ms: np.ndarray) -> np.ndarray:
        return (np.asarray(tb_ms, float) - self.a_ms) / (1000.0 * self.b)

    def tb_of(self, t_ref_s: float) -> float:
        return self.a_ms + 1000.0 * self.b * t_ref_s


def row_timing(log: MessageLog, ref: Reference, after_ms: float) -> RowTiming:
    keys: dict[tuple, int] = {}
    for i in range(len(ref)):
        keys.setdefault(ref.f32_key(i), i)
    active = np.full(len(ref), np.nan)
    for row in log.targets:
        if row[0] < after_ms:
            continue
        i = keys.get(f32_key_of(row))
        if i is not None and np.isnan(active[i]):
            active[i] = row[0]
    ok = np.isfinite(active)
    # Row 0 was also the pre-stream's set-point: its "activation" is not the go time.
    ok[0] = False
    if ok.sum() < 10:
        raise AssertionError(f"only {int(ok.sum())} of {len(ref)} streamed rows seen in POSITION_TARGET_LOCAL_NED")
    # Slope by least squares (the vehicle's clock against the script's: 1 at --speed 1 up
    # to drift), intercept by the median (robust to rows the script sent late).
    b, _ = np.polyfit(ref.t[ok], active[ok], 1)
    a = float(np.median(active[ok] - b * ref.t[ok]))
    resid = active[ok] - (a + b * ref.t[ok])
    seen_t = np.sort(active[ok])
    return RowTiming(
        active_ms=active,
        a_ms=float(a),
        b=float(b) / 1000.0,
        residual_ms=float(np.sqrt(np.mean(resid**2))),
        seen=int(ok.sum()) + 1,
        max_gap_ms=float(np.max(np.diff(seen_t))) if len(seen_t) > 1 else NAN,
    )


def stall_windows(timing: RowTiming, gap_ms: float = 40.0, settle_s: float = 1.0) -> list[tuple[float, float]]:
    """Where the stream was not at its rate at the vehicle: from the last row before a gap
    of more than gap_ms between consecutive rows becoming the set-point, to settle_s after
    the next row (the position loop's recovery from the stale set-point), vehicle ms."""
    t = np.sort(timing.active_ms[np.isfinite(timing.active_ms)])
    out = []
    for a, b in zip(t, t[1:]):
        if b - a > gap_ms:
            out.append((float(a), float(b + 1000.0 * settle_s)))
    return out


def outside(windows: list[tuple[float, float]], tb_ms: np.ndarray) -> np.ndarray:
    keep = np.ones(len(tb_ms), bool)
    for a, b in windows:
        keep &= ~((tb_ms >= a) & (tb_ms <= b))
    return keep


def reference_errors(log: MessageLog, ref: Reference, timing: RowTiming, t0_s: float, t1_s: float):
    """reference(t_ref(T)) - LOCAL_POSITION_NED(T) for T in the window [t0_s, t1_s] of
    reference time: (vehicle times ms, errors NED)."""
    tb, pos = [], []
    for e in log.of("LOCAL_POSITION_NED"):
        tb.append(e.msg.time_boot_ms)
        pos.append((e.msg.x, e.msg.y, e.msg.z))
    tb = np.array(tb, float)
    pos = np.array(pos, float).reshape(-1, 3)
    t = timing.t_ref(tb)
    sel = (t >= t0_s) & (t <= t1_s)
    return tb[sel], ref.at(t[sel]) - pos[sel]


def ned_to_world(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, float)
    return np.column_stack([p[:, 0], -p[:, 1], -p[:, 2]]) if p.ndim == 2 else np.array([p[0], -p[1], -p[2]])


def log_reference_errors(flight: plot_flight.Flight, ref: Reference, timing: RowTiming, t0_s: float, t1_s: float):
    """The same against the truth of the log (world frame): (vehicle times ms, reference - truth)."""
    t_ref = timing.t_ref(flight.t * 1000.0)
    sel = (t_ref >= t0_s) & (t_ref <= t1_s)
    return flight.t[sel] * 1000.0, ned_to_world(ref.at(t_ref[sel])) - flight.p[sel]


@dataclass
class Checks:
    """Soft assertions: every check runs, the test fails once with all that failed."""

    failed: list[str] = field(default_factory=list)
    passed: list[str] = field(default_factory=list)

    def check(self, ok: bool, what: str) -> bool:
        (self.passed if ok else self.failed).append(what)
        return ok

    def assert_all(self, context: str = "") -> None:
        if self.failed:
            import pytest

            pytest.fail(
                f"{len(self.failed)} of {len(self.failed) + len(self.passed)} checks failed"
                + (f" ({context})" if context else "")
                + ":\n  - "
                + "\n  - ".join(self.failed),
                pytrace=False,
            )


def is_subsequence(sub: list, seq: list) -> bool:
    it = iter(seq)
    return all(any(x == y for y in it) for x in sub)
