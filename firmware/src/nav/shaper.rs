//! Setpoint shaping: the navigator's targets become a smooth position reference with consistent
//! velocity and acceleration feed-forward, so that the slung payload is not jerked.
//!
//! Two stages, in the local NED frame:
//!
//! 1. **Path point** (the "carrot" `p_c`, `v_c`): an acceleration-limited point that moves toward
//!    the target. Each period it asks for the velocity `v_des` toward the target, of magnitude
//!    `min(s(u), √(2 a(u) d), d/dt)` (`d` the distance, `u` the direction, `s(u)` and `a(u)` the
//!    largest speed and braking acceleration along `u` inside the limits; the square root in
//!    its discrete form, so that the stop lands on the target), then moves `v_c` toward
//!    `v_des` by at most `MPC_ACC_HOR·dt` horizontally and `MPC_ACC_UP_MAX·dt` /
//!    `MPC_ACC_DOWN_MAX·dt` vertically (the whole step scaled, so that it keeps its direction). The velocity set
//!    `V = {|v_xy| ≤ v_xy,max, −v_up ≤ v_z ≤ v_dn}` is convex and both `v_c` and `v_des` stay in it,
//!    so **the path point never exceeds the speed limits** and its acceleration is bounded by
//!    the acceleration limits. Straight segments stay straight (the speed is scaled along `u`).
//! 2. **Command filter**: [`CommandFilter3`] (sheet (2.1)) on `p_c`, damping ζ = 1, natural
//!    frequency `PLB_NAV_WN`, magnitude unlimited, rate limit = the speed limit of each axis
//!    (horizontal cruise on x and y). Its value is the position setpoint, its rate the velocity
//!    feed-forward, and the difference of its rate over one period the acceleration
//!    feed-forward. With one sub-step (ω_n·dt ≤ 0.1, which `PLB_NAV_WN` ≤ 10 rad/s ensures),
//!    semi-implicit Euler makes `(p_k − p_{k−1})/dt = v_k` exactly, so the three are consistent.
//!
//! What the filter implies: with ζ = 1 the impulse response of the (discrete) filter is
//! non-negative with unit sum, so its output velocity and acceleration are convex combinations
//! of the path point's: **|v| ≤ cruise and |a| ≤ the acceleration limits carry over**, and the
//! rate limit never binds in normal use (it is a backstop). The acceleration of the path point
//! is piecewise constant; the filter turns each step Δa into a jerk of at most Δa·ω_n/e (ζ = 1),
//! so with the defaults (1 m/s², 2 rad/s) the jerk stays below 2·1·2/e ≈ 1.5 m/s³. The price is a
//! lag of `2ζ/ω_n` = 1 s behind the path point (2 m at 2 m/s).
//!
//! Numerics: a non-finite target holds the path point where it can stop; no function panics.

use nalgebra::{Vector2, Vector3};

use crate::cmd_filter::{CommandFilter3, FilterConfig};
use crate::math::finite3;
use crate::pos_ibks::PosRef;

/// Damping ratio of the setpoint filter: 1, the smallest with a non-negative impulse response.
pub const SHAPER_ZETA: f32 = 1.0;

/// The path point snaps onto a position target closer than this \[m\] ...
const SNAP_DIST_M: f32 = 1.0e-4;
/// ... when it is slower than this \[m/s\] (a jump this small is lost in the filter).
const SNAP_SPEED_M_S: f32 = 0.02;

/// Speed and acceleration limits of the path, all magnitudes and finite and positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaperLimits {
    /// Horizontal speed \[m/s\].
    pub xy_m_s: f32,
    /// Climb speed \[m/s\].
    pub up_m_s: f32,
    /// Descent speed \[m/s\].
    pub dn_m_s: f32,
    /// Horizontal acceleration \[m/s²\].
    pub acc_xy_m_s2: f32,
    /// Upward acceleration \[m/s²\].
    pub acc_up_m_s2: f32,
    /// Downward acceleration \[m/s²\].
    pub acc_dn_m_s2: f32,
}

/// `x` if finite and positive, else 0.1 (a small safe limit).
// Not inlined: six limits (issue 10).
#[inline(never)]
fn positive_or_small(x: f32) -> f32 {
    if x.is_finite() && x > 0.0 { x } else { 0.1 }
}

impl ShaperLimits {
    /// Limits with every non-finite or non-positive value replaced by a small safe one.
    // Not inlined: two callers (issue 10).
    #[inline(never)]
    fn sanitised(&self) -> ShaperLimits {
        let f = positive_or_small;
        ShaperLimits {
            xy_m_s: f(self.xy_m_s),
            up_m_s: f(self.up_m_s),
            dn_m_s: f(self.dn_m_s),
            acc_xy_m_s2: f(self.acc_xy_m_s2),
            acc_up_m_s2: f(self.acc_up_m_s2),
            acc_dn_m_s2: f(self.acc_dn_m_s2),
        }
    }

    /// Largest speed along the unit vector `u` inside the limits.
    fn speed_along(&self, u: &Vector3<f32>) -> f32 {
        let xy = crate::math::sqrt(u.x * u.x + u.y * u.y);
        let vert = if u.z < 0.0 { self.up_m_s } else { self.dn_m_s };
        ratio(self.xy_m_s, xy).min(ratio(vert, u.z.abs()))
    }

    /// Largest braking acceleration along the unit vector `u` inside the limits.
    fn brake_along(&self, u: &Vector3<f32>) -> f32 {
        let xy = crate::math::sqrt(u.x * u.x + u.y * u.y);
        ratio(self.acc_xy_m_s2, xy).min(ratio(self.acc_up_m_s2.min(self.acc_dn_m_s2), u.z.abs()))
    }

    /// `v` moved into the velocity set `V` (horizontal norm, then vertical interval).
    fn clamp_velocity(&self, v: &Vector3<f32>) -> Vector3<f32> {
        let xy = clamp_norm2(&v.xy(), self.xy_m_s);
        Vector3::new(xy.x, xy.y, v.z.max(-self.up_m_s).min(self.dn_m_s))
    }
}

/// The largest speed \[m/s\] from which the path point stops within `d_m` \[m\] braking at
/// `a_m_s2` \[m/s²\] in steps of `dt_s`: the discrete form of `√(2 a d)`. Stopping from
/// `n·a·dt` covers `a·dt²·n(n+1)/2` with semi-implicit Euler, so `n = √(1/4 + 2d/(a dt²)) − 1/2`;
/// tracking it needs exactly `a·dt` per step, and the stop lands on the target.
fn brake_speed(d_m: f32, a_m_s2: f32, dt_s: f32) -> f32 {
    let a_dt = a_m_s2 * dt_s;
    a_dt * (crate::math::sqrt(0.25 + 2.0 * d_m / (a_dt * dt_s)) - 0.5)
}

/// `lim / part`, or infinity when `part` is zero.
fn ratio(lim: f32, part: f32) -> f32 {
    if part > 1.0e-9 { lim / part } else { f32::INFINITY }
}

/// `v` scaled down to norm `max` if longer.
fn clamp_norm2(v: &Vector2<f32>, max: f32) -> Vector2<f32> {
    let n = v.norm();
    if n > max && n > 0.0 { v * (max / n) } else { *v }
}

/// What the path point moves toward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShaperTarget {
    /// Go to this point \[m, NED\] and stop there.
    Position(Vector3<f32>),
    /// Hold the horizontal position `ne_m` \[m, north-east\] and move vertically at `vz_m_s`
    /// \[m/s, positive down\], slowing to stop at `floor_z_ned_m` \[m\] (a landing).
    Descend {
        /// Horizontal position \[m\].
        ne_m: Vector2<f32>,
        /// Vertical speed \[m/s, NED\].
        vz_m_s: f32,
        /// Lowest point of the path \[m, NED z\].
        floor_z_ned_m: f32,
    },
    /// Move at this velocity \[m/s, NED\] (clamped to the limits).
    Velocity(Vector3<f32>),
}

/// The two-stage shaper of the module docs.
#[derive(Debug, Clone, Copy)]
pub struct Shaper {
    carrot_pos_ned_m: Vector3<f32>,
    carrot_vel_ned_m_s: Vector3<f32>,
    filter: CommandFilter3,
    last: PosRef,
}

impl Shaper {
    /// A shaper at rest at `pos_ned_m` (the origin if not finite).
    pub fn new(pos_ned_m: Vector3<f32>) -> Self {
        let mut s = Shaper {
            carrot_pos_ned_m: Vector3::zeros(),
            carrot_vel_ned_m_s: Vector3::zeros(),
            filter: CommandFilter3::new(Vector3::zeros()),
            last: PosRef::default(),
        };
        s.reset(pos_ned_m);
        s
    }

    /// Put both stages at rest at `pos_ned_m` (ignored if not finite).
    pub fn reset(&mut self, pos_ned_m: Vector3<f32>) {
        if !finite3(&pos_ned_m) {
            return;
        }
        self.carrot_pos_ned_m = pos_ned_m;
        self.carrot_vel_ned_m_s = Vector3::zeros();
        self.filter.reset(pos_ned_m);
        self.last = PosRef { pos_ned_m, vel_ned_m_s: Vector3::zeros(), acc_ned_m_s2: Vector3::zeros() };
    }

    /// The last reference produced.
    pub fn output(&self) -> &PosRef {
        &self.last
    }

    /// Where the path point stops if it brakes now within `lim` \[m, NED\]: the target that makes
    /// a hold start without a jump in acceleration (the braking profile asks for `v_c` itself).
    pub fn stop_point(&self, lim: &ShaperLimits) -> Vector3<f32> {
        let lim = lim.sanitised();
        let v = self.carrot_vel_ned_m_s;
        let speed = v.norm();
        if speed.is_nan() || speed <= 1.0e-6 {
            return self.carrot_pos_ned_m;
        }
        let u = v / speed;
        let a = lim.brake_along(&u);
        let p = self.carrot_pos_ned_m + u * (speed * speed / (2.0 * a));
        if finite3(&p) { p } else { self.carrot_pos_ned_m }
    }

    /// Take a reference as given (an offboard trajectory with its own feed-forward): the path
    /// point follows it and the filter rests on it, so that a later target starts from there.
    pub fn follow(&mut self, r: &PosRef) -> PosRef {
        if finite3(&r.pos_ned_m) && finite3(&r.vel_ned_m_s) && finite3(&r.acc_ned_m_s2) {
            self.carrot_pos_ned_m = r.pos_ned_m;
            self.carrot_vel_ned_m_s = r.vel_ned_m_s;
            self.filter.reset(r.pos_ned_m);
            self.last = *r;
        }
        self.last
    }

    /// The velocity the path point asks for this period.
    fn desired_velocity(&self, target: &ShaperTarget, lim: &ShaperLimits, dt_s: f32) -> Vector3<f32> {
        let p = self.carrot_pos_ned_m;
        match *target {
            ShaperTarget::Position(t) => {
                let e = t - p;
                let d = e.norm();
                if d.is_nan() || d <= 1.0e-6 {
                    return Vector3::zeros();
                }
                let u = e / d;
                let mag = lim.speed_along(&u).min(brake_speed(d, lim.brake_along(&u), dt_s)).min(d / dt_s);
                u * mag
            }
            ShaperTarget::Descend { ne_m, vz_m_s, floor_z_ned_m } => {
                let e = ne_m - p.xy();
                let d = e.norm();
                let v_xy = if d > 1.0e-6 {
                    e * (lim.xy_m_s.min(brake_speed(d, lim.acc_xy_m_s2, dt_s)).min(d / dt_s) / d)
                } else {
                    Vector2::zeros()
                };
                let mut vz = vz_m_s.max(-lim.up_m_s).min(lim.dn_m_s);
                if vz > 0.0 {
                    let room = (floor_z_ned_m - p.z).max(0.0);
                    vz = vz.min(brake_speed(room, lim.acc_up_m_s2, dt_s)).min(room / dt_s);
                }
                Vector3::new(v_xy.x, v_xy.y, vz)
            }
            ShaperTarget::Velocity(v) => lim.clamp_velocity(&v),
        }
    }

    fn target_is_finite(target: &ShaperTarget) -> bool {
        match target {
            ShaperTarget::Position(t) => finite3(t),
            ShaperTarget::Descend { ne_m, vz_m_s, floor_z_ned_m } => {
                ne_m.x.is_finite() && ne_m.y.is_finite() && vz_m_s.is_finite() && floor_z_ned_m.is_finite()
            }
            ShaperTarget::Velocity(v) => finite3(v),
        }
    }

    /// One period `dt_s` \[s\] toward `target` within `lim`, filter natural frequency `wn_rad_s`
    /// \[rad/s\]. Returns the shaped reference (also kept as [`output`](Self::output)).
    pub fn step(&mut self, target: &ShaperTarget, lim: &ShaperLimits, wn_rad_s: f32, dt_s: f32) -> PosRef {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return self.last;
        }
        let lim = lim.sanitised();
        let target = if Self::target_is_finite(target) {
            *target
        } else {
            ShaperTarget::Position(self.stop_point(&lim))
        };

        // 1. Path point: velocity toward v_des, acceleration-limited per horizontal/vertical.
        let v_des = self.desired_velocity(&target, &lim, dt_s);
        // Δv is scaled as a whole, so that a straight move accelerates along its line.
        let dv = v_des - self.carrot_vel_ned_m_s;
        // NED: a negative Δv_z accelerates upward.
        let acc_z = if dv.z < 0.0 { lim.acc_up_m_s2 } else { lim.acc_dn_m_s2 };
        let k = ratio(lim.acc_xy_m_s2 * dt_s, dv.xy().norm()).min(ratio(acc_z * dt_s, dv.z.abs())).min(1.0);
        let v = self.carrot_vel_ned_m_s + dv * k;
        let mut p = self.carrot_pos_ned_m + v * dt_s;
        let mut v = v;
        if let ShaperTarget::Position(t) = target
            && (t - p).norm() <= SNAP_DIST_M
            && v.norm() <= SNAP_SPEED_M_S
        {
            p = t;
            v = Vector3::zeros();
        }
        if !(finite3(&p) && finite3(&v)) {
            return self.last;
        }
        self.carrot_pos_ned_m = p;
        self.carrot_vel_ned_m_s = v;

        // 2. Command filter (2.1), ζ = 1; the rate limit never cuts a rate already reached.
        let wn = if wn_rad_s.is_finite() && wn_rad_s > 0.0 { wn_rad_s } else { 1.0 };
        let substeps = FilterConfig::substeps_for(wn, dt_s);
        let prev_vel = self.filter.rate();
        let axis_limit = [lim.xy_m_s, lim.xy_m_s, lim.up_m_s.max(lim.dn_m_s)];
        let rate_limits = [
            axis_limit[0].max(prev_vel.x.abs()),
            axis_limit[1].max(prev_vel.y.abs()),
            axis_limit[2].max(prev_vel.z.abs()),
        ];
        let cfg = rate_limits.map(|rate_limit| FilterConfig {
            wn_rad_s: wn,
            zeta: SHAPER_ZETA,
            mag_limit: f32::INFINITY,
            rate_limit,
            substeps,
        });
        let out = self.filter.step(&p, &cfg, dt_s);
        let r = PosRef {
            pos_ned_m: out.value,
            vel_ned_m_s: out.rate,
            acc_ned_m_s2: (out.rate - prev_vel) / dt_s,
        };
        if finite3(&r.pos_ned_m) && finite3(&r.vel_ned_m_s) && finite3(&r.acc_ned_m_s2) {
            self.last = r;
        }
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::DT_S;
    use std::vec::Vec;

    const LIM: ShaperLimits = ShaperLimits {
        xy_m_s: 2.0,
        up_m_s: 1.5,
        dn_m_s: 1.0,
        acc_xy_m_s2: 1.0,
        acc_up_m_s2: 1.0,
        acc_dn_m_s2: 1.0,
    };
    const WN: f32 = 2.0;

    fn run(s: &mut Shaper, target: ShaperTarget, secs: f32) -> Vec<PosRef> {
        (0..(secs / DT_S) as usize).map(|_| s.step(&target, &LIM, WN, DT_S)).collect()
    }

    #[test]
    fn filter_impulse_response_is_nonnegative_with_unit_sum() {
        // The bound |v| ≤ cruise rests on this: the discrete filter is a convex averager.
        let mut s = Shaper::new(Vector3::zeros());
        let cfg = [FilterConfig {
            wn_rad_s: WN,
            zeta: SHAPER_ZETA,
            mag_limit: f32::INFINITY,
            rate_limit: f32::INFINITY,
            substeps: 1,
        }; 3];
        let mut prev = 0.0f64;
        let mut sum = 0.0f64;
        for _ in 0..(30.0 / DT_S) as usize {
            // Unit step in; the impulse response is the difference of the step response.
            let y = f64::from(s.filter.step(&Vector3::new(1.0, 0.0, 0.0), &cfg, DT_S).value.x);
            let h = y - prev;
            // Past convergence y sits at 1 ± one ulp (1.2e-7) of f32.
            assert!(h >= -2.5e-7, "negative impulse response {h}");
            sum += h;
            prev = y;
        }
        assert!((sum - 1.0).abs() < 1e-4, "sum {sum}");
    }

    #[test]
    fn diagonal_move_stays_straight_and_within_the_speed_limits() {
        let mut s = Shaper::new(Vector3::zeros());
        let goal = Vector3::new(30.0, 40.0, -10.0);
        let out = run(&mut s, ShaperTarget::Position(goal), 60.0);
        for r in &out {
            let vxy = r.vel_ned_m_s.xy().norm();
            // Exact up to f32 rounding in the filter (≈ 1e-5 relative).
            assert!(vxy <= LIM.xy_m_s * (1.0 + 1e-4), "{vxy}");
            assert!(-r.vel_ned_m_s.z <= LIM.up_m_s * (1.0 + 1e-4));
            // Straight: the off-line distance of the setpoint stays tiny.
            let u = goal / goal.norm();
            let off = (r.pos_ned_m - u * r.pos_ned_m.dot(&u)).norm();
            assert!(off < 1e-3, "off the line by {off}");
            assert!(r.acc_ned_m_s2.xy().norm() <= LIM.acc_xy_m_s2 * (1.0 + 1e-3));
        }
        let last = out[out.len() - 1];
        assert!((last.pos_ned_m - goal).norm() < 1e-3, "{:?}", last.pos_ned_m);
        assert!(last.vel_ned_m_s.norm() < 1e-3);
    }

    #[test]
    fn reaching_a_target_does_not_overshoot() {
        let mut s = Shaper::new(Vector3::zeros());
        let out = run(&mut s, ShaperTarget::Position(Vector3::new(10.0, 0.0, 0.0)), 30.0);
        let peak = out.iter().map(|r| r.pos_ned_m.x).fold(f32::MIN, f32::max);
        assert!(peak <= 10.0 + 1e-4, "peak {peak}");
        assert!(out.iter().all(|r| r.vel_ned_m_s.x >= -1e-5));
    }

    #[test]
    fn stop_point_brakes_without_an_acceleration_jump() {
        let mut s = Shaper::new(Vector3::zeros());
        let out = run(&mut s, ShaperTarget::Position(Vector3::new(100.0, 0.0, 0.0)), 10.0);
        let before = out[out.len() - 1];
        let stop = s.stop_point(&LIM);
        let after = s.step(&ShaperTarget::Position(stop), &LIM, WN, DT_S);
        assert!((after.acc_ned_m_s2 - before.acc_ned_m_s2).norm() < 0.05, "{before:?} {after:?}");
        let rest = run(&mut s, ShaperTarget::Position(stop), 20.0);
        let last = rest[rest.len() - 1];
        assert!((last.pos_ned_m - stop).norm() < 1e-3);
        assert!(rest.iter().all(|r| r.pos_ned_m.x <= stop.x + 1e-4));
    }

    #[test]
    fn descend_stops_at_the_floor() {
        let mut s = Shaper::new(Vector3::new(0.0, 0.0, -5.0));
        let t = ShaperTarget::Descend { ne_m: Vector2::zeros(), vz_m_s: 0.7, floor_z_ned_m: 1.0 };
        let out = run(&mut s, t, 30.0);
        let max_vz = out.iter().map(|r| r.vel_ned_m_s.z).fold(f32::MIN, f32::max);
        assert!(max_vz <= 0.7 + 1e-5);
        let last = out[out.len() - 1];
        assert!((last.pos_ned_m.z - 1.0).abs() < 1e-3 && last.pos_ned_m.z <= 1.0 + 1e-4, "{last:?}");
    }

    #[test]
    fn non_finite_target_holds_and_state_stays_finite() {
        let mut s = Shaper::new(Vector3::new(1.0, 2.0, -3.0));
        for t in [
            ShaperTarget::Position(Vector3::new(f32::NAN, 0.0, 0.0)),
            ShaperTarget::Velocity(Vector3::new(0.0, f32::INFINITY, 0.0)),
            ShaperTarget::Descend { ne_m: Vector2::zeros(), vz_m_s: f32::NAN, floor_z_ned_m: 0.0 },
        ] {
            let r = s.step(&t, &LIM, WN, DT_S);
            assert!(finite3(&r.pos_ned_m) && finite3(&r.vel_ned_m_s) && finite3(&r.acc_ned_m_s2));
            assert!((r.pos_ned_m - Vector3::new(1.0, 2.0, -3.0)).norm() < 1e-6);
        }
        let bad = ShaperLimits { xy_m_s: f32::NAN, acc_xy_m_s2: -1.0, ..LIM };
        let r = s.step(&ShaperTarget::Position(Vector3::zeros()), &bad, f32::NAN, DT_S);
        assert!(finite3(&r.pos_ned_m));
        s.reset(Vector3::new(f32::NAN, 0.0, 0.0));
        assert!(finite3(&s.output().pos_ned_m));
    }
}
