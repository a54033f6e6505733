"""A SITL vehicle for ground-station tests: start it, talk to it with pymavlink, stop it.

    with Vehicle(speed=2) as v:          # starts `autopilot sitl`, waits for its heartbeat
        v.command_long(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)   # -> MAV_RESULT
        v.set_mode("LOITER")
        v.wait_position((0, 0, -1), tol_m=0.05, timeout_s=30, hold_s=3)   # NED, simulation time
        x, y, z = v.local_position()[:3]

The process (sitl_process.py) is `target/release/autopilot sitl --speed N --instance N
--gcs udpout:127.0.0.1:PORT --tcp TCP --log-root TMP` (binary: env AUTOPILOT_BIN). The
instance is leased (sitl_process.InstanceLease: N >= 1, unique among the live test
vehicles of this machine, so pytest-xdist workers run side by side; system id = 1 + N =
`Vehicle.sysid`), TCP is a free port. PORT is the port of our own `udpin` socket (bound to
port 0 first, so there is no race for a free port); the vehicle sends to it and pymavlink
answers to the address the vehicle's packets come from, as a ground station does with
PX4's UDP links. While connected, a GCS HEARTBEAT goes to the vehicle twice a second of
wall time (the vehicle fails safe after COM_DL_LOSS_T without one).

Clocks (ArduPilot autotest style). Every received message passes `_observe`, which keeps
the vehicle's SIMULATION clock: the newest `time_boot_ms` seen (all of the vehicle's time
fields are simulation time, docs/mavlink.md). Waits on the vehicle's state are bounded in
simulation seconds and end with a message saying what was expected and what was last seen:
`wait_mode`, `wait_armed`, `wait_position` (within a tolerance, optionally for hold_s),
`wait_landed`, `wait_landed_state`, `wait_sim`, and the generic `wait_until`. Under them a
wall-clock net catches a vehicle that stopped: the simulation clock not advancing for
STALL_WALL_S, or the wait lasting far longer in wall time than the speed allows.
`wait_msg` (protocol replies: COMMAND_ACK, PARAM_VALUE, ...) keeps a wall-clock timeout:
those bounds are properties of the link, not of the flight.

While any of these waits runs, the helper also serves what must go on in the background
of a flight: an off-board set-point stream (`start_stream`: SET_POSITION_TARGET_LOCAL_NED
at a rate of simulation time, the set-point a function of simulation time) and collectors
(`collect`: LOCAL_POSITION_NED / POSITION_TARGET_LOCAL_NED series for statistics). The
stream is clocked by received telemetry, so it runs at its rate of simulation time at any
--speed (raise LOCAL_POSITION_NED to >= the stream rate with `set_message_interval`).

Frames: the paper's world frame is x North, y West, z Up; MAVLink's LOCAL_NED is x North,
y East, z Down. `world_to_ned` / `ned_to_world` (diag(1, -1, -1), headings psi = -yaw) are
the only conversion; tests state set-points in the world frame and read positions back
through them.

Every wait is bounded and raises VehicleError with the vehicle's stderr tail if the process
died. `stop()` always runs (context manager or pytest fixture): SIGINT, then SIGKILL after
a timeout, then the instance lease is released.
"""

from __future__ import annotations

import collections
import math
import os
import struct
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Optional, Sequence

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: MAVLink 2 framing
from pymavlink import mavutil  # noqa: E402

from sitl_process import InstanceLease, SitlProcess, free_tcp_port  # noqa: E402

mavlink = mavutil.mavlink
NAN = math.nan

RESULT_NAMES = {
    getattr(mavlink, n): n
    for n in dir(mavlink)
    if n.startswith("MAV_RESULT_") and n != "MAV_RESULT_ENUM_END"
}

# A stopped simulation: its clock has not advanced for this long (wall seconds).
STALL_WALL_S = 20.0


def result_name(result: Optional[int]) -> str:
    return "no ACK" if result is None else RESULT_NAMES.get(result, str(result))


def command_name(cmd: int) -> str:
    e = mavlink.enums["MAV_CMD"].get(cmd)
    return e.name if e is not None else str(cmd)


def landed_state_name(state: int) -> str:
    e = mavlink.enums["MAV_LANDED_STATE"].get(state)
    return e.name.removeprefix("MAV_LANDED_STATE_") if e is not None else str(state)


class VehicleError(AssertionError):
    """The vehicle did not do what was asked (timeout, process exit, refusal)."""


# ---- frames: the one place the world frame meets LOCAL_NED ------------------------------

WORLD_TO_NED = (1.0, -1.0, -1.0)  # x North = North, y West = -East, z Up = -Down


def world_to_ned(v: Sequence[Optional[float]]) -> tuple:
    """A world-frame vector (x North, y West, z Up) as LOCAL_NED (North, East, Down).
    Positions, velocities and accelerations alike; None stays None (axis not given)."""
    return tuple(None if c is None else s * c for s, c in zip(WORLD_TO_NED, v))


def ned_to_world(v: Sequence[Optional[float]]) -> tuple:
    """LOCAL_NED (North, East, Down) as the world frame (x North, y West, z Up)."""
    return tuple(None if c is None else s * c for s, c in zip(WORLD_TO_NED, v))


def world_heading_to_ned_yaw(psi: float) -> float:
    """The paper's heading psi (about z Up, counter-clockwise from North) as NED yaw."""
    return -psi


@dataclass
class Setpoint:
    """An off-board set-point in the WORLD frame (m, m/s, m/s^2, rad); None = not given."""

    pos: Optional[Sequence[float]] = None
    vel: Optional[Sequence[float]] = None
    acc: Optional[Sequence[float]] = None
    yaw: Optional[float] = 0.0  # world heading psi
    yaw_rate: Optional[float] = None

    def ned_fields(self) -> tuple[int, list[float]]:
        """(type_mask, [x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate]) in LOCAL_NED."""
        mask = 0
        fields: list[float] = []
        groups = (
            (self.pos, (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)),
            (self.vel, (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)),
            (self.acc, (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)),
        )
        for vec, bits in groups:
            if vec is None:
                mask |= bits[0] | bits[1] | bits[2]
                fields += [0.0, 0.0, 0.0]
            else:
                fields += [float(c) for c in world_to_ned(vec)]
        if self.yaw is None:
            mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
            fields.append(0.0)
        else:
            fields.append(world_heading_to_ned_yaw(self.yaw))
        if self.yaw_rate is None:
            mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
            fields.append(0.0)
        else:
            fields.append(world_heading_to_ned_yaw(self.yaw_rate))
        return mask, fields


# ---- statistics over a window -----------------------------------------------------------


class Collector:
    """Messages of some types gathered while waits run (`Vehicle.collect`).

    `samples[type]` is a list of (t_s, msg) with t_s the message's own time_boot_ms
    (simulation time), or the simulation clock for messages without one."""

    def __init__(self, types: Iterable[str]):
        self.types = set(types)
        self.samples: dict[str, list] = {t: [] for t in self.types}

    def add(self, t_s: float, m) -> None:
        self.samples[m.get_type()].append((t_s, m))

    def series(self, mtype: str, fields: Sequence[str], t0: float = -math.inf, t1: float = math.inf):
        """(t, columns) as numpy arrays: t (N,) and the fields (N, len(fields)), t0 <= t <= t1."""
        import numpy as np

        rows = [(t, [getattr(m, f) for f in fields]) for t, m in self.samples.get(mtype, []) if t0 <= t <= t1]
        if not rows:
            return np.zeros(0), np.zeros((0, len(fields)))
        t = np.array([r[0] for r in rows], dtype=float)
        x = np.array([r[1] for r in rows], dtype=float)
        return t, x

    def positions_world(self, t0: float = -math.inf, t1: float = math.inf):
        """LOCAL_POSITION_NED positions in the world frame: t (N,), p (N, 3)."""
        import numpy as np

        t, ned = self.series("LOCAL_POSITION_NED", ("x", "y", "z"), t0, t1)
        return t, ned * np.array(WORLD_TO_NED)

    def targets_world(self, t0: float = -math.inf, t1: float = math.inf):
        """POSITION_TARGET_LOCAL_NED positions in the world frame: t (N,), p (N, 3)."""
        import numpy as np

        t, ned = self.series("POSITION_TARGET_LOCAL_NED", ("x", "y", "z"), t0, t1)
        return t, ned * np.array(WORLD_TO_NED)


def time_mean(t, x, t0: float, t1: float):
    """The time average of a sampled signal over exactly [t0, t1] (trapezoids, ends linearly
    interpolated), per column: the mean over whole periods of a periodic signal is not biased
    by where the samples fall. Needs samples covering [t0, t1]."""
    import numpy as np

    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if len(t) < 2 or t[0] > t0 + 1e-9 or t[-1] < t1 - 1e-9:
        raise ValueError(f"samples cover [{t[0] if len(t) else 'none'}, {t[-1] if len(t) else 'none'}] s, not [{t0}, {t1}] s")
    inner = (t > t0) & (t < t1)
    tt = np.concatenate(([t0], t[inner], [t1]))
    cols = [np.concatenate(([np.interp(t0, t, x[:, k])], x[inner, k], [np.interp(t1, t, x[:, k])])) for k in range(x.shape[1])]
    xx = np.stack(cols, axis=1)
    area = np.sum((xx[1:] + xx[:-1]) * 0.5 * np.diff(tt)[:, None], axis=0)
    return area / (t1 - t0)


# ---- the off-board stream -----------------------------------------------------------------


class SetpointStream:
    """SET_POSITION_TARGET_LOCAL_NED every 1/rate_hz s of simulation time; fn(t_s) gives the
    set-point (world frame) for simulation time t_s. Served by Vehicle._observe."""

    def __init__(self, fn: Callable[[float], Setpoint], rate_hz: float):
        self.fn = fn
        self.period_ms = max(1, int(round(1000.0 / rate_hz)))
        self.next_ms: Optional[int] = None
        self.sent = 0
        self.last_sent_ms: Optional[int] = None
        self.max_gap_ms = 0


# ---- the vehicle --------------------------------------------------------------------------


class Vehicle:
    def __init__(
        self,
        speed: float | str = 2,
        instance: Optional[int] = None,
        extra_args: tuple[str, ...] = (),
        binary: Optional[str] = None,
        log_root: Optional[str] = None,
        connect_timeout: float = 30.0,
        tcp_port: Optional[int] = None,
    ):
        """instance None: a leased free instance (InstanceLease); tcp_port None: a free port."""
        self._lease: Optional[InstanceLease] = None
        if instance is None:
            self._lease = InstanceLease()
            instance = self._lease.instance
        self.instance = instance
        self.speed = speed
        self.process = SitlProcess(
            speed=speed,
            instance=instance,
            extra_args=extra_args,
            binary=binary,
            log_root=log_root,
            tcp_port=tcp_port if tcp_port is not None else free_tcp_port(),
        )
        self.connect_timeout = connect_timeout
        self.master = None
        self.sysid = 1 + instance
        self.compid = 1
        self._lock = threading.Lock()
        self._stop_hb = threading.Event()
        self._hb_thread: Optional[threading.Thread] = None
        self.heartbeat = None  # the last HEARTBEAT from the vehicle
        # The simulation clock: newest time_boot_ms seen, and when (wall) it last advanced.
        self.sim_ms: Optional[int] = None
        self._sim_advanced_wall = time.monotonic()
        self.last: dict[str, object] = {}  # newest message of each type
        self.statustexts: collections.deque = collections.deque(maxlen=20)  # (t_s, severity, text)
        self._chunks: dict[int, list[str]] = {}
        self._collectors: list[Collector] = []
        self.stream: Optional[SetpointStream] = None

    # ---- lifetime -------------------------------------------------------------------

    def __enter__(self) -> "Vehicle":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> "Vehicle":
        # Our socket first, on a free port (no race for it); the vehicle sends to it.
        self.master = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=255, source_component=190
        )
        self.process.gcs_port = self.master.port.getsockname()[1]
        try:
            self.process.start()
        except RuntimeError as e:
            raise VehicleError(str(e)) from None
        try:
            hb = self.wait_msg(
                "HEARTBEAT",
                lambda m: m.get_srcSystem() == self.sysid,
                timeout=self.connect_timeout,
                what=f"a HEARTBEAT from system {self.sysid}",
            )
        except BaseException:
            self.stop()
            raise
        self.master.target_system = hb.get_srcSystem()
        self.master.target_component = hb.get_srcComponent()
        self.compid = hb.get_srcComponent()
        self._stop_hb.clear()
        self._hb_thread = threading.Thread(target=self._gcs_heartbeats, daemon=True)
        self._hb_thread.start()
        return self

    def _gcs_heartbeats(self) -> None:
        while not self._stop_hb.wait(0.5):
            try:
                with self._lock:
                    self.master.mav.heartbeat_send(
                        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
                    )
            except (OSError, AttributeError):
                return

    def stop(self, timeout: float = 10.0) -> Optional[int]:
        """SIGINT, then SIGKILL after `timeout` s. Returns the exit code (None if never started).
        Releases the instance lease; the Vehicle cannot be started again after this."""
        self.stream = None
        self._stop_hb.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2)
            self._hb_thread = None
        try:
            code = self.process.stop(timeout)
        finally:
            if self.master is not None:
                try:
                    self.master.close()
                except OSError:
                    pass
                self.master = None
            if self._lease is not None:
                self._lease.release()
                self._lease = None
        return code

    def cleanup(self) -> None:
        self.process.cleanup()

    def alive(self) -> bool:
        return self.process.alive()

    def stderr(self, tail: int = 8000) -> str:
        return self.process.stderr(tail)

    def describe(self) -> str:
        """Command line, exit status, last STATUSTEXTs and stderr: what a failure report needs."""
        texts = "\n".join(f"  t={t:8.3f} s [{sev}] {txt}" for t, sev, txt in self.statustexts)
        return f"{self.process.describe()}\n--- last STATUSTEXTs ---\n{texts or '  (none)'}"

    # ---- receiving: every message passes _observe -------------------------------------

    @property
    def sim_time_s(self) -> Optional[float]:
        """The vehicle's simulation time, s (newest time_boot_ms seen; None before any)."""
        return None if self.sim_ms is None else self.sim_ms / 1000.0

    def _check_alive(self, what: str) -> None:
        p = self.process.proc
        if p is not None and p.poll() is not None:
            raise VehicleError(f"vehicle exited (code {p.returncode}) while waiting for {what}\n{self.describe()}")

    def _observe(self, m) -> None:
        t = getattr(m, "time_boot_ms", None)
        if t is not None and (self.sim_ms is None or t > self.sim_ms):
            self.sim_ms = int(t)
            self._sim_advanced_wall = time.monotonic()
        mtype = m.get_type()
        self.last[mtype] = m
        if mtype == "HEARTBEAT":
            self.heartbeat = m
        elif mtype == "STATUSTEXT":
            self._statustext(m)
        if self._collectors:
            ts = t / 1000.0 if t is not None else (self.sim_time_s or 0.0)
            for c in self._collectors:
                if mtype in c.types:
                    c.add(ts, m)
        self._serve_stream()

    def _statustext(self, m) -> None:
        """Texts over 50 characters come in chunks (same id, chunk_seq 0, 1, ...; the last one
        shorter than 50): statustexts holds whole texts."""
        sid = getattr(m, "id", 0)
        if sid == 0:
            self.statustexts.append((self.sim_time_s or 0.0, m.severity, m.text))
            return
        parts = self._chunks.setdefault(sid, [])
        parts.append(m.text)
        if len(m.text) < 50:
            del self._chunks[sid]
            self.statustexts.append((self.sim_time_s or 0.0, m.severity, "".join(parts)))

    def _serve_stream(self) -> None:
        s = self.stream
        if s is None or self.sim_ms is None:
            return
        if s.next_ms is None or self.sim_ms >= s.next_ms:
            self.send_setpoint(s.fn(self.sim_ms / 1000.0), self.sim_ms)
            if s.last_sent_ms is not None:
                s.max_gap_ms = max(s.max_gap_ms, self.sim_ms - s.last_sent_ms)
            s.last_sent_ms = self.sim_ms
            s.sent += 1
            s.next_ms = self.sim_ms + s.period_ms

    def _recv(self, wall_timeout: float):
        """The next message from our vehicle (after _observe), or None after wall_timeout s."""
        deadline = time.monotonic() + wall_timeout
        while True:
            m = self.master.recv_msg()
            if m is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.master.select(min(left, 0.02))
                continue
            if m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.sysid:
                continue
            self._observe(m)
            return m

    def wait_msg(
        self,
        mtype: str | list[str],
        cond: Optional[Callable] = None,
        timeout: float = 10.0,
        what: Optional[str] = None,
    ):
        """The next message of `mtype` from the vehicle with cond(msg) true, within `timeout`
        WALL seconds (for protocol replies; vehicle states: wait_until, on simulation time)."""
        types = [mtype] if isinstance(mtype, str) else list(mtype)
        what = what or f"{'/'.join(types)}{' matching the condition' if cond else ''}"
        deadline = time.monotonic() + timeout
        while True:
            self._check_alive(what)
            left = deadline - time.monotonic()
            if left <= 0:
                raise VehicleError(f"timed out after {timeout:g} s (wall) waiting for {what}")
            m = self._recv(min(left, 0.5))
            if m is not None and m.get_type() in types and (cond is None or cond(m)):
                return m

    def _wall_budget(self, sim_s: float) -> float:
        """Wall seconds a wait of sim_s simulation seconds may take before the net catches it."""
        try:
            speed = float(self.speed)
        except (TypeError, ValueError):
            speed = 1.0  # "max": at least real time
        return 3.0 * sim_s / max(min(speed, 50.0), 0.1) + 30.0

    def wait_until(
        self,
        mtype: str | list[str],
        cond: Callable,
        timeout: float,
        what: str,
        describe: Optional[Callable] = None,
        hold_s: float = 0.0,
    ):
        """Wait on SIMULATION time: the first message of `mtype` from which cond(msg) stays true
        on every message of `mtype` for hold_s s (0: the first with cond true), within
        `timeout` s of simulation time from now. Returns the message that completed the hold.

        On failure: VehicleError "expected <what> ...; last <mtype>: <describe(last)>" with the
        times, the longest hold reached, and the last STATUSTEXTs."""
        types = [mtype] if isinstance(mtype, str) else list(mtype)
        describe = describe or (lambda m: str(m))
        wall0 = time.monotonic()
        wall_budget = self._wall_budget(timeout + hold_s)
        start_ms = self.sim_ms
        held_from: Optional[int] = None
        best_hold_ms = 0
        last = None
        while True:
            self._check_alive(what)
            m = self._recv(0.5)
            now = time.monotonic()
            if start_ms is None:
                start_ms = self.sim_ms
            if m is not None and m.get_type() in types:
                last = m
                if cond(m):
                    if held_from is None:
                        held_from = self.sim_ms
                    best_hold_ms = max(best_hold_ms, self.sim_ms - held_from)
                    if self.sim_ms - held_from >= hold_s * 1000.0:
                        return m
                else:
                    held_from = None
            elapsed_ms = None if start_ms is None else self.sim_ms - start_ms
            # A hold that began in time may finish after the timeout.
            limit_ms = timeout * 1000.0 + (hold_s * 1000.0 if held_from is not None else 0.0)
            reason = None
            if elapsed_ms is not None and elapsed_ms > limit_ms:
                reason = f"not within {timeout:g} s of simulation time"
            elif now - self._sim_advanced_wall > STALL_WALL_S:
                reason = f"the simulation clock stopped (no newer time_boot_ms for {STALL_WALL_S:g} s of wall time)"
            elif now - wall0 > wall_budget:
                reason = f"{now - wall0:.0f} s of wall time passed ({wall_budget:.0f} s allowed at --speed {self.speed})"
            if reason is not None:
                t0 = "?" if start_ms is None else f"{start_ms / 1000:.2f}"
                t1 = "?" if self.sim_ms is None else f"{self.sim_ms / 1000:.2f}"
                hold = f"; longest hold {best_hold_ms / 1000:.2f} s of {hold_s:g} s" if hold_s > 0 else ""
                seen = describe(last) if last is not None else "none received"
                texts = "; ".join(f"[{s}] {x}" for _, s, x in list(self.statustexts)[-3:]) or "none"
                raise VehicleError(
                    f"expected {what}: {reason} (t = {t0} -> {t1} s){hold}; "
                    f"last {'/'.join(types)}: {seen}; last STATUSTEXTs: {texts}"
                )

    def wait_sim(self, duration_s: float) -> None:
        """Let duration_s of simulation time pass (streams and collectors keep running)."""
        if self.sim_ms is None:
            self.wait_msg(["LOCAL_POSITION_NED", "ATTITUDE", "SYSTEM_TIME"], timeout=10)
        end_ms = self.sim_ms + duration_s * 1000.0
        self.wait_until(
            ["LOCAL_POSITION_NED", "ATTITUDE", "SYSTEM_TIME", "GLOBAL_POSITION_INT"],
            lambda m: self.sim_ms >= end_ms,
            timeout=duration_s + 5.0,
            what=f"simulation time {end_ms / 1000:.2f} s",
            describe=lambda m: f"t = {self.sim_time_s:.3f} s",
        )

    def collect(self, types: Iterable[str] = ("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED")) -> "_Collecting":
        """Gather messages while waits run: `with v.collect() as c: v.wait_sim(20)`."""
        return _Collecting(self, Collector(types))

    def collect_for(self, duration_s: float, types: Iterable[str] = ("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED")) -> Collector:
        """The messages of `types` over the next duration_s of simulation time."""
        with self.collect(types) as c:
            self.wait_sim(duration_s)
        return c

    # ---- sending ------------------------------------------------------------------------

    def send(self, fn_name: str, *args) -> None:
        """self.master.mav.<fn_name>(*args), serialised with the heartbeat thread."""
        with self._lock:
            getattr(self.master.mav, fn_name)(*args)

    def send_setpoint(self, sp: Setpoint, time_boot_ms: Optional[int] = None) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED) from a world-frame Setpoint."""
        mask, f = sp.ned_fields()
        t = self.sim_ms if time_boot_ms is None else time_boot_ms
        self.send(
            "set_position_target_local_ned_send",
            int(t or 0) & 0xFFFFFFFF,
            self.sysid,
            self.compid,
            mavlink.MAV_FRAME_LOCAL_NED,
            mask,
            *f,
        )

    def start_stream(self, fn: Callable[[float], Setpoint], rate_hz: float = 50.0) -> SetpointStream:
        """Stream fn(t_sim) at rate_hz of simulation time while waits run (replaces any stream;
        the change is seamless: the next set-point is due on the old schedule)."""
        old = self.stream
        self.stream = SetpointStream(fn, rate_hz)
        if old is not None:
            self.stream.next_ms = old.next_ms
            self.stream.last_sent_ms = old.last_sent_ms
        return self.stream

    def stop_stream(self) -> Optional[SetpointStream]:
        s, self.stream = self.stream, None
        return s

    def command_long(self, cmd: int, *params: float, timeout: float = 5.0, retries: int = 3) -> int:
        """COMMAND_LONG (params padded with 0 to 7) -> the final COMMAND_ACK result.

        Resent with confirmation 1, 2 if no ACK comes within timeout/retries (as MAVSDK
        does); an IN_PROGRESS ACK extends the wait. Raises VehicleError with no ACK.
        """
        p = list(params) + [0.0] * (7 - len(params))
        assert len(p) == 7, "COMMAND_LONG has 7 params"
        return self._command(
            cmd,
            lambda confirmation: self.send("command_long_send", self.sysid, self.compid, cmd, confirmation, *p),
            timeout,
            retries,
        )

    def command_int(
        self,
        cmd: int,
        frame: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        timeout: float = 5.0,
        retries: int = 3,
    ) -> int:
        """COMMAND_INT -> the final COMMAND_ACK result. x, y as the frame wants them (local
        frames: metres * 1e4; global: degrees * 1e7), z in the frame. COMMAND_INT has no
        confirmation field: a retry is the same message again."""
        return self._command(
            cmd,
            lambda _c: self.send(
                "command_int_send", self.sysid, self.compid, frame, cmd, 0, 0, p1, p2, p3, p4, int(x), int(y), float(z)
            ),
            timeout,
            retries,
        )

    def _command(self, cmd: int, send: Callable[[int], None], timeout: float, retries: int) -> int:
        per_try = timeout / retries
        for confirmation in range(retries):
            send(confirmation)
            try:
                while True:
                    ack = self.wait_msg(
                        "COMMAND_ACK",
                        lambda m: m.command == cmd,
                        timeout=per_try,
                        what=f"COMMAND_ACK for {command_name(cmd)}",
                    )
                    if ack.result != mavlink.MAV_RESULT_IN_PROGRESS:
                        return ack.result
                    per_try = timeout  # progress reported: wait for the final ACK
            except VehicleError:
                if not self.alive():
                    raise
        raise VehicleError(f"no COMMAND_ACK for {command_name(cmd)} within {timeout:g} s ({retries} tries)")

    def command_ok(self, cmd: int, *params: float, **kw) -> None:
        """command_long that must be ACCEPTED (VehicleError naming the result otherwise)."""
        result = self.command_long(cmd, *params, **kw)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            texts = "; ".join(x for _, _, x in list(self.statustexts)[-2:])
            raise VehicleError(f"{command_name(cmd)}{tuple(params)}: {result_name(result)} (STATUSTEXT: {texts or 'none'})")

    def set_message_interval(self, msg_id: int, rate_hz: float) -> None:
        """SET_MESSAGE_INTERVAL for our link (rate in Hz of simulation time); must be ACCEPTED."""
        self.command_ok(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)

    # ---- state --------------------------------------------------------------------------

    def arm(self, arm: bool = True, force: bool = False) -> int:
        return self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0, 21196.0 if force else 0.0
        )

    def armed(self) -> bool:
        hb = self.heartbeat or self.wait_msg("HEARTBEAT")
        return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @staticmethod
    def _describe_heartbeat(m) -> str:
        armed = "armed" if m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
        status = mavlink.enums["MAV_STATE"].get(m.system_status)
        return f"mode {mavutil.mode_string_v10(m)}, {armed}, {status.name if status else m.system_status}"

    def wait_armed(self, armed: bool = True, timeout: float = 10.0):
        """A HEARTBEAT with SAFETY_ARMED set (armed=True) or cleared, within timeout s of
        simulation time."""
        return self.wait_until(
            "HEARTBEAT",
            lambda m: bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == armed,
            timeout=timeout,
            what=f"a HEARTBEAT with SAFETY_ARMED {'set' if armed else 'cleared'}",
            describe=self._describe_heartbeat,
        )

    def flightmode(self) -> str:
        """pymavlink's decoded mode of the last heartbeat ("POSCTL", "LOITER", "MISSION", ...)."""
        hb = self.heartbeat or self.wait_msg("HEARTBEAT")
        return mavutil.mode_string_v10(hb)

    def wait_mode(self, names: str | set[str], timeout: float = 10.0):
        """A HEARTBEAT in one of the modes (pymavlink's names), within timeout s of simulation time."""
        names = {names} if isinstance(names, str) else set(names)
        return self.wait_until(
            "HEARTBEAT",
            lambda m: mavutil.mode_string_v10(m) in names,
            timeout=timeout,
            what=f"a HEARTBEAT in mode {' or '.join(sorted(names))}",
            describe=self._describe_heartbeat,
        )

    def set_mode(self, name: str, timeout: float = 5.0) -> int:
        """MAV_CMD_DO_SET_MODE with pymavlink's PX4 mapping (what master.set_mode_px4 sends:
        param1 base_mode flags, param2 PX4 main mode, param3 PX4 sub mode), returning
        the ACK result; on ACCEPTED also waits for the heartbeat to show the mode.
        Names are pymavlink's ("POSCTL", "OFFBOARD", "TAKEOFF", "LOITER", "MISSION",
        "RTL", "LAND"); a PX4-style "AUTO." prefix is accepted."""
        key = name.upper().removeprefix("AUTO.")
        mapping = self.master.mode_mapping() or mavutil.px4_map
        if key not in mapping:
            raise VehicleError(f"unknown PX4 mode {name!r}; pymavlink knows {sorted(mapping)}")
        base, main, sub = mapping[key]
        result = self.command_long(mavlink.MAV_CMD_DO_SET_MODE, base, main, sub, timeout=timeout)
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self.wait_mode(key, timeout=max(timeout, 3.0))
        return result

    def local_position(self, timeout: float = 5.0) -> tuple[float, float, float, float, float, float]:
        """The next LOCAL_POSITION_NED: (x, y, z, vx, vy, vz), m and m/s, NED."""
        m = self.wait_msg("LOCAL_POSITION_NED", timeout=timeout)
        return (m.x, m.y, m.z, m.vx, m.vy, m.vz)

    def position_world(self, timeout: float = 5.0) -> tuple[float, float, float]:
        """The next LOCAL_POSITION_NED position in the world frame (x North, y West, z Up)."""
        m = self.wait_msg("LOCAL_POSITION_NED", timeout=timeout)
        return ned_to_world((m.x, m.y, m.z))

    def wait_position(
        self,
        target_ned: Sequence[Optional[float]],
        tol_m: float,
        timeout_s: float = 30.0,
        hold_s: float = 0.0,
        max_speed_mps: Optional[float] = None,
    ):
        """LOCAL_POSITION_NED within tol_m (Euclidean, over the axes of target_ned that are not
        None) of target_ned, for hold_s s of simulation time, within timeout_s of simulation
        time; with max_speed_mps, |v| (same axes) must also stay below it. Returns the last
        message of the hold."""
        axes = [i for i, c in enumerate(target_ned) if c is not None]

        def dist(m):
            p = (m.x, m.y, m.z)
            return math.sqrt(sum((p[i] - target_ned[i]) ** 2 for i in axes))

        def speed(m):
            v = (m.vx, m.vy, m.vz)
            return math.sqrt(sum(v[i] ** 2 for i in axes))

        def ok(m):
            return dist(m) <= tol_m and (max_speed_mps is None or speed(m) <= max_speed_mps)

        tgt = ", ".join("-" if c is None else f"{c:.3f}" for c in target_ned)
        vtxt = f" and |v| <= {max_speed_mps:g} m/s" if max_speed_mps is not None else ""
        return self.wait_until(
            "LOCAL_POSITION_NED",
            ok,
            timeout=timeout_s,
            hold_s=hold_s,
            what=f"LOCAL_POSITION_NED within {tol_m:g} m of ({tgt}){vtxt}" + (f" for {hold_s:g} s" if hold_s else ""),
            describe=lambda m: (
                f"({m.x:.3f}, {m.y:.3f}, {m.z:.3f}) at t = {m.time_boot_ms / 1000:.2f} s, "
                f"{dist(m):.3f} m away, |v| {speed(m):.3f} m/s"
            ),
        )

    def wait_position_world(self, target_world: Sequence[Optional[float]], tol_m: float, timeout_s: float = 30.0, hold_s: float = 0.0, **kw):
        """wait_position with the target in the world frame (x North, y West, z Up)."""
        return self.wait_position(world_to_ned(target_world), tol_m, timeout_s, hold_s, **kw)

    def landed_state(self, timeout: float = 5.0) -> int:
        return self.wait_msg("EXTENDED_SYS_STATE", timeout=timeout).landed_state

    def wait_landed_state(self, state: int, timeout: float = 30.0):
        """EXTENDED_SYS_STATE.landed_state == state within timeout s of simulation time."""
        return self.wait_until(
            "EXTENDED_SYS_STATE",
            lambda m: m.landed_state == state,
            timeout=timeout,
            what=f"EXTENDED_SYS_STATE landed_state {landed_state_name(state)}",
            describe=lambda m: f"landed_state {landed_state_name(m.landed_state)}",
        )

    def wait_landed(self, timeout: float = 60.0, disarmed: bool = True):
        """On the ground (landed_state ON_GROUND) and, with disarmed, disarmed, all within
        timeout s of simulation time."""
        t0 = self.sim_ms
        m = self.wait_landed_state(mavlink.MAV_LANDED_STATE_ON_GROUND, timeout=timeout)
        if disarmed:
            used = 0.0 if t0 is None or self.sim_ms is None else (self.sim_ms - t0) / 1000.0
            self.wait_armed(False, timeout=max(timeout - used, 5.0))
        return m

    def request_message(self, msg_id: int, timeout: float = 5.0):
        """MAV_CMD_REQUEST_MESSAGE, then the message itself."""
        name = mavlink.mavlink_map[msg_id].msgname
        result = self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id, timeout=timeout)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise VehicleError(f"REQUEST_MESSAGE {name}: {result_name(result)}")
        return self.wait_msg(name, timeout=timeout)

    def home_position(self, timeout: float = 5.0):
        """HOME_POSITION: the streamed one if it comes within 1.5 s, else requested."""
        try:
            return self.wait_msg("HOME_POSITION", timeout=min(1.5, timeout))
        except VehicleError:
            if not self.alive():
                raise
        return self.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION, timeout=timeout)

    # ---- parameters -----------------------------------------------------------------

    def param_get(self, name: str, timeout: float = 5.0) -> float:
        """PARAM_VALUE.param_value as sent (INT32 parameters come bytewise: see get_parameter)."""
        return self._param_read(name, timeout).param_value

    def _param_read(self, name: str, timeout: float = 5.0):
        for _ in range(3):
            self.send("param_request_read_send", self.sysid, self.compid, name.encode(), -1)
            try:
                return self.wait_msg("PARAM_VALUE", lambda m: m.param_id == name, timeout=timeout / 3, what=f"PARAM_VALUE {name}")
            except VehicleError:
                if not self.alive():
                    raise
        raise VehicleError(f"no PARAM_VALUE for {name} within {timeout:g} s")

    def param_set(self, name: str, value: float, ptype: int = mavlink.MAV_PARAM_TYPE_REAL32, timeout: float = 5.0) -> float:
        """PARAM_SET; returns the value the vehicle echoes (it may clamp or refuse)."""
        return self._param_set(name, value, ptype, timeout).param_value

    def _param_set(self, name: str, value: float, ptype: int, timeout: float):
        for _ in range(3):
            self.send("param_set_send", self.sysid, self.compid, name.encode(), float(value), ptype)
            try:
                return self.wait_msg("PARAM_VALUE", lambda m: m.param_id == name, timeout=timeout / 3, what=f"PARAM_VALUE {name}")
            except VehicleError:
                if not self.alive():
                    raise
        raise VehicleError(f"no PARAM_VALUE echo for PARAM_SET {name} within {timeout:g} s")

    @staticmethod
    def decode_param(m) -> float | int:
        """A PARAM_VALUE's value: REAL32 as is, INT32 decoded bytewise (PX4, docs/mavlink.md)."""
        if m.param_type == mavlink.MAV_PARAM_TYPE_INT32:
            return struct.unpack("<i", struct.pack("<f", m.param_value))[0]
        return m.param_value

    def get_parameter(self, name: str, timeout: float = 5.0) -> float | int:
        """The parameter's value, decoded (INT32 -> int)."""
        return self.decode_param(self._param_read(name, timeout))

    def set_parameter(self, name: str, value: float | int, timeout: float = 5.0) -> float | int:
        """PARAM_SET with the parameter's own type (read first), as pymavlink and MAVProxy send
        it (INT32 as the C-cast float); returns the echoed value, decoded. A refused set echoes
        the unchanged value: compare with what was asked."""
        ptype = self._param_read(name, timeout).param_type
        return self.decode_param(self._param_set(name, value, ptype, timeout))


class _Collecting:
    def __init__(self, v: Vehicle, c: Collector):
        self.v, self.c = v, c

    def __enter__(self) -> Collector:
        self.v._collectors.append(self.c)
        return self.c

    def __exit__(self, *exc) -> None:
        self.v._collectors.remove(self.c)
