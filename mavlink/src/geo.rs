//! Local NED ↔ global (WGS84 latitude/longitude, AMSL altitude) about home.
//!
//! Flat earth (equirectangular) about home with PX4's mean earth radius: good to centimetres
//! within a few kilometres of home, which is the range of a slung-payload multirotor.
//!
//! Latitude and longitude stay in MAVLink's integer degE7 here: the offsets from home are small,
//! so they are computed in f32 and added to the exact integer home, which keeps ~1 cm resolution
//! without f64 (software floating point on a Cortex-M4F).

/// Mean earth radius \[m\] (PX4 `CONSTANTS_RADIUS_OF_EARTH`).
pub const EARTH_RADIUS_M: f32 = 6_371_000.0;

/// degE7 per metre along a meridian: `1e7 * (180/π) / R`.
const DEG_E7_PER_M: f32 = 1.0e7 * (180.0 / core::f32::consts::PI) / EARTH_RADIUS_M;

/// Longitude span \[degE7\], for wrapping across the antimeridian.
const LON_SPAN_E7: i64 = 3_600_000_000;

/// Largest |latitude| \[degE7\]: 90°.
const LAT_MAX_E7: i32 = 900_000_000;

/// A latitude on Earth (±90°).
pub(crate) fn lat_ok(lat_e7: i32) -> bool {
    (-LAT_MAX_E7..=LAT_MAX_E7).contains(&lat_e7)
}

/// A mission position not on Earth cannot be projected: INVALID_PARAM5_X (latitude) or
/// INVALID_PARAM6_Y (longitude).
pub(crate) fn check_lat_lon(lat_e7: i32, lon_e7: i32) -> Result<(), crate::MissionError> {
    if !lat_ok(lat_e7) {
        return Err(crate::MissionError::InvalidX);
    }
    if lon_ok(lon_e7) { Ok(()) } else { Err(crate::MissionError::InvalidY) }
}

/// A longitude on Earth (±180°).
pub(crate) fn lon_ok(lon_e7: i32) -> bool {
    (-1_800_000_000..=1_800_000_000).contains(&lon_e7)
}

/// Smallest cos(latitude) used, so a home at a pole gives large but finite longitudes.
const MIN_COS_LAT: f32 = 1.0e-6;

/// A global position: latitude/longitude \[degE7\] and altitude above mean sea level \[m\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GlobalPosition {
    /// Latitude \[degE7\].
    pub lat_e7: i32,
    /// Longitude \[degE7\].
    pub lon_e7: i32,
    /// Altitude above mean sea level \[m\].
    pub alt_amsl_m: f32,
}

/// Home: the origin of the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Home {
    /// Latitude \[degE7\].
    pub lat_e7: i32,
    /// Longitude \[degE7\].
    pub lon_e7: i32,
    /// Altitude above mean sea level \[m\].
    pub alt_amsl_m: f32,
}

fn wrap_lon_e7(lon: i64) -> i32 {
    let half = LON_SPAN_E7 / 2;
    let wrapped = (lon + half).rem_euclid(LON_SPAN_E7) - half;
    i32::try_from(wrapped).unwrap_or(i32::MAX)
}

impl Home {
    /// Home from degrees (f64; for configuration, e.g. PX4_HOME_LAT/LON/ALT).
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, alt_amsl_m: f32) -> Self {
        // `as` saturates and maps NaN to 0: never panics.
        Self {
            lat_e7: libm::round(lat_deg * 1e7) as i32,
            lon_e7: libm::round(lon_deg * 1e7) as i32,
            alt_amsl_m,
        }
    }

    fn cos_lat(&self) -> f32 {
        let lat_rad = (self.lat_e7 as f32 * 1.0e-7).to_radians();
        libm::cosf(lat_rad).max(MIN_COS_LAT)
    }

    /// The global position of a local NED point \[m\].
    pub fn local_to_global(&self, pos_ned_m: [f32; 3]) -> GlobalPosition {
        let [north, east, down] = pos_ned_m;
        // `as` saturates (NaN → 0); the clamps keep the sums far from i64 overflow.
        let dlat = (libm::roundf(north * DEG_E7_PER_M) as i64).clamp(-LON_SPAN_E7, LON_SPAN_E7);
        let dlon =
            (libm::roundf(east * DEG_E7_PER_M / self.cos_lat()) as i64).clamp(-LON_SPAN_E7, LON_SPAN_E7);
        let lat = (i64::from(self.lat_e7) + dlat).clamp(-i64::from(LAT_MAX_E7), i64::from(LAT_MAX_E7));
        GlobalPosition {
            lat_e7: lat as i32, // clamped to ±90e7 above
            lon_e7: wrap_lon_e7(i64::from(self.lon_e7) + dlon),
            alt_amsl_m: self.alt_amsl_m - down,
        }
    }

    /// North and east \[m\] of a latitude/longitude \[degE7\] from home.
    pub fn north_east_m(&self, lat_e7: i32, lon_e7: i32) -> [f32; 2] {
        let dlat = i64::from(lat_e7) - i64::from(self.lat_e7);
        let dlon = i64::from(wrap_lon_e7(i64::from(lon_e7) - i64::from(self.lon_e7)));
        [dlat as f32 / DEG_E7_PER_M, dlon as f32 * self.cos_lat() / DEG_E7_PER_M]
    }

    /// The local NED point \[m\] of a global position.
    pub fn global_to_local(&self, p: &GlobalPosition) -> [f32; 3] {
        let [north, east] = self.north_east_m(p.lat_e7, p.lon_e7);
        [north, east, self.alt_amsl_m - p.alt_amsl_m]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// PX4 SITL default home (PX4_HOME_LAT/LON/ALT).
    const ZURICH: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };

    #[test]
    fn one_degree_of_latitude_is_r_times_pi_over_180() {
        let north_m = EARTH_RADIUS_M * core::f32::consts::PI / 180.0;
        let g = ZURICH.local_to_global([north_m, 0.0, -10.0]);
        assert!((g.lat_e7 - (ZURICH.lat_e7 + 10_000_000)).abs() <= 1);
        assert_eq!(g.lon_e7, ZURICH.lon_e7);
        assert_eq!(g.alt_amsl_m, 498.0);
    }

    #[test]
    fn east_offsets_grow_with_latitude() {
        let g = ZURICH.local_to_global([0.0, 100.0, 0.0]);
        let at_equator = Home { lat_e7: 0, ..ZURICH }.local_to_global([0.0, 100.0, 0.0]);
        let d_zurich = g.lon_e7 - ZURICH.lon_e7;
        let d_equator = at_equator.lon_e7 - ZURICH.lon_e7;
        let expected = d_equator as f32 / libm::cosf(47.397742f32.to_radians());
        assert!((d_zurich as f32 - expected).abs() < 2.0, "{d_zurich} vs {expected}");
    }

    #[test]
    fn longitude_wraps_at_the_antimeridian() {
        let home = Home { lat_e7: 0, lon_e7: 1_799_999_990, alt_amsl_m: 0.0 };
        let g = home.local_to_global([0.0, 10.0, 0.0]);
        assert!(g.lon_e7 < -1_799_999_000, "{}", g.lon_e7);
        let back = home.global_to_local(&g);
        assert!((back[1] - 10.0).abs() < 0.02);
    }

    proptest! {
        #[test]
        fn local_global_round_trip_within_two_centimetres(
            n in -5000.0f32..5000.0, e in -5000.0f32..5000.0, d in -500.0f32..50.0,
            lat in -800_000_000i32..800_000_000, lon in -1_800_000_000i32..1_800_000_000,
        ) {
            let home = Home { lat_e7: lat, lon_e7: lon, alt_amsl_m: 300.0 };
            let back = home.global_to_local(&home.local_to_global([n, e, d]));
            // 1 degE7 of rounding is 1.1 cm north, and ≤ 1.1 cm / cos(80°) = 6.4 cm east.
            let tol_e = 0.02 / libm::cosf((lat as f32 * 1e-7).to_radians());
            prop_assert!((back[0] - n).abs() < 0.02, "north {} vs {}", back[0], n);
            prop_assert!((back[1] - e).abs() < tol_e, "east {} vs {}", back[1], e);
            prop_assert!((back[2] - d).abs() < 1e-3);
        }

        #[test]
        fn projection_never_panics(n: f32, e: f32, d: f32, lat: i32, lon: i32, alt: f32) {
            let home = Home { lat_e7: lat, lon_e7: lon, alt_amsl_m: alt };
            let g = home.local_to_global([n, e, d]);
            let _ = home.global_to_local(&g);
        }
    }
}
