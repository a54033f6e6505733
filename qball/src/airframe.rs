//! Nominal airframe parameters: what the controller believes, from (26) and the
//! Qball-X4 documentation where the paper is silent.

use serde::{Deserialize, Serialize};

/// The nominal Qball-X4 airframe. Every default comes from the paper's (26) or
/// is marked as a choice where the paper gives no value (see `docs/model.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Airframe {
    /// Total mass m, kg. Source: (26b), 1.4 kg.
    pub mass_kg: f64,
    /// Principal inertia J = diag(J_p, J_r, J_y), kg·m². Source: (26a), 0.03 each.
    pub inertia_kgm2: [f64; 3],
    /// Distance L from the centre of mass to each rotor axis, m.
    /// Choice: 0.2 m, the Qball-X4 value used in its literature; the paper gives none.
    pub arm_m: f64,
    /// Yaw reaction torque per newton of thrust K_τ, m (N·m per N).
    /// Choice: 0.0333 m, the Qball-X4 ratio K_y/K = 4 N·m / 120 N; the paper gives none.
    pub yaw_coeff_m: f64,
    /// Largest force one rotor can produce, N.
    /// Choice: 6 N (Qball-X4 thrust gain 120 N × full PWM 0.05): thrust-to-weight 1.75.
    pub rotor_max_n: f64,
}

impl Default for Airframe {
    fn default() -> Self {
        Self {
            mass_kg: 1.4,
            inertia_kgm2: [0.03, 0.03, 0.03],
            arm_m: 0.2,
            yaw_coeff_m: 0.0333,
            rotor_max_n: 6.0,
        }
    }
}

/// Why an airframe is not physical.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AirframeError {
    #[error("{key} must be finite and > 0 (got {value})")]
    NotPositive { key: &'static str, value: f64 },
}

impl Airframe {
    /// Checks every field is finite and positive; names the first bad key.
    pub fn validate(&self) -> Result<(), AirframeError> {
        let fields = [
            ("mass_kg", self.mass_kg),
            ("inertia_kgm2[0]", self.inertia_kgm2[0]),
            ("inertia_kgm2[1]", self.inertia_kgm2[1]),
            ("inertia_kgm2[2]", self.inertia_kgm2[2]),
            ("arm_m", self.arm_m),
            ("yaw_coeff_m", self.yaw_coeff_m),
            ("rotor_max_n", self.rotor_max_n),
        ];
        for (key, value) in fields {
            if !(value.is_finite() && value > 0.0) {
                return Err(AirframeError::NotPositive { key, value });
            }
        }
        Ok(())
    }

    /// Rotor force at hover for the nominal mass, N.
    pub fn hover_rotor_force_n(&self) -> f64 {
        self.mass_kg * crate::GRAVITY_MPS2 / 4.0
    }
}
