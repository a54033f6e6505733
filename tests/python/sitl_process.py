"""`autopilot sitl` as a child process: start it with a GCS peer, stop it for sure.

No third-party imports, so the pymavlink helper (vehicle.py) and the MAVSDK/MAVProxy
checks (check_mavsdk.py) share it.

    p = SitlProcess(gcs_port=14540, speed=2).start()
    ...
    p.stop()          # SIGINT, then SIGKILL after a timeout; returns the exit code
    print(p.describe())   # command line, status, stderr tail

Binary: env AUTOPILOT_BIN, default target/release/autopilot (sitl must sit beside it).

Side by side (pytest-xdist workers, two pytest runs at once): `InstanceLease` takes a free
instance number N >= 1 (an exclusive flock on a file in the temp directory, held until
released, so no two live vehicles of this machine's tests share one: system id 1 + N),
and `free_tcp_port()` a TCP port for `--tcp`, so nothing collides with instance 0's
default ports (5760, 14550, 14540) that a developer's own vehicle uses.
"""

from __future__ import annotations

import fcntl
import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional

REPO = Path(__file__).resolve().parents[2]
DEFAULT_BIN = REPO / "target" / "release" / "autopilot"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    """A TCP port nobody listens on now (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


INSTANCE_LOCK_DIR = Path(tempfile.gettempdir()) / "qball-sitl-instances"
MAX_INSTANCE = 200  # system id 1 + N must fit a byte; 201..254 left for people


class InstanceLease:
    """An instance number no other live test vehicle on this machine holds.

    Instance N (1..MAX_INSTANCE) is taken by an exclusive, non-blocking flock on
    INSTANCE_LOCK_DIR/N.lock; the kernel drops the lock when the holder exits, so a
    killed test run leaks nothing. Instance 0 is never leased (a developer's default
    vehicle). Different pytest-xdist workers start their search at different numbers
    (PYTEST_XDIST_WORKER gwK -> 1 + 20 K) only to make the first try usually succeed.
    """

    def __init__(self):
        INSTANCE_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
        try:
            start = 1 + 20 * int(worker.removeprefix("gw"))
        except ValueError:
            start = 1
        order = [1 + (start - 1 + k) % MAX_INSTANCE for k in range(MAX_INSTANCE)]
        for n in order:
            f = open(INSTANCE_LOCK_DIR / f"{n}.lock", "a+")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            f.seek(0)
            f.truncate()
            f.write(f"{os.getpid()}\n")
            f.flush()
            self.instance = n
            self._file = f
            return
        raise RuntimeError(f"no free SITL instance in 1..{MAX_INSTANCE} (locks in {INSTANCE_LOCK_DIR})")

    def release(self) -> None:
        if self._file is not None:
            try:
                fcntl.flock(self._file, fcntl.LOCK_UN)
            finally:
                self._file.close()
                self._file = None


class SitlProcess:
    def __init__(
        self,
        gcs_port: Optional[int] = None,
        speed: float | str = 2,
        instance: int = 0,
        extra_args: tuple[str, ...] = (),
        binary: Optional[str] = None,
        log_root: Optional[str] = None,
        tcp_port: Optional[int] = None,
    ):
        """tcp_port: `--tcp PORT` (None: the vehicle's default, 5760 + 10 N)."""
        self.gcs_port = gcs_port
        self.speed = speed
        self.instance = instance
        self.tcp_port = tcp_port
        self.extra_args = tuple(extra_args)
        self.binary = Path(binary or os.environ.get("AUTOPILOT_BIN") or DEFAULT_BIN)
        self._tmp = None
        if log_root is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="sitl-")
            log_root = self._tmp.name
        self.log_root = Path(log_root)
        self.stderr_path = self.log_root / "vehicle.stderr"
        self.stdout_path = self.log_root / "vehicle.stdout"
        self.proc: Optional[subprocess.Popen] = None
        self.cmdline: list[str] = []
        self._files = []

    def supports_gcs_flag(self) -> bool:
        try:
            out = subprocess.run(
                [str(self.binary), "sitl", "--help"], capture_output=True, text=True, timeout=10
            ).stdout
        except (OSError, subprocess.TimeoutExpired):
            return True
        return "--gcs" in out

    def start(self) -> "SitlProcess":
        if not self.binary.is_file():
            raise RuntimeError(f"{self.binary} not found: run `cargo build --release` (or set AUTOPILOT_BIN)")
        self.log_root.mkdir(parents=True, exist_ok=True)
        args = [
            str(self.binary),
            "sitl",
            "--speed",
            str(self.speed),
            "--instance",
            str(self.instance),
            "--log-root",
            str(self.log_root),
        ]
        if self.gcs_port is not None:
            if self.supports_gcs_flag():
                args += ["--gcs", f"udpout:127.0.0.1:{self.gcs_port}"]
            else:
                # Binaries from before `--gcs`: the same peer list through the config file.
                cfg = self.log_root / "gcs-peer.toml"
                cfg.write_text(f'[gcs]\nudp_out = ["127.0.0.1:{self.gcs_port}"]\n')
                args = args[:1] + ["--config", str(cfg)] + args[1:]
        if self.tcp_port is not None:
            args += ["--tcp", str(self.tcp_port)]
        args += list(self.extra_args)
        self.cmdline = args
        out = open(self.stdout_path, "wb")
        err = open(self.stderr_path, "wb")
        self._files = [out, err]
        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=err,
            cwd=str(REPO),
            start_new_session=True,  # our Ctrl-C is not its Ctrl-C
        )
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> Optional[int]:
        """SIGINT, then SIGKILL after `timeout` s. The exit code (None if never started)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGINT)
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        for f in self._files:
            f.close()
        self._files = []
        return self.proc.returncode

    def cleanup(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def stderr(self, tail: int = 8000) -> str:
        try:
            data = self.stderr_path.read_bytes()
        except OSError:
            return ""
        return data[-tail:].decode(errors="replace")

    def describe(self) -> str:
        """Command line, exit status and stderr: what a failure report needs."""
        if self.proc is None:
            status = "not started"
        elif self.proc.poll() is None:
            status = "running"
        else:
            status = f"exited with {self.proc.returncode}"
        return f"$ {' '.join(self.cmdline)}\n[{status}]\n--- vehicle stderr ---\n{self.stderr()}"


if __name__ == "__main__":
    # `python sitl_process.py PORT [SPEED]`: run a vehicle sending to 127.0.0.1:PORT until
    # Ctrl-C or stdin closes (a shell script holding a fifo can stop it so).
    port = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] != "-" else None
    speed = sys.argv[2] if len(sys.argv) > 2 else "2"
    p = SitlProcess(gcs_port=port, speed=speed).start()
    print(f"pid {p.proc.pid}: {' '.join(p.cmdline)}", flush=True)
    try:
        sys.stdin.read()
    except KeyboardInterrupt:
        pass
    finally:
        code = p.stop()
        sys.stderr.write(p.describe() + "\n")
        p.cleanup()
        sys.exit(0 if code in (0, -signal.SIGINT, 130) else 1)
