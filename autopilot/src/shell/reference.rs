//! `autopilot reference`: a mission file's Appendix B transfer and tracking
//! reference, sampled for a script that streams it as off-board set-points.
//!
//! The mission runner flies the plan against an ideal vehicle (the observation
//! is the set-point), so the rows are exactly what AUTO.MISSION would command
//! for the same file; the take-off (climb and hover) is left out and time 0 is
//! the start of the transfer. The conversion to NED is `simlink::frames`', the
//! one in the workspace.

use mission::{MissionFile, Phase, VehicleObs};
use simlink::frames;
use std::fmt::Write;

/// The CSV text (header + one row per sample).
pub fn csv(file: &MissionFile, rate_hz: f64) -> Result<String, String> {
    let mut runner = file.runner().map_err(|e| e.to_string())?;
    let dt = 1.0 / rate_hz;
    let mut out = String::from(
        "t_s,phase,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,afx_mps2,afy_mps2,afz_mps2,yaw_rad,yaw_rate_radps\n",
    );
    let start = file.start_pos_m();
    let mut obs = VehicleObs {
        pos_m: start,
        vel_mps: Default::default(),
        landed: false,
    };
    let mut t0: Option<f64> = None;
    // Bounded: every leg as planned, plus a margin.
    let limit_s = runner.time_limit_s();
    let mut k = 0u64;
    loop {
        let t = k as f64 * dt;
        if t > limit_s {
            return Err("the reference did not reach the landing (plan too long?)".into());
        }
        let c = runner.update(t, &obs);
        obs.pos_m = c.setpoint.pos_m;
        obs.vel_mps = c.setpoint.vel_mps;
        match c.phase {
            Phase::Takeoff => {}
            Phase::Transfer | Phase::Track => {
                let t0 = *t0.get_or_insert(t);
                let sp = &c.setpoint;
                let p = frames::ned_from_world(&sp.pos_m);
                let v = frames::ned_from_world(&sp.vel_mps);
                let a = frames::ned_from_world(&sp.acc_mps2);
                let _ = writeln!(
                    out,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                    t - t0,
                    if c.phase == Phase::Transfer {
                        "transfer"
                    } else {
                        "track"
                    },
                    p.x,
                    p.y,
                    p.z,
                    v.x,
                    v.y,
                    v.z,
                    a.x,
                    a.y,
                    a.z,
                    frames::yaw_ned_from_heading(sp.yaw_rad),
                    -sp.yaw_rate_radps
                );
            }
            Phase::Land | Phase::Done => return Ok(out),
        }
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_reference_is_ned_and_starts_at_the_transfer() {
        let (_, text) = mission::shipped_missions()
            .into_iter()
            .find(|(n, _)| n.contains("paper-circle-30"))
            .expect("shipped");
        let file = MissionFile::from_toml_str(text).unwrap();
        let csv = csv(&file, 50.0).unwrap();
        let rows: Vec<Vec<String>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        assert_eq!(rows[0][0], "0");
        assert_eq!(rows[0][1], "transfer");
        // Track rows sit on the circle of the file (NED: z = −height).
        let track: Vec<&Vec<String>> = rows.iter().filter(|r| r[1] == "track").collect();
        let n = track.len() as f64;
        assert!((n / 50.0 - file.plan.track.duration_s).abs() < 0.05, "{n}");
        let z: f64 = track[0][4].parse().unwrap();
        let mission::TrajectorySpec::Circle(c) = file.plan.track.trajectory else {
            panic!("a circle")
        };
        assert!((z + c.center_m[2]).abs() < 1e-9, "z down = −height");
        for r in track.iter().step_by(25) {
            let (x, y): (f64, f64) = (r[2].parse().unwrap(), r[3].parse().unwrap());
            // NED east = −world y.
            let d = ((x - c.center_m[0]).powi(2) + (y + c.center_m[1]).powi(2)).sqrt();
            assert!((d - c.radius_m).abs() < 1e-9, "{d}");
        }
    }
}
