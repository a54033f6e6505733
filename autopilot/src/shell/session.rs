//! One run of the two processes: spawn `sitl`, connect, fly in lockstep, stop
//! both cleanly, and (for `fly`) report the flight from the two logs.

use super::child::{describe, SitlArgs, SitlChild};
use super::gcs::links::LinkSpec;
use super::gcs::{Gcs, GcsSetup};
use super::lockstep::{self, Driver, DriverCommand, LoopEnd, LoopSetup, LoopStats};
use super::logs::{new_log_dir, peak_rss_kb, AutopilotLog, Truth};
use super::serve::{Monitor, ServeDriver};
use super::signals::Stop;
use super::view::{Scene, Tap, ViewServer};
use super::{ShellError, Speed};
use crate::commander::{Commander, CommanderConfig};
use crate::config::Config;
use crate::control::VehicleState;
use crate::flight::{phase_code, Flight, FlyOutput, Recorder};
use crate::params::ParamTable;
use crate::phase::FlightPhase;
use crate::pilot::{Pilot, PilotOutput};
use mission::{Mission, Phase};
use qball::Vec3;
use simlink::transport::{Endpoint, Link};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// A "simulator link closed" error without detail gets how `sitl` ended.
fn with_exit_detail(e: ShellError, status: Option<std::process::ExitStatus>) -> ShellError {
    match e {
        ShellError::SimClosed { t_s, detail } if detail.is_empty() => ShellError::SimClosed {
            t_s,
            detail: describe(status),
        },
        other => other,
    }
}

/// Everything one run needs.
pub struct Session<'a> {
    pub cfg: &'a Config,
    pub config_path: Option<&'a Path>,
    pub instance: u16,
    pub speed: Speed,
    pub seed: u64,
    pub log_root: &'a Path,
    pub sim: Option<String>,
    /// Ground-station UDP links (`--gcs`); None: the configuration's.
    pub gcs_links: Option<Vec<LinkSpec>>,
    /// Ground-station TCP server port (`--tcp`); None: 5760 + 10·instance.
    pub gcs_tcp_port: Option<u16>,
    /// Parameter file (`--param-file`); None: the configuration's, else
    /// `params.txt` in the log root.
    pub param_file: Option<PathBuf>,
    /// MAVLink 2 signing key file (`--signing-key`); None: signing off.
    pub signing_key: Option<PathBuf>,
    /// Serve the browser view here (`--view`, docs/view.md); None: no viewer.
    pub view: Option<std::net::SocketAddr>,
}

/// Mission mode: the Appendix B commander, recording what it flew.
struct MissionDriver {
    flight: Flight,
    records: Vec<(u64, Phase, Vec3)>,
    motors_off_us: Option<u64>,
    /// When the mission said done (motors off for good).
    done_us: Option<u64>,
    completed: bool,
    /// The simulator's pid and its peak RSS seen so far (kB), sampled once per
    /// 500 ticks (VmHWM only grows, so sampling loses nothing but the last second).
    sitl_pid: Option<u32>,
    sitl_peak_kb: Option<u64>,
    monitor: Option<Monitor>,
}

impl Driver for MissionDriver {
    fn command(&mut self, t_us: u64, est: Option<&VehicleState>, healthy: bool) -> DriverCommand {
        let c = self.flight.command(t_us, est, healthy);
        if c.done {
            self.completed = c.completed;
            self.motors_off_us.get_or_insert(t_us);
            self.done_us.get_or_insert(t_us);
        }
        // After the mission ends the motors stay off a while longer, so the
        // vehicle comes to rest on the floor and truth.csv records the real
        // touchdown (as `sim::fly` does in one process).
        let resting = c.done
            && self
                .done_us
                .is_some_and(|t0| t_us < t0 + crate::sim::fly::REST_AFTER_MOTORS_OFF_US);
        let timed_out = t_us as f64 * 1e-6 > self.flight.time_limit_s;
        DriverCommand {
            setpoint: c.setpoint,
            armed: c.motors_on,
            hold_integrators: c.hold_integrators,
            phase: phase_code(c.phase),
            mode: c.mode,
            done: (c.done && !resting) || timed_out,
            descend_blind: c.descend_blind,
        }
    }

    fn after_tick(&mut self, t_us: u64, cmd: &DriverCommand, _out: &PilotOutput) {
        if let Some(m) = self.monitor.as_mut() {
            m.tick(t_us, cmd);
        }
        let phase = FlightPhase::from_code(cmd.phase as u8)
            .and_then(FlightPhase::mission_phase)
            .unwrap_or(Phase::Done);
        self.records.push((t_us, phase, cmd.setpoint.pos_m));
        if self.records.len().is_multiple_of(500) {
            if let Some(kb) = self.sitl_pid.and_then(|p| peak_rss_kb(&p.to_string())) {
                self.sitl_peak_kb = Some(self.sitl_peak_kb.map_or(kb, |m| m.max(kb)));
            }
        }
    }
}

struct Running {
    child: SitlChild,
    link: Link,
    log_dir: PathBuf,
    pilot: Pilot,
    stop: Stop,
    system_id: u8,
    view: Option<(Tap, ViewServer)>,
}

impl Session<'_> {
    fn check(&self) -> Result<(), ShellError> {
        let imu = self.cfg.sim.sensors.imu_rate_hz;
        let ctrl = self.cfg.autopilot.control_rate_hz;
        if (imu - ctrl).abs() > 1e-9 {
            return Err(ShellError::Setup(format!(
                "autopilot.control_rate_hz ({ctrl}) must equal sim.sensors.imu_rate_hz ({imu}): over the simulator link the autopilot runs one control tick per HIL_SENSOR"
            )));
        }
        Ok(())
    }

    fn start(
        &self,
        name: &str,
        start: (f64, f64, f64),
        path: Vec<[f64; 3]>,
    ) -> Result<Running, ShellError> {
        self.check()?;
        let stop = Stop::install()?;
        let log_dir = new_log_dir(self.log_root, name)?;
        eprintln!("autopilot: logs in {}", log_dir.display());
        let listen = match &self.sim {
            Some(ep) => ep.clone(),
            None => format!(
                "unix:{}",
                std::env::temp_dir()
                    .join(format!(
                        "qball-sim-{}-{}.sock",
                        std::process::id(),
                        self.instance
                    ))
                    .display()
            ),
        };
        let ep: Endpoint = listen
            .parse()
            .map_err(|e| ShellError::Setup(format!("--sim {listen}: {e}")))?;
        let mut child = SitlChild::spawn(&SitlArgs {
            instance: self.instance,
            config: self.config_path,
            seed: self.seed,
            speed: self.speed,
            listen: listen.clone(),
            log_dir: &log_dir,
            start,
            precise_truth: self.view.is_some(),
        })?;
        // Retry until the simulator listens; give up if it died or after 10 s.
        let began = Instant::now();
        let mut link = loop {
            match Link::connect(&ep, Duration::from_millis(200)) {
                Ok(l) => break l,
                Err(e) => {
                    if let Some(status) = child.try_status() {
                        return Err(ShellError::Setup(format!(
                            "sitl did not start{}",
                            describe(Some(status))
                        )));
                    }
                    if began.elapsed() > Duration::from_secs(10) {
                        return Err(ShellError::Setup(format!(
                            "cannot connect to the simulator at {listen}: {e}"
                        )));
                    }
                }
            }
        };
        if self.speed == Speed::Max {
            // Lockstep as fast as possible: spin, yield, then block (see
            // simlink::transport::wait), so a busy machine is not made worse.
            link.set_busy_poll(Some(simlink::transport::LOCKSTEP_SPIN))?;
        }
        let system_id = 1u8.saturating_add(self.instance.min(254) as u8);
        link.set_ids(system_id, 1);
        let view = match self.view {
            Some(addr) => {
                let mut scene = Scene::new(
                    "live",
                    name.to_string(),
                    self.cfg.autopilot.airframe.arm_m,
                    self.cfg.sim.vehicle.rotor_max_n,
                );
                scene.path_m = path;
                let (tap, queue, counters) = Tap::new();
                let server = ViewServer::live(addr, &scene, queue, counters)
                    .map_err(|e| ShellError::Setup(format!("--view {addr}: {e}")))?;
                eprintln!("autopilot: view at http://{}/", server.addr());
                Some((tap, server))
            }
            None => None,
        };
        Ok(Running {
            view,
            child,
            link,
            log_dir,
            pilot: Pilot::new(&self.cfg.autopilot),
            stop,
            system_id,
        })
    }

    fn run_loop(
        &self,
        r: &mut Running,
        driver: &mut dyn Driver,
        stats: &mut LoopStats,
    ) -> Result<LoopEnd, ShellError> {
        let mut log = AutopilotLog::create(&r.log_dir)?;
        match super::memlock::lock() {
            Ok(_) => {}
            Err(why) => eprintln!(
                "autopilot: warning: cannot lock memory (mlockall: {why}); page faults may slow control ticks"
            ),
        }
        let setup = LoopSetup {
            rotor_max_n: self.cfg.sim.vehicle.rotor_max_n,
            nominal_dt_s: 1.0 / self.cfg.autopilot.control_rate_hz,
            origin: simlink::frames::GeoOrigin::default(),
            stop: &r.stop,
            view: r.view.as_ref().map(|(tap, _)| tap),
        };
        let child = &mut r.child;
        let result = lockstep::run(
            &mut r.link,
            &mut r.pilot,
            driver,
            &mut log,
            &setup,
            stats,
            || child.try_status().map(|s| describe(Some(s))),
        );
        log.flush()?;
        result
    }

    /// The ground-station links: `--gcs` or the configuration's GCS and API
    /// peers (the API port offset by the instance, as PX4 SITL does).
    pub fn link_specs(&self) -> Result<Vec<LinkSpec>, ShellError> {
        if let Some(l) = &self.gcs_links {
            return Ok(l.clone());
        }
        let mut v = Vec::new();
        for p in &self.cfg.gcs.udp_out {
            v.push(
                p.parse()
                    .map_err(|e| ShellError::Setup(format!("gcs.udp_out: {e}")))?,
            );
        }
        let mut api: std::net::SocketAddr = self
            .cfg
            .gcs
            .api_udp_out
            .parse()
            .map_err(|e| ShellError::Setup(format!("gcs.api_udp_out: {e}")))?;
        api.set_port(api.port().saturating_add(self.instance));
        v.push(LinkSpec::UdpOut(api));
        Ok(v)
    }

    /// The parameter file: `--param-file`, the configuration's, or
    /// `<log root>/params.txt`.
    pub fn param_file(&self) -> PathBuf {
        self.param_file
            .clone()
            .or_else(|| self.cfg.gcs.param_file.as_ref().map(PathBuf::from))
            .unwrap_or_else(|| self.log_root.join("params.txt"))
    }

    /// `autopilot sitl`: until SIGINT/SIGTERM.
    pub fn serve(&self) -> Result<ExitCode, ShellError> {
        let specs = self.link_specs()?;
        let tcp_port = self.gcs_tcp_port.unwrap_or_else(|| {
            self.cfg
                .gcs
                .tcp_port_base
                .saturating_add(self.instance.saturating_mul(10))
        });
        // Parameters: the configuration, then the saved file if there is one.
        let param_file = self.param_file();
        let mut params = ParamTable::new(
            self.cfg.clone(),
            crate::params::ExtraParams::for_profile(self.cfg.profile),
        );
        if param_file.exists() {
            match params.load(&param_file) {
                Ok(n) => eprintln!("autopilot: {n} parameters from {}", param_file.display()),
                Err(e) => {
                    return Err(ShellError::Setup(format!("parameter file: {e}")));
                }
            }
        }
        let signing = match &self.signing_key {
            Some(path) => {
                let bytes = std::fs::read(path).map_err(|e| {
                    ShellError::Setup(format!("--signing-key {}: {e}", path.display()))
                })?;
                let key = super::gcs::links::parse_signing_key(&bytes).map_err(|e| {
                    ShellError::Setup(format!("--signing-key {}: {e}", path.display()))
                })?;
                Some((key, path.clone()))
            }
            None => None,
        };
        let mut r = self.start("sitl", (0.0, 0.0, 0.0), Vec::new())?;
        r.pilot.apply_config(&params.config().autopilot);
        let origin = self.cfg.gcs.origin;
        let mut gcs = Gcs::open(&GcsSetup {
            links: specs.clone(),
            tcp_port: Some(tcp_port),
            system_id: r.system_id,
            log_dir: Some(&r.log_dir),
            param_file,
            origin,
            rate_mult: params.extra().telemetry_rate_mult,
            signing,
        })
        .map_err(|e| ShellError::Setup(format!("ground-station link: {e}")))?;
        gcs.set_flavour(self.cfg.gcs.flavour);
        eprintln!(
            "autopilot: vehicle {} up (simulator speed {}); MAVLink to {:?}, TCP server on port {tcp_port}; Ctrl-C stops",
            r.system_id,
            self.speed,
            specs
        );
        let commander = Commander::new(
            CommanderConfig::from_extra(params.extra()),
            Vec3::zeros(),
            0.0,
        );
        let mut driver = ServeDriver::new(commander, gcs, params, origin);
        let mut stats = LoopStats::default();
        let end = self.run_loop(&mut r, &mut driver, &mut stats);
        driver.gcs.flush();
        eprintln!(
            "autopilot: the longest tick ({} µs of CPU) began at t = {:.3} s",
            stats.max_tick_us,
            stats.max_tick_at_us as f64 * 1e-6
        );
        eprintln!(
            "autopilot: lockstep: {} ticks missed in simulation time",
            stats.missed_ticks
        );
        eprintln!(
            "autopilot: tick CPU time median {} µs, 99th percentile {} µs, 99.9th {} µs ({} ticks)",
            stats.tick_cpu.quantile_us(0.5),
            stats.tick_cpu.quantile_us(0.99),
            stats.tick_cpu.quantile_us(0.999),
            stats.tick_cpu.count()
        );
        for t in &stats.slow_ticks {
            eprintln!("autopilot: slow tick (CPU µs): {t}");
        }
        eprintln!(
            "autopilot: wall time per tick (with the host's preemption): {} over the period, longest {} µs",
            stats.wall_overruns, stats.max_tick_wall_us
        );
        // The same counts in the flight's events.log, so a log alone tells
        // what the links dropped.
        let c = driver.gcs.links().counters();
        driver.gcs.log_event(
            stats.last_t_us,
            &format!(
                "LINKS {} frames in, {} dropped as malformed, {} by the signing policy; {} control ticks, {} over the period in CPU time; queues full: {} received messages dropped, {} replies dropped",
                c.rx_msgs, c.rx_bad, c.rx_unsigned, stats.ticks, stats.overruns, c.rx_queue_full, c.tx_queue_full
            ),
        );
        if let Some(line) = stop_view(&mut r) {
            driver.gcs.log_event(stats.last_t_us, &line);
        }
        driver.gcs.flush();
        eprintln!(
            "autopilot: {} control ticks, {} over the {:.1} ms period in CPU time (longest {} µs); {} ground-station frames dropped as malformed, {} by the signing policy",
            stats.ticks,
            stats.overruns,
            1e3 / self.cfg.autopilot.control_rate_hz,
            stats.max_tick_us,
            driver.gcs.links().counters().rx_bad,
            driver.gcs.links().counters().rx_unsigned,
        );
        eprintln!(
            "autopilot: ground-station queues full: {} received messages dropped, {} replies dropped",
            c.rx_queue_full, c.tx_queue_full
        );
        let status = r.child.finish(Duration::from_secs(2));
        match end {
            Ok(LoopEnd::Signal { signal, t_us }) => {
                eprintln!(
                    "autopilot: stopped by signal {signal} at t = {:.3} s",
                    t_us as f64 * 1e-6
                );
                Ok(ExitCode::from(128u8.saturating_add(signal as u8)))
            }
            Ok(LoopEnd::Done { .. }) => Ok(ExitCode::SUCCESS),
            Err(e) => {
                let e = with_exit_detail(e, status);
                eprintln!("autopilot: {e}");
                Ok(ExitCode::from(e.exit_code()))
            }
        }
    }

    /// `autopilot fly`: one mission, then the report.
    pub fn fly(&self, mission: &Mission, json: bool) -> Result<ExitCode, ShellError> {
        let run = match self.fly_report(mission)? {
            Ok(run) => run,
            Err(code) => return Ok(code),
        };
        let completed = run.output.report.completed;
        if json {
            // One flat object: the flight report's fields plus the run's own.
            let mut v =
                serde_json::to_value(&run.output).map_err(|e| ShellError::Setup(e.to_string()))?;
            if let Some(obj) = v.as_object_mut() {
                obj.insert("log_dir".into(), serde_json::json!(run.log_dir));
                obj.insert("ticks".into(), serde_json::json!(run.ticks));
                obj.insert("bad_messages".into(), serde_json::json!(run.bad_messages));
                obj.insert("peak_rss_kb".into(), serde_json::json!({"autopilot": run.autopilot_peak_kb, "sitl": run.sitl_peak_kb}));
            }
            match serde_json::to_string_pretty(&v) {
                Ok(s) => out!("{s}"),
                Err(e) => return Err(ShellError::Setup(e.to_string())),
            }
        } else {
            out_part!("{}", run.output.to_text());
            out!("logs: {}", run.log_dir.display());
        }
        Ok(if completed {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        })
    }

    /// Flies `file`; Ok(Err(code)) when the flight was stopped (signal, link loss)
    /// after its message was printed.
    pub fn fly_report(&self, mission: &Mission) -> Result<Result<FlyRun, ExitCode>, ShellError> {
        let flight = Flight::new(mission, crate::sim::fly::commander_config(self.cfg))
            .map_err(|e| ShellError::Setup(e.to_string()))?;
        let (p0, _) = flight.start_pose();
        let yaw = flight.start_yaw_rad();
        let began = Instant::now();
        let path = if self.view.is_some() {
            super::view::planned_path(mission)
        } else {
            Vec::new()
        };
        let mut r = self.start(mission.name(), (p0.x, p0.y, yaw), path)?;
        let sitl_pid = r.child.pid();
        let monitor = self
            .link_specs()
            .ok()
            .and_then(|specs| Monitor::open(&specs, r.system_id).ok());
        let mut driver = MissionDriver {
            monitor,
            flight,
            records: Vec::new(),
            motors_off_us: None,
            done_us: None,
            completed: false,
            sitl_pid,
            sitl_peak_kb: None,
        };
        let mut stats = LoopStats::default();
        let end = self.run_loop(&mut r, &mut driver, &mut stats);
        if let Some(line) = stop_view(&mut r) {
            eprintln!(
                "autopilot: lockstep: {} ticks missed in simulation time",
                stats.missed_ticks
            );
            append_event(&r.log_dir, stats.last_t_us, &line);
        }
        let status = r.child.finish(Duration::from_secs(5));
        let wall_s = began.elapsed().as_secs_f64();
        let end_us = match end {
            Ok(LoopEnd::Done { t_us }) => t_us,
            Ok(LoopEnd::Signal { signal, t_us }) => {
                eprintln!(
                    "autopilot: stopped by signal {signal} at t = {:.3} s; logs in {}",
                    t_us as f64 * 1e-6,
                    r.log_dir.display()
                );
                return Ok(Err(ExitCode::from(128u8.saturating_add(signal as u8))));
            }
            Err(e) => {
                let e = with_exit_detail(e, status);
                eprintln!("autopilot: {e}; logs in {}", r.log_dir.display());
                return Ok(Err(ExitCode::from(e.exit_code())));
            }
        };
        if status.is_none_or(|s| !s.success()) {
            eprintln!("autopilot: warning: sitl ended badly{}", describe(status));
        }
        let truth = Truth::read(&r.log_dir.join("truth.csv"))?;
        let mut rec = Recorder::default();
        for (t, phase, sp) in &driver.records {
            if let Some((p, body_z)) = truth.pos_body_z_at(*t) {
                rec.push(*t, *phase, sp, &p, &body_z);
            }
        }
        if let Some(p) = driver.motors_off_us.and_then(|t| truth.pos_at(t)) {
            rec.touchdown(p);
        }
        let report = rec.report(
            mission.name(),
            &self.cfg.autopilot.controller.to_string(),
            self.seed,
            end_us,
            driver.completed,
            driver.flight.landing_point_m(),
            truth.last_touchdown_speed_mps(),
            r.pilot.recovery_ticks(),
        );
        Ok(Ok(FlyRun {
            output: FlyOutput::new(report, wall_s),
            log_dir: r.log_dir.clone(),
            ticks: stats.ticks,
            bad_messages: stats.bad_messages,
            autopilot_peak_kb: peak_rss_kb("self"),
            sitl_peak_kb: driver.sitl_peak_kb,
        }))
    }
}

/// Stops the viewer (if any); prints and returns its counts line.
fn stop_view(r: &mut Running) -> Option<String> {
    let (_, server) = r.view.take()?;
    let line = format!("VIEW {}", server.stop());
    eprintln!("autopilot: {line}");
    Some(line)
}

/// Appends one line to the flight's events.log (`autopilot fly` has no
/// ground-station logger; the same format: sim time first).
fn append_event(dir: &Path, t_us: u64, line: &str) {
    use std::io::Write;
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("events.log"))
        .and_then(|mut f| writeln!(f, "{:.3} {line}", t_us as f64 * 1e-6));
    if let Err(e) = written {
        eprintln!("autopilot: warning: events.log: {e}");
    }
}

/// A finished two-process flight.
pub struct FlyRun {
    pub output: FlyOutput,
    pub log_dir: PathBuf,
    pub ticks: u64,
    pub bad_messages: u64,
    pub autopilot_peak_kb: Option<u64>,
    pub sitl_peak_kb: Option<u64>,
}
