//! Mission files of items: a ground-station mission (standard waypoints and
//! the `QB_*` items) kept as TOML, for missions that are not one Appendix B
//! plan.
//!
//! ```toml
//! name = "square"
//! start_m = [0.0, 0.0, 0.0]         # where the vehicle sits (home)
//!
//! [[items]]
//! command = "NAV_TAKEOFF"           # a name of `items::cmd`, or the MAV_CMD number
//! params = [0.0, 0.0, 0.0, nan]     # param1-param4 as MAVLink has them
//! pos_m = [nan, nan, 1.0]           # world frame (z up), m; nan: not given
//!
//! [[items]]
//! command = 16                      # NAV_WAYPOINT
//! pos_m = [1.0, 0.0, 1.0]
//!
//! [[items]]
//! command = "NAV_LAND"              # no pos_m: the item carries no position
//! ```
//!
//! `params` defaults to zeros, `autocontinue` to true; `seq` is the item's
//! place in the list. The items mean what they mean when uploaded
//! (docs/mavlink.md, "Mission items"): [`ItemsFile::sequence`] converts them
//! with [`crate::items::to_sequence`], the converter a MAVLink upload goes
//! through, so a file and an upload of the same items fly the same legs.

use crate::items::{self, cmd, Converted, Item, ItemContext};
use crate::validate::{finite, finite3};
use serde::{Deserialize, Serialize};

/// One item of a file: a command by name or number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ItemEntry {
    /// The MAV_CMD: a name of [`cmd::name`] or its number.
    pub command: Command,
    /// param1-param4.
    #[serde(default)]
    pub params: [f64; 4],
    /// Position in the world frame (z up), m; absent for items without one
    /// (MAV_FRAME_MISSION). A NaN component is "not given".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pos_m: Option<[f64; 3]>,
    /// MISSION_ITEM_INT.autocontinue. Default true.
    #[serde(default = "yes")]
    pub autocontinue: bool,
}

fn yes() -> bool {
    true
}

/// A MAV_CMD as a file spells it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Command {
    Number(u16),
    Name(String),
}

impl Command {
    /// The command's number; a name must be one of [`cmd::name`]'s.
    pub fn number(&self) -> Option<u16> {
        match self {
            Command::Number(n) => Some(*n),
            Command::Name(s) => cmd::ALL.iter().copied().find(|&c| cmd::name(c) == Some(s)),
        }
    }

    /// The name where the command has one, else its number.
    pub fn of(number: u16) -> Self {
        cmd::name(number).map_or(Command::Number(number), |n| Command::Name(n.to_string()))
    }
}

/// A mission file of items.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ItemsFile {
    /// Short name (non-empty).
    pub name: String,
    /// One line on what the mission does. Default empty.
    #[serde(default)]
    pub description: String,
    /// Where the vehicle sits at the start (home), m. Default (0, 0, 0).
    #[serde(default)]
    pub start_m: [f64; 3],
    /// Heading at the start, rad. Default 0.
    #[serde(default)]
    pub start_yaw_rad: f64,
    /// The items, in flight order.
    pub items: Vec<ItemEntry>,
}

impl ItemsFile {
    /// The items with their seq numbers (errors name the entry: `items[2]`).
    pub fn items(&self) -> Result<Vec<Item>, String> {
        self.items
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let command = e.command.number().ok_or_else(|| {
                    format!(
                        "items[{i}].command: {:?} is not a command this vehicle knows",
                        e.command
                    )
                })?;
                let seq = u16::try_from(i).map_err(|_| "items: more than 65536".to_string())?;
                Ok(Item {
                    seq,
                    command,
                    params: e.params,
                    pos_m: e.pos_m,
                    autocontinue: e.autocontinue,
                })
            })
            .collect()
    }

    /// The file of `items` (home `start_m`).
    pub fn from_items(name: &str, items: &[Item], start_m: [f64; 3]) -> Self {
        Self {
            name: name.to_string(),
            description: String::new(),
            start_m,
            start_yaw_rad: 0.0,
            items: items
                .iter()
                .map(|it| ItemEntry {
                    command: Command::of(it.command),
                    params: it.params,
                    pos_m: it.pos_m,
                    autocontinue: it.autocontinue,
                })
                .collect(),
        }
    }

    /// The legs these items fly, home at `start_m`; `ctx` gives the vehicle's
    /// take-off height, cruise speed and item cap (its `home_m` is replaced).
    pub fn sequence(&self, ctx: &ItemContext) -> Result<Converted, String> {
        if self.name.trim().is_empty() {
            return Err("name: must not be empty".into());
        }
        finite3("start_m", &self.start_m).map_err(|e| e.to_string())?;
        finite("start_yaw_rad", self.start_yaw_rad).map_err(|e| e.to_string())?;
        let items = self.items()?;
        let ctx = ItemContext {
            home_m: self.start_m,
            ..*ctx
        };
        items::to_sequence(&items, &ctx).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::file::Mission;
    use crate::sequence::Leg;

    const SQUARE: &str = include_str!("../missions/items/lab-square.toml");

    #[test]
    fn the_shipped_square_parses_by_name_and_number_and_converts() {
        let Mission::Items(f) = Mission::from_toml_str(SQUARE).expect("parses") else {
            panic!("an items file");
        };
        let items = f.items().expect("known commands");
        assert_eq!(items.len(), 6);
        assert_eq!(items[1].command, cmd::NAV_WAYPOINT);
        assert_eq!(items[4].command, cmd::NAV_WAYPOINT, "by number");
        assert!(items[5].pos_m.is_none());
        let c = f.sequence(&ItemContext::default()).expect("flyable");
        let kinds: Vec<&str> = c
            .sequence
            .legs
            .iter()
            .map(|l| match l {
                Leg::Takeoff(_) => "takeoff",
                Leg::Goto { .. } => "goto",
                Leg::Track { .. } => "track",
                Leg::Land { .. } => "land",
            })
            .collect();
        assert_eq!(kinds, ["takeoff", "goto", "goto", "goto", "goto", "land"]);
        assert_eq!(c.leg_items, [0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn items_round_trip_through_toml() {
        let Mission::Items(f) = Mission::from_toml_str(SQUARE).expect("parses") else {
            panic!("an items file");
        };
        let items = f.items().expect("known");
        let back = ItemsFile::from_items(&f.name, &items, f.start_m);
        let text = toml::to_string(&back).expect("serialises");
        let Mission::Items(again) = Mission::from_toml_str(&text).expect("parses") else {
            panic!("still an items file");
        };
        let items2 = again.items().expect("known");
        assert_eq!(items.len(), items2.len());
        for (a, b) in items.iter().zip(&items2) {
            assert_eq!(a.command, b.command);
            assert_eq!(a.autocontinue, b.autocontinue);
            for (x, y) in a.params.iter().zip(&b.params) {
                assert!(x == y || x.is_nan() && y.is_nan(), "{x} vs {y}");
            }
            match (a.pos_m, b.pos_m) {
                (None, None) => {}
                (Some(p), Some(q)) => {
                    for (x, y) in p.iter().zip(&q) {
                        assert!(x == y || x.is_nan() && y.is_nan(), "{x} vs {y}");
                    }
                }
                other => panic!("position changed: {other:?}"),
            }
        }
    }

    #[test]
    fn bad_item_files_name_the_key() {
        let unknown = "name = \"x\"\n[[items]]\ncommand = \"NAV_TELEPORT\"\n";
        let Mission::Items(f) = Mission::from_toml_str(unknown).expect("parses") else {
            panic!("an items file");
        };
        let e = f.sequence(&ItemContext::default()).expect_err("unknown");
        assert!(e.starts_with("items[0].command"), "{e}");

        let unsupported = "name = \"x\"\n[[items]]\ncommand = 400\n";
        let Mission::Items(f) = Mission::from_toml_str(unsupported).expect("parses") else {
            panic!("an items file");
        };
        let e = f
            .sequence(&ItemContext::default())
            .expect_err("unsupported");
        assert!(e.contains("item 0") && e.contains("400"), "{e}");

        let typo = "name = \"x\"\n[[items]]\ncommand = 16\nposition = [0.0, 0.0, 1.0]\n";
        let e = Mission::from_toml_str(typo)
            .expect_err("unknown key")
            .to_string();
        assert!(e.contains("position"), "{e}");

        let empty = "name = \" \"\n[[items]]\ncommand = 16\n";
        let e = Mission::from_toml_str(empty)
            .expect_err("empty name")
            .to_string();
        assert!(e.contains("name"), "{e}");

        let bad_start = "name = \"x\"\nstart_m = [0.0, nan, 0.0]\n[[items]]\ncommand = 16\n";
        let e = Mission::from_toml_str(bad_start)
            .expect_err("nan start")
            .to_string();
        assert!(e.contains("start_m"), "{e}");
    }
}
