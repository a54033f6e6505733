"""MAVProxy 1.8.75, headless, flies the vehicle in the ArduPilot flavour.

MAVProxy reads its commands on standard input (no map, no console module) over the
vehicle's TCP server, the way an ArduCopter user types them; a second link (pymavlink,
UDP, vehicle.py) watches HEARTBEAT and LOCAL_POSITION_NED and asserts what the vehicle
did, on simulation time:

0. the parameter list downloads (as many as the vehicle has), `param show` prints a REAL32
   and an INT32 value (C-cast: GF_ACTION 1, not PX4's bytewise 1.4e-45), `param set`
   changes a gain on the vehicle and back (read on the watcher);
1. `wp load` the hand-made QGC WPL sample (take-off 1 m, two waypoints, land), `wp list`,
   `mode guided`, `arm throttle`, `mode auto`: the waypoints are reached, the vehicle lands
   at the last one and disarms;
2. `mode guided`, `arm throttle`, `takeoff 1`, `guided LAT LON 1`, `land`: 1 m up, at the
   point, down there and disarmed;
3. `arm throttle`, `takeoff 1`, `rtl`: back to home (where it was armed) and disarmed.

MAVProxy is installed by scripts/venv.sh with --no-deps (its declared dependencies pull
opencv and vtk for the map and graph modules, which a console session does not load);
pyserial is the one module the console needs besides pymavlink.
"""

import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vehicle import Vehicle, mavlink, mavutil

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "autopilot" / "tests" / "data" / "sample-mission.waypoints"
# The default geodetic origin (autopilot/src/config.rs, qball::geo::GeoOrigin).
LAT0, LON0 = 32.9858, -96.75
R_EARTH = 6378137.0


def ned_of(lat: float, lon: float) -> tuple[float, float]:
    """North, East of (lat, lon) from the origin on the tangent plane (as the vehicle)."""
    n = math.radians(lat - LAT0) * R_EARTH
    e = math.radians(lon - LON0) * R_EARTH * math.cos(math.radians(LAT0))
    return n, e


def mavproxy_bin() -> str:
    here = Path(sys.executable).parent / "mavproxy.py"
    return str(here) if here.exists() else (shutil.which("mavproxy.py") or "mavproxy.py")


class MavProxy:
    """mavproxy.py with a pipe for standard input and its output in a file."""

    def __init__(self, port: int, target: int, workdir: Path):
        self.out_path = workdir / "mavproxy.out"
        self._out = open(self.out_path, "w")
        self.proc = subprocess.Popen(
            [
                mavproxy_bin(),
                f"--master=tcp:127.0.0.1:{port}",
                "--source-system=250",
                f"--target-system={target}",
                f"--state-basedir={workdir}",
                "--default-modules=link,param,arm,mode,cmdlong,misc,wp,log",
            ],
            stdin=subprocess.PIPE,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            cwd=workdir,
            text=True,
        )

    def send(self, line: str) -> None:
        assert self.proc.poll() is None, f"MAVProxy exited: {self.output()[-2000:]}"
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.out_path.read_text(errors="replace")

    def wait_output(self, needle: str, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            text = self.output()
            if needle in text:
                return text
            time.sleep(0.2)
        raise AssertionError(f"MAVProxy never printed {needle!r}; output:\n{self.output()[-3000:]}")

    def wait_regex(self, pattern: str, timeout: float) -> re.Match:
        end = time.monotonic() + timeout
        rx = re.compile(pattern, re.MULTILINE)
        while time.monotonic() < end:
            m = rx.search(self.output())
            if m:
                return m
            time.sleep(0.2)
        raise AssertionError(f"MAVProxy never printed /{pattern}/; output:\n{self.output()[-3000:]}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()  # end of input: MAVProxy exits
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        self._out.close()


def command_in(v: Vehicle, mp: MavProxy, line: str, cond, what: str, timeout_s: float = 30.0, hold_s: float = 0.0, mtype="HEARTBEAT"):
    """Types `line` into MAVProxy and waits (simulation time) for cond on the watcher."""
    mp.send(line)
    return v.wait_until(mtype, cond, timeout=timeout_s, what=f"after '{line}': {what}", hold_s=hold_s)


def mode_is(n: int):
    return lambda m: m.custom_mode == n


def armed(m) -> bool:
    return bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def near(x=None, y=None, z=None, tol=0.1):
    def ok(m):
        return all(c is None or abs(p - c) <= tol for p, c in ((m.x, x), (m.y, y), (m.z, z)))

    return ok


@pytest.mark.gcs
@pytest.mark.wall_limit(240)
def test_mavproxy_flies_wp_load_auto_guided_land_and_rtl(vehicles, tmp_path):
    v = vehicles(extra_args=("--flavour", "ardupilot"))
    hb = v.wait_msg("HEARTBEAT")
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    # pymavlink decodes the ArduCopter map from that heartbeat.
    modes = v.master.mode_mapping()
    assert modes is not None and modes["GUIDED"] == 4 and modes["AUTO"] == 3 and modes["LAND"] == 9
    assert mavutil.mode_string_v10(hb) == "LOITER"
    v.wait_until(
        "SYS_STATUS",
        lambda m: m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK,
        timeout=10,
        what="a position estimate",
    )

    mp = MavProxy(v.process.tcp_port, v.sysid, tmp_path)
    try:
        mp.wait_output("Detected vehicle", 30)
        # 0. Parameters (what the manual check_mavproxy.sh did).
        count = v._param_read("LARS_X_K1").param_count
        got = int(mp.wait_regex(r"Received (\d+) parameters", 30).group(1))
        assert got == count, f"MAVProxy received {got} parameters, the vehicle has {count}"
        mp.send("param show LARS_X_K1")
        mp.wait_regex(r"^(.*> )?LARS_X_K1\s+3(\.0+)?\s*$", 10)
        mp.send("param show GF_ACTION")
        mp.wait_regex(r"^(.*> )?GF_ACTION\s+1(\.0+)?\s*$", 10)
        for value in (3.5, 3.0):
            mp.send(f"param set LARS_X_K1 {value}")
            end = time.monotonic() + 10
            while abs(v.param_get("LARS_X_K1") - value) > 1e-6:
                assert time.monotonic() < end, f"param set LARS_X_K1 {value} never reached the vehicle"
                time.sleep(0.2)
        # 1. wp load -> AUTO -> landed and disarmed at the last waypoint.
        mp.send(f"wp load {SAMPLE}")
        v.wait_until("MISSION_CURRENT", lambda m: m.total == 5, timeout=20, what="a 5-row mission (home + 4)")
        mp.send("wp list")
        mp.wait_output("Requesting 5 waypoints", 20)
        mp.wait_output("Saved waypoints to", 20)
        command_in(v, mp, "mode guided", mode_is(4), "GUIDED")
        command_in(v, mp, "arm throttle", armed, "armed")
        command_in(v, mp, "mode auto", mode_is(3), "AUTO")
        n2, e2 = ned_of(32.9858045, -96.75)
        n3, e3 = ned_of(32.9858045, -96.7500054)
        v.wait_position((0.0, 0.0, -1.0), 0.1, timeout_s=15)
        v.wait_position((n2, e2, -1.0), 0.1, timeout_s=20)
        v.wait_position((n3, e3, -1.0), 0.1, timeout_s=20)
        v.wait_armed(False, timeout=30)
        x, y, z = v.local_position()[:3]
        assert abs(x - n3) < 0.1 and abs(y - e3) < 0.1 and abs(z) < 0.05, (x, y, z)
        print(f"AUTO flight landed at NED ({x:.3f}, {y:.3f}, {z:.3f}), waypoint ({n3:.3f}, {e3:.3f})")

        # 2. GUIDED take-off, a guided point, land.
        command_in(v, mp, "mode guided", mode_is(4), "GUIDED")
        command_in(v, mp, "arm throttle", armed, "armed")
        home_n, home_e = x, y
        command_in(v, mp, "takeoff 1", near(home_n, home_e, -1.0, 0.05), "1 m above home", mtype="LOCAL_POSITION_NED")
        gn, ge = ned_of(LAT0, LON0)
        command_in(v, mp, f"guided {LAT0} {LON0} 1", near(gn, ge, -1.0, 0.05), "at the guided point", mtype="LOCAL_POSITION_NED")
        command_in(v, mp, "land", lambda m: not armed(m), "landed and disarmed")
        x, y, z = v.local_position()[:3]
        assert abs(x - gn) < 0.1 and abs(y - ge) < 0.1 and abs(z) < 0.05, (x, y, z)

        # 3. take-off and RTL: back where it was armed (the new home).
        command_in(v, mp, "mode guided", mode_is(4), "GUIDED")
        command_in(v, mp, "arm throttle", armed, "armed")
        command_in(v, mp, "takeoff 1", near(gn, ge, -1.0, 0.05), "1 m up", mtype="LOCAL_POSITION_NED")
        mp.send(f"guided {32.9858045} {-96.75} 1")
        v.wait_position((n2, e2, -1.0), 0.1, timeout_s=20)
        command_in(v, mp, "rtl", mode_is(6), "RTL")
        v.wait_armed(False, timeout=40)
        x, y, z = v.local_position()[:3]
        assert abs(x - gn) < 0.1 and abs(y - ge) < 0.1 and abs(z) < 0.05, (x, y, z)
    finally:
        mp.stop()
        transcript = mp.output()
        (tmp_path / "transcript.txt").write_text(transcript)
        if os.environ.get("MAVPROXY_TRANSCRIPT"):
            Path(os.environ["MAVPROXY_TRANSCRIPT"]).write_text(transcript)
    assert "ERROR in command" not in transcript, transcript[-3000:]
