//! Locking the autopilot's memory in RAM before the control loop starts, as
//! real-time flight software on Linux does (ArduPilot's Linux scheduler calls
//! `mlockall` at start-up).
//!
//! Why: a page the kernel pages out (its own reclaim, or a memory daemon such
//! as the DAMON `pageout` scheme running on this project's CI VMs, which
//! refaults file pages all the time) faults back in on its next use, inside
//! whatever tick touches it, and code paths a tick uses rarely (a
//! ground-station handler) are the cold ones. A precaution: the slow ticks
//! the flood test measured on these VMs turned out to be the host's (a
//! fixed-work probe beside the vehicle sees them at the same rate, with
//! the memory locked or not; `tests/flood.rs`), so locking is not shown to
//! change them here.
//!
//! Best effort: without the privilege or the RLIMIT_MEMLOCK to lock
//! everything, the vehicle flies anyway and says so once on stderr.
//! `MCL_FUTURE` is used only when the limit is unlimited: with a finite limit
//! a later allocation past it would fail, which is worse than a page fault.

/// What [`lock`] managed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Locked {
    /// Current and future pages (`MCL_CURRENT | MCL_FUTURE`).
    All,
    /// The pages mapped now (`MCL_CURRENT`): a finite RLIMIT_MEMLOCK.
    Current,
}

/// Locks the process's memory; the error is the reason, for a warning.
pub fn lock() -> Result<Locked, String> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes one rlimit through a valid pointer.
    let unlimited = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0
        && lim.rlim_cur == libc::RLIM_INFINITY;
    let (flags, what) = if unlimited {
        (libc::MCL_CURRENT | libc::MCL_FUTURE, Locked::All)
    } else {
        (libc::MCL_CURRENT, Locked::Current)
    };
    // SAFETY: mlockall takes flags only and changes no memory contents.
    if unsafe { libc::mlockall(flags) } == 0 {
        Ok(what)
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn locking_succeeds_or_says_why() {
        match super::lock() {
            Ok(_) => {}
            Err(why) => assert!(!why.is_empty()),
        }
        // SAFETY: undoes the lock for the rest of the test binary.
        unsafe { libc::munlockall() };
    }
}
