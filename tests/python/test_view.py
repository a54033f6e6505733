"""The browser view (docs/view.md) in a real browser: Debian's chromium driven by selenium
through chromium-driver (.ci/run installs both; nothing is downloaded).

- live: `autopilot fly --speed 1 --view` of the Appendix B Lissajous; the page's drawn
  position against the simulator's truth.csv at the same time stamps (within 1 mm), the
  trail and the error plot growing, a reload, five viewers at once, a closed tab, a garbage
  HTTP client, a WebSocket client that sends data and one that breaks the protocol, 100
  connections at once, 404 and 405; then truth.csv bit-identical to a run without a viewer,
  zero lockstep misses, and every bad client dropped and counted (exit line and events.log).
- the tick's system calls: `fly --speed max` under strace with and without `--view`; the
  control thread makes the same calls per tick (the viewer's work is in its own threads).
- replay: `autopilot view LOGDIR`; the page's error series equals tools/plot_flight.py's
  (same join, e = set-point - truth) at every frame; seek, pause and speed work.

Screenshots (PNG) go to target/artifacts/view/. Env: AUTOPILOT_BIN (default
target/release/autopilot), CHROMIUM (default /usr/bin/chromium), CHROMEDRIVER (default
/usr/bin/chromedriver).
"""

from __future__ import annotations

import base64
import collections
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
import plot_flight  # noqa: E402

BIN = Path(os.environ.get("AUTOPILOT_BIN") or REPO / "target" / "release" / "autopilot")
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("CHROMEDRIVER", "/usr/bin/chromedriver")
ARTIFACTS = REPO / "target" / "artifacts" / "view"
MISSION = REPO / "mission" / "missions" / "appendix-b-lissajous.toml"


def browser(user_dir: Path):
    """Headless chromium through chromium-driver (never a downloaded browser or driver)."""
    if not (Path(CHROMIUM).is_file() and Path(CHROMEDRIVER).is_file()):
        pytest.fail(f"{CHROMIUM} / {CHROMEDRIVER} missing: apt-get install chromium chromium-driver (.ci/run does)")
    os.environ["SE_OFFLINE"] = "true"  # selenium-manager must not look anything up
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in (
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--disable-dev-shm-usage", f"--user-data-dir={user_dir}", "--window-size=1300,800",
    ):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)


def start(args: list[str], err_path: Path) -> subprocess.Popen:
    if not BIN.is_file():
        pytest.fail(f"{BIN} not found: cargo build --release")
    err = open(err_path, "w")
    return subprocess.Popen([str(BIN), *args], stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL)


def wait_for(pred, timeout: float, what: str, poll: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def served_url(err_path: Path, proc: subprocess.Popen) -> str:
    def url():
        m = re.search(r"(?:view|replay of .*) at (http://127\.0\.0\.1:\d+/)", err_path.read_text())
        if m is None and proc.poll() is not None:
            raise AssertionError(f"autopilot exited early: {err_path.read_text()}")
        return m.group(1) if m else None

    return wait_for(url, 30, "the view's address")


def state(drv) -> dict:
    return drv.execute_script("return window.qballView ? window.qballView.state() : null;") or {}


def truth_rows(logdir: Path) -> dict[int, np.ndarray]:
    t = plot_flight.read_csv(logdir / "truth.csv")
    return {int(us): np.array([x, y, z]) for us, x, y, z in zip(t["time_us"], t["x_m"], t["y_m"], t["z_m"])}


def only_dir(root: Path) -> Path:
    dirs = [d for d in root.iterdir() if d.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def http_status(url: str, method: str = "GET") -> int:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, method=method), timeout=5) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def ws_handshake(port: int) -> socket.socket:
    """A WebSocket client written by hand: the opening handshake only."""
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
         f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)
        assert chunk, "closed during the handshake"
        head += chunk
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def closed_by_server(s: socket.socket, timeout: float = 5.0) -> bool:
    """True when the server closes the connection within timeout (data before that is read)."""
    s.settimeout(timeout)
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end:
            if not s.recv(65536):
                return True
    except (ConnectionResetError, BrokenPipeError):
        return True
    except socket.timeout:
        return False
    return False


def masked_text_frame(payload: bytes) -> bytes:
    mask = os.urandom(4)
    return bytes([0x81, 0x80 | len(payload)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def bad_clients(url: str) -> dict:
    """Everything a hostile or broken client can do; returns what was sent."""
    port = int(re.search(r":(\d+)/", url).group(1))
    assert http_status(url + "no/such/page") == 404
    assert http_status(url + "ws") == 404  # no upgrade header: not the WebSocket
    assert http_status(url, "POST") == 405
    # Not HTTP at all.
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.sendall(b"\x16\x03\x01\x02\x00garbage\r\n\r\n")
    assert closed_by_server(s)
    s.close()
    # A WebSocket client that talks (the page never does): dropped.
    s = ws_handshake(port)
    s.sendall(masked_text_frame(b'{"cmd":"arm"}'))
    assert closed_by_server(s)
    s.close()
    # One that breaks the framing (reserved opcode, unmasked): dropped.
    s = ws_handshake(port)
    s.sendall(b"\xf3\x05hello")
    assert closed_by_server(s)
    s.close()
    # 100 connections at once that send nothing: refused over the limit or dropped.
    socks = [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(100)]
    for s in socks:
        assert closed_by_server(s, timeout=10)
        s.close()
    return {"garbage_min": 3, "silent": 100}


def view_counts(stderr: str) -> dict:
    m = re.search(r"VIEW (.*)", stderr)
    assert m, stderr[-3000:]
    line = m.group(1)
    pat = {
        "connections": r"(\d+) connections", "pages": r"(\d+) pages", "websockets": r"(\d+) WebSocket",
        "not_found": r"(\d+) not found", "garbage": r"(\d+) garbage", "refused": r"(\d+) refused",
        "published": r"(\d+) frames published", "overwritten": r"(\d+) overwritten",
        "sent": r"(\d+) sent", "dropped": r"(\d+) dropped for slow", "stalled": r"(\d+) stalled",
    }
    return {k: int(re.search(p, line).group(1)) for k, p in pat.items()}


@pytest.mark.wall_limit(300)
def test_live_view_in_chromium_draws_truth_and_changes_nothing(tmp_path):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    # The same flight without a viewer, as fast as possible.
    ref = subprocess.run(
        [str(BIN), "fly", str(MISSION), "--speed", "max", "--log-root", str(tmp_path / "ref"), "--json"],
        capture_output=True, timeout=120,
    )
    assert ref.returncode == 0, ref.stderr.decode()[-2000:]
    ref_dir = only_dir(tmp_path / "ref")

    err = tmp_path / "live.err"
    proc = start(["fly", str(MISSION), "--speed", "1", "--log-root", str(tmp_path / "live"),
                  "--view", "127.0.0.1:0"], err)
    drv = None
    try:
        url = served_url(err, proc)
        drv = browser(tmp_path / "chromium")
        drv.get(url)
        wait_for(lambda: state(drv).get("frames", 0) > 0 and state(drv).get("t"), 20, "the first frame")
        samples = []
        # While flying: what the page draws, twice a second for 8 s.
        for _ in range(16):
            s = state(drv)
            samples.append(s)
            time.sleep(0.5)
        first, last = samples[0], samples[-1]
        assert first["kind"] == "live" and last["connected"]
        assert last["t"] - first["t"] > 5.0, (first["t"], last["t"])  # real time, live
        assert last["trail_points"] > first["trail_points"] + 200  # 50 Hz trail grows
        assert last["error_points"] > first["error_points"]
        assert last["draws"] > first["draws"] + 20
        assert last["path_points"] > 100  # the mission's commanded path
        assert last["mode"] == "AUTO.MISSION" and last["armed"] is True
        assert 0.5 < last["rtf"] < 1.5, last["rtf"]
        drv.save_screenshot(str(ARTIFACTS / "live.png"))
        # Reload: the page gets the whole history again.
        before = state(drv)["frames"]
        drv.refresh()
        wait_for(lambda: state(drv).get("frames", 0) >= before, 20, "the history after a reload")
        samples.append(state(drv))
        # Five viewers at once (this tab and four more).
        main_tab = drv.current_window_handle
        for _ in range(4):
            drv.switch_to.new_window("tab")
            drv.get(url)
        tabs = drv.window_handles
        assert len(tabs) == 5
        for h in tabs:
            drv.switch_to.window(h)
            wait_for(lambda: state(drv).get("frames", 0) > 0, 20, "a viewer's frames")
            samples.append(state(drv))
        sent = bad_clients(url)
        # The README's picture: the main tab well into the Lissajous (track phase).
        drv.switch_to.window(main_tab)
        wait_for(lambda: state(drv).get("phase") == 2 and state(drv)["t"] > 30.0, 60, "the track phase")
        drv.save_screenshot(str(ARTIFACTS / "live-track.png"))
        samples.append(state(drv))
        # Close four tabs, keep one until the flight ends.
        for h in tabs:
            if h != main_tab:
                drv.switch_to.window(h)
                drv.close()
        drv.switch_to.window(main_tab)
        assert len(drv.window_handles) == 1
        wait_for(lambda: proc.poll() is not None, 150, "the flight to land")
        samples.append(state(drv))
    finally:
        if drv is not None:
            drv.quit()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stderr = err.read_text()
    assert proc.returncode == 0, stderr[-3000:]
    live_dir = only_dir(tmp_path / "live")

    # Drawn position vs the simulator's truth at the same time stamp.
    truth = truth_rows(live_dir)
    worst = 0.0
    for s in samples:
        assert s.get("t_us") in truth, s.get("t_us")
        worst = max(worst, float(np.max(np.abs(np.array(s["position"]) - truth[s["t_us"]]))))
    assert worst < 1e-3, f"drawn position off truth.csv by {worst} m"

    # The viewer changed nothing in the flight.
    assert (live_dir / "truth.csv").read_bytes() == (ref_dir / "truth.csv").read_bytes()
    assert "lockstep: 0 ticks missed" in stderr, stderr[-2000:]
    c = view_counts(stderr)
    assert c["websockets"] >= 6 + 2, c  # 5 tabs + a reload, 2 bad WebSocket clients
    assert c["not_found"] >= 3, c
    # The garbage request, the talking and the broken WebSocket client, and each of the 100
    # silent connections: dropped (after the 2 s request limit) or refused (over 16 at once).
    assert c["garbage"] + c["refused"] >= sent["garbage_min"] + sent["silent"], c
    assert c["garbage"] >= sent["garbage_min"], c
    assert c["overwritten"] == 0, c
    assert c["published"] > 40 * 50, c  # a frame per 20 ms of a > 40 s flight
    events = (live_dir / "events.log").read_text()
    assert "VIEW" in events and f"{c['garbage']} garbage dropped" in events
    print(f"\nview: worst drawn-vs-truth {worst * 1e3:.4f} mm over {len(samples)} samples; {c}")


@pytest.mark.wall_limit(240)
def test_replay_error_plot_matches_plot_flight(tmp_path):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    fly = subprocess.run(
        [str(BIN), "fly", str(MISSION), "--speed", "max", "--log-root", str(tmp_path / "logs"), "--json"],
        capture_output=True, timeout=120,
    )
    assert fly.returncode == 0, fly.stderr.decode()[-2000:]
    logdir = only_dir(tmp_path / "logs")
    err = tmp_path / "view.err"
    proc = start(["view", str(logdir), "--addr", "127.0.0.1:0"], err)
    drv = None
    try:
        url = served_url(err, proc)
        assert http_status(url + "nothing-here") == 404
        drv = browser(tmp_path / "chromium")
        drv.get(url)
        wait_for(lambda: state(drv).get("finished"), 30, "the whole recorded flight")
        s = state(drv)
        assert s["kind"] == "replay"
        series = drv.execute_script("return window.qballView.series();")
        # The same numbers as plot_flight.py's Flight for the same log.
        f = plot_flight.Flight(logdir)
        idx = np.searchsorted(f.time_us, np.array(series["t_us"], dtype=np.int64))
        assert np.all(f.time_us[idx] == np.array(series["t_us"])), "page frames not on joined rows"
        page_e = np.array([[np.nan if v is None else v for v in e] for e in series["e"]], dtype=float)
        ref_e = f.e[idx]
        assert len(page_e) > 40 * 50  # 50 Hz over a > 40 s flight
        assert np.array_equal(np.isnan(page_e), np.isnan(ref_e))
        diff = float(np.nanmax(np.abs(page_e - ref_e)))
        assert diff <= 1e-12, f"page error series differs from plot_flight.py by {diff} m"
        # Every 20 ms of the flight is there (the frames a live view would draw).
        gaps = np.diff(np.array(series["t_us"]))
        assert gaps.max() <= 20_000 + 2_000, gaps.max()
        # Controls: seek, pause, speed x16.
        t_end = f.t[-1]
        drv.execute_script("window.qballView.pause(); window.qballView.seek(arguments[0]);", t_end / 2)
        wait_for(lambda: abs(state(drv)["t"] - t_end / 2) < 0.05, 10, "the seek")
        time.sleep(0.5)
        assert abs(state(drv)["t"] - t_end / 2) < 0.05  # paused: it stays
        assert state(drv)["trail_points"] > 0.4 * s["frames"]
        drv.execute_script("window.qballView.setSpeed(16); window.qballView.play();")
        t0, w0 = state(drv)["t"], time.monotonic()
        time.sleep(1.0)
        s1 = state(drv)
        rate = (s1["t"] - t0) / (time.monotonic() - w0)
        assert s1["speed"] == 16 and 8 < rate < 20, rate  # x16, less the browser's frame time
        drv.execute_script("window.qballView.pause(); window.qballView.seek(arguments[0]);", 0.8 * t_end)
        time.sleep(0.5)
        drv.save_screenshot(str(ARTIFACTS / "replay.png"))
        print(f"\nreplay: {len(page_e)} frames, max |page - plot_flight.py| = {diff} m")
    finally:
        if drv is not None:
            drv.quit()
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)
    assert "VIEW" in err.read_text()


def main_thread_calls(trace_dir: Path) -> collections.Counter:
    """System calls of the autopilot's main (control) thread, by name. The lockstep read's
    waiting (simlink Link::read_some: EAGAIN retries of the busy poll, sched_yield, and the
    FIONBIO switches around a blocking read) is counted apart as "wait": how much of it there
    is depends on how fast the simulator answers, not on this thread's work."""
    for f in trace_dir.glob("tr.*"):
        with open(f) as fh:
            first = fh.readline()
        if first.startswith(f'execve("{BIN}"'):
            c = collections.Counter()
            for line in open(f):
                name = line.split("(", 1)[0]
                if (name == "recvfrom" and "EAGAIN" in line) or name == "sched_yield" or (
                    name == "ioctl" and "FIONBIO" in line
                ):
                    name = "wait"
                c[name] += 1
            return c
    raise AssertionError(f"no trace of {BIN}'s main thread in {trace_dir}")


@pytest.mark.wall_limit(180)
def test_the_control_tick_makes_no_system_call_for_the_viewer(tmp_path):
    strace = shutil.which("strace")
    if strace is None:
        pytest.fail("strace missing: apt-get install strace (.ci/run does)")
    mission = REPO / "mission" / "missions" / "table6-setpoint.toml"
    calls = {}
    for name, extra in (("plain", []), ("view", ["--view", "127.0.0.1:0"])):
        d = tmp_path / name
        d.mkdir()
        r = subprocess.run(
            [strace, "-ff", "-o", str(d / "tr"), str(BIN), "fly", str(mission), "--speed", "max",
             "--log-root", str(d / "logs"), *extra],
            capture_output=True, timeout=150,
        )
        assert r.returncode == 0, r.stderr.decode()[-2000:]
        calls[name] = main_thread_calls(d)
        ticks = sum(1 for _ in open(only_dir(d / "logs") / "autopilot.csv")) - 1
    plain, view = calls["plain"], calls["view"]
    # Per tick: one receive of the batch (its LOCAL_POSITION_NED rides in the same read; the
    # last batch ends the flight and has no row), one send, the CPU-time clock reads; the
    # same with and without the viewer.
    assert plain["recvfrom"] == view["recvfrom"] == ticks + 1, (plain, view, ticks)
    for per_tick in ("sendto", "clock_gettime"):
        assert plain[per_tick] == view[per_tick], (per_tick, plain, view)
    # Everything else (start-up: the listener, the viewer's threads; exit: the VIEW lines in
    # stderr and events.log) is a few dozen calls in all, not per tick.
    per_run = {k for k in plain.keys() | view.keys() if k not in ("recvfrom", "wait", "sendto", "clock_gettime")}
    extra = sum(view[k] for k in per_run) - sum(plain[k] for k in per_run)
    assert 0 <= extra < 100, (extra, plain, view)
    assert extra < ticks / 100
    print(f"\ntick syscalls over {ticks} ticks: plain {dict(plain.most_common(4))}, view {dict(view.most_common(4))}; {extra} more outside the ticks")
