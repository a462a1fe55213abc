//! PX4 flight modes and their `custom_mode` encoding (HEARTBEAT, DO_SET_MODE).
//!
//! `custom_mode` is a little-endian overlay of a 16-bit reserved half, the 8-bit main mode and
//! the 8-bit sub mode: `custom_mode = sub << 24 | main << 16` (PX4 `px4_custom_mode.h`, MAVSDK
//! `px4_custom_mode.hpp`). Sub modes only exist for main mode AUTO (4).
//!
//! The navigator's [`FlightMode`]s are six of these; this file is the only place that knows
//! which (see [`Px4Mode::flight_mode`]).

use plumb_firmware::nav::FlightMode;

/// PX4 main mode AUTO, the only one with sub modes.
pub const PX4_MAIN_AUTO: u8 = 4;

/// A PX4 flight mode, as MAVSDK, QGC and pymavlink decode it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Px4Mode {
    /// MANUAL (1).
    Manual,
    /// ALTCTL (2).
    Altctl,
    /// POSCTL (3).
    Posctl,
    /// AUTO.READY (4, 1).
    AutoReady,
    /// AUTO.TAKEOFF (4, 2).
    AutoTakeoff,
    /// AUTO.LOITER (4, 3), "Hold".
    AutoLoiter,
    /// AUTO.MISSION (4, 4).
    AutoMission,
    /// AUTO.RTL (4, 5).
    AutoRtl,
    /// AUTO.LAND (4, 6).
    AutoLand,
    /// AUTO.RTGS (4, 7); MAVSDK shows it as UNKNOWN.
    AutoRtgs,
    /// AUTO.FOLLOW_TARGET (4, 8).
    AutoFollowTarget,
    /// ACRO (5).
    Acro,
    /// OFFBOARD (6).
    Offboard,
    /// STABILIZED (7).
    Stabilized,
    /// RATTITUDE (8).
    Rattitude,
}

impl Px4Mode {
    /// Every mode.
    pub const ALL: [Px4Mode; 15] = [
        Px4Mode::Manual,
        Px4Mode::Altctl,
        Px4Mode::Posctl,
        Px4Mode::AutoReady,
        Px4Mode::AutoTakeoff,
        Px4Mode::AutoLoiter,
        Px4Mode::AutoMission,
        Px4Mode::AutoRtl,
        Px4Mode::AutoLand,
        Px4Mode::AutoRtgs,
        Px4Mode::AutoFollowTarget,
        Px4Mode::Acro,
        Px4Mode::Offboard,
        Px4Mode::Stabilized,
        Px4Mode::Rattitude,
    ];

    /// `(main_mode, sub_mode)`; sub is 0 outside AUTO.
    pub const fn main_sub(self) -> (u8, u8) {
        match self {
            Px4Mode::Manual => (1, 0),
            Px4Mode::Altctl => (2, 0),
            Px4Mode::Posctl => (3, 0),
            Px4Mode::AutoReady => (PX4_MAIN_AUTO, 1),
            Px4Mode::AutoTakeoff => (PX4_MAIN_AUTO, 2),
            Px4Mode::AutoLoiter => (PX4_MAIN_AUTO, 3),
            Px4Mode::AutoMission => (PX4_MAIN_AUTO, 4),
            Px4Mode::AutoRtl => (PX4_MAIN_AUTO, 5),
            Px4Mode::AutoLand => (PX4_MAIN_AUTO, 6),
            Px4Mode::AutoRtgs => (PX4_MAIN_AUTO, 7),
            Px4Mode::AutoFollowTarget => (PX4_MAIN_AUTO, 8),
            Px4Mode::Acro => (5, 0),
            Px4Mode::Offboard => (6, 0),
            Px4Mode::Stabilized => (7, 0),
            Px4Mode::Rattitude => (8, 0),
        }
    }

    /// The mode for a main/sub pair; `sub` is ignored unless `main` is AUTO (as PX4 does, and
    /// as DO_SET_MODE senders expect). `None` for pairs PX4 does not define, including AUTO
    /// with sub 0 and PX4's AUTO sub modes that MAVSDK cannot decode (≥ 9).
    pub fn from_main_sub(main: u8, sub: u8) -> Option<Self> {
        let sub = if main == PX4_MAIN_AUTO { sub } else { 0 };
        Self::ALL.into_iter().find(|m| m.main_sub() == (main, sub))
    }

    /// The HEARTBEAT `custom_mode` word.
    pub const fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        ((sub as u32) << 24) | ((main as u32) << 16)
    }

    /// The mode a HEARTBEAT `custom_mode` word encodes (the low 16 bits are ignored).
    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        let [_, _, main, sub] = custom_mode.to_le_bytes();
        Self::from_main_sub(main, sub)
    }

    /// The navigator's mode, if Plumb flies this one.
    pub fn flight_mode(self) -> Option<FlightMode> {
        FlightMode::ALL.into_iter().find(|&m| Px4Mode::from(m) == self)
    }
}

impl From<FlightMode> for Px4Mode {
    fn from(m: FlightMode) -> Self {
        match m {
            FlightMode::Hold => Px4Mode::AutoLoiter,
            FlightMode::Takeoff => Px4Mode::AutoTakeoff,
            FlightMode::Mission => Px4Mode::AutoMission,
            FlightMode::Rtl => Px4Mode::AutoRtl,
            FlightMode::Land => Px4Mode::AutoLand,
            FlightMode::Offboard => Px4Mode::Offboard,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_matches_the_px4_table() {
        // mavsdk.md §3.2, decimal column.
        let table = [
            (Px4Mode::Manual, 65536),
            (Px4Mode::Altctl, 131072),
            (Px4Mode::Posctl, 196608),
            (Px4Mode::AutoReady, 17039360),
            (Px4Mode::AutoTakeoff, 33816576),
            (Px4Mode::AutoLoiter, 50593792),
            (Px4Mode::AutoMission, 67371008),
            (Px4Mode::AutoRtl, 84148224),
            (Px4Mode::AutoLand, 100925440),
            (Px4Mode::AutoRtgs, 117702656),
            (Px4Mode::AutoFollowTarget, 134479872),
            (Px4Mode::Acro, 327680),
            (Px4Mode::Offboard, 393216),
            (Px4Mode::Stabilized, 458752),
            (Px4Mode::Rattitude, 524288),
        ];
        assert_eq!(table.len(), Px4Mode::ALL.len());
        for (mode, word) in table {
            assert_eq!(mode.custom_mode(), word, "{mode:?}");
            assert_eq!(Px4Mode::from_custom_mode(word), Some(mode));
        }
    }

    #[test]
    fn every_flight_mode_is_a_px4_mode_and_back() {
        for m in FlightMode::ALL {
            assert_eq!(Px4Mode::from(m).flight_mode(), Some(m));
        }
        assert_eq!(Px4Mode::AutoReady.flight_mode(), None);
        assert_eq!(Px4Mode::Posctl.flight_mode(), None);
    }

    #[test]
    fn sub_mode_is_ignored_outside_auto_and_required_inside() {
        assert_eq!(Px4Mode::from_main_sub(6, 3), Some(Px4Mode::Offboard));
        assert_eq!(Px4Mode::from_main_sub(4, 3), Some(Px4Mode::AutoLoiter));
        assert_eq!(Px4Mode::from_main_sub(4, 0), None);
        assert_eq!(Px4Mode::from_main_sub(4, 9), None);
        assert_eq!(Px4Mode::from_main_sub(0, 0), None);
        assert_eq!(Px4Mode::from_main_sub(9, 0), None);
    }
}
