//! The navigator's configuration: every parameter it uses, read once from the table into a plain
//! struct. The mode machine, the shaper and the land detector read this struct, never
//! [`Params`].
//!
//! Altitudes are above home \[m\], positive up; speeds and accelerations are magnitudes; times
//! are in microseconds of the core's clock ([`plumb_hal::Instant`]).

use crate::params::{ParamId as P, Params};

use super::failsafe::FailsafeConfig;
use super::fence::FenceConfig;
use super::land_detector::LandDetectorConfig;
use super::shaper::ShaperLimits;

/// Every value the navigator uses, in SI units (times in µs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavConfig {
    /// Takeoff altitude when a takeoff gives none \[m\] (`MIS_TAKEOFF_ALT`).
    pub takeoff_alt_m: f32,
    /// RTL return altitude \[m\] (`RTL_RETURN_ALT`).
    pub rtl_return_alt_m: f32,
    /// Half-angle of the RTL cone \[rad\] (`RTL_CONE_ANG`); `None`: no cone (0).
    pub rtl_cone_half_angle_rad: Option<f32>,
    /// Altitude over home RTL comes down to before landing \[m\] (`RTL_DESCEND_ALT`).
    pub rtl_descend_alt_m: f32,
    /// Auto-disarm delay after landing \[µs\]; `None`: off (`COM_DISARM_LAND` ≤ 0).
    pub disarm_land_us: Option<u64>,
    /// Auto-disarm delay when armed without taking off \[µs\]; `None`: off (`COM_DISARM_PRFLT` ≤ 0).
    pub disarm_preflight_us: Option<u64>,
    /// Offboard setpoint loss timeout \[µs\] (`COM_OF_LOSS_T`).
    pub offboard_loss_us: u64,
    /// Largest tilt accepted by the pre-arm check \[rad\] (`PLB_ARM_TILT`).
    pub arm_tilt_max_rad: f32,
    /// Default horizontal cruise speed \[m/s\] (`MPC_XY_CRUISE`, capped at `MPC_XY_VEL_MAX`).
    pub xy_cruise_m_s: f32,
    /// Largest horizontal speed \[m/s\] (`MPC_XY_VEL_MAX`): offboard and speed-change cap.
    pub xy_vel_max_m_s: f32,
    /// Largest vertical speed \[m/s\] (`PLB_VZ_MAX`): offboard cap.
    pub z_vel_max_m_s: f32,
    /// Auto climb speed \[m/s\] (`MPC_Z_V_AUTO_UP`).
    pub z_up_auto_m_s: f32,
    /// Auto descent speed \[m/s\] (`MPC_Z_V_AUTO_DN`).
    pub z_dn_auto_m_s: f32,
    /// Takeoff climb speed \[m/s\] (`MPC_TKO_SPEED`).
    pub takeoff_speed_m_s: f32,
    /// Final landing descent speed \[m/s\] (`MPC_LAND_SPEED`).
    pub land_speed_m_s: f32,
    /// Above this altitude a landing descends at the auto descent speed \[m\] (`MPC_LAND_ALT1`).
    pub land_alt1_m: f32,
    /// Below this altitude a landing descends at the landing speed \[m\] (`MPC_LAND_ALT2`, ≤ alt1).
    pub land_alt2_m: f32,
    /// Horizontal path acceleration \[m/s²\] (`MPC_ACC_HOR`).
    pub acc_xy_m_s2: f32,
    /// Upward path acceleration \[m/s²\] (`MPC_ACC_UP_MAX`).
    pub acc_up_m_s2: f32,
    /// Downward path acceleration \[m/s²\] (`MPC_ACC_DOWN_MAX`).
    pub acc_dn_m_s2: f32,
    /// Natural frequency of the setpoint filter \[rad/s\] (`PLB_NAV_WN`).
    pub shaper_wn_rad_s: f32,
    /// Default horizontal acceptance radius \[m\] (`NAV_ACC_RAD`).
    pub accept_radius_m: f32,
    /// Vertical acceptance \[m\] (`NAV_MC_ALT_RAD`).
    pub alt_accept_m: f32,
    /// Land detector thresholds.
    pub land: LandDetectorConfig,
    /// Datalink and battery failsafes.
    pub failsafe: FailsafeConfig,
    /// Geofence settings (`GF_ACTION`, `GF_MAX_HOR_DIST`, `GF_MAX_VER_DIST`).
    pub fence: FenceConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self::from_params(&Params::new())
    }
}

/// Seconds to microseconds; `None` for a non-positive (disabled) delay.
fn delay_us(s: f32) -> Option<u64> {
    (s > 0.0).then(|| secs_to_us(s))
}

/// Seconds to microseconds, saturating (the table keeps `s` finite and small).
// Not inlined: NavConfig::from_params, a cold function, converts five times (issue 10).
#[inline(never)]
pub(super) fn secs_to_us(s: f32) -> u64 {
    let us = libm::roundf(s.max(0.0) * 1.0e6);
    if us.is_finite() { us as u64 } else { 0 }
}

impl NavConfig {
    /// Read the table. Every value is in range (the table enforces it), so this cannot fail; the
    /// few cross-parameter rules (cruise ≤ max speed, `MPC_LAND_ALT2` ≤ `MPC_LAND_ALT1`) are
    /// applied here.
    pub fn from_params(p: &Params) -> NavConfig {
        let deg = core::f32::consts::PI / 180.0;
        let v = |id: P| p.get(id);
        let xy_vel_max_m_s = v(P::MPC_XY_VEL_MAX);
        let land_alt1_m = v(P::MPC_LAND_ALT1);
        NavConfig {
            takeoff_alt_m: v(P::MIS_TAKEOFF_ALT),
            rtl_return_alt_m: v(P::RTL_RETURN_ALT),
            // PX4 constrains the half-angle to 1..89° (`rtl.cpp`); 90° leaves the 2 NAV_ACC_RAD floor.
            rtl_cone_half_angle_rad: (v(P::RTL_CONE_ANG) > 0.0)
                .then(|| crate::math::clamp(v(P::RTL_CONE_ANG), 1.0, 89.0) * deg),
            rtl_descend_alt_m: v(P::RTL_DESCEND_ALT),
            disarm_land_us: delay_us(v(P::COM_DISARM_LAND)),
            disarm_preflight_us: delay_us(v(P::COM_DISARM_PRFLT)),
            offboard_loss_us: secs_to_us(v(P::COM_OF_LOSS_T)),
            arm_tilt_max_rad: v(P::PLB_ARM_TILT) * deg,
            xy_cruise_m_s: v(P::MPC_XY_CRUISE).min(xy_vel_max_m_s),
            xy_vel_max_m_s,
            z_vel_max_m_s: v(P::PLB_VZ_MAX),
            z_up_auto_m_s: v(P::MPC_Z_V_AUTO_UP),
            z_dn_auto_m_s: v(P::MPC_Z_V_AUTO_DN),
            takeoff_speed_m_s: v(P::MPC_TKO_SPEED),
            land_speed_m_s: v(P::MPC_LAND_SPEED),
            land_alt1_m,
            land_alt2_m: v(P::MPC_LAND_ALT2).min(land_alt1_m),
            acc_xy_m_s2: v(P::MPC_ACC_HOR),
            acc_up_m_s2: v(P::MPC_ACC_UP_MAX),
            acc_dn_m_s2: v(P::MPC_ACC_DOWN_MAX),
            shaper_wn_rad_s: v(P::PLB_NAV_WN),
            accept_radius_m: v(P::NAV_ACC_RAD),
            alt_accept_m: v(P::NAV_MC_ALT_RAD),
            land: LandDetectorConfig {
                z_vel_max_m_s: v(P::LNDMC_Z_VEL_MAX),
                xy_vel_max_m_s: v(P::LNDMC_XY_VEL_MAX),
                low_thrust_frac: v(P::LNDMC_LOW_T_THR),
                trigger_us: secs_to_us(v(P::LNDMC_TRIG_TIME)),
            },
            failsafe: FailsafeConfig::from_params(p),
            fence: FenceConfig::from_params(p),
        }
    }

    /// Path limits of auto flight at horizontal speed `xy_m_s` (cruise or a speed change).
    // Not inlined: six callers in the navigator (issue 10).
    #[inline(never)]
    pub fn auto_limits(&self, xy_m_s: f32) -> ShaperLimits {
        ShaperLimits {
            xy_m_s,
            up_m_s: self.z_up_auto_m_s,
            dn_m_s: self.z_dn_auto_m_s,
            acc_xy_m_s2: self.acc_xy_m_s2,
            acc_up_m_s2: self.acc_up_m_s2,
            acc_dn_m_s2: self.acc_dn_m_s2,
        }
    }

    /// Path limits of a takeoff climb.
    pub fn takeoff_limits(&self) -> ShaperLimits {
        ShaperLimits { up_m_s: self.takeoff_speed_m_s, ..self.auto_limits(self.xy_cruise_m_s) }
    }

    /// Path limits of offboard position and velocity setpoints (the vehicle's maxima).
    pub fn offboard_limits(&self) -> ShaperLimits {
        ShaperLimits {
            up_m_s: self.z_vel_max_m_s,
            dn_m_s: self.z_vel_max_m_s,
            ..self.auto_limits(self.xy_vel_max_m_s)
        }
    }

    /// Landing descent speed at altitude `alt_m` above home \[m/s\]: the auto descent speed above
    /// `MPC_LAND_ALT1`, the landing speed below `MPC_LAND_ALT2`, linear in between (as PX4).
    pub fn land_descent_speed(&self, alt_m: f32) -> f32 {
        let (hi, lo) = (self.land_alt1_m, self.land_alt2_m);
        let fast = self.z_dn_auto_m_s.max(self.land_speed_m_s);
        if alt_m.is_nan() || alt_m <= lo {
            // Also NaN: the slow speed is the safe one.
            self.land_speed_m_s
        } else if alt_m >= hi || hi <= lo {
            fast
        } else {
            self.land_speed_m_s + (fast - self.land_speed_m_s) * (alt_m - lo) / (hi - lo)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_match_px4_where_the_name_is_px4s() {
        let c = NavConfig::default();
        assert_eq!(c.takeoff_alt_m, 2.5);
        assert_eq!(c.rtl_return_alt_m, 60.0);
        assert_eq!(c.disarm_land_us, Some(2_000_000));
        assert_eq!(c.disarm_preflight_us, Some(10_000_000));
        assert_eq!(c.offboard_loss_us, 1_000_000);
        assert_eq!(c.land_speed_m_s, 0.7);
        assert!(c.xy_cruise_m_s <= c.xy_vel_max_m_s);
    }

    #[test]
    fn non_positive_disarm_delays_turn_auto_disarm_off() {
        let mut p = Params::new();
        assert_eq!(p.set(P::COM_DISARM_LAND, 0.0), Ok(()));
        assert_eq!(p.set(P::COM_DISARM_PRFLT, -1.0), Ok(()));
        let c = NavConfig::from_params(&p);
        assert_eq!(c.disarm_land_us, None);
        assert_eq!(c.disarm_preflight_us, None);
    }

    #[test]
    fn cruise_is_capped_at_the_maximum_speed() {
        let mut p = Params::new();
        assert_eq!(p.set(P::MPC_XY_CRUISE, 10.0), Ok(()));
        let c = NavConfig::from_params(&p);
        assert_eq!(c.xy_cruise_m_s, p.get(P::MPC_XY_VEL_MAX));
    }

    #[test]
    fn landing_speed_blends_between_the_two_altitudes() {
        let c = NavConfig::default();
        assert_eq!(c.land_descent_speed(50.0), c.z_dn_auto_m_s);
        assert_eq!(c.land_descent_speed(1.0), c.land_speed_m_s);
        assert_eq!(c.land_descent_speed(f32::NAN), c.land_speed_m_s);
        let mid = c.land_descent_speed(0.5 * (c.land_alt1_m + c.land_alt2_m));
        assert!((mid - 0.5 * (c.z_dn_auto_m_s + c.land_speed_m_s)).abs() < 1e-6);
    }
}
