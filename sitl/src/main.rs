//! `sitl`: the simulated vehicle as a process.
//!
//! This build offers the configuration commands; the MAVLink simulator link
//! (HIL_SENSOR / HIL_ACTUATOR_CONTROLS on TCP 4560, lockstep) is the next step
//! (docs/architecture.md). The closed loop already runs in-process through
//! `autopilot repro` and `autopilot fly-inprocess`.

use clap::{Parser, Subcommand};
use sitl::SimConfig;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sitl",
    version,
    about = "Simulated Quanser Qball: rigid body (5), actual model (28)-(29), actuators (27), seeded sensors"
)]
struct Cli {
    /// Simulator configuration (TOML, the `[sim]` table of the autopilot's file without the header).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate the configuration and optionally print it with every default.
    Config {
        #[arg(long)]
        print: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let cfg = match &cli.config {
        None => SimConfig::default(),
        Some(p) => match std::fs::read_to_string(p) {
            Err(e) => {
                eprintln!("error: cannot read {}: {e}", p.display());
                return ExitCode::from(2);
            }
            Ok(text) => match SimConfig::from_toml_str(&text) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {}: {e}", p.display());
                    return ExitCode::from(2);
                }
            },
        },
    };
    match cli.cmd {
        Cmd::Config { print } => {
            if print {
                match toml::to_string_pretty(&cfg) {
                    Ok(t) => print!("{t}"),
                    Err(e) => {
                        eprintln!("error: cannot print configuration: {e}");
                        return ExitCode::from(2);
                    }
                }
            } else {
                println!("configuration is valid");
            }
            ExitCode::SUCCESS
        }
    }
}
