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

    /// The effective configuration as TOML with every default (`sitl config
    /// --print`). The optional fault keys, which TOML cannot show when absent,
    /// appear as comments at the end of `[sim.faults]` (uncommented, they parse).
    pub fn to_toml_pretty(&self) -> Result<String, String> {
        let text = toml::to_string_pretty(self).map_err(|e| e.to_string())?;
        let f = &self.sim.faults;
        let mut notes = Vec::new();
        if f.mocap_dropout_start_s.is_none() {
            notes.push("# mocap_dropout_start_s = 10.0  # s; absent: no mocap dropout".to_string());
        }
        if f.weak_rotor.is_none() {
            notes.push(
                "# weak_rotor = { index = 1, factor = 0.5, start_s = 0.0 }  # rotor 1-4 (qball::mixer), force × factor from start_s; absent: all healthy"
                    .to_string(),
            );
        }
        if notes.is_empty() {
            return Ok(text);
        }
        // After the last key line of [sim.faults] (before its sub-table or the
        // blank line ahead of the next table).
        let mut out = String::with_capacity(text.len() + 256);
        let mut in_faults = false;
        let mut done = false;
        for line in text.lines() {
            let header = line.starts_with('[');
            if in_faults && !done && (header || line.trim().is_empty()) {
                for n in &notes {
                    out.push_str(n);
                    out.push('\n');
                }
                done = true;
            }
            if header {
                in_faults = line.trim() == "[sim.faults]";
            }
            out.push_str(line);
            out.push('\n');
        }
        if in_faults && !done {
            for n in &notes {
                out.push_str(n);
                out.push('\n');
            }
        }
        Ok(out)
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
        let text = FileConfig::default().to_toml_pretty().unwrap();
        assert_eq!(
            FileConfig::from_toml_str(&text).unwrap(),
            FileConfig::default()
        );
        // The fault table with its defaults, and the optional keys as comments
        // that parse once uncommented.
        for line in [
            "[sim.faults]",
            "mocap_dropout_duration_s = inf",
            "mocap_latency_s = 0.0",
            "mocap_loss_prob = 0.0",
            "truth_loss_prob = 0.0",
            "# mocap_dropout_start_s = 10.0",
            "# weak_rotor = { index = 1, factor = 0.5, start_s = 0.0 }",
        ] {
            assert!(text.contains(line), "{line:?} missing from\n{text}");
        }
        let uncommented = text
            .replace("# mocap_dropout_start_s", "mocap_dropout_start_s")
            .replace("# weak_rotor", "weak_rotor");
        let c = FileConfig::from_toml_str(&uncommented).unwrap();
        assert_eq!(c.sim.faults.mocap_dropout_start_s, Some(10.0));
        let w = c.sim.faults.weak_rotor.unwrap();
        assert_eq!((w.index, w.factor, w.start_s), (1, 0.5, 0.0));
    }

    #[test]
    fn fault_keys_parse_print_and_name_errors() {
        let c = FileConfig::from_toml_str(
            "[sim.faults]\nmocap_dropout_start_s = 5.0\nmocap_dropout_duration_s = 2.0\nmocap_latency_s = 0.02\nmocap_loss_prob = 0.1\ntruth_loss_prob = 0.5\n[sim.faults.weak_rotor]\nindex = 3\nfactor = 0.7\n",
        )
        .unwrap();
        let f = &c.sim.faults;
        assert_eq!(f.mocap_dropout_start_s, Some(5.0));
        assert_eq!(f.mocap_dropout_duration_s, 2.0);
        assert_eq!(
            (f.mocap_latency_s, f.mocap_loss_prob, f.truth_loss_prob),
            (0.02, 0.1, 0.5)
        );
        let w = f.weak_rotor.unwrap();
        assert_eq!(
            (w.index, w.factor, w.start_s),
            (3, 0.7, 0.0),
            "start_s defaults to 0"
        );
        // Printed with everything set: no comments needed, parses back.
        let text = c.to_toml_pretty().unwrap();
        assert!(
            !text.contains("# weak_rotor") && text.contains("[sim.faults.weak_rotor]"),
            "{text}"
        );
        assert_eq!(FileConfig::from_toml_str(&text).unwrap(), c);

        let err = FileConfig::from_toml_str("[sim.faults.weak_rotor]\nindex = 1\nfactor = 2.0\n")
            .unwrap_err();
        assert_eq!(
            err,
            "sim.faults.weak_rotor.factor: must be in [0, 1] (got 2)"
        );
        let err = FileConfig::from_toml_str("[sim.faults]\nmocap_loss_prob = 1.5\n").unwrap_err();
        assert_eq!(
            err,
            "sim.faults.mocap_loss_prob: must be in [0, 1] (got 1.5)"
        );
        for (text, key) in [
            ("[sim.faults]\nimu_loss_prob = 0.1\n", "imu_loss_prob"),
            (
                "[sim.faults.weak_rotor]\nindex = 1\nfactor = 0.5\nstart = 1.0\n",
                "start",
            ),
            ("[sim.faults.weak_rotor]\nindex = 1\n", "factor"),
        ] {
            let err = FileConfig::from_toml_str(text).unwrap_err();
            assert!(err.contains(key), "{text:?}: {err}");
        }
    }
}
