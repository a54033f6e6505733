//! `sitl`: the simulated Quanser Qball as a process, served to one autopilot
//! over MAVLink 2 in lockstep, the way PX4's simulators do it.
//!
//! ```text
//! sitl [--instance N] [--config FILE] [--seed S] [--speed 1|N|max] [--listen ENDPOINT]
//!      [--log-dir DIR] [--start X,Y,YAW] [--parent-pid PID] [--quiet]
//! sitl config [--print] [--config FILE]
//! ```
//!
//! * `--config FILE`: the project's TOML file; `[sim]` (the plant, `SimConfig`),
//!   `[link]` (`LinkConfig`: `tcp_host`, `tcp_port_base`), `[autopilot]` and
//!   `[gcs]` (the autopilot's; accepted, not read here). Any other top-level key, or an unknown key in `[sim]` /
//!   `[link]`, is an error naming the key (exit 2). Default: the defaults.
//! * `--instance N` (default 0): listen on `tcp:<link.tcp_host>:<link.tcp_port_base + N>`
//!   (4560 + N by default, PX4's port); `--listen tcp:IP:PORT|unix:/path` overrides.
//! * `--seed S` (default 1): plant (gusts) gets S, sensors S ^ 0x5eed_5e45_0000_0001,
//!   as in the in-process runner.
//! * `--speed max` (default): as fast as the autopilot answers; `--speed N`: sim
//!   time ≤ N × wall time (pacing only: every step still waits for the autopilot).
//! * `--log-dir DIR`: `DIR/truth.csv`, the true state per step (columns in
//!   `shell::truth_log`).
//! * `--start X,Y,YAW`: at rest on the floor at (X, Y, 0) m, heading YAW rad (default 0,0,0).
//! * `--parent-pid PID`: exit 4 as soon as our parent is no longer PID (no orphans).
//! * `--quiet`: no "listening" and statistics lines.
//!
//! Protocol (sim = server, one connection; frames per `simlink`):
//! on accept the t = 0 batch goes out; then per step the sim waits for one
//! HIL_ACTUATOR_CONTROLS (other messages are counted and ignored), steps the plant
//! one IMU period (2 ms by default) with rotor force = clamp(controls[i], 0, 1) ·
//! f_max (0 when not armed), and sends the next batch: HIL_STATE_QUATERNION
//! (truth), ODOMETRY (mocap, when a sample fell due: every 5th step at 500/100 Hz)
//! and HIL_SENSOR (IMU) LAST, which closes the batch; one flush per batch. An
//! actuator time_usec other than the sim time is counted as a lockstep mismatch
//! (warned once) and applied. A HEARTBEAT with MAV_STATE_POWEROFF ends the flight.
//!
//! Fault injection (`[sim.faults]`, docs/model.md "Fault injection"): mocap
//! dropout, latency and loss and truth loss remove or delay ODOMETRY and
//! HIL_STATE_QUATERNION messages (a delayed ODOMETRY keeps its measurement
//! time_usec); HIL_SENSOR is never dropped, it is the lockstep clock. A weak rotor
//! acts in the plant. The active faults are printed at start, their counts at exit.
//!
//! Exit codes: 0 POWEROFF heartbeat; 1 I/O error (bind, socket, log); 2 bad
//! command line or configuration; 3 link closed without POWEROFF; 4 parent gone
//! (`--parent-pid`); 130 SIGINT; 143 SIGTERM. Every exit after listening flushes
//! the log and (unless `--quiet`) prints one statistics line to stderr.
//!
//! `sitl config --print` prints the `[sim]` and `[link]` tables with every
//! default (and `[autopilot]` / `[gcs]` as given), a valid `--config` file.

mod shell;

fn main() -> std::process::ExitCode {
    shell::cli::main()
}
