"""`python -m qball.campaign run --ray`: the same flights as Ray tasks on a local instance
(`ray.init(num_cpus=2)`) give rows identical to the local thread pool's (the flight's
wall time aside), in shards, and a resumed Ray run completes a local one."""

import pytest

qball = pytest.importorskip("qball", reason="install it: scripts/python_pkg.sh")
ray = pytest.importorskip("ray", reason="pip install ray (tests/python/requirements.txt)")
from qball import campaign  # noqa: E402

SPEC = """
[campaign]
name = "ray-equality"
master_seed = 5
missions = ["table6-setpoint", "appendix-b-lissajous"]
controllers = ["lars", "rgtc"]
seeds = [1, 2]
sampler = "lhs"
samples = 3

[[axis]]
derived = "mass_scale"
uniform = [0.8, 1.2]

[[axis]]
derived = "noise_scale"
uniform = [0.0, 2.0]

[[axis]]
derived = "rotor_tilt_deg"
uniform = [0.0, 3.0]
"""


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_rows_are_the_local_rows(tmp_path, local_ray):
    spec = campaign.parse_spec(SPEC)
    local = campaign.read_rows(campaign.run(spec, tmp_path / "local", workers=2, progress=False))
    assert len(local) == 3 * 2 * 2 * 2 and all(r["error"] is None for r in local)
    # Shards of 5: several flights per task, the last shard short.
    on_ray = campaign.read_rows(campaign.run(spec, tmp_path / "ray", progress=False, ray_address="local", shard=5))
    assert [r["id"] for r in on_ray] == [r["id"] for r in local]
    assert _strip(on_ray) == _strip(local)
    assert all(r["wall_time_s"] > 0 for r in on_ray)


def test_ray_resumes_a_local_run(tmp_path, local_ray):
    spec = campaign.parse_spec(SPEC)
    out = tmp_path / "mixed"
    rows_path = campaign.run(spec, out, workers=2, progress=False)
    full = campaign.read_rows(rows_path)
    # A run cut after 9 rows (a lost driver), finished on Ray.
    lines = rows_path.read_text().splitlines()
    rows_path.write_text("\n".join(lines[:9]) + "\n")
    campaign.run(spec, out, resume=True, progress=False, ray_address="local")
    resumed = campaign.read_rows(rows_path)
    assert len(resumed) == len(full) == 24
    assert _strip(resumed) == _strip(full)


def test_a_killed_ray_worker_loses_no_row(tmp_path, local_ray):
    """SIGKILL one of the two Ray workers mid-campaign: Ray flies its shard again and the
    rows are the local run's, none missing, none twice."""
    import os
    import signal
    import threading
    import time

    spec = campaign.parse_spec(SPEC.replace("samples = 3", "samples = 6"))
    local = campaign.read_rows(campaign.run(spec, tmp_path / "local", workers=2, progress=False))

    @ray.remote(num_cpus=1)
    def pid():
        time.sleep(0.5)  # hold the CPU, so the two calls land on the two workers
        return os.getpid()

    pids = set(ray.get([pid.remote(), pid.remote()]))
    out = tmp_path / "ray"
    rows_path = out / "rows.jsonl"
    done = {}
    t = threading.Thread(target=lambda: done.update(
        path=campaign.run(spec, out, progress=False, ray_address="local", shard=4)))
    t.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (rows_path.exists() and rows_path.read_text().count("\n") >= 4):
        time.sleep(0.02)
    killed = 0
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
            killed += 1
            break
        except ProcessLookupError:
            continue
    t.join(timeout=300)
    assert killed == 1 and "path" in done
    on_ray = campaign.read_rows(rows_path)
    assert len(on_ray) == len(local) == 48
    assert _strip(on_ray) == _strip(local)
