//! Missions: a fixed-capacity list of items in the local NED frame, their validation, and the
//! progress report (`MISSION_CURRENT`).
//!
//! Frame: positions are local NED \[m\] about the local origin, which sits at home level
//! ([`plumb_hal::NavSample`]), so an item's altitude above ground is `−z`. Takeoff altitudes
//! are above home. The MAVLink layer converts `MISSION_ITEM_INT` (degE7, relative altitude)
//! into these items and maps [`ItemError`] to `MAV_MISSION_RESULT`.

use heapless::Vec;
use nalgebra::{Vector2, Vector3};

/// Mission capacity in items.
///
/// 64: MAVSDK turns one `MissionItem` into up to three MAVLink items (waypoint, speed change,
/// delay), so 64 holds a 20-waypoint plan with a speed and a loiter at every point, more than a
/// slung-payload delivery needs; a plan of plain waypoints may have 64. An item is 32 B, so the
/// list is 2 KiB (the MAVLink layer's upload buffer is another). A longer upload is refused
/// with [`ItemError::NoSpace`] (`MAV_MISSION_NO_SPACE`) before any item is stored.
pub const MISSION_CAPACITY: usize = 64;

/// Farthest item from the origin \[m\]: f32 keeps millimetres out to 10 km.
pub const MAX_ITEM_DISTANCE_M: f32 = 10_000.0;
/// Highest item altitude above home \[m\].
pub const MAX_ITEM_ALT_M: f32 = 1_000.0;
/// Longest hold or loiter time \[s\] (one hour).
pub const MAX_ITEM_TIME_S: f32 = 3_600.0;
/// Largest mission speed \[m/s\] (the navigator caps it at `MPC_XY_VEL_MAX` in flight).
pub const MAX_ITEM_SPEED_M_S: f32 = 50.0;

/// Most [`MissionItem::Jump`] items in one mission: each has a repeat counter in a fixed table
/// of this size (8 × 2 B; a survey repeats a lap or two, a nested loop needs two).
pub const MAX_JUMPS: usize = 8;

/// Largest jump repeat count: loops are bounded (ArduPilot's −1 "forever" is refused). 1000
/// laps of a 64-item mission is 64 000 items, far beyond a battery.
pub const MAX_JUMP_REPEAT: u16 = 1000;

/// One mission item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissionItem {
    /// Fly to `pos_ned_m`, then wait `hold_s`.
    Waypoint {
        /// Position \[m, NED\].
        pos_ned_m: Vector3<f32>,
        /// Time to wait once there \[s\], ≥ 0.
        hold_s: f32,
        /// Horizontal acceptance radius \[m\]; `None`: `NAV_ACC_RAD`.
        accept_radius_m: Option<f32>,
        /// Yaw at the waypoint \[rad\]; `None`: keep the current yaw.
        yaw_rad: Option<f32>,
    },
    /// Climb to `alt_m` above home at the current horizontal position (taking off if landed).
    Takeoff {
        /// Altitude above home \[m\], > 0.
        alt_m: f32,
    },
    /// Fly to `ne_m` at the current altitude (or stay here if `None`), then land.
    Land {
        /// Horizontal position \[m, north-east\]; `None`: here.
        ne_m: Option<Vector2<f32>>,
    },
    /// Return to launch (switches to RTL, which lands and disarms).
    ReturnToLaunch,
    /// Set the horizontal cruise speed for the rest of the mission.
    ChangeSpeed {
        /// Speed \[m/s\], > 0.
        speed_m_s: f32,
    },
    /// Wait `time_s` at `pos_ned_m`, or where the vehicle is if `None`.
    LoiterTime {
        /// Time \[s\], ≥ 0.
        time_s: f32,
        /// Position \[m, NED\]; `None`: the current position.
        pos_ned_m: Option<Vector3<f32>>,
    },
    /// Switch the sprayer on or off (it sprays only while armed, in the air and flying the
    /// mission: [`crate::nav::Navigator::spray_on`]).
    Spray {
        /// On.
        on: bool,
    },
    /// Continue at item `target`, `repeat` times; then go on with the next item (PX4's
    /// DO_JUMP: the items from `target` to here are flown `repeat + 1` times).
    Jump {
        /// Index of the item to continue at; not this item, within the mission.
        target: u16,
        /// How many times the jump is taken, ≤ [`MAX_JUMP_REPEAT`].
        repeat: u16,
    },
    /// The start of the landing sequence (a marker: flying past it does nothing).
    LandStart,
    /// An item this vehicle accepts and does nothing with (a camera trigger: there is no camera).
    Ignored,
}

/// Why an item was refused, by the MAVLink field that carries the value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemError {
    /// Hold or loiter time (param1) negative, too long or not finite.
    Time,
    /// Acceptance radius (param2) not finite and positive.
    AcceptRadius,
    /// Speed (param2 of DO_CHANGE_SPEED) not finite and positive, or too high.
    Speed,
    /// Yaw (param4) not finite.
    Yaw,
    /// North (x) not finite or too far.
    North,
    /// East (y) not finite or too far.
    East,
    /// Altitude (z) not finite, below home or too high.
    Altitude,
    /// The mission is full.
    NoSpace,
    /// No item has this index.
    Sequence,
    /// Jump target (param1) is the jump itself or beyond the mission.
    JumpTarget,
    /// Jump repeat count (param2) negative, fractional or above [`MAX_JUMP_REPEAT`].
    JumpRepeat,
    /// More than [`MAX_JUMPS`] jumps.
    TooManyJumps,
    /// Servo (param1) is not the sprayer's (`PLB_SPRAY_SERVO`).
    Servo,
    /// Servo PWM (param2) outside [`SERVO_PWM_RANGE_US`].
    Pwm,
    /// The sprayer's actuator value (`PLB_SPRAY_ACT`) outside −1..1.
    Actuator,
}

/// Servo pulse widths a DO_SET_SERVO may ask for \[µs\] (PX4's PWM_MAIN_MIN/MAX limits).
pub const SERVO_PWM_RANGE_US: (f32, f32) = (800.0, 2200.0);

impl ItemError {
    /// Why, in a few words (the STATUSTEXT names the item before it; 50 bytes in all).
    pub const fn reason(self) -> &'static str {
        match self {
            ItemError::Time => "time not in 0..3600 s",
            ItemError::AcceptRadius => "bad acceptance radius",
            ItemError::Speed => "speed not in 0..50 m/s",
            ItemError::Yaw => "yaw not finite",
            ItemError::North => "latitude too far from home",
            ItemError::East => "longitude too far from home",
            ItemError::Altitude => "altitude below home/too high",
            ItemError::NoSpace => "mission full (64 items)",
            ItemError::Sequence => "no such item",
            ItemError::JumpTarget => "jump target not in mission",
            ItemError::JumpRepeat => "repeat not in 0..1000",
            ItemError::TooManyJumps => "more than 8 jumps",
            ItemError::Servo => "not PLB_SPRAY_SERVO",
            ItemError::Pwm => "PWM not in 800..2200 us",
            ItemError::Actuator => "sprayer value not in -1..1",
        }
    }
}

fn check_ne(north: f32, east: f32) -> Result<(), ItemError> {
    if !(north.is_finite() && north.abs() <= MAX_ITEM_DISTANCE_M) {
        return Err(ItemError::North);
    }
    if !(east.is_finite() && east.abs() <= MAX_ITEM_DISTANCE_M) {
        return Err(ItemError::East);
    }
    Ok(())
}

fn check_alt(alt_m: f32) -> Result<(), ItemError> {
    if alt_m.is_finite() && (0.0..=MAX_ITEM_ALT_M).contains(&alt_m) {
        Ok(())
    } else {
        Err(ItemError::Altitude)
    }
}

fn check_pos(p: &Vector3<f32>) -> Result<(), ItemError> {
    check_ne(p.x, p.y)?;
    check_alt(-p.z)
}

fn check_time(t: f32) -> Result<(), ItemError> {
    if t.is_finite() && (0.0..=MAX_ITEM_TIME_S).contains(&t) { Ok(()) } else { Err(ItemError::Time) }
}

impl MissionItem {
    /// Check the values: finite, within range, altitude not below home. The first bad field,
    /// in MAVLink parameter order, is reported.
    pub fn validate(&self) -> Result<(), ItemError> {
        match *self {
            MissionItem::Waypoint { pos_ned_m, hold_s, accept_radius_m, yaw_rad } => {
                check_time(hold_s)?;
                if let Some(r) = accept_radius_m
                    && !(r.is_finite() && r > 0.0 && r <= MAX_ITEM_DISTANCE_M)
                {
                    return Err(ItemError::AcceptRadius);
                }
                if let Some(y) = yaw_rad
                    && !y.is_finite()
                {
                    return Err(ItemError::Yaw);
                }
                check_pos(&pos_ned_m)
            }
            MissionItem::Takeoff { alt_m } => {
                check_alt(alt_m)?;
                if alt_m > 0.0 { Ok(()) } else { Err(ItemError::Altitude) }
            }
            MissionItem::Land { ne_m } => ne_m.map_or(Ok(()), |ne| check_ne(ne.x, ne.y)),
            MissionItem::ReturnToLaunch => Ok(()),
            MissionItem::ChangeSpeed { speed_m_s } => {
                if speed_m_s.is_finite() && speed_m_s > 0.0 && speed_m_s <= MAX_ITEM_SPEED_M_S {
                    Ok(())
                } else {
                    Err(ItemError::Speed)
                }
            }
            MissionItem::LoiterTime { time_s, pos_ned_m } => {
                check_time(time_s)?;
                pos_ned_m.map_or(Ok(()), |p| check_pos(&p))
            }
            MissionItem::Jump { repeat, .. } => {
                if repeat <= MAX_JUMP_REPEAT {
                    Ok(())
                } else {
                    Err(ItemError::JumpRepeat)
                }
            }
            MissionItem::Spray { .. } | MissionItem::LandStart | MissionItem::Ignored => Ok(()),
        }
    }

    /// A navigation item (reported with `MISSION_ITEM_REACHED`), as opposed to a DO item.
    pub fn is_nav(&self) -> bool {
        !matches!(
            self,
            MissionItem::ChangeSpeed { .. }
                | MissionItem::ReturnToLaunch
                | MissionItem::Spray { .. }
                | MissionItem::Jump { .. }
                | MissionItem::LandStart
                | MissionItem::Ignored
        )
    }
}

/// A list of at most [`MISSION_CAPACITY`] valid items.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mission {
    items: Vec<MissionItem, MISSION_CAPACITY>,
}

impl Mission {
    /// An empty mission.
    pub const fn new() -> Self {
        Self { items: Vec::new() }
    }

    /// A mission of `items`, or the index and error of the first bad one.
    pub fn from_items(items: &[MissionItem]) -> Result<Self, (usize, ItemError)> {
        if items.len() > MISSION_CAPACITY {
            return Err((MISSION_CAPACITY, ItemError::NoSpace));
        }
        let mut m = Mission::new();
        for (i, item) in items.iter().enumerate() {
            m.push(*item).map_err(|e| (i, e))?;
        }
        m.check()?;
        Ok(m)
    }

    /// The checks that need the whole list: every jump targets another item of the mission,
    /// and there are at most [`MAX_JUMPS`] jumps. The index and error of the first bad item.
    pub fn check(&self) -> Result<(), (usize, ItemError)> {
        let mut jumps = 0;
        for (i, item) in self.items.iter().enumerate() {
            if let MissionItem::Jump { target, .. } = *item {
                jumps += 1;
                if jumps > MAX_JUMPS {
                    return Err((i, ItemError::TooManyJumps));
                }
                if usize::from(target) >= self.items.len() || usize::from(target) == i {
                    return Err((i, ItemError::JumpTarget));
                }
            }
        }
        Ok(())
    }

    /// The jump's slot in the counter table: how many jumps come before item `index`.
    pub fn jump_slot(&self, index: usize) -> usize {
        self.items.iter().take(index).filter(|i| matches!(i, MissionItem::Jump { .. })).count()
    }

    /// Append a validated item.
    pub fn push(&mut self, item: MissionItem) -> Result<(), ItemError> {
        item.validate()?;
        self.items.push(item).map_err(|_| ItemError::NoSpace)
    }

    /// Remove every item.
    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// The items.
    pub fn items(&self) -> &[MissionItem] {
        &self.items
    }

    /// The item at `index`.
    pub fn get(&self, index: usize) -> Option<&MissionItem> {
        self.items.get(index)
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// No items.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

/// Mission state, as `MISSION_CURRENT.mission_state` (`MISSION_STATE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissionState {
    /// No mission loaded.
    NoMission,
    /// Loaded, not started (or restarted).
    NotStarted,
    /// Being flown (AUTO.MISSION and armed).
    Active,
    /// Started, then left before its end.
    Paused,
    /// Every item done.
    Complete,
}

/// What `MISSION_CURRENT` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionProgress {
    /// Current item (`seq`); equal to `total` once complete.
    pub current: u16,
    /// Number of items.
    pub total: u16,
    /// State.
    pub state: MissionState,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(x: f32, y: f32, z: f32) -> MissionItem {
        MissionItem::Waypoint {
            pos_ned_m: Vector3::new(x, y, z),
            hold_s: 0.0,
            accept_radius_m: None,
            yaw_rad: None,
        }
    }

    #[test]
    fn valid_items_are_accepted() {
        let items = [
            MissionItem::Takeoff { alt_m: 5.0 },
            wp(10.0, -5.0, -5.0),
            MissionItem::ChangeSpeed { speed_m_s: 1.0 },
            MissionItem::LoiterTime { time_s: 3.0, pos_ned_m: None },
            MissionItem::Land { ne_m: Some(Vector2::new(0.0, 0.0)) },
            MissionItem::ReturnToLaunch,
        ];
        let m = Mission::from_items(&items);
        assert_eq!(m.as_ref().map(Mission::len), Ok(items.len()));
    }

    fn wp_with(pos: Vector3<f32>, hold_s: f32, radius: Option<f32>, yaw: Option<f32>) -> MissionItem {
        MissionItem::Waypoint { pos_ned_m: pos, hold_s, accept_radius_m: radius, yaw_rad: yaw }
    }

    #[test]
    fn invalid_items_are_refused_with_the_field_at_fault() {
        let p = Vector3::new(1.0, 2.0, -3.0);
        assert_eq!(wp_with(p, 0.0, Some(1.0), Some(0.0)).validate(), Ok(()));
        let cases = [
            (wp_with(Vector3::new(f32::NAN, 0.0, -1.0), 0.0, None, None), ItemError::North),
            (wp_with(Vector3::new(0.0, 2.0e4, -1.0), 0.0, None, None), ItemError::East),
            // Below home: the local origin is at home level.
            (wp_with(Vector3::new(0.0, 0.0, 1.0), 0.0, None, None), ItemError::Altitude),
            (wp_with(Vector3::new(0.0, 0.0, f32::INFINITY), 0.0, None, None), ItemError::Altitude),
            (wp_with(p, -1.0, None, None), ItemError::Time),
            (wp_with(p, f32::NAN, None, None), ItemError::Time),
            (wp_with(p, 0.0, Some(0.0), None), ItemError::AcceptRadius),
            (wp_with(p, 0.0, None, Some(f32::NAN)), ItemError::Yaw),
            (MissionItem::Takeoff { alt_m: 0.0 }, ItemError::Altitude),
            (MissionItem::Takeoff { alt_m: f32::NAN }, ItemError::Altitude),
            (MissionItem::ChangeSpeed { speed_m_s: -1.0 }, ItemError::Speed),
            (MissionItem::ChangeSpeed { speed_m_s: f32::INFINITY }, ItemError::Speed),
            (MissionItem::LoiterTime { time_s: 1.0e6, pos_ned_m: None }, ItemError::Time),
            (
                MissionItem::LoiterTime { time_s: 1.0, pos_ned_m: Some(Vector3::new(0.0, 0.0, 0.5)) },
                ItemError::Altitude,
            ),
            (MissionItem::Land { ne_m: Some(Vector2::new(0.0, f32::NAN)) }, ItemError::East),
        ];
        for (item, err) in cases {
            assert_eq!(item.validate(), Err(err), "{item:?}");
        }
    }

    #[test]
    fn item_size_matches_the_documented_budget() {
        std::println!("MissionItem {} B, Mission {} B", size_of::<MissionItem>(), size_of::<Mission>());
        assert!(size_of::<MissionItem>() <= 32);
        assert!(size_of::<Mission>() <= 32 * MISSION_CAPACITY + 8);
    }

    #[test]
    fn a_full_mission_refuses_more_items_and_reports_the_bad_index() {
        let mut m = Mission::new();
        for _ in 0..MISSION_CAPACITY {
            assert_eq!(m.push(wp(0.0, 0.0, -2.0)), Ok(()));
        }
        assert_eq!(m.push(wp(0.0, 0.0, -2.0)), Err(ItemError::NoSpace));
        assert_eq!(m.len(), MISSION_CAPACITY);
        let items = [wp(0.0, 0.0, -2.0), MissionItem::ChangeSpeed { speed_m_s: 0.0 }];
        assert_eq!(Mission::from_items(&items), Err((1, ItemError::Speed)));
        let too_many = [wp(0.0, 0.0, -2.0); MISSION_CAPACITY + 1];
        assert_eq!(Mission::from_items(&too_many), Err((MISSION_CAPACITY, ItemError::NoSpace)));
    }
}
