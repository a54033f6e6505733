//! `autopilot view LOGDIR`: a recorded flight as frames, from its logs.
//!
//! The same join as tools/plot_flight.py (`Flight`): autopilot.csv rows and
//! truth.csv rows with equal `time_us`, e = set-point − truth. Kept: the first
//! joined row at or after each multiple of [`super::FRAME_PERIOD_US`], the
//! frames a live view of the flight would have drawn. The flight's mode is not
//! logged (the page shows the phase).

use super::{Frame, FRAME_PERIOD_US};
use std::collections::HashMap;
use std::path::Path;

/// A log CSV: its header and rows of numbers.
struct Table {
    cols: HashMap<String, usize>,
    rows: Vec<Vec<f64>>,
}

impl Table {
    fn read(path: &Path) -> Result<Table, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header = lines
            .next()
            .ok_or_else(|| format!("{}: empty file", path.display()))?;
        let cols: HashMap<String, usize> = header
            .split(',')
            .enumerate()
            .map(|(i, c)| (c.trim().to_string(), i))
            .collect();
        let mut rows = Vec::new();
        for (n, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let row: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse()).collect();
            match row {
                Ok(r) if r.len() == cols.len() => rows.push(r),
                // A flight stopped hard may end in a partial line: stop there.
                _ => {
                    if n + 2 < text.lines().count() {
                        return Err(format!(
                            "{}: line {} is not {} numbers",
                            path.display(),
                            n + 2,
                            cols.len()
                        ));
                    }
                }
            }
        }
        Ok(Table { cols, rows })
    }

    fn col(&self, name: &str, path: &Path) -> Result<usize, String> {
        self.cols
            .get(name)
            .copied()
            .ok_or_else(|| format!("{}: no column {name}", path.display()))
    }
}

/// The frames of the flight logged in `dir`.
pub fn load(dir: &Path) -> Result<Vec<Frame>, String> {
    let ap_path = dir.join("autopilot.csv");
    let tr_path = dir.join("truth.csv");
    let a = Table::read(&ap_path)?;
    let tr = Table::read(&tr_path)?;
    let ac = |n: &str| a.col(n, &ap_path);
    let tc = |n: &str| tr.col(n, &tr_path);
    let (a_t, a_phase, a_armed) = (ac("time_us")?, ac("phase")?, ac("armed")?);
    let a_sp = [ac("sp_x_m")?, ac("sp_y_m")?, ac("sp_z_m")?];
    let a_yaw = ac("sp_yaw_rad")?;
    let a_est = [ac("est_x_m")?, ac("est_y_m")?, ac("est_z_m")?];
    let a_cmd = [ac("cmd1_n")?, ac("cmd2_n")?, ac("cmd3_n")?, ac("cmd4_n")?];
    let t_t = tc("time_us")?;
    let t_p = [tc("x_m")?, tc("y_m")?, tc("z_m")?];
    let t_q = [tc("qw")?, tc("qx")?, tc("qy")?, tc("qz")?];
    let truth_at: HashMap<u64, usize> = tr
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| (r[t_t] as u64, i))
        .collect();
    let mut frames = Vec::new();
    let mut next_us = 0u64;
    for r in &a.rows {
        let t_us = r[a_t] as u64;
        if t_us < next_us {
            continue;
        }
        let Some(&i) = truth_at.get(&t_us) else {
            continue;
        };
        next_us = (t_us / FRAME_PERIOD_US + 1) * FRAME_PERIOD_US;
        let q = &tr.rows[i];
        frames.push(Frame {
            t_us,
            truth_m: t_p.map(|c| q[c]),
            rot: rot_from_quat([q[t_q[0]], q[t_q[1]], q[t_q[2]], q[t_q[3]]]),
            est_m: a_est.map(|c| r[c]),
            sp_m: a_sp.map(|c| r[c]),
            sp_yaw_rad: r[a_yaw],
            rotor_n: a_cmd.map(|c| r[c]),
            mode: "",
            phase: r[a_phase].clamp(0.0, 255.0) as u8,
            armed: r[a_armed] > 0.5,
        });
    }
    if frames.is_empty() {
        return Err(format!(
            "{}: no autopilot.csv row has a truth.csv row at the same time_us",
            dir.display()
        ));
    }
    Ok(frames)
}

/// Body → world rotation, row-major, from a quaternion (w, x, y, z), normalised
/// (tools/plot_flight.py's quat_to_r).
pub fn rot_from_quat(q: [f64; 4]) -> [f64; 9] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = q.map(|c| c / n);
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) {
        std::fs::write(dir.join(name), text).unwrap();
    }

    #[test]
    fn joins_on_time_and_keeps_one_row_per_frame_period() {
        let dir = std::env::temp_dir().join(format!("view-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut a = String::from("time_us,phase,armed,sp_x_m,sp_y_m,sp_z_m,sp_yaw_rad,est_x_m,est_y_m,est_z_m,cmd1_n,cmd2_n,cmd3_n,cmd4_n\n");
        let mut t = String::from("time_us,x_m,y_m,z_m,qw,qx,qy,qz\n");
        // 500 Hz for 0.1 s; truth misses the row at 40 ms.
        for k in 1..=50u64 {
            let us = k * 2000;
            a.push_str(&format!("{us},2,1,1.0,0.5,1.0,0,0,0,0,1,1,1,1\n"));
            if us != 40_000 {
                t.push_str(&format!("{us},{},0.5,0.99,1,0,0,0\n", 0.001 * k as f64));
            }
        }
        write(&dir, "autopilot.csv", &a);
        write(&dir, "truth.csv", &t);
        let f = load(&dir).unwrap();
        let times: Vec<u64> = f.iter().map(|f| f.t_us).collect();
        // 2 ms (first row), then the first joined row at/after 20, 40 (missing
        // in truth: 42), 60, 80, 100 ms.
        assert_eq!(times, vec![2000, 20_000, 42_000, 60_000, 80_000, 100_000]);
        let e = f[1].error_m();
        assert!((e[0] - (1.0 - 0.010)).abs() < 1e-12 && (e[2] - 0.01).abs() < 1e-12);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_log_is_a_clear_error() {
        let e = load(Path::new("/nonexistent/flight")).unwrap_err();
        assert!(e.contains("autopilot.csv"), "{e}");
    }

    #[test]
    fn rotation_of_a_yaw_quaternion() {
        let h = std::f64::consts::FRAC_PI_4; // 90° about z
        let r = rot_from_quat([h.cos(), 0.0, 0.0, h.sin()]);
        assert!((r[1] + 1.0).abs() < 1e-12 && (r[3] - 1.0).abs() < 1e-12);
    }
}
