//! The autopilot's pure core: controllers (LARS, RGTC), estimator, and the
//! in-process closed loop that reproduces the paper's tables. The MAVLink shell
//! lives beside it in the binary.

pub mod analysis;
pub mod battery;
pub mod commander;
pub mod config;
pub mod control;
pub mod estimator;
pub mod flavour;
pub mod flight;
pub mod mission_files;
pub mod modes;
pub mod overrides;
pub mod params;
pub mod phase;
pub mod pilot;
pub mod profile;
pub mod sim;

/// `println!` that ignores a closed stdout (`autopilot repro | head`) instead of
/// panicking: output is best-effort, the exit code still tells the result.
#[macro_export]
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` with the same policy as [`out!`].
#[macro_export]
macro_rules! out_part {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

/// The process shell (MAVLink links, the ground-station side, the `sitl` child,
/// signals, logs). A library module so fuzz targets and benchmarks reach the
/// message handling; built only with the `shell` feature (the core stays free
/// of `mavlink`).
#[cfg(feature = "shell")]
pub mod shell;
