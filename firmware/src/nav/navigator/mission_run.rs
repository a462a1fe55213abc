//! The mission runner: one item after the other, each through its phases (implicit takeoff,
//! transit, wait, land), with `MISSION_ITEM_REACHED` for navigation items as PX4 sends it.

use nalgebra::Vector3;
use plumb_hal::Instant;

use super::land::LandPhase;
use super::{Guidance, Navigator};
use crate::nav::mission::{MAX_JUMPS, MISSION_CAPACITY, MissionItem};
use crate::nav::mode::FlightMode;
use crate::nav::shaper::ShaperTarget;
use crate::nav::types::{NavEvent, VehicleState};

/// Steps of one mission item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum ItemPhase {
    Start,
    /// Climbing from the ground before an item that needs the air.
    ImplicitTakeoff {
        target: Vector3<f32>,
    },
    /// A Takeoff item.
    Takeoff {
        target: Vector3<f32>,
    },
    /// Flying to a point; then wait `hold_s`.
    Transit {
        target: Vector3<f32>,
        radius_m: f32,
        hold_s: f32,
    },
    /// Waiting at a point.
    Wait {
        target: Vector3<f32>,
        until: Instant,
    },
    /// A Land item.
    Land(LandPhase),
}

/// Where the mission is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MissionExec {
    pub(super) current: u16,
    pub(super) phase: ItemPhase,
    pub(super) started: bool,
    pub(super) complete: bool,
    /// Where to loiter once complete.
    pub(super) hold: Option<Vector3<f32>>,
    /// The sprayer as the last Spray item left it.
    pub(super) spray: bool,
    /// Jumps taken so far, by jump slot ([`crate::nav::Mission::jump_slot`]).
    pub(super) jumps: [u16; MAX_JUMPS],
}

impl MissionExec {
    pub(super) const fn new() -> Self {
        Self {
            current: 0,
            phase: ItemPhase::Start,
            started: false,
            complete: false,
            hold: None,
            spray: false,
            jumps: [0; MAX_JUMPS],
        }
    }
}

/// Upper bound of item transitions in one period (every DO item passes without a period).
const MISSION_STEPS_PER_PERIOD: usize = 4 * MISSION_CAPACITY + 8;

impl Navigator {
    /// Entering Mission (or arming in it): a complete mission restarts when on the ground, as
    /// PX4 resets a finished mission after landing; otherwise the current item (re)begins.
    pub(super) fn mission_enter(&mut self) {
        if self.exec.complete && (self.detector.landed() || !self.armed) {
            self.exec = MissionExec::new();
            self.speed_override_m_s = None;
            self.emit(NavEvent::MissionCurrent(0));
        }
        self.exec.phase = ItemPhase::Start;
    }

    /// Item `idx` is done: report it (navigation items only, as PX4) and move on.
    pub(super) fn item_done(&mut self, idx: u16) {
        if self.mission.get(usize::from(idx)).is_some_and(MissionItem::is_nav) {
            self.emit(NavEvent::MissionItemReached(idx));
        }
        self.advance();
    }

    pub(super) fn advance(&mut self) {
        self.exec.phase = ItemPhase::Start;
        let next = self.exec.current.saturating_add(1);
        if usize::from(next) >= self.mission.len() {
            self.exec.complete = true;
            self.exec.hold = None;
            self.emit(NavEvent::MissionComplete);
        } else {
            self.exec.current = next;
            self.emit(NavEvent::MissionCurrent(next));
        }
    }

    /// The first phase of `item`.
    pub(super) fn begin_item(
        &mut self,
        item: MissionItem,
        vs: &VehicleState,
        now: Instant,
    ) -> Option<ItemPhase> {
        let auto = self.cfg.auto_limits(self.cruise_speed_m_s());
        let landed = self.detector.landed();
        let here = if landed { vs.pos_ned_m } else { self.shaper.stop_point(&auto) };
        let takeoff_z = self.home_z() - self.cfg.takeoff_alt_m;
        // Items that need the air start with a takeoff when landed (PX4 does the same).
        let climb_first = |target: &Vector3<f32>| ItemPhase::ImplicitTakeoff {
            target: Vector3::new(vs.pos_ned_m.x, vs.pos_ned_m.y, takeoff_z.min(target.z)),
        };
        match item {
            MissionItem::Waypoint { pos_ned_m, hold_s, accept_radius_m, yaw_rad } => {
                if landed {
                    return Some(climb_first(&pos_ned_m));
                }
                if let Some(y) = yaw_rad {
                    self.yaw_rad = y;
                }
                let radius_m = accept_radius_m.unwrap_or(self.cfg.accept_radius_m);
                Some(ItemPhase::Transit { target: pos_ned_m, radius_m, hold_s })
            }
            MissionItem::Takeoff { alt_m } => {
                Some(ItemPhase::Takeoff { target: Vector3::new(here.x, here.y, self.home_z() - alt_m) })
            }
            MissionItem::Land { ne_m } => (!landed).then_some(ItemPhase::Land(LandPhase::Start { ne: ne_m })),
            MissionItem::ReturnToLaunch => {
                self.exec.complete = true;
                self.exec.hold = None;
                self.emit(NavEvent::MissionComplete);
                self.enter_mode(FlightMode::Rtl);
                None
            }
            MissionItem::ChangeSpeed { speed_m_s } => {
                self.speed_override_m_s = Some(speed_m_s.min(self.cfg.xy_vel_max_m_s));
                None
            }
            MissionItem::Spray { on } => {
                self.exec.spray = on;
                None
            }
            // Jumps are taken in `mission_step`; one that is not taken passes like a marker.
            MissionItem::Jump { .. } | MissionItem::LandStart | MissionItem::Ignored => None,
            MissionItem::LoiterTime { time_s, pos_ned_m } => match pos_ned_m {
                Some(p) if landed => Some(climb_first(&p)),
                Some(p) => {
                    Some(ItemPhase::Transit { target: p, radius_m: self.cfg.accept_radius_m, hold_s: time_s })
                }
                None if landed => {
                    Some(ItemPhase::Wait { target: here, until: now.add_micros(secs_us(time_s)) })
                }
                None => Some(ItemPhase::Transit {
                    target: here,
                    radius_m: self.cfg.accept_radius_m,
                    hold_s: time_s,
                }),
            },
        }
    }

    /// The jump at `idx`: taken (the mission continues at `target`) while it has been taken
    /// fewer than `repeat` times, as PX4 counts (`do_jump_current_count`).
    fn take_jump(&mut self, idx: u16, target: u16, repeat: u16) -> bool {
        let slot = self.mission.jump_slot(usize::from(idx));
        let Some(count) = self.exec.jumps.get_mut(slot) else { return false };
        if *count >= repeat || usize::from(target) >= self.mission.len() {
            return false;
        }
        *count += 1;
        self.exec.current = target;
        self.exec.phase = ItemPhase::Start;
        self.emit(NavEvent::MissionCurrent(target));
        true
    }

    /// The mission's guidance; DO items and finished items pass within the period.
    pub(super) fn mission_step(&mut self, vs: &VehicleState, now: Instant) -> Guidance {
        let auto = self.cfg.auto_limits(self.cruise_speed_m_s());
        let takeoff = self.cfg.takeoff_limits();
        let landed = self.detector.landed();
        self.exec.started = true;
        for _ in 0..MISSION_STEPS_PER_PERIOD {
            if self.mode() != FlightMode::Mission {
                // A ReturnToLaunch item handed over to RTL; it starts next period.
                return Guidance::Shaped(ShaperTarget::Position(self.shaper.stop_point(&auto)), auto);
            }
            if self.exec.complete {
                let t = self
                    .exec
                    .hold
                    .unwrap_or_else(|| if landed { vs.pos_ned_m } else { self.shaper.stop_point(&auto) });
                self.exec.hold = Some(t);
                return Guidance::Shaped(ShaperTarget::Position(t), auto);
            }
            let idx = self.exec.current;
            let Some(item) = self.mission.get(usize::from(idx)).copied() else {
                self.exec.complete = true;
                continue;
            };
            if let (ItemPhase::Start, MissionItem::Jump { target, repeat }) = (self.exec.phase, item)
                && self.take_jump(idx, target, repeat)
            {
                continue;
            }
            match self.exec.phase {
                ItemPhase::Start => match self.begin_item(item, vs, now) {
                    Some(p) => self.exec.phase = p,
                    None if self.mode() == FlightMode::Mission && !self.exec.complete => {
                        // A DO item, or a Land while landed.
                        self.item_done(idx);
                    }
                    None => {}
                },
                ItemPhase::ImplicitTakeoff { target } => {
                    if !landed && self.alt_reached(target.z, vs) {
                        self.exec.phase = ItemPhase::Start;
                    } else {
                        return Guidance::Shaped(ShaperTarget::Position(target), takeoff);
                    }
                }
                ItemPhase::Takeoff { target } => {
                    if !landed && self.alt_reached(target.z, vs) {
                        self.item_done(idx);
                    } else {
                        return Guidance::Shaped(ShaperTarget::Position(target), takeoff);
                    }
                }
                ItemPhase::Transit { target, radius_m, hold_s } => {
                    if !landed && self.point_reached(&target, vs, radius_m) {
                        if hold_s > 0.0 {
                            if self.mission.get(usize::from(idx)).is_some_and(MissionItem::is_nav) {
                                self.emit(NavEvent::MissionItemReached(idx));
                            }
                            self.exec.phase =
                                ItemPhase::Wait { target, until: now.add_micros(secs_us(hold_s)) };
                        } else {
                            self.item_done(idx);
                        }
                    } else {
                        return Guidance::Shaped(ShaperTarget::Position(target), auto);
                    }
                }
                ItemPhase::Wait { target, until } => {
                    if now >= until {
                        self.advance();
                    } else {
                        return Guidance::Shaped(ShaperTarget::Position(target), auto);
                    }
                }
                ItemPhase::Land(phase) => {
                    if landed {
                        self.item_done(idx);
                    } else {
                        let (g, p) = self.land_step(phase, vs);
                        self.exec.phase = ItemPhase::Land(p);
                        return g;
                    }
                }
            }
        }
        Guidance::Shaped(ShaperTarget::Position(self.shaper.stop_point(&auto)), auto)
    }
}

/// Seconds (finite, ≥ 0, validated) to microseconds.
fn secs_us(s: f32) -> u64 {
    let us = libm::roundf(s.max(0.0) * 1.0e6);
    if us.is_finite() { us as u64 } else { 0 }
}
