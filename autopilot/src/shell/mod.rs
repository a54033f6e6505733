//! The imperative shell of the `autopilot` process: the simulator link in
//! lockstep, the `sitl` child process, signals, logs and the ground-station
//! heartbeat. Everything here is I/O around the pure core in the library.

pub mod bench;
pub mod child;
pub mod gcs;
pub mod lockstep;
pub mod logs;
pub mod memlock;
pub mod reference;
pub mod serve;
pub mod session;
pub mod signals;
pub mod view;

/// How a flight through the two processes may fail (each maps to an exit code).
#[derive(Debug, thiserror::Error)]
pub enum ShellError {
    #[error("{0}")]
    Setup(String),
    #[error("simulator link closed at t = {t_s:.3} s{detail}")]
    SimClosed { t_s: f64, detail: String },
    #[error("simulator link: {0}")]
    Io(#[from] std::io::Error),
}

impl ShellError {
    /// Process exit code: 2 bad setup, 3 the simulator went away, 4 other I/O.
    pub fn exit_code(&self) -> u8 {
        match self {
            ShellError::Setup(_) => 2,
            ShellError::SimClosed { .. } => 3,
            ShellError::Io(_) => 4,
        }
    }
}

/// Simulation speed: paced at a factor of real time, or as fast as possible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    Max,
    Factor(f64),
}

impl std::str::FromStr for Speed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Speed::Max);
        }
        match s.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 => Ok(Speed::Factor(f)),
            _ => Err(format!(
                "speed must be 'max' or a positive number (got '{s}')"
            )),
        }
    }
}

impl std::fmt::Display for Speed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Speed::Max => f.write_str("max"),
            Speed::Factor(x) => write!(f, "{x}"),
        }
    }
}
