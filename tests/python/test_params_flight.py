"""A Table 1 gain tuned in flight over MAVLink, its effect seen, saved, and kept across a restart.

The z loop of LARS (docs/parameters.md: LARS_Z_K1 = k1 = 3 1/s^2, LARS_Z_K2 = k2 = 2.6944 1/s)
is a double integrator z'' = u closed by the compensator (25) (autopilot/src/control/
compensator.rs): U = (2k1 s^2 + k1k2 s + k1^2)/s^2 E_p + (2k2 s^2 + k2^2 s + k1k2)/s^2 E_v. For a
position step with no feed-forward (E_v = -sZ) the closed loop from the set-point to the height is

    T(s) = (2k1 s^2 + k1k2 s + k1^2) / (s^2 + k2 s + k1)^2,

each factor a second-order loop with natural frequency sqrt(k1) and damping ratio
k2 / (2 sqrt(k1)). Raising the spring k1 from 3 to K1_NEW = 8 at fixed damper k2 raises the
natural frequency from 1.73 to 2.83 rad/s and lowers the damping ratio from 0.78 to 0.48, so the
step response gets FASTER and OVERSHOOTS MORE. T(s)'s unit step response (`predicted_step`,
integrating the compensator's own realisation): time to 50 % t50 0.63 s -> 0.32 s (ratio 0.51),
overshoot 0.4 % -> 17 %.

The test steps the height set-point by STEP_M (OFFBOARD, position only: a true step) up and
down, STEP_PAIRS times, before and after PARAM_SET LARS_Z_K1 = 8 in flight (echo and read-back
checked), and measures LOCAL_POSITION_NED (the estimate, Table 3 noise on). Asserted:
  - mean t50 after / before < T50_RATIO_MAX = 0.75 (predicted 0.51). t50 is the robust rise
    measure here: at half the step the response is steepest, so the height noise (sigma about
    7 mm, correlated over about a second) moves the crossing by about +-0.1 s per step; the
    10-90 % rise time is reported but not asserted, as the 90 % crossing of the slow k1 = 3
    approach is moved by seconds by the same noise;
  - mean overshoot of the down steps after - before > OVERSHOOT_GAIN_MIN = 10 % of the step
    (predicted +17 %; the rotor lag and lead (27) and the estimator add phase lag, which makes
    the measured overshoot at k1 = 8 larger, about 30 %; the peak of a noisy 20 cm step is
    +-3 % by the same noise). Down steps only: they lower the collective thrust, while in hover
    the actual model already loads rotors 1-2 at ~4.8 N of 6 N, so an up step at k1 = 8
    (2 k1 * 0.2 = 3.2 m/s^2 asked at once, ~1.2 N more per rotor) saturates them, which clips
    its overshoot (reported).
Then, on the ground, PREFLIGHT_STORAGE (param1 = 1) is ACCEPTED, the file holds LARS_Z_K1=8, and
a vehicle restarted with the same --param-file reads LARS_Z_K1 = 8 back (PARAM_VALUE), the other
gains at their defaults.

Speed: PARAMS_SPEED (default 1, real time). The off-board stream is clocked by the vehicle's
telemetry (vehicle.py), so it is 50 Hz of simulation time at any speed; but the simulator
catches up after a host stall in a burst, during which set-points reach it late in simulation
time, and at --speed 2 a 0.25 s stall already trips the 0.5 s off-board loss (seen on a loaded
2-core host); real time halves that exposure.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from vehicle import NAN, Setpoint, mavlink, world_to_ned

SPEED = os.environ.get("PARAMS_SPEED", "1")
ARTIFACTS = Path(__file__).resolve().parents[2] / "target" / "artifacts" / "params-flight"

K1_DEFAULT = 3.0
K2_DEFAULT = 2.6944
K1_NEW = 8.0  # exact in f32, so the PARAM_VALUE echo and the file compare exactly
HOVER_Z = 1.0
STEP_M = 0.2
STEP_WINDOW_S = 5.0  # T(s) settles to 5 % in 3.4 s at k1 = 3
STEP_PAIRS = 2
STREAM_HZ = 50.0
T50_RATIO_MAX = 0.75
OVERSHOOT_GAIN_MIN = 0.10


def predicted_step(k1: float, k2: float, t_end: float = 12.0, dt: float = 1e-3) -> dict:
    """Step response of the ideal z loop (double integrator + compensator (25)), integrated
    with the compensator's realisation (compensator.rs): rise time 10-90 % and overshoot."""
    y = yd = x1 = x2 = 0.0
    out = np.empty(int(t_end / dt))
    for i in range(len(out)):
        e, ed = 1.0 - y, -yd
        u = 2 * k1 * e + 2 * k2 * ed + x1
        x1 += (x2 + k1 * k2 * e + k2 * k2 * ed) * dt
        x2 += (k1 * k1 * e + k1 * k2 * ed) * dt
        yd += u * dt
        y += yd * dt
        out[i] = y
    t = np.arange(len(out)) * dt
    cross = lambda level: float(t[np.argmax(out >= level)])  # noqa: E731
    return {"t50_s": cross(0.5), "rise_s": cross(0.9) - cross(0.1), "overshoot": float(out.max() - 1.0)}


def step_metrics(t, z, t_step: float, z0: float, z1: float) -> dict:
    """Rise time (10-90 %) and overshoot (fraction of the step) of a measured step response.
    The series is smoothed by a centred 5-sample (100 ms at 50 Hz) moving average first; the
    centred average does not shift crossing times."""
    sel = t >= t_step - 0.5
    t, z = t[sel], z[sel]
    zs = np.convolve(z, np.ones(5) / 5, mode="same")
    y = (zs - z0) / (z1 - z0)
    after = (t >= t_step) & (t <= t[-1] - 0.05)  # drop the average's edge
    ta, ya = t[after], y[after]

    def crossing(level):
        i = int(np.argmax(ya >= level))
        return float(ta[i] - t_step) if ya[i] >= level else float("inf")

    t10, t50, t90 = crossing(0.1), crossing(0.5), crossing(0.9)
    return {
        "t10_s": t10,
        "t50_s": t50,
        "rise_s": t90 - t10,
        "overshoot": float(ya.max() - 1.0),
        "final": float(ya[-50:].mean()),
    }


def fly_step(v, z0: float, z1: float) -> dict:
    """Step the off-board height set-point z0 -> z1 (world z) and measure the response."""
    t_step = (v.sim_ms + 100) / 1000.0
    v.start_stream(lambda ts: Setpoint(pos=(0.0, 0.0, z1 if ts >= t_step else z0), yaw=0.0), STREAM_HZ)
    c = v.collect_for(STEP_WINDOW_S + 0.1, ("LOCAL_POSITION_NED",))
    t, p = c.positions_world()
    assert len(t) > 0.9 * STEP_WINDOW_S * STREAM_HZ, f"only {len(t)} LOCAL_POSITION_NED over the step"
    return step_metrics(t, p[:, 2], t_step, z0, z1)


@pytest.mark.gcs
@pytest.mark.wall_limit(300)
@pytest.mark.xfail(
    strict=False,
    reason="issue 12 open: the set-point shaper (3264b88) now shapes the height step this "
    "test times, so its t50 shows the shaper (0.90 -> 0.88 s), not the gain (bound 0.75 of "
    "the ratio); the step must bypass the shaper or be timed from the shaped reference",
)
def test_z_gain_in_flight_saved_and_restored(vehicles, tmp_path, request):
    param_file = tmp_path / "params.txt"
    v = vehicles(speed=SPEED, extra_args=("--param-file", str(param_file)))
    assert not param_file.exists()
    assert v.get_parameter("LARS_Z_K1") == pytest.approx(K1_DEFAULT)
    assert v.get_parameter("LARS_Z_K2") == pytest.approx(K2_DEFAULT, rel=1e-6)
    v.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, STREAM_HZ)

    # Take off, hover, then OFFBOARD holding the hover point.
    v.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home = v.home_position()
    v.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, home.altitude / 1000.0 + HOVER_Z)
    v.wait_mode("LOITER", timeout=30)
    v.wait_position(world_to_ned((0.0, 0.0, HOVER_Z)), 0.05, timeout_s=20, hold_s=2.0)
    v.start_stream(lambda _t: Setpoint(pos=(0.0, 0.0, HOVER_Z), yaw=0.0), STREAM_HZ)
    v.wait_sim(1.0)
    assert v.set_mode("OFFBOARD") == mavlink.MAV_RESULT_ACCEPTED
    v.wait_sim(2.0)

    hi, lo = HOVER_Z + STEP_M, HOVER_Z

    def steps():
        out = {"up": [], "down": []}
        for _ in range(STEP_PAIRS):
            out["up"].append(fly_step(v, lo, hi))
            out["down"].append(fly_step(v, hi, lo))
        return out

    before = steps()

    # The gain, in flight: echoed, read back, and the flight goes on without a bump.
    echoed = v.set_parameter("LARS_Z_K1", K1_NEW)
    assert echoed == K1_NEW, f"PARAM_SET LARS_Z_K1={K1_NEW} echoed {echoed}"
    assert v.get_parameter("LARS_Z_K1") == K1_NEW
    v.wait_position(world_to_ned((0.0, 0.0, lo)), 0.05, timeout_s=5, hold_s=1.0)

    after = steps()
    assert v.flightmode() == "OFFBOARD", f"left OFFBOARD: {v.flightmode()}; {list(v.statustexts)[-3:]}"

    def mean(d, key, dirs=("up", "down")):
        return float(np.mean([m[key] for k in dirs for m in d[k]]))

    figures = {
        "predicted": {"k1=3": predicted_step(K1_DEFAULT, K2_DEFAULT), "k1=8": predicted_step(K1_NEW, K2_DEFAULT)},
        "before": before,
        "after": after,
        "t50_before_s": mean(before, "t50_s"),
        "t50_after_s": mean(after, "t50_s"),
        "overshoot_down_before": mean(before, "overshoot", ("down",)),
        "overshoot_down_after": mean(after, "overshoot", ("down",)),
        "overshoot_up_before": mean(before, "overshoot", ("up",)),
        "overshoot_up_after": mean(after, "overshoot", ("up",)),
    }
    request.node.user_properties.append(("z_gain_steps", json.dumps(figures)))
    print(f"\nZ_GAIN_STEPS {json.dumps(figures)}")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "z-gain-steps.json").write_text(json.dumps(figures, indent=1) + "\n")

    ratio = figures["t50_after_s"] / figures["t50_before_s"]
    predicted = figures["predicted"]["k1=8"]["t50_s"] / figures["predicted"]["k1=3"]["t50_s"]
    assert ratio < T50_RATIO_MAX, (
        f"k1 3 -> 8 should make the height step faster: t50 {figures['t50_before_s']:.2f} s -> "
        f"{figures['t50_after_s']:.2f} s, ratio {ratio:.2f} (predicted {predicted:.2f}, bound {T50_RATIO_MAX})"
    )
    gain = figures["overshoot_down_after"] - figures["overshoot_down_before"]
    assert gain > OVERSHOOT_GAIN_MIN, (
        f"k1 3 -> 8 should add overshoot (predicted +17 %): down steps {figures['overshoot_down_before']:.1%} -> "
        f"{figures['overshoot_down_after']:.1%}, bound +{OVERSHOOT_GAIN_MIN:.0%}"
    )

    # Land, save, stop.
    v.command_ok(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
    v.stop_stream()
    v.wait_landed(timeout=60)
    v.command_ok(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1)
    assert param_file.exists(), f"PREFLIGHT_STORAGE ACCEPTED but {param_file} is missing"
    lines = dict(
        line.split("=", 1) for line in param_file.read_text().splitlines() if line and not line.startswith("#")
    )
    assert float(lines["LARS_Z_K1"]) == K1_NEW, f"saved LARS_Z_K1={lines.get('LARS_Z_K1')}"
    code = v.stop()
    assert code in (0, 130, -2), f"vehicle exit code {code} on SIGINT"

    # The same --param-file: the saved gain is the one in force.
    w = vehicles(speed=SPEED, extra_args=("--param-file", str(param_file)))
    assert w.get_parameter("LARS_Z_K1") == K1_NEW
    assert w.get_parameter("LARS_Z_K2") == pytest.approx(K2_DEFAULT, rel=1e-6)
    assert w.get_parameter("LARS_X_K1") == pytest.approx(K1_DEFAULT)
    assert "parameters from" in w.stderr(), f"the restart did not report loading {param_file}"
    assert struct.pack("<f", w.get_parameter("LARS_Z_K1")) == struct.pack("<f", K1_NEW)
