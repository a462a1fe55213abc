//! The landing and return-to-launch phases: fly to the landing point at altitude, descend,
//! and for RTL climb to the return altitude and fly home first.

use nalgebra::{Vector2, Vector3};

use super::{GROUND_PUSH_M, Guidance, ModeState, Navigator};
use crate::nav::shaper::{ShaperLimits, ShaperTarget};
use crate::nav::types::VehicleState;

/// Steps of a landing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LandPhase {
    /// Not begun: fly to `ne` first if given and far.
    Start { ne: Option<Vector2<f32>> },
    /// Flying to the landing point at the current altitude.
    Transit { target: Vector3<f32> },
    /// Descending over `ne`.
    Descend { ne: Vector2<f32> },
}

/// Steps of an RTL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum RtlPhase {
    Start,
    Climb { target: Vector3<f32> },
    Return { target: Vector3<f32> },
    Land(LandPhase),
}

impl Navigator {
    pub(super) fn land_step(&mut self, phase: LandPhase, vs: &VehicleState) -> (Guidance, LandPhase) {
        let auto = self.cfg.auto_limits(self.cruise_speed_m_s());
        let mut phase = phase;
        if let LandPhase::Start { ne } = phase {
            let stop = self.shaper.stop_point(&auto);
            phase = match ne {
                Some(ne) if (ne - vs.pos_ned_m.xy()).norm() > self.cfg.accept_radius_m => {
                    LandPhase::Transit { target: Vector3::new(ne.x, ne.y, stop.z) }
                }
                Some(ne) => LandPhase::Descend { ne },
                None => LandPhase::Descend { ne: stop.xy() },
            };
        }
        if let LandPhase::Transit { target } = phase {
            if Self::xy_reached(&target, vs, self.cfg.accept_radius_m) {
                phase = LandPhase::Descend { ne: target.xy() };
            } else {
                return (Guidance::Shaped(ShaperTarget::Position(target), auto), phase);
            }
        }
        let ne = match phase {
            LandPhase::Descend { ne } => ne,
            _ => vs.pos_ned_m.xy(),
        };
        let lim = ShaperLimits { dn_m_s: auto.dn_m_s.max(self.cfg.land_speed_m_s), ..auto };
        let vz = self.cfg.land_descent_speed(self.home_z() - vs.pos_ned_m.z);
        let target =
            ShaperTarget::Descend { ne_m: ne, vz_m_s: vz, floor_z_ned_m: vs.pos_ned_m.z + GROUND_PUSH_M };
        (Guidance::Shaped(target, lim), phase)
    }

    /// The altitude over home RTL returns at from `dist_m` away, PX4's
    /// `calculate_return_alt_from_cone_half_angle`: within NAV_ACC_RAD twice the distance;
    /// else the cone's height `d / tan(half-angle)`, at most RTL_RETURN_ALT and at least
    /// 2 NAV_ACC_RAD (so it does not skim the ground). The caller keeps the current altitude if higher.
    pub(super) fn rtl_return_alt_m(&self, dist_m: f32) -> f32 {
        let c = &self.cfg;
        if dist_m <= c.accept_radius_m {
            return 2.0 * dist_m;
        }
        let alt = match c.rtl_cone_half_angle_rad {
            Some(a) => (dist_m / libm::tanf(a)).min(c.rtl_return_alt_m),
            None => c.rtl_return_alt_m,
        };
        alt.max(2.0 * c.accept_radius_m)
    }

    pub(super) fn rtl_step(&mut self, phase: RtlPhase, vs: &VehicleState) -> Guidance {
        let auto = self.cfg.auto_limits(self.cruise_speed_m_s());
        let home = self.home_ned_m.unwrap_or(Vector3::new(vs.pos_ned_m.x, vs.pos_ned_m.y, 0.0));
        // Home or the closest rally point, chosen when the RTL starts (PX4 RTL_TYPE 0).
        if phase == RtlPhase::Start {
            self.geofence.rtl_dest = Some(self.rtl_destination(&home, &vs.pos_ned_m));
        }
        let home = self.geofence.rtl_dest.unwrap_or(home);
        let mut phase = phase;
        if phase == RtlPhase::Start {
            if self.detector.landed() {
                // RTL on the ground stays there.
                return Guidance::GroundIdle;
            }
            let stop = self.shaper.stop_point(&auto);
            // Return at the higher of the current and the return altitude (as PX4).
            let z_ret = stop.z.min(home.z - self.rtl_return_alt_m((stop - home).xy().norm()));
            phase = if stop.z - z_ret > self.cfg.alt_accept_m {
                RtlPhase::Climb { target: Vector3::new(stop.x, stop.y, z_ret) }
            } else {
                RtlPhase::Return { target: Vector3::new(home.x, home.y, z_ret) }
            };
        }
        if let RtlPhase::Climb { target } = phase {
            if self.alt_reached(target.z, vs) {
                phase = RtlPhase::Return { target: Vector3::new(home.x, home.y, target.z) };
            } else {
                self.mode = ModeState::Rtl(phase);
                return Guidance::Shaped(ShaperTarget::Position(target), auto);
            }
        }
        if let RtlPhase::Return { target } = phase {
            let descend_z = home.z - self.cfg.rtl_descend_alt_m;
            if Self::xy_reached(&target, vs, self.cfg.accept_radius_m)
                && vs.pos_ned_m.z < descend_z - self.cfg.alt_accept_m
            {
                // Above RTL_DESCEND_ALT over home: come down to it at the auto speeds first (PX4).
                let target = Vector3::new(home.x, home.y, descend_z);
                self.mode = ModeState::Rtl(RtlPhase::Return { target });
                return Guidance::Shaped(ShaperTarget::Position(target), auto);
            }
            if Self::xy_reached(&target, vs, self.cfg.accept_radius_m) {
                phase = RtlPhase::Land(LandPhase::Start { ne: Some(home.xy()) });
            } else {
                self.mode = ModeState::Rtl(phase);
                return Guidance::Shaped(ShaperTarget::Position(target), auto);
            }
        }
        let land = match phase {
            RtlPhase::Land(p) => p,
            _ => LandPhase::Start { ne: Some(home.xy()) },
        };
        let (g, p) = self.land_step(land, vs);
        self.mode = ModeState::Rtl(RtlPhase::Land(p));
        g
    }
}
