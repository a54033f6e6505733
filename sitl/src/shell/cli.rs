//! Command line: `sitl [serve options]` (serve, the default) and `sitl config`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use super::file_config::FileConfig;
use super::serve::{self, exit::USAGE as EXIT_USAGE, ServeOptions, Speed};

#[derive(Parser)]
#[command(
    name = "sitl",
    version,
    about = "Simulated Quanser Qball served to an autopilot over MAVLink 2 in lockstep (PX4 HIL: HIL_SENSOR, ODOMETRY, HIL_STATE_QUATERNION out; HIL_ACTUATOR_CONTROLS in)"
)]
struct Cli {
    /// The project's configuration file (TOML: [sim], [link], [autopilot]).
    /// Without it: the defaults.
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(flatten)]
    serve: ServeArgs,
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Args)]
struct ServeArgs {
    /// Instance number: listens on TCP link.tcp_port_base + N.
    #[arg(long, default_value_t = 0, value_name = "N")]
    instance: u16,
    /// Seed of the sensor noise and gusts (plant: S, sensors: S ^ 0x5eed_5e45_0000_0001).
    #[arg(long, default_value_t = 1, value_name = "S")]
    seed: u64,
    /// Pacing: `max` (as fast as the autopilot answers) or N > 0 (at most N× real time).
    #[arg(long, default_value = "max", value_parser = parse_speed, value_name = "1|N|max")]
    speed: Speed,
    /// Endpoint to listen on, `tcp:HOST:PORT` or `unix:/path` (default: from [link] and --instance).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Option<String>,
    /// Write DIR/truth.csv (the true state, one row per step).
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// Start at rest on the floor at (X, Y, 0) m with heading YAW rad.
    #[arg(long, value_parser = parse_start, allow_hyphen_values = true, value_name = "X,Y,YAW")]
    start: Option<[f64; 3]>,
    /// Exit (code 4) as soon as our parent process is no longer PID.
    #[arg(long, value_name = "PID")]
    parent_pid: Option<u32>,
    /// No listening or statistics lines (warnings and errors still print).
    #[arg(long)]
    quiet: bool,
    /// Also send the true position as f32 LOCAL_POSITION_NED each step (the
    /// autopilot's `--view` asks for it: HIL_STATE_QUATERNION carries ~1 cm).
    #[arg(long)]
    precise_truth: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate the configuration and optionally print it ([sim] and [link]) with every default.
    Config {
        #[arg(long)]
        print: bool,
    },
}

fn parse_speed(s: &str) -> Result<Speed, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(Speed::Factor(x)),
        _ => Err(format!("expected `max` or a number > 0, got `{s}`")),
    }
}

fn parse_start(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,YAW, got `{s}`"));
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{p}` is not a finite number (in X,Y,YAW `{s}`)"))?;
    }
    Ok(out)
}

/// Parses the command line and runs it.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let cfg = match FileConfig::load(cli.config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("sitl: error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    match cli.cmd {
        Some(Cmd::Config { print }) => {
            if print {
                match cfg.to_toml_pretty() {
                    Ok(t) => print!("{t}"),
                    Err(e) => {
                        eprintln!("sitl: error: cannot print configuration: {e}");
                        return ExitCode::from(EXIT_USAGE);
                    }
                }
            } else {
                println!("configuration is valid");
            }
            ExitCode::SUCCESS
        }
        None => {
            let a = cli.serve;
            let listen = a
                .listen
                .unwrap_or_else(|| cfg.link.tcp_endpoint(a.instance));
            let [x, y, yaw] = a.start.unwrap_or([0.0; 3]);
            let opts = ServeOptions {
                instance: a.instance,
                seed: a.seed,
                speed: a.speed,
                listen,
                log_dir: a.log_dir,
                start_xy_yaw: [x, y, yaw],
                parent_pid: a.parent_pid,
                quiet: a.quiet,
                precise_truth: a.precise_truth,
            };
            ExitCode::from(serve::serve(&cfg.sim, &opts))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_and_start_parse() {
        assert_eq!(parse_speed("max"), Ok(Speed::Max));
        assert_eq!(parse_speed("1"), Ok(Speed::Factor(1.0)));
        assert_eq!(parse_speed("2.5"), Ok(Speed::Factor(2.5)));
        assert!(parse_speed("0").is_err() && parse_speed("-1").is_err());
        assert!(parse_speed("inf").is_err() && parse_speed("fast").is_err());
        assert_eq!(parse_start("1,-2,0.5"), Ok([1.0, -2.0, 0.5]));
        assert_eq!(parse_start(" -1 , 2 , 3 "), Ok([-1.0, 2.0, 3.0]));
        assert!(parse_start("1,2").is_err() && parse_start("1,2,nan").is_err());
    }

    #[test]
    fn command_line_shapes() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
        let c = Cli::try_parse_from(["sitl", "--instance", "3", "--start", "-1,2,0", "--quiet"])
            .unwrap();
        assert!(c.cmd.is_none());
        assert_eq!(c.serve.instance, 3);
        assert_eq!(c.serve.start, Some([-1.0, 2.0, 0.0]));
        let c = Cli::try_parse_from(["sitl", "config", "--print", "--config", "x.toml"]).unwrap();
        assert!(matches!(c.cmd, Some(Cmd::Config { print: true })));
        assert_eq!(c.config, Some(PathBuf::from("x.toml")));
    }
}
