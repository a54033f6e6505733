"""Campaigns: many perturbed flights from one spec, on every local core or a Ray cluster.

    python -m qball.campaign run SPEC.toml --out DIR [--workers N] [--resume] [--ray [ADDRESS]]
    python -m qball.campaign flights SPEC.toml          # list the flights, fly nothing
    python -m qball.campaign report DIR                 # DIR/report.md and its PNGs
    python -m qball.campaign bench [--flights N]        # flights/s: 1 and 2 workers, local and Ray

A spec is missions x controllers x seeds x sample points of perturbation axes:

    [campaign]
    name = "smoke"
    master_seed = 7                 # one spec always gives the same flights
    missions = ["table6-setpoint"]
    controllers = ["lars", "rgtc"]
    seeds = [1, 2]
    sampler = "lhs"                 # "grid" (product of the axes' grids), "random", "lhs",
                                    # "oat" (each axis's grid alone, the others at default)
    samples = 8                     # points for "random" / "lhs"

    [[axis]]
    key = "sim.actual.true_mass_kg" # a dotted key of `autopilot config --print`
    uniform = [1.2, 1.7]            # or normal = [mean, sd], grid = [...] (grid, oat),
                                    # choice = [...] (random, lhs: one of the values)
    # mode = "scale"                # multiply the default (arrays element-wise) instead of set

    [[axis]]
    derived = "noise_scale"         # a perturbation that is not one key (DERIVED below)
    uniform = [0.0, 2.0]

Each flight is a row: its inputs (mission, controller, seed, every sampled value and the
overrides they make) and its metrics. Rows are appended to DIR/rows.jsonl as they finish
(flushed, so Ctrl-C or a lost worker loses no finished row; `--resume` skips the flights
already there) and written to DIR/flights.parquet at the end (pyarrow). Every row replays
exactly with `qball.fly(row["mission"], row["controller"], row["seed"],
overrides=row["overrides"])`, or `autopilot fly-inprocess` / `autopilot fly` with
`--config` a file of `qball.config_toml(row["overrides"])` (the report prints both).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional

import numpy as np

from . import ConfigError, MissionError, config, config_toml, fly

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]


class SpecError(ValueError):
    """A campaign spec that cannot be used (names the key)."""



#: Landed within this of the predicted point (and neither crashed nor cut short): a
#: success in the report and the progress line's failure count. Source: issue 14.
LANDING_TOLERANCE_M = 0.05

COM_KEY = "sim.actual.com_offset_m"
TILT_KEY = "sim.actual.rotor_axes"
WIND_KEY = "sim.disturbance.force_world_n"
#: The sensor noise variances `noise_scale` multiplies by k² (every σ × k): Table 3's σ_p,
#: σ_ṗ, σ_R and σ_ω, the marker noise (σ_p² by choice: the same cameras) and the
#: accelerometer's (a choice: the paper has none), so k = 0 is exact sensors.
NOISE_KEYS = [
    "sim.sensors.mocap_pos_var_m2",
    "sim.sensors.mocap_vel_var_m2ps2",
    "sim.sensors.mocap_rot_var_rad2",
    "sim.sensors.marker_pos_var_m2",
    "sim.sensors.gyro_var_rad2ps2",
    "sim.sensors.accel_var_m2ps4",
]
LARS_GAIN_KEYS = [f"autopilot.lars.{loop}.{k}" for loop in ("x", "y", "z", "xi1", "xi2", "xi3") for k in ("k1", "k2")]
RGTC_GAIN_KEYS = [f"autopilot.rgtc.{k}" for k in ("k_x", "k_v", "k_r", "k_omega")]

#: Perturbations that are not one configuration key: name -> (meaning, nominal value,
#: the keys it writes). The values are computed from the built-in defaults (the actual
#: model of (28)-(29)); docs/python.md lists them.
DERIVED: Dict[str, tuple] = {
    "mass_scale": ("true mass = k × the actual model's 1.45 kg", 1.0, ["sim.actual.true_mass_kg"]),
    "inertia_scale": ("true inertia = k × the actual model's diag(J)", 1.0, ["sim.actual.true_inertia_kgm2"]),
    "com_offset_scale": ("|CoM offset| = k × the actual model's 0.049 m", 1.0, [COM_KEY]),
    "com_offset_m": ("|CoM offset|, m", None, [COM_KEY]),
    "com_offset_azimuth_deg": ("CoM offset direction in the body x-y plane, from +x toward +y, deg "
                               "(default: the actual model's)", None, [COM_KEY]),
    "com_offset_elevation_deg": ("CoM offset direction above the body x-y plane, deg "
                                 "(default: the actual model's)", None, [COM_KEY]),
    "rotor_tilt_deg": ("extra tilt of every rotor, deg, added to its actual tilt (29) in the "
                       "direction it already leans", 0.0, [TILT_KEY]),
    "actuator_tau_scale": ("rotor time constant 1/ω_m of (26b) × k (the lead (27) stays tuned "
                           "for the nominal 15 rad/s)", 1.0, ["sim.actuator.rotor_bandwidth_radps"]),
    "noise_scale": ("every sensor noise σ × k (variances × k²): Table 3's and the "
                    "accelerometer's", 1.0, NOISE_KEYS),
    "wind_n": ("steady horizontal wind force, N (the disturbance force of the plant)", 0.0, [WIND_KEY]),
    "wind_heading_deg": ("its direction, from world +x toward +y, deg (default 0)", None, [WIND_KEY]),
    "mocap_latency_ms": ("motion-capture delivery delay, ms, rounded to whole physics steps", 0.0,
                         ["sim.faults.mocap_latency_s"]),
    "lars_gain_scale": ("every LARS gain k1, k2 (Table 1) × k", 1.0, LARS_GAIN_KEYS),
    "rgtc_gain_scale": ("RGTC's k_x, k_v, k_R, k_Ω × k", 1.0, RGTC_GAIN_KEYS),
}


@dataclass(frozen=True)
class Axis:
    name: str  # the dotted key, or the DERIVED name
    kind: str  # "grid" | "uniform" | "normal" | "choice"
    values: tuple
    mode: str = "set"  # "set" | "scale" (keys only)
    derived: bool = False

    @property
    def key(self) -> str:  # the name, kept for callers of the first version
        return self.name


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


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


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
    if spec.sampler not in ("grid", "random", "lhs", "oat"):
        raise SpecError(f"campaign.sampler: '{spec.sampler}' (expected grid, random, lhs or oat)")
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
    written: Dict[str, str] = {}  # config key -> the axis that writes it
    for i, a in enumerate(_get(doc, "axis", "spec", list, [])):
        where = f"axis[{i}]"
        if not isinstance(a, dict):
            raise SpecError(f"{where}: expected a table")
        extra = set(a) - {"key", "derived", "grid", "uniform", "normal", "choice", "mode"}
        if extra:
            raise SpecError(f"{where}: unknown key(s) {sorted(extra)}")
        if ("key" in a) == ("derived" in a):
            raise SpecError(f"{where}: give exactly one of key (a configuration key) or derived")
        derived = "derived" in a
        name = _get(a, "derived" if derived else "key", where, str, required=True)
        if derived and name not in DERIVED:
            raise SpecError(f"{where}.derived: '{name}' (known: {', '.join(DERIVED)})")
        kinds = [k for k in ("grid", "uniform", "normal", "choice") if k in a]
        if len(kinds) != 1:
            raise SpecError(f"{where} ({name}): give exactly one of grid, uniform, normal, choice")
        kind = kinds[0]
        vals = a[kind]
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"{where}.{kind} ({name}): expected a non-empty list")
        if kind in ("uniform", "normal") and (len(vals) != 2 or not all(_is_number(v) for v in vals)):
            raise SpecError(f"{where}.{kind} ({name}): expected [two numbers]")
        if kind == "uniform" and not vals[0] <= vals[1]:
            raise SpecError(f"{where}.uniform ({name}): low {vals[0]} above high {vals[1]}")
        if derived and not all(_is_number(v) for v in vals):
            raise SpecError(f"{where}.{kind} ({name}): a derived axis takes numbers")
        mode = _get(a, "mode", where, str, "set")
        if mode not in ("set", "scale"):
            raise SpecError(f"{where}.mode ({name}): '{mode}' (expected set or scale)")
        if derived and "mode" in a:
            raise SpecError(f"{where}.mode ({name}): a derived axis has no mode (it is its own scale)")
        if kind in ("uniform", "normal", "choice") and spec.sampler in ("grid", "oat"):
            raise SpecError(f"{where} ({name}): a {kind} axis needs sampler random or lhs")
        if kind == "grid" and spec.sampler not in ("grid", "oat"):
            raise SpecError(f"{where} ({name}): a grid axis needs sampler grid or oat (choice for random, lhs)")
        if not derived:
            base = _lookup(defaults, name)
            if mode == "scale" and not (_is_number(base) or isinstance(base, list)):
                raise SpecError(f"{where}.key: '{name}' has no numeric default to scale")
            try:  # the key exists and takes the first value (else the error names it)
                config({name: _scaled(base, vals[0]) if mode == "scale" else vals[0]})
            except ConfigError as e:
                raise SpecError(f"{where}.key: {e}") from None
        keys = DERIVED[name][2] if derived else [name]
        for k in keys:
            other = written.get(k)
            if other is not None and not (derived and DERIVED.get(other, (0, 0, [None]))[2] == keys):
                raise SpecError(f"{where} ({name}): writes {k}, which {other} already sets")
            written[k] = name
        if name in {ax.name for ax in spec.axes}:
            raise SpecError(f"{where} ({name}): a second axis of the same name")
        if {name, *{ax.name for ax in spec.axes}} >= {"com_offset_scale", "com_offset_m"}:
            raise SpecError(f"{where} ({name}): com_offset_scale and com_offset_m both set the magnitude")
        spec.axes.append(Axis(name, kind, tuple(vals), mode, derived))
    return spec


def _lookup(cfg: dict, key: str):
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _scaled(base, k):
    if isinstance(base, list):
        return [_scaled(b, k) for b in base]
    return float(base) * k


def _points(spec: Spec) -> List[Dict[str, Any]]:
    """The sample points (axis name -> value), deterministic in the master seed."""
    if not spec.axes:
        return [{}]
    names = [a.name for a in spec.axes]
    if spec.sampler == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*[a.values for a in spec.axes])]
    if spec.sampler == "oat":
        # The nominal flight once, then each axis's grid with the others at their defaults.
        pts: List[Dict[str, Any]] = [{}]
        for a in spec.axes:
            pts.extend({a.name: v} for v in a.values)
        return pts
    from statistics import NormalDist

    rng = np.random.Generator(np.random.PCG64(spec.master_seed))
    n, d = spec.samples, len(spec.axes)
    if spec.sampler == "lhs":
        # One stratum per sample on each axis, the strata shuffled per axis.
        u = (np.stack([rng.permutation(n) for _ in range(d)], axis=1) + rng.random((n, d))) / n
    else:
        u = rng.random((n, d))
    out = []
    for row in u:
        p: Dict[str, Any] = {}
        for a, q in zip(spec.axes, row):
            if a.kind == "uniform":
                p[a.name] = float(a.values[0] + q * (a.values[1] - a.values[0]))
            elif a.kind == "choice":  # stratum -> value, so LHS spreads the choices evenly
                p[a.name] = a.values[min(int(q * len(a.values)), len(a.values) - 1)]
            else:  # normal, by its inverse CDF so LHS strata carry over
                p[a.name] = float(NormalDist(a.values[0], a.values[1]).inv_cdf(min(max(q, 1e-12), 1 - 1e-12)))
        out.append(p)
    return out


def derived_overrides(values: Mapping[str, float], defaults: Optional[dict] = None) -> Dict[str, Any]:
    """The configuration overrides of derived-axis values (name -> value), from `defaults`
    (the built-in configuration as a dict; `qball.config()` when None)."""
    d = defaults if defaults is not None else config()
    g = lambda key: _lookup(d, key)  # noqa: E731
    ov: Dict[str, Any] = {}
    for name, k in values.items():
        if name not in DERIVED:
            raise SpecError(f"derived axis '{name}' (known: {', '.join(DERIVED)})")
        k = float(k)
        if name == "mass_scale":
            ov["sim.actual.true_mass_kg"] = g("sim.actual.true_mass_kg") * k
        elif name == "inertia_scale":
            ov["sim.actual.true_inertia_kgm2"] = _scaled(g("sim.actual.true_inertia_kgm2"), k)
        elif name == "actuator_tau_scale":
            # τ = 1/ω_m, so τ × k is ω_m / k (k <= 0 is left to the config check to refuse).
            ov["sim.actuator.rotor_bandwidth_radps"] = g("sim.actuator.rotor_bandwidth_radps") / k if k else math.inf
        elif name == "noise_scale":
            for key in NOISE_KEYS:
                ov[key] = g(key) * k * k
        elif name == "mocap_latency_ms":
            rate = g("sim.physics_rate_hz")  # a whole number of physics steps (the key's rule)
            ov["sim.faults.mocap_latency_s"] = round(k * rate / 1000.0) / rate
        elif name == "lars_gain_scale":
            for key in LARS_GAIN_KEYS:
                ov[key] = g(key) * k
        elif name == "rgtc_gain_scale":
            for key in RGTC_GAIN_KEYS:
                ov[key] = g(key) * k
        elif name == "rotor_tilt_deg":
            if k == 0.0:
                continue  # the actual axes unchanged, bit for bit
            axes = []
            for a in g(TILT_KEY):
                v = np.asarray(a, dtype=float)
                v = v / np.linalg.norm(v)
                tilt = math.acos(min(1.0, v[2])) + math.radians(k)
                az = math.atan2(v[1], v[0]) if math.hypot(v[0], v[1]) > 0 else 0.0
                axes.append([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])
            ov[TILT_KEY] = axes
    com = {n: float(values[n]) for n in ("com_offset_scale", "com_offset_m", "com_offset_azimuth_deg",
                                         "com_offset_elevation_deg") if n in values}
    if com:
        b = np.asarray(g(COM_KEY), dtype=float)
        mag = float(np.linalg.norm(b))
        az = math.atan2(b[1], b[0])
        el = math.atan2(b[2], math.hypot(b[0], b[1]))
        mag = com.get("com_offset_m", mag * com.get("com_offset_scale", 1.0))
        az = math.radians(com["com_offset_azimuth_deg"]) if "com_offset_azimuth_deg" in com else az
        el = math.radians(com["com_offset_elevation_deg"]) if "com_offset_elevation_deg" in com else el
        if set(com) == {"com_offset_scale"}:
            ov[COM_KEY] = [float(x) * com["com_offset_scale"] for x in b]  # exactly k × the vector
        else:
            ov[COM_KEY] = [mag * math.cos(el) * math.cos(az), mag * math.cos(el) * math.sin(az), mag * math.sin(el)]
    if "wind_n" in values or "wind_heading_deg" in values:
        f = float(values.get("wind_n", 0.0))
        h = math.radians(float(values.get("wind_heading_deg", 0.0)))
        z = g(WIND_KEY)[2]
        ov[WIND_KEY] = [f * math.cos(h), f * math.sin(h), z]
    return ov


def _overrides(spec: Spec, point: Mapping[str, Any], defaults: dict) -> Dict[str, Any]:
    ov: Dict[str, Any] = {}
    for a in spec.axes:
        if a.derived or a.name not in point:
            continue
        v = point[a.name]
        ov[a.name] = _scaled(_lookup(defaults, a.name), v) if a.mode == "scale" else v
    ov.update(derived_overrides({a.name: point[a.name] for a in spec.axes if a.derived and a.name in point},
                                defaults))
    return ov


def flights(spec: Spec) -> List[Dict[str, Any]]:
    """Every flight of the spec, in a fixed order, each with a stable id. Each point's
    overrides are checked against the configuration first (SpecError naming the point)."""
    defaults = config()
    out = []
    for p_i, point in enumerate(_points(spec)):
        ov = _overrides(spec, point, defaults)
        try:  # the configuration's own checks (the TOML it gives back is not needed)
            config_toml(ov)
        except ConfigError as e:
            raise SpecError(f"point {p_i} {json.dumps(point)}: {e}") from None
        for m in spec.missions:
            for c in spec.controllers:
                for s in spec.seeds:
                    key = json.dumps([m, c, s, ov], sort_keys=True)
                    fid = hashlib.sha256(key.encode()).hexdigest()[:16]
                    out.append({"id": fid, "point": p_i, "mission": m, "controller": c, "seed": s,
                                "sample": point, "overrides": ov})
    return out


def safe(row: Mapping[str, Any]) -> bool:
    """No error, completed, no crash and no floor contact before the landing (a take-off
    that lifts off and falls back counts as `completed` in the metrics, but not here)."""
    m = row.get("metrics") or {}
    wf = m.get("whole_flight") or {}
    return (row.get("error") is None and bool(m.get("completed")) and not m.get("crashed", False)
            and not wf.get("floor_contacts", 0))


def success(row: Mapping[str, Any]) -> bool:
    """Safe (`safe`) and landed within LANDING_TOLERANCE_M of the predicted point."""
    le = (row.get("metrics") or {}).get("landing_error_m")
    return safe(row) and le is not None and le <= LANDING_TOLERANCE_M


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


def fly_shard(shard: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """The rows of a list of flights, in order (one Ray task)."""
    return [fly_one(f) for f in shard]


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


class _RowSink:
    """Appends rows (flushed one by one) and shows the progress: flights done, flights/s,
    ETA (tqdm's), failures (not a success) and errors so far."""

    def __init__(self, fh, total: int, initial: int, progress: bool) -> None:
        self.fh, self.total, self.n, self.failed, self.errors = fh, total, initial, 0, 0
        self.progress, self.t0, self.initial = progress, time.monotonic(), initial
        self.bar = None
        self.started = False

    def start(self) -> None:
        """Starts the clock and the bar: when the backend is ready (after a Ray start-up,
        which would otherwise count in the flights/s and the ETA)."""
        if self.started:
            return
        self.started, self.t0 = True, time.monotonic()
        if self.progress:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, initial=self.initial, unit="flight", file=sys.stderr,
                                mininterval=0.5, smoothing=0.1, dynamic_ncols=True)
            except ModuleNotFoundError:
                self.bar = None

    def write(self, row: Dict[str, Any]) -> None:
        self.start()
        self.fh.write(json.dumps(row, sort_keys=True) + "\n")
        self.fh.flush()
        self.n += 1
        self.errors += row["error"] is not None
        self.failed += not success(row)
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, errors=self.errors, refresh=False)
            self.bar.update(1)
        elif self.progress:
            dt = time.monotonic() - self.t0
            rate = (self.n - self.initial) / dt if dt > 0 else 0.0
            eta = (self.total - self.n) / rate if rate > 0 else float("inf")
            print(f"\r{self.n}/{self.total} flights, {rate:.1f}/s, ETA {eta:.0f} s, {self.failed} failed, "
                  f"{self.errors} errors", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.progress:
            print(file=sys.stderr)


def _run_local(todo: List[Dict[str, Any]], workers: int, sink: _RowSink) -> None:
    sink.start()
    pool = cf.ThreadPoolExecutor(workers)
    futures = [pool.submit(fly_one, f) for f in todo]
    written = set()
    try:
        for fut in cf.as_completed(futures):
            sink.write(fut.result())
            written.add(fut)
    except KeyboardInterrupt:
        # Nothing new starts; the flights already in the air (at most `workers`) land and
        # their rows are kept too.
        for fut in futures:
            fut.cancel()
        for fut in futures:
            if fut not in written and not fut.cancelled():
                sink.write(fut.result())
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


#: Ray's worker niceness (default 15), set to 0 for a local instance the runner starts.
RAY_NICENESS_ENV = "RAY_worker_niceness"


def _run_ray(todo: List[Dict[str, Any]], address: str, workers: Optional[int], shard: Optional[int],
             sink: _RowSink) -> None:
    try:
        import ray
    except ModuleNotFoundError:
        raise SpecError("--ray: the ray package is not installed (pip install ray)") from None
    started = False
    if not ray.is_initialized():
        kw = dict(include_dashboard=False, log_to_driver=False)
        if address == "local":
            # Ray starts its workers at nice 15, below everything else on the machine; the
            # local instance runs them at 0, as the thread pool's threads run.
            os.environ.setdefault(RAY_NICENESS_ENV, "0")
            ray.init(num_cpus=workers, **kw)
        else:
            ray.init(address=address, **kw)
        started = True
    try:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        # Shards large enough to amortise a task's overhead (~1 ms against ~30 ms a flight)
        # and small enough that every CPU gets several (load balance, little lost on a kill).
        size = shard or max(1, min(64, math.ceil(len(todo) / (8 * cpus))))
        # A task whose worker dies is run again (max_retries): flights are deterministic,
        # so the retry gives the same rows.
        task = ray.remote(num_cpus=1, max_retries=3)(fly_shard)
        sink.start()
        pending = [task.remote(todo[i:i + size]) for i in range(0, len(todo), size)]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    for row in ray.get(ref):
                        sink.write(row)
        except KeyboardInterrupt:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


def run(spec: Spec, out: Path, workers: Optional[int] = None, resume: bool = False,
        progress: bool = True, ray_address: Optional[str] = None, shard: Optional[int] = None) -> Path:
    """Flies every flight not yet in `out`; returns the rows file. `ray_address`:
    None = a local thread pool of `workers` (default: all cores); "local" = a local Ray
    instance (`ray.init()`, `workers` CPUs); otherwise the address of a running cluster."""
    out.mkdir(parents=True, exist_ok=True)
    rows_path = out / "rows.jsonl"
    if rows_path.exists() and not resume:
        raise SpecError(f"{rows_path} exists: pass --resume to continue it, or another --out")
    todo_all = flights(spec)
    _drop_cut_line(rows_path)
    done = _done_ids(rows_path)
    todo = [f for f in todo_all if f["id"] not in done]
    with rows_path.open("a", encoding="utf-8") as fh:
        sink = _RowSink(fh, len(todo_all), len(todo_all) - len(todo), progress)
        try:
            if ray_address is None:
                _run_local(todo, workers or os.cpu_count() or 1, sink)
            else:
                _run_ray(todo, ray_address, workers, shard, sink)
        finally:
            sink.close()
    return rows_path


def read_rows(rows_path: Path) -> List[Dict[str, Any]]:
    """The rows of a rows.jsonl, sorted by id (a line cut by a kill is skipped)."""
    rows = []
    with rows_path.open(encoding="utf-8") as fh:
        for line in fh:
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    continue
    return sorted(rows, key=lambda r: r["id"])


def flat_row(row: Dict[str, Any]) -> Dict[str, Any]:
    """One table row: inputs, sampled values and the scalar metrics (per phase: RMS and
    max; the whole-flight figures as whole_flight.NAME)."""
    out = {k: row[k] for k in ("id", "point", "mission", "controller", "seed", "error", "wall_time_s")}
    out["overrides"] = json.dumps(row["overrides"], sort_keys=True)
    for k, v in row["sample"].items():
        out[f"sample.{k}"] = float(v) if _is_number(v) else v
    m = row["metrics"] or {}
    for k, v in m.items():
        if isinstance(v, (int, float, bool)) or v is None:
            out[k] = v
    for k, v in (m.get("whole_flight") or {}).items():
        if isinstance(v, (int, float, bool)) or v is None:
            out[f"whole_flight.{k}"] = v
    for p in m.get("phases", []):
        out[f"{p['name']}.rms_error_m"] = p["rms_error_m"]
        out[f"{p['name']}.max_error_m"] = p["max_error_m"]
    out["success"] = success(row)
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
    r = sub.add_parser("run", help="fly a spec's flights (then write flights.parquet and the report)")
    r.add_argument("spec", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--workers", type=int, default=None, help="threads, or local Ray CPUs (default: all cores)")
    r.add_argument("--resume", action="store_true")
    r.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run as Ray tasks: a local instance, or the cluster at ADDRESS")
    r.add_argument("--shard", type=int, default=None, help="flights per Ray task (default: automatic)")
    r.add_argument("--no-progress", action="store_true")
    r.add_argument("--no-report", action="store_true", help="skip report.md")
    ls = sub.add_parser("flights", help="list a spec's flights as JSON lines")
    ls.add_argument("spec", type=Path)
    rp = sub.add_parser("report", help="write DIR/report.md and its figures from DIR/rows.jsonl")
    rp.add_argument("dir", type=Path)
    rp.add_argument("--figures", type=Path, default=None, help="where the PNGs go (default: DIR)")
    rp.add_argument("--worst", type=int, default=5, help="worst flights listed per controller")
    b = sub.add_parser("bench", help="flights/s on 1 and 2 workers, local and Ray, and the per-flight overhead")
    b.add_argument("--mission", default="appendix-b-lissajous")
    b.add_argument("--flights", type=int, default=200)
    b.add_argument("--workers", default="1,2")
    b.add_argument("--ray", action="store_true", help="also through a local Ray instance")
    b.add_argument("--rounds", type=int, default=3, help="local and Ray runs alternate this many times")
    b.add_argument("--autopilot", type=Path, default=None,
                   help="the autopilot binary for the fly-inprocess figure (default: target/release/autopilot)")
    a = ap.parse_args(list(argv) if argv is not None else None)
    try:
        if a.cmd == "report":
            from .report import write_report

            path = write_report(a.dir, figures=a.figures, worst=a.worst)
            print(f"report: {path}")
            return 0
        if a.cmd == "bench":
            from .bench import bench

            bench(a.mission, a.flights, [int(w) for w in a.workers.split(",")], a.ray, a.autopilot, a.rounds)
            return 0
        spec = parse_spec(a.spec.read_text(encoding="utf-8"))
        if a.cmd == "flights":
            for f in flights(spec):
                print(json.dumps(f, sort_keys=True))
            return 0
        rows_path = run(spec, a.out, a.workers, a.resume, progress=not a.no_progress, ray_address=a.ray,
                        shard=a.shard)
        rows = read_rows(rows_path)
        pq = a.out / "flights.parquet"
        wrote = write_parquet(rows, pq)
        print(f"{len(rows)} rows in {rows_path}" + (f" and {pq}" if wrote else " (pyarrow not installed: no parquet)"))
        if not a.no_report:
            from .report import write_report

            print(f"report: {write_report(a.out)}")
        return 0
    except (SpecError, ConfigError, OSError, UnicodeDecodeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted: finished rows are kept; continue with --resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
