"""A campaign's report: `python -m qball.campaign report DIR` (also written at the end of
`run`). Reads DIR/rows.jsonl and writes DIR/report.md with one PNG per axis (matplotlib,
Agg) and DIR/replay/ID.toml, the configuration that replays each listed worst flight.

- success: no error, completed, no crash, no floor contact before the landing, and landed
  within 5 cm of the predicted point (`campaign.success`); "no crash" (`campaign.safe`)
  drops the 5 cm condition;
- against each axis (its values binned: each value if there are at most 12, else 8 bins
  of equal count): the success rate, the tracking RMS (the `track` phase) and the
  take-off drift, LARS and RGTC side by side;
- the boundary: the bins where a controller's success rate is below 90 %;
- the worst flights, each with its `qball.fly(...)` and `autopilot ... --config` replay.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from . import config_toml
from .campaign import DERIVED, flat_row, read_rows, safe, success

#: The success rate under which a bin counts as failing (the boundary).
FAIL_BELOW = 0.9
TRACK = "track.rms_error_m"
DRIFT = "whole_flight.takeoff_drift_m"
COLOURS = {"lars": "tab:blue", "rgtc": "tab:orange"}


def _num(v) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and v is not None:
        return float(v)
    return math.nan


def _bins(values: Sequence[Any]) -> List[tuple]:
    """(label, centre, predicate) per bin of one axis's sampled values."""
    uniq = sorted({json.dumps(v) for v in values})
    if len(uniq) <= 12 or not all(isinstance(v, (int, float)) for v in values):
        out = []
        for u in sorted(uniq, key=lambda s: _num(json.loads(s)) if _num(json.loads(s)) == _num(json.loads(s)) else s):
            v = json.loads(u)
            out.append((f"{v:.4g}" if isinstance(v, float) else str(v).lower(), _num(v),
                        (lambda x, v=v: json.dumps(x) == json.dumps(v))))
        return out
    x = np.asarray(values, dtype=float)
    edges = np.quantile(x, np.linspace(0, 1, 9))
    out = []
    for i in range(8):
        lo, hi = edges[i], edges[i + 1]
        last = i == 7
        sel = (x >= lo) & ((x <= hi) if last else (x < hi))
        centre = float(np.median(x[sel])) if sel.any() else float((lo + hi) / 2)
        out.append((f"{lo:.4g}–{hi:.4g}", centre,
                    (lambda v, lo=lo, hi=hi, last=last: lo <= v <= hi if last else lo <= v < hi)))
    return out


def _median(xs: List[float]) -> float:
    a = np.asarray([x for x in xs if x == x], dtype=float)
    return float(np.median(a)) if a.size else math.nan


def _quart(xs: List[float]) -> tuple:
    a = np.asarray([x for x in xs if x == x], dtype=float)
    return (float(np.quantile(a, 0.25)), float(np.quantile(a, 0.75))) if a.size else (math.nan, math.nan)


def _fmt(x: float, scale: float = 1.0, digits: int = 1) -> str:
    return "–" if x != x else f"{x * scale:.{digits}f}"


def _pct(rows: List[Dict[str, Any]], pred) -> float:
    return 100.0 * sum(pred(r) for r in rows) / len(rows) if rows else math.nan


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_")


def replay_commands(row: Dict[str, Any], config_path: str) -> List[str]:
    """The Python call and the CLI commands that fly `row` again (the CLI's with
    `--config config_path`, a file of `qball.config_toml(row["overrides"])`)."""
    m, c, s = row["mission"], row["controller"], row["seed"]
    ov = json.dumps(row["overrides"], sort_keys=True)
    mission_file = m if m.endswith(".toml") else f"mission/missions/{m}.toml"
    return [
        f"qball.fly({m!r}, {c!r}, {s}, overrides={ov})",
        f"autopilot --config {config_path} fly-inprocess {mission_file} --controller {c} --seed {s} --json",
        f"autopilot --config {config_path} fly {mission_file} --controller {c} --seed {s} --json",
    ]


def _axis_figure(path: Path, axis: str, bins, by_ctl: Dict[str, List[Dict[str, Any]]],
                 vals: Dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    for ctl, rows in by_ctl.items():
        xs, sr, sf, rm, rq, dm, dq = [], [], [], [], [], [], []
        for _, centre, pred in bins:
            sel = [r for r in rows if pred(vals[r["id"]])]
            if not sel:
                continue
            xs.append(centre)
            sr.append(_pct(sel, success))
            sf.append(_pct(sel, safe))
            tr = [_num(flat_row(r).get(TRACK)) for r in sel]
            dr = [_num(flat_row(r).get(DRIFT)) for r in sel]
            rm.append(_median(tr))
            rq.append(_quart(tr))
            dm.append(_median(dr))
            dq.append(_quart(dr))
        col = COLOURS.get(ctl)
        ax[0].plot(xs, sr, "o-", color=col, label=f"{ctl.upper()} success")
        ax[0].plot(xs, sf, "s--", color=col, alpha=0.6, label=f"{ctl.upper()} no crash")
        ax[1].plot(xs, np.asarray(rm) * 100, "o-", color=col, label=ctl.upper())
        ax[1].fill_between(xs, [q[0] * 100 for q in rq], [q[1] * 100 for q in rq], color=col, alpha=0.15)
        ax[2].plot(xs, np.asarray(dm) * 100, "o-", color=col, label=ctl.upper())
        ax[2].fill_between(xs, [q[0] * 100 for q in dq], [q[1] * 100 for q in dq], color=col, alpha=0.15)
    ax[0].set_ylabel("flights (%)")
    ax[0].set_ylim(-3, 103)
    ax[0].axhline(FAIL_BELOW * 100, color="grey", lw=0.8, ls=":")
    ax[1].set_ylabel("tracking RMS (cm), median and IQR")
    ax[2].set_ylabel("take-off drift (cm), median and IQR")
    for a in ax:
        a.set_xlabel(axis)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=7)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(out_dir: Path, figures: Optional[Path] = None, worst: int = 5,
                 title: Optional[str] = None) -> Path:
    """Writes out_dir/report.md (figures in `figures`, default out_dir); returns its path."""
    out_dir = Path(out_dir)
    figures = Path(figures) if figures is not None else out_dir
    figures.mkdir(parents=True, exist_ok=True)
    rows = read_rows(out_dir / "rows.jsonl")
    if not rows:
        raise ValueError(f"{out_dir / 'rows.jsonl'}: no rows")
    ctls = [c for c in ("lars", "rgtc") if any(r["controller"] == c for r in rows)]
    by_ctl = {c: [r for r in rows if r["controller"] == c] for c in ctls}
    missions = list(dict.fromkeys(r["mission"] for r in rows))
    axes = list(dict.fromkeys(k for r in rows for k in r["sample"]))
    md: List[str] = [f"# {title or 'Campaign report'}", ""]
    n_err = sum(r["error"] is not None for r in rows)
    md += [f"{len(rows)} flights ({', '.join(f'{len(v)} {k.upper()}' for k, v in by_ctl.items())}), "
           f"{len(missions)} mission(s), {len(axes)} axis(es), {n_err} error(s). "
           "Success: completed, no crash, no floor contact before the landing, and landed "
           "within 5 cm of the predicted point; \"no crash\": the same without the 5 cm. Tracking RMS is the "
           "`track` phase's; take-off drift is the largest horizontal excursion of the take-off.", ""]
    md += ["| mission | controller | flights | success | no crash | tracking RMS (cm) median | "
           "take-off drift (cm) median | landing error (cm) median |", "|---|---|---|---|---|---|---|---|"]
    for m in missions + ["all"]:
        for c in ctls:
            sel = [r for r in by_ctl[c] if m == "all" or r["mission"] == m]
            if not sel:
                continue
            fl = [flat_row(r) for r in sel]
            md.append(f"| {m} | {c.upper()} | {len(sel)} | {_pct(sel, success):.0f} % | {_pct(sel, safe):.0f} % | "
                      f"{_fmt(_median([_num(f.get(TRACK)) for f in fl]), 100, 2)} | "
                      f"{_fmt(_median([_num(f.get(DRIFT)) for f in fl]), 100, 2)} | "
                      f"{_fmt(_median([_num(f.get('landing_error_m')) for f in fl]), 100, 2)} |")
    md.append("")
    boundary_lines: List[str] = []
    for axis in axes:
        # The nominal flight of a one-at-a-time spec (an empty sample) counts at a derived
        # axis's nominal value (mass_scale 1, rotor_tilt_deg 0, ...).
        nominal = DERIVED.get(axis, (None, None))[1]
        vals = {r["id"]: r["sample"].get(axis, nominal if not r["sample"] else None) for r in rows}
        present = [v for v in vals.values() if v is not None]
        if not present:
            continue
        bins = _bins(present)
        fig = figures / f"axis_{_slug(axis)}.png"
        axis_rows = {c: [r for r in by_ctl[c] if vals[r["id"]] is not None] for c in ctls}
        _axis_figure(fig, axis, bins, axis_rows, vals)
        md += [f"## {axis}", "", f"![{axis}]({os.path.relpath(fig, out_dir)})", ""]
        head = "| " + axis + " | " + " | ".join(
            f"{c.upper()} success | {c.upper()} RMS (cm) | {c.upper()} drift (cm)" for c in ctls) + " |"
        md += [head, "|---" * (1 + 3 * len(ctls)) + "|"]
        failing: Dict[str, List[str]] = {c: [] for c in ctls}
        for label, _, pred in bins:
            cells = [label]
            for c in ctls:
                sel = [r for r in axis_rows[c] if pred(vals[r["id"]])]
                fl = [flat_row(r) for r in sel]
                rate = _pct(sel, success)
                if sel and rate < FAIL_BELOW * 100:
                    failing[c].append(label)
                cells += [f"{_fmt(rate, 1, 0)} % ({len(sel)})", _fmt(_median([_num(f.get(TRACK)) for f in fl]), 100, 2),
                          _fmt(_median([_num(f.get(DRIFT)) for f in fl]), 100, 2)]
            md.append("| " + " | ".join(cells) + " |")
        md.append("")
        for c in ctls:
            if not failing[c]:
                line = f"{c.upper()}: success ≥ {FAIL_BELOW:.0%} in every bin of {axis}."
            elif len(failing[c]) == len(bins):
                line = f"{c.upper()}: success < {FAIL_BELOW:.0%} in every bin of {axis}."
            else:
                line = f"{c.upper()}: success < {FAIL_BELOW:.0%} for {axis} in {', '.join(failing[c])}."
            md.append(f"- {line}")
            boundary_lines.append(f"- {line}")
        md.append("")
    md += ["## Where each controller starts to fail", "",
           f"A bin fails when fewer than {FAIL_BELOW:.0%} of its flights succeed.", ""] + boundary_lines + [""]
    replay_dir = out_dir / "replay"
    md += ["## Worst flights", "",
           "Flights that did not fly safely first (not completed, crashed or back on the floor), "
           "then those that landed more than 5 cm off, each group by tracking RMS. Each replays "
           "exactly: in Python, or with the CLI and the configuration file written beside "
           "this report (`replay/ID.toml`, the effective configuration of its overrides; run "
           "the CLI from the repository root).", ""]
    for c in ctls:
        ranked = sorted(by_ctl[c], key=lambda r: (safe(r), success(r), -_num(flat_row(r).get(TRACK)) if
                                                  _num(flat_row(r).get(TRACK)) == _num(flat_row(r).get(TRACK)) else 0))
        md += [f"### {c.upper()}", ""]
        for r in ranked[:worst]:
            replay_dir.mkdir(parents=True, exist_ok=True)
            cfg = replay_dir / f"{r['id']}.toml"
            cfg.write_text(config_toml(r["overrides"]), encoding="utf-8")
            m = r["metrics"] or {}
            f = flat_row(r)
            what = r["error"] or (f"completed={m.get('completed')}, crashed={m.get('crashed')}, landing error "
                                  f"{_fmt(_num(m.get('landing_error_m')), 100, 1)} cm, tracking RMS "
                                  f"{_fmt(_num(f.get(TRACK)), 100, 1)} cm")
            md += [f"- `{r['id']}` {r['mission']}, seed {r['seed']}, "
                   f"{json.dumps(r['sample'], sort_keys=True)}: {what}", "", "  ```"]
            shown = cfg.resolve()
            try:  # relative to the working directory when inside it (the repository root)
                shown = shown.relative_to(Path.cwd().resolve())
            except ValueError:
                pass
            md += [f"  {cmd}" for cmd in replay_commands(r, str(shown))]
            md += ["  ```", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md) + "\n", encoding="utf-8")
    return path
