//! The geodetic anchor of the world frame: where the paper's lab is on the
//! globe, for every message that carries latitude and longitude. Shared by the
//! simulator link (ground truth) and the ground-station side (telemetry,
//! missions, commands), so there is one origin and one conversion.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

type Vec3 = Vector3<f64>;

/// WGS-84 semi-major axis, m.
const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// Geodetic anchor of the world frame's origin, for messages that carry lat/lon
/// (HIL_STATE_QUATERNION). Only the ground-truth message needs it; the
/// controllers never see geodetic coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoOrigin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m: f64,
}

impl Default for GeoOrigin {
    /// The paper's lab at UT Dallas, Richardson, TX. APPROXIMATE: the campus
    /// coordinates and typical ground elevation, not a surveyed point; nothing
    /// depends on it beyond giving the geodetic fields plausible values.
    fn default() -> Self {
        GeoOrigin {
            lat_deg: 32.9858,
            lon_deg: -96.7500,
            alt_m: 200.0,
        }
    }
}

impl GeoOrigin {
    /// Meridian and prime-vertical radii of curvature at the origin latitude,
    /// each raised by the origin altitude (the tangent plane sits at h0), m.
    fn radii_m(&self) -> (f64, f64) {
        let (s, _) = self.lat_deg.to_radians().sin_cos();
        let d = 1.0 - WGS84_E2 * s * s;
        let r_n = WGS84_A_M * (1.0 - WGS84_E2) / (d * d.sqrt());
        let r_e = WGS84_A_M / d.sqrt();
        (r_n + self.alt_m, r_e + self.alt_m)
    }

    /// World position (x N, y W, z Up; m) → (latitude deg, longitude deg,
    /// altitude m MSL), on the local tangent plane at the origin (flat earth,
    /// WGS-84 radii of curvature). Error vs. a full ellipsoid < 1 cm within
    /// 1 km, far below anything the lab-scale flights need.
    pub fn to_geodetic(&self, pos_world_m: &Vec3) -> (f64, f64, f64) {
        let (rm, rp) = self.radii_m();
        let north = pos_world_m.x;
        let east = -pos_world_m.y;
        let lat = self.lat_deg + (north / rm).to_degrees();
        let lon = self.lon_deg + (east / (rp * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon, self.alt_m + pos_world_m.z)
    }

    /// The exact inverse of [`GeoOrigin::to_geodetic`].
    pub fn from_geodetic(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vec3 {
        let (rm, rp) = self.radii_m();
        let north = (lat_deg - self.lat_deg).to_radians() * rm;
        let east = (lon_deg - self.lon_deg).to_radians() * rp * self.lat_deg.to_radians().cos();
        Vec3::new(north, -east, alt_m - self.alt_m)
    }
}
