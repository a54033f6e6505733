//! What the vehicle is doing at a tick, as the logs record it: a mission
//! leg's [`Phase`], or one of the commander's own states (a hold, off-board
//! set-points). A leaf: the commander produces it, the shells log it, the
//! reports read it back.

use mission::Phase;

/// The phase of one tick. The log column `phase` holds [`FlightPhase::code`]
/// (docs/logs.md); everything in the process passes the enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightPhase {
    /// A take-off leg: climb and hover (Appendix B phase 1).
    Takeoff,
    /// A transfer to a waypoint or to a trajectory's start (Appendix B phase 1).
    Transfer,
    /// Tracking a trajectory, or holding a waypoint (Appendix B phase 2).
    Track,
    /// A landing descent, or the blind descent (Appendix B phase 3).
    Land,
    /// Disarmed, or landed with the motors off.
    Done,
    /// Holding a set-point in POSCTL / LOITER (no leg flying).
    Hold,
    /// Flying the off-board set-point stream.
    Offboard,
}

impl FlightPhase {
    /// Every phase, in code order.
    pub const ALL: [FlightPhase; 7] = [
        Self::Takeoff,
        Self::Transfer,
        Self::Track,
        Self::Land,
        Self::Done,
        Self::Hold,
        Self::Offboard,
    ];

    /// The log code: 0-4 the mission phases, 5 hold, 6 off-board.
    pub const fn code(self) -> u8 {
        match self {
            Self::Takeoff => 0,
            Self::Transfer => 1,
            Self::Track => 2,
            Self::Land => 3,
            Self::Done => 4,
            Self::Hold => 5,
            Self::Offboard => 6,
        }
    }

    /// The phase of a log code (None for a code no phase has).
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    /// Lower-case name, as displayed.
    pub fn name(self) -> &'static str {
        match self.mission_phase() {
            Some(p) => p.name(),
            None if self == Self::Hold => "hold",
            None => "offboard",
        }
    }

    /// The mission phase, for the five that are one.
    pub fn mission_phase(self) -> Option<Phase> {
        match self {
            Self::Takeoff => Some(Phase::Takeoff),
            Self::Transfer => Some(Phase::Transfer),
            Self::Track => Some(Phase::Track),
            Self::Land => Some(Phase::Land),
            Self::Done => Some(Phase::Done),
            Self::Hold | Self::Offboard => None,
        }
    }
}

impl From<Phase> for FlightPhase {
    fn from(p: Phase) -> Self {
        match p {
            Phase::Takeoff => Self::Takeoff,
            Phase::Transfer => Self::Transfer,
            Phase::Track => Self::Track,
            Phase::Land => Self::Land,
            Phase::Done => Self::Done,
        }
    }
}

impl std::fmt::Display for FlightPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_mission_phases_map_both_ways() {
        for (i, p) in FlightPhase::ALL.iter().enumerate() {
            assert_eq!(p.code() as usize, i);
            assert_eq!(FlightPhase::from_code(p.code()), Some(*p));
            if let Some(m) = p.mission_phase() {
                assert_eq!(FlightPhase::from(m), *p);
                assert_eq!(p.name(), m.name());
            }
        }
        assert_eq!(FlightPhase::from_code(7), None);
        assert_eq!(FlightPhase::Hold.name(), "hold");
        assert_eq!(FlightPhase::Offboard.name(), "offboard");
    }
}
