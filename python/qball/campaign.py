"""Campaigns: many perturbed flights from one spec, on every local core.

    python -m qball.campaign run SPEC.toml --out DIR [--workers N] [--resume]
    python -m qball.campaign flights SPEC.toml          # list the flights, fly nothing

A spec is missions x controllers x seeds x sample points of perturbation axes:

    [campaign]
    name = "smoke"
    master_seed = 7                 # one spec always gives the same flights
    missions = ["table6-setpoint"]
    controllers = ["lars", "rgtc"]
    seeds = [1, 2]
    sampler = "lhs"                 # "grid" (product of the axes' grids), "random", "lhs"
    samples = 8                     # points for "random" / "lhs"

    [[axis]]
    key = "sim.actual.true_mass_kg" # a dotted key of `autopilot config --print`
    uniform = [1.2, 1.7]            # or normal = [mean, sd], or grid = [...]
    # mode = "scale"                # multiply the default (arrays element-wise) instead of set

Each flight is a row: its inputs (mission, controller, seed, every sampled override) and
its metrics. Rows are appended to DIR/rows.jsonl as they finish (flushed, so Ctrl-C loses
no finished row; `--resume` skips the flights already there) and written to
DIR/flights.parquet at the end (pyarrow). Every row replays exactly with
`qball.fly(row["mission"], row["controller"], row["seed"], overrides=row["overrides"])`.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import itertools
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional

import numpy as np

from . import ConfigError, MissionError, config, fly

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]


class SpecError(ValueError):
    """A campaign spec that cannot be used (names the key)."""


@dataclass(frozen=True)
class Axis:
    key: str
    kind: str  # "grid" | "uniform" | "normal"
    values: tuple
    mode: str = "set"  # "set" | "scale"


@dataclass
class Spec:
    name: str
    master_seed: int
    missions: List[str]
    controllers: List[str]
    seeds: List[int]
    sampler: str
    samples: int
    axes: List[Axis] = field(default_factory=list)


def _get(d: dict, key: str, where: str, kind, default=None, required=False):
    if key not in d:
        if required:
            raise SpecError(f"{where}.{key}: missing")
        return default
    v = d[key]
    if not isinstance(v, kind) or isinstance(v, bool) and kind is not bool:
        raise SpecError(f"{where}.{key}: expected {getattr(kind, '__name__', kind)}, got {v!r}")
    return v


def parse_spec(text: str) -> Spec:
    """Parses and checks a spec (every key named in its error)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"spec: {e}") from None
    unknown = set(doc) - {"campaign", "axis"}
    if unknown:
        raise SpecError(f"spec: unknown table(s) {sorted(unknown)} (known: campaign, axis)")
    c = _get(doc, "campaign", "spec", dict, required=True)
    known = {"name", "master_seed", "missions", "controllers", "seeds", "sampler", "samples"}
    if set(c) - known:
        raise SpecError(f"campaign: unknown key(s) {sorted(set(c) - known)}")
    spec = Spec(
        name=_get(c, "name", "campaign", str, "campaign"),
        master_seed=_get(c, "master_seed", "campaign", int, 0),
        missions=_get(c, "missions", "campaign", list, required=True),
        controllers=_get(c, "controllers", "campaign", list, ["lars", "rgtc"]),
        seeds=_get(c, "seeds", "campaign", list, [1]),
        sampler=_get(c, "sampler", "campaign", str, "grid"),
        samples=_get(c, "samples", "campaign", int, 1),
    )
    if spec.sampler not in ("grid", "random", "lhs"):
        raise SpecError(f"campaign.sampler: '{spec.sampler}' (expected grid, random or lhs)")
    for i, ctl in enumerate(spec.controllers):
        if ctl not in ("lars", "rgtc"):
            raise SpecError(f"campaign.controllers[{i}]: '{ctl}' (expected lars or rgtc)")
    for i, s in enumerate(spec.seeds):
        if not isinstance(s, int) or isinstance(s, bool) or s < 0:
            raise SpecError(f"campaign.seeds[{i}]: {s!r} is not a seed (integer >= 0)")
    if not spec.missions:
        raise SpecError("campaign.missions: empty")
    if spec.samples < 1:
        raise SpecError(f"campaign.samples: {spec.samples} (must be >= 1)")
    defaults = config()
    for i, a in enumerate(_get(doc, "axis", "spec", list, [])):
        where = f"axis[{i}]"
        if not isinstance(a, dict):
            raise SpecError(f"{where}: expected a table")
        extra = set(a) - {"key", "grid", "uniform", "normal", "mode"}
        if extra:
            raise SpecError(f"{where}: unknown key(s) {sorted(extra)}")
        key = _get(a, "key", where, str, required=True)
        kinds = [k for k in ("grid", "uniform", "normal") if k in a]
        if len(kinds) != 1:
            raise SpecError(f"{where} ({key}): give exactly one of grid, uniform, normal")
        kind = kinds[0]
        vals = a[kind]
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"{where}.{kind} ({key}): expected a non-empty list")
        if kind in ("uniform", "normal") and (
            len(vals) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        ):
            raise SpecError(f"{where}.{kind} ({key}): expected [two numbers]")
        if kind == "uniform" and not vals[0] <= vals[1]:
            raise SpecError(f"{where}.uniform ({key}): low {vals[0]} above high {vals[1]}")
        mode = _get(a, "mode", where, str, "set")
        if mode not in ("set", "scale"):
            raise SpecError(f"{where}.mode ({key}): '{mode}' (expected set or scale)")
        if kind != "grid" and spec.sampler == "grid":
            raise SpecError(f"{where} ({key}): a {kind} axis needs sampler random or lhs")
        if kind == "grid" and spec.sampler != "grid":
            raise SpecError(f"{where} ({key}): a grid axis needs sampler grid")
        if _lookup(defaults, key) is None:
            raise SpecError(f"{where}.key: '{key}' is not a configuration key")
        spec.axes.append(Axis(key, kind, tuple(vals), mode))
    return spec


def _lookup(cfg: dict, key: str):
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _points(spec: Spec) -> List[Dict[str, float]]:
    """The sample points (axis key -> value), deterministic in the master seed."""
    if not spec.axes:
        return [{}]
    if spec.sampler == "grid":
        return [dict(zip([a.key for a in spec.axes], combo)) for combo in itertools.product(*[a.values for a in spec.axes])]
    rng = np.random.Generator(np.random.PCG64(spec.master_seed))
    n, d = spec.samples, len(spec.axes)
    if spec.sampler == "lhs":
        # One stratum per sample on each axis, the strata shuffled per axis.
        u = (np.stack([rng.permutation(n) for _ in range(d)], axis=1) + rng.random((n, d))) / n
    else:
        u = rng.random((n, d))
    out = []
    for row in u:
        p = {}
        for a, q in zip(spec.axes, row):
            if a.kind == "uniform":
                p[a.key] = float(a.values[0] + q * (a.values[1] - a.values[0]))
            else:  # normal, by its inverse CDF so LHS strata carry over
                from statistics import NormalDist

                p[a.key] = float(NormalDist(a.values[0], a.values[1]).inv_cdf(min(max(q, 1e-12), 1 - 1e-12)))
        out.append(p)
    return out


def _overrides(spec: Spec, point: Dict[str, Any], defaults: dict) -> Dict[str, Any]:
    ov = {}
    for a in spec.axes:
        v = point[a.key]
        if a.mode == "scale":
            base = _lookup(defaults, a.key)
            v = [float(b) * v for b in base] if isinstance(base, list) else float(base) * v
        ov[a.key] = v
    return ov


def flights(spec: Spec) -> List[Dict[str, Any]]:
    """Every flight of the spec, in a fixed order, each with a stable id."""
    defaults = config()
    out = []
    for p_i, point in enumerate(_points(spec)):
        ov = _overrides(spec, point, defaults)
        for m in spec.missions:
            for c in spec.controllers:
                for s in spec.seeds:
                    key = json.dumps([m, c, s, ov], sort_keys=True)
                    fid = hashlib.sha256(key.encode()).hexdigest()[:16]
                    out.append({"id": fid, "point": p_i, "mission": m, "controller": c, "seed": s,
                                "sample": point, "overrides": ov})
    return out


def fly_one(f: Dict[str, Any]) -> Dict[str, Any]:
    """One flight's row: its inputs and metrics (an error is a row too)."""
    row = dict(f)
    try:
        r = fly(f["mission"], f["controller"], f["seed"], overrides=f["overrides"], log=False)
        row["metrics"] = {k: v for k, v in r.metrics.items() if k not in ("wall_time_s", "real_time_factor")}
        row["wall_time_s"] = r.metrics["wall_time_s"]
        row["error"] = None
    except (ConfigError, MissionError) as e:
        row["metrics"] = None
        row["wall_time_s"] = 0.0
        row["error"] = str(e)
    return row


def _drop_cut_line(rows_path: Path) -> None:
    """A kill mid-write leaves a last line without its newline: drop it (that
    flight runs again) so the rows appended next start on a line of their own."""
    if not rows_path.exists():
        return
    data = rows_path.read_bytes()
    if data and not data.endswith(b"\n"):
        keep = data.rfind(b"\n") + 1
        with rows_path.open("r+b") as fh:
            fh.truncate(keep)


def _done_ids(rows_path: Path) -> set:
    done = set()
    if rows_path.exists():
        with rows_path.open(encoding="utf-8") as fh:
            for line in fh:
                try:
                    done.add(json.loads(line)["id"])
                except (json.JSONDecodeError, KeyError):
                    continue  # a line cut by a kill mid-write: that flight runs again
    return done


def run(spec: Spec, out: Path, workers: Optional[int] = None, resume: bool = False,
        progress: bool = True) -> Path:
    """Flies every flight not yet in `out`; returns the rows file."""
    out.mkdir(parents=True, exist_ok=True)
    rows_path = out / "rows.jsonl"
    if rows_path.exists() and not resume:
        raise SpecError(f"{rows_path} exists: pass --resume to continue it, or another --out")
    todo_all = flights(spec)
    _drop_cut_line(rows_path)
    done = _done_ids(rows_path)
    todo = [f for f in todo_all if f["id"] not in done]
    workers = workers or os.cpu_count() or 1
    t0, n_done, n_fail = time.monotonic(), 0, 0
    with rows_path.open("a", encoding="utf-8") as fh, cf.ThreadPoolExecutor(workers) as pool:
        futures = [pool.submit(fly_one, f) for f in todo]
        try:
            for fut in cf.as_completed(futures):
                row = fut.result()
                fh.write(json.dumps(row, sort_keys=True) + "\n")
                fh.flush()
                n_done += 1
                n_fail += row["error"] is not None or not (row["metrics"] or {}).get("completed", False)
                if progress:
                    dt = time.monotonic() - t0
                    rate = n_done / dt if dt > 0 else 0.0
                    eta = (len(todo) - n_done) / rate if rate > 0 else float("inf")
                    print(f"\r{len(done) + n_done}/{len(todo_all)} flights, {rate:.1f}/s, "
                          f"ETA {eta:.0f} s, {n_fail} failed", end="", file=sys.stderr, flush=True)
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            raise
    if progress:
        print(file=sys.stderr)
    return rows_path


def read_rows(rows_path: Path) -> List[Dict[str, Any]]:
    with rows_path.open(encoding="utf-8") as fh:
        rows = [json.loads(l) for l in fh if l.strip()]
    return sorted(rows, key=lambda r: r["id"])


def flat_row(row: Dict[str, Any]) -> Dict[str, Any]:
    """One table row: inputs, sampled values and the scalar metrics (per phase: RMS and max)."""
    out = {k: row[k] for k in ("id", "point", "mission", "controller", "seed", "error", "wall_time_s")}
    out["overrides"] = json.dumps(row["overrides"], sort_keys=True)
    for k, v in row["sample"].items():
        out[f"sample.{k}"] = v
    m = row["metrics"] or {}
    for k, v in m.items():
        if isinstance(v, (int, float, bool)) or v is None:
            out[k] = v
    for p in m.get("phases", []):
        out[f"{p['name']}.rms_error_m"] = p["rms_error_m"]
        out[f"{p['name']}.max_error_m"] = p["max_error_m"]
    return out


def write_parquet(rows: List[Dict[str, Any]], path: Path) -> bool:
    """flights.parquet (pyarrow); False when pyarrow is not installed."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        return False
    table = pa.Table.from_pylist([flat_row(r) for r in rows])
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


def main(argv: Optional[Iterable[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m qball.campaign")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly a spec's flights")
    r.add_argument("spec", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    r.add_argument("--resume", action="store_true")
    ls = sub.add_parser("flights", help="list a spec's flights as JSON lines")
    ls.add_argument("spec", type=Path)
    a = ap.parse_args(list(argv) if argv is not None else None)
    try:
        spec = parse_spec(a.spec.read_text(encoding="utf-8"))
        if a.cmd == "flights":
            for f in flights(spec):
                print(json.dumps(f, sort_keys=True))
            return 0
        rows_path = run(spec, a.out, a.workers, a.resume)
        rows = read_rows(rows_path)
        pq = a.out / "flights.parquet"
        wrote = write_parquet(rows, pq)
        print(f"{len(rows)} rows in {rows_path}" + (f" and {pq}" if wrote else " (pyarrow not installed: no parquet)"))
        return 0
    except (SpecError, ConfigError, OSError, UnicodeDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted: finished rows are kept; continue with --resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
