//! The [`Vehicle`] trait the flight core implements, and the plain data it exchanges.
//!
//! Everything here is SI (m, m/s, rad, V, A, kg) in the local NED frame about home, body FRD.
//! Latitude/longitude are integer degE7 (see [`crate::geo`] for why). MAVLink units (cm, mm,
//! cdeg, mV, %) appear only in the endpoint, when messages are built.

pub use crate::fence::{PlanItem, PlanKind};
use crate::geo::Home;
use crate::px4::Px4Mode;
use plumb_hal::{BatteryStatus, GpsStatus, Instant, PayloadSample, SensorHealth};

// The flight core's own types, sent as they are (the wire numbers are mapped where messages are
// built, in `streams` and `params`).
pub use plumb_firmware::nav::{ItemError, LandedState, MISSION_CAPACITY, MissionState};
pub use plumb_firmware::params::ParamKind;

/// Longest STATUSTEXT text (the MAVLink field is 50 bytes; longer texts are cut, not chunked).
pub const STATUSTEXT_LEN: usize = 50;

/// Capacity of [`EventQueue`]: a tick produces at most a few events (a mode change, a reached
/// waypoint, a warning), and the endpoint drains [`crate::EVENTS_PER_POLL`] per poll, so 16
/// absorbs a burst of several ticks.
pub const EVENT_QUEUE_LEN: usize = 16;

/// A queue the vehicle may use for its events; [`Vehicle::next_event`] pops from it.
pub type EventQueue = heapless::Deque<Event, EVENT_QUEUE_LEN>;

/// A mission list of at most [`MISSION_CAPACITY`] items, for the vehicle's accepted copy.
pub type MissionList = heapless::Vec<MissionItem, MISSION_CAPACITY>;

/// STATUSTEXT severity (MAV_SEVERITY): the syslog scale, Emergency (0) to Debug (7), which the
/// flight log's 'L' messages use too; one type for both, declared with the log in the core.
pub use plumb_firmware::ulog::Level as Severity;

/// A STATUSTEXT: severity and up to [`STATUSTEXT_LEN`] bytes of text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusText {
    /// Severity.
    pub severity: Severity,
    /// Text (cut to [`STATUSTEXT_LEN`] bytes at a character boundary).
    pub text: heapless::String<STATUSTEXT_LEN>,
}

impl StatusText {
    /// A text of `severity`; `text` is cut to [`STATUSTEXT_LEN`] bytes at a character boundary.
    pub fn new(severity: Severity, text: &str) -> Self {
        // The longest prefix of whole characters that fits, in one piece (issue 10: not char by
        // char, which decodes and re-encodes UTF-8: 0.3 KB of the M4 image).
        let mut cut = text.len().min(STATUSTEXT_LEN);
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        let mut out = heapless::String::new();
        let _ = out.push_str(text.get(..cut).unwrap_or(""));
        Self { severity, text: out }
    }
}

/// A STATUSTEXT's text built from pieces into a `heapless::String<CAP>` as `write!` builds it
/// there (a piece that does not fit whole is dropped, and everything after it), without
/// `core::fmt`: its `write`, padding and integer `Display` were ~2.5 KB of the M4 image (issue 10).
pub(crate) struct Text<const CAP: usize> {
    s: heapless::String<CAP>,
    full: bool,
}

impl<const CAP: usize> Text<CAP> {
    pub(crate) fn new() -> Self {
        Self { s: heapless::String::new(), full: false }
    }

    /// Append `piece`.
    // Not inlined: two dozen pieces in the status texts (issue 10).
    #[inline(never)]
    pub(crate) fn s(&mut self, piece: &str) -> &mut Self {
        if !self.full && self.s.push_str(piece).is_err() {
            self.full = true;
        }
        self
    }

    /// Append `v` in decimal.
    pub(crate) fn u(&mut self, v: u32) -> &mut Self {
        let mut digits = [0u8; 10];
        let mut n = 0;
        let mut v = v;
        for d in digits.iter_mut() {
            *d = b'0' + (v % 10) as u8;
            n += 1;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        if self.full || CAP - self.s.len() < n {
            self.full = true;
            return self;
        }
        // Each digit a one-digit piece (a char's push would encode UTF-8 in line); they fit.
        const DIGITS: [&str; 10] = ["0", "1", "2", "3", "4", "5", "6", "7", "8", "9"];
        for &d in digits.iter().take(n).rev() {
            self.s(DIGITS.get(usize::from(d - b'0')).copied().unwrap_or(""));
        }
        self
    }

    /// The text so far.
    pub(crate) fn as_str(&self) -> &str {
        &self.s
    }
}

/// A command result, mapped 1:1 onto MAV_RESULT 0–6.
///
/// MAV_RESULT 7, 8 and 9 are deliberately absent: MAVSDK 4.1 aborts its process on them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CmdResult {
    /// MAV_RESULT_ACCEPTED (0).
    Accepted,
    /// MAV_RESULT_TEMPORARILY_REJECTED (1): valid but not now (e.g. no home yet).
    TemporarilyRejected,
    /// MAV_RESULT_DENIED (2): invalid parameters or not allowed.
    Denied,
    /// MAV_RESULT_UNSUPPORTED (3): unknown command.
    Unsupported,
    /// MAV_RESULT_FAILED (4): valid, but executing it failed (e.g. pre-arm checks).
    Failed,
    /// MAV_RESULT_IN_PROGRESS (5): the vehicle sends the final result later as
    /// [`Event::CommandDone`].
    InProgress,
    /// MAV_RESULT_CANCELLED (6).
    Cancelled,
}

impl CmdResult {
    /// Every result.
    pub const ALL: [CmdResult; 7] = [
        CmdResult::Accepted,
        CmdResult::TemporarilyRejected,
        CmdResult::Denied,
        CmdResult::Unsupported,
        CmdResult::Failed,
        CmdResult::InProgress,
        CmdResult::Cancelled,
    ];

    /// The MAV_RESULT value sent in COMMAND_ACK (always 0..=6).
    pub const fn mav_result(self) -> u8 {
        match self {
            CmdResult::Accepted => 0,
            CmdResult::TemporarilyRejected => 1,
            CmdResult::Denied => 2,
            CmdResult::Unsupported => 3,
            CmdResult::Failed => 4,
            CmdResult::InProgress => 5,
            CmdResult::Cancelled => 6,
        }
    }
}

/// What a command handler returns: the result, and optionally a text the endpoint sends as
/// STATUSTEXT right after the COMMAND_ACK (e.g. `Failed` + "PreArm: battery low").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// The COMMAND_ACK result.
    pub result: CmdResult,
    /// Why, for the operator.
    pub text: Option<StatusText>,
}

impl Outcome {
    /// Accepted, no text.
    pub const ACCEPTED: Outcome = Outcome { result: CmdResult::Accepted, text: None };
    /// Unsupported, no text.
    pub const UNSUPPORTED: Outcome = Outcome { result: CmdResult::Unsupported, text: None };

    /// `result` without a text.
    pub const fn new(result: CmdResult) -> Self {
        Self { result, text: None }
    }

    /// `result` with a text of `severity`.
    pub fn with_text(result: CmdResult, severity: Severity, text: &str) -> Self {
        Self { result, text: Some(StatusText::new(severity, text)) }
    }

    /// Denied, with a warning text.
    pub fn denied(text: &str) -> Self {
        Self::with_text(CmdResult::Denied, Severity::Warning, text)
    }

    /// Failed, with a critical text (PX4 sends pre-arm failures as critical).
    pub fn failed(text: &str) -> Self {
        Self::with_text(CmdResult::Failed, Severity::Critical, text)
    }

    /// Temporarily rejected, with a warning text.
    pub fn temporarily_rejected(text: &str) -> Self {
        Self::with_text(CmdResult::TemporarilyRejected, Severity::Warning, text)
    }
}

/// Overall system state for HEARTBEAT `system_status` (MAV_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SystemState {
    /// Booting.
    Boot,
    /// Calibrating.
    Calibrating,
    /// Ready, disarmed.
    #[default]
    Standby,
    /// Armed, motors may spin.
    Active,
    /// A failsafe is active but the vehicle still controls itself.
    Critical,
    /// Lost control, going down.
    Emergency,
    /// Flight terminated.
    FlightTermination,
}

/// What HEARTBEAT and EXTENDED_SYS_STATE report; a change triggers an immediate HEARTBEAT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VehicleStatus {
    /// Motors armed.
    pub armed: bool,
    /// Current flight mode.
    pub mode: Px4Mode,
    /// Landed state.
    pub landed: LandedState,
    /// System state.
    pub state: SystemState,
}

/// Health of the subsystems, mapped onto SYS_STATUS sensor bits (MAVSDK health, QGC).
///
/// Each `true` sets the sensor's health bit; every listed sensor is reported present and
/// enabled (RC only when `rc` is `Some`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Health {
    /// The board's sensors and outputs (GPS: MAVSDK `is_global_position_ok` needs it).
    pub sensors: SensorHealth,
    /// RC receiver: `None` if there is none, else its health.
    pub rc: Option<bool>,
    /// Arming would be accepted now (MAV_SYS_STATUS_PREARM_CHECK; MAVSDK `is_armable`).
    pub prearm: bool,
    /// Geofence (MAV_SYS_STATUS_GEOFENCE): `None` if no fence rule is in force, else
    /// `Some(false)` while breached, as PX4.
    pub geofence: Option<bool>,
}

impl Health {
    /// Everything present and healthy, no RC receiver.
    pub const ALL_OK: Health =
        Health { sensors: SensorHealth::ALL_OK, rc: None, prearm: true, geofence: None };
}

/// One telemetry snapshot, read by the endpoint once per poll.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Position, local NED about home \[m\].
    pub pos_ned_m: [f32; 3],
    /// Velocity, local NED \[m/s\].
    pub vel_ned_m_s: [f32; 3],
    /// Attitude, rotation body FRD → NED, as `[w, x, y, z]` (Euler angles are derived from
    /// it, ZYX as in MAVLink ATTITUDE).
    pub q_frd_to_ned: [f32; 4],
    /// Body angular rate, FRD \[rad/s\].
    pub rates_frd_rad_s: [f32; 3],
    /// Home, the origin of the local frame; `None` until known (then no HOME_POSITION,
    /// GLOBAL_POSITION_INT or GPS_RAW_INT position is sent).
    pub home: Option<Home>,
    /// Battery.
    pub battery: BatteryStatus,
    /// GPS receiver.
    pub gps: GpsStatus,
    /// Sequence number of the current mission item.
    pub mission_current: u16,
    /// Mission progress.
    pub mission_state: MissionState,
    /// Slung payload estimate.
    pub payload: PayloadSample,
    /// Subsystem health.
    pub health: Health,
    /// Collective thrust command as a fraction in `[0, 1]` (VFR_HUD throttle).
    pub throttle: f32,
}

impl Default for Telemetry {
    fn default() -> Self {
        Self {
            pos_ned_m: [0.0; 3],
            vel_ned_m_s: [0.0; 3],
            q_frd_to_ned: [1.0, 0.0, 0.0, 0.0],
            rates_frd_rad_s: [0.0; 3],
            home: None,
            battery: BatteryStatus::default(),
            gps: GpsStatus::default(),
            mission_current: 0,
            mission_state: MissionState::NoMission,
            payload: PayloadSample::default(),
            health: Health::default(),
            throttle: 0.0,
        }
    }
}

/// One parameter, as [`Vehicle::param`] shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param<'a> {
    /// Name, at most 16 bytes (longer names are cut on the wire).
    pub name: &'a str,
    /// Kind.
    pub kind: ParamKind,
    /// Value; for [`ParamKind::Int`] an exact integer (|v| ≤ 2^24).
    pub value: f32,
}

/// Why a parameter was not set (sent as PARAM_ERROR, then the unchanged value is echoed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamSetError {
    /// No such parameter (MAV_PARAM_ERROR_DOES_NOT_EXIST).
    DoesNotExist,
    /// Outside the parameter's range (VALUE_OUT_OF_RANGE).
    OutOfRange,
    /// NaN or infinite (VALUE_OUT_OF_RANGE).
    NotFinite,
    /// A fractional value for an integer parameter (VALUE_OUT_OF_RANGE).
    NotInteger,
    /// Not writable now (PERMISSION_DENIED), e.g. while armed.
    PermissionDenied,
    /// Never writable (READ_ONLY).
    ReadOnly,
    /// The value's type cannot be used (TYPE_UNSUPPORTED), e.g. a 64-bit type.
    TypeUnsupported,
}

/// A mission item command the endpoint accepts; anything else is refused with
/// MAV_MISSION_UNSUPPORTED before the vehicle sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionCommand {
    /// MAV_CMD_NAV_WAYPOINT (16): p1 hold \[s\], p2 acceptance radius \[m\], p4 yaw \[deg\].
    Waypoint,
    /// MAV_CMD_NAV_LOITER_TIME (19): p1 time \[s\].
    LoiterTime,
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH (20).
    ReturnToLaunch,
    /// MAV_CMD_NAV_LAND (21).
    Land,
    /// MAV_CMD_NAV_TAKEOFF (22).
    Takeoff,
    /// MAV_CMD_NAV_DELAY (93): p1 delay \[s\] (MAVSDK emits it for `loiter_time_s`).
    Delay,
    /// MAV_CMD_DO_CHANGE_SPEED (178): p1 speed type, p2 speed \[m/s\].
    ChangeSpeed,
    /// MAV_CMD_DO_JUMP (177): p1 target item, p2 repeat count.
    Jump,
    /// MAV_CMD_DO_SET_SERVO (183): p1 servo number, p2 PWM \[µs\] (the sprayer's servo).
    SetServo,
    /// MAV_CMD_DO_SET_ACTUATOR (187): p1..p6 actuator sets 1..6 (−1..1, NaN: unchanged).
    SetActuator,
    /// MAV_CMD_DO_LAND_START (189): marks the landing sequence.
    LandStart,
    /// MAV_CMD_DO_DIGICAM_CONTROL (203): accepted, ignored (no camera).
    DigicamControl,
    /// MAV_CMD_DO_SET_CAM_TRIGG_DIST (206): accepted, ignored (no camera).
    CamTriggerDistance,
    /// MAV_CMD_IMAGE_START_CAPTURE (2000): accepted, ignored (no camera).
    ImageStartCapture,
    /// MAV_CMD_IMAGE_STOP_CAPTURE (2001): accepted, ignored (no camera).
    ImageStopCapture,
}

impl MissionCommand {
    /// The MAV_CMD id.
    pub const fn id(self) -> u16 {
        match self {
            MissionCommand::Waypoint => 16,
            MissionCommand::LoiterTime => 19,
            MissionCommand::ReturnToLaunch => 20,
            MissionCommand::Land => 21,
            MissionCommand::Takeoff => 22,
            MissionCommand::Delay => 93,
            MissionCommand::ChangeSpeed => 178,
            MissionCommand::Jump => 177,
            MissionCommand::SetServo => 183,
            MissionCommand::SetActuator => 187,
            MissionCommand::LandStart => 189,
            MissionCommand::DigicamControl => 203,
            MissionCommand::CamTriggerDistance => 206,
            MissionCommand::ImageStartCapture => 2000,
            MissionCommand::ImageStopCapture => 2001,
        }
    }

    /// The MAV_CMD name without its `MAV_CMD_` prefix (as QGC and MAVProxy show it).
    pub const fn name(self) -> &'static str {
        match self {
            MissionCommand::Waypoint => "NAV_WAYPOINT",
            MissionCommand::LoiterTime => "NAV_LOITER_TIME",
            MissionCommand::ReturnToLaunch => "NAV_RETURN_TO_LAUNCH",
            MissionCommand::Land => "NAV_LAND",
            MissionCommand::Takeoff => "NAV_TAKEOFF",
            MissionCommand::Delay => "NAV_DELAY",
            MissionCommand::ChangeSpeed => "DO_CHANGE_SPEED",
            MissionCommand::Jump => "DO_JUMP",
            MissionCommand::SetServo => "DO_SET_SERVO",
            MissionCommand::SetActuator => "DO_SET_ACTUATOR",
            MissionCommand::LandStart => "DO_LAND_START",
            MissionCommand::DigicamControl => "DO_DIGICAM_CONTROL",
            MissionCommand::CamTriggerDistance => "DO_SET_CAM_TRIGG_DIST",
            MissionCommand::ImageStartCapture => "IMAGE_START_CAPTURE",
            MissionCommand::ImageStopCapture => "IMAGE_STOP_CAPTURE",
        }
    }

    /// A camera item, accepted and ignored (with one STATUSTEXT per kind and upload).
    pub const fn is_camera(self) -> bool {
        matches!(
            self,
            MissionCommand::DigicamControl
                | MissionCommand::CamTriggerDistance
                | MissionCommand::ImageStartCapture
                | MissionCommand::ImageStopCapture
        )
    }

    /// The command for a MAV_CMD id, if supported in missions.
    pub const fn from_id(id: u16) -> Option<Self> {
        Some(match id {
            16 => MissionCommand::Waypoint,
            19 => MissionCommand::LoiterTime,
            20 => MissionCommand::ReturnToLaunch,
            21 => MissionCommand::Land,
            22 => MissionCommand::Takeoff,
            93 => MissionCommand::Delay,
            178 => MissionCommand::ChangeSpeed,
            177 => MissionCommand::Jump,
            183 => MissionCommand::SetServo,
            187 => MissionCommand::SetActuator,
            189 => MissionCommand::LandStart,
            203 => MissionCommand::DigicamControl,
            206 => MissionCommand::CamTriggerDistance,
            2000 => MissionCommand::ImageStartCapture,
            2001 => MissionCommand::ImageStopCapture,
            _ => return None,
        })
    }

    /// True for commands with a position (x = lat, y = lon, z = alt in a global frame).
    pub const fn has_position(self) -> bool {
        matches!(
            self,
            MissionCommand::Waypoint
                | MissionCommand::LoiterTime
                | MissionCommand::Land
                | MissionCommand::Takeoff
        )
    }
}

/// Reference of a mission item's altitude.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AltRef {
    /// Above mean sea level.
    Amsl,
    /// Above home.
    Home,
    /// Above terrain (Plumb has no terrain model and treats it as above home).
    Terrain,
    /// The item has no position (MAV_FRAME_MISSION).
    None,
}

/// A mission item frame; the wire value is kept so a download returns what was uploaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionFrame {
    /// MAV_FRAME_GLOBAL (0), AMSL.
    Global,
    /// MAV_FRAME_MISSION (2), no position.
    Mission,
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT (3), above home (what MAVSDK 4.1 sends).
    GlobalRelativeAlt,
    /// MAV_FRAME_GLOBAL_INT (5), AMSL.
    GlobalInt,
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (6), above home.
    GlobalRelativeAltInt,
    /// MAV_FRAME_GLOBAL_TERRAIN_ALT (10).
    GlobalTerrainAlt,
    /// MAV_FRAME_GLOBAL_TERRAIN_ALT_INT (11).
    GlobalTerrainAltInt,
}

impl MissionFrame {
    /// The MAV_FRAME value.
    pub const fn id(self) -> u8 {
        match self {
            MissionFrame::Global => 0,
            MissionFrame::Mission => 2,
            MissionFrame::GlobalRelativeAlt => 3,
            MissionFrame::GlobalInt => 5,
            MissionFrame::GlobalRelativeAltInt => 6,
            MissionFrame::GlobalTerrainAlt => 10,
            MissionFrame::GlobalTerrainAltInt => 11,
        }
    }

    /// The frame for a MAV_FRAME value, if accepted in missions.
    pub const fn from_id(id: u8) -> Option<Self> {
        Some(match id {
            0 => MissionFrame::Global,
            2 => MissionFrame::Mission,
            3 => MissionFrame::GlobalRelativeAlt,
            5 => MissionFrame::GlobalInt,
            6 => MissionFrame::GlobalRelativeAltInt,
            10 => MissionFrame::GlobalTerrainAlt,
            11 => MissionFrame::GlobalTerrainAltInt,
            _ => return None,
        })
    }

    /// What the altitude is relative to (0/5, 3/6 and 10/11 are synonyms).
    pub const fn alt_ref(self) -> AltRef {
        match self {
            MissionFrame::Global | MissionFrame::GlobalInt => AltRef::Amsl,
            MissionFrame::GlobalRelativeAlt | MissionFrame::GlobalRelativeAltInt => AltRef::Home,
            MissionFrame::GlobalTerrainAlt | MissionFrame::GlobalTerrainAltInt => AltRef::Terrain,
            MissionFrame::Mission => AltRef::None,
        }
    }
}

/// One mission item (MISSION_ITEM_INT without the transfer fields).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    /// Command.
    pub command: MissionCommand,
    /// Frame of x/y/z.
    pub frame: MissionFrame,
    /// param1..param4, as the command defines them (NaN = default).
    pub params: [f32; 4],
    /// Latitude \[degE7\] (0 for items without a position).
    pub lat_e7: i32,
    /// Longitude \[degE7\].
    pub lon_e7: i32,
    /// Altitude \[m\], relative to [`MissionFrame::alt_ref`].
    pub alt_m: f32,
    /// Continue to the next item when done.
    pub autocontinue: bool,
}

impl MissionItem {
    /// The item's position in the local NED frame about `home` \[m\], if it has one.
    /// Terrain-relative altitudes are taken as above home (no terrain model).
    pub fn pos_ned_m(&self, home: &Home) -> Option<[f32; 3]> {
        if !self.command.has_position() {
            return None;
        }
        let [north, east] = home.north_east_m(self.lat_e7, self.lon_e7);
        let down = match self.frame.alt_ref() {
            AltRef::Amsl => home.alt_amsl_m - self.alt_m,
            AltRef::Home | AltRef::Terrain => -self.alt_m,
            AltRef::None => return None,
        };
        Some([north, east, down])
    }
}

/// Why a mission item or mission was refused (sent as MISSION_ACK type; the old mission stays).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionError {
    /// MAV_MISSION_ERROR (generic).
    Error,
    /// MAV_MISSION_UNSUPPORTED_FRAME.
    UnsupportedFrame,
    /// MAV_MISSION_UNSUPPORTED (command).
    Unsupported,
    /// MAV_MISSION_NO_SPACE.
    NoSpace,
    /// MAV_MISSION_INVALID (some parameter).
    Invalid,
    /// MAV_MISSION_INVALID_PARAM1 .. PARAM4: `InvalidParam(n)` with n in 1..=4.
    InvalidParam(u8),
    /// MAV_MISSION_INVALID_PARAM5_X (latitude).
    InvalidX,
    /// MAV_MISSION_INVALID_PARAM6_Y (longitude).
    InvalidY,
    /// MAV_MISSION_INVALID_PARAM7 (altitude).
    InvalidZ,
    /// MAV_MISSION_INVALID_SEQUENCE.
    InvalidSequence,
    /// MAV_MISSION_DENIED (e.g. changing the mission while flying it).
    Denied,
    /// The navigator refused the item's values: the MAV_MISSION_INVALID_* of the field at
    /// fault, with the navigator's reason.
    Item(ItemError),
}

impl MissionError {
    /// Why, in a few words (after the item's name in a STATUSTEXT).
    pub const fn reason(self) -> &'static str {
        match self {
            MissionError::Error => "mission error",
            MissionError::UnsupportedFrame => "unsupported frame",
            MissionError::Unsupported => "unsupported command",
            MissionError::NoSpace => "mission full (64 items)",
            MissionError::Invalid => "invalid parameter",
            MissionError::InvalidParam(1) => "param1 invalid",
            MissionError::InvalidParam(2) => "param2 invalid",
            MissionError::InvalidParam(3) => "param3 invalid",
            MissionError::InvalidParam(4) => "param4 invalid",
            MissionError::InvalidParam(_) => "invalid parameter",
            MissionError::InvalidX => "latitude invalid",
            MissionError::InvalidY => "longitude invalid",
            MissionError::InvalidZ => "altitude invalid",
            MissionError::InvalidSequence => "bad sequence number",
            MissionError::Denied => "denied while flying it",
            MissionError::Item(e) => e.reason(),
        }
    }
}

/// A refused mission item: its index, its MAV_CMD and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionRefusal {
    /// Index (`seq`) of the item.
    pub seq: u16,
    /// Its MAV_CMD (the number, as it may be one the vehicle does not know).
    pub command: u16,
    /// Why.
    pub error: MissionError,
}

impl MissionRefusal {
    /// `Item 3 DO_SET_SERVO: not PLB_SPRAY_SERVO`: the STATUSTEXT (cut to 50 bytes).
    pub fn text(&self) -> StatusText {
        let mut s = Text::<96>::new();
        s.s("Item ").u(u32::from(self.seq)).s(" ");
        match MissionCommand::from_id(self.command) {
            Some(c) => s.s(c.name()),
            None => s.s("cmd ").u(u32::from(self.command)),
        };
        s.s(": ").s(self.error.reason());
        StatusText::new(Severity::Error, s.as_str())
    }
}

/// Frame of an offboard setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointFrame {
    /// MAV_FRAME_LOCAL_NED (1): local NED about home.
    LocalNed,
    /// MAV_FRAME_LOCAL_OFFSET_NED (7): NED offsets from the current position.
    LocalOffsetNed,
    /// MAV_FRAME_BODY_NED (8): velocity/acceleration along the heading (forward, right, down);
    /// MAVSDK `set_velocity_body`.
    BodyNed,
    /// MAV_FRAME_BODY_OFFSET_NED (9): offsets along the heading.
    BodyOffsetNed,
}

/// An offboard setpoint (SET_POSITION_TARGET_LOCAL_NED), `None` where type_mask ignores it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardSetpoint {
    /// When it was received (the vehicle checks the stream is alive, e.g. before OFFBOARD).
    pub t_received: Instant,
    /// Frame.
    pub frame: SetpointFrame,
    /// Position \[m\] per axis.
    pub pos_m: [Option<f32>; 3],
    /// Velocity \[m/s\] per axis.
    pub vel_m_s: [Option<f32>; 3],
    /// Acceleration \[m/s^2\] per axis (a force if `accel_is_force`).
    pub acc_m_s2: [Option<f32>; 3],
    /// Type mask bit 9 (FORCE_SET): the acceleration is a force.
    pub accel_is_force: bool,
    /// Yaw \[rad\].
    pub yaw_rad: Option<f32>,
    /// Yaw rate \[rad/s\].
    pub yaw_rate_rad_s: Option<f32>,
}

/// DO_CHANGE_SPEED speed type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedKind {
    /// Airspeed (0).
    Air,
    /// Ground speed (1).
    Ground,
    /// Climb rate (2).
    Climb,
    /// Descent rate (3).
    Descent,
}

/// DO_REPOSITION, converted to the local frame; `None` fields keep the current value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reposition {
    /// Target north/east about home \[m\].
    pub north_east_m: Option<[f32; 2]>,
    /// Target down \[m\] (negative is above home).
    pub down_m: Option<f32>,
    /// Target yaw \[rad\].
    pub yaw_rad: Option<f32>,
    /// Ground speed \[m/s\]; `None` = the default.
    pub ground_speed_m_s: Option<f32>,
    /// MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: switch to a guided/hold mode to fly there.
    pub change_mode: bool,
}

/// The x/y/frame of a COMMAND_INT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntPosition {
    /// MAV_FRAME value.
    pub frame: u8,
    /// x (degE7 latitude in global frames).
    pub x: i32,
    /// y (degE7 longitude in global frames).
    pub y: i32,
}

/// A command as received (COMMAND_LONG or COMMAND_INT), for [`Vehicle::command`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// MAV_CMD id.
    pub command: u16,
    /// param1..param7; for COMMAND_INT, param5/6 are x/y as floats and param7 is z.
    pub params: [f32; 7],
    /// For COMMAND_INT: the frame and the exact x/y.
    pub int_position: Option<IntPosition>,
}

/// Something the vehicle tells the ground, queued by the vehicle and drained by the endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    /// A STATUSTEXT, sent on every link.
    StatusText(StatusText),
    /// MISSION_ITEM_REACHED with this sequence number.
    MissionItemReached(u16),
    /// Send a HEARTBEAT now (the endpoint also does so by itself whenever
    /// [`Vehicle::status`] changes).
    StateChanged,
    /// The final COMMAND_ACK of a command answered [`CmdResult::InProgress`] (sent on every
    /// link with target 0/0, which MAVSDK accepts).
    CommandDone {
        /// MAV_CMD id.
        command: u16,
        /// Final result.
        result: CmdResult,
    },
}

/// The vehicle as the MAVLink endpoint sees it; implemented by the flight core.
///
/// Commands return an [`Outcome`]; the endpoint sends exactly one COMMAND_ACK per command
/// message. Optional services have defaults that refuse (UNSUPPORTED) or ignore.
pub trait Vehicle {
    /// Arm state, mode, landed state and system state (HEARTBEAT, EXTENDED_SYS_STATE).
    fn status(&self) -> VehicleStatus;

    /// The current telemetry snapshot.
    fn telemetry(&self) -> Telemetry;

    /// MAV_CMD_COMPONENT_ARM_DISARM: `arm` true to arm; `force` for magic 21196 (arm or
    /// disarm regardless of checks; MAVSDK 4.1's `arm_force()` sends a forced *disarm*).
    fn arm(&mut self, arm: bool, force: bool) -> Outcome;

    /// MAV_CMD_NAV_TAKEOFF: climb to `alt_amsl_m` (param7, AMSL), or to the default takeoff
    /// altitude above home when `None` (MAVSDK sends NaN).
    fn takeoff(&mut self, alt_amsl_m: Option<f32>) -> Outcome;

    /// MAV_CMD_NAV_LAND at the current position.
    fn land(&mut self) -> Outcome;

    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    fn return_to_launch(&mut self) -> Outcome;

    /// MAV_CMD_DO_SET_MODE with the custom-mode flag set. Accept only once switched (the
    /// endpoint then sends a HEARTBEAT). Always accept AUTO.LOITER while landed and disarmed.
    fn set_mode(&mut self, mode: Px4Mode) -> Outcome;

    /// MAV_CMD_MISSION_START from item `first` to `last` (`None` = the last item).
    fn mission_start(&mut self, _first: u16, _last: Option<u16>) -> Outcome {
        Outcome::UNSUPPORTED
    }

    /// MAV_CMD_DO_REPOSITION, already converted to the local frame.
    fn reposition(&mut self, _target: &Reposition) -> Outcome {
        Outcome::UNSUPPORTED
    }

    /// MAV_CMD_DO_CHANGE_SPEED; `speed_m_s` `None` = no change (-1 or NaN on the wire);
    /// `Some(-2.0)` = back to the default speed.
    fn change_speed(&mut self, _kind: SpeedKind, _speed_m_s: Option<f32>) -> Outcome {
        Outcome::UNSUPPORTED
    }

    /// Any other command.
    fn command(&mut self, _cmd: &Command) -> Outcome {
        Outcome::UNSUPPORTED
    }

    /// Number of parameters; indices are `0..param_count()`.
    fn param_count(&self) -> u16;

    /// Parameter `index`, or `None` if out of range.
    fn param(&self, index: u16) -> Option<Param<'_>>;

    /// The index of the parameter called `name` (default: a linear scan).
    fn param_index(&self, name: &str) -> Option<u16> {
        (0..self.param_count()).find(|&i| self.param(i).is_some_and(|p| p.name == name))
    }

    /// Set parameter `index` to `value` (an exact integer for [`ParamKind::Int`]); on error
    /// the old value must stay.
    fn param_set(&mut self, index: u16, value: f32) -> Result<(), ParamSetError>;

    /// Check one uploaded item before it is stored (default: accept).
    fn mission_check_item(&self, _seq: u16, _item: &MissionItem) -> Result<(), MissionError> {
        Ok(())
    }

    /// A complete uploaded mission (every item already checked); on `Err` the old mission
    /// must stay. An empty list clears the mission.
    fn mission_accept(&mut self, items: &[MissionItem]) -> Result<(), MissionError>;

    /// Number of items of the accepted mission.
    fn mission_count(&self) -> u16;

    /// Item `seq` of the accepted mission.
    fn mission_item(&self, seq: u16) -> Option<MissionItem>;

    /// MISSION_SET_CURRENT: make `seq` the current item.
    fn mission_set_current(&mut self, seq: u16) -> Result<(), MissionError>;

    /// MISSION_CLEAR_ALL.
    fn mission_clear(&mut self) -> Result<(), MissionError>;

    /// An offboard setpoint arrived (also outside OFFBOARD: keep its time).
    fn offboard_setpoint(&mut self, _sp: &OffboardSetpoint) {}

    /// Fence and rally lists are stored (else their uploads are UNSUPPORTED at once and they
    /// download empty). Default: no.
    fn plans_supported(&self) -> bool {
        false
    }

    /// A complete uploaded fence or rally list (each item structurally checked); on `Err`
    /// the old list must stay. An empty list clears it. Default: UNSUPPORTED.
    fn plan_accept(&mut self, _kind: PlanKind, _items: &[PlanItem]) -> Result<(), MissionError> {
        Err(MissionError::Unsupported)
    }

    /// Number of items of the accepted fence or rally list.
    fn plan_count(&self, _kind: PlanKind) -> u16 {
        0
    }

    /// Item `seq` of the accepted fence or rally list.
    fn plan_item(&self, _kind: PlanKind, _seq: u16) -> Option<PlanItem> {
        None
    }

    /// The next queued event, if any (see [`EventQueue`]).
    fn next_event(&mut self) -> Option<Event> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cut is the one of pushing whole characters until one does not fit.
    #[test]
    fn status_text_is_cut_at_the_last_whole_character_that_fits() {
        let pieces = ["a", "é", "€", "😀", "Failsafe: data link lost, ", "ü€"];
        let mut x = 7u32;
        for _ in 0..5_000 {
            let mut t = heapless::String::<96>::new();
            while t.len() < 70 {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                if t.push_str(pieces[x as usize % pieces.len()]).is_err() {
                    break;
                }
                let mut want = heapless::String::<STATUSTEXT_LEN>::new();
                for c in t.chars() {
                    if want.push(c).is_err() {
                        break;
                    }
                }
                assert_eq!(StatusText::new(Severity::Info, &t).text, want, "{t}");
            }
        }
    }

    #[test]
    fn no_command_result_maps_to_7_8_or_9() {
        // Exhaustive: CmdResult::ALL lists every variant (the match in mav_result is total).
        for r in CmdResult::ALL {
            assert!(r.mav_result() <= 6, "{r:?}");
        }
        let mut seen = [false; 7];
        for r in CmdResult::ALL {
            seen[usize::from(r.mav_result())] = true;
        }
        assert!(seen.iter().all(|&s| s), "0..=6 each produced once");
    }

    #[test]
    fn status_text_is_cut_at_fifty_bytes_on_a_char_boundary() {
        extern crate std;
        let long = "é".repeat(40); // 80 bytes
        let t = StatusText::new(Severity::Info, &long);
        assert_eq!(t.text.len(), 50);
        assert!(t.text.chars().all(|c| c == 'é'));
    }

    #[test]
    fn mission_frames_and_commands_round_trip_their_ids() {
        for id in 0..=255u8 {
            if let Some(f) = MissionFrame::from_id(id) {
                assert_eq!(f.id(), id);
            }
        }
        for id in 0..=u16::MAX {
            if let Some(c) = MissionCommand::from_id(id) {
                assert_eq!(c.id(), id);
            }
        }
    }

    #[test]
    fn mission_item_position_uses_the_frame_altitude_reference() {
        let home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };
        let mut item = MissionItem {
            command: MissionCommand::Waypoint,
            frame: MissionFrame::GlobalRelativeAlt,
            params: [0.0; 4],
            lat_e7: home.lat_e7,
            lon_e7: home.lon_e7,
            alt_m: 10.0,
            autocontinue: true,
        };
        assert_eq!(item.pos_ned_m(&home), Some([0.0, 0.0, -10.0]));
        item.frame = MissionFrame::GlobalInt;
        item.alt_m = 498.0;
        assert_eq!(item.pos_ned_m(&home), Some([0.0, 0.0, -10.0]));
        item.command = MissionCommand::ChangeSpeed;
        assert_eq!(item.pos_ned_m(&home), None);
    }
}
