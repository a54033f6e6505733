//! Where the simulator serves its autopilot: the `[link]` table of the project's
//! configuration file.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// The simulator link's address. Instance N listens on TCP `tcp_port_base + N`
/// (PX4's convention for multi-vehicle SITL).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// IP address (v4 or v6 literal, no host names: the link's endpoints are
    /// `tcp:<ip>:<port>`) the simulator listens on and the autopilot connects to.
    /// Choice: "127.0.0.1" (loopback: nothing outside the machine can connect).
    pub tcp_host: String,
    /// TCP port of instance 0. Source: PX4's simulator port, 4560.
    pub tcp_port_base: u16,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            tcp_host: "127.0.0.1".to_string(),
            tcp_port_base: 4560,
        }
    }
}

impl LinkConfig {
    /// `"tcp:HOST:PORT"` with PORT = `tcp_port_base + instance` (saturating at
    /// 65535, so this never fails; the bind reports an unusable port). An IPv6
    /// host is bracketed.
    pub fn tcp_endpoint(&self, instance: u16) -> String {
        let port = self.tcp_port_base.saturating_add(instance);
        if self.tcp_host.contains(':') && !self.tcp_host.starts_with('[') {
            format!("tcp:[{}]:{port}", self.tcp_host)
        } else {
            format!("tcp:{}:{port}", self.tcp_host)
        }
    }

    /// Checks every key; the error names it (without the `link.` prefix, like
    /// [`crate::SimConfig::validate`]).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.tcp_host.trim().is_empty() {
            return Err(ConfigError::invalid("tcp_host", "must not be empty"));
        }
        if self.tcp_host.parse::<std::net::IpAddr>().is_err() {
            return Err(ConfigError::invalid(
                "tcp_host",
                format!("{:?} is not an IP address", self.tcp_host),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_offset_by_instance_and_saturate() {
        let l = LinkConfig::default();
        assert_eq!(l.tcp_endpoint(0), "tcp:127.0.0.1:4560");
        assert_eq!(l.tcp_endpoint(7), "tcp:127.0.0.1:4567");
        assert_eq!(l.tcp_endpoint(u16::MAX), "tcp:127.0.0.1:65535");
        let v6 = LinkConfig {
            tcp_host: "::1".into(),
            tcp_port_base: 5000,
        };
        assert_eq!(v6.tcp_endpoint(1), "tcp:[::1]:5001");
    }

    #[test]
    fn toml_defaults_unknown_keys_and_validation() {
        let l: LinkConfig = toml::from_str("").unwrap();
        assert_eq!(l, LinkConfig::default());
        let l: LinkConfig = toml::from_str("tcp_port_base = 14560").unwrap();
        assert_eq!(l.tcp_endpoint(0), "tcp:127.0.0.1:14560");
        let err = toml::from_str::<LinkConfig>("tcp_prot = 1").unwrap_err();
        assert!(err.to_string().contains("tcp_prot"), "{err}");
        let empty = LinkConfig {
            tcp_host: " ".into(),
            ..LinkConfig::default()
        };
        assert_eq!(
            empty.validate().unwrap_err().to_string(),
            "tcp_host: must not be empty"
        );
        LinkConfig::default().validate().unwrap();
        let name = LinkConfig {
            tcp_host: "localhost".into(),
            ..LinkConfig::default()
        };
        assert_eq!(
            name.validate().unwrap_err().to_string(),
            "tcp_host: \"localhost\" is not an IP address"
        );
        let v6 = LinkConfig {
            tcp_host: "::1".into(),
            ..LinkConfig::default()
        };
        v6.validate().unwrap();
    }
}
