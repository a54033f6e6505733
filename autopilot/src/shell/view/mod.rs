//! The browser view (docs/view.md): a read-only page served by the process
//! itself, live (`autopilot sitl --view`, `autopilot fly ... --view`) or from a
//! flight's logs (`autopilot view LOGDIR`).
//!
//! The control tick's only part is [`Tap`]: every [`FRAME_PERIOD_US`] of
//! simulation time it copies one [`Frame`] (plain numbers) into a lock-free
//! bounded queue (`crossbeam_queue::ArrayQueue::force_push`: atomics only, no
//! allocation, no system call, never blocks; when full the oldest frame is
//! overwritten and counted). Everything else (JSON, sockets, the history a
//! reloaded page gets) runs in the viewer's own threads ([`server`]), which poll
//! that queue. A slow or stalled browser loses frames (counted); it cannot slow
//! the lockstep.

pub mod replay;
pub mod server;

use crate::modes::FlightMode;
use crossbeam_queue::ArrayQueue;
use simlink::TruthMsg;
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

pub use server::{ViewServer, ViewStats};

/// The address `--view` serves on without a value: loopback only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8088";

/// Simulation time between two frames, µs: 50 Hz (the issue asks for 30-60 Hz;
/// 50 Hz is every 10th tick at the 500 Hz control rate, so a frame always sits
/// on a control tick and on a truth.csv row).
pub const FRAME_PERIOD_US: u64 = 20_000;

/// Frames the tick can publish before the viewer thread polls (it polls every
/// 10 ms of wall time; at `--speed max` ~20x real time that is ~10 frames).
pub const QUEUE_FRAMES: usize = 1024;

/// One snapshot of the flight, paper world frame (z up), SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Simulation time, µs (the tick's IMU time = the truth message's time).
    pub t_us: u64,
    /// True CoM position, m (NaN until the first truth message).
    pub truth_m: [f64; 3],
    /// True rotation body → world, row-major.
    pub rot: [f64; 9],
    /// Estimated position, m (NaN without an estimate).
    pub est_m: [f64; 3],
    /// Set-point position, m, and heading, rad.
    pub sp_m: [f64; 3],
    pub sp_yaw_rad: f64,
    /// Rotor force commands after allocation, N (rotor order of `qball::mixer`).
    pub rotor_n: [f64; 4],
    /// The mode the vehicle reports.
    pub mode: &'static str,
    /// Phase code of autopilot.csv (docs/logs.md).
    pub phase: u8,
    pub armed: bool,
}

impl Frame {
    /// e = set-point − truth, m (the error tools/plot_flight.py plots).
    pub fn error_m(&self) -> [f64; 3] {
        [
            self.sp_m[0] - self.truth_m[0],
            self.sp_m[1] - self.truth_m[1],
            self.sp_m[2] - self.truth_m[2],
        ]
    }
}

/// The frame of one control tick (truth is filled in by [`Tap::publish`]).
pub fn tick_frame(
    t_us: u64,
    cmd: &super::lockstep::DriverCommand,
    out: &crate::pilot::PilotOutput,
) -> Frame {
    let sp = cmd.setpoint.pos_m;
    Frame {
        t_us,
        truth_m: [f64::NAN; 3],
        rot: [f64::NAN; 9],
        est_m: out
            .estimate
            .as_ref()
            .map_or([f64::NAN; 3], |e| [e.pos_m.x, e.pos_m.y, e.pos_m.z]),
        sp_m: [sp.x, sp.y, sp.z],
        sp_yaw_rad: cmd.setpoint.yaw_rad,
        rotor_n: out.rotor_cmd_n,
        mode: mode_name(cmd.mode),
        phase: cmd.phase.clamp(0.0, 255.0) as u8,
        armed: cmd.armed,
    }
}

/// A mode's name as the page shows it (PX4's names, as ground stations show them).
pub fn mode_name(m: FlightMode) -> &'static str {
    m.px4_name()
}

/// Counters shared between the tick side and the viewer threads.
#[derive(Debug, Default)]
pub struct TapCounters {
    pub published: AtomicU64,
    /// Frames overwritten in the queue before the viewer thread took them.
    pub overwritten: AtomicU64,
}

/// A batch's truth: time µs, position m, rotation (row-major).
type BatchTruth = (u64, [f64; 3], [f64; 9]);

/// The control tick's side: owned by the loop thread, touched once per tick.
pub struct Tap {
    queue: Arc<ArrayQueue<Frame>>,
    counters: Arc<TapCounters>,
    next_us: Cell<u64>,
    /// The latest truth of this batch.
    truth: Cell<Option<BatchTruth>>,
}

impl Tap {
    /// A tap and the queue its frames go to (for [`ViewServer::live`]).
    pub fn new() -> (Tap, Arc<ArrayQueue<Frame>>, Arc<TapCounters>) {
        let queue = Arc::new(ArrayQueue::new(QUEUE_FRAMES));
        let counters = Arc::new(TapCounters::default());
        (
            Tap {
                queue: queue.clone(),
                counters: counters.clone(),
                next_us: Cell::new(0),
                truth: Cell::new(None),
            },
            queue,
            counters,
        )
    }

    /// HIL_STATE_QUATERNION arrived (its position is ~1 cm quantised; the f32
    /// LOCAL_POSITION_NED that follows replaces it, [`Tap::on_precise_position`]).
    pub fn on_truth(&self, m: &TruthMsg) {
        let r = m.rot;
        let rot = [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
        ];
        self.truth
            .set(Some((m.time_us, [m.pos_m.x, m.pos_m.y, m.pos_m.z], rot)));
    }

    /// The batch's f32 true position (`sitl --precise-truth`).
    pub fn on_precise_position(&self, p: &qball::Vec3) {
        if let Some((t, _, rot)) = self.truth.get() {
            self.truth.set(Some((t, [p.x, p.y, p.z], rot)));
        }
    }

    /// Whether this tick publishes a frame (every [`FRAME_PERIOD_US`]).
    pub fn due(&self, t_us: u64) -> bool {
        t_us >= self.next_us.get()
    }

    /// Publishes the tick's frame (call when [`Tap::due`]); never blocks.
    pub fn publish(&self, mut frame: Frame) {
        let t = frame.t_us;
        self.next_us
            .set((t / FRAME_PERIOD_US + 1) * FRAME_PERIOD_US);
        if let Some((tt, p, rot)) = self.truth.get() {
            if tt == t {
                frame.truth_m = p;
                frame.rot = rot;
            }
        }
        self.counters.published.fetch_add(1, Ordering::Relaxed);
        if self.queue.force_push(frame).is_some() {
            self.counters.overwritten.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The static part of what the page shows: vehicle geometry, the capture
/// volume and the commanded path.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Scene {
    /// "live" or "replay".
    pub kind: &'static str,
    pub title: String,
    /// Rotor positions in the body frame, m (rotor order of `qball::mixer`).
    pub rotors_m: Vec<[f64; 3]>,
    /// Per-rotor maximum force, N (the colour scale's top).
    pub rotor_max_n: f64,
    /// Capture volume: x and y span, z height, m (the lab of the paper: 3 x 3 x 2 m).
    pub volume_m: [f64; 3],
    /// The commanded path, m (sampled; empty when not known in advance).
    pub path_m: Vec<[f64; 3]>,
    /// Frames per second of simulation time.
    pub frame_hz: f64,
}

impl Scene {
    pub fn new(kind: &'static str, title: String, arm_m: f64, rotor_max_n: f64) -> Scene {
        let mixer = qball::Mixer::new(arm_m, 0.0);
        Scene {
            kind,
            title,
            rotors_m: mixer
                .rotor_positions_m()
                .iter()
                .map(|p| [p.x, p.y, p.z])
                .collect(),
            rotor_max_n,
            volume_m: [3.0, 3.0, 2.0],
            path_m: Vec::new(),
            frame_hz: 1e6 / FRAME_PERIOD_US as f64,
        }
    }
}

/// `autopilot view LOGDIR`: serves the recorded flight until SIGINT/SIGTERM.
pub fn serve_replay(
    cfg: &crate::config::Config,
    dir: &std::path::Path,
    addr: std::net::SocketAddr,
) -> Result<std::process::ExitCode, String> {
    let frames = replay::load(dir)?;
    let mut scene = Scene::new(
        "replay",
        dir.file_name()
            .map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into()),
        cfg.autopilot.airframe.arm_m,
        cfg.sim.vehicle.rotor_max_n,
    );
    // The commanded path of a recorded flight: its set-points as flown.
    scene.path_m = frames.iter().map(|f| f.sp_m).collect();
    let stop = super::signals::Stop::install().map_err(|e| e.to_string())?;
    let server = ViewServer::replay(addr, &scene, &frames).map_err(|e| format!("{addr}: {e}"))?;
    eprintln!(
        "autopilot: replay of {} ({} frames, {:.1} s) at http://{}/; Ctrl-C stops",
        dir.display(),
        frames.len(),
        frames.last().map_or(0.0, |f| f.t_us as f64 * 1e-6),
        server.addr()
    );
    let signal = loop {
        if let Some(s) = stop.requested() {
            break s;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    eprintln!("autopilot: VIEW {}", server.stop());
    Ok(std::process::ExitCode::from(
        128u8.saturating_add(signal as u8),
    ))
}

/// The mission's commanded path as flown by a perfect vehicle: the mission
/// runner stepped at 20 Hz with its own set-point as the observation (landed
/// once a landing set-point reaches the floor). The real flight's transfer and
/// landing point depend on where the vehicle is, so this is the plan; the page
/// also draws the set-points as flown.
/// An item mission's path is not drawn ahead (its legs are built by the
/// commander at take-off); the flown set-points are.
pub fn planned_path(mission: &mission::Mission) -> Vec<[f64; 3]> {
    let mission::Mission::Plan(file) = mission else {
        return Vec::new();
    };
    let Ok(mut runner) = file.runner() else {
        return Vec::new();
    };
    let start = file.start_pos_m();
    let mut obs = mission::VehicleObs {
        pos_m: qball::Vec3::new(start.x, start.y, 0.0),
        vel_mps: qball::Vec3::zeros(),
        landed: true,
    };
    let limit_s = runner.time_limit_s();
    let mut out = Vec::new();
    let mut t = 0.0;
    while t < limit_s {
        let c = runner.update(t, &obs);
        let p = c.setpoint.pos_m;
        out.push([p.x, p.y, p.z]);
        if c.phase == mission::Phase::Done {
            break;
        }
        obs = mission::VehicleObs {
            pos_m: p,
            vel_mps: c.setpoint.vel_mps,
            landed: c.phase == mission::Phase::Land && p.z <= 0.02,
        };
        t += 0.05;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t_us: u64) -> Frame {
        Frame {
            t_us,
            truth_m: [f64::NAN; 3],
            rot: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            est_m: [0.0; 3],
            sp_m: [0.1, 0.2, 0.3],
            sp_yaw_rad: 0.0,
            rotor_n: [0.0; 4],
            mode: "MISSION",
            phase: 2,
            armed: true,
        }
    }

    #[test]
    fn tap_decimates_to_the_frame_period_and_overwrites_when_full() {
        let (tap, queue, counters) = Tap::new();
        // 500 Hz ticks for 10 s: 50 Hz frames = 500 of them.
        let mut n = 0;
        for k in 0..5000u64 {
            let t = k * 2000;
            if tap.due(t) {
                tap.publish(frame(t));
                n += 1;
            }
        }
        assert_eq!(n, 500);
        assert_eq!(counters.published.load(Ordering::Relaxed), 500);
        assert_eq!(queue.len(), 500);
        // Nobody polls: past QUEUE_FRAMES the oldest are overwritten, counted.
        for k in 0..QUEUE_FRAMES as u64 {
            tap.publish(frame(10_000_000 + k * FRAME_PERIOD_US));
        }
        assert_eq!(queue.len(), QUEUE_FRAMES);
        assert_eq!(counters.overwritten.load(Ordering::Relaxed), 500);
    }

    #[test]
    fn tap_uses_the_precise_truth_of_the_same_step_only() {
        let (tap, queue, _) = Tap::new();
        let m = TruthMsg {
            time_us: 40_000,
            pos_m: qball::Vec3::new(1.01, 2.0, 0.5),
            vel_mps: qball::Vec3::zeros(),
            rot: qball::Mat3::identity(),
            rate_radps: qball::Vec3::zeros(),
            accel_mps2: qball::Vec3::zeros(),
        };
        tap.on_truth(&m);
        tap.on_precise_position(&qball::Vec3::new(1.0123, 2.0004, 0.5));
        tap.publish(frame(40_000));
        tap.publish(frame(60_000)); // no truth for this step: NaN, not stale
        let a = queue.pop().unwrap();
        assert_eq!(a.truth_m, [1.0123, 2.0004, 0.5]);
        assert!((a.error_m()[0] - (0.1 - 1.0123)).abs() < 1e-15);
        assert!(queue.pop().unwrap().truth_m[0].is_nan());
    }

    #[test]
    fn planned_path_of_the_lissajous_climbs_tracks_and_lands() {
        let file = mission::MissionFile::from_path(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../mission/missions/appendix-b-lissajous.toml"
        ))
        .unwrap();
        let p = planned_path(&file.into());
        assert!(p.len() > 100, "{} points", p.len());
        let top = p.iter().map(|q| q[2]).fold(f64::MIN, f64::max);
        // Appendix B flies at about 1 m; the path starts and ends on the floor.
        assert!(top > 0.5 && top < 2.0, "top {top}");
        assert!(p[0][2].abs() < 1e-9);
        assert!(p[p.len() - 1][2] < 0.1, "end {:?}", p[p.len() - 1]);
    }
}
