"""Campaigns (`python -m qball.campaign`): a spec always gives the same flights, rows
replay exactly with qball.fly, no finished row is lost on interruption, and bad specs are
refused naming the key."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

qball = pytest.importorskip("qball", reason="install it: scripts/python_pkg.sh")
from qball import campaign  # noqa: E402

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
    ],
)
def test_bad_specs_name_the_key(edit, says):
    with pytest.raises(campaign.SpecError) as e:
        campaign.parse_spec(SPEC.replace(*edit))
    assert says in str(e.value)
