//! Flight modes and their MAVLink encodings: PX4's custom mode (main mode << 16 |
//! sub mode << 24), as pymavlink's `mode_mapping()`, MAVSDK and QGroundControl
//! decode it for MAV_AUTOPILOT_PX4, and the MAVLink standard modes
//! (MAV_STANDARD_MODE). Pure: the mode logic that uses them is the shell's.

/// PX4 main modes (px4_custom_mode.h).
mod main_mode {
    pub const POSCTL: u8 = 3;
    pub const AUTO: u8 = 4;
    pub const OFFBOARD: u8 = 6;
}

/// PX4 AUTO sub modes.
mod auto_sub {
    pub const TAKEOFF: u8 = 2;
    pub const LOITER: u8 = 3;
    pub const MISSION: u8 = 4;
    pub const RTL: u8 = 5;
    pub const LAND: u8 = 6;
}

/// The vehicle's modes, each a real behaviour (the ground-station stage wires them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightMode {
    /// Hold the current position (PX4 POSCTL with centred sticks).
    Posctl,
    /// Follow the SET_POSITION_TARGET stream.
    Offboard,
    /// Climb to the take-off height and hover.
    Takeoff,
    /// Hover where commanded.
    Loiter,
    /// Fly the uploaded mission (the Appendix B phases).
    Mission,
    /// The Appendix B landing: predicted point, stepwise descent, disarm.
    Land,
    /// Return to the launch point and land.
    Rtl,
}

/// Every mode, in a fixed order (AVAILABLE_MODES indexes them 1-based).
pub const ALL_MODES: [FlightMode; 7] = [
    FlightMode::Posctl,
    FlightMode::Offboard,
    FlightMode::Takeoff,
    FlightMode::Loiter,
    FlightMode::Mission,
    FlightMode::Land,
    FlightMode::Rtl,
];

impl FlightMode {
    fn px4(self) -> (u8, u8) {
        match self {
            FlightMode::Posctl => (main_mode::POSCTL, 0),
            FlightMode::Offboard => (main_mode::OFFBOARD, 0),
            FlightMode::Takeoff => (main_mode::AUTO, auto_sub::TAKEOFF),
            FlightMode::Loiter => (main_mode::AUTO, auto_sub::LOITER),
            FlightMode::Mission => (main_mode::AUTO, auto_sub::MISSION),
            FlightMode::Land => (main_mode::AUTO, auto_sub::LAND),
            FlightMode::Rtl => (main_mode::AUTO, auto_sub::RTL),
        }
    }

    /// HEARTBEAT.custom_mode in PX4's encoding: main << 16 | sub << 24.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.px4();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// The mode a PX4 custom mode names (None for modes this vehicle lacks).
    pub fn from_custom_mode(custom: u32) -> Option<Self> {
        let main = ((custom >> 16) & 0xff) as u8;
        let sub = ((custom >> 24) & 0xff) as u8;
        ALL_MODES.into_iter().find(|m| m.px4() == (main, sub))
    }

    /// PX4's name ("AUTO.MISSION", …), as QGroundControl shows it (pymavlink and
    /// MAVProxy show the part after "AUTO.").
    pub fn px4_name(self) -> &'static str {
        match self {
            FlightMode::Posctl => "POSCTL",
            FlightMode::Offboard => "OFFBOARD",
            FlightMode::Takeoff => "AUTO.TAKEOFF",
            FlightMode::Loiter => "AUTO.LOITER",
            FlightMode::Mission => "AUTO.MISSION",
            FlightMode::Land => "AUTO.LAND",
            FlightMode::Rtl => "AUTO.RTL",
        }
    }

    /// MAV_STANDARD_MODE value (POSITION_HOLD 1, SAFE_RECOVERY 5, MISSION 6,
    /// LAND 7, TAKEOFF 8), or 0 (NON_STANDARD) for OFFBOARD.
    pub fn standard_mode(self) -> u8 {
        match self {
            FlightMode::Posctl | FlightMode::Loiter => 1,
            FlightMode::Rtl => 5,
            FlightMode::Mission => 6,
            FlightMode::Land => 7,
            FlightMode::Takeoff => 8,
            FlightMode::Offboard => 0,
        }
    }

    /// The mode a MAV_STANDARD_MODE selects (POSITION_HOLD selects POSCTL).
    pub fn from_standard_mode(mode: u8) -> Option<Self> {
        match mode {
            1 => Some(FlightMode::Posctl),
            5 => Some(FlightMode::Rtl),
            6 => Some(FlightMode::Mission),
            7 => Some(FlightMode::Land),
            8 => Some(FlightMode::Takeoff),
            _ => None,
        }
    }

    /// HEARTBEAT.base_mode bits besides SAFETY_ARMED: CUSTOM_MODE_ENABLED (1)
    /// always, STABILIZE (16) and GUIDED (8) for every position-controlled mode,
    /// AUTO (4) for the AUTO modes.
    pub fn base_mode_bits(self) -> u8 {
        const CUSTOM: u8 = 1;
        const AUTO: u8 = 4;
        const GUIDED: u8 = 8;
        const STABILIZE: u8 = 16;
        let auto = if self.px4().0 == main_mode::AUTO {
            AUTO
        } else {
            0
        };
        CUSTOM | GUIDED | STABILIZE | auto
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_are_pymavlinks_px4_values() {
        // pymavlink mavutil.px4_map / mode_mapping_px4 (main << 16 | sub << 24).
        let want = [
            (FlightMode::Posctl, 196_608),
            (FlightMode::Offboard, 393_216),
            (FlightMode::Takeoff, 33_816_576),
            (FlightMode::Loiter, 50_593_792),
            (FlightMode::Mission, 67_371_008),
            (FlightMode::Rtl, 84_148_224),
            (FlightMode::Land, 100_925_440),
        ];
        for (m, v) in want {
            assert_eq!(m.custom_mode(), v, "{}", m.px4_name());
            assert_eq!(FlightMode::from_custom_mode(v), Some(m));
        }
        // PX4 modes this vehicle does not have (MANUAL, ALTCTL, ACRO) decode to None.
        for main in [1u32, 2, 5, 7] {
            assert_eq!(FlightMode::from_custom_mode(main << 16), None);
        }
    }

    #[test]
    fn standard_modes_round_trip_where_defined() {
        for m in ALL_MODES {
            let s = m.standard_mode();
            if s != 0 {
                let back = FlightMode::from_standard_mode(s).expect("defined");
                assert_eq!(back.standard_mode(), s);
            }
        }
        assert_eq!(FlightMode::from_standard_mode(0), None);
        assert_eq!(FlightMode::from_standard_mode(200), None);
    }

    #[test]
    fn base_mode_flags() {
        assert_eq!(FlightMode::Mission.base_mode_bits() & 4, 4);
        assert_eq!(FlightMode::Offboard.base_mode_bits() & 4, 0);
        assert!(ALL_MODES.iter().all(|m| m.base_mode_bits() & 1 == 1));
    }
}
