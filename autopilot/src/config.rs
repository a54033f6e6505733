//! The one typed configuration tree: the simulated vehicle (`sim`, owned by the
//! `sitl` crate) and the autopilot (`autopilot`). Defaults are the paper's values;
//! unknown keys are errors; `validate` names the offending key.

use crate::control::{ControllerKind, LarsConfig, RgtcConfig, ShapingConfig};
use crate::estimator::EstimatorConfig;
use qball::Airframe;
use serde::{Deserialize, Serialize};

/// Everything the autopilot itself is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// Control loop rate, Hz. Choice: 500 Hz, the gyro's rate: the inner ξ loops
    /// keep most of their continuous phase margin (docs/margins.md); the lab ran
    /// everything at 100 Hz, which `autopilot repro --lab-rates` reproduces.
    pub control_rate_hz: f64,
    /// Which controller flies.
    pub controller: ControllerKind,
    /// LARS gains (Table 1) and limits.
    pub lars: LarsConfig,
    /// RGTC parameters (Table 2) and limits.
    pub rgtc: RgtcConfig,
    /// Set-point shaping between the commander and either controller (issue 12).
    pub shaping: ShapingConfig,
    /// State estimator.
    pub estimator: EstimatorConfig,
    /// The model the controllers believe: nominal (26).
    pub airframe: Airframe,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            control_rate_hz: 500.0,
            controller: ControllerKind::Lars,
            lars: LarsConfig::default(),
            rgtc: RgtcConfig::default(),
            shaping: ShapingConfig::default(),
            estimator: EstimatorConfig::default(),
            airframe: Airframe::default(),
        }
    }
}

impl AutopilotConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.control_rate_hz.is_finite()
            && self.control_rate_hz >= 10.0
            && self.control_rate_hz <= 10_000.0)
        {
            return Err(format!(
                "autopilot.control_rate_hz: must be in [10, 10000] (got {})",
                self.control_rate_hz
            ));
        }
        self.lars.validate().map_err(|e| format!("autopilot.{e}"))?;
        self.rgtc.validate().map_err(|e| format!("autopilot.{e}"))?;
        self.shaping
            .validate()
            .map_err(|e| format!("autopilot.{e}"))?;
        self.estimator
            .validate()
            .map_err(|e| format!("autopilot.{e}"))?;
        self.airframe
            .validate()
            .map_err(|e| format!("autopilot.airframe.{e}"))?;
        // Each ceiling must lift the vehicle: a thrust limit below the weight
        // passes the per-field range checks but cannot hover (fuzz finding F4,
        // docs/fuzzing.md). Level flight is the least it must manage.
        let weight_n = self.airframe.mass_kg * qball::GRAVITY_MPS2;
        let full_n = 4.0 * self.airframe.rotor_max_n;
        for (key, frac) in [
            ("lars", self.lars.thrust_max_frac),
            ("rgtc", self.rgtc.thrust_max_frac),
        ] {
            if frac * full_n <= weight_n {
                return Err(format!(
                    "autopilot.{key}.thrust_max_frac: {:.1} N not above the weight {weight_n:.1} N (need > {:.3})",
                    frac * full_n,
                    weight_n / full_n
                ));
            }
        }
        Ok(())
    }
}

/// Ground-station links (PX4 SITL's conventions; docs/mavlink.md "Links").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GcsConfig {
    /// UDP peers that receive telemetry, "host:port" (each link also answers
    /// whoever sends to it). Default: QGroundControl's 127.0.0.1:14550.
    pub udp_out: Vec<String>,
    /// The API link for MAVSDK and other off-board programs, "host:port"; the
    /// port is offset by the instance number. Default 127.0.0.1:14540.
    pub api_udp_out: String,
    /// TCP server port for tools that connect (MAVProxy `--master=tcp:`),
    /// offset by 10 × instance. Default 5760 (ArduPilot's and PX4's).
    pub tcp_port_base: u16,
    /// Parameter file that PREFLIGHT_STORAGE writes and the start reads.
    /// Default "params.txt" in the log root.
    pub param_file: Option<String>,
    /// Geodetic origin of the world frame (GLOBAL_POSITION_INT, HOME_POSITION,
    /// global mission frames). Default: the paper's lab (approximate).
    pub origin: qball::geo::GeoOrigin,
    /// Which autopilot the vehicle presents itself as: "px4" (default) or
    /// "ardupilot" (ArduCopter's HEARTBEAT, mode numbers, take-off and mission
    /// conventions, for MAVProxy and Mission Planner; docs/mavlink.md
    /// "Flavours"). The CLI's `--flavour` overrides it.
    pub flavour: crate::flavour::Flavour,
}

impl Default for GcsConfig {
    fn default() -> Self {
        Self {
            udp_out: vec!["127.0.0.1:14550".to_string()],
            api_udp_out: "127.0.0.1:14540".to_string(),
            tcp_port_base: 5760,
            param_file: None,
            origin: qball::geo::GeoOrigin::default(),
            flavour: crate::flavour::Flavour::Px4,
        }
    }
}

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Which defaults the vehicle starts with: "lab" (default) or "px4-sitl"
    /// (`autopilot::profile`; CLI `--profile` overrides).
    pub profile: crate::profile::Profile,
    /// The simulated vehicle: plant, actual model, actuators, sensors.
    pub sim: sitl::SimConfig,
    /// The autopilot.
    pub autopilot: AutopilotConfig,
    /// The simulator link (TCP port base; read by both processes).
    pub link: sitl::LinkConfig,
    /// Ground-station links.
    pub gcs: GcsConfig,
}

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Parse(String),
    #[error("{0}")]
    Invalid(String),
}

impl Config {
    /// Selects `profile`: its home (PX4_HOME_* from `env` for `px4-sitl`,
    /// errors naming the variable) and the behaviour the profile selects.
    pub fn apply_profile(
        &mut self,
        profile: crate::profile::Profile,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<(), String> {
        if let Some(home) = profile.home(env)? {
            self.gcs.origin = home;
        }
        self.profile = profile;
        Ok(())
    }

    /// Parses and validates a TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads, parses and validates a file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            ConfigError::Parse(m) => ConfigError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sim
            .validate()
            .map_err(|e| ConfigError::Invalid(format!("sim.{e}")))?;
        self.autopilot.validate().map_err(ConfigError::Invalid)?;
        self.link
            .validate()
            .map_err(|e| ConfigError::Invalid(format!("link.{e}")))?;
        if self
            .gcs
            .api_udp_out
            .parse::<std::net::SocketAddr>()
            .is_err()
        {
            return Err(ConfigError::Invalid(format!(
                "gcs.api_udp_out: '{}' is not host:port",
                self.gcs.api_udp_out
            )));
        }
        let o = &self.gcs.origin;
        if !(o.lat_deg.abs() <= 89.0 && o.lon_deg.abs() <= 180.0 && o.alt_m.abs() <= 10_000.0) {
            return Err(ConfigError::Invalid(format!(
                "gcs.origin: latitude within ±89°, longitude ±180°, altitude ±10 km (got {}, {}, {})",
                o.lat_deg, o.lon_deg, o.alt_m
            )));
        }
        for (i, p) in self.gcs.udp_out.iter().enumerate() {
            if p.parse::<std::net::SocketAddr>().is_err() {
                return Err(ConfigError::Invalid(format!(
                    "gcs.udp_out[{i}]: '{p}' is not host:port"
                )));
            }
        }
        Ok(())
    }

    /// The effective configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self)
            .unwrap_or_else(|e| format!("# cannot print configuration: {e}\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_set_home_and_round_trip() {
        use crate::profile::{Profile, PX4_HOME};
        let mut cfg = Config::default();
        cfg.apply_profile(Profile::Lab, |_| None).unwrap();
        assert_eq!(cfg, Config::default(), "the lab changes nothing");
        cfg.apply_profile(Profile::Px4Sitl, |_| None).unwrap();
        assert_eq!(cfg.gcs.origin, PX4_HOME);
        assert_eq!(cfg.profile, Profile::Px4Sitl);
        assert!(cfg.validate().is_ok());
        let back = Config::from_toml_str(&cfg.to_toml()).unwrap();
        assert_eq!(back.profile, Profile::Px4Sitl);
        let bad = |k: &str| (k == "PX4_HOME_LON").then(|| "east".to_string());
        let mut c2 = Config::default();
        assert!(c2
            .apply_profile(Profile::Px4Sitl, bad)
            .unwrap_err()
            .contains("PX4_HOME_LON"));
        assert_eq!(c2, Config::default(), "a refused profile changes nothing");
    }

    #[test]
    fn defaults_round_trip_through_toml() {
        let cfg = Config::default();
        let back = Config::from_toml_str(&cfg.to_toml()).unwrap();
        assert_eq!(back, cfg);
    }

    #[test]
    fn errors_name_the_key() {
        let e = Config::from_toml_str("[autopilot]\ncontrol_rat_hz = 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("control_rat_hz"), "{e}");
        let e = Config::from_toml_str("[autopilot.lars.x]\nk1 = -1.0\nk2 = 1.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("autopilot.lars.x"), "{e}");
        let e = Config::from_toml_str("[autopilot]\ncontrol_rate_hz = \"fast\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("control_rate_hz"), "{e}");
    }
}
