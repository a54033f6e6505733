//! Where a link lives: `tcp:<ip>:<port>` or `unix:<path>`.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;

/// Where a link lives: `tcp:127.0.0.1:4560` or `unix:/tmp/qball.sock`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Endpoint {
    Tcp(SocketAddr),
    Unix(PathBuf),
}

/// Why an endpoint string did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EndpointParseError {
    #[error("endpoint {0:?}: expected \"tcp:<ip>:<port>\" or \"unix:<path>\"")]
    Scheme(String),
    #[error("endpoint {input:?}: {addr:?} is not an <ip>:<port> socket address ({reason})")]
    TcpAddr {
        input: String,
        addr: String,
        reason: String,
    },
    #[error("endpoint {0:?}: empty unix socket path")]
    EmptyPath(String),
}

impl FromStr for Endpoint {
    type Err = EndpointParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Some(addr) = s.strip_prefix("tcp:") {
            addr.parse::<SocketAddr>()
                .map(Endpoint::Tcp)
                .map_err(|e| EndpointParseError::TcpAddr {
                    input: s.to_owned(),
                    addr: addr.to_owned(),
                    reason: e.to_string(),
                })
        } else if let Some(path) = s.strip_prefix("unix:") {
            if path.is_empty() {
                Err(EndpointParseError::EmptyPath(s.to_owned()))
            } else {
                Ok(Endpoint::Unix(PathBuf::from(path)))
            }
        } else {
            Err(EndpointParseError::Scheme(s.to_owned()))
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Tcp(a) => write!(f, "tcp:{a}"),
            Endpoint::Unix(p) => write!(f, "unix:{}", p.display()),
        }
    }
}
