//! Uploaded geofence zones (mission type FENCE) and rally points (mission
//! type RALLY), PX4-style (navigator/geofence.cpp, rtl): inclusion and
//! exclusion polygons and circles (MAV_CMD_NAV_FENCE_*), enforced alongside
//! the GF_MAX_* cylinder; rally points used by RTL when present.
//!
//! Rules (the MAVLink mission protocol's "Geofence" and PX4's):
//! - a polygon is `param1` consecutive vertex items of the same command
//!   (at least 3), in the order flown around it; a circle is one item with
//!   `param1` = radius;
//! - a point is allowed when it is inside at least one inclusion zone (if there
//!   are any) and inside no exclusion zone; heights stay GF_MAX_VER_DIST's;
//! - a circle of radius 0 at latitude = longitude = 0 (MAVSDK's placeholder
//!   when a script sends no circle, examples/geofence.py) is ignored, with a note;
//! - NAV_FENCE_RETURN_POINT is accepted and not used (RTL goes to the nearest
//!   rally point, else home).
//!
//! Pure: items come converted to the world frame (x North, y West, z Up, m).

use mission::Item;
use qball::Vec3;

/// MAV_CMD_NAV_FENCE_RETURN_POINT.
pub const FENCE_RETURN_POINT: u16 = 5000;
/// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION.
pub const FENCE_POLYGON_INCLUSION: u16 = 5001;
/// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION.
pub const FENCE_POLYGON_EXCLUSION: u16 = 5002;
/// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION.
pub const FENCE_CIRCLE_INCLUSION: u16 = 5003;
/// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION.
pub const FENCE_CIRCLE_EXCLUSION: u16 = 5004;
/// MAV_CMD_NAV_RALLY_POINT.
pub const RALLY_POINT: u16 = 5100;

/// Most vertices of one polygon (PX4 keeps fences in a small dataman area).
pub const MAX_VERTICES: usize = 64;
/// Largest circle radius, m, and largest |coordinate|: the missions' limits.
pub const MAX_RADIUS_M: f64 = 1000.0;

/// A zone in the horizontal plane (world x, y, m).
#[derive(Debug, Clone, PartialEq)]
pub enum Zone {
    Polygon(Vec<[f64; 2]>),
    Circle { center: [f64; 2], radius_m: f64 },
}

impl Zone {
    /// Signed distance of `p` to the zone's boundary, m: negative inside.
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        match self {
            Zone::Circle { center, radius_m } => {
                ((p[0] - center[0]).hypot(p[1] - center[1])) - radius_m
            }
            Zone::Polygon(v) => {
                let mut inside = false;
                let mut dmin = f64::INFINITY;
                for i in 0..v.len() {
                    let a = v[i];
                    let b = v[(i + 1) % v.len()];
                    // Even-odd crossing test.
                    if (a[1] > p[1]) != (b[1] > p[1]) {
                        let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                        if p[0] < x {
                            inside = !inside;
                        }
                    }
                    dmin = dmin.min(segment_distance(p, a, b));
                }
                if inside {
                    -dmin
                } else {
                    dmin
                }
            }
        }
    }

    fn name(&self) -> &'static str {
        match self {
            Zone::Polygon(_) => "polygon",
            Zone::Circle { .. } => "circle",
        }
    }
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// The uploaded zones.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GeoZones {
    pub inclusion: Vec<Zone>,
    pub exclusion: Vec<Zone>,
}

/// Why a FENCE or RALLY list was refused: the item, which parameter (0: the
/// command itself, 1..4 params, 5 x, 6 y, 7 z; 8 the sequence), and the text.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoneError {
    pub seq: u16,
    pub param: u8,
    pub text: String,
}

fn err(seq: u16, param: u8, text: String) -> ZoneError {
    ZoneError { seq, param, text }
}

fn xy_of(it: &Item) -> Result<[f64; 2], ZoneError> {
    match it.pos_m {
        Some([x, y, _]) if x.is_finite() && y.is_finite() => {
            if x.abs() > MAX_RADIUS_M || y.abs() > MAX_RADIUS_M {
                Err(err(
                    it.seq,
                    5,
                    format!(
                        "item {}: point {:.0} m from the origin beyond {MAX_RADIUS_M} m",
                        it.seq,
                        x.hypot(y)
                    ),
                ))
            } else {
                Ok([x, y])
            }
        }
        _ => Err(err(
            it.seq,
            5,
            format!("item {}: no latitude/longitude", it.seq),
        )),
    }
}

impl GeoZones {
    pub fn is_empty(&self) -> bool {
        self.inclusion.is_empty() && self.exclusion.is_empty()
    }

    /// How far `p` is outside what is allowed, m (≤ 0: allowed; the largest
    /// of: the distance out of the nearest inclusion zone, the depth inside
    /// any exclusion zone), with the zone at fault.
    pub fn excess(&self, p: [f64; 2]) -> (f64, String) {
        let mut worst = (f64::NEG_INFINITY, String::new());
        if !self.inclusion.is_empty() {
            let (i, d) = self
                .inclusion
                .iter()
                .map(|z| z.signed_distance(p))
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |a, (i, d)| if d < a.1 { (i, d) } else { a },
                );
            let name = self.inclusion.get(i).map_or("zone", Zone::name);
            worst = (d, format!("{d:.2} m outside inclusion {name} {}", i + 1));
        }
        for (i, z) in self.exclusion.iter().enumerate() {
            let depth = -z.signed_distance(p);
            if depth > worst.0 {
                worst = (
                    depth,
                    format!("{depth:.2} m inside exclusion {} {}", z.name(), i + 1),
                );
            }
        }
        worst
    }

    /// A commanded point: allowed, or the reason.
    pub fn check(&self, p: &Vec3) -> Result<(), String> {
        if self.is_empty() {
            return Ok(());
        }
        let (d, why) = self.excess([p.x, p.y]);
        if d > 0.0 {
            Err(format!("Point {why} (uploaded geofence)"))
        } else {
            Ok(())
        }
    }

    /// The points of a sequence (waypoints, landing points) checked against
    /// the zones; the error names the leg. The paths between them are left to
    /// the breach monitor (a polygon need not be convex).
    pub fn check_sequence(
        &self,
        home_m: Vec3,
        seq: &mission::Sequence,
    ) -> Result<(), (usize, String)> {
        if self.is_empty() {
            return Ok(());
        }
        for (i, leg) in seq.legs.iter().enumerate() {
            let p = match leg {
                mission::Leg::Goto { pos_m, .. } => Some(Vec3::new(
                    if pos_m[0].is_finite() {
                        pos_m[0]
                    } else {
                        home_m.x
                    },
                    if pos_m[1].is_finite() {
                        pos_m[1]
                    } else {
                        home_m.y
                    },
                    0.0,
                )),
                mission::Leg::Land {
                    point_xy_m: Some([x, y]),
                    ..
                } => Some(Vec3::new(*x, *y, 0.0)),
                _ => None,
            };
            if let Some(p) = p {
                self.check(&p).map_err(|e| (i, e))?;
            }
        }
        Ok(())
    }

    /// A FENCE list → zones, and notes on what was ignored.
    pub fn from_items(items: &[Item]) -> Result<(GeoZones, Vec<String>), ZoneError> {
        let mut z = GeoZones::default();
        let mut notes = Vec::new();
        let mut i = 0;
        while let Some(it) = items.get(i) {
            let p1 = it.params[0];
            match it.command {
                FENCE_POLYGON_INCLUSION | FENCE_POLYGON_EXCLUSION => {
                    if !(p1.fract() == 0.0 && (3.0..=MAX_VERTICES as f64).contains(&p1)) {
                        return Err(err(
                            it.seq,
                            1,
                            format!(
                                "item {}: polygon vertex count {p1} not an integer in [3, {MAX_VERTICES}]",
                                it.seq
                            ),
                        ));
                    }
                    let n = p1 as usize;
                    let mut v = Vec::with_capacity(n);
                    for k in 0..n {
                        let Some(vi) = items.get(i + k) else {
                            return Err(err(
                                it.seq,
                                8,
                                format!("item {}: polygon of {n} vertices ends after {k}", it.seq),
                            ));
                        };
                        if vi.command != it.command || vi.params[0] != p1 {
                            return Err(err(
                                vi.seq,
                                1,
                                format!(
                                    "item {}: vertex {} of the polygon at item {} is another command or count",
                                    vi.seq, k, it.seq
                                ),
                            ));
                        }
                        v.push(xy_of(vi)?);
                    }
                    if it.command == FENCE_POLYGON_INCLUSION {
                        z.inclusion.push(Zone::Polygon(v));
                    } else {
                        z.exclusion.push(Zone::Polygon(v));
                    }
                    i += n;
                    continue;
                }
                FENCE_CIRCLE_INCLUSION | FENCE_CIRCLE_EXCLUSION => {
                    let placeholder =
                        p1 == 0.0 && it.pos_m.is_none_or(|p| p[0].is_nan() && p[1].is_nan());
                    if placeholder {
                        notes.push(format!(
                            "item {}: circle of radius 0 at 0, 0 ignored",
                            it.seq
                        ));
                    } else {
                        if !(p1.is_finite() && p1 > 0.0 && p1 <= MAX_RADIUS_M) {
                            return Err(err(
                                it.seq,
                                1,
                                format!(
                                    "item {}: circle radius {p1} m not in (0, {MAX_RADIUS_M}] m",
                                    it.seq
                                ),
                            ));
                        }
                        let c = Zone::Circle {
                            center: xy_of(it)?,
                            radius_m: p1,
                        };
                        if it.command == FENCE_CIRCLE_INCLUSION {
                            z.inclusion.push(c);
                        } else {
                            z.exclusion.push(c);
                        }
                    }
                }
                FENCE_RETURN_POINT => {
                    xy_of(it)?;
                    notes.push(format!(
                        "item {}: fence return point not used (RTL: rally point or home)",
                        it.seq
                    ));
                }
                c => {
                    return Err(err(
                        it.seq,
                        0,
                        format!("item {}: command {c} is no fence item", it.seq),
                    ))
                }
            }
            i += 1;
        }
        Ok((z, notes))
    }
}

/// A RALLY list → rally points (world frame); each needs x, y and z.
pub fn rally_from_items(items: &[Item]) -> Result<Vec<Vec3>, ZoneError> {
    items
        .iter()
        .map(|it| {
            if it.command != RALLY_POINT {
                return Err(err(
                    it.seq,
                    0,
                    format!("item {}: command {} is no rally point", it.seq, it.command),
                ));
            }
            let [x, y] = xy_of(it)?;
            let z = it.pos_m.map_or(f64::NAN, |p| p[2]);
            if !z.is_finite() {
                return Err(err(it.seq, 7, format!("item {}: no altitude", it.seq)));
            }
            Ok(Vec3::new(x, y, z))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(seq: u16, command: u16, p1: f64, x: f64, y: f64) -> Item {
        Item {
            seq,
            command,
            params: [p1, 0.0, 0.0, 0.0],
            pos_m: Some([x, y, 0.0]),
            autocontinue: true,
        }
    }

    fn square(first: u16, cmd: u16, h: f64) -> Vec<Item> {
        [(-h, -h), (h, -h), (h, h), (-h, h)]
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| item(first + k as u16, cmd, 4.0, x, y))
            .collect()
    }

    #[test]
    fn inclusion_polygon_and_exclusion_circle() {
        let mut items = square(0, FENCE_POLYGON_INCLUSION, 10.0);
        items.push(item(4, FENCE_CIRCLE_EXCLUSION, 2.0, 5.0, 0.0));
        let (z, notes) = GeoZones::from_items(&items).unwrap();
        assert!(notes.is_empty());
        assert_eq!((z.inclusion.len(), z.exclusion.len()), (1, 1));
        assert!(z.check(&Vec3::new(0.0, 0.0, 1.0)).is_ok());
        // 2 m outside the square's North edge.
        let (d, why) = z.excess([12.0, 0.0]);
        assert!((d - 2.0).abs() < 1e-9, "{d} {why}");
        // 1.5 m inside the exclusion circle (centre 5, 0, radius 2).
        let (d, why) = z.excess([5.5, 0.0]);
        assert!(
            (d - 1.5).abs() < 1e-9 && why.contains("exclusion circle 1"),
            "{d} {why}"
        );
        assert!(z
            .check(&Vec3::new(5.0, 0.0, 1.0))
            .unwrap_err()
            .contains("exclusion"));
        // Inside the square, 3 m from its nearest edge: −3.
        assert!((z.inclusion[0].signed_distance([7.0, 0.0]) + 3.0).abs() < 1e-9);
    }

    #[test]
    fn mavsdk_placeholder_circle_is_ignored_and_bad_items_are_named() {
        let mut items = square(0, FENCE_POLYGON_INCLUSION, 5.0);
        let mut ph = item(4, FENCE_CIRCLE_INCLUSION, 0.0, 0.0, 0.0);
        ph.pos_m = Some([f64::NAN, f64::NAN, 0.0]);
        items.push(ph);
        let (z, notes) = GeoZones::from_items(&items).unwrap();
        assert_eq!(z.inclusion.len(), 1);
        assert_eq!(notes.len(), 1, "{notes:?}");
        // A polygon cut short.
        let short = &square(0, FENCE_POLYGON_INCLUSION, 5.0)[..3];
        let e = GeoZones::from_items(short).unwrap_err();
        assert_eq!((e.seq, e.param), (0, 8), "{e:?}");
        // A vertex count of 2.
        let e =
            GeoZones::from_items(&[item(0, FENCE_POLYGON_EXCLUSION, 2.0, 0.0, 0.0)]).unwrap_err();
        assert_eq!((e.seq, e.param), (0, 1));
        assert!(e.text.contains("vertex count 2"), "{}", e.text);
        // A negative radius, a waypoint in a fence list.
        let e =
            GeoZones::from_items(&[item(0, FENCE_CIRCLE_INCLUSION, -3.0, 1.0, 1.0)]).unwrap_err();
        assert!(e.text.contains("radius -3"), "{}", e.text);
        let e = GeoZones::from_items(&[item(0, 16, 0.0, 1.0, 1.0)]).unwrap_err();
        assert_eq!(e.param, 0);
    }

    #[test]
    fn rally_points_need_a_position() {
        let mut r = item(0, RALLY_POINT, 0.0, 3.0, -4.0);
        r.pos_m = Some([3.0, -4.0, 2.0]);
        assert_eq!(
            rally_from_items(&[r]).unwrap(),
            vec![Vec3::new(3.0, -4.0, 2.0)]
        );
        r.pos_m = Some([f64::NAN, f64::NAN, 2.0]);
        assert_eq!(rally_from_items(&[r]).unwrap_err().param, 5);
    }
}
