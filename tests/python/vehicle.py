"""A SITL vehicle for ground-station tests: start it, talk to it with pymavlink, stop it.

    with Vehicle(speed=2) as v:          # starts `autopilot sitl`, waits for its heartbeat
        v.command_long(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)   # -> MAV_RESULT
        v.set_mode("LOITER")
        x, y, z = v.local_position()[:3]

The process (sitl_process.py) is `target/release/autopilot sitl --speed N --gcs udpout:127.0.0.1:PORT
--log-root TMP` (binary: env AUTOPILOT_BIN). PORT is the port of our own `udpin` socket
(bound to port 0 first, so there is no race for a free port); the vehicle sends to it
and pymavlink answers to the address the vehicle's packets come from, as a ground
station does with PX4's UDP links. While connected, a GCS HEARTBEAT goes to the vehicle
twice a second of wall time (the vehicle fails safe after COM_DL_LOSS_T without one).

Every wait is bounded (wall-clock seconds) and raises VehicleError with the vehicle's
stderr tail if the process died. `stop()` always runs (context manager or pytest
fixture): SIGINT, then SIGKILL after a timeout.
"""

from __future__ import annotations

import math
import os
import threading
import time
from typing import Callable, Optional

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: MAVLink 2 framing
from pymavlink import mavutil  # noqa: E402

from sitl_process import SitlProcess  # noqa: E402

mavlink = mavutil.mavlink

RESULT_NAMES = {
    getattr(mavlink, n): n
    for n in dir(mavlink)
    if n.startswith("MAV_RESULT_") and n != "MAV_RESULT_ENUM_END"
}


def result_name(result: Optional[int]) -> str:
    return "no ACK" if result is None else RESULT_NAMES.get(result, str(result))


def command_name(cmd: int) -> str:
    e = mavlink.enums["MAV_CMD"].get(cmd)
    return e.name if e is not None else str(cmd)


class VehicleError(AssertionError):
    """The vehicle did not do what was asked (timeout, process exit, refusal)."""


class Vehicle:
    def __init__(
        self,
        speed: float | str = 2,
        instance: int = 0,
        extra_args: tuple[str, ...] = (),
        binary: Optional[str] = None,
        log_root: Optional[str] = None,
        connect_timeout: float = 30.0,
    ):
        self.process = SitlProcess(
            speed=speed, instance=instance, extra_args=extra_args, binary=binary, log_root=log_root
        )
        self.connect_timeout = connect_timeout
        self.master = None
        self.sysid = 1 + instance
        self.compid = 1
        self._lock = threading.Lock()
        self._stop_hb = threading.Event()
        self._hb_thread: Optional[threading.Thread] = None
        self.heartbeat = None  # the last HEARTBEAT from the vehicle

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
        """SIGINT, then SIGKILL after `timeout` s. Returns the exit code (None if never started)."""
        self._stop_hb.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2)
            self._hb_thread = None
        code = self.process.stop(timeout)
        if self.master is not None:
            try:
                self.master.close()
            except OSError:
                pass
            self.master = None
        return code

    def cleanup(self) -> None:
        self.process.cleanup()

    def alive(self) -> bool:
        return self.process.alive()

    def stderr(self, tail: int = 8000) -> str:
        return self.process.stderr(tail)

    def describe(self) -> str:
        """Command line, exit status and stderr: what a failure report needs."""
        return self.process.describe()

    # ---- messages -------------------------------------------------------------------

    def _check_alive(self, what: str) -> None:
        p = self.process.proc
        if p is not None and p.poll() is not None:
            raise VehicleError(f"vehicle exited (code {p.returncode}) while waiting for {what}\n{self.describe()}")

    def wait_msg(
        self,
        mtype: str | list[str],
        cond: Optional[Callable] = None,
        timeout: float = 10.0,
        what: Optional[str] = None,
    ):
        """The next message of `mtype` from the vehicle with cond(msg) true, within `timeout` s."""
        types = [mtype] if isinstance(mtype, str) else list(mtype)
        what = what or f"{'/'.join(types)}{' matching the condition' if cond else ''}"
        deadline = time.monotonic() + timeout
        while True:
            self._check_alive(what)
            left = deadline - time.monotonic()
            if left <= 0:
                raise VehicleError(f"timed out after {timeout:g} s waiting for {what}")
            m = self.master.recv_match(type=types + ["HEARTBEAT"], blocking=True, timeout=min(left, 0.5))
            if m is None:
                continue
            if m.get_srcSystem() != self.sysid:
                continue
            if m.get_type() == "HEARTBEAT":
                self.heartbeat = m
            if m.get_type() in types and (cond is None or cond(m)):
                return m

    def send(self, fn_name: str, *args) -> None:
        """self.master.mav.<fn_name>(*args), serialised with the heartbeat thread."""
        with self._lock:
            getattr(self.master.mav, fn_name)(*args)

    def command_long(self, cmd: int, *params: float, timeout: float = 5.0, retries: int = 3) -> int:
        """COMMAND_LONG (params padded with 0 to 7) -> the final COMMAND_ACK result.

        Resent with confirmation 1, 2 if no ACK comes within timeout/retries (as MAVSDK
        does); an IN_PROGRESS ACK extends the wait. Raises VehicleError with no ACK.
        """
        p = list(params) + [0.0] * (7 - len(params))
        assert len(p) == 7, "COMMAND_LONG has 7 params"
        per_try = timeout / retries
        for confirmation in range(retries):
            self.send("command_long_send", self.sysid, self.compid, cmd, confirmation, *p)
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

    def arm(self, arm: bool = True, force: bool = False) -> int:
        return self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0, 21196.0 if force else 0.0
        )

    def armed(self) -> bool:
        hb = self.heartbeat or self.wait_msg("HEARTBEAT")
        return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def wait_armed(self, armed: bool = True, timeout: float = 10.0):
        return self.wait_msg(
            "HEARTBEAT",
            lambda m: bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == armed,
            timeout=timeout,
            what=f"a HEARTBEAT with SAFETY_ARMED {'set' if armed else 'cleared'}",
        )

    def flightmode(self) -> str:
        """pymavlink's decoded mode of the last heartbeat ("POSCTL", "LOITER", "MISSION", ...)."""
        hb = self.heartbeat or self.wait_msg("HEARTBEAT")
        return mavutil.mode_string_v10(hb)

    def wait_mode(self, names: str | set[str], timeout: float = 10.0):
        names = {names} if isinstance(names, str) else set(names)
        return self.wait_msg(
            "HEARTBEAT",
            lambda m: mavutil.mode_string_v10(m) in names,
            timeout=timeout,
            what=f"a HEARTBEAT in mode {sorted(names)}",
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
            self.wait_mode(key, timeout=timeout)
        return result

    def local_position(self, timeout: float = 5.0) -> tuple[float, float, float, float, float, float]:
        """The next LOCAL_POSITION_NED: (x, y, z, vx, vy, vz), m and m/s, NED."""
        m = self.wait_msg("LOCAL_POSITION_NED", timeout=timeout)
        return (m.x, m.y, m.z, m.vx, m.vy, m.vz)

    def landed_state(self, timeout: float = 5.0) -> int:
        return self.wait_msg("EXTENDED_SYS_STATE", timeout=timeout).landed_state

    def wait_landed_state(self, state: int, timeout: float = 30.0):
        name = mavlink.enums["MAV_LANDED_STATE"][state].name
        return self.wait_msg(
            "EXTENDED_SYS_STATE",
            lambda m: m.landed_state == state,
            timeout=timeout,
            what=f"EXTENDED_SYS_STATE landed_state {name}",
        )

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
        for _ in range(3):
            self.send("param_request_read_send", self.sysid, self.compid, name.encode(), -1)
            try:
                m = self.wait_msg("PARAM_VALUE", lambda m: m.param_id == name, timeout=timeout / 3, what=f"PARAM_VALUE {name}")
                return m.param_value
            except VehicleError:
                if not self.alive():
                    raise
        raise VehicleError(f"no PARAM_VALUE for {name} within {timeout:g} s")

    def param_set(self, name: str, value: float, ptype: int = mavlink.MAV_PARAM_TYPE_REAL32, timeout: float = 5.0) -> float:
        """PARAM_SET; returns the value the vehicle echoes (it may clamp or refuse)."""
        for _ in range(3):
            self.send("param_set_send", self.sysid, self.compid, name.encode(), float(value), ptype)
            try:
                m = self.wait_msg("PARAM_VALUE", lambda m: m.param_id == name, timeout=timeout / 3, what=f"PARAM_VALUE {name}")
                return m.param_value
            except VehicleError:
                if not self.alive():
                    raise
        raise VehicleError(f"no PARAM_VALUE echo for PARAM_SET {name} within {timeout:g} s")


NAN = math.nan
