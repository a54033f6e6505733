"""`python -m qball.campaign bench`: how fast flights go, in the figures of issue 14.

- `fly-inprocess`: the CLI's own wall time of one flight (`wall_time_s` of `--json`:
  the flight and its metrics, process start-up aside), median of several runs;
- one flight through the package: `qball.fly(..., log=False)` end to end in Python
  (median), its ratio to the CLI's, and the per-flight overhead (the call's time less the
  flight's own `wall_time_s`);
- campaign throughput: flights/s on each worker count, on the local thread pool and (with
  `--ray`) as Ray tasks on a local instance (its start-up timed apart).

Every figure is printed with the machine's load average at the start, since a shared
machine moves them.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

from . import fly


class _NullSink:
    def __init__(self) -> None:
        self.rows: List[Dict[str, Any]] = []

    def start(self) -> None:
        pass

    def write(self, row: Dict[str, Any]) -> None:
        self.rows.append(row)


def _flights(mission: str, n: int) -> List[Dict[str, Any]]:
    return [{"id": f"b{i}", "point": 0, "mission": mission, "controller": "lars", "seed": i + 1,
             "sample": {}, "overrides": {}} for i in range(n)]


def bench(mission: str, n: int, workers: List[int], with_ray: bool, autopilot: Optional[Path],
          rounds: int = 3) -> Dict[str, Any]:
    from .campaign import RAY_NICENESS_ENV, _run_local, _run_ray

    out: Dict[str, Any] = {"mission": mission, "flights": n, "rounds": rounds, "loadavg_start": os.getloadavg()}
    exe = autopilot or Path(__file__).resolve().parents[2] / "target" / "release" / "autopilot"
    if not exe.exists():
        exe = Path("target/release/autopilot")
    mission_file = Path("mission/missions") / f"{mission}.toml"
    if exe.exists() and mission_file.exists():
        walls = []
        for seed in range(1, 8):
            p = subprocess.run([str(exe), "fly-inprocess", str(mission_file), "--seed", str(seed), "--json"],
                               capture_output=True, text=True, timeout=120)
            if p.returncode == 0:
                walls.append(json.loads(p.stdout)["wall_time_s"])
        if walls:
            out["cli_wall_median_s"] = statistics.median(walls)
    calls, inner, sim = [], [], 0.0
    fly(mission, log=False)  # warm: the first call reads the mission tables
    for seed in range(1, 16):
        t = time.perf_counter()
        f = fly(mission, "lars", seed, log=False)
        calls.append(time.perf_counter() - t)
        inner.append(f.metrics["wall_time_s"])
        sim = f.metrics["sim_time_s"]
    out["sim_time_s"] = sim
    out["package_call_median_s"] = statistics.median(calls)
    out["package_overhead_median_s"] = statistics.median(c - w for c, w in zip(calls, inner))
    out["package_flight_median_s"] = statistics.median(inner)
    if "cli_wall_median_s" in out:
        out["package_speed_vs_cli"] = out["cli_wall_median_s"] / out["package_call_median_s"]
    out["real_time_factor_per_core"] = sim / out["package_call_median_s"]
    # Throughput: local and Ray alternate in each round, so a change of load on a shared
    # machine hits both alike; the figures are medians over the rounds, and the Ray/local
    # ratio is the median of the per-round ratios. Ray's start-up is timed apart.
    for w in workers:
        ray = None
        if with_ray:
            import ray as ray_mod

            ray = ray_mod
            os.environ.setdefault(RAY_NICENESS_ENV, "0")  # as the local threads (see _run_ray)
            t = time.perf_counter()
            ray.init(num_cpus=w, include_dashboard=False, log_to_driver=False)
            out[f"ray_{w}_init_s"] = time.perf_counter() - t
        try:
            if ray is not None:  # start the workers (each imports qball once)
                _run_ray(_flights(mission, 2 * w), "local", w, 1, _NullSink())  # type: ignore[arg-type]
            loc, rr, inner_l, inner_r = [], [], [], []
            for _ in range(rounds):
                sink = _NullSink()
                t = time.perf_counter()
                _run_local(_flights(mission, n), w, sink)  # type: ignore[arg-type]
                loc.append(n / (time.perf_counter() - t))
                inner_l.append(statistics.median(r["wall_time_s"] for r in sink.rows))
                if ray is not None:
                    sink = _NullSink()
                    t = time.perf_counter()
                    _run_ray(_flights(mission, n), "local", w, None, sink)  # type: ignore[arg-type]
                    rr.append(n / (time.perf_counter() - t))
                    inner_r.append(statistics.median(r["wall_time_s"] for r in sink.rows))
            out[f"local_{w}_flights_per_s"] = statistics.median(loc)
            out[f"local_{w}_flight_median_s"] = statistics.median(inner_l)
            if rr:
                out[f"ray_{w}_flights_per_s"] = statistics.median(rr)
                out[f"ray_{w}_flight_median_s"] = statistics.median(inner_r)
                out[f"ray_{w}_vs_local"] = statistics.median(a / b for a, b in zip(rr, loc))
        finally:
            if ray is not None:
                ray.shutdown()
    out["loadavg_end"] = os.getloadavg()
    if len(workers) >= 2:
        out["local_scaling"] = out[f"local_{workers[-1]}_flights_per_s"] / out[f"local_{workers[0]}_flights_per_s"]
    for k, v in out.items():
        print(f"{k:32s} {v:.4g}" if isinstance(v, float) else f"{k:32s} {v}")
    return out
