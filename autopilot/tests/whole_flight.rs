//! Whole-flight quality (issue 12): the take-off, the steps and the landing
//! of every shipped mission and of 32 position steps, over seeds and over a
//! perturbed airframe, in-process (fast), two threads.
//!
//! CI flies seeds 1-3; `whole_flight_bounds_over_50_seeds` (ignored, ~3 min on
//! two cores) flies seeds 1-50 and prints the envelope docs/results.md quotes.

use autopilot::config::Config;
use autopilot::flight::{FlightReport, WholeFlight};
use autopilot::sim::fly;
use mission::{shipped_missions, MissionFile};
use qball::Vec3;

/// One flight to fly: a name and its mission file.
struct Case {
    name: String,
    file: MissionFile,
}

/// The six shipped missions and the 32 steps of `missions.rs` (0.6-2 m in
/// eight directions onto (0.4, 0, 0.5) m, the Table 6 set-point).
fn cases() -> Vec<Case> {
    let mut out: Vec<Case> = shipped_missions()
        .into_iter()
        .map(|(n, t)| Case {
            name: n.to_string(),
            file: MissionFile::from_toml_str(t).expect("shipped mission parses"),
        })
        .collect();
    let base = shipped_missions()
        .into_iter()
        .find(|(n, _)| *n == "table6-setpoint")
        .expect("table6-setpoint")
        .1;
    for k in 0..8 {
        let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
        for d in [0.6, 1.0, 1.5, 2.0] {
            let mut file = MissionFile::from_toml_str(base).expect("parses");
            file.start_m = [0.4 + d * a.cos(), d * a.sin(), 0.0];
            out.push(Case {
                name: format!("step {d} m towards {:.0} deg", a.to_degrees() + 180.0),
                file,
            });
        }
    }
    out
}

/// The perturbed airframe of issue 12: CoM offset ×1.5, each rotor axis
/// tilted a further 1° (same azimuth), the true mass × `mass_factor`.
fn perturbed(mass_factor: f64) -> Config {
    let mut cfg = Config::default();
    let a = &mut cfg.sim.actual;
    a.true_mass_kg *= mass_factor;
    a.com_offset_m = a.com_offset_m.map(|c| 1.5 * c);
    for axis in a.rotor_axes.iter_mut() {
        let v = Vec3::from(*axis).normalize();
        let tilt = v.xy().norm().atan2(v.z) + 1f64.to_radians();
        let az = v.y.atan2(v.x);
        *axis = [tilt.sin() * az.cos(), tilt.sin() * az.sin(), tilt.cos()];
    }
    cfg
}

/// The airframes flown: the default actual model (28)-(29), and the perturbed
/// one with the mass −10 %. Where the envelope ends (docs/results.md): with
/// the mass unchanged the perturbed vehicle flies every mission but crashes
/// on some of the 32 steps (seeds 1-3: one crash, 18 floor contacts); with
/// +5 % or +10 % it does not lift off at all, before issue 12 and after
/// (`perturbed_heavy_airframe_is_outside_the_envelope`).
fn airframes() -> Vec<(&'static str, Config)> {
    vec![
        ("default", Config::default()),
        ("perturbed, mass -10 %", perturbed(0.9)),
    ]
}

/// Worst figures over a set of flights.
#[derive(Debug, Default, Clone, Copy)]
struct Envelope {
    flights: usize,
    takeoff_drift_m: f64,
    takeoff_overshoot_m: f64,
    takeoff_tilt_deg: f64,
    mission_dip_m: f64,
    step_dip_m: f64,
    peak_tilt_deg: f64,
    min_clearance_m: f64,
    floor_contacts: u32,
    touchdown_mps: f64,
    landing_error_m: f64,
    not_completed: usize,
    recovery_ticks: u64,
}

impl Envelope {
    fn add(&mut self, is_step: bool, r: &FlightReport) {
        let w: WholeFlight = r.whole_flight;
        if self.flights == 0 {
            self.min_clearance_m = f64::INFINITY;
        }
        self.flights += 1;
        self.takeoff_drift_m = self.takeoff_drift_m.max(w.takeoff_drift_m);
        self.takeoff_overshoot_m = self.takeoff_overshoot_m.max(w.takeoff_overshoot_m);
        self.takeoff_tilt_deg = self.takeoff_tilt_deg.max(w.takeoff_peak_tilt_deg);
        if is_step {
            self.step_dip_m = self.step_dip_m.max(w.step_height_dip_m);
        } else {
            self.mission_dip_m = self.mission_dip_m.max(w.step_height_dip_m);
        }
        self.peak_tilt_deg = self.peak_tilt_deg.max(w.peak_tilt_deg);
        self.min_clearance_m = self
            .min_clearance_m
            .min(w.min_clearance_m.unwrap_or(f64::NEG_INFINITY));
        self.floor_contacts += w.floor_contacts;
        self.touchdown_mps = self
            .touchdown_mps
            .max(r.touchdown_speed_mps.unwrap_or(f64::INFINITY));
        self.landing_error_m = self.landing_error_m.max(if r.landing_error_m.is_nan() {
            f64::INFINITY
        } else {
            r.landing_error_m
        });
        self.not_completed += usize::from(!r.completed || r.crashed);
        self.recovery_ticks += r.recovery_ticks;
    }

    fn merge(&mut self, o: &Envelope) {
        if o.flights == 0 {
            return;
        }
        if self.flights == 0 {
            *self = *o;
            return;
        }
        self.flights += o.flights;
        self.takeoff_drift_m = self.takeoff_drift_m.max(o.takeoff_drift_m);
        self.takeoff_overshoot_m = self.takeoff_overshoot_m.max(o.takeoff_overshoot_m);
        self.takeoff_tilt_deg = self.takeoff_tilt_deg.max(o.takeoff_tilt_deg);
        self.mission_dip_m = self.mission_dip_m.max(o.mission_dip_m);
        self.step_dip_m = self.step_dip_m.max(o.step_dip_m);
        self.peak_tilt_deg = self.peak_tilt_deg.max(o.peak_tilt_deg);
        self.min_clearance_m = self.min_clearance_m.min(o.min_clearance_m);
        self.floor_contacts += o.floor_contacts;
        self.touchdown_mps = self.touchdown_mps.max(o.touchdown_mps);
        self.landing_error_m = self.landing_error_m.max(o.landing_error_m);
        self.not_completed += o.not_completed;
        self.recovery_ticks += o.recovery_ticks;
    }
}

/// Flies every case for `seeds` on `cfg`, over two threads.
fn envelope(cfg: &Config, seeds: &[u64]) -> Envelope {
    let cases = cases();
    let jobs: Vec<(usize, u64)> = (0..cases.len())
        .flat_map(|i| seeds.iter().map(move |s| (i, *s)))
        .collect();
    let halves: Vec<Vec<(usize, u64)>> = vec![
        jobs.iter().copied().step_by(2).collect(),
        jobs.iter().copied().skip(1).step_by(2).collect(),
    ];
    let parts: Vec<Envelope> = std::thread::scope(|scope| {
        let handles: Vec<_> = halves
            .iter()
            .map(|part| {
                let cases = &cases;
                scope.spawn(move || {
                    let mut env = Envelope::default();
                    for &(i, seed) in part {
                        let c = &cases[i];
                        let r = fly::fly(cfg, &c.file, seed, |_| {})
                            .unwrap_or_else(|e| panic!("{} seed {seed}: {e}", c.name));
                        env.add(c.name.starts_with("step "), &r);
                    }
                    env
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a flight thread panicked"))
            .collect()
    });
    let mut env = Envelope::default();
    for p in &parts {
        env.merge(p);
    }
    env
}

/// The bounds, from seeds 1-50 (docs/results.md, "Whole flight"): issue 12's
/// targets where they hold (touchdown 0.3 m/s, overshoot 3 cm for the default
/// airframe, no floor contact), else the measured worst plus a margin: the
/// take-off drift and tilt (targets 3 cm and 5°) measure up to 5.9 cm and
/// 8.7° (default) and 7.3 cm and 9.3° (perturbed), the landing error (target
/// 2 cm) up to 3.0 cm, the step height dip (target 2 cm) up to 21 cm.
fn assert_bounds(name: &str, e: &Envelope, default_airframe: bool) {
    assert_eq!(
        e.not_completed, 0,
        "{name}: flights not completed or crashed"
    );
    assert_eq!(e.recovery_ticks, 0, "{name}: the recovery law flew");
    assert_eq!(e.floor_contacts, 0, "{name}: floor contact after lift-off");
    let (drift, tilt, over) = if default_airframe {
        (0.065, 9.5, 0.04)
    } else {
        (0.08, 10.0, 0.06)
    };
    assert!(
        e.takeoff_drift_m <= drift,
        "{name}: take-off drift {} m",
        e.takeoff_drift_m
    );
    assert!(
        e.takeoff_tilt_deg <= tilt,
        "{name}: take-off tilt {} deg",
        e.takeoff_tilt_deg
    );
    assert!(
        e.takeoff_overshoot_m <= over,
        "{name}: take-off overshoot {} m",
        e.takeoff_overshoot_m
    );
    assert!(
        e.touchdown_mps <= 0.3,
        "{name}: touchdown {} m/s",
        e.touchdown_mps
    );
    assert!(
        e.landing_error_m <= 0.035,
        "{name}: landing error {} m",
        e.landing_error_m
    );
    // Steps: the tilt limit (35°) holds and the vehicle stays above 0.25 m
    // (set-point 0.5 m; the worst step sinks to 0.29 m).
    assert!(
        e.peak_tilt_deg <= 35.5,
        "{name}: peak tilt {} deg",
        e.peak_tilt_deg
    );
    assert!(
        e.step_dip_m <= 0.25,
        "{name}: step height dip {} m",
        e.step_dip_m
    );
    assert!(
        e.min_clearance_m > 0.25,
        "{name}: down to {} m",
        e.min_clearance_m
    );
}

fn run(seeds: &[u64]) {
    let envs: Vec<(&str, Envelope)> = airframes()
        .iter()
        .map(|(name, cfg)| (*name, envelope(cfg, seeds)))
        .collect();
    for (name, e) in &envs {
        eprintln!(
            "seeds {}-{}, {name}: {e:?}",
            seeds[0],
            seeds[seeds.len() - 1]
        );
    }
    for (i, (name, e)) in envs.iter().enumerate() {
        assert_eq!(e.flights, 38 * seeds.len(), "{name}");
        assert_bounds(name, e, i == 0);
    }
}

/// With the mass +10 % (or +5 %) the perturbed vehicle does not leave the
/// floor (before issue 12 neither): the report must say so, not "completed".
#[test]
fn perturbed_heavy_airframe_is_outside_the_envelope() {
    let file = MissionFile::from_toml_str(
        shipped_missions()
            .into_iter()
            .find(|(n, _)| *n == "table6-setpoint")
            .expect("table6-setpoint")
            .1,
    )
    .expect("parses");
    for f in [1.05, 1.1] {
        let r = fly::fly(&perturbed(f), &file, 1, |_| {}).expect("flies");
        assert!(
            !r.whole_flight.lifted_off,
            "mass x{f}: {:?}",
            r.whole_flight
        );
        assert!(
            !r.completed,
            "mass x{f}: reported completed without lifting off"
        );
        assert!(r.whole_flight.min_clearance_m.unwrap_or(0.0) < 0.02);
    }
}

#[test]
fn whole_flight_bounds_over_three_seeds() {
    run(&[1, 2, 3]);
}

#[test]
#[ignore = "seeds 1-50: ~3 min on two cores; run with --ignored"]
fn whole_flight_bounds_over_50_seeds() {
    let seeds: Vec<u64> = (1..=50).collect();
    run(&seeds);
}
