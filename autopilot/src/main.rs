//! `autopilot`: the command-line shell around the pure core.
//!
//! Subcommands: `sitl` (the vehicle for ground stations: spawns the `sitl`
//! simulator and flies against it in lockstep), `fly` (a mission file through the
//! two processes), `repro` (Tables 4 and 5 in one process), `fly-inprocess`,
//! `margins`, `rgtc-sweep`, `config --print`.

use autopilot::{out, out_part, shell};

use autopilot::analysis::margins::{margins, Margins};
use autopilot::config::Config;
use autopilot::control::{ControllerKind, LoopGains, ReferenceMode};
use autopilot::sim::{fly, repro};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "autopilot",
    version,
    about = "LARS quadrotor autopilot (Satici, Poonawala, Spong 2013) and its in-process simulator"
)]
struct Cli {
    /// Configuration file (TOML); unknown keys are errors. Defaults: the paper's values.
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum RefArg {
    Position,
    Full,
    Both,
}

#[derive(Clone, Copy, ValueEnum)]
enum ProfileArg {
    Lab,
    Px4Sitl,
}

#[derive(Clone, Copy, ValueEnum)]
enum CtrlArg {
    Lars,
    Rgtc,
}

impl From<CtrlArg> for ControllerKind {
    fn from(c: CtrlArg) -> Self {
        match c {
            CtrlArg::Lars => ControllerKind::Lars,
            CtrlArg::Rgtc => ControllerKind::Rgtc,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum FlavourArg {
    Px4,
    Ardupilot,
}

impl From<FlavourArg> for autopilot::flavour::Flavour {
    fn from(f: FlavourArg) -> Self {
        match f {
            FlavourArg::Px4 => Self::Px4,
            FlavourArg::Ardupilot => Self::Ardupilot,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum ItemsFormat {
    Json,
    QgcWpl,
    Plan,
}

#[derive(Clone, Copy, ValueEnum)]
enum FileOut {
    Toml,
    Json,
}

/// A mission path as a mission to fly: TOML of either form, or a ground
/// station's file (by extension). A ground file with the Appendix B form
/// (take-off, track, land) becomes that plan, any other item list flies as
/// its items, exactly as if it had been uploaded.
fn load_mission(path: &std::path::Path, cfg: &Config) -> Result<mission::Mission, String> {
    match mission::formats::Format::of_path(path) {
        None => mission::Mission::from_path(path).map_err(|e| e.to_string()),
        Some(format) => {
            let (fm, name) = read_ground_file(path, format)?;
            let shown = |e: String| format!("{}: {e}", path.display());
            match autopilot::mission_files::file_to_mission(&fm, &cfg.gcs.origin, &name) {
                Ok(file) => Ok(mission::Mission::Plan(file)),
                Err(_) => {
                    let (items, home) =
                        autopilot::mission_files::from_file(&fm, &cfg.gcs.origin).map_err(shown)?;
                    Ok(mission::Mission::Items(mission::ItemsFile::from_items(
                        &name, &items, home,
                    )))
                }
            }
        }
    }
}

fn read_ground_file(
    path: &std::path::Path,
    format: mission::formats::Format,
) -> Result<(mission::formats::FileMission, String), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let fm = format
        .read(&text)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let name = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("mission")
        .to_string();
    Ok((fm, name))
}

/// MISSION_ITEM_INT rows as JSON (pymavlink's `mission_item_int_send` fields).
fn items_json(items: &[mission::Item], cfg: &Config, home_z_m: f64) -> Result<String, String> {
    let frames = shell::gcs::mission_frames::FrameRef {
        origin: cfg.gcs.origin,
        home_z_m,
    };
    let wire = shell::gcs::mission_frames::upload_items(items, &frames).map_err(|(_, why)| why)?;
    let rows: Vec<serde_json::Value> = wire
        .iter()
        .map(|w| {
            serde_json::json!({
                "seq": w.seq, "frame": w.frame as u8, "command": w.command as u16,
                "current": w.current, "autocontinue": w.autocontinue,
                "param1": w.param1, "param2": w.param2, "param3": w.param3,
                "param4": w.param4, "x": w.x, "y": w.y, "z": w.z,
            })
        })
        .collect();
    serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the vehicle: spawn `sitl`, fly against it in lockstep, serve ground stations.
    Sitl {
        /// Instance N: ports offset by N, system id 1 + N.
        #[arg(long, default_value_t = 0)]
        instance: u16,
        /// Simulation speed: 1 = real time, N = N times, max = as fast as possible.
        #[arg(long, default_value = "1")]
        speed: shell::Speed,
        #[arg(long, value_enum)]
        controller: Option<CtrlArg>,
        /// Seed of the simulator's noise and gusts.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Log folder root (a new folder per run is made inside).
        #[arg(long, default_value = "logs")]
        log_root: PathBuf,
        /// Simulator link endpoint (default: a Unix socket; tcp:127.0.0.1:4560 also works).
        #[arg(long)]
        sim: Option<String>,
        /// Use the TCP simulator link of the configuration (PX4's port 4560 + instance).
        #[arg(long, conflicts_with = "sim")]
        sim_tcp: bool,
        /// Ground-station UDP link, `udpout:HOST:PORT` (send there, answer whoever
        /// writes back) or `udpin:HOST:PORT` (listen); repeatable. Replaces the
        /// default links (UDP 14550 for QGroundControl, 14540 + N for MAVSDK).
        #[arg(long = "gcs", value_name = "LINK")]
        gcs: Vec<String>,
        /// Ground-station TCP server port (default 5760 + 10·instance).
        #[arg(long, value_name = "PORT")]
        tcp: Option<u16>,
        /// Parameter file read at start and written by PREFLIGHT_STORAGE
        /// (default: params.txt in the log root).
        #[arg(long)]
        param_file: Option<PathBuf>,
        /// MAVLink 2 signing key (32 bytes, or 64 hex digits): sign telemetry,
        /// accept only signed commands (docs/mavlink.md "Signing").
        #[arg(long, value_name = "FILE")]
        signing_key: Option<PathBuf>,
        /// Serve the live browser view (docs/view.md) on ADDR:PORT (default
        /// 127.0.0.1:8088; port 0 picks a free one, printed at start).
        #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = shell::view::DEFAULT_ADDR)]
        view: Option<std::net::SocketAddr>,
        /// Present the vehicle as PX4 (default) or ArduPilot's ArduCopter (for
        /// MAVProxy, Mission Planner): overrides the configuration's gcs.flavour.
        #[arg(long, value_enum)]
        flavour: Option<FlavourArg>,
        /// Defaults to start with: `lab` (the paper's lab, default) or `px4-sitl`
        /// (PX4 SITL's home, honouring PX4_HOME_LAT/_LON/_ALT, take-off height,
        /// wide geofence, OFFBOARD entry, orbit; docs/mavlink.md "Profiles").
        /// Overrides the configuration's `profile`.
        #[arg(long, value_enum)]
        profile: Option<ProfileArg>,
    },
    /// Fly a mission file through the two processes (autopilot + sitl, MAVLink, lockstep).
    Fly {
        /// Mission file (TOML), e.g. mission/missions/appendix-b-lissajous.toml.
        mission: PathBuf,
        #[arg(long, default_value = "max")]
        speed: shell::Speed,
        #[arg(long, value_enum)]
        controller: Option<CtrlArg>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 0)]
        instance: u16,
        #[arg(long, default_value = "logs")]
        log_root: PathBuf,
        /// Simulator link endpoint (default: a Unix socket; tcp:127.0.0.1:4560+N also works).
        #[arg(long)]
        sim: Option<String>,
        /// Use the TCP simulator link of the configuration (PX4's port 4560 + instance).
        #[arg(long, conflicts_with = "sim")]
        sim_tcp: bool,
        /// Serve the live browser view (docs/view.md) on ADDR:PORT (default
        /// 127.0.0.1:8088; port 0 picks a free one, printed at start).
        #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = shell::view::DEFAULT_ADDR)]
        view: Option<std::net::SocketAddr>,
    },
    /// Replay a recorded flight in the browser (docs/view.md): autopilot.csv and
    /// truth.csv of LOGDIR, with a time slider, play/pause and speed x0.25-x16.
    View {
        /// A flight's log folder (printed by `autopilot fly` and `autopilot sitl`).
        logdir: PathBuf,
        /// Where to serve it (port 0 picks a free one, printed at start).
        #[arg(long, value_name = "ADDR:PORT", default_value = shell::view::DEFAULT_ADDR)]
        addr: std::net::SocketAddr,
    },
    /// Reproduce Tables 4 and 5 (section IV) in-process, both controllers, S and C, noise off and on.
    Repro {
        /// Print one JSON array, one object per row.
        #[arg(long)]
        json: bool,
        /// Which reference feed-forward to fly (the paper: position).
        #[arg(long, value_enum, default_value = "position")]
        reference: RefArg,
        /// Run everything at the lab's 100 Hz (control, gyro and motion capture).
        #[arg(long)]
        lab_rates: bool,
    },
    /// Fly one mission file in one process and print per-phase tracking errors.
    FlyInprocess {
        /// Mission file (TOML), e.g. mission/missions/appendix-b-lissajous.toml.
        mission: PathBuf,
        #[arg(long, value_enum)]
        controller: Option<CtrlArg>,
        /// Seed of the sensor noise and gusts.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Benchmark the two-process link: real-time factor of `fly --speed max` (median
    /// of several runs), the transport's loopback round trip, the bound it implies,
    /// the in-process figure and each process's peak memory.
    BenchLink {
        #[arg(long, default_value = "mission/missions/appendix-b-lissajous.toml")]
        mission: PathBuf,
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Also fly rounds of N flights at once and report each one's speed
        /// against the solo median (the link in company).
        #[arg(long, default_value_t = 1, value_name = "N")]
        parallel: usize,
        #[arg(long, default_value = "logs/bench")]
        log_root: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Discrete-time margins of every LARS loop at candidate control rates.
    Margins {
        #[arg(long)]
        json: bool,
    },
    /// RGTC's set-point offset (task S, no noise) against its uncertainty bounds δ_x, δ_R.
    RgtcSweep {
        #[arg(long)]
        json: bool,
    },
    /// A mission file's transfer and tracking reference as off-board set-points:
    /// CSV, one row per sample, in MAVLink's NED frame (SET_POSITION_TARGET_LOCAL_NED
    /// fields), time from the end of the take-off hover.
    Reference {
        /// Mission file (TOML).
        mission: PathBuf,
        /// Samples per second.
        #[arg(long, default_value_t = 50.0)]
        rate_hz: f64,
    },
    /// A mission file as the MISSION_ITEM_INT list a ground station uploads
    /// (JSON: one object per item, pymavlink's `mission_item_int_send` fields).
    ///
    /// `--format qgc-wpl` writes QGC WPL 110 (MAVProxy `wp load`, Mission
    /// Planner), `--format plan` a QGroundControl `.plan` (docs/mavlink.md
    /// "Mission files").
    MissionItems {
        /// Mission file (TOML, either form: an Appendix B plan or items).
        mission: PathBuf,
        #[arg(long, value_enum, default_value = "json")]
        format: ItemsFormat,
    },
    /// A ground station's mission file (QGC WPL 110 `.waypoints`/`.txt`, or
    /// QGroundControl `.plan`) checked and converted: to a TOML mission (the
    /// Appendix B plan form when the items are take-off, track, land; any
    /// other flyable list as the items form), or to the MISSION_ITEM_INT
    /// list as JSON.
    MissionFile {
        /// The file (format by extension).
        file: PathBuf,
        #[arg(long, value_enum, default_value = "toml")]
        format: FileOut,
        /// Write to this file instead of standard output.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Show the effective configuration.
    Config {
        /// Print it as TOML (with every default filled in).
        #[arg(long)]
        print: bool,
    },
}

fn load_config(path: &Option<PathBuf>) -> Result<Config, String> {
    match path {
        Some(p) => Config::from_path(p).map_err(|e| e.to_string()),
        None => Ok(Config::default()),
    }
}

fn lab_rates(cfg: &mut Config) {
    cfg.autopilot.control_rate_hz = 100.0;
    cfg.sim.sensors.imu_rate_hz = 100.0;
    cfg.sim.sensors.mocap_rate_hz = 100.0;
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode, String> {
    let mut cfg = load_config(&cli.config)?;
    match cli.cmd {
        Cmd::Sitl {
            instance,
            speed,
            controller,
            seed,
            log_root,
            sim,
            sim_tcp,
            gcs,
            tcp,
            param_file,
            signing_key,
            view,
            flavour,
            profile,
        } => {
            let profile = match profile {
                Some(ProfileArg::Lab) => autopilot::profile::Profile::Lab,
                Some(ProfileArg::Px4Sitl) => autopilot::profile::Profile::Px4Sitl,
                None => cfg.profile,
            };
            cfg.apply_profile(profile, |k| std::env::var(k).ok())?;
            if let Some(f) = flavour {
                cfg.gcs.flavour = f.into();
            }
            let sim = if sim_tcp {
                Some(cfg.link.tcp_endpoint(instance))
            } else {
                sim
            };
            if let Some(c) = controller {
                cfg.autopilot.controller = c.into();
            }
            let gcs_links = if gcs.is_empty() {
                None
            } else {
                let mut v = Vec::new();
                for g in &gcs {
                    v.push(g.parse().map_err(|e| format!("--gcs {e}"))?);
                }
                Some(v)
            };
            let run = shell::session::Session {
                cfg: &cfg,
                config_path: cli.config.as_deref(),
                instance,
                speed,
                seed,
                log_root: &log_root,
                sim,
                gcs_links,
                gcs_tcp_port: tcp,
                param_file,
                signing_key,
                view,
            };
            run.serve().map_err(|e| e.to_string())
        }
        Cmd::Fly {
            mission,
            speed,
            controller,
            seed,
            json,
            instance,
            log_root,
            sim,
            sim_tcp,
            view,
        } => {
            let sim = if sim_tcp {
                Some(cfg.link.tcp_endpoint(instance))
            } else {
                sim
            };
            if let Some(c) = controller {
                cfg.autopilot.controller = c.into();
            }
            let file = load_mission(&mission, &cfg)?;
            let run = shell::session::Session {
                cfg: &cfg,
                config_path: cli.config.as_deref(),
                instance,
                speed,
                seed,
                log_root: &log_root,
                sim,
                gcs_links: None,
                gcs_tcp_port: None,
                param_file: None,
                signing_key: None,
                view,
            };
            run.fly(&file, json).map_err(|e| e.to_string())
        }
        Cmd::View { logdir, addr } => shell::view::serve_replay(&cfg, &logdir, addr),
        Cmd::Repro {
            json,
            reference,
            lab_rates: lab,
        } => {
            if lab {
                lab_rates(&mut cfg);
            }
            let refs: Vec<ReferenceMode> = match reference {
                RefArg::Position => vec![ReferenceMode::Position],
                RefArg::Full => vec![ReferenceMode::Full],
                RefArg::Both => vec![ReferenceMode::Position, ReferenceMode::Full],
            };
            let started = Instant::now();
            let mut rows = Vec::new();
            for r in refs {
                for sc in repro::paper_scenarios(r) {
                    rows.push(repro::run(&cfg, &sc).map_err(|e| e.to_string())?);
                }
            }
            if json {
                out!(
                    "{}",
                    serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?
                );
            } else {
                out_part!("{}", repro::format_tables(&rows));
                out!(
                    "control {} Hz, gyro {} Hz, motion capture {} Hz, physics {} Hz, seed {}; {} rows in {:.2} s wall",
                    cfg.autopilot.control_rate_hz,
                    cfg.sim.sensors.imu_rate_hz,
                    cfg.sim.sensors.mocap_rate_hz,
                    cfg.sim.physics_rate_hz,
                    repro::REPRO_SEED,
                    rows.len(),
                    started.elapsed().as_secs_f64()
                );
            }
            let diverged = rows.iter().filter(|r| r.diverged).count();
            Ok(if diverged > 0 {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
        Cmd::FlyInprocess {
            mission,
            controller,
            seed,
            json,
        } => {
            if let Some(c) = controller {
                cfg.autopilot.controller = c.into();
            }
            let file = load_mission(&mission, &cfg)?;
            let started = Instant::now();
            let report = fly::fly_mission(&cfg, &file, seed, |_| {}).map_err(|e| e.to_string())?;
            let wall = started.elapsed().as_secs_f64();
            let out = autopilot::flight::FlyOutput::new(report, wall);
            if json {
                out!(
                    "{}",
                    serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
                );
            } else {
                out_part!("{}", out.to_text());
            }
            Ok(if out.report.completed {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Cmd::BenchLink {
            mission,
            runs,
            parallel,
            log_root,
            json,
        } => {
            let args = shell::bench::BenchArgs {
                mission,
                runs,
                parallel,
                log_root,
                config: cli.config.clone(),
            };
            shell::bench::ensure_dir(&args.log_root)?;
            let report = shell::bench::run(&cfg, &args)?;
            if json {
                out!(
                    "{}",
                    serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
                );
            } else {
                out_part!("{}", report.to_text());
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Margins { json } => {
            let l = &cfg.autopilot.lars;
            let loops: [(&str, LoopGains); 6] = [
                ("x", l.x),
                ("y", l.y),
                ("z", l.z),
                ("xi1", l.xi1),
                ("xi2", l.xi2),
                ("xi3", l.xi3),
            ];
            let mut all: Vec<(String, Margins)> = Vec::new();
            for (name, g) in loops {
                for rate in [100.0, 200.0, 250.0, 500.0, 1000.0] {
                    for delay in [0, 1] {
                        all.push((name.to_string(), margins(g, rate, delay)));
                    }
                }
            }
            if json {
                let v: Vec<_> = all
                    .iter()
                    .map(|(n, m)| serde_json::json!({"loop": n, "margins": m}))
                    .collect();
                out!(
                    "{}",
                    serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
                );
            } else {
                out!("loop  rate_Hz delay  crossover_rad/s  PM_deg  GM_dB  delay_margin_ms  min|1+L|  rho   stable");
                for (n, m) in &all {
                    out!(
                        "{n:<5} {:>7} {:>5} {:>16.2} {:>7.1} {:>6.1} {:>16.2} {:>9.3} {:>5.3} {}",
                        m.rate_hz,
                        m.delay_samples,
                        m.crossover_radps,
                        m.phase_margin_deg,
                        m.gain_margin_db,
                        m.delay_margin_ms,
                        m.modulus_margin,
                        m.spectral_radius,
                        if m.spectral_radius < 1.0 { "yes" } else { "NO" }
                    );
                }
                out!("(loop model: compensator (25) + ZOH + 37.5 rad/s actuator + double integrator; outer loops assume an ideal inner loop)");
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::RgtcSweep { json } => {
            let mut rows = Vec::new();
            for dx in [0.0, 0.1, 0.3, 1.0, 3.0] {
                for dr in [0.0, 0.05, 0.2] {
                    let mut c = cfg.clone();
                    c.autopilot.rgtc.delta_x_n = dx;
                    c.autopilot.rgtc.delta_r_nm = dr;
                    let sc = repro::Scenario {
                        task: repro::Task::S,
                        noise: false,
                        controller: ControllerKind::Rgtc,
                        reference: ReferenceMode::Position,
                    };
                    let row = repro::run(&c, &sc).map_err(|e| e.to_string())?;
                    rows.push(serde_json::json!({"delta_x_n": dx, "delta_r_nm": dr, "mean_m": row.mean_m, "diverged": row.diverged}));
                    if !json {
                        out!(
                            "delta_x = {dx:>4} N  delta_R = {dr:>4} N·m  mean e = ({:+.4}, {:+.4}, {:+.4}) m{}",
                            row.mean_m[0],
                            row.mean_m[1],
                            row.mean_m[2],
                            if row.diverged { "  DIVERGED" } else { "" }
                        );
                    }
                }
            }
            if json {
                out!(
                    "{}",
                    serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Reference { mission, rate_hz } => {
            let file = mission::MissionFile::from_path(&mission).map_err(|e| e.to_string())?;
            if !(rate_hz.is_finite() && (1.0..=1000.0).contains(&rate_hz)) {
                return Err(format!("--rate-hz must be in [1, 1000] (got {rate_hz})"));
            }
            out_part!(
                "{}",
                shell::reference::csv(&file, rate_hz).map_err(|e| e.to_string())?
            );
            Ok(ExitCode::SUCCESS)
        }
        Cmd::MissionItems { mission, format } => {
            let m = mission::Mission::from_path(&mission).map_err(|e| e.to_string())?;
            let (items, home) = match &m {
                mission::Mission::Plan(file) => (mission::items::from_plan(file), file.start_m),
                mission::Mission::Items(file) => (
                    file.items()
                        .map_err(|e| format!("{}: {e}", mission.display()))?,
                    file.start_m,
                ),
            };
            match format {
                ItemsFormat::Json => {
                    out!("{}", items_json(&items, &cfg, home[2])?);
                }
                ItemsFormat::QgcWpl | ItemsFormat::Plan => {
                    let f = if matches!(format, ItemsFormat::Plan) {
                        mission::formats::Format::Plan
                    } else {
                        mission::formats::Format::Wpl
                    };
                    let fm = autopilot::mission_files::to_file(&items, &cfg.gcs.origin, home);
                    out_part!("{}", f.write(&fm));
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::MissionFile {
            file,
            format,
            output,
        } => {
            let Some(f) = mission::formats::Format::of_path(&file) else {
                return Err(format!(
                    "{}: extension not known (.waypoints, .txt: QGC WPL 110; .plan: QGroundControl)",
                    file.display()
                ));
            };
            let (fm, name) = read_ground_file(&file, f)?;
            let origin = cfg.gcs.origin;
            autopilot::mission_files::check_flyable(&fm, &origin)
                .map_err(|e| format!("{}: {e}", file.display()))?;
            let text = match format {
                // The Appendix B plan form where the items have it, else the
                // items form (what `fly` flies the file as: load_mission).
                FileOut::Toml => {
                    match autopilot::mission_files::file_to_mission(&fm, &origin, &name) {
                        Ok(m) => toml::to_string(&m).map_err(|e| e.to_string())?,
                        Err(_) => {
                            let (items, home) = autopilot::mission_files::from_file(&fm, &origin)
                                .map_err(|e| format!("{}: {e}", file.display()))?;
                            let f = mission::ItemsFile::from_items(&name, &items, home);
                            toml::to_string(&f).map_err(|e| e.to_string())?
                        }
                    }
                }
                FileOut::Json => {
                    let (items, home) = autopilot::mission_files::from_file(&fm, &origin)?;
                    format!("{}\n", items_json(&items, &cfg, home[2])?)
                }
            };
            match output {
                Some(path) => {
                    std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?
                }
                None => out_part!("{}", text),
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Config { print } => {
            if print {
                out_part!("{}", cfg.to_toml());
            } else {
                out!("configuration is valid; use --print to show it");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
