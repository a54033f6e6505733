//! Flight logs: one folder per flight holding `autopilot.csv` (this process, one
//! row per control tick) and `truth.csv` (written by `sitl`, one row per step),
//! both keyed by `time_us` (simulation time) and loadable with
//! `numpy.genfromtxt(path, delimiter=",", names=True)` or `pandas.read_csv(path)`.
//! Columns are documented in docs/logs.md.

use crate::control::VehicleState;
use crate::pilot::PilotOutput;
use mission::FlatOutput;
use qball::Vec3;
use simlink::csvlog::CsvLog;
use std::path::{Path, PathBuf};

/// Columns of autopilot.csv after `time_us` (which CsvLog writes first).
pub const AUTOPILOT_COLUMNS: [&str; 29] = [
    "phase",
    "armed",
    "sp_x_m",
    "sp_y_m",
    "sp_z_m",
    "sp_yaw_rad",
    "est_x_m",
    "est_y_m",
    "est_z_m",
    "est_vx_mps",
    "est_vy_mps",
    "est_vz_mps",
    "est_qw",
    "est_qx",
    "est_qy",
    "est_qz",
    "est_wx_radps",
    "est_wy_radps",
    "est_wz_radps",
    "thrust_n",
    "tau_x_nm",
    "tau_y_nm",
    "tau_z_nm",
    "cmd1_n",
    "cmd2_n",
    "cmd3_n",
    "cmd4_n",
    "recovery",
    "healthy",
];

/// A new, unique log folder under `root` (created).
pub fn new_log_dir(root: &Path, name: &str) -> std::io::Result<PathBuf> {
    // The wall clock only names the folder; it never reaches the flight.
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let dir = root.join(format!("{name}-{stamp}-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// The autopilot's per-tick log.
pub struct AutopilotLog {
    csv: CsvLog,
}

impl AutopilotLog {
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        Ok(Self {
            csv: CsvLog::create(&dir.join("autopilot.csv"), &AUTOPILOT_COLUMNS)?,
        })
    }

    #[allow(clippy::too_many_arguments)]
    pub fn row(
        &mut self,
        time_us: u64,
        phase: f64,
        armed: bool,
        sp: &FlatOutput,
        out: &PilotOutput,
        healthy: bool,
    ) -> std::io::Result<()> {
        let est = out
            .estimate
            .unwrap_or(VehicleState::at_rest(Vec3::from_element(f64::NAN)));
        // Direct (non-iterative) conversion: R is orthonormal to rounding.
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(est.rot),
        );
        let w = out.output.map(|o| o.wrench);
        let (thrust, tau) = w.map_or((f64::NAN, Vec3::from_element(f64::NAN)), |w| {
            (w.thrust_n, w.torque_nm)
        });
        let c = out.rotor_cmd_n;
        let v = [
            phase,
            f64::from(u8::from(armed)),
            sp.pos_m.x,
            sp.pos_m.y,
            sp.pos_m.z,
            sp.yaw_rad,
            est.pos_m.x,
            est.pos_m.y,
            est.pos_m.z,
            est.vel_mps.x,
            est.vel_mps.y,
            est.vel_mps.z,
            q.w,
            q.i,
            q.j,
            q.k,
            est.rate_radps.x,
            est.rate_radps.y,
            est.rate_radps.z,
            thrust,
            tau.x,
            tau.y,
            tau.z,
            c[0],
            c[1],
            c[2],
            c[3],
            f64::from(u8::from(out.recovery)),
            f64::from(u8::from(healthy)),
        ];
        self.csv.row(time_us, &v)
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.csv.flush()
    }
}

/// Peak resident set size (VmHWM) of process `pid` (or "self"), kB.
pub fn peak_rss_kb(pid: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Ground truth read back from `truth.csv`: (time_us, position, velocity,
/// on_ground, body z in the world) in time order.
pub struct Truth {
    rows: Vec<(u64, Vec3, Vec3, bool, Vec3)>,
}

impl Truth {
    /// Streams `truth.csv` (a long flight's file is megabytes: never held whole);
    /// malformed lines are skipped.
    pub fn read(path: &Path) -> std::io::Result<Truth> {
        use std::io::BufRead;
        let file = std::io::BufReader::new(std::fs::File::open(path)?);
        let mut lines = file.lines();
        let header = lines.next().transpose()?.unwrap_or_default();
        let header: Vec<&str> = header.split(',').collect();
        let needed = [
            "time_us",
            "x_m",
            "y_m",
            "z_m",
            "vx_mps",
            "vy_mps",
            "vz_mps",
            "on_ground",
            "qw",
            "qx",
            "qy",
            "qz",
        ];
        debug_assert!(needed
            .iter()
            .all(|n| simlink::csvlog::TRUTH_COLUMNS.contains(n)));
        let idx: Vec<usize> = needed
            .iter()
            .filter_map(|n| header.iter().position(|h| h == n))
            .collect();
        if idx.len() != needed.len() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: header lacks one of {needed:?}", path.display()),
            ));
        }
        let mut rows = Vec::new();
        for line in lines {
            let line = line?;
            let f: Vec<&str> = line.split(',').collect();
            let Some(t) = f.get(idx[0]).and_then(|s| s.trim().parse::<u64>().ok()) else {
                continue;
            };
            let vals: Option<Vec<f64>> = idx[1..]
                .iter()
                .map(|&i| f.get(i).and_then(|s| s.trim().parse::<f64>().ok()))
                .collect();
            let Some(v) = vals else { continue };
            rows.push((
                t,
                Vec3::new(v[0], v[1], v[2]),
                Vec3::new(v[3], v[4], v[5]),
                v[6] > 0.5,
                body_z_of_quaternion(v[7], v[8], v[9], v[10]),
            ));
        }
        rows.sort_by_key(|r| r.0);
        Ok(Truth { rows })
    }

    /// The true position at `time_us`, if a row has that time.
    pub fn pos_at(&self, time_us: u64) -> Option<Vec3> {
        self.rows
            .binary_search_by_key(&time_us, |r| r.0)
            .ok()
            .map(|i| self.rows[i].1)
    }

    /// The true position and body z axis in the world (R e3; its z is the
    /// cosine of the tilt) at `time_us`, if a row has that time.
    pub fn pos_body_z_at(&self, time_us: u64) -> Option<(Vec3, Vec3)> {
        self.rows
            .binary_search_by_key(&time_us, |r| r.0)
            .ok()
            .map(|i| (self.rows[i].1, self.rows[i].4))
    }

    /// Speed just before the last time the vehicle touched the floor.
    pub fn last_touchdown_speed_mps(&self) -> Option<f64> {
        self.rows
            .windows(2)
            .rfind(|w| !w[0].3 && w[1].3)
            .map(|w| w[0].2.norm())
    }
}

/// Body z in the world, R e3, of the body → world quaternion (w, x, y, z),
/// normalised: (2(xz + wy), 2(yz − wx), 1 − 2(x² + y²)) / |q|², its z
/// clamped to [−1, 1] (NaN for a degenerate quaternion).
fn body_z_of_quaternion(w: f64, x: f64, y: f64, z: f64) -> Vec3 {
    let n2 = w * w + x * x + y * y + z * z;
    if n2.is_nan() || n2 <= 0.0 {
        return Vec3::repeat(f64::NAN);
    }
    Vec3::new(
        2.0 * (x * z + w * y) / n2,
        2.0 * (y * z - w * x) / n2,
        (1.0 - 2.0 * (x * x + y * y) / n2).clamp(-1.0, 1.0),
    )
}
