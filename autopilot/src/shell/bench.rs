//! `autopilot bench-link`: the two-process link's speed alone and in company.
//!
//! Every flight it times is a real `autopilot fly MISSION --speed max --json`
//! child of this binary, so the real-time factor it reports is, by
//! construction, the one `fly --json` prints for the same flight. `--parallel
//! N` starts N such flights at once, as parallel CI, multi-instance runs or a
//! batch of two-process flights do, and reports each one's speed against the
//! solo median.

use crate::config::Config;
use crate::sim::fly;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchArgs {
    pub mission: PathBuf,
    /// Solo flights (and rounds of `parallel` flights).
    pub runs: usize,
    /// Flights at once in the company rounds (≤ 1: no company rounds).
    pub parallel: usize,
    pub log_root: PathBuf,
    /// The configuration file every child is given (`--config`).
    pub config: Option<PathBuf>,
}

/// One timed flight.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Flight {
    pub real_time_factor: f64,
    pub autopilot_peak_kb: Option<u64>,
    pub sitl_peak_kb: Option<u64>,
}

/// Rounds of `flights_at_once` flights started together.
#[derive(Debug, Clone, Serialize)]
pub struct Company {
    pub flights_at_once: usize,
    /// Every flight's real-time factor, round by round.
    pub rtf_runs: Vec<f64>,
    pub rtf_median: f64,
    pub rtf_lowest: f64,
    /// Median and lowest per-flight factor over the solo median.
    pub fraction_of_solo_median: f64,
    pub fraction_of_solo_lowest: f64,
}

/// The whole measurement (printed as JSON or as text).
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub mission: String,
    pub runs: usize,
    pub two_process_rtf_median: f64,
    pub two_process_rtf_runs: Vec<f64>,
    pub in_process_rtf_median: f64,
    pub rtt_unix_us: f64,
    pub rtt_tcp_us: f64,
    pub rtt_unix_blocking_us: f64,
    pub exchanges_per_sim_s: f64,
    pub transport_bound_rtf: f64,
    pub fraction_of_bound: f64,
    pub peak_rss_kb: PeakRss,
    pub company: Option<Company>,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct PeakRss {
    pub autopilot: u64,
    pub sitl: u64,
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Starts `autopilot fly` as a child of this binary.
fn spawn_fly(args: &BenchArgs, instance: usize) -> Result<Child, String> {
    let exe = std::env::current_exe().map_err(|e| format!("bench-link: own executable: {e}"))?;
    let mut cmd = Command::new(exe);
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    cmd.arg("fly")
        .arg(&args.mission)
        .args(["--speed", "max", "--json", "--instance"])
        .arg(instance.to_string())
        .arg("--log-root")
        .arg(&args.log_root)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    cmd.spawn()
        .map_err(|e| format!("bench-link: cannot start `autopilot fly`: {e}"))
}

/// Waits for a flight and reads its figures from its JSON report.
fn collect(child: Child) -> Result<Flight, String> {
    let out = child
        .wait_with_output()
        .map_err(|e| format!("bench-link: waiting for a flight: {e}"))?;
    if !out.status.success() {
        return Err(format!("bench-link: a flight failed ({})", out.status));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| format!("bench-link: a flight's report is not JSON: {e}"))?;
    let rtf = v
        .get("real_time_factor")
        .and_then(serde_json::Value::as_f64)
        .ok_or("bench-link: a flight's report has no real_time_factor")?;
    let kb = |who: &str| v.get("peak_rss_kb")?.get(who)?.as_u64();
    Ok(Flight {
        real_time_factor: rtf,
        autopilot_peak_kb: kb("autopilot"),
        sitl_peak_kb: kb("sitl"),
    })
}

/// `n` flights started together (instances 0..n, so ports and ids differ).
fn round(args: &BenchArgs, n: usize) -> Result<Vec<Flight>, String> {
    let mut children = Vec::with_capacity(n);
    for k in 0..n {
        match spawn_fly(args, k) {
            Ok(c) => children.push(c),
            Err(e) => {
                for mut c in children {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                return Err(e);
            }
        }
    }
    let mut flights = Vec::with_capacity(n);
    let mut first_err = None;
    for c in children {
        match collect(c) {
            Ok(f) => flights.push(f),
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok(flights),
    }
}

/// Runs the measurement.
pub fn run(cfg: &Config, args: &BenchArgs) -> Result<BenchReport, String> {
    let file = mission::MissionFile::from_path(&args.mission).map_err(|e| e.to_string())?;
    let runs = args.runs.max(1);
    let mut solo = Vec::new();
    let mut peaks = PeakRss {
        autopilot: 0,
        sitl: 0,
    };
    for _ in 0..runs {
        for f in round(args, 1)? {
            solo.push(f.real_time_factor);
            peaks.autopilot = peaks.autopilot.max(f.autopilot_peak_kb.unwrap_or(0));
            peaks.sitl = peaks.sitl.max(f.sitl_peak_kb.unwrap_or(0));
        }
    }
    let solo_median = median(&solo);
    let company = if args.parallel > 1 {
        let mut all = Vec::new();
        for _ in 0..runs {
            all.extend(
                round(args, args.parallel)?
                    .iter()
                    .map(|f| f.real_time_factor),
            );
        }
        let (m, lo) = (
            median(&all),
            all.iter().copied().fold(f64::INFINITY, f64::min),
        );
        Some(Company {
            flights_at_once: args.parallel,
            rtf_runs: all,
            rtf_median: m,
            rtf_lowest: lo,
            fraction_of_solo_median: m / solo_median,
            fraction_of_solo_lowest: lo / solo_median,
        })
    } else {
        None
    };
    let mut inproc = Vec::new();
    for _ in 0..runs {
        let t0 = Instant::now();
        let r = fly::fly(cfg, &file, 1, |_| {}).map_err(|e| e.to_string())?;
        inproc.push(r.sim_time_s / t0.elapsed().as_secs_f64().max(1e-9));
    }
    // The link busy-polls at --speed max: measure the round trip the same way,
    // with the budget the link uses.
    let spin = Some(simlink::transport::LOCKSTEP_SPIN);
    let rtt = |kind: &str, spin| {
        simlink::transport::measure_round_trip_with(kind, 2000, spin)
            .map(|d| d.as_secs_f64())
            .unwrap_or(f64::NAN)
    };
    let (rtt_unix, rtt_tcp, rtt_blocking) =
        (rtt("unix", spin), rtt("tcp", spin), rtt("unix", None));
    let exchanges = cfg.sim.sensors.imu_rate_hz;
    let bound = 1.0 / (exchanges * rtt_unix);
    Ok(BenchReport {
        mission: file.name.clone(),
        runs,
        two_process_rtf_median: solo_median,
        two_process_rtf_runs: solo,
        in_process_rtf_median: median(&inproc),
        rtt_unix_us: rtt_unix * 1e6,
        rtt_tcp_us: rtt_tcp * 1e6,
        rtt_unix_blocking_us: rtt_blocking * 1e6,
        exchanges_per_sim_s: exchanges,
        transport_bound_rtf: bound,
        fraction_of_bound: solo_median / bound,
        peak_rss_kb: peaks,
        company,
    })
}

impl BenchReport {
    /// The human-readable lines.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "{} (two processes, lockstep, Unix socket, --speed max, each flight an `autopilot fly --json`), {} runs\n",
            self.mission, self.runs
        );
        s += &format!(
            "  real-time factor: median {:.0}x  runs {:.0?}\n",
            self.two_process_rtf_median, self.two_process_rtf_runs
        );
        s += &format!(
            "  in-process real-time factor: median {:.0}x (ratio {:.1})\n",
            self.in_process_rtf_median,
            self.in_process_rtf_median / self.two_process_rtf_median
        );
        s += &format!(
            "  loopback round trip (busy-polled as the link is): unix {:.1} µs, tcp {:.1} µs; blocking unix {:.1} µs\n",
            self.rtt_unix_us, self.rtt_tcp_us, self.rtt_unix_blocking_us
        );
        s += &format!(
            "  bound: 1 / ({} exchanges/s × {:.1} µs) = {:.0}x; achieved {:.0} % of it\n",
            self.exchanges_per_sim_s,
            self.rtt_unix_us,
            self.transport_bound_rtf,
            100.0 * self.fraction_of_bound
        );
        if let Some(c) = &self.company {
            s += &format!(
                "  in company: {} flights at once: per-flight median {:.0}x ({:.0} % of solo), lowest {:.0}x ({:.0} %)  runs {:.0?}\n",
                c.flights_at_once,
                c.rtf_median,
                100.0 * c.fraction_of_solo_median,
                c.rtf_lowest,
                100.0 * c.fraction_of_solo_lowest,
                c.rtf_runs
            );
        }
        s += &format!(
            "  peak RSS: autopilot {} kB, sitl {} kB\n",
            self.peak_rss_kb.autopilot, self.peak_rss_kb.sitl
        );
        s
    }
}

/// The log root's folder for bench flights, made if missing.
pub fn ensure_dir(p: &Path) -> Result<(), String> {
    std::fs::create_dir_all(p).map_err(|e| format!("--log-root {}: {e}", p.display()))
}
