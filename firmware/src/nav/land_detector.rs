//! Land detector: is the vehicle on the ground?
//!
//! In the air → landed when the ground evidence lasts `LNDMC_TRIG_TIME`:
//!
//! ```text
//! |v_z| < LNDMC_Z_VEL_MAX  and  |v_xy| < LNDMC_XY_VEL_MAX
//!   and ( T̂/T_hover < LNDMC_LOW_T_THR  or  commanded down )
//! ```
//!
//! "Commanded down" is the navigator's own view: its setpoint descends faster than
//! `LNDMC_Z_VEL_MAX` or lies below the vehicle (a landing that stopped at the ground). A
//! hovering vehicle has hover thrust and is not commanded down, so it never lands; a vehicle
//! that sits on the ground while the setpoint goes on down does, even if the thrust estimate
//! is missing (NaN counts as "not low").
//!
//! Landed → in the air when the vehicle has climbed [`LIFTOFF_HEIGHT_M`] above the ground
//! level recorded while it was landed and at rest. A disarmed vehicle is landed.

use plumb_hal::Instant;

/// Climb above the recorded ground level that declares a liftoff \[m\].
pub const LIFTOFF_HEIGHT_M: f32 = 0.3;

/// Thresholds (from `LNDMC_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandDetectorConfig {
    /// Largest vertical speed on the ground \[m/s\].
    pub z_vel_max_m_s: f32,
    /// Largest horizontal speed on the ground \[m/s\].
    pub xy_vel_max_m_s: f32,
    /// Low thrust, as a fraction of hover thrust.
    pub low_thrust_frac: f32,
    /// Dwell of the ground evidence \[µs\].
    pub trigger_us: u64,
}

/// What the detector looks at in one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandDetectorInput {
    /// Vehicle NED z \[m\].
    pub z_ned_m: f32,
    /// Vertical speed \[m/s, NED\].
    pub vz_m_s: f32,
    /// Horizontal speed \[m/s\].
    pub speed_xy_m_s: f32,
    /// Achieved thrust over hover thrust; NaN if unknown.
    pub thrust_hover_frac: f32,
    /// The navigator's setpoint is taking the vehicle down.
    pub commanded_down: bool,
    /// Motors armed.
    pub armed: bool,
}

/// A change of the landed state in one period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandTransition {
    /// Landing detected.
    Touchdown,
    /// Liftoff detected.
    Liftoff,
}

/// The detector's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandDetector {
    landed: bool,
    evidence_since: Option<Instant>,
    ground_z_ned_m: f32,
}

impl Default for LandDetector {
    fn default() -> Self {
        Self::new()
    }
}

impl LandDetector {
    /// Landed, ground level unknown until the first finite sample.
    pub fn new() -> Self {
        Self { landed: true, evidence_since: None, ground_z_ned_m: f32::NAN }
    }

    /// On the ground.
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// The ground level last recorded while landed \[m, NED z\] (NaN before any sample).
    pub fn ground_z_ned_m(&self) -> f32 {
        self.ground_z_ned_m
    }

    /// Declare the vehicle airborne (a start in hover).
    pub fn set_airborne(&mut self) {
        self.landed = false;
        self.evidence_since = None;
    }

    /// One period at `now`.
    pub fn step(
        &mut self,
        i: &LandDetectorInput,
        cfg: &LandDetectorConfig,
        now: Instant,
    ) -> Option<LandTransition> {
        let at_rest = i.vz_m_s.abs() < cfg.z_vel_max_m_s;
        if !i.armed {
            let was_airborne = !self.landed;
            self.landed = true;
            self.evidence_since = None;
            if i.z_ned_m.is_finite() {
                self.ground_z_ned_m = i.z_ned_m;
            }
            return was_airborne.then_some(LandTransition::Touchdown);
        }
        if self.landed {
            if (at_rest || !self.ground_z_ned_m.is_finite()) && i.z_ned_m.is_finite() {
                self.ground_z_ned_m = i.z_ned_m;
            }
            if self.ground_z_ned_m - i.z_ned_m > LIFTOFF_HEIGHT_M {
                self.landed = false;
                self.evidence_since = None;
                return Some(LandTransition::Liftoff);
            }
            return None;
        }
        let low_thrust = i.thrust_hover_frac < cfg.low_thrust_frac;
        let evidence = at_rest && i.speed_xy_m_s < cfg.xy_vel_max_m_s && (low_thrust || i.commanded_down);
        if !evidence {
            self.evidence_since = None;
            return None;
        }
        let since = *self.evidence_since.get_or_insert(now);
        if now.micros_since(since) >= cfg.trigger_us {
            self.landed = true;
            self.evidence_since = None;
            self.ground_z_ned_m = i.z_ned_m;
            return Some(LandTransition::Touchdown);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::PERIOD_US;

    const CFG: LandDetectorConfig = LandDetectorConfig {
        z_vel_max_m_s: 0.25,
        xy_vel_max_m_s: 1.5,
        low_thrust_frac: 0.3,
        trigger_us: 1_000_000,
    };

    fn input(z: f32, vz: f32, thrust: f32, down: bool) -> LandDetectorInput {
        LandDetectorInput {
            z_ned_m: z,
            vz_m_s: vz,
            speed_xy_m_s: 0.0,
            thrust_hover_frac: thrust,
            commanded_down: down,
            armed: true,
        }
    }

    /// Run `n` periods of the same input; the period index of each transition.
    fn run(d: &mut LandDetector, i: &LandDetectorInput, t0: u64, n: u64) -> Option<(u64, LandTransition)> {
        let mut first = None;
        for k in 0..n {
            if let Some(tr) = d.step(i, &CFG, Instant::from_micros(t0 + k * PERIOD_US)) {
                first = first.or(Some((k, tr)));
            }
        }
        first
    }

    fn airborne() -> LandDetector {
        let mut d = LandDetector::new();
        d.set_airborne();
        d
    }

    #[test]
    fn hover_at_hover_thrust_is_never_landed() {
        let mut d = airborne();
        assert_eq!(run(&mut d, &input(-10.0, 0.0, 1.0, false), 0, 2000), None);
        assert!(!d.landed());
        // Unknown thrust is not low thrust.
        assert_eq!(run(&mut d, &input(-10.0, 0.0, f32::NAN, false), 0, 2000), None);
    }

    #[test]
    fn ground_contact_with_low_thrust_lands_after_the_dwell() {
        let mut d = airborne();
        let got = run(&mut d, &input(0.0, 0.0, 0.1, false), 0, 300);
        // Evidence from period 0; 1 s later, period 100.
        assert_eq!(got, Some((100, LandTransition::Touchdown)));
        assert!(d.landed());
        assert_eq!(d.ground_z_ned_m(), 0.0);
    }

    #[test]
    fn not_descending_while_commanded_down_lands_even_at_hover_thrust() {
        let mut d = airborne();
        assert_eq!(run(&mut d, &input(0.0, 0.02, 0.9, true), 0, 300), Some((100, LandTransition::Touchdown)));
    }

    #[test]
    fn descending_or_interrupted_evidence_does_not_land() {
        let mut d = airborne();
        assert_eq!(run(&mut d, &input(-3.0, 0.7, 0.8, true), 0, 500), None);
        // Evidence for 0.9 s, broken, then 0.9 s again: no touchdown.
        assert_eq!(run(&mut d, &input(0.0, 0.0, 0.1, false), 0, 90), None);
        assert_eq!(run(&mut d, &input(0.0, 0.5, 0.1, false), 900_000, 1), None);
        assert_eq!(run(&mut d, &input(0.0, 0.0, 0.1, false), 910_000, 90), None);
    }

    #[test]
    fn climbing_above_the_ground_level_is_a_liftoff_and_disarm_is_landed() {
        let mut d = LandDetector::new();
        assert!(d.landed());
        assert_eq!(d.step(&input(0.0, 0.0, 0.1, true), &CFG, Instant::from_micros(0)), None);
        assert_eq!(d.step(&input(-0.2, -0.5, 1.2, false), &CFG, Instant::from_micros(10_000)), None);
        assert_eq!(
            d.step(&input(-0.31, -0.5, 1.2, false), &CFG, Instant::from_micros(20_000)),
            Some(LandTransition::Liftoff)
        );
        let off = LandDetectorInput { armed: false, ..input(-5.0, 0.0, 0.0, false) };
        assert_eq!(d.step(&off, &CFG, Instant::from_micros(30_000)), Some(LandTransition::Touchdown));
        assert!(d.landed());
    }
}
