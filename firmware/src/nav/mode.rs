//! The navigator's flight modes and landed states (`plumb-mavlink`'s `px4` module maps them to
//! PX4's `custom_mode` and MAVLink's numbers).

/// The flight modes of the navigator (in PX4's terms, the AUTO sub modes and OFFBOARD).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightMode {
    /// Hold the position; what MAVSDK calls HOLD.
    Hold,
    /// Climb to the takeoff altitude, then Hold.
    Takeoff,
    /// Fly the mission.
    Mission,
    /// Climb to the return altitude, fly home, land.
    Rtl,
    /// Land here.
    Land,
    /// Follow the streamed setpoints.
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
}

/// Landed state (what `EXTENDED_SYS_STATE.landed_state` reports).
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
