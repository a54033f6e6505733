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
