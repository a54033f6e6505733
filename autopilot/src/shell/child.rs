//! The `sitl` child process: spawned from the same build, watched, and never
//! left behind (a guard waits for it, then kills it, when dropped).

use super::{ShellError, Speed};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// What the child needs to know.
pub struct SitlArgs<'a> {
    pub instance: u16,
    pub config: Option<&'a Path>,
    pub seed: u64,
    pub speed: Speed,
    pub listen: String,
    pub log_dir: &'a Path,
    pub start: (f64, f64, f64),
    /// Ask for the f32 truth position (the browser view, docs/view.md).
    pub precise_truth: bool,
}

/// A running `sitl`; dropping it reaps (or kills) the process.
pub struct SitlChild {
    child: Option<Child>,
}

/// The `sitl` binary next to this executable.
pub fn sitl_path() -> Result<PathBuf, ShellError> {
    let exe = std::env::current_exe()
        .map_err(|e| ShellError::Setup(format!("cannot locate this executable: {e}")))?;
    let dir = exe
        .parent()
        .ok_or_else(|| ShellError::Setup("executable has no directory".into()))?;
    let path = dir.join("sitl");
    if path.is_file() {
        Ok(path)
    } else {
        Err(ShellError::Setup(format!(
            "sitl binary not found at {} (build it: cargo build --release -p sitl)",
            path.display()
        )))
    }
}

impl SitlChild {
    pub fn spawn(args: &SitlArgs) -> Result<SitlChild, ShellError> {
        let mut cmd = Command::new(sitl_path()?);
        cmd.arg("--instance")
            .arg(args.instance.to_string())
            .arg("--seed")
            .arg(args.seed.to_string())
            .arg("--speed")
            .arg(args.speed.to_string())
            .arg("--listen")
            .arg(&args.listen)
            .arg("--log-dir")
            .arg(args.log_dir)
            .arg("--start")
            .arg(format!(
                "{},{},{}",
                args.start.0, args.start.1, args.start.2
            ))
            .arg("--parent-pid")
            .arg(std::process::id().to_string())
            .arg("--quiet")
            .stdin(Stdio::null());
        if let Some(c) = args.config {
            cmd.arg("--config").arg(c);
        }
        if args.precise_truth {
            cmd.arg("--precise-truth");
        }
        let child = cmd
            .spawn()
            .map_err(|e| ShellError::Setup(format!("cannot start sitl: {e}")))?;
        Ok(SitlChild { child: Some(child) })
    }

    /// The child's process id while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|c| c.id())
    }

    /// The exit status if the child has exited.
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Waits up to `timeout` for the child to exit; kills it after that.
    pub fn finish(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        let deadline = Instant::now() + timeout;
        loop {
            match child.try_wait() {
                Ok(Some(status)) => return Some(status),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                _ => {
                    let _ = child.kill();
                    return child.wait().ok();
                }
            }
        }
    }
}

impl Drop for SitlChild {
    fn drop(&mut self) {
        self.finish(Duration::from_secs(1));
    }
}

/// A short description of how a child ended, for error messages.
pub fn describe(status: Option<ExitStatus>) -> String {
    use std::os::unix::process::ExitStatusExt;
    match status {
        None => String::new(),
        Some(s) => match (s.code(), s.signal()) {
            (Some(c), _) => format!(" (sitl exited with code {c})"),
            (None, Some(sig)) => format!(" (sitl killed by signal {sig})"),
            _ => " (sitl ended)".to_string(),
        },
    }
}
