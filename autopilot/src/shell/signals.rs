//! SIGINT and SIGTERM set a flag the lockstep loop polls: the loop then stops
//! the simulator cleanly, flushes the logs and exits with 128 + signal.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// Which termination signal arrived (0 = none).
#[derive(Clone)]
pub struct Stop(Arc<AtomicUsize>);

impl Stop {
    /// Registers the handlers. Fails only if the OS refuses them.
    pub fn install() -> std::io::Result<Stop> {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register_usize(sig, Arc::clone(&flag), sig as usize)?;
        }
        Ok(Stop(flag))
    }

    /// The signal number if one arrived.
    pub fn requested(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}
