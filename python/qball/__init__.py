"""In-process flights of the LARS (and RGTC) quadrotor autopilot against the
simulated Quanser Qball of Satici, Poonawala and Spong (IEEE Access 2013).

    import qball
    f = qball.fly("appendix-b-lissajous", controller="lars", seed=1,
                  overrides={"sim.vehicle.mass_kg": 1.6})
    f.metrics["phases"]          # the same JSON `autopilot fly-inprocess --json` prints
    f.log.pos, f.log.sp_pos      # numpy arrays, one row per control tick (world frame, z up)

A flight runs in Rust with the GIL released, so threads fly in parallel.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np

from . import _native
from ._native import ConfigError, MissionError

__all__ = [
    "fly",
    "missions",
    "mission_toml",
    "config",
    "config_toml",
    "Flight",
    "Log",
    "ConfigError",
    "MissionError",
    "COLUMNS",
    "PHASES",
]

#: The log's columns, in order (see `Log`).
COLUMNS: List[str] = list(_native.COLUMNS)
#: Phase names by the code in `Log.phase` (-1: no mission phase).
PHASES: List[str] = list(_native.PHASES)

MissionArg = Union[str, "os.PathLike[str]", Mapping[str, Any]]


def missions() -> List[str]:
    """The names of the shipped missions (mission/missions/*.toml)."""
    return [name for name, _ in _native.shipped_missions()]


def mission_toml(name: str) -> str:
    """The TOML text of a shipped mission."""
    for n, text in _native.shipped_missions():
        if n == name:
            return text
    raise MissionError(f"unknown mission '{name}': shipped are {', '.join(missions())}")


def _mission_source(mission: MissionArg) -> tuple:
    if isinstance(mission, Mapping):
        return json.dumps(mission), "json"
    if isinstance(mission, (str, os.PathLike)):
        s = os.fspath(mission)
        for n, text in _native.shipped_missions():
            if n == s:
                return text, "toml"
        p = Path(s)
        if p.is_file():
            try:
                return p.read_text(encoding="utf-8"), "toml"
            except (OSError, UnicodeDecodeError) as e:
                raise MissionError(f"{p}: {e}") from None
        raise MissionError(
            f"mission '{s}' is neither a shipped name ({', '.join(missions())}) nor a file"
        )
    raise MissionError(f"mission must be a name, a path or a dict, not {type(mission).__name__}")


def _overrides_json(overrides: Optional[Mapping[str, Any]]) -> str:
    if overrides is None:
        return "{}"
    if not isinstance(overrides, Mapping):
        raise ConfigError("overrides must be a dict of dotted keys, e.g. {'sim.vehicle.mass_kg': 1.6}")
    for k, v in overrides.items():
        if not isinstance(k, str):
            raise ConfigError(f"override key {k!r} is not a dotted string key")
        for x in v if isinstance(v, (list, tuple)) else [v]:
            if isinstance(x, float) and not math.isfinite(x):
                raise ConfigError(f"{k}: must be a finite number (got {x})")
    try:
        return json.dumps(dict(overrides), allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"overrides: {e}") from None


def _base_toml(config: Union[None, str, "os.PathLike[str]"]) -> Optional[str]:
    if config is None:
        return None
    p = Path(os.fspath(config))
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: {e}") from None


class Log:
    """One row per control tick. Positions in m, velocities in m/s, forces in N,
    in the paper's frames (world z up; body z along the thrust). Quaternions are
    (w, x, y, z) of R, body -> world. The estimate is NaN before the first
    samples."""

    def __init__(self, data: np.ndarray) -> None:
        self.data = data
        c = {name: i for i, name in enumerate(COLUMNS)}

        def cols(*names: str) -> np.ndarray:
            return data[:, [c[n] for n in names]]

        self.time = data[:, c["t_s"]]
        self.pos = cols("x_m", "y_m", "z_m")
        self.vel = cols("vx_mps", "vy_mps", "vz_mps")
        self.quat = cols("qw", "qx", "qy", "qz")
        self.rate = cols("p_radps", "q_radps", "r_radps")
        self.est_pos = cols("est_x_m", "est_y_m", "est_z_m")
        self.est_vel = cols("est_vx_mps", "est_vy_mps", "est_vz_mps")
        self.est_quat = cols("est_qw", "est_qx", "est_qy", "est_qz")
        self.sp_pos = cols("sp_x_m", "sp_y_m", "sp_z_m")
        self.sp_vel = cols("sp_vx_mps", "sp_vy_mps", "sp_vz_mps")
        self.sp_yaw = data[:, c["sp_yaw_rad"]]
        self.rotor_n = cols("f1_n", "f2_n", "f3_n", "f4_n")
        self.recovery = data[:, c["recovery"]] > 0.5
        self.phase = data[:, c["phase"]].astype(np.int8)

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def phase_names(self) -> List[str]:
        """The phase of each row by name ('' where no mission phase)."""
        return [PHASES[p] if p >= 0 else "" for p in self.phase]

    def __repr__(self) -> str:
        return f"Log({len(self)} ticks, {self.time[-1] if len(self) else 0:.2f} s)"


class Flight:
    """A finished flight: `metrics` (dict) and `log` (`Log`, or None with log=False)."""

    def __init__(self, metrics: Dict[str, Any], log: Optional[Log]) -> None:
        self.metrics = metrics
        self.log = log

    def __repr__(self) -> str:
        m = self.metrics
        return (
            f"Flight({m.get('mission')!r}, {m.get('controller')}, seed {m.get('seed')}, "
            f"completed={m.get('completed')}, landing_error_m={m.get('landing_error_m'):.4f})"
        )


def fly(
    mission: MissionArg,
    controller: str = "lars",
    seed: int = 1,
    overrides: Optional[Mapping[str, Any]] = None,
    *,
    config: Union[None, str, "os.PathLike[str]"] = None,
    log: bool = True,
) -> Flight:
    """Fly `mission` in-process and return its metrics and log.

    mission: a shipped name (`missions()`), a TOML path, or a dict of the TOML's
    tables. controller: "lars" or "rgtc". seed: the sensor noise and gusts.
    overrides: dotted keys of `autopilot config --print` with their values,
    applied over `config` (a TOML file; default: the built-in defaults).
    Raises ConfigError (naming the key) or MissionError; never crashes the
    interpreter on bad input."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0 or seed >= 2**64:
        raise ConfigError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    text, fmt = _mission_source(mission)
    metrics_json, raw, rows = _native.fly_flight(
        text, fmt, controller, seed, _overrides_json(overrides), _base_toml(config), log
    )
    data = np.frombuffer(raw, dtype="<f8").reshape(rows, len(COLUMNS)) if log else None
    return Flight(json.loads(metrics_json), Log(data) if data is not None else None)


def config_toml(overrides: Optional[Mapping[str, Any]] = None, *, config=None) -> str:
    """The effective configuration as TOML (what `autopilot config --print` shows)."""
    return _native.config_toml(_overrides_json(overrides), _base_toml(config))


def config(overrides: Optional[Mapping[str, Any]] = None, *, config=None) -> Dict[str, Any]:
    """The effective configuration as a nested dict (Python >= 3.11, or tomli)."""
    text = config_toml(overrides, config=config)
    try:
        import tomllib  # type: ignore[import-not-found]
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib  # type: ignore[no-redef]
    return tomllib.loads(text)
