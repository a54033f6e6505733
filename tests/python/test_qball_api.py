"""The `qball` Python package (python/, PyO3): one in-process flight per call.

Installed into .venv by `scripts/python_pkg.sh` (scripts/test.sh runs it). The
metrics must be those `autopilot fly-inprocess --json` prints for the same
flight, the log must be the data those metrics were computed from, and bad
input must raise an exception that names the key, never crash.
"""

import json
import os
import subprocess
import threading
import tomllib
from pathlib import Path

import numpy as np
import pytest

qball = pytest.importorskip("qball", reason="install it: scripts/python_pkg.sh")

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("AUTOPILOT_BIN") or REPO / "target" / "release" / "autopilot")
MISSIONS = REPO / "mission" / "missions"

# Wall-clock figures differ between any two runs; everything else must not.
WALL_KEYS = {"wall_time_s", "real_time_factor"}


def cli_metrics(mission: str, controller: str, seed: int, config: Path | None = None) -> dict:
    args = [str(BIN)]
    if config is not None:
        args += ["--config", str(config)]
    args += ["fly-inprocess", str(MISSIONS / f"{mission}.toml"), "--controller", controller,
             "--seed", str(seed), "--json"]
    out = subprocess.run(args, check=True, capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout)


def strip_wall(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in WALL_KEYS}


def test_missions_are_the_shipped_files():
    names = qball.missions()
    assert sorted(names) == sorted(p.stem for p in MISSIONS.glob("*.toml"))
    for n in names:
        assert qball.mission_toml(n) == (MISSIONS / f"{n}.toml").read_text()


@pytest.mark.parametrize("controller,seed", [("lars", 1), ("rgtc", 3)])
def test_metrics_equal_fly_inprocess_json(controller, seed):
    f = qball.fly("appendix-b-lissajous", controller=controller, seed=seed)
    want = cli_metrics("appendix-b-lissajous", controller, seed)
    assert strip_wall(f.metrics) == strip_wall(want)
    assert f.metrics["controller"] == controller and f.metrics["completed"]


def test_the_log_is_what_the_metrics_were_computed_from():
    f = qball.fly("appendix-b-vertical-circle", seed=2)
    log = f.log
    assert log.pos.shape == (len(log), 3) and log.rotor_n.shape == (len(log), 4)
    # 500 Hz control: one row per 2 ms tick, from t = 0 to the end of the flight.
    assert np.allclose(np.diff(log.time), 0.002, atol=1e-12)
    assert abs(log.time[-1] - f.metrics["sim_time_s"]) < 0.01
    # Phases appear in mission order.
    codes = [c for i, c in enumerate(log.phase) if i == 0 or c != log.phase[i - 1]]
    assert [qball.PHASES[c] for c in codes] == ["takeoff", "transfer", "track", "land", "done"][: len(codes)]
    # Each phase's RMS and largest error, recomputed from the log's set-point and truth.
    for p in f.metrics["phases"]:
        sel = np.array([n == p["name"] for n in log.phase_names()])
        e = np.linalg.norm(log.sp_pos[sel] - log.pos[sel], axis=1)
        assert abs(np.sqrt(np.mean(e**2)) - p["rms_error_m"]) < 1e-9, p["name"]
        assert abs(e.max() - p["max_error_m"]) < 1e-9, p["name"]
    # Quaternions are unit; the estimate exists once the sensors have spoken.
    assert np.allclose(np.linalg.norm(log.quat, axis=1), 1.0, atol=1e-9)
    assert np.isfinite(log.est_pos[50:]).all()
    # The rotor forces stay within [0, f_max].
    f_max = qball.config()["sim"]["vehicle"]["rotor_max_n"]
    assert log.rotor_n.min() >= 0.0 and log.rotor_n.max() <= f_max + 1e-9


def test_same_seed_same_flight_bit_for_bit():
    a = qball.fly("table6-circle", seed=5)
    b = qball.fly("table6-circle", seed=5)
    c = qball.fly("table6-circle", seed=6)
    assert a.log.data.tobytes() == b.log.data.tobytes()
    assert a.log.data.tobytes() != c.log.data.tobytes()


def test_overrides_are_the_config_keys(tmp_path):
    base = qball.config()
    m = base["sim"]["actual"]["true_mass_kg"]
    over = {"sim.actual.true_mass_kg": m * 1.1}
    assert qball.config(over)["sim"]["actual"]["true_mass_kg"] == pytest.approx(m * 1.1)
    f = qball.fly("table6-setpoint", seed=1, overrides=over)
    # The same flight from the CLI with the same key in a config file.
    cfg = tmp_path / "heavy.toml"
    cfg.write_text(f"[sim.actual]\ntrue_mass_kg = {m * 1.1!r}\n")
    assert strip_wall(f.metrics) == strip_wall(cli_metrics("table6-setpoint", "lars", 1, cfg))
    assert strip_wall(f.metrics) != strip_wall(qball.fly("table6-setpoint", seed=1).metrics)


def test_a_mission_as_a_dict_or_a_path_flies_the_same():
    name = "table6-setpoint"
    by_name = qball.fly(name, seed=1, log=False)
    by_dict = qball.fly(tomllib.loads(qball.mission_toml(name)), seed=1, log=False)
    by_path = qball.fly(MISSIONS / f"{name}.toml", seed=1, log=False)
    assert by_name.log is None
    assert strip_wall(by_name.metrics) == strip_wall(by_dict.metrics) == strip_wall(by_path.metrics)


@pytest.mark.parametrize(
    "overrides,says",
    [
        ({"sim.vehicle.mas_kg": 1.0}, "unknown key 'mas_kg'"),
        ({"nope.x": 1.0}, "unknown key 'nope'"),
        ({"sim.vehicle.mass_kg": "heavy"}, "sim.vehicle.mass_kg"),
        ({"sim.vehicle.mass_kg": -1.0}, "mass_kg"),
        ({"sim.vehicle.mass_kg": float("nan")}, "sim.vehicle.mass_kg"),
        ({"sim.vehicle.mass_kg": float("inf")}, "sim.vehicle.mass_kg"),
        ({"autopilot.controller": "pid"}, "autopilot.controller"),
        ({"sim.vehicle": 3.0}, "sim.vehicle"),
        ({"": 1.0}, "dotted key"),
        ({3: 1.0}, "dotted"),
        ([("sim.vehicle.mass_kg", 1.0)], "dict"),
    ],
)
def test_bad_overrides_raise_config_error_naming_the_key(overrides, says):
    with pytest.raises(qball.ConfigError) as e:
        qball.fly("table6-setpoint", overrides=overrides, log=False)
    assert says in str(e.value)


@pytest.mark.parametrize(
    "mission,args,exc",
    [
        ("no-such-mission", {}, qball.MissionError),
        ({"name": "x"}, {}, qball.MissionError),
        ({"name": "x", "takeoff": {"height_m": "high"}}, {}, qball.MissionError),
        (42, {}, qball.MissionError),
        ("table6-setpoint", {"controller": "pid"}, qball.ConfigError),
        ("table6-setpoint", {"seed": -1}, qball.ConfigError),
        ("table6-setpoint", {"seed": 1.5}, qball.ConfigError),
    ],
)
def test_bad_missions_and_arguments_raise(mission, args, exc):
    with pytest.raises(exc):
        qball.fly(mission, log=False, **args)


def test_the_gil_is_released_during_a_flight():
    # A Python thread counts while a flight runs: with the GIL held for the
    # whole flight it could not run a single bytecode in that time.
    count = 0
    stop = threading.Event()
    started = threading.Event()

    def counter():
        nonlocal count
        started.set()
        while not stop.is_set():
            count += 1

    t = threading.Thread(target=counter)
    t.start()
    started.wait()
    c0 = count
    qball.fly("appendix-b-lissajous", seed=1, log=False)
    c1 = count
    stop.set()
    t.join()
    assert c1 - c0 > 1000, f"the counter advanced {c1 - c0} times during the flight"


def test_threads_fly_in_parallel_with_the_same_results():
    serial = [strip_wall(qball.fly("table6-circle", seed=s, log=False).metrics) for s in (1, 2)]
    out = [None, None]

    def run(i, s):
        out[i] = strip_wall(qball.fly("table6-circle", seed=s, log=False).metrics)

    ts = [threading.Thread(target=run, args=(i, s)) for i, s in enumerate((1, 2))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert out == serial
