//! The datalink-loss and low-battery failsafes, with PX4's parameters and semantics.
//!
//! Pure logic: [`FailsafeMonitor::step`] takes what the integrating layer reported (when a
//! ground station's heartbeat was last seen, the battery's remaining fraction as the board
//! measures it), the flight context and `now`, and says which failsafe was raised and what the
//! navigator should do. The navigator applies it (`navigator/failsafes.rs`).
//!
//! **Datalink loss** (`NAV_DLL_ACT`, `COM_DL_LOSS_T`, `COM_DLL_EXCEPT`), as PX4's commander: the
//! link counts as lost once a ground-station heartbeat has been seen and none came for
//! `COM_DL_LOSS_T` (never seen: never lost, so a vehicle flown by a script without heartbeats is
//! not affected). The action is taken once per loss, only armed and in the air (PX4 commit
//! "no datalink failsafe on ground"), in every mode but those `COM_DLL_EXCEPT` excepts (PX4:
//! bit 0 Mission, bit 1 Hold, bit 2 Offboard; default none, so a mission does not go on without
//! its ground station). A regained link is reported and does not undo the action (PX4's
//! `OnModeChangeOrDisarm`): the failsafe stays in force until the operator changes mode or the
//! vehicle disarms.
//!
//! **Battery** (`BAT_LOW_THR`, `BAT_CRIT_THR`, `BAT_EMERGEN_THR`, `COM_LOW_BAT_ACT`), as PX4's
//! battery levels: below a threshold the level is Low, Critical or Emergency (`<`, as PX4's
//! `Battery::determineWarning`). Armed, the level only rises (a pack recovering from sag does not
//! clear it); disarmed it follows the pack. Each rise is reported once; Low only warns, Critical
//! and Emergency act by `COM_LOW_BAT_ACT` (PX4's `fromBatteryWarningActParam`) and are in force
//! (arming is refused) while the level lasts.
//!
//! An action never trades a safer mode for a less safe one: Hold < RTL < Land (a landing
//! vehicle keeps landing, a returning one keeps returning on a Hold action); RTL without a home
//! lands, as PX4.

use plumb_hal::Instant;

use crate::params::{ParamId as P, Params};

use super::config::secs_to_us;
use super::mode::FlightMode;

/// What a failsafe makes the vehicle do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reaction {
    /// Only a warning (STATUSTEXT).
    Warn,
    /// Hold where it is.
    Hold,
    /// Return to launch.
    Rtl,
    /// Land here.
    Land,
    /// The vehicle already does something at least as safe (or is on the ground): no change.
    Continue,
}

impl Reaction {
    /// The mode this reaction switches to.
    pub const fn mode(self) -> Option<FlightMode> {
        match self {
            Reaction::Hold => Some(FlightMode::Hold),
            Reaction::Rtl => Some(FlightMode::Rtl),
            Reaction::Land => Some(FlightMode::Land),
            Reaction::Warn | Reaction::Continue => None,
        }
    }
}

/// `NAV_DLL_ACT`: what a lost datalink does (PX4's values; 0 disabled).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkLossAction {
    /// 0: nothing.
    Disabled,
    /// 1: Hold.
    Hold,
    /// 2: Return.
    Rtl,
    /// 3: Land.
    Land,
}

/// `COM_LOW_BAT_ACT`: what Critical and Emergency do (PX4's values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LowBatteryAction {
    /// 0: warnings only.
    Warning,
    /// 1: return at Critical and Emergency (PX4's old "Return mode", kept in its code).
    Return,
    /// 2: land at Critical.
    Land,
    /// 3: return at Critical, land at Emergency.
    ReturnThenLand,
}

/// Battery level by remaining charge (PX4's `battery_status.warning`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum BatteryLevel {
    /// Above `BAT_LOW_THR`, or no battery monitor.
    #[default]
    Ok,
    /// Below `BAT_LOW_THR`.
    Low,
    /// Below `BAT_CRIT_THR`.
    Critical,
    /// Below `BAT_EMERGEN_THR`.
    Emergency,
}

/// The failsafes' parameters, read once from the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeConfig {
    /// `NAV_DLL_ACT`.
    pub dll_action: LinkLossAction,
    /// `COM_DL_LOSS_T` \[µs\].
    pub dll_timeout_us: u64,
    /// `COM_DLL_EXCEPT` bit 0: no datalink action in Mission.
    pub dll_except_mission: bool,
    /// `COM_DLL_EXCEPT` bit 1: none in Hold.
    pub dll_except_hold: bool,
    /// `COM_DLL_EXCEPT` bit 2: none in Offboard.
    pub dll_except_offboard: bool,
    /// `BAT_LOW_THR` (fraction).
    pub bat_low: f32,
    /// `BAT_CRIT_THR` (fraction, at most `bat_low`).
    pub bat_crit: f32,
    /// `BAT_EMERGEN_THR` (fraction, at most `bat_crit`).
    pub bat_emergency: f32,
    /// `COM_LOW_BAT_ACT`.
    pub low_bat_action: LowBatteryAction,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self::from_params(&Params::new())
    }
}

impl FailsafeConfig {
    /// Read the table (values are in range; the thresholds are ordered here, as PX4 expects).
    pub fn from_params(p: &Params) -> Self {
        let v = |id: P| p.get(id);
        let dll_action = match v(P::NAV_DLL_ACT) as u8 {
            1 => LinkLossAction::Hold,
            2 => LinkLossAction::Rtl,
            3 => LinkLossAction::Land,
            _ => LinkLossAction::Disabled,
        };
        let low_bat_action = match v(P::COM_LOW_BAT_ACT) as u8 {
            1 => LowBatteryAction::Return,
            2 => LowBatteryAction::Land,
            3 => LowBatteryAction::ReturnThenLand,
            _ => LowBatteryAction::Warning,
        };
        let except = v(P::COM_DLL_EXCEPT) as u8;
        let bat_low = v(P::BAT_LOW_THR);
        let bat_crit = v(P::BAT_CRIT_THR).min(bat_low);
        Self {
            dll_action,
            dll_timeout_us: secs_to_us(v(P::COM_DL_LOSS_T)),
            dll_except_mission: except & 1 != 0,
            dll_except_hold: except & 2 != 0,
            dll_except_offboard: except & 4 != 0,
            bat_low,
            bat_crit,
            bat_emergency: v(P::BAT_EMERGEN_THR).min(bat_crit),
            low_bat_action,
        }
    }

    /// The level of a remaining fraction `r` (`None`, NaN: no monitor, [`BatteryLevel::Ok`]).
    pub fn battery_level(&self, r: Option<f32>) -> BatteryLevel {
        match r {
            Some(r) if r < self.bat_emergency => BatteryLevel::Emergency,
            Some(r) if r < self.bat_crit => BatteryLevel::Critical,
            Some(r) if r < self.bat_low => BatteryLevel::Low,
            _ => BatteryLevel::Ok,
        }
    }

    fn dll_excepted(&self, mode: FlightMode) -> bool {
        match mode {
            FlightMode::Mission => self.dll_except_mission,
            FlightMode::Hold => self.dll_except_hold,
            FlightMode::Offboard => self.dll_except_offboard,
            FlightMode::Takeoff | FlightMode::Rtl | FlightMode::Land => false,
        }
    }
}

/// What the vehicle is doing, for the failsafes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlightContext {
    /// Motors armed.
    pub armed: bool,
    /// In the air (the land detector).
    pub in_air: bool,
    /// The mode.
    pub mode: FlightMode,
    /// A home is set (RTL possible).
    pub has_home: bool,
}

/// What one step raised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FailsafeStep {
    /// The datalink was lost and acted on, with this reaction.
    pub datalink_lost: Option<Reaction>,
    /// The datalink came back after a loss.
    pub datalink_regained: bool,
    /// The battery level rose to this level, with this reaction.
    pub battery: Option<(BatteryLevel, Reaction)>,
}

/// The failsafes' state between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FailsafeMonitor {
    gcs_last: Option<Instant>,
    link_lost: bool,
    dll_acted: bool,
    dll_in_force: bool,
    remaining: Option<f32>,
    level: BatteryLevel,
}

/// The reaction to `want` in `ctx`: never from a safer mode to a less safe one, RTL without a
/// home lands, and on the ground nothing moves.
fn react(want: Reaction, ctx: &FlightContext) -> Reaction {
    if !ctx.in_air && want != Reaction::Warn {
        return Reaction::Continue;
    }
    let rank = |m: FlightMode| match m {
        FlightMode::Land => 3,
        FlightMode::Rtl => 2,
        FlightMode::Hold => 1,
        FlightMode::Takeoff | FlightMode::Mission | FlightMode::Offboard => 0,
    };
    let want = if want == Reaction::Rtl && !ctx.has_home { Reaction::Land } else { want };
    match want.mode() {
        Some(m) if rank(ctx.mode) >= rank(m) => Reaction::Continue,
        _ => want,
    }
}

impl FailsafeMonitor {
    /// No heartbeat seen, battery unknown.
    pub const fn new() -> Self {
        Self {
            gcs_last: None,
            link_lost: false,
            dll_acted: false,
            dll_in_force: false,
            remaining: None,
            level: BatteryLevel::Ok,
        }
    }

    /// A ground station's heartbeat was received at `t` (a later time only moves it forward).
    pub fn gcs_heartbeat(&mut self, t: Instant) {
        if self.gcs_last.is_none_or(|last| t > last) {
            self.gcs_last = Some(t);
        }
    }

    /// When a ground station's heartbeat was last seen.
    pub fn gcs_last(&self) -> Option<Instant> {
        self.gcs_last
    }

    /// The battery's remaining charge as a fraction, as the board measures it (`None`: no
    /// monitor, or its read failed; the level then stays where it is).
    pub fn set_battery_remaining(&mut self, r: Option<f32>) {
        self.remaining = r.filter(|r| r.is_finite());
    }

    /// The battery level in force.
    pub fn battery_level(&self) -> BatteryLevel {
        self.level
    }

    /// The link is lost now (a heartbeat was seen once, none for `COM_DL_LOSS_T`).
    pub fn link_lost(&self) -> bool {
        self.link_lost
    }

    /// The datalink failsafe is in force (acted on, until a mode change or disarm).
    pub fn datalink_in_force(&self) -> bool {
        self.dll_in_force
    }

    /// The operator changed the mode: a datalink failsafe's reaction is over (it acts again
    /// only on the next loss).
    pub fn operator_took_over(&mut self) {
        self.dll_in_force = false;
    }

    /// One period.
    pub fn step(&mut self, cfg: &FailsafeConfig, ctx: &FlightContext, now: Instant) -> FailsafeStep {
        let mut out = FailsafeStep::default();
        let lost = self.gcs_last.is_some_and(|t| now.micros_since(t) > cfg.dll_timeout_us);
        if self.link_lost && !lost {
            // Reported only after a loss that was reported.
            out.datalink_regained = self.dll_acted;
            self.dll_acted = false;
        }
        self.link_lost = lost;
        if !ctx.armed {
            self.dll_acted = false;
            self.dll_in_force = false;
        } else if lost
            && !self.dll_acted
            && ctx.in_air
            && cfg.dll_action != LinkLossAction::Disabled
            && !cfg.dll_excepted(ctx.mode)
        {
            let want = match cfg.dll_action {
                LinkLossAction::Hold => Reaction::Hold,
                LinkLossAction::Rtl => Reaction::Rtl,
                LinkLossAction::Land | LinkLossAction::Disabled => Reaction::Land,
            };
            self.dll_acted = true;
            self.dll_in_force = true;
            out.datalink_lost = Some(react(want, ctx));
        }

        let level = cfg.battery_level(self.remaining);
        if !ctx.armed {
            self.level = level;
        } else if self.remaining.is_some() && level > self.level {
            self.level = level;
            use LowBatteryAction as A;
            let want = match (level, cfg.low_bat_action) {
                (BatteryLevel::Ok | BatteryLevel::Low, _) | (_, A::Warning) => Reaction::Warn,
                (BatteryLevel::Critical, A::Land)
                | (BatteryLevel::Emergency, A::Land | A::ReturnThenLand) => Reaction::Land,
                (BatteryLevel::Critical, A::Return | A::ReturnThenLand)
                | (BatteryLevel::Emergency, A::Return) => Reaction::Rtl,
            };
            out.battery = Some((level, react(want, ctx)));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: Instant = Instant::from_micros(1_000_000);

    fn flying(mode: FlightMode) -> FlightContext {
        FlightContext { armed: true, in_air: true, mode, has_home: true }
    }

    #[test]
    fn defaults_are_px4s_but_the_actions_which_assume_no_rc_pilot() {
        let c = FailsafeConfig::default();
        assert_eq!(c.dll_timeout_us, 10_000_000);
        assert_eq!((c.bat_low, c.bat_crit, c.bat_emergency), (0.15, 0.07, 0.05));
        assert_eq!(c.dll_action, LinkLossAction::Rtl);
        assert_eq!(c.low_bat_action, LowBatteryAction::ReturnThenLand);
        assert!(!c.dll_except_mission && !c.dll_except_hold && !c.dll_except_offboard);
    }

    #[test]
    fn a_link_never_heard_is_never_lost() {
        let mut m = FailsafeMonitor::new();
        let c = FailsafeConfig::default();
        let s = m.step(&c, &flying(FlightMode::Hold), T0.add_micros(100_000_000));
        assert_eq!(s, FailsafeStep::default());
        assert!(!m.link_lost());
    }

    #[test]
    fn battery_levels_switch_below_their_thresholds() {
        let c = FailsafeConfig::default();
        for (r, l) in [
            (0.1500, BatteryLevel::Ok),
            (0.1499, BatteryLevel::Low),
            (0.0700, BatteryLevel::Low),
            (0.0699, BatteryLevel::Critical),
            (0.0500, BatteryLevel::Critical),
            (0.0499, BatteryLevel::Emergency),
        ] {
            assert_eq!(c.battery_level(Some(r)), l, "{r}");
        }
        assert_eq!(c.battery_level(None), BatteryLevel::Ok);
    }

    #[test]
    fn a_safer_mode_is_kept_and_rtl_without_home_lands() {
        let ctx = flying(FlightMode::Land);
        assert_eq!(react(Reaction::Rtl, &ctx), Reaction::Continue);
        assert_eq!(react(Reaction::Hold, &flying(FlightMode::Rtl)), Reaction::Continue);
        assert_eq!(react(Reaction::Land, &flying(FlightMode::Rtl)), Reaction::Land);
        assert_eq!(react(Reaction::Rtl, &flying(FlightMode::Mission)), Reaction::Rtl);
        let no_home = FlightContext { has_home: false, ..flying(FlightMode::Hold) };
        assert_eq!(react(Reaction::Rtl, &no_home), Reaction::Land);
        let ground = FlightContext { in_air: false, ..flying(FlightMode::Hold) };
        assert_eq!(react(Reaction::Rtl, &ground), Reaction::Continue);
        assert_eq!(react(Reaction::Warn, &ground), Reaction::Warn);
    }
}
