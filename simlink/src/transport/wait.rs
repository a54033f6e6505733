//! How a lockstep read waits for its peer at `--speed max`: spin, then yield,
//! then block, with a spin budget that adapts to whether spinning pays.
//!
//! Why: in lockstep each step is one round trip. On this class of VM a sleeping
//! process takes ~30-40 µs to be woken, several times the work of a step, so a
//! process alone on its core should spin. But a spinner that holds a core its
//! descheduled peer needs only delays the reply it waits for: two flights on two
//! cores with a fixed 200 µs spin ran at 1.4× real time each instead of ~90×.
//! So the wait (1) yields the core between attempts once a short pure spin has
//! not seen the reply, letting a runnable peer on the same core run, and (2)
//! shrinks its budget after each read that had to block anyway and probes the
//! full budget now and then to find out when spinning pays again.
//!
//! Attempts are counted, never timed, so the lockstep path reads no clock.

/// The spin budget both lockstep ends use at `--speed max` (a step's round
/// trip is ~10-20 µs alone): past it a read blocks.
pub const LOCKSTEP_SPIN: std::time::Duration = std::time::Duration::from_micros(200);

/// Attempts spun with only a CPU hint before yielding starts: covers a solo
/// round trip (~10-20 µs here at ~0.2-0.5 µs per nonblocking read).
pub(super) const PURE_SPIN: u32 = 64;
/// The budget never drops below this many attempts.
pub(super) const MIN_BUDGET: u32 = 16;
/// Every this many reads a shrunken budget is probed at its maximum.
pub(super) const PROBE_EVERY: u32 = 32;

/// Counters of the waits of one link (all zero with blocking reads).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WaitStats {
    /// Reads that found data while spinning or yielding.
    pub spun: u64,
    /// Reads that ran out of budget and blocked.
    pub blocked: u64,
    /// Yields to the scheduler during the waits.
    pub yields: u64,
}

/// What to do before the next attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Step {
    Spin,
    Yield,
    Block,
}

/// The adaptive spin policy of one link; pure (no syscalls), so it is tested
/// on its own and the link does the reads.
#[derive(Debug, Clone, Copy)]
pub(super) struct SpinWait {
    max: u32,
    budget: u32,
    reads: u32,
    /// Attempts made in the current read, and this read's budget.
    attempt: u32,
    this_budget: u32,
    pub(super) stats: WaitStats,
}

impl SpinWait {
    /// A policy spinning at most `max_attempts` attempts per read.
    pub(super) fn new(max_attempts: u32) -> Self {
        let max = max_attempts.max(MIN_BUDGET);
        SpinWait {
            max,
            budget: max,
            reads: 0,
            attempt: 0,
            this_budget: max,
            stats: WaitStats::default(),
        }
    }

    /// Starts a read.
    pub(super) fn begin(&mut self) {
        self.reads = self.reads.wrapping_add(1);
        self.attempt = 0;
        self.this_budget = if self.reads.is_multiple_of(PROBE_EVERY) {
            self.max
        } else {
            self.budget
        };
    }

    /// An attempt found nothing: what to do next.
    pub(super) fn empty(&mut self) -> Step {
        self.attempt += 1;
        if self.attempt >= self.this_budget {
            self.stats.blocked += 1;
            self.budget = (self.budget / 4).max(MIN_BUDGET);
            Step::Block
        } else if self.attempt < PURE_SPIN {
            Step::Spin
        } else {
            self.stats.yields += 1;
            Step::Yield
        }
    }

    /// An attempt (before blocking) found data.
    pub(super) fn found(&mut self) {
        self.stats.spun += 1;
        // Spinning paid: grow back quickly, up to what this read needed twice over.
        let needed = self.attempt.saturating_mul(2).max(MIN_BUDGET);
        self.budget = self.budget.saturating_mul(2).max(needed).min(self.max);
    }

    #[cfg(test)]
    pub(super) fn budget(&self) -> u32 {
        self.budget
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs one read whose data arrives after `after` empty attempts (None: never
    /// within the budget); returns the steps taken.
    fn read(w: &mut SpinWait, after: Option<u32>) -> Vec<Step> {
        w.begin();
        let mut steps = Vec::new();
        let mut n = 0;
        loop {
            if Some(n) == after {
                w.found();
                return steps;
            }
            let s = w.empty();
            steps.push(s);
            if s == Step::Block {
                return steps;
            }
            n += 1;
        }
    }

    #[test]
    fn spins_then_yields_then_blocks() {
        let mut w = SpinWait::new(200);
        let steps = read(&mut w, None);
        assert_eq!(steps.len(), 200);
        assert!(steps[..(PURE_SPIN as usize - 1)]
            .iter()
            .all(|s| *s == Step::Spin));
        assert!(steps[(PURE_SPIN as usize)..199]
            .iter()
            .all(|s| *s == Step::Yield));
        assert_eq!(steps[199], Step::Block);
        assert_eq!(w.stats.blocked, 1);
        assert_eq!(w.stats.yields, 200 - PURE_SPIN as u64);
    }

    #[test]
    fn a_peer_that_answers_fast_keeps_the_full_budget() {
        let mut w = SpinWait::new(1000);
        for _ in 0..500 {
            read(&mut w, Some(30));
        }
        assert_eq!(w.budget(), 1000);
        assert_eq!(w.stats.spun, 500);
        assert_eq!(w.stats.blocked, 0);
    }

    #[test]
    fn a_descheduled_peer_shrinks_the_budget_and_probes_stay_rare() {
        let mut w = SpinWait::new(1000);
        let mut attempts = 0usize;
        for _ in 0..320 {
            attempts += read(&mut w, None).len();
        }
        assert_eq!(w.budget(), MIN_BUDGET);
        // 10 probes of 1000 attempts, the rest at most the shrinking budget: far
        // below 320 full spins.
        assert!(attempts < 320 * 1000 / 10, "{attempts} attempts");
    }

    #[test]
    fn the_budget_recovers_when_spinning_pays_again() {
        let mut w = SpinWait::new(1000);
        for _ in 0..100 {
            read(&mut w, None);
        }
        assert_eq!(w.budget(), MIN_BUDGET);
        // The peer is back on its core: replies after 40 attempts, so the probe
        // (every PROBE_EVERY reads) succeeds and the budget grows back.
        for _ in 0..(2 * PROBE_EVERY) {
            read(&mut w, Some(40));
        }
        assert!(w.budget() >= 80, "budget {}", w.budget());
        let blocked = w.stats.blocked;
        for _ in 0..100 {
            read(&mut w, Some(40));
        }
        assert_eq!(w.stats.blocked, blocked, "no more blocking once recovered");
    }
}
