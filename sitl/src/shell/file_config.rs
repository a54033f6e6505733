//! The project's one TOML file as the simulator reads it: `[sim]` (SimConfig),
//! `[link]` (LinkConfig), and `[autopilot]` and `[gcs]` (the autopilot's, since
//! `autopilot::config::Config` has both: kept opaque, never interpreted here).
//! Any other top-level key, or an unknown key inside `[sim]` / `[link]`, is an
//! error that names the key.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sitl::{LinkConfig, SimConfig};

/// The whole file; every table optional (missing = defaults).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FileConfig {
    pub sim: SimConfig,
    pub link: LinkConfig,
    /// The autopilot's table, not interpreted here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub autopilot: Option<toml::Value>,
    /// The autopilot's ground-station table, not interpreted here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gcs: Option<toml::Value>,
}

impl FileConfig {
    /// Parses and validates; errors name the file and the dotted key.
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let cfg: FileConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        cfg.sim.validate().map_err(|e| format!("sim.{e}"))?;
        cfg.link.validate().map_err(|e| format!("link.{e}"))?;
        Ok(cfg)
    }

    /// Reads `path` (None: the defaults).
    pub fn load(path: Option<&Path>) -> Result<Self, String> {
        match path {
            None => Ok(Self::default()),
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| format!("cannot read {}: {e}", p.display()))?;
                Self::from_toml_str(&text).map_err(|e| format!("{}: {e}", p.display()))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_defaults_and_unknown_keys() {
        assert_eq!(
            FileConfig::from_toml_str("").unwrap(),
            FileConfig::default()
        );
        let c = FileConfig::from_toml_str(
            "[sim]\nphysics_rate_hz = 2000.0\n[link]\ntcp_port_base = 5000\n[autopilot]\nanything = { x = 1 }\n[gcs]\nudp_out = []\n",
        )
        .unwrap();
        assert_eq!(c.sim.physics_rate_hz, 2000.0);
        assert_eq!(c.link.tcp_endpoint(2), "tcp:127.0.0.1:5002");
        assert!(c.autopilot.is_some() && c.gcs.is_some());
        for (text, key) in [
            ("[sim]\nbogus_key = 1\n", "bogus_key"),
            ("[sim.sensors]\nimu_rate = 1.0\n", "imu_rate"),
            ("[link]\nport = 1\n", "port"),
            ("[mission]\nx = 1\n", "mission"),
            ("top = 1\n", "top"),
        ] {
            let err = FileConfig::from_toml_str(text).unwrap_err();
            assert!(err.contains(key), "{text:?}: {err}");
        }
        let err = FileConfig::from_toml_str("[sim]\nphysics_rate_hz = 3000.0\n").unwrap_err();
        assert!(err.starts_with("sim.physics_rate_hz"), "{err}");
        let err = FileConfig::from_toml_str("[link]\ntcp_host = \"\"\n").unwrap_err();
        assert_eq!(err, "link.tcp_host: must not be empty");
    }

    #[test]
    fn printed_defaults_parse_back() {
        let text = toml::to_string_pretty(&FileConfig::default()).unwrap();
        assert_eq!(
            FileConfig::from_toml_str(&text).unwrap(),
            FileConfig::default()
        );
    }
}
