//! Flight modes in PX4's encoding, and the landed state of `EXTENDED_SYS_STATE`.
//!
//! PX4 puts the mode in HEARTBEAT `custom_mode` as `(sub_mode << 24) | (main_mode << 16)`
//! (`px4_custom_mode.h`); MAVSDK and QGroundControl decode it only when `base_mode` has
//! `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`.

/// PX4 main mode AUTO.
pub const PX4_MAIN_AUTO: u8 = 4;
/// PX4 main mode OFFBOARD.
pub const PX4_MAIN_OFFBOARD: u8 = 6;

/// The flight modes of the navigator, with PX4's numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightMode {
    /// AUTO.LOITER (main 4, sub 3): hold the position; what MAVSDK calls HOLD.
    Hold,
    /// AUTO.TAKEOFF (4, 2): climb to the takeoff altitude, then Hold.
    Takeoff,
    /// AUTO.MISSION (4, 4): fly the mission.
    Mission,
    /// AUTO.RTL (4, 5): climb to the return altitude, fly home, land.
    Rtl,
    /// AUTO.LAND (4, 6): land here.
    Land,
    /// OFFBOARD (6, 0): follow the streamed setpoints.
    Offboard,
}

impl FlightMode {
    /// Every mode.
    pub const ALL: [FlightMode; 6] = [
        FlightMode::Hold,
        FlightMode::Takeoff,
        FlightMode::Mission,
        FlightMode::Rtl,
        FlightMode::Land,
        FlightMode::Offboard,
    ];

    /// PX4 main mode.
    pub const fn px4_main_mode(self) -> u8 {
        match self {
            FlightMode::Offboard => PX4_MAIN_OFFBOARD,
            _ => PX4_MAIN_AUTO,
        }
    }

    /// PX4 sub mode (0 outside AUTO).
    pub const fn px4_sub_mode(self) -> u8 {
        match self {
            FlightMode::Takeoff => 2,
            FlightMode::Hold => 3,
            FlightMode::Mission => 4,
            FlightMode::Rtl => 5,
            FlightMode::Land => 6,
            FlightMode::Offboard => 0,
        }
    }

    /// HEARTBEAT `custom_mode`: `(sub << 24) | (main << 16)`.
    pub const fn px4_custom_mode(self) -> u32 {
        ((self.px4_sub_mode() as u32) << 24) | ((self.px4_main_mode() as u32) << 16)
    }

    /// The mode of a `DO_SET_MODE` (param2 main, param3 sub; the sub mode is ignored outside
    /// AUTO, as PX4 does). `None` for modes the navigator does not fly (MANUAL, POSCTL, ...).
    pub fn from_px4(main: u8, sub: u8) -> Option<FlightMode> {
        match main {
            PX4_MAIN_OFFBOARD => Some(FlightMode::Offboard),
            PX4_MAIN_AUTO => {
                FlightMode::ALL.iter().copied().find(|m| m.px4_main_mode() == main && m.px4_sub_mode() == sub)
            }
            _ => None,
        }
    }

    /// The mode of a HEARTBEAT `custom_mode`.
    pub fn from_px4_custom_mode(custom_mode: u32) -> Option<FlightMode> {
        Self::from_px4((custom_mode >> 16) as u8, (custom_mode >> 24) as u8)
    }

    /// PX4's name, as QGroundControl shows it.
    pub const fn name(self) -> &'static str {
        match self {
            FlightMode::Hold => "AUTO.LOITER",
            FlightMode::Takeoff => "AUTO.TAKEOFF",
            FlightMode::Mission => "AUTO.MISSION",
            FlightMode::Rtl => "AUTO.RTL",
            FlightMode::Land => "AUTO.LAND",
            FlightMode::Offboard => "OFFBOARD",
        }
    }
}

/// Landed state, as `EXTENDED_SYS_STATE.landed_state` (`MAV_LANDED_STATE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LandedState {
    /// On the ground (disarmed, or armed and not yet lifted off / touched down).
    OnGround,
    /// Airborne, climbing in a takeoff.
    Takeoff,
    /// Airborne.
    InAir,
    /// Airborne, descending in a landing.
    Landing,
}

impl LandedState {
    /// `MAV_LANDED_STATE` value: ON_GROUND 1, IN_AIR 2, TAKEOFF 3, LANDING 4.
    pub const fn mav_landed_state(self) -> u8 {
        match self {
            LandedState::OnGround => 1,
            LandedState::InAir => 2,
            LandedState::Takeoff => 3,
            LandedState::Landing => 4,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_custom_mode_encoding_matches_the_px4_table() {
        let table = [
            (FlightMode::Takeoff, 33_816_576u32),
            (FlightMode::Hold, 50_593_792),
            (FlightMode::Mission, 67_371_008),
            (FlightMode::Rtl, 84_148_224),
            (FlightMode::Land, 100_925_440),
            (FlightMode::Offboard, 393_216),
        ];
        for (mode, custom) in table {
            assert_eq!(mode.px4_custom_mode(), custom, "{}", mode.name());
            assert_eq!(FlightMode::from_px4_custom_mode(custom), Some(mode));
            assert_eq!(FlightMode::from_px4(mode.px4_main_mode(), mode.px4_sub_mode()), Some(mode));
        }
    }

    #[test]
    fn unsupported_px4_modes_decode_to_none_and_offboard_ignores_the_sub_mode() {
        assert_eq!(FlightMode::from_px4(1, 0), None); // MANUAL
        assert_eq!(FlightMode::from_px4(3, 0), None); // POSCTL
        assert_eq!(FlightMode::from_px4(4, 1), None); // AUTO.READY
        assert_eq!(FlightMode::from_px4(4, 9), None); // AUTO.PRECLAND
        assert_eq!(FlightMode::from_px4(6, 7), Some(FlightMode::Offboard));
    }

    #[test]
    fn landed_state_uses_mav_landed_state_numbers() {
        assert_eq!(LandedState::OnGround.mav_landed_state(), 1);
        assert_eq!(LandedState::InAir.mav_landed_state(), 2);
        assert_eq!(LandedState::Takeoff.mav_landed_state(), 3);
        assert_eq!(LandedState::Landing.mav_landed_state(), 4);
    }
}
