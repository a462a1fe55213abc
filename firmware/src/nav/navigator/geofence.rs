//! The navigator's side of the geofence ([`crate::nav::fence`]): every target is checked before
//! it is accepted, and the vehicle's state every step (a breach is acted on in the step that
//! sees it, so within one 10 ms period).

use nalgebra::Vector3;

use super::{ModeState, Navigator};
use crate::nav::fence::{Fence, FenceAction, FenceViolation, RallyPoints};
use crate::nav::mission::{Mission, MissionItem};
use crate::nav::mode::FlightMode;
use crate::nav::types::{NavEvent, NavRefusal, VehicleState};

impl Navigator {
    /// Replace the geofence (after an upload or a plan file; the MAVLink layer validated the
    /// items). A vehicle already outside the new fence in the air is in breach at the next step.
    pub fn load_fence(&mut self, fence: &Fence) {
        self.geofence.fence = fence.clone();
    }

    /// Replace the rally points.
    pub fn load_rally(&mut self, rally: &RallyPoints) {
        self.geofence.rally = rally.clone();
    }

    /// The geofence shapes.
    pub fn fence(&self) -> &Fence {
        &self.geofence.fence
    }

    /// The rally points.
    pub fn rally_points(&self) -> &RallyPoints {
        &self.geofence.rally
    }

    /// The geofence breach in force (in the air, outside), if any.
    pub fn fence_breach(&self) -> Option<FenceViolation> {
        self.geofence.breach
    }

    /// A fence rule is in force (a shape, `GF_MAX_HOR_DIST` or `GF_MAX_VER_DIST`).
    pub fn fence_active(&self) -> bool {
        self.geofence.fence.is_active(&self.cfg.fence)
    }

    /// The fence's rules at `p` \[m, NED\], distances from home (the local origin before the
    /// first arming).
    pub fn check_fence(&self, p: &Vector3<f32>) -> Result<(), FenceViolation> {
        let home = self.home_ned_m.unwrap_or_else(Vector3::zeros);
        self.geofence.fence.check(&self.cfg.fence, &home, p)
    }

    /// Every position of `mission` inside the fence, or the first item that is not (PX4
    /// refuses a mission that violates the fence). A takeoff is checked above home, a landing
    /// on the ground at its point.
    pub fn check_mission_fence(&self, mission: &Mission) -> Result<(), (usize, FenceViolation)> {
        let home = self.home_ned_m.unwrap_or_else(Vector3::zeros);
        for (i, item) in mission.items().iter().enumerate() {
            let p = match *item {
                MissionItem::Waypoint { pos_ned_m, .. }
                | MissionItem::LoiterTime { pos_ned_m: Some(pos_ned_m), .. } => pos_ned_m,
                MissionItem::Takeoff { alt_m } => Vector3::new(home.x, home.y, home.z - alt_m),
                MissionItem::Land { ne_m: Some(ne) } => Vector3::new(ne.x, ne.y, home.z),
                _ => continue,
            };
            self.check_fence(&p).map_err(|v| (i, v))?;
        }
        Ok(())
    }

    /// Refuse a target outside the fence (counted in [`NavStats::fence_refused`](super::NavStats)).
    pub(super) fn fence_target(&mut self, p: &Vector3<f32>) -> Result<(), NavRefusal> {
        self.check_fence(p).map_err(|v| {
            self.stats.fence_refused = self.stats.fence_refused.wrapping_add(1);
            NavRefusal::TargetOutsideFence(v)
        })
    }

    /// Pre-arm: inside the fence, unless `GF_ACTION` is 0 (PX4).
    pub(super) fn fence_prearm(&self, vs: &VehicleState) -> Result<(), NavRefusal> {
        if self.cfg.fence.action == FenceAction::None || !self.fence_active() {
            return Ok(());
        }
        self.check_fence(&vs.pos_ned_m).map_err(NavRefusal::OutsideFence)
    }

    /// The breach check of one step: armed and in the air, the first state outside raises the
    /// breach and takes `GF_ACTION`; back inside clears it.
    pub(super) fn fence_step(&mut self, vs: &VehicleState) {
        if !self.armed || self.detector.landed() || !self.fence_active() {
            self.geofence.breach = None;
            return;
        }
        let v = match self.check_fence(&vs.pos_ned_m) {
            Ok(()) => {
                self.geofence.breach = None;
                return;
            }
            Err(v) => v,
        };
        if self.geofence.breach.is_some() {
            return;
        }
        self.geofence.breach = Some(v);
        let action = self.cfg.fence.action;
        self.emit(NavEvent::GeofenceBreach(v, action));
        match action {
            FenceAction::None | FenceAction::Warning => {}
            FenceAction::Hold => {
                // Brake to the stop point and hold there (AUTO.LOITER), also from a Hold
                // flying to a reposition point.
                if self.mode() == FlightMode::Hold {
                    self.mode = ModeState::Hold { target: None, reposition: false };
                } else {
                    self.enter_mode(FlightMode::Hold);
                }
            }
            FenceAction::Rtl if self.home_ned_m.is_some() => {
                if self.mode() != FlightMode::Rtl {
                    self.enter_mode(FlightMode::Rtl);
                }
            }
            FenceAction::Rtl | FenceAction::Land => {
                if self.mode() != FlightMode::Land {
                    self.enter_mode(FlightMode::Land);
                }
            }
        }
    }

    /// RTL's destination (PX4 `RTL_TYPE` 0): the closest of `home` and the rally points to `from`,
    /// on the ground at home level.
    pub(super) fn rtl_destination(&self, home: &Vector3<f32>, from: &Vector3<f32>) -> Vector3<f32> {
        let p = self.geofence.rally.closest_safe_point(home, from);
        Vector3::new(p.x, p.y, home.z)
    }
}
