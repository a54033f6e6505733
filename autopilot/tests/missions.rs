//! Every shipped mission flown in-process lands on its predicted landing point.

use autopilot::config::Config;
use autopilot::control::ControllerKind;
use autopilot::sim::fly;
use mission::{shipped_missions, MissionFile};

fn fly_all(controller: ControllerKind) {
    let mut cfg = Config::default();
    cfg.autopilot.controller = controller;
    for (name, text) in shipped_missions() {
        let file = MissionFile::from_toml_str(text).expect("shipped mission parses");
        let r = fly::fly(&cfg, &file, 7, |t| {
            assert!(
                t.rotor_cmd_n.iter().all(|f| f.is_finite()),
                "{name}: non-finite rotor command"
            );
        })
        .expect("flies");
        assert!(r.completed, "{name} ({controller}): did not land: {r:?}");
        assert_eq!(r.recovery_ticks, 0, "{name}");
        // Appendix B's landing scheme: LARS touches down within 5 cm of the predicted
        // point; RGTC lands off by its steady offset (Table 4: about 7 cm in x and 3 cm
        // in y at a set-point), so its bound is 15 cm.
        let bound = if controller == ControllerKind::Lars {
            0.05
        } else {
            0.15
        };
        assert!(
            r.landing_error_m < bound,
            "{name} ({controller}): landing error {} m",
            r.landing_error_m
        );
        let names: Vec<_> = r.phases.iter().map(|p| p.appendix_b_phase).collect();
        assert!(
            names.windows(2).all(|w| w[0] <= w[1]),
            "{name}: phases out of order {names:?}"
        );
        assert_eq!(names.last(), Some(&3), "{name}");
        if let Some(v) = r.touchdown_speed_mps {
            assert!(v < 0.5, "{name}: touchdown at {v} m/s");
        }
        let track = r
            .phases
            .iter()
            .find(|p| p.name == "track")
            .expect("a tracking phase");
        if controller == ControllerKind::Lars && name != "table6-circle" {
            // Full feed-forward: a couple of centimetres RMS (table6-circle steps onto
            // the circle as the lab did, so its RMS includes the 1 m step).
            assert!(
                track.rms_error_m < 0.05,
                "{name}: tracking RMS {} m",
                track.rms_error_m
            );
        }
    }
}

#[test]
fn lars_flies_every_shipped_mission() {
    fly_all(ControllerKind::Lars);
}

#[test]
fn rgtc_flies_every_shipped_mission() {
    fly_all(ControllerKind::Rgtc);
}

#[test]
fn same_seed_same_flight_bit_for_bit() {
    let cfg = Config::default();
    let file = MissionFile::from_toml_str(shipped_missions()[0].1).expect("parses");
    let mut a = Vec::new();
    let mut b = Vec::new();
    fly::fly(&cfg, &file, 3, |t| a.push((t.truth.pos_m, t.rotor_cmd_n))).expect("flies");
    fly::fly(&cfg, &file, 3, |t| b.push((t.truth.pos_m, t.rotor_cmd_n))).expect("flies");
    assert_eq!(a.len(), b.len());
    assert!(a == b, "two flights with the same seed differ");
    let mut c = Vec::new();
    fly::fly(&cfg, &file, 4, |t| c.push((t.truth.pos_m, t.rotor_cmd_n))).expect("flies");
    assert!(a != c, "another seed gives another flight");
}

/// Position steps at 0.5 m height in eight directions, 0.6-2 m long, flown as
/// the lab flew Table 6 (take off where the vehicle stands, then the set-point
/// jumps to (0.4, 0, 0.5) m: transfer mode "step"). Among them the paper's
/// return step at t = 115 s, (-1, -0.5) m. Before the tilt command was slewed
/// (`LarsConfig::tilt_rate_max`) LARS lost its attitude and hit the floor on 8
/// of these 32 (steps towards -x of 0.6 m and more, towards -y of 0.8 m and
/// more): the ξ loops asked for the whole tilt at once and the saturated
/// rotors let it overshoot past the limit. Asserted: every step is flown
/// (no crash, no recovery law), the vehicle stays above 0.3 m (it sinks
/// 17 cm on the worst step at seed 7, to 0.33 m: the tilt costs lift until the
/// height loop catches up; over seeds 1-50 to 0.29 m, `whole_flight.rs`),
/// holds within 5 cm of the set-point on average and lands.
#[test]
fn lars_flies_position_steps_in_every_direction() {
    let base = shipped_missions()
        .into_iter()
        .find(|(n, _)| *n == "table6-setpoint")
        .expect("table6-setpoint")
        .1;
    let cfg = Config::default();
    let mut worst_z = f64::INFINITY;
    for k in 0..8 {
        let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
        for d in [0.6, 1.0, 1.5, 2.0] {
            let mut file = MissionFile::from_toml_str(base).expect("parses");
            file.start_m = [0.4 + d * a.cos(), d * a.sin(), 0.0];
            // Take-off and its 5 s hover end at 6.9 s, the 2 s settle and
            // the 30 s hold follow, then the landing.
            let mut min_z = f64::INFINITY;
            let r = fly::fly(&cfg, &file, 7, |t| {
                if (7_000_000..37_000_000).contains(&t.time_us) {
                    min_z = min_z.min(t.truth.pos_m.z);
                }
            })
            .expect("flies");
            let what = format!("step {d} m towards {:.0} deg", a.to_degrees() + 180.0);
            assert!(r.completed && !r.crashed, "{what}: {r:?}");
            assert_eq!(r.recovery_ticks, 0, "{what}");
            assert!(min_z > 0.3, "{what}: down to {min_z:.3} m");
            worst_z = worst_z.min(min_z);
            let track = r.phases.iter().find(|p| p.name == "track").expect("track");
            assert!(
                track.mean_error_m.iter().all(|e| e.abs() < 0.05),
                "{what}: {track:?}"
            );
        }
    }
    eprintln!("lowest height over the 32 steps: {worst_z:.3} m");
}

fn lissajous() -> MissionFile {
    let text = shipped_missions()
        .into_iter()
        .find(|(n, _)| *n == "appendix-b-lissajous")
        .map(|(_, t)| t)
        .expect("shipped");
    MissionFile::from_toml_str(text).expect("valid")
}

/// The in-process loop is `sitl::Stepper` with the transport taken out, so the
/// link faults of `[sim.faults]` act in one process too (they used to be
/// skipped there): motion capture lost for good in the hover flies the
/// commander's blind descent to the floor and disarms, as through MAVLink.
#[test]
fn in_process_flights_see_the_link_faults() {
    let file = lissajous();
    let mut cfg = Config::default();
    cfg.sim.faults.mocap_dropout_start_s = Some(6.0);
    cfg.sim.faults.mocap_dropout_duration_s = f64::INFINITY;
    let mut last = None;
    let mut blind_ticks = 0u64;
    let report = fly::fly(&cfg, &file, 1, |t| {
        last = Some(t.truth);
        // The blind descent flies a level hold of the estimate, no trajectory.
        if t.time_us > 6_500_000 && t.phase == Some(mission::Phase::Land) {
            blind_ticks += 1;
        }
    })
    .expect("flies");
    assert!(
        !report.completed,
        "a mission that lost its position must not complete"
    );
    assert!(!report.crashed, "the blind descent lands: {report:?}");
    let t = last.expect("ticks");
    assert!(t.pos_m.z < 0.01, "rests on the floor, z = {}", t.pos_m.z);
    assert!(blind_ticks > 500, "{blind_ticks} blind-descent ticks");
    let v = report.touchdown_speed_mps.unwrap_or(f64::NAN);
    assert!(v < 0.5, "blind touchdown {v} m/s");

    // 20 % of the motion-capture samples lost: the flight still tracks.
    let mut cfg = Config::default();
    cfg.sim.faults.mocap_loss_prob = 0.2;
    let lossy = fly::fly(&cfg, &file, 1, |_| {}).expect("flies");
    let clean = fly::fly(&Config::default(), &file, 1, |_| {}).expect("flies");
    assert!(lossy.completed);
    let rms = |r: &autopilot::flight::FlightReport| {
        r.phases
            .iter()
            .find(|p| p.name == "track")
            .map_or(f64::NAN, |p| p.rms_error_m)
    };
    assert_ne!(rms(&lossy), rms(&clean), "the losses changed nothing");
    assert!(
        rms(&lossy) < 0.03,
        "track RMS {} m with 20 % loss",
        rms(&lossy)
    );
}
