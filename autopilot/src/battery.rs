//! A simulated battery for BATTERY_STATUS and SYS_STATUS: the ground station
//! expects one, and a mature SITL reports a draining pack rather than a constant.
//!
//! Model (choices, docs/mavlink.md "Battery"): the Qball-X4 carries two 3-cell
//! 2500 mAh lithium-polymer packs in parallel (Quanser's specification), so
//! 3S, 5000 mAh. Electrical power is momentum-theory rotor power over an
//! overall efficiency, P = Σ f_i^{3/2} / √(2ρA) / η, with 10-inch rotors
//! (A = π·0.127² m²), ρ = 1.225 kg/m³ and η = 0.35 (figure of merit × motor and
//! ESC efficiency), plus 5 W of avionics: about 190 W in hover, a 16-minute pack,
//! close to what small quadrotors of this mass achieve. Cell voltage falls
//! linearly from 4.2 V full to 3.5 V empty, less an internal-resistance drop.

/// Battery state, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    /// Capacity, A·h.
    pub capacity_ah: f64,
    /// Charge used, A·h.
    pub used_ah: f64,
    /// Energy used, J.
    pub used_j: f64,
    /// Present current, A.
    pub current_a: f64,
    /// Present terminal voltage, V.
    pub voltage_v: f64,
}

const CELLS: f64 = 3.0;
const CELL_FULL_V: f64 = 4.2;
const CELL_EMPTY_V: f64 = 3.5;
const INTERNAL_OHM: f64 = 0.02;
const AVIONICS_W: f64 = 5.0;
const ROTOR_AREA_M2: f64 = std::f64::consts::PI * 0.127 * 0.127;
const AIR_DENSITY_KGPM3: f64 = 1.225;
const EFFICIENCY: f64 = 0.35;

impl Default for Battery {
    fn default() -> Self {
        Self {
            capacity_ah: 5.0,
            used_ah: 0.0,
            used_j: 0.0,
            current_a: 0.0,
            voltage_v: CELLS * CELL_FULL_V,
        }
    }
}

impl Battery {
    /// Remaining charge, 0-1.
    pub fn remaining(&self) -> f64 {
        (1.0 - self.used_ah / self.capacity_ah).clamp(0.0, 1.0)
    }

    /// Electrical power drawn for rotor thrusts `forces_n`, W.
    pub fn power_w(forces_n: &[f64; 4]) -> f64 {
        let k = 1.0 / ((2.0 * AIR_DENSITY_KGPM3 * ROTOR_AREA_M2).sqrt() * EFFICIENCY);
        AVIONICS_W
            + forces_n
                .iter()
                .map(|f| f.max(0.0).powf(1.5) * k)
                .sum::<f64>()
    }

    /// Advance by `dt_s` drawing the power of `forces_n`.
    pub fn step(&mut self, dt_s: f64, forces_n: &[f64; 4]) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let open_v = CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.remaining());
        let p = Self::power_w(forces_n);
        // Terminal voltage V = V_oc − I·R with I = P / V: the larger root.
        let disc = (open_v * open_v - 4.0 * INTERNAL_OHM * p).max(0.0);
        let v = 0.5 * (open_v + disc.sqrt());
        let i = if v > 0.0 { p / v } else { 0.0 };
        self.voltage_v = v;
        self.current_a = i;
        self.used_ah += i * dt_s / 3600.0;
        self.used_j += p * dt_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_drains_a_pack_in_minutes() {
        // Hover of the nominal 1.4 kg vehicle: four rotors at m g / 4.
        let f = 1.4 * 9.81 / 4.0;
        let p = Battery::power_w(&[f; 4]);
        assert!((150.0..250.0).contains(&p), "hover power {p} W");
        let mut b = Battery::default();
        let mut t = 0.0;
        while b.remaining() > 0.0 && t < 3600.0 {
            b.step(0.1, &[f; 4]);
            t += 0.1;
        }
        assert!((600.0..1200.0).contains(&t), "endurance {t} s");
        assert!(b.voltage_v < CELLS * CELL_EMPTY_V + 0.01);
    }

    #[test]
    fn idle_draws_avionics_only() {
        let mut b = Battery::default();
        b.step(1.0, &[0.0; 4]);
        assert!((b.current_a * b.voltage_v - AVIONICS_W).abs() < 1e-9);
        assert!((b.voltage_v - 12.6).abs() < 0.01);
    }
}
