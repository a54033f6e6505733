//! Which autopilot the vehicle presents itself as to ground stations: PX4 (the
//! default, modes.rs) or ArduPilot's ArduCopter, for MAVProxy, Mission Planner,
//! DroneKit and ArduPilot scripts (docs/mavlink.md "Flavours").
//!
//! In the ArduPilot flavour the vehicle's modes are ArduCopter's mode numbers
//! (ArduCopter/mode.h, `enum class Number`), each mapped onto one of the
//! existing behaviours ([`FlightMode`]). Several ArduCopter modes share one
//! behaviour (LOITER, POSHOLD, BRAKE and ALT_HOLD all hold the position: this
//! vehicle has no RC sticks, so the pilot-input modes have nothing else to
//! do), so the mode a ground station selected is kept in [`CopterModeState`]
//! and shown for as long as the commander's behaviour is one that mode flies.
//! Pure: no I/O, no clocks.

use crate::modes::FlightMode;
use serde::{Deserialize, Serialize};

/// The dialect of modes, identity and mission numbering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Flavour {
    /// MAV_AUTOPILOT_PX4, PX4 custom modes, missions from seq 0.
    #[default]
    Px4,
    /// MAV_AUTOPILOT_ARDUPILOTMEGA, ArduCopter mode numbers, seq 0 = home.
    Ardupilot,
}

impl std::str::FromStr for Flavour {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "px4" => Ok(Flavour::Px4),
            "ardupilot" => Ok(Flavour::Ardupilot),
            _ => Err(format!("flavour '{s}': expected px4 or ardupilot")),
        }
    }
}

/// ArduCopter's mode numbers (ArduCopter/mode.h), the ones this vehicle flies.
pub mod copter {
    pub const ALT_HOLD: u32 = 2;
    pub const AUTO: u32 = 3;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
    pub const POSHOLD: u32 = 16;
    pub const BRAKE: u32 = 17;
}

/// Every ArduCopter mode number with its name (ArduCopter/mode.h; the names are
/// pymavlink's `mode_mapping_acm`), so a refusal can name what was asked for.
pub const COPTER_NAMES: [(u32, &str); 27] = [
    (0, "STABILIZE"),
    (1, "ACRO"),
    (2, "ALT_HOLD"),
    (3, "AUTO"),
    (4, "GUIDED"),
    (5, "LOITER"),
    (6, "RTL"),
    (7, "CIRCLE"),
    (9, "LAND"),
    (11, "DRIFT"),
    (13, "SPORT"),
    (14, "FLIP"),
    (15, "AUTOTUNE"),
    (16, "POSHOLD"),
    (17, "BRAKE"),
    (18, "THROW"),
    (19, "AVOID_ADSB"),
    (20, "GUIDED_NOGPS"),
    (21, "SMART_RTL"),
    (22, "FLOWHOLD"),
    (23, "FOLLOW"),
    (24, "ZIGZAG"),
    (25, "SYSTEMID"),
    (26, "AUTOROTATE"),
    (27, "AUTO_RTL"),
    (28, "TURTLE"),
    (29, "RATE_ACRO"),
];

/// The modes this vehicle flies in the ArduPilot flavour.
pub const SUPPORTED: [u32; 8] = [
    copter::ALT_HOLD,
    copter::AUTO,
    copter::GUIDED,
    copter::LOITER,
    copter::RTL,
    copter::LAND,
    copter::POSHOLD,
    copter::BRAKE,
];

/// ArduCopter's name of mode `n` ("MODE(n)" for a number it does not have).
pub fn copter_name(n: u32) -> String {
    COPTER_NAMES
        .iter()
        .find(|(m, _)| *m == n)
        .map_or_else(|| format!("MODE({n})"), |(_, s)| (*s).to_string())
}

/// The behaviour ArduCopter mode `n` flies here, or None for a mode this
/// vehicle does not have.
pub fn behaviour(n: u32) -> Option<FlightMode> {
    use copter::*;
    match n {
        GUIDED | LOITER | POSHOLD | BRAKE | ALT_HOLD => Some(FlightMode::Loiter),
        AUTO => Some(FlightMode::Mission),
        RTL => Some(FlightMode::Rtl),
        LAND => Some(FlightMode::Land),
        _ => None,
    }
}

/// Whether ArduCopter mode `n` takes a `NAV_TAKEOFF` from the ground (its
/// `has_user_takeoff`: GUIDED, LOITER, POSHOLD, ALT_HOLD; not AUTO, RTL, LAND,
/// BRAKE).
pub fn has_user_takeoff(n: u32) -> bool {
    use copter::*;
    matches!(n, GUIDED | LOITER | POSHOLD | ALT_HOLD)
}

/// The commander behaviours during which mode `n` is still the one shown: a
/// take-off and a reposition keep GUIDED; a finished mission (the commander
/// holds) is LOITER again.
fn still_shown(n: u32, m: FlightMode) -> bool {
    use copter::*;
    match n {
        GUIDED => matches!(
            m,
            FlightMode::Loiter | FlightMode::Posctl | FlightMode::Takeoff | FlightMode::Offboard
        ),
        LOITER | POSHOLD | BRAKE | ALT_HOLD => matches!(
            m,
            FlightMode::Loiter | FlightMode::Posctl | FlightMode::Takeoff
        ),
        AUTO => m == FlightMode::Mission,
        RTL => m == FlightMode::Rtl,
        LAND => m == FlightMode::Land,
        _ => false,
    }
}

/// The ArduCopter mode that stands for a behaviour the commander entered by
/// itself (a failsafe, a finished mission or landing).
pub fn default_copter_mode(m: FlightMode) -> u32 {
    match m {
        FlightMode::Posctl | FlightMode::Loiter | FlightMode::Takeoff => copter::LOITER,
        FlightMode::Offboard => copter::GUIDED,
        FlightMode::Mission => copter::AUTO,
        FlightMode::Rtl => copter::RTL,
        FlightMode::Land => copter::LAND,
    }
}

/// The ArduCopter mode a ground station selected, remembered so the shown mode
/// is the selected one while the commander flies its behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CopterModeState {
    selected: u32,
}

impl Default for CopterModeState {
    /// At start the vehicle holds on the floor: LOITER.
    fn default() -> Self {
        Self {
            selected: copter::LOITER,
        }
    }
}

impl CopterModeState {
    /// A mode change the commander accepted.
    pub fn select(&mut self, n: u32) {
        self.selected = n;
    }

    /// The commander's behaviour this tick: a behaviour the selected mode does
    /// not fly (a failsafe, a finished landing or mission) replaces the
    /// selection with the mode that stands for it.
    pub fn observe(&mut self, m: FlightMode) {
        if !still_shown(self.selected, m) {
            self.selected = default_copter_mode(m);
        }
    }

    /// HEARTBEAT.custom_mode for the commander's behaviour `m`.
    pub fn shown(&self, m: FlightMode) -> u32 {
        if still_shown(self.selected, m) {
            self.selected
        } else {
            default_copter_mode(m)
        }
    }

    /// Whether the shown mode is GUIDED.
    pub fn guided(&self, m: FlightMode) -> bool {
        self.shown(m) == copter::GUIDED
    }
}

/// HEARTBEAT.base_mode bits besides SAFETY_ARMED in the ArduPilot flavour, as
/// ArduCopter's GCS_MAVLINK_Copter::base_mode sets them: CUSTOM_MODE_ENABLED
/// always, STABILIZE for every mode here (all are stabilised), GUIDED for
/// GUIDED, AUTO and RTL (ArduCopter sets it for the modes that follow a
/// navigation target: AUTO, GUIDED, RTL, ...).
pub fn copter_base_mode_bits(n: u32) -> u8 {
    const CUSTOM: u8 = 1;
    const GUIDED: u8 = 8;
    const STABILIZE: u8 = 16;
    let guided = if matches!(n, copter::AUTO | copter::GUIDED | copter::RTL) {
        GUIDED
    } else {
        0
    };
    CUSTOM | STABILIZE | guided
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_pymavlinks_acm_map() {
        // pymavlink mavutil.mode_mapping_acm.
        for (n, name) in [
            (0, "STABILIZE"),
            (2, "ALT_HOLD"),
            (3, "AUTO"),
            (4, "GUIDED"),
            (5, "LOITER"),
            (6, "RTL"),
            (9, "LAND"),
            (16, "POSHOLD"),
            (17, "BRAKE"),
        ] {
            assert_eq!(copter_name(n), name);
        }
        assert_eq!(copter_name(8), "MODE(8)");
    }

    #[test]
    fn supported_modes_have_behaviours_and_others_do_not() {
        for n in SUPPORTED {
            assert!(behaviour(n).is_some(), "{n}");
        }
        for n in [0, 1, 7, 8, 11, 13, 20, 21, 99] {
            assert_eq!(behaviour(n), None, "{n}");
        }
    }

    #[test]
    fn selected_mode_is_shown_while_its_behaviour_runs() {
        let mut s = CopterModeState::default();
        assert_eq!(s.shown(FlightMode::Posctl), copter::LOITER);
        s.select(copter::GUIDED);
        assert_eq!(s.shown(FlightMode::Loiter), copter::GUIDED);
        assert_eq!(s.shown(FlightMode::Takeoff), copter::GUIDED, "take-off");
        // A failsafe landing is LAND, whatever was selected.
        assert_eq!(s.shown(FlightMode::Land), copter::LAND);
        s.select(copter::AUTO);
        assert_eq!(s.shown(FlightMode::Mission), copter::AUTO);
        assert_eq!(s.shown(FlightMode::Loiter), copter::LOITER, "mission done");
        s.select(copter::POSHOLD);
        assert_eq!(s.shown(FlightMode::Loiter), copter::POSHOLD);
    }

    #[test]
    fn base_mode_has_custom_mode_enabled() {
        for n in SUPPORTED {
            assert_eq!(copter_base_mode_bits(n) & 1, 1);
        }
        assert_eq!(copter_base_mode_bits(copter::GUIDED) & 8, 8);
        assert_eq!(copter_base_mode_bits(copter::LOITER) & 8, 0);
    }

    #[test]
    fn flavour_parses_and_serialises_lowercase() {
        assert_eq!("ArduPilot".parse::<Flavour>(), Ok(Flavour::Ardupilot));
        assert_eq!("px4".parse::<Flavour>(), Ok(Flavour::Px4));
        assert!("apm".parse::<Flavour>().is_err());
    }
}
