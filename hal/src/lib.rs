//! The traits between the Plumb flight core and a board.
//!
//! The core (`plumb-firmware`) needs these things from a board: navigation and IMU samples, motor
//! outputs, a byte link for MAVLink, parameter storage and a clock, and for the ground station the
//! payload and the board's status (battery, GPS receiver, sensor health). Each is a small,
//! fallible trait here, named for its role; [`Readings`] is what one tick read from them. The SITL implements them on the host; a Cortex-M board
//! implements them over its drivers. Nothing here allocates.
//!
//! Frames and units follow the flight core: world frame NED, body frame FRD, SI units, radians.
//! Every sample carries its time of validity (when it was sampled, not when it was read).
#![no_std]
// Nothing on the loop path may panic: no unwrap/expect/panic!, no unchecked indexing (tests may).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)
)]
#![forbid(unsafe_code)]

use nalgebra::{UnitQuaternion, Vector3};

/// A point in time of the flight core's clock, in microseconds since boot.
///
/// The core never reads a clock: it is handed an `Instant` with every step. On the SITL this is
/// simulated time, so lockstep runs are bit-identical at any speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Instant(u64);

impl Instant {
    /// The instant `us` microseconds after boot.
    pub const fn from_micros(us: u64) -> Self {
        Self(us)
    }

    /// Microseconds since boot.
    pub const fn as_micros(self) -> u64 {
        self.0
    }

    /// Seconds since boot, for logs and telemetry.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / 1e6
    }

    /// `self - earlier` in microseconds, or 0 if `earlier` is later (never wraps, never panics).
    pub const fn micros_since(self, earlier: Instant) -> u64 {
        self.0.saturating_sub(earlier.0)
    }

    /// The instant `us` microseconds later (saturating).
    pub const fn add_micros(self, us: u64) -> Self {
        Self(self.0.saturating_add(us))
    }
}

/// Kind of a HAL error, so that the core can react without knowing the board's error type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// No new data arrived in time.
    Timeout,
    /// The bus or device failed.
    Bus,
    /// The value was outside what the device accepts.
    OutOfRange,
    /// Storage is full or a buffer has no room.
    Full,
    /// Anything else.
    Other,
}

/// An error of a HAL implementation.
pub trait Error: core::fmt::Debug {
    /// What kind of failure this is.
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// One navigation/IMU sample: the estimated state of the vehicle and the raw inertial signals.
///
/// All in SI units; position and velocity in the local NED frame about home; body signals FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavSample {
    /// When the sample is valid (sampled), not when it was read.
    pub t_valid: Instant,
    /// Position of the vehicle's centre of gravity, local NED \[m\].
    pub pos_ned_m: Vector3<f32>,
    /// Velocity, local NED \[m/s\].
    pub vel_ned_m_s: Vector3<f32>,
    /// Attitude: rotation from body FRD to world NED (`v_ned = q * v_frd`).
    pub q_frd_to_ned: UnitQuaternion<f32>,
    /// Body angular rate, FRD \[rad/s\] (gyro).
    pub gyro_frd_rad_s: Vector3<f32>,
    /// Specific force, FRD \[m/s^2\] (accelerometer: `R^T (a - g e3)`; reads `-g` on z at rest).
    pub accel_frd_m_s2: Vector3<f32>,
}

impl NavSample {
    /// A vehicle at rest, level, at the origin, at time `t`.
    pub fn at_rest(t: Instant, gravity_m_s2: f32) -> Self {
        Self {
            t_valid: t,
            pos_ned_m: Vector3::zeros(),
            vel_ned_m_s: Vector3::zeros(),
            q_frd_to_ned: UnitQuaternion::identity(),
            gyro_frd_rad_s: Vector3::zeros(),
            accel_frd_m_s2: Vector3::new(0.0, 0.0, -gravity_m_s2),
        }
    }

    /// True if every field is a finite number.
    pub fn is_finite(&self) -> bool {
        let q = self.q_frd_to_ned.quaternion();
        self.pos_ned_m.iter().all(|v| v.is_finite())
            && self.vel_ned_m_s.iter().all(|v| v.is_finite())
            && q.coords.iter().all(|v| v.is_finite())
            && self.gyro_frd_rad_s.iter().all(|v| v.is_finite())
            && self.accel_frd_m_s2.iter().all(|v| v.is_finite())
    }
}

/// One sample of a payload sensor (a cable-angle encoder and a load cell, as slung-load rigs
/// carry): the swing and the payload mass, for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PayloadSample {
    /// When the sample is valid.
    pub t_valid: Instant,
    /// Swing from the downward vertical, α \[rad\].
    pub swing_alpha_rad: f32,
    /// Swing azimuth from North toward East, β \[rad\].
    pub swing_beta_rad: f32,
    /// Payload mass \[kg\] (0: none).
    pub mass_kg: f32,
}

/// A payload sensor.
pub trait PayloadSensor {
    /// The board's error type.
    type Error: Error;
    /// The newest sample.
    fn read(&mut self) -> Result<PayloadSample, Self::Error>;
}

/// Battery state, as the board's power monitor measures it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryStatus {
    /// Pack voltage \[V\].
    pub voltage_v: f32,
    /// Current drawn \[A\], if measured.
    pub current_a: Option<f32>,
    /// Remaining charge as a fraction in `[0, 1]`, if estimated.
    pub remaining: Option<f32>,
    /// Charge consumed since boot \[A h\], if measured.
    pub consumed_ah: Option<f32>,
}

/// GPS fix type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GpsFix {
    /// No receiver.
    NoGps,
    /// Receiver without a fix.
    #[default]
    NoFix,
    /// 2D fix.
    Fix2d,
    /// 3D fix.
    Fix3d,
}

/// The GPS receiver's quality of fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsStatus {
    /// Fix type.
    pub fix: GpsFix,
    /// Satellites used.
    pub satellites: u8,
    /// Horizontal dilution of precision, if known.
    pub hdop: Option<f32>,
    /// Vertical dilution of precision, if known.
    pub vdop: Option<f32>,
}

/// Which sensors and outputs the board's drivers find healthy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorHealth {
    /// 3D gyro.
    pub gyro: bool,
    /// 3D accelerometer.
    pub accel: bool,
    /// Magnetometer.
    pub mag: bool,
    /// Barometer.
    pub baro: bool,
    /// GPS receiver.
    pub gps: bool,
    /// Attitude and heading estimator.
    pub ahrs: bool,
    /// Motor outputs (ESCs).
    pub motors: bool,
    /// Battery monitor.
    pub battery: bool,
}

impl SensorHealth {
    /// Everything healthy.
    pub const ALL_OK: Self = Self {
        gyro: true,
        accel: true,
        mag: true,
        baro: true,
        gps: true,
        ahrs: true,
        motors: true,
        battery: true,
    };
}

/// What the board knows of itself, for the ground station (`None`: no such device, or its
/// read failed). The GPS position itself reaches the core through [`NavSource`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoardStatus {
    /// Battery monitor (a power module; the simulated pack in SITL).
    pub battery: Option<BatteryStatus>,
    /// GPS receiver status.
    pub gps: Option<GpsStatus>,
    /// Sensor health as the drivers see it.
    pub health: Option<SensorHealth>,
}

/// The board's battery, GPS receiver and sensor health.
pub trait StatusSource {
    /// The board's error type.
    type Error: Error;
    /// The newest status.
    fn status(&mut self) -> Result<BoardStatus, Self::Error>;
}

/// What one tick read from the board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// Navigation/IMU sample.
    pub nav: NavSample,
    /// Payload sensor (`None`: none, or its read failed).
    pub payload: Option<PayloadSample>,
    /// Battery, GPS status and health.
    pub status: BoardStatus,
}

impl Readings {
    /// A navigation sample and nothing else.
    pub fn nav(nav: NavSample) -> Self {
        Self { nav, payload: None, status: BoardStatus::default() }
    }
}

/// Number of motors of the quad-X airframe.
pub const MOTOR_COUNT: usize = 4;

/// Motor commands, PX4 quad-X order (1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
/// 4 rear-right CW), each the commanded rotor speed as a fraction of the maximum, in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorCommands {
    /// Rotor speed command per motor, `omega_cmd / omega_max`, in `[0, 1]`.
    pub speed: [f32; MOTOR_COUNT],
}

impl MotorCommands {
    /// All motors stopped.
    pub const OFF: Self = Self { speed: [0.0; MOTOR_COUNT] };
}

/// A source of navigation/IMU samples (an estimator on a board, the plant's sensor model in SITL).
pub trait NavSource {
    /// The board's error type.
    type Error: Error;
    /// The newest sample, or an error (e.g. [`ErrorKind::Timeout`] when none arrived).
    fn read(&mut self) -> Result<NavSample, Self::Error>;
}

/// The motor outputs (ESCs on a board, the plant's motor model in SITL).
pub trait Motors {
    /// The board's error type.
    type Error: Error;
    /// Apply one set of commands; held until the next call.
    fn write(&mut self, cmd: &MotorCommands) -> Result<(), Self::Error>;
}

/// A byte link carrying MAVLink (a UART on a board, a UDP socket in SITL).
///
/// Non-blocking: both calls return at once with what could be done.
pub trait ByteLink {
    /// The board's error type.
    type Error: Error;
    /// Read received bytes into `buf`; returns how many (0 when nothing is waiting).
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error>;
    /// Queue `bytes` for sending; returns how many were taken (fewer when the link is full).
    fn write(&mut self, bytes: &[u8]) -> Result<usize, Self::Error>;
    /// The last read held a complete, valid (and, with signing, authenticated) frame: a link
    /// with several possible senders (UDP) may now reply to its sender. A point-to-point link
    /// (a UART) has nothing to do. Called by the tick, never for noise.
    fn accept_sender(&mut self) {}
    /// Queue `bytes` answering the last read: a link with several possible senders (UDP) sends
    /// them to that read's sender once [`accept_sender`](Self::accept_sender) vouched for it,
    /// not to whoever holds the link (a flood of other senders' replies must not bury the
    /// ground station's). A point-to-point link writes them as any other bytes.
    fn reply(&mut self, bytes: &[u8]) -> Result<usize, Self::Error> {
        self.write(bytes)
    }
}

/// Persistent parameter storage, addressed by the parameter's index in the core's table.
pub trait ParamStorage {
    /// The board's error type.
    type Error: Error;
    /// The stored value of parameter `index`, or `Ok(None)` if none is stored.
    fn load(&mut self, index: u16) -> Result<Option<f32>, Self::Error>;
    /// Store `value` for parameter `index`.
    fn store(&mut self, index: u16, value: f32) -> Result<(), Self::Error>;
}

/// A link-authentication secret and how far its counter has gone: the MAVLink signing key and
/// the last signing timestamp, as a board persists them (40 bytes: key, then the timestamp).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct KeyRecord {
    /// The 32-byte secret key.
    pub key: [u8; 32],
    /// The last timestamp used or accepted with it (the signing clock's units).
    pub timestamp: u64,
}

impl core::fmt::Debug for KeyRecord {
    /// Never prints the key.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("KeyRecord").field("timestamp", &self.timestamp).finish_non_exhaustive()
    }
}

/// Persistent storage of the link-authentication key (a flash page or SD file on a board, a file
/// in SITL). Write-mostly: the key is read back only at boot, and nothing exposes it to a link.
pub trait KeyStore {
    /// The board's error type.
    type Error: Error;
    /// The stored record, or `Ok(None)` if none is stored.
    fn load(&mut self) -> Result<Option<KeyRecord>, Self::Error>;
    /// Store `record`, or erase the stored one (`None`).
    fn store(&mut self, record: Option<&KeyRecord>) -> Result<(), Self::Error>;
}

/// A [`KeyStore`] in RAM: for a board without persistent storage (the key is lost at reset, so
/// it has to be provisioned again) and for tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RamKeyStore {
    /// The record held.
    pub record: Option<KeyRecord>,
    /// Stores so far.
    pub writes: u32,
}

impl KeyStore for RamKeyStore {
    type Error = ErrorKind;

    fn load(&mut self) -> Result<Option<KeyRecord>, ErrorKind> {
        Ok(self.record)
    }

    fn store(&mut self, record: Option<&KeyRecord>) -> Result<(), ErrorKind> {
        self.record = record.copied();
        self.writes = self.writes.saturating_add(1);
        Ok(())
    }
}

/// A monotonic clock. Only the board's loop runner reads it, never the flight core.
pub trait Clock {
    /// The current time.
    fn now(&self) -> Instant;
    /// Return at `deadline` (at once if it has passed): the loop's `deadline += period` wait.
    fn wait_until(&mut self, deadline: Instant);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instant_difference_saturates_instead_of_wrapping() {
        let a = Instant::from_micros(10);
        let b = Instant::from_micros(25);
        assert_eq!(b.micros_since(a), 15);
        assert_eq!(a.micros_since(b), 0);
        assert_eq!(Instant::from_micros(u64::MAX).add_micros(5).as_micros(), u64::MAX);
    }

    #[test]
    fn sample_at_rest_reads_minus_g_on_body_z_and_is_finite() {
        let s = NavSample::at_rest(Instant::default(), 9.80665);
        assert!(s.is_finite());
        assert!(s.accel_frd_m_s2.z < 0.0);
        let mut bad = s;
        bad.vel_ned_m_s.x = f32::NAN;
        assert!(!bad.is_finite());
    }
}
