"""Campaigns (`python -m qball.campaign`): a spec always gives the same flights, rows
replay exactly with qball.fly, no finished row is lost on interruption, and bad specs are
refused naming the key."""

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

qball = pytest.importorskip("qball", reason="install it: scripts/python_pkg.sh")
from qball import campaign, report  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

SPEC = """
[campaign]
name = "smoke"
master_seed = 11
missions = ["table6-setpoint"]
controllers = ["lars", "rgtc"]
seeds = [1, 2]
sampler = "lhs"
samples = 3

[[axis]]
key = "sim.actual.true_mass_kg"
uniform = [1.3, 1.6]

[[axis]]
key = "sim.actual.com_offset_m"
uniform = [0.0, 1.5]
mode = "scale"
"""


def test_a_spec_always_gives_the_same_flights():
    a = campaign.flights(campaign.parse_spec(SPEC))
    b = campaign.flights(campaign.parse_spec(SPEC))
    c = campaign.flights(campaign.parse_spec(SPEC.replace("master_seed = 11", "master_seed = 12")))
    assert len(a) == 3 * 2 * 2
    assert a == b
    assert [f["id"] for f in a] != [f["id"] for f in c]
    assert len({f["id"] for f in a}) == len(a)


def test_latin_hypercube_puts_one_sample_in_each_stratum():
    spec = campaign.parse_spec(SPEC.replace("samples = 3", "samples = 10"))
    pts = campaign._points(spec)
    mass = np.array([p["sim.actual.true_mass_kg"] for p in pts])
    strata = np.floor((mass - 1.3) / 0.3 * 10).astype(int)
    assert sorted(strata) == list(range(10))
    # The scale axis multiplies the default CoM offset vector.
    base = qball.config()["sim"]["actual"]["com_offset_m"]
    f = campaign.flights(spec)[0]
    k = f["sample"]["sim.actual.com_offset_m"]
    assert f["overrides"]["sim.actual.com_offset_m"] == pytest.approx([b * k for b in base])


def test_rows_replay_exactly_and_resume_loses_nothing(tmp_path):
    spec = campaign.parse_spec(SPEC)
    out = tmp_path / "run"
    rows_path = campaign.run(spec, out, workers=2, progress=False)
    rows = campaign.read_rows(rows_path)
    assert len(rows) == 12 and all(r["error"] is None for r in rows)
    # Every row replays exactly through qball.fly.
    r = rows[5]
    again = qball.fly(r["mission"], r["controller"], r["seed"], overrides=r["overrides"], log=False)
    assert {k: v for k, v in again.metrics.items() if k not in ("wall_time_s", "real_time_factor")} == r["metrics"]
    # Interrupted: keep 7 rows and a line cut mid-write; --resume flies the other 5 only.
    lines = rows_path.read_text().splitlines()
    rows_path.write_text("\n".join(lines[:7]) + "\n" + lines[7][:40])
    campaign.run(spec, out, workers=2, resume=True, progress=False)
    resumed = campaign.read_rows(rows_path)
    assert [x["id"] for x in resumed] == [x["id"] for x in rows]
    assert [x["metrics"] for x in resumed] == [x["metrics"] for x in rows]
    with pytest.raises(campaign.SpecError, match="--resume"):
        campaign.run(spec, out, workers=1, progress=False)


def test_the_cli_writes_rows_and_parquet(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.replace("seeds = [1, 2]", "seeds = [1]").replace('controllers = ["lars", "rgtc"]', 'controllers = ["lars"]'))
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "qball.campaign", "run", str(spec), "--out", str(out), "--workers", "2"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    t = pq.read_table(out / "flights.parquet").to_pylist()
    assert len(t) == 3
    rows = {r["id"]: r for r in campaign.read_rows(out / "rows.jsonl")}
    for row in t:
        assert row["landing_error_m"] == rows[row["id"]]["metrics"]["landing_error_m"]
        assert json.loads(row["overrides"]) == rows[row["id"]]["overrides"]


@pytest.mark.parametrize(
    "edit,says",
    [
        (("[campaign]", "[campaing]"), "unknown table"),
        (('missions = ["table6-setpoint"]', "missions = []"), "campaign.missions"),
        (('controllers = ["lars", "rgtc"]', 'controllers = ["pid"]'), "campaign.controllers[0]"),
        (('sampler = "lhs"', 'sampler = "sobol"'), "campaign.sampler"),
        (("seeds = [1, 2]", "seeds = [-1]"), "campaign.seeds[0]"),
        (('key = "sim.actual.true_mass_kg"', 'key = "sim.actual.true_mas_kg"'), "axis[0].key"),
        (("uniform = [1.3, 1.6]", "uniform = [1.6, 1.3]"), "axis[0].uniform"),
        (("uniform = [1.3, 1.6]", "grid = [1.3, 1.6]"), "axis[0]"),
        (('mode = "scale"', 'mode = "times"'), "axis[1].mode"),
        (("samples = 3", "samples = 0"), "campaign.samples"),
        (('key = "sim.actual.com_offset_m"', 'derived = "com_offset_scal"'), "axis[1].derived"),
        (('key = "sim.actual.com_offset_m"', 'derived = "com_offset_scale"'), "axis[1].mode"),
        (('key = "sim.actual.com_offset_m"\nuniform = [0.0, 1.5]\nmode = "scale"',
          'derived = "mass_scale"\nuniform = [0.9, 1.1]'), "already sets"),
        (("uniform = [1.3, 1.6]", "uniform = [-1.0, 1.6]"), "axis[0].key: sim.actual.true_mass_kg"),
        (('key = "sim.actual.com_offset_m"\nuniform = [0.0, 1.5]\nmode = "scale"',
          'derived = "actuator_tau_scale"\nuniform = [-2.0, -1.0]'), "rotor_bandwidth_radps"),
        (("uniform = [1.3, 1.6]", "choice = []"), "axis[0].choice"),
    ],
)
def test_bad_specs_name_the_key(edit, says):
    with pytest.raises(campaign.SpecError) as e:
        campaign.flights(campaign.parse_spec(SPEC.replace(*edit)))
    assert says in str(e.value)


DERIVED = """
[campaign]
missions = ["table6-setpoint"]
controllers = ["lars"]
sampler = "grid"

[[axis]]
derived = "%s"
grid = [%s]
"""


def _derived(name, value, **more):
    ov = campaign.derived_overrides({name: value, **more})
    return ov, qball.config(ov)


def test_each_derived_axis_writes_the_keys_it_documents():
    d = qball.config()
    sim = d["sim"]
    # noise_scale: every sensor σ × k, so each variance × k².
    ov, c = _derived("noise_scale", 2.0)
    assert sorted(ov) == sorted(campaign.NOISE_KEYS)
    for k in campaign.NOISE_KEYS:
        leaf = k.split(".")[-1]
        assert c["sim"]["sensors"][leaf] == pytest.approx(4.0 * sim["sensors"][leaf], rel=1e-12)
    # CoM offset: k × the actual vector; or a magnitude in a direction.
    ov, c = _derived("com_offset_scale", 2.0)
    assert c["sim"]["actual"]["com_offset_m"] == [2.0 * x for x in sim["actual"]["com_offset_m"]]
    ov, c = _derived("com_offset_m", 0.05, com_offset_azimuth_deg=90.0, com_offset_elevation_deg=0.0)
    assert c["sim"]["actual"]["com_offset_m"] == pytest.approx([0.0, 0.05, 0.0], abs=1e-15)
    ov, c = _derived("com_offset_azimuth_deg", 180.0, com_offset_elevation_deg=-90.0)
    assert np.linalg.norm(c["sim"]["actual"]["com_offset_m"]) == pytest.approx(np.linalg.norm(sim["actual"]["com_offset_m"]))
    assert c["sim"]["actual"]["com_offset_m"][2] == pytest.approx(-np.linalg.norm(sim["actual"]["com_offset_m"]))
    # rotor_tilt_deg: 3° more on each rotor, in the direction it leans already.
    ov, c = _derived("rotor_tilt_deg", 3.0)
    for a0, a1 in zip(sim["actual"]["rotor_axes"], c["sim"]["actual"]["rotor_axes"]):
        a0 = np.array(a0) / np.linalg.norm(a0)
        a1 = np.array(a1)
        assert np.linalg.norm(a1) == pytest.approx(1.0)
        assert np.degrees(np.arccos(a1[2]) - np.arccos(a0[2])) == pytest.approx(3.0, abs=1e-9)
        assert np.arctan2(a1[1], a1[0]) == pytest.approx(np.arctan2(a0[1], a0[0]), abs=1e-12)
    assert campaign.derived_overrides({"rotor_tilt_deg": 0.0}) == {}
    # actuator_tau_scale: τ = 1/ω_m × k.
    ov, c = _derived("actuator_tau_scale", 1.5)
    assert 1.0 / c["sim"]["actuator"]["rotor_bandwidth_radps"] == pytest.approx(1.5 / 15.0)
    # Steady wind: a horizontal force of that size and heading.
    ov, c = _derived("wind_n", 0.5, wind_heading_deg=90.0)
    assert c["sim"]["disturbance"]["force_world_n"] == pytest.approx([0.0, 0.5, 0.0], abs=1e-15)
    # Latency in whole physics steps (1 ms).
    ov, c = _derived("mocap_latency_ms", 12.4)
    assert c["sim"]["faults"]["mocap_latency_s"] == 0.012
    # Mass, inertia, gains.
    assert _derived("mass_scale", 1.3)[1]["sim"]["actual"]["true_mass_kg"] == pytest.approx(1.3 * 1.45)
    assert _derived("inertia_scale", 0.5)[1]["sim"]["actual"]["true_inertia_kgm2"] == pytest.approx(
        [0.5 * x for x in sim["actual"]["true_inertia_kgm2"]])
    c = _derived("lars_gain_scale", 0.8)[1]
    assert c["autopilot"]["lars"]["xi3"]["k2"] == pytest.approx(0.8 * d["autopilot"]["lars"]["xi3"]["k2"])
    assert len(campaign.derived_overrides({"lars_gain_scale": 0.8})) == 12
    c = _derived("rgtc_gain_scale", 1.2)[1]
    assert c["autopilot"]["rgtc"]["k_omega"] == pytest.approx(1.2 * d["autopilot"]["rgtc"]["k_omega"])
    # Every derived name parses as an axis and gives flights.
    for name, (_, nominal, _) in campaign.DERIVED.items():
        v = 1.0 if nominal is None else max(nominal, 0.5)
        spec = campaign.parse_spec(DERIVED % (name, v))
        (f,) = campaign.flights(spec)
        assert f["sample"] == {name: v} and f["overrides"]


def test_a_derived_axis_changes_the_flight_it_should():
    # Zero noise through noise_scale flies exactly as the exact-sensor switch (noise = false).
    a = qball.fly("table6-setpoint", "lars", 4, overrides=campaign.derived_overrides({"noise_scale": 0.0}), log=False)
    b = qball.fly("table6-setpoint", "lars", 4, overrides={"sim.sensors.noise": False}, log=False)
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_time_s", "real_time_factor")}  # noqa: E731
    assert strip(a.metrics) == strip(b.metrics)
    # A steady 0.6 N wind along +y pushes the take-off toward +y (LARS rejects it later).
    w = qball.fly("table6-setpoint", "rgtc", 4, overrides=campaign.derived_overrides({"wind_n": 0.6, "wind_heading_deg": 90.0}), log=True)
    n = qball.fly("table6-setpoint", "rgtc", 4, log=True)
    k = min(len(w.log), len(n.log))
    shift = np.mean(w.log.pos[:k, 1] - n.log.pos[:k, 1])
    assert shift > 0.02, shift


def test_an_optional_key_is_an_axis_too():
    spec = campaign.parse_spec(DERIVED.replace("derived", "key") % ("sim.faults.mocap_dropout_start_s", "10.0"))
    (f,) = campaign.flights(spec)
    assert qball.config(f["overrides"])["sim"]["faults"]["mocap_dropout_start_s"] == 10.0


def test_oat_and_choice_samplers():
    spec = campaign.parse_spec(SPEC.replace('sampler = "lhs"', 'sampler = "oat"')
                               .replace("uniform = [1.3, 1.6]", "grid = [1.3, 1.5, 1.6]")
                               .replace("uniform = [0.0, 1.5]", "grid = [0.0, 2.0]"))
    pts = campaign._points(spec)
    assert pts == [{}, {"sim.actual.true_mass_kg": 1.3}, {"sim.actual.true_mass_kg": 1.5},
                   {"sim.actual.true_mass_kg": 1.6}, {"sim.actual.com_offset_m": 0.0}, {"sim.actual.com_offset_m": 2.0}]
    spec = campaign.parse_spec(SPEC.replace("samples = 3", "samples = 10")
                               + '\n[[axis]]\nkey = "sim.actuator.lead"\nchoice = [true, false]\n')
    leads = [p["sim.actuator.lead"] for p in campaign._points(spec)]
    assert leads.count(True) == 5 and leads.count(False) == 5  # LHS strata: an even split
    assert all(f["overrides"]["sim.actuator.lead"] is f["sample"]["sim.actuator.lead"] for f in campaign.flights(spec))


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_sigint_mid_campaign_loses_no_finished_row_and_resume_completes_it(tmp_path):
    text = SPEC.replace("samples = 3", "samples = 10").replace('missions = ["table6-setpoint"]', 'missions = ["table6-circle"]')
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(text)
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "qball.campaign", "run", str(spec_path), "--out", str(out), "--workers", "2",
           "--no-report"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rows_path = out / "rows.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if rows_path.exists() and rows_path.read_text().count("\n") >= 6:
            break
        time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "--resume" in err
    # The live progress line: done of total, flights/s (tqdm's rate), failures so far.
    assert "/40 [" in err and "flight/s" in err and "failed=" in err, err
    kept = campaign.read_rows(rows_path)
    assert 6 <= len(kept) < 40, len(kept)  # stopped early, with every row it had finished
    assert rows_path.read_text().endswith("\n")
    p = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    resumed = campaign.read_rows(rows_path)
    assert len(resumed) == 40 and len({r["id"] for r in resumed}) == 40
    once = campaign.read_rows(campaign.run(campaign.parse_spec(text), tmp_path / "once", workers=2, progress=False))
    assert _strip(resumed) == _strip(once)
    # The rows kept at the interruption are those of the single run, untouched.
    by_id = {r["id"]: r for r in _strip(once)}
    assert all(by_id[r["id"]] == r for r in _strip(kept))


def test_report_has_every_axis_and_its_replay_commands_reproduce_the_row(tmp_path):
    pytest.importorskip("matplotlib")
    spec = campaign.parse_spec(SPEC.replace("samples = 3", "samples = 4") + '\n[[axis]]\nderived = "rotor_tilt_deg"\nuniform = [0.0, 3.0]\n')
    out = tmp_path / "r"
    campaign.run(spec, out, workers=2, progress=False)
    path = report.write_report(out, worst=2)
    md = path.read_text()
    for axis in ("sim.actual.true_mass_kg", "sim.actual.com_offset_m", "rotor_tilt_deg"):
        assert f"## {axis}" in md
        png = out / f"axis_{report._slug(axis)}.png"
        assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert "LARS success" in md and "RGTC success" in md and "Where each controller starts to fail" in md
    rows = {r["id"]: r for r in campaign.read_rows(out / "rows.jsonl")}
    assert md.count("qball.fly(") == 4  # two worst flights per controller
    # The first listed worst flight: its Python call and its CLI command give the row's metrics.
    line = next(l.strip() for l in md.splitlines() if l.strip().startswith("qball.fly("))
    cli = next(l.strip() for l in md.splitlines() if "fly-inprocess" in l)
    rid = next(l for l in md.splitlines() if l.startswith("- `")).split("`")[1]
    row = rows[rid]
    again = eval(line, {"qball": qball})  # the printed call, as a user pastes it
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_time_s", "real_time_factor")}  # noqa: E731
    assert strip(again.metrics) == row["metrics"]
    exe = os.environ.get("AUTOPILOT_BIN", str(REPO / "target" / "release" / "autopilot"))
    if not Path(exe).exists():
        pytest.skip(f"{exe} not built (cargo build --release)")
    argv = shlex.split(cli)
    argv[0] = exe
    p = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=Path.cwd())
    assert p.returncode == 0, p.stderr
    assert strip(json.loads(p.stdout)) == row["metrics"]
