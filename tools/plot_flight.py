#!/usr/bin/env python3
"""Figures of one flight from its log folder, in the manner of the paper's figures.

    tools/plot_flight.py LOGDIR [--out DIR] [--title TEXT] [--track T0:T1] [--mark T:LABEL ...]

LOGDIR is a flight's log folder (autopilot.csv and truth.csv, docs/logs.md), written by
`autopilot sitl` or `autopilot fly`. Writes into DIR (default LOGDIR):

- errors.png: position errors e = set-point - truth (x, y, z, cm) and orientation errors over
  time, with the phase boundaries of autopilot.csv's `phase` column marked (as Figs. 3, 5, 10,
  11 of Satici, Poonawala & Spong 2013). Orientation errors: e_13 and e_23, the desired minus the
  true third column of R (the thrust direction; desired = (a_d + g e3)/|a_d + g e3| with a_d the
  set-point's second derivative, shown where it exists, i.e. not across set-point steps), and
  e_psi, the set-point heading minus the true heading psi = atan2(-r12, r22) (the paper's xi_3).
- path.png: the implicit plot of the flown path (truth.csv) against the commanded one
  (autopilot.csv sp_*) over the tracking phase (Figs. 6, 8, 12): the x-y, x-z and y-z
  projections, and a 3-D view when the path leaves the horizontal plane; the predicted
  landing point and the touchdown are marked.

Also prints (or with --json writes) per-phase error statistics and the landing figures.
The module is importable (`Flight`) for tests: the same join and the same statistics.

"commanded" is the set-point the autopilot flew at each control tick (sp_*), "flown" the
simulator's true centre of mass; the two CSVs are joined on time_us (both 500 Hz). The
tracking phase is phase 2 (mission files, AUTO.MISSION); an off-board flight (phase 6) has
no track phase of its own, so --track T0:T1 (s of log time) gives its window, or the track
rows of --reference; otherwise the off-board segment is used. --reference (the streamed
`autopilot reference` CSV) with --reference-t0 (the log time of its t = 0) makes the
commanded path the continuous reference rather than the 50 Hz set-points as held.

matplotlib with the Agg backend (no display needed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Optional

import numpy as np

G = 9.81
PHASE_NAMES = {
    0: "take-off",
    1: "transfer",
    2: "track",
    3: "land",
    4: "done",
    5: "hold",
    6: "off-board",
}
PHASE_COLOURS = {
    0: "#d9d9d9",
    1: "#fde0c5",
    2: "#c6e2c3",
    3: "#c9d7ef",
    4: "#ffffff",
    5: "#eeeeee",
    6: "#f3d1ea",
}


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A log CSV as {column: float array} (NaN and inf read as such)."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return {name: data[:, i] for i, name in enumerate(header)}


def read_reference_csv(path: Path) -> dict[str, np.ndarray]:
    """`autopilot reference` output: numeric columns as float arrays (phase as strings)."""
    import csv

    with open(path) as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        col = [r[i] for r in body]
        try:
            out[name] = np.array([float(x) for x in col])
        except ValueError:
            out[name] = np.array(col)
    return out


def quat_to_r(qw, qx, qy, qz) -> np.ndarray:
    """Rotation matrices (N, 3, 3), body -> world, from unit quaternions."""
    n = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    r = np.empty((len(w), 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - w * z)
    r[:, 0, 2] = 2 * (x * z + w * y)
    r[:, 1, 0] = 2 * (x * y + w * z)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - w * x)
    r[:, 2, 0] = 2 * (x * z - w * y)
    r[:, 2, 1] = 2 * (y * z + w * x)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def wrap_pi(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def box(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over n samples (edges: shorter windows)."""
    if n <= 1 or len(x) == 0:
        return x.copy()
    k = np.ones(n)
    num = np.convolve(x, k, mode="same")
    den = np.convolve(np.ones_like(x), k, mode="same")
    return num / den


def runs(values: np.ndarray) -> list[tuple[int, int, int]]:
    """(value, first index, end index) of each run of equal values."""
    out = []
    if len(values) == 0:
        return out
    change = np.flatnonzero(np.diff(values) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(values)]])
    for s, e in zip(starts, ends):
        out.append((int(values[s]), int(s), int(e)))
    return out


def error_stats(e: np.ndarray) -> dict:
    """RMS and max of |e| (3-D), per-axis mean and std, m."""
    if len(e) == 0:
        return {"n": 0}
    norm = np.linalg.norm(e, axis=1)
    return {
        "n": int(len(e)),
        "rms_m": float(np.sqrt(np.mean(norm**2))),
        "max_m": float(np.max(norm)),
        "mean_m": [float(v) for v in e.mean(axis=0)],
        "std_m": [float(v) for v in e.std(axis=0)],
    }


class Flight:
    """autopilot.csv joined with truth.csv on time_us."""

    def __init__(self, logdir: str | os.PathLike, prediction_s: float = 0.5):
        self.logdir = Path(logdir)
        self.prediction_s = prediction_s
        a = read_csv(self.logdir / "autopilot.csv")
        tr = read_csv(self.logdir / "truth.csv")
        ta = a["time_us"].astype(np.int64)
        tt = tr["time_us"].astype(np.int64)
        idx = np.clip(np.searchsorted(tt, ta), 0, max(len(tt) - 1, 0))
        ok = (len(tt) > 0) & (tt[idx] == ta) if len(tt) else np.zeros(len(ta), bool)
        ia, it = np.flatnonzero(ok), idx[ok]
        self.n_autopilot, self.n_truth, self.n_joined = len(ta), len(tt), len(ia)
        self.time_us = ta[ia]
        self.t = self.time_us * 1e-6
        self.phase = a["phase"][ia].astype(int)
        self.armed = a["armed"][ia] > 0.5
        self.sp = np.column_stack([a["sp_x_m"][ia], a["sp_y_m"][ia], a["sp_z_m"][ia]])
        self.sp_yaw = a["sp_yaw_rad"][ia]
        self.est_p = np.column_stack([a["est_x_m"][ia], a["est_y_m"][ia], a["est_z_m"][ia]])
        self.est_v = np.column_stack([a["est_vx_mps"][ia], a["est_vy_mps"][ia], a["est_vz_mps"][ia]])
        self.recovery = a["recovery"][ia] > 0.5 if "recovery" in a else np.zeros(len(ia), bool)
        self.p = np.column_stack([tr["x_m"][it], tr["y_m"][it], tr["z_m"][it]])
        self.v = np.column_stack([tr["vx_mps"][it], tr["vy_mps"][it], tr["vz_mps"][it]])
        self.r = quat_to_r(tr["qw"][it], tr["qx"][it], tr["qy"][it], tr["qz"][it])
        self.on_ground = tr["on_ground"][it] > 0.5
        self.psi = np.arctan2(-self.r[:, 0, 1], self.r[:, 1, 1])
        self.reference_span: Optional[tuple[float, float]] = None
        self.reference_track: Optional[tuple[float, float]] = None
        self.acc_d = self._numeric_acc()
        self._errors()

    def _errors(self) -> None:
        self.e = self.sp - self.p
        self.e_psi = wrap_pi(self.sp_yaw - self.psi)
        self._desired_tilt()

    def use_reference(self, csv_path: str | os.PathLike, t0_s: float, clock_ratio: float = 1.0) -> None:
        """Make the commanded path the continuous reference of an off-board flight: the CSV
        of `autopilot reference` (NED SET_POSITION_TARGET_LOCAL_NED fields, t from its
        start), whose t = 0 is log time t0_s (and t_ref = (t_log - t0_s) / clock_ratio). Rows of the log inside its span then have
        sp = the reference (cubic Hermite between samples from position and velocity),
        sp_yaw its heading and the desired acceleration its feed-forward, instead of the
        50 Hz set-points as held by the vehicle."""
        ref = read_reference_csv(Path(csv_path))
        tr = ref["t_s"]
        pos = np.column_stack([ref["x_m"], -ref["y_m"], -ref["z_m"]])
        vel = np.column_stack([ref["vx_mps"], -ref["vy_mps"], -ref["vz_mps"]])
        acc = np.column_stack([ref["afx_mps2"], -ref["afy_mps2"], -ref["afz_mps2"]])
        yaw = -ref["yaw_rad"]
        t = (self.t - t0_s) / clock_ratio
        m = (t >= tr[0]) & (t <= tr[-1]) & (self.phase == 6)  # off-board rows only
        i = np.clip(np.searchsorted(tr, t[m], side="right") - 1, 0, len(tr) - 2)
        h = tr[i + 1] - tr[i]
        u = ((t[m] - tr[i]) / h)[:, None]
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        self.sp = self.sp.copy()
        self.sp[m] = h00 * pos[i] + h10 * vel[i] * h[:, None] + h01 * pos[i + 1] + h11 * vel[i + 1] * h[:, None]
        self.sp_yaw = self.sp_yaw.copy()
        self.sp_yaw[m] = yaw[i] + u[:, 0] * wrap_pi(yaw[i + 1] - yaw[i])
        self.acc_d = self.acc_d.copy()
        self.acc_d[m] = acc[i] + u * (acc[i + 1] - acc[i])
        self.reference_span = (float(t0_s + clock_ratio * tr[0]), float(t0_s + clock_ratio * tr[-1]))
        if "phase" in ref and (ref["phase"] == "track").any():
            t_track = tr[np.flatnonzero(ref["phase"] == "track")[0]]
            end = min(t0_s + clock_ratio * tr[-1], float(self.t[m][-1]) if m.any() else np.inf)
            self.reference_track = (float(t0_s + clock_ratio * t_track), float(end))
        self._ref_mask = m
        self._errors()

    # ---- orientation ----------------------------------------------------------------

    def _numeric_acc(self) -> np.ndarray:
        """The set-point's second derivative, after a 3 x 10-sample (3 x 20 ms) moving
        average (so that a 50 Hz off-board staircase differentiates to its motion)."""
        n = len(self.t)
        acc = np.full((n, 3), np.nan)
        if n < 40:
            return acc
        dt = np.median(np.diff(self.t))
        for k in range(3):
            s = box(box(box(self.sp[:, k], 10), 10), 10)
            acc[:, k] = np.gradient(np.gradient(s, dt), dt)
        return acc

    def _desired_tilt(self) -> None:
        """e_13, e_23: desired minus true third column of R (the thrust direction).

        The desired one is (a_d + g e3)/|.|, a_d the set-point's acceleration (numerical,
        or the reference's feed-forward with use_reference), i.e. the attitude the nominal
        model needs. NaN where |a_d| > 5 m/s^2 (a set-point step: landing steps, step
        transfers, a stream start), within 60 ms of a phase change, or not flying."""
        acc = self.acc_d
        b3 = acc + np.array([0.0, 0.0, G])
        b3 /= np.linalg.norm(b3, axis=1)[:, None]
        ok = (
            (np.linalg.norm(acc, axis=1) < 5.0)
            & self.armed
            & np.isin(self.phase, [1, 2, 5, 6])
            & ~self.on_ground
        )
        for _, s, e in runs(self.phase):
            ok[max(s - 30, 0) : s + 30] = False
        self.e13 = np.where(ok, b3[:, 0] - self.r[:, 0, 2], np.nan)
        self.e23 = np.where(ok, b3[:, 1] - self.r[:, 1, 2], np.nan)

    # ---- phases and statistics ------------------------------------------------------

    def segments(self) -> list[tuple[int, int, int]]:
        """(phase, first index, end index) runs over the joined rows."""
        return runs(self.phase)

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0) & (self.t <= t1)

    def track_mask(self, track: Optional[tuple[float, float]] = None) -> np.ndarray:
        """Track rows: the window given; else the reference's track part (use_reference);
        else the off-board segment (phase 6) if the flight has one; else phase 2."""
        if track is None:
            track = self.reference_track
        if track is not None:
            return self.window(*track)
        m = self.phase == 6
        if not m.any():
            m = self.phase == 2
        return m

    def phase_stats(self) -> list[dict]:
        """Error statistics per phase run, in order (armed rows only)."""
        out = []
        for ph, s, e in self.segments():
            sel = self.armed[s:e]
            if not sel.any():
                continue
            st = error_stats(self.e[s:e][sel])
            st.update(
                phase=ph,
                name=PHASE_NAMES.get(ph, str(ph)),
                t0_s=float(self.t[s]),
                t1_s=float(self.t[e - 1]),
            )
            out.append(st)
        return out

    def landing(self) -> Optional[dict]:
        """The Appendix B landing: the vehicle's landing point (its phase-3 set-point xy),
        the point predicted from the estimate at the end of the previous phase
        (p_xy + v_xy * prediction_s, docs/mission.md), and the true position at motors-off
        (the first disarmed row after the landing began)."""
        land = np.flatnonzero((self.phase == 3) & self.armed)
        if len(land) == 0:
            return None
        i0 = int(land[0])
        j = max(i0 - 1, 0)
        predicted = self.est_p[i0, :2] + self.est_v[i0, :2] * self.prediction_s
        predicted_prev = self.est_p[j, :2] + self.est_v[j, :2] * self.prediction_s
        vehicle_point = self.sp[i0, :2]
        off = np.flatnonzero(~self.armed[i0:])
        end_of_log = False
        if len(off) == 0 and self.phase[-1] == 3:
            # `autopilot fly` stops at motors-off: its last row is the touchdown.
            off, end_of_log = np.array([len(self.t) - 1 - i0]), True
        out = {
            "land_start_s": float(self.t[i0]),
            "vehicle_point_m": [float(x) for x in vehicle_point],
            "predicted_m": [float(x) for x in predicted],
            "predicted_prev_row_m": [float(x) for x in predicted_prev],
            "vehicle_vs_predicted_m": float(np.linalg.norm(vehicle_point - predicted)),
            "motors_off_s": None,
            "touchdown_m": None,
            "landing_error_m": None,
        }
        if len(off):
            k = i0 + int(off[0])
            out["motors_off_s"] = float(self.t[k])
            out["motors_off_is_end_of_log"] = end_of_log
            out["touchdown_m"] = [float(x) for x in self.p[k]]
            out["landing_error_m"] = float(np.linalg.norm(self.p[k, :2] - vehicle_point))
            out["landing_error_vs_prediction_m"] = float(np.linalg.norm(self.p[k, :2] - predicted))
        return out

    def summary(self, track: Optional[tuple[float, float]] = None) -> dict:
        m = self.track_mask(track) & self.armed
        return {
            "logdir": str(self.logdir),
            "rows": {"autopilot": self.n_autopilot, "truth": self.n_truth, "joined": self.n_joined},
            "phases": self.phase_stats(),
            "track": error_stats(self.e[m]),
            "track_heading_rms_rad": float(np.sqrt(np.nanmean(self.e_psi[m] ** 2))) if m.any() else None,
            "track_tilt_rms": (
                float(np.sqrt(np.nanmean(self.e13[m] ** 2 + self.e23[m] ** 2)))
                if m.any() and np.isfinite(self.e13[m]).any()
                else None
            ),
            "landing": self.landing(),
            "recovery_ticks": int(self.recovery.sum()),
        }


# ---- figures ------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 8, "axes.titlesize": 9, "legend.fontsize": 7, "lines.linewidth": 0.9})
    return plt


def _save(fig, path: Path) -> Path:
    """PNG, made small (line plots survive a 96-colour palette unchanged to the eye): the
    smaller of the optimised RGBA and the palette version (Pillow comes with matplotlib)."""
    fig.savefig(path, dpi=fig.dpi, pil_kwargs={"optimize": True})
    try:
        from PIL import Image

        im = Image.open(path).convert("RGB").quantize(colors=96, method=Image.Quantize.FASTOCTREE)
        tmp = path.with_suffix(".p.png")
        im.save(tmp, optimize=True)
        if tmp.stat().st_size < path.stat().st_size:
            tmp.replace(path)
        else:
            tmp.unlink()
    except Exception:  # noqa: BLE001 - best effort: the full PNG stays
        pass
    return path


def _decimate(n: int, target: int = 6000) -> slice:
    return slice(None, None, max(1, n // target))


def _mark_phases(ax, f: Flight, label: bool, marks: list[tuple[float, str]]):
    for ph, s, e in f.segments():
        t0, t1 = f.t[s], f.t[e - 1]
        ax.axvspan(t0, t1, color=PHASE_COLOURS.get(ph, "#ffffff"), alpha=0.55, lw=0, zorder=0)
        if s > 0:
            ax.axvline(t0, color="0.35", lw=0.6, ls="--", zorder=1)
        if label and (t1 - t0) > 0.04 * (f.t[-1] - f.t[0]):
            ax.text(
                0.5 * (t0 + t1), 1.01, PHASE_NAMES.get(ph, str(ph)),
                transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7,
            )
    for t, text in marks:
        ax.axvline(t, color="tab:purple", lw=0.8, ls=":", zorder=1)
        if label:
            ax.text(t, 0.90, " " + text, transform=ax.get_xaxis_transform(), ha="left", va="top",
                    fontsize=6.5, color="tab:purple")


def plot_errors(
    f: Flight, out: Path, title: str = "", marks: list[tuple[float, str]] = (),
    track: Optional[tuple[float, float]] = None,
) -> Path:
    plt = _plt()
    fly = f.armed | (f.phase == 3)
    idx = np.flatnonzero(fly)
    sl = slice(idx[0], idx[-1] + 1) if len(idx) else slice(None)
    t = f.t[sl]
    d = _decimate(len(t))
    fig, axes = plt.subplots(3, 1, figsize=(7.2, 6.4), dpi=90, sharex=True)
    ax = axes[0]
    for k, (name, c) in enumerate(zip("xyz", ["tab:blue", "tab:orange", "tab:green"])):
        ax.plot(t[d], 100 * f.e[sl, k][d], color=c, label=f"$e_{name}$")
    ax.set_ylabel("position error (cm)")
    ax.legend(loc="upper right", ncol=3)
    _mark_phases(ax, _SubFlight(f, sl), True, list(marks))
    # Track-phase zoom: the landing steps (10 cm) dominate the full-scale panel.
    ax = axes[1]
    tm = f.track_mask(track)[sl] & f.armed[sl]
    for k, (name, c) in enumerate(zip("xyz", ["tab:blue", "tab:orange", "tab:green"])):
        y = np.where(np.isin(f.phase[sl], [1, 2, 6]), 100 * f.e[sl, k], np.nan)
        ax.plot(t[d], y[d], color=c, label=f"$e_{name}$")
    if tm.any():
        lim = 1.15 * np.nanmax(np.abs(100 * f.e[sl][np.isin(f.phase[sl], [1, 2, 6])]))
        if np.isfinite(lim) and lim > 0:
            ax.set_ylim(-lim, lim)
    ax.set_ylabel("position error (cm),\ntransfer and track")
    _mark_phases(ax, _SubFlight(f, sl), False, list(marks))
    ax = axes[2]
    trk = f.track_mask(track)[sl]
    mean13 = np.nanmean(f.e13[sl][trk]) if np.isfinite(f.e13[sl][trk]).any() else np.nan
    mean23 = np.nanmean(f.e23[sl][trk]) if np.isfinite(f.e23[sl][trk]).any() else np.nan
    ax.plot(t[d], f.e13[sl][d], color="tab:blue", label=f"$e_{{13}}$ (track mean {mean13:+.3f})")
    ax.plot(t[d], f.e23[sl][d], color="tab:orange", label=f"$e_{{23}}$ (track mean {mean23:+.3f})")
    ax.set_ylabel("$e_{13}$, $e_{23}$ (-)")
    ax2 = ax.twinx()
    ax2.plot(t[d], np.degrees(f.e_psi[sl][d]), color="tab:green", label=r"$e_\psi$")
    ax2.set_ylabel(r"$e_\psi$ (deg)")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="lower right", ncol=3)
    _mark_phases(ax, _SubFlight(f, sl), False, list(marks))
    ax.set_xlabel("time (s)")
    for a in axes:
        a.grid(True, lw=0.3, alpha=0.6)
        a.axhline(0, color="k", lw=0.5)
    what = "reference - truth" if f.reference_span else "set-point - truth"
    fig.suptitle((title + ": " if title else "") + f"errors e = {what}", y=0.995)
    fig.tight_layout()
    path = _save(fig, out / "errors.png")
    plt.close(fig)
    return path


class _SubFlight:
    """A slice of a Flight with the attributes _mark_phases needs."""

    def __init__(self, f: Flight, sl: slice):
        self.t = f.t[sl]
        self.phase = f.phase[sl]

    def segments(self):
        return runs(self.phase)


def plot_path(f: Flight, out: Path, title: str = "", track: Optional[tuple[float, float]] = None) -> Path:
    plt = _plt()
    m = f.track_mask(track) & f.armed
    cmd, flown = f.sp[m], f.p[m]
    d = _decimate(len(cmd), 4000)
    land = f.landing()
    three_d = len(cmd) > 0 and (np.ptp(cmd[:, 2]) > 0.05)
    ncols = 4 if three_d else 3
    fig = plt.figure(figsize=(3.0 * ncols, 3.3), dpi=90)
    views = [(0, 1, "x (m)", "y (m)", "top view x-y"), (0, 2, "x (m)", "z (m)", "side view x-z"),
             (1, 2, "y (m)", "z (m)", "side view y-z")]
    for i, (a, b, xl, yl, name) in enumerate(views):
        ax = fig.add_subplot(1, ncols, i + 1)
        ax.plot(flown[d, a], flown[d, b], color="tab:red", lw=1.3, label="flown")
        ax.plot(cmd[d, a], cmd[d, b], color="k", ls="--", lw=0.7, label="commanded")
        if land is not None and land["touchdown_m"] is not None and a == 0 and b == 1:
            vp, td = land["vehicle_point_m"], land["touchdown_m"]
            ax.plot(vp[0], vp[1], "o", mfc="none", mec="tab:blue", ms=6, label="predicted landing point")
            ax.plot(td[0], td[1], "x", color="tab:blue", ms=6, label="touchdown")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.3, alpha=0.6)
        if i == 0:
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize=6, frameon=False)
    if three_d:
        ax = fig.add_subplot(1, ncols, ncols, projection="3d")
        ax.plot(cmd[d, 0], cmd[d, 1], cmd[d, 2], color="k", ls="--", lw=0.9, label="commanded")
        ax.plot(flown[d, 0], flown[d, 1], flown[d, 2], color="tab:red", lw=0.8, label="flown")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title("3-D view")
        span = np.ptp(np.vstack([cmd, flown]), axis=0).max() / 2 if len(cmd) else 1
        c = cmd.mean(axis=0) if len(cmd) else np.zeros(3)
        ax.set_xlim(c[0] - span, c[0] + span)
        ax.set_ylim(c[1] - span, c[1] + span)
        ax.set_zlim(c[2] - span, c[2] + span)
        ax.tick_params(labelsize=6)
        ax.set_box_aspect(None, zoom=0.82)
    st = error_stats(f.e[m])
    sub = f"track RMS {100 * st['rms_m']:.2f} cm, max {100 * st['max_m']:.2f} cm" if st["n"] else "no track"
    fig.suptitle((title + ": " if title else "") + "flown vs commanded path (" + sub + ")")
    fig.tight_layout()
    path = _save(fig, out / "path.png")
    plt.close(fig)
    return path


def plot_flight(
    logdir: str | os.PathLike,
    out: Optional[str | os.PathLike] = None,
    title: str = "",
    track: Optional[tuple[float, float]] = None,
    marks: list[tuple[float, str]] = (),
    flight: Optional[Flight] = None,
) -> dict:
    """Both figures; returns {"errors": path, "path": path, "summary": {...}}."""
    f = flight or Flight(logdir)
    out = Path(out or logdir)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "errors": str(plot_errors(f, out, title, marks, track)),
        "path": str(plot_path(f, out, title, track)),
        "summary": f.summary(track),
    }


def _span(s: str) -> tuple[float, float]:
    a, b = s.split(":")
    return float(a), float(b)


def _mark(s: str) -> tuple[float, str]:
    t, _, label = s.partition(":")
    return float(t), label


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("logdir", help="a flight's log folder (autopilot.csv, truth.csv)")
    ap.add_argument("--out", help="where the PNGs go (default: LOGDIR)")
    ap.add_argument("--title", default="", help="figure title prefix")
    ap.add_argument("--track", type=_span, help="tracking window T0:T1, s of log time (default: phase 2, else 6)")
    ap.add_argument("--mark", type=_mark, action="append", default=[], help="T:LABEL, a vertical marker")
    ap.add_argument("--reference", help="off-board flights: the streamed `autopilot reference` CSV ...")
    ap.add_argument("--reference-t0", type=float, help="... and the log time (s) of its t = 0")
    ap.add_argument("--clock-ratio", type=float, default=1.0, help="... and d(log time)/d(reference time)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = ap.parse_args(argv)
    if not (Path(args.logdir) / "autopilot.csv").is_file():
        print(f"plot_flight: no autopilot.csv in {args.logdir}", file=sys.stderr)
        return 2
    f = Flight(args.logdir)
    if args.reference:
        if args.reference_t0 is None:
            ap.error("--reference needs --reference-t0")
        f.use_reference(args.reference, args.reference_t0, args.clock_ratio)
    r = plot_flight(args.logdir, args.out, args.title, args.track, args.mark, flight=f)
    s = r["summary"]
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"{r['errors']}\n{r['path']}")
    for p in s["phases"]:
        print(
            f"  {p['name']:<9} {p['t0_s']:7.2f}-{p['t1_s']:7.2f} s  RMS {100 * p['rms_m']:6.2f} cm"
            f"  max {100 * p['max_m']:6.2f} cm"
        )
    tr = s["track"]
    if tr["n"]:
        print(f"  track     RMS {100 * tr['rms_m']:.2f} cm, max {100 * tr['max_m']:.2f} cm")
    ld = s["landing"]
    if ld and ld["landing_error_m"] is not None:
        print(
            f"  landing   point ({ld['vehicle_point_m'][0]:.3f}, {ld['vehicle_point_m'][1]:.3f}) m, "
            f"touchdown error {100 * ld['landing_error_m']:.2f} cm"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
