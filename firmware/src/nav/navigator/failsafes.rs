//! The datalink and battery failsafes applied to the mode machine (the logic is
//! [`crate::nav::failsafe`]); the integrating layer reports heartbeats and the battery here.

use plumb_hal::Instant;

use super::Navigator;
use crate::nav::failsafe::{BatteryLevel, FlightContext, Reaction};
use crate::nav::types::{Failsafe, NavEvent};

impl Navigator {
    /// A ground station's (MAV_TYPE_GCS) heartbeat was received at `t`.
    pub fn gcs_heartbeat(&mut self, t: Instant) {
        self.failsafes.gcs_heartbeat(t);
    }

    /// The battery's remaining charge as a fraction in `[0, 1]`, as the board measures it
    /// (`None`: no monitor).
    pub fn set_battery_remaining(&mut self, remaining: Option<f32>) {
        self.failsafes.set_battery_remaining(remaining);
    }

    /// The battery level in force (only rises while armed).
    pub fn battery_level(&self) -> BatteryLevel {
        self.failsafes.battery_level()
    }

    /// No ground-station heartbeat for `COM_DL_LOSS_T` (after one was seen).
    pub fn datalink_lost(&self) -> bool {
        self.failsafes.link_lost()
    }

    /// The failsafe of the monitor in force: the battery at Critical or worse, then a datalink
    /// loss that was acted on.
    pub(super) fn monitor_failsafe(&self) -> Option<Failsafe> {
        let level = self.failsafes.battery_level();
        if level >= BatteryLevel::Critical {
            Some(Failsafe::Battery(level, Reaction::Continue))
        } else if self.failsafes.datalink_in_force() {
            Some(Failsafe::DatalinkLoss(Reaction::Continue))
        } else {
            None
        }
    }

    /// One period of the failsafe monitor; a reaction changes the mode at once.
    pub(super) fn run_failsafes(&mut self, now: Instant) {
        let ctx = FlightContext {
            armed: self.armed,
            in_air: !self.detector.landed(),
            mode: self.mode(),
            has_home: self.home_ned_m.is_some(),
        };
        let s = self.failsafes.step(&self.cfg.failsafe, &ctx, now);
        if s.datalink_regained {
            self.emit(NavEvent::DatalinkRegained);
        }
        let raised =
            [s.datalink_lost.map(Failsafe::DatalinkLoss), s.battery.map(|(l, r)| Failsafe::Battery(l, r))];
        for f in raised.into_iter().flatten() {
            self.emit(NavEvent::Failsafe(f));
            let reaction = match f {
                Failsafe::DatalinkLoss(r) | Failsafe::Battery(_, r) => r,
                _ => Reaction::Continue,
            };
            if let Some(m) = reaction.mode()
                && m != self.mode()
            {
                self.enter_mode(m);
            }
        }
    }
}
