//! The lockstep loop on the simulator link (PX4's HIL convention).
//!
//! Per step the simulator sends ground truth, a motion-capture sample when one is
//! due, and the IMU sample last; the IMU sample's `time_usec` is this process's
//! clock. The autopilot answers each IMU sample with one HIL_ACTUATOR_CONTROLS
//! carrying the same time; the simulator advances only when it arrives.
//!
//! One tick ([`run`]) is a pipeline: receive a batch, estimate, command,
//! control and mix, send, log. The control law runs on simulation time only;
//! the wall clock and the thread's CPU clock are read by [`TickTimer`] for the
//! tick statistics ([`LoopStats`]), never by the control path.

use super::logs::AutopilotLog;
use super::signals::Stop;
use super::ShellError;
use crate::control::VehicleState;
use crate::pilot::{Pilot, PilotOutput};
use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mission::FlatOutput;
use simlink::frames::GeoOrigin;
use simlink::hil::{self, ActuatorMsg, HilMsg};
use simlink::transport::{Link, LinkError};
use std::time::Duration;

/// What a driver wants at one tick.
#[derive(Debug, Clone, Copy)]
pub struct DriverCommand {
    pub setpoint: FlatOutput,
    pub armed: bool,
    pub hold_integrators: bool,
    /// Phase code for the log (see docs/logs.md).
    pub phase: f64,
    /// The mode the vehicle reports (HEARTBEAT custom_mode).
    pub mode: crate::modes::FlightMode,
    pub done: bool,
    /// Fly the blind descent (motion capture lost) instead of the set-point.
    pub descend_blind: bool,
}

/// Where set-points come from: a mission file, or (serve mode) the commander
/// driven by ground stations.
pub trait Driver {
    /// The command for this tick; `healthy` is the estimator's health.
    fn command(
        &mut self,
        t_us: u64,
        estimate: Option<&VehicleState>,
        healthy: bool,
    ) -> DriverCommand;
    /// After the control update (telemetry, records).
    fn after_tick(&mut self, _t_us: u64, _cmd: &DriverCommand, _out: &PilotOutput) {}
    /// A changed autopilot configuration to apply before this tick's control
    /// update (a ground station tuned a gain): applied bumplessly.
    fn take_config(&mut self) -> Option<crate::config::AutopilotConfig> {
        None
    }
}

/// How the loop ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoopEnd {
    /// The driver finished (mission landed).
    Done { t_us: u64 },
    /// SIGINT/SIGTERM.
    Signal { signal: i32, t_us: u64 },
}

/// Counters of one run.
#[derive(Debug, Clone, Default)]
pub struct LoopStats {
    pub ticks: u64,
    pub last_t_us: u64,
    pub bad_messages: u64,
    /// Ticks whose own work (IMU sample in → actuator command out, including
    /// the ground-station handling) took longer than the control period, in
    /// this thread's CPU time: the deadline misses the autopilot's work would
    /// cause on a dedicated core (time spent waiting for a core is the host's).
    pub overruns: u64,
    /// Control ticks missed in simulation time: IMU samples more than 1.5
    /// periods after the previous one (each such gap counts the periods it
    /// skipped). The lockstep deadline: in lockstep every sample is answered
    /// before the simulator steps on, so this is 0 whatever the ground
    /// stations do; a non-zero count means the loop fell out of lockstep.
    pub missed_ticks: u64,
    /// The longest tick's work, CPU µs.
    pub max_tick_us: u64,
    /// When it happened, simulation µs (to find its cause in the logs).
    pub max_tick_at_us: u64,
    /// The first [`SLOW_TICKS_KEPT`] ticks over the period in CPU time, with
    /// where their time went (to tell the GCS handling from the control law
    /// from the logs).
    pub slow_ticks: Vec<SlowTick>,
    /// Every tick's CPU time, for percentiles: one rare slow tick is the
    /// host's (a shared VM charges interrupt time to whatever thread runs),
    /// a shift of the 99.9th percentile is ours.
    pub tick_cpu: TickHistogram,
    /// The same in wall time (includes the host's preemption), for reports.
    pub wall_overruns: u64,
    pub max_tick_wall_us: u64,
}

/// Tick times in [`TickHistogram::BIN_US`] bins up to
/// [`TickHistogram::MAX_US`], the rest in the last bin.
#[derive(Debug, Clone)]
pub struct TickHistogram {
    bins: Vec<u64>,
    count: u64,
}

impl Default for TickHistogram {
    fn default() -> Self {
        TickHistogram {
            bins: vec![0; (Self::MAX_US / Self::BIN_US) as usize + 1],
            count: 0,
        }
    }
}

impl TickHistogram {
    pub const BIN_US: u64 = 5;
    pub const MAX_US: u64 = 10_000;

    pub fn add(&mut self, us: u64) {
        let last = self.bins.len() - 1;
        let i = usize::try_from(us / Self::BIN_US).map_or(last, |i| i.min(last));
        self.bins[i] += 1;
        self.count += 1;
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The upper edge of the bin holding the `q` quantile (0 ≤ q ≤ 1), µs:
    /// at least that fraction of the ticks took no longer. 0 when empty;
    /// [`TickHistogram::MAX_US`] and beyond report `MAX_US + BIN_US`.
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let want = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= want {
                return (i as u64 + 1) * Self::BIN_US;
            }
        }
        (self.bins.len() as u64) * Self::BIN_US
    }
}

/// Control periods skipped between two IMU samples at `prev_us` and `t_us`
/// ([`LoopStats::missed_ticks`]): 0 for a gap up to 1.5 periods, else the
/// whole periods in the gap less the one that was flown.
pub fn missed_between(prev_us: u64, t_us: u64, period_us: f64) -> u64 {
    let gap_us = t_us.saturating_sub(prev_us) as f64;
    if period_us > 0.0 && gap_us > 1.5 * period_us {
        ((gap_us / period_us).round() as u64).saturating_sub(1)
    } else {
        0
    }
}

/// How many slow ticks [`LoopStats::slow_ticks`] keeps.
pub const SLOW_TICKS_KEPT: usize = 16;

/// One tick over the period: when, and its CPU time per part, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SlowTick {
    pub t_us: u64,
    /// The driver's command (the ground-station input and the commander).
    pub command_us: u64,
    /// Estimate, control law and mixer.
    pub control_us: u64,
    /// The actuator message to the simulator.
    pub link_us: u64,
    /// The `autopilot.csv` row.
    pub log_us: u64,
    /// The driver's after-tick (telemetry out).
    pub after_us: u64,
}

impl std::fmt::Display for SlowTick {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "t={:.3}s command {} control {} link {} log {} after {}",
            self.t_us as f64 * 1e-6,
            self.command_us,
            self.control_us,
            self.link_us,
            self.log_us,
            self.after_us
        )
    }
}

/// This thread's CPU time, µs (CLOCK_THREAD_CPUTIME_ID; 0 if unavailable).
/// Public for the flood test's host-noise probe, which must measure the same way.
pub fn thread_cpu_us() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer and has
    // no other effect; on failure (it cannot fail for this clock on Linux) the
    // zero value is kept.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64) * 1_000_000 + (ts.tv_nsec as u64) / 1000
}

/// The loop's fixed inputs.
pub struct LoopSetup<'a> {
    pub rotor_max_n: f64,
    pub nominal_dt_s: f64,
    pub origin: GeoOrigin,
    pub stop: &'a Stop,
    /// The browser view's tap (`--view`, docs/view.md): a decimated frame into a
    /// lock-free queue, no system call.
    pub view: Option<&'a super::view::Tap>,
}

/// MAV_STATE_POWEROFF heartbeat: tells `sitl` the flight is over (it exits 0).
pub fn send_poweroff(link: &mut Link) -> std::io::Result<()> {
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_POWEROFF,
        mavlink_version: 3,
    });
    link.send(&msg)?;
    link.flush()
}

/// The peer went away (as opposed to a local I/O failure).
fn link_lost(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::{BrokenPipe, ConnectionAborted, ConnectionReset, UnexpectedEof};
    matches!(
        e.kind(),
        BrokenPipe | ConnectionReset | ConnectionAborted | UnexpectedEof
    )
}

/// What one receive brought: the tick's IMU sample, or the end of the loop.
enum Batch {
    Imu(hil::ImuMsg),
    End(LoopEnd),
}

/// Receives one batch: everything up to and including the IMU sample (motion
/// capture to the estimator, truth to the viewer on the way).
fn recv_batch(
    link: &mut Link,
    pilot: &mut Pilot,
    setup: &LoopSetup,
    stats: &mut LoopStats,
    sim_alive: &mut impl FnMut() -> Option<String>,
) -> Result<Batch, ShellError> {
    let closed = |stats: &LoopStats, detail: String| ShellError::SimClosed {
        t_s: stats.last_t_us as f64 * 1e-6,
        detail,
    };
    loop {
        if let Some(signal) = setup.stop.requested() {
            let _ = send_poweroff(link);
            return Ok(Batch::End(LoopEnd::Signal {
                signal,
                t_us: stats.last_t_us,
            }));
        }
        let msg = match link.recv() {
            Ok((_, msg)) => msg,
            Err(LinkError::Timeout) => match sim_alive() {
                Some(why) => return Err(closed(stats, why)),
                None => continue,
            },
            Err(LinkError::Closed) => {
                if let Some(signal) = setup.stop.requested() {
                    return Ok(Batch::End(LoopEnd::Signal {
                        signal,
                        t_us: stats.last_t_us,
                    }));
                }
                return Err(closed(stats, sim_alive().unwrap_or_default()));
            }
            Err(LinkError::Io(e)) if link_lost(&e) => {
                return Err(closed(stats, sim_alive().unwrap_or_default()))
            }
            Err(e) => return Err(ShellError::Io(std::io::Error::other(e.to_string()))),
        };
        match hil::decode(&msg, &setup.origin) {
            Ok(HilMsg::Imu(m)) => return Ok(Batch::Imu(m)),
            Ok(HilMsg::Mocap(m)) => pilot.on_mocap(m.time_us, m.pos_m, m.vel_mps, m.rot),
            Ok(HilMsg::Truth(m)) => {
                if let Some(v) = setup.view {
                    v.on_truth(&m);
                }
            }
            Ok(HilMsg::Other(_)) => {
                if let Some((v, p)) = setup
                    .view
                    .and_then(|v| Some((v, hil::decode_truth_position(&msg)?)))
                {
                    v.on_precise_position(&p);
                }
            }
            Ok(_) => {}
            Err(_) => stats.bad_messages += 1,
        }
    }
}

/// The control step's dt from the IMU time stamps (PX4's way), the nominal
/// period when they are odd; counts the periods the stamps skipped
/// ([`LoopStats::missed_ticks`]).
struct ImuClock {
    prev_us: Option<u64>,
    nominal_dt_s: f64,
}

impl ImuClock {
    fn dt_s(&mut self, t_us: u64, stats: &mut LoopStats) -> f64 {
        let dt_s = match self.prev_us {
            Some(p) if t_us > p && t_us - p <= 100_000 => (t_us - p) as f64 * 1e-6,
            _ => self.nominal_dt_s,
        };
        if let Some(p) = self.prev_us {
            stats.missed_ticks += missed_between(p, t_us, self.nominal_dt_s * 1e6);
        }
        self.prev_us = Some(t_us);
        dt_s
    }
}

/// A tick's CPU time per part and its wall time (the statistics' only clocks).
struct TickTimer {
    wall0: std::time::Instant,
    /// CPU µs at the start and after command, control, send and log.
    marks: [u64; 5],
    n: usize,
}

impl TickTimer {
    fn start() -> Self {
        let mut marks = [0; 5];
        marks[0] = thread_cpu_us();
        Self {
            wall0: std::time::Instant::now(),
            marks,
            n: 1,
        }
    }

    /// The end of the next part.
    fn mark(&mut self) {
        if let Some(m) = self.marks.get_mut(self.n) {
            *m = thread_cpu_us();
            self.n += 1;
        }
    }

    /// The whole tick (the last part, the driver's after-tick, ends now).
    fn finish(self, t_us: u64) -> TickTime {
        let end = thread_cpu_us();
        let m = self.marks;
        let d = |a: u64, b: u64| b.saturating_sub(a);
        TickTime {
            wall_us: self.wall0.elapsed().as_micros() as u64,
            cpu_us: d(m[0], end),
            parts: SlowTick {
                t_us,
                command_us: d(m[0], m[1]),
                control_us: d(m[1], m[2]),
                link_us: d(m[2], m[3]),
                log_us: d(m[3], m[4]),
                after_us: d(m[4], end),
            },
        }
    }
}

/// One tick's times, µs.
struct TickTime {
    wall_us: u64,
    cpu_us: u64,
    parts: SlowTick,
}

impl LoopStats {
    /// Counts one tick of `period_us` that took `t`.
    fn record(&mut self, t: &TickTime, period_us: f64) {
        let t_us = t.parts.t_us;
        self.max_tick_wall_us = self.max_tick_wall_us.max(t.wall_us);
        if t.wall_us as f64 > period_us {
            self.wall_overruns += 1;
        }
        self.tick_cpu.add(t.cpu_us);
        if t.cpu_us > self.max_tick_us {
            self.max_tick_us = t.cpu_us;
            self.max_tick_at_us = t_us;
        }
        if t.cpu_us as f64 > period_us {
            self.overruns += 1;
            if self.slow_ticks.len() < SLOW_TICKS_KEPT {
                self.slow_ticks.push(t.parts);
            }
        }
        self.ticks += 1;
        self.last_t_us = t_us;
    }
}

/// The control law and the mixer for the driver's command.
fn control(pilot: &mut Pilot, cmd: &DriverCommand, t_us: u64, dt_s: f64) -> PilotOutput {
    if cmd.hold_integrators {
        pilot.reset_controller();
    }
    if cmd.armed && cmd.descend_blind {
        pilot.control_blind_descent(t_us, crate::commander::BLIND_DESCENT_MPS, dt_s)
    } else {
        pilot.control(t_us, &cmd.setpoint, cmd.armed, dt_s)
    }
}

/// The tick's HIL_ACTUATOR_CONTROLS: rotor forces as fractions of the full
/// thrust.
fn send_actuators(
    link: &mut Link,
    t_us: u64,
    cmd: &DriverCommand,
    out: &PilotOutput,
    rotor_max_n: f64,
    sim_alive: &mut impl FnMut() -> Option<String>,
) -> Result<(), ShellError> {
    let act = ActuatorMsg {
        time_us: t_us,
        rotor_frac: out.rotor_cmd_n.map(|f| (f / rotor_max_n).clamp(0.0, 1.0)),
        armed: cmd.armed,
        lockstep: true,
    };
    match link
        .send(&hil::encode_actuators(&act))
        .and_then(|()| link.flush())
    {
        Ok(()) => Ok(()),
        Err(e) if link_lost(&e) => Err(ShellError::SimClosed {
            t_s: t_us as f64 * 1e-6,
            detail: sim_alive().unwrap_or_default(),
        }),
        Err(e) => Err(e.into()),
    }
}

/// Runs until the driver is done, a signal arrives, or the link fails.
pub fn run(
    link: &mut Link,
    pilot: &mut Pilot,
    driver: &mut dyn Driver,
    log: &mut AutopilotLog,
    setup: &LoopSetup,
    stats: &mut LoopStats,
    mut sim_alive: impl FnMut() -> Option<String>,
) -> Result<LoopEnd, ShellError> {
    // A timeout lets the loop notice signals and a hung simulator; in lockstep at
    // full speed the reply arrives in microseconds, so it never fires then.
    link.set_read_timeout(Some(Duration::from_millis(100)))?;
    let mut clock = ImuClock {
        prev_us: None,
        nominal_dt_s: setup.nominal_dt_s,
    };
    loop {
        let imu = match recv_batch(link, pilot, setup, stats, &mut sim_alive)? {
            Batch::Imu(m) => m,
            Batch::End(end) => return Ok(end),
        };
        let t_us = imu.time_us;
        let mut timer = TickTimer::start();
        // Estimate.
        pilot.on_imu(t_us, imu.gyro_radps, imu.accel_mps2);
        // Command.
        let cmd = driver.command(t_us, pilot.estimate(t_us).as_ref(), pilot.healthy(t_us));
        if let Some(cfg) = driver.take_config() {
            pilot.apply_config(&cfg);
        }
        timer.mark();
        if cmd.done {
            send_poweroff(link)?;
            log.flush()?;
            return Ok(LoopEnd::Done { t_us });
        }
        // Control and mix.
        let dt_s = clock.dt_s(t_us, stats);
        let out = control(pilot, &cmd, t_us, dt_s);
        timer.mark();
        // Send.
        send_actuators(link, t_us, &cmd, &out, setup.rotor_max_n, &mut sim_alive)?;
        timer.mark();
        // Log.
        log.row(
            t_us,
            cmd.phase,
            cmd.armed,
            &cmd.setpoint,
            &out,
            pilot.healthy(t_us),
        )?;
        if let Some(v) = setup.view.filter(|v| v.due(t_us)) {
            v.publish(super::view::tick_frame(t_us, &cmd, &out));
        }
        timer.mark();
        driver.after_tick(t_us, &cmd, &out);
        stats.record(&timer.finish(t_us), setup.nominal_dt_s * 1e6);
    }
}

#[cfg(test)]
mod tests {
    use super::{missed_between, TickHistogram};

    #[test]
    fn missed_ticks_count_the_skipped_periods() {
        assert_eq!(missed_between(0, 2000, 2000.0), 0);
        assert_eq!(
            missed_between(0, 2900, 2000.0),
            0,
            "jitter within half a period"
        );
        assert_eq!(missed_between(0, 4000, 2000.0), 1);
        assert_eq!(missed_between(0, 10_000, 2000.0), 4);
        assert_eq!(
            missed_between(5000, 4000, 2000.0),
            0,
            "time going back is no gap"
        );
    }

    #[test]
    fn quantiles_are_bin_upper_edges() {
        let mut h = TickHistogram::default();
        assert_eq!(h.quantile_us(0.5), 0);
        for us in 1..=1000 {
            h.add(us);
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.quantile_us(0.5), 505); // the 500th, in [500, 505)
        assert_eq!(h.quantile_us(0.999), 1000); // the 999th, in [995, 1000)
        assert_eq!(h.quantile_us(1.0), 1005); // 1000 µs is in the [1000, 1005) bin
        h.add(u64::MAX); // beyond the range: the last bin, no overflow
        assert_eq!(
            h.quantile_us(1.0),
            TickHistogram::MAX_US + TickHistogram::BIN_US
        );
        assert_eq!(h.quantile_us(0.5), 505);
    }
}
