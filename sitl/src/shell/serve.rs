//! The lockstep server: one autopilot connection, one actuator message per
//! step, one batch of samples back.
//!
//! Batch of a step (one flush): HIL_STATE_QUATERNION (truth), ODOMETRY (mocap,
//! when a sample fell due) and HIL_SENSOR (IMU) LAST: the IMU marks the end of
//! the batch. The t = 0 batch goes out as soon as the autopilot connects.
//! With `[sim.faults]` the truth and mocap messages may be missing from a batch
//! (loss, dropout) and a mocap sample may arrive steps after its measurement
//! (latency); the HIL_SENSOR is always there.

use std::io;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use simlink::common::MavMessage;
use simlink::{
    decode, encode_imu, encode_mocap, encode_truth, encode_truth_position, CsvLog, Endpoint,
    GeoOrigin, HilMsg, ImuMsg, Link, LinkError, Listener, MocapMsg, TruthMsg,
};
use sitl::{SimConfig, StepOutput, Stepper};

use super::truth_log::{fill_row, TRUTH_COLUMNS, VALUES};

/// Exit codes of the serving process.
pub mod exit {
    /// The autopilot sent HEARTBEAT with MAV_STATE_POWEROFF: flight over.
    pub const POWEROFF: u8 = 0;
    /// I/O error (bind, socket, log file).
    pub const IO: u8 = 1;
    /// Bad command line or configuration.
    pub const USAGE: u8 = 2;
    /// The autopilot closed the link without a POWEROFF heartbeat.
    pub const LINK_CLOSED: u8 = 3;
    /// `--parent-pid` is no longer our parent.
    pub const PARENT_GONE: u8 = 4;
    /// SIGINT.
    pub const SIGINT: u8 = 130;
    /// SIGTERM.
    pub const SIGTERM: u8 = 143;
}

/// MAV_STATE_POWEROFF: the autopilot's "flight over".
const MAV_STATE_POWEROFF: u8 = 7;
/// Poll period of the non-blocking accept.
const ACCEPT_POLL: Duration = Duration::from_millis(20);
/// Read timeout of the link: how often signals and the parent are checked
/// while waiting for the autopilot.
const READ_POLL: Duration = Duration::from_millis(100);

/// Pacing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// As fast as the autopilot answers; the wall clock is never read in the loop.
    Max,
    /// Simulation time ≤ factor × wall time since the connection.
    Factor(f64),
}

/// Everything the command line decides.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    pub instance: u16,
    pub seed: u64,
    pub speed: Speed,
    pub listen: String,
    pub log_dir: Option<PathBuf>,
    /// Start at rest on the floor at (x, y, 0), heading yaw.
    pub start_xy_yaw: [f64; 3],
    pub parent_pid: Option<u32>,
    pub quiet: bool,
    /// Also send the true position as f32 LOCAL_POSITION_NED after each
    /// HIL_STATE_QUATERNION (`--precise-truth`, for the autopilot's browser view).
    pub precise_truth: bool,
}

/// Why serving ended.
#[derive(Debug)]
enum End {
    PowerOff,
    LinkClosed(String),
    ParentGone(u32),
    Signal(u8),
    Io(String),
}

/// Counters for the final statistics line.
#[derive(Debug, Default)]
struct Counters {
    steps: u64,
    ignored_msgs: u64,
    decode_errors: u64,
    lockstep_mismatches: u64,
}

/// SIGINT / SIGTERM flags.
struct Signals {
    int: Arc<AtomicBool>,
    term: Arc<AtomicBool>,
}

impl Signals {
    fn register() -> io::Result<Signals> {
        let s = Signals {
            int: Arc::new(AtomicBool::new(false)),
            term: Arc::new(AtomicBool::new(false)),
        };
        signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&s.int))?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&s.term))?;
        Ok(s)
    }

    fn pending(&self) -> Option<u8> {
        if self.term.load(Ordering::Relaxed) {
            Some(exit::SIGTERM)
        } else if self.int.load(Ordering::Relaxed) {
            Some(exit::SIGINT)
        } else {
            None
        }
    }
}

/// The checks made while waiting (accept polls and read timeouts).
fn interrupted(signals: &Signals, parent_pid: Option<u32>) -> Option<End> {
    if let Some(code) = signals.pending() {
        return Some(End::Signal(code));
    }
    match parent_pid {
        Some(pid) if std::os::unix::process::parent_id() != pid => Some(End::ParentGone(pid)),
        _ => None,
    }
}

/// How far behind wall time a paced simulation may fall before the pacing
/// anchor moves (see [`Pacer`]): 50 ms, a few control periods of a ground
/// station's stream.
const PACE_SLACK: Duration = Duration::from_millis(50);

/// Serves one autopilot; returns the process exit code.
pub fn serve(cfg: &SimConfig, opts: &ServeOptions) -> u8 {
    let endpoint: Endpoint = match opts.listen.parse() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("sitl: error: --listen: {e}");
            return exit::USAGE;
        }
    };
    let mut stepper = match Stepper::new(cfg, opts.seed) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("sitl: error: sim.{e}");
            return exit::USAGE;
        }
    };
    let [x, y, yaw] = opts.start_xy_yaw;
    stepper.place(qball::Vec3::new(x, y, 0.0), yaw);
    let signals = match Signals::register() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("sitl: error: cannot install signal handlers: {e}");
            return exit::IO;
        }
    };
    let mut log = match open_log(opts) {
        Ok(l) => l,
        Err(code) => return code,
    };
    let link = match connect(cfg, &endpoint, &signals, opts) {
        Ok(l) => l,
        Err(end) => {
            return finish(
                end,
                &stepper,
                None,
                &mut log,
                &Counters::default(),
                None,
                opts,
            )
        }
    };
    // Wall clock: read here and once at the end for the statistics line; in the
    // loop only when pacing (--speed N), never with --speed max.
    let wall_start = Instant::now();
    let mut server = Server {
        stepper: &mut stepper,
        link,
        log: &mut log,
        counters: Counters::default(),
        signals: &signals,
        parent_pid: opts.parent_pid,
        f_max: cfg.vehicle.rotor_max_n,
        origin: GeoOrigin::default(),
        row: [0.0; VALUES],
        precise_truth: opts.precise_truth,
    };
    let end = server.run(&mut Pacer::new(opts.speed, wall_start));
    let wall = wall_start.elapsed();
    let Server { link, counters, .. } = server;
    finish(
        end,
        &stepper,
        Some(&link),
        &mut log,
        &counters,
        Some(wall),
        opts,
    )
}

/// truth.csv in the log folder, if there is one; Err is the exit code.
fn open_log(opts: &ServeOptions) -> Result<Option<CsvLog>, u8> {
    let Some(dir) = &opts.log_dir else {
        return Ok(None);
    };
    let path = dir.join("truth.csv");
    CsvLog::create(&path, &TRUTH_COLUMNS[1..])
        .map(Some)
        .map_err(|e| {
            eprintln!("sitl: error: cannot create {}: {e}", path.display());
            exit::IO
        })
}

/// Listens, says so, and waits for the one autopilot (polling signals and the
/// parent); the link comes back set up for `opts.speed`.
fn connect(
    cfg: &SimConfig,
    endpoint: &Endpoint,
    signals: &Signals,
    opts: &ServeOptions,
) -> Result<Link, End> {
    let listener = Listener::bind(endpoint)
        .map_err(|e| End::Io(format!("cannot listen on {endpoint}: {e}")))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| End::Io(format!("{endpoint}: {e}")))?;
    if !opts.quiet {
        let speed = match opts.speed {
            Speed::Max => "max".to_string(),
            Speed::Factor(f) => format!("{f}"),
        };
        eprintln!(
            "sitl: listening on {} (instance {}, seed {}, speed {speed})",
            listener.local_endpoint(),
            opts.instance,
            opts.seed
        );
        if let Some(faults) = cfg.faults.summary() {
            eprintln!("sitl: fault injection: {faults}");
        }
    }
    let mut link = loop {
        if let Some(end) = interrupted(signals, opts.parent_pid) {
            return Err(end);
        }
        match listener.accept() {
            Ok(l) => break l,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::sleep(ACCEPT_POLL),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(End::Io(format!("accept on {endpoint}: {e}"))),
        }
    };
    // One autopilot per process: stop listening (removes a Unix socket file).
    drop(listener);
    // As fast as possible: spin, yield, then block (simlink::transport::wait).
    if opts.speed == Speed::Max {
        if let Err(e) = link.set_busy_poll(Some(simlink::transport::LOCKSTEP_SPIN)) {
            eprintln!("sitl: warning: busy polling unavailable ({e}); using blocking reads");
        }
    }
    link.set_read_timeout(Some(READ_POLL))
        .map_err(|e| End::Io(format!("link: {e}")))?;
    Ok(link)
}

/// Paces simulation time at `factor` × wall time from an anchor (`--speed N`);
/// does nothing at `--speed max`, where no clock is read.
struct Pacer {
    factor: Option<f64>,
    wall_start: Instant,
    anchor: Duration,
}

impl Pacer {
    fn new(speed: Speed, wall_start: Instant) -> Self {
        let factor = match speed {
            Speed::Max => None,
            Speed::Factor(f) => Some(f),
        };
        Pacer {
            factor,
            wall_start,
            anchor: Duration::ZERO,
        }
    }

    /// Waits until simulation time `t_us` is due. When the host stalls and the
    /// simulation falls more than PACE_SLACK behind, the anchor moves instead
    /// of the simulation racing to catch up: a burst would deliver seconds of
    /// simulated flight in a few milliseconds of wall time, and a ground
    /// station's real-time stream would look stalled to the vehicle.
    fn wait(&mut self, t_us: u64) {
        let Some(factor) = self.factor else {
            return;
        };
        let due = self.anchor + Duration::from_secs_f64(t_us as f64 * 1e-6 / factor);
        let elapsed = self.wall_start.elapsed();
        if due > elapsed {
            std::thread::sleep(due - elapsed);
        } else if elapsed - due > PACE_SLACK {
            self.anchor += elapsed - due;
        }
    }
}

/// The serving side of the lockstep link: the plant and its I/O.
struct Server<'a> {
    stepper: &'a mut Stepper,
    link: Link,
    log: &'a mut Option<CsvLog>,
    counters: Counters,
    signals: &'a Signals,
    parent_pid: Option<u32>,
    f_max: f64,
    origin: GeoOrigin,
    row: [f64; VALUES],
    precise_truth: bool,
}

impl Server<'_> {
    /// The lockstep loop, one step per pass; returns why it ended.
    fn run(&mut self, pacer: &mut Pacer) -> End {
        let mut out = self.stepper.start();
        loop {
            if let Err(end) = self.send_batch(&out) {
                return end;
            }
            let cmd = match self.recv_command(out.time_us) {
                Ok(cmd) => cmd,
                Err(end) => return end,
            };
            out = self.stepper.advance(&cmd);
            self.counters.steps += 1;
            pacer.wait(out.time_us);
        }
    }

    /// Sends one step's batch: truth (unless lost), mocap if any, IMU last; one
    /// flush. Logs it (truth.csv has every step, lost on the link or not).
    fn send_batch(&mut self, out: &StepOutput) -> Result<(), End> {
        let truth = TruthMsg {
            time_us: out.time_us,
            pos_m: out.truth.pos_m,
            vel_mps: out.truth.vel_mps,
            rot: out.truth.rot,
            rate_radps: out.truth.rate_radps,
            accel_mps2: out.accel_mps2,
        };
        let link = &mut self.link;
        let mut send = |m: &MavMessage| link.send(m).map_err(|e| send_error(out, e));
        if out.truth_delivered {
            send(&encode_truth(&truth, &self.origin))?;
            if self.precise_truth {
                send(&encode_truth_position(
                    out.time_us,
                    &truth.pos_m,
                    &truth.vel_mps,
                ))?;
            }
        }
        if let Some(m) = &out.mocap {
            send(&encode_mocap(&MocapMsg {
                time_us: m.time_us,
                pos_m: m.pos_m,
                vel_mps: m.vel_mps,
                rot: m.rot,
            }))?;
        }
        send(&encode_imu(&ImuMsg {
            time_us: out.imu.time_us,
            gyro_radps: out.imu.gyro_radps,
            accel_mps2: out.imu.accel_mps2,
        }))?;
        self.link.flush().map_err(|e| send_error(out, e))?;
        if let Some(l) = self.log.as_mut() {
            fill_row(out, &mut self.row);
            l.row(out.time_us, &self.row)
                .map_err(|e| End::Io(format!("truth.csv: {e}")))?;
        }
        Ok(())
    }

    /// Waits for the actuator message that answers the batch of `t_us` (other
    /// messages are counted and skipped); the rotor command, N.
    fn recv_command(&mut self, t_us: u64) -> Result<[f64; 4], End> {
        loop {
            if let Some(code) = self.signals.pending() {
                return Err(End::Signal(code));
            }
            let msg = match self.link.recv() {
                Ok((_, msg)) => msg,
                Err(LinkError::Timeout) => match interrupted(self.signals, self.parent_pid) {
                    Some(end) => return Err(end),
                    None => continue,
                },
                Err(LinkError::Closed) => return Err(LinkClosedAt(t_us).into_end(None)),
                Err(LinkError::Io(e)) => {
                    return Err(match e.kind() {
                        io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionAborted => {
                            LinkClosedAt(t_us).into_end(Some(&e))
                        }
                        _ => End::Io(format!("recv: {e}")),
                    })
                }
            };
            if let Some(cmd) = self.command_of(&msg, t_us)? {
                return Ok(cmd);
            }
        }
    }

    /// The rotor command a message carries, if it ends the step.
    fn command_of(&mut self, msg: &MavMessage, t_us: u64) -> Result<Option<[f64; 4]>, End> {
        let c = &mut self.counters;
        match decode(msg, &self.origin) {
            Ok(HilMsg::Actuators(a)) => {
                if a.time_us != t_us {
                    c.lockstep_mismatches += 1;
                    if c.lockstep_mismatches == 1 {
                        eprintln!(
                            "sitl: warning: HIL_ACTUATOR_CONTROLS time_usec {} != sim time {t_us} µs (lockstep mismatch; applied anyway, counted, warned once)",
                            a.time_us
                        );
                    }
                }
                Ok(Some(rotor_command(&a.rotor_frac, a.armed, self.f_max)))
            }
            Ok(HilMsg::Heartbeat { system_status }) if system_status == MAV_STATE_POWEROFF => {
                Err(End::PowerOff)
            }
            Ok(_) => {
                c.ignored_msgs += 1;
                Ok(None)
            }
            Err(e) => {
                c.decode_errors += 1;
                if c.decode_errors == 1 {
                    eprintln!("sitl: warning: undecodable message ({e}); counted, warned once");
                }
                // A bad actuator message still ends the step (else both sides
                // would wait forever): its raw controls, clamped to [0, 1]
                // (non-finite → 0 in the plant).
                let MavMessage::HIL_ACTUATOR_CONTROLS(d) = msg else {
                    return Ok(None);
                };
                let armed = d
                    .mode
                    .contains(simlink::common::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                let frac = [0, 1, 2, 3].map(|i| f64::from(d.controls[i]));
                if d.time_usec != t_us {
                    c.lockstep_mismatches += 1;
                }
                Ok(Some(rotor_command(&frac, armed, self.f_max)))
            }
        }
    }
}

/// A failed send: the peer is gone (closed) or a real I/O error.
fn send_error(out: &StepOutput, e: io::Error) -> End {
    match e.kind() {
        io::ErrorKind::BrokenPipe
        | io::ErrorKind::ConnectionReset
        | io::ErrorKind::ConnectionAborted
        | io::ErrorKind::NotConnected => LinkClosedAt(out.time_us).into_end(Some(&e)),
        _ => End::Io(format!("send: {e}")),
    }
}

struct LinkClosedAt(u64);

impl LinkClosedAt {
    fn into_end(self, cause: Option<&io::Error>) -> End {
        let t = self.0 as f64 * 1e-6;
        End::LinkClosed(match cause {
            None => format!("autopilot link closed without shutdown at t = {t:.6} s"),
            Some(e) => format!("autopilot link closed without shutdown at t = {t:.6} s ({e})"),
        })
    }
}

/// The rotor command of one HIL_ACTUATOR_CONTROLS, N.
fn rotor_command(rotor_frac: &[f64; 4], armed: bool, f_max: f64) -> [f64; 4] {
    if !armed {
        return [0.0; 4];
    }
    // clamp keeps NaN as NaN; the plant maps non-finite commands to 0.
    rotor_frac.map(|f| f.clamp(0.0, 1.0) * f_max)
}

/// Flushes the log, prints the reason and the statistics; the exit code.
fn finish(
    end: End,
    stepper: &Stepper,
    link: Option<&Link>,
    log: &mut Option<CsvLog>,
    counters: &Counters,
    wall: Option<Duration>,
    opts: &ServeOptions,
) -> u8 {
    let mut code = match &end {
        End::PowerOff => exit::POWEROFF,
        End::LinkClosed(why) => {
            eprintln!("sitl: {why}");
            exit::LINK_CLOSED
        }
        End::ParentGone(pid) => {
            eprintln!(
                "sitl: parent process {pid} is gone (parent is now {}): exiting",
                std::os::unix::process::parent_id()
            );
            exit::PARENT_GONE
        }
        End::Signal(code) => {
            let name = if *code == exit::SIGTERM {
                "SIGTERM"
            } else {
                "SIGINT"
            };
            eprintln!("sitl: {name}: exiting");
            *code
        }
        End::Io(why) => {
            eprintln!("sitl: error: {why}");
            exit::IO
        }
    };
    if let Some(l) = log {
        if let Err(e) = l.flush() {
            eprintln!("sitl: error: truth.csv: {e}");
            if code == exit::POWEROFF {
                code = exit::IO;
            }
        }
    }
    if !opts.quiet {
        let sim_s = stepper.time_us() as f64 * 1e-6;
        let wall_s = wall.map_or(0.0, |w| w.as_secs_f64());
        let rtf = if wall_s > 0.0 { sim_s / wall_s } else { 0.0 };
        let stats = link.map(|l| l.stats()).unwrap_or_default();
        eprintln!(
            "sitl: {} steps, sim {sim_s:.3} s, wall {wall_s:.3} s, {rtf:.1}x real time, rx {} msgs ({} dropped, {} undecodable, {} ignored), tx {} msgs, {} lockstep mismatches",
            counters.steps,
            stats.rx_msgs,
            stats.rx_dropped,
            counters.decode_errors,
            counters.ignored_msgs,
            stats.tx_msgs,
            counters.lockstep_mismatches
        );
        if !stepper.faults().is_off() {
            let m = stepper.mocap_fault_stats();
            eprintln!(
                "sitl: faults: mocap {} delivered, {} lost, {} in dropout; truth {} lost",
                m.delivered,
                m.lost,
                m.dropped_out,
                stepper.truth_lost()
            );
        }
    }
    code
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotor_command_scales_clamps_and_disarms() {
        assert_eq!(
            rotor_command(&[0.5, 1.5, -0.1, 1.0], true, 6.0),
            [3.0, 6.0, 0.0, 6.0]
        );
        assert_eq!(rotor_command(&[0.5; 4], false, 6.0), [0.0; 4]);
        assert!(rotor_command(&[f64::NAN, 0.0, 0.0, 0.0], true, 6.0)[0].is_nan());
    }
}
