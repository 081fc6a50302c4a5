//! # Frames: swarm ENU, MAVLink NED, each vehicle's local origin
//!
//! skein's swarm frame is east-north-up (x east, y north, z up, metres);
//! MAVLink's local frame is north-east-down, so
//! `(x, y, z)_ENU → (y, x, −z)_NED`, and the same map takes NED back to ENU
//! (it is its own inverse).
//!
//! Each autopilot's LOCAL_POSITION_NED is about its own EKF origin, which
//! differs from vehicle to vehicle. [`Origin`] says how a vehicle's state is
//! put into the one swarm frame:
//! - (a) [`Origin::LocalOffset`]: `q_swarm = o + ned_to_enu(q_local)`, with
//!   `o` the ENU position (m) of the vehicle's EKF origin in the swarm frame;
//! - (b) [`Origin::Global`]: GLOBAL_POSITION_INT (lat/lon 1e-7 deg, alt mm,
//!   velocity cm/s NED) converted into ENU about a reference
//!   latitude/longitude/altitude shared by the swarm, by WGS-84
//!   geodetic → ECEF → ENU (the `map_3d` crate, a port of pymap3d).
//!
//! ## References
//! - NIMA TR8350.2, *Department of Defense World Geodetic System 1984*
//!   (a = 6378137 m, 1/f = 298.257223563).
//! - J. Farrell, *Aided Navigation* (2008), §2.6: geodetic → ECEF,
//!   ECEF → local ENU by the rotation at the reference latitude/longitude.

/// `(x, y, z)` ENU → `(y, x, −z)` NED: positions, velocities, accelerations.
pub fn enu_to_ned(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// `(n, e, d)` NED → `(e, n, −d)` ENU (the inverse of [`enu_to_ned`], the same map).
pub fn ned_to_enu(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// Whether all three numbers are finite.
pub fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The geodetic point the swarm frame's origin sits on (mode (b)).
///
/// `alt_m` must be in the same datum as GLOBAL_POSITION_INT's `alt`
/// (MSL for both PX4 and ArduPilot): over a swarm's extent the geoid
/// offset is constant and cancels in the difference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoReference {
    /// Latitude (degrees, −90 to 90).
    pub lat_deg: f64,
    /// Longitude (degrees).
    pub lon_deg: f64,
    /// Altitude (m).
    pub alt_m: f64,
}

impl GeoReference {
    /// The ENU position (m) of a geodetic point about this reference (WGS-84).
    pub fn to_enu(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> [f64; 3] {
        let (e, n, u) = map_3d::geodetic2enu(
            lat_deg.to_radians(),
            lon_deg.to_radians(),
            alt_m,
            self.lat_deg.to_radians(),
            self.lon_deg.to_radians(),
            self.alt_m,
            map_3d::Ellipsoid::WGS84,
        );
        [e, n, u]
    }

    /// The geodetic point (degrees, degrees, m) of an ENU position about this reference (WGS-84).
    pub fn to_geodetic(&self, enu: [f64; 3]) -> (f64, f64, f64) {
        let (lat, lon, alt) = map_3d::enu2geodetic(
            enu[0],
            enu[1],
            enu[2],
            self.lat_deg.to_radians(),
            self.lon_deg.to_radians(),
            self.alt_m,
            map_3d::Ellipsoid::WGS84,
        );
        (lat.to_degrees(), lon.to_degrees(), alt)
    }

    /// The swarm-frame ENU position (m) and velocity (m/s) of a GLOBAL_POSITION_INT:
    /// lat/lon in 1e-7 degrees, alt in mm, vx/vy/vz in cm/s NED.
    ///
    /// The velocity is rotated NED → ENU only: over a swarm's extent (km)
    /// the frames' rotation differs by under 1e-3 rad.
    pub fn global_int_to_enu(&self, lat_e7: i32, lon_e7: i32, alt_mm: i32, v_cm_s: [i16; 3]) -> ([f64; 3], [f64; 3]) {
        let p = self.to_enu(f64::from(lat_e7) * 1e-7, f64::from(lon_e7) * 1e-7, f64::from(alt_mm) * 1e-3);
        let v = ned_to_enu([f64::from(v_cm_s[0]) * 0.01, f64::from(v_cm_s[1]) * 0.01, f64::from(v_cm_s[2]) * 0.01]);
        (p, v)
    }
}

/// How a vehicle's own local frame is placed in the swarm frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Origin {
    /// (a) The ENU position (m) of the vehicle's EKF origin in the swarm frame,
    /// added to its LOCAL_POSITION_NED (turned into ENU).
    LocalOffset([f64; 3]),
    /// (b) GLOBAL_POSITION_INT about this reference point.
    Global(GeoReference),
}

impl Origin {
    /// The swarm-frame ENU position of a LOCAL_POSITION_NED position under mode (a):
    /// `offset + ned_to_enu(ned)`.
    pub fn local_to_swarm(offset: [f64; 3], ned: [f64; 3]) -> [f64; 3] {
        let e = ned_to_enu(ned);
        [offset[0] + e[0], offset[1] + e[1], offset[2] + e[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enu_ned_swaps_and_negates() {
        assert_eq!(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert_eq!(ned_to_enu(enu_to_ned([1.5, -2.0, 7.0])), [1.5, -2.0, 7.0]);
        // East in ENU is the second axis (east) of NED.
        assert_eq!(enu_to_ned([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]);
    }

    #[test]
    fn local_offset_adds_in_enu() {
        // 10 m north, 2 m up of an origin at (5, -3, 0) ENU.
        assert_eq!(Origin::local_to_swarm([5.0, -3.0, 0.0], [10.0, 0.0, -2.0]), [5.0, 7.0, 2.0]);
    }

    #[test]
    fn one_degree_of_latitude_at_the_equator() {
        // The closed form for a point at latitude φ on the meridian of a reference
        // at (0, 0, 0): ECEF (N cos φ, 0, N (1 − e²) sin φ), N = a / √(1 − e² sin² φ),
        // so north = N (1 − e²) sin φ and up = N cos φ − a. For φ = 1° that is
        // 110 568.7 m north (the meridian arc of the degree is 110 574 m).
        let (a, f) = (6_378_137.0_f64, 1.0 / 298.257223563);
        let e2 = f * (2.0 - f);
        let phi = 1.0_f64.to_radians();
        let n = a / (1.0 - e2 * phi.sin().powi(2)).sqrt();
        let r = GeoReference { lat_deg: 0.0, lon_deg: 0.0, alt_m: 0.0 };
        let p = r.to_enu(1.0, 0.0, 0.0);
        assert!((p[1] - n * (1.0 - e2) * phi.sin()).abs() < 1e-3, "{p:?}");
        assert!((p[2] - (n * phi.cos() - a)).abs() < 1e-3, "{p:?}");
        assert!(p[0].abs() < 1e-6);
        assert!((p[1] - 110_574.0).abs() < 10.0, "about 111 km per degree: {p:?}");
        // One degree of longitude on the equator: east = a sin 1°.
        let q = r.to_enu(0.0, 1.0, 0.0);
        assert!((q[0] - a * phi.sin()).abs() < 1e-3, "{q:?}");
    }

    #[test]
    fn small_offsets_match_the_local_radii() {
        // Zürich: 100 m north and 50 m east by the WGS-84 radii of curvature.
        let r = GeoReference { lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0 };
        let lat0 = r.lat_deg.to_radians();
        let (a, f) = (6_378_137.0_f64, 1.0 / 298.257223563);
        let e2 = f * (2.0 - f);
        let w = (1.0 - e2 * lat0.sin().powi(2)).sqrt();
        let rn = a / w;
        let rm = a * (1.0 - e2) / w.powi(3);
        let lat = r.lat_deg + (100.0 / (rm + r.alt_m)).to_degrees();
        let lon = r.lon_deg + (50.0 / ((rn + r.alt_m) * lat0.cos())).to_degrees();
        let p = r.to_enu(lat, lon, r.alt_m + 10.0);
        assert!((p[0] - 50.0).abs() < 0.01 && (p[1] - 100.0).abs() < 0.01 && (p[2] - 10.0).abs() < 0.01, "{p:?}");
    }

    #[test]
    fn geodetic_round_trip() {
        let r = GeoReference { lat_deg: -33.9, lon_deg: 151.2, alt_m: 40.0 };
        for enu in [[0.0, 0.0, 0.0], [120.0, -340.0, 55.0], [-2000.0, 1500.0, -10.0]] {
            let (lat, lon, alt) = r.to_geodetic(enu);
            let back = r.to_enu(lat, lon, alt);
            for k in 0..3 {
                assert!((back[k] - enu[k]).abs() < 1e-3, "{enu:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn global_int_units() {
        let r = GeoReference { lat_deg: 47.0, lon_deg: 8.0, alt_m: 500.0 };
        let (p, v) = r.global_int_to_enu(470_000_000, 80_000_000, 510_000, [100, -200, 50]);
        assert!(p[0].abs() < 1e-3 && p[1].abs() < 1e-3 && (p[2] - 10.0).abs() < 1e-3, "{p:?}");
        assert_eq!(v, [-2.0, 1.0, -0.5]);
    }
}
