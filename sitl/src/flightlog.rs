//! Flight logs a PX4 user opens: ULog (pyulog, PlotJuggler, Flight Review) with PX4's topic
//! names, and the tlog of every MAVLink frame (pymavlink's `mavlogdump.py`, MAVExplorer).
//!
//! The ULog encoder is the flight core's no_std [`plumb_firmware::ulog`]; this module picks the
//! topics and fills them from one [`LogFrame`] per logged tick. Estimates (what MAVLink reports)
//! go to `vehicle_local_position`/`vehicle_attitude`; the plant's truth to the `*_groundtruth`
//! topics, as PX4 SITL logs them. Timestamps are simulated time since boot \[µs\].
//!
//! Where Plumb differs from PX4: `actuator_outputs.output` holds motor speed commands as a
//! fraction of ω_max (0..1), not PWM; `vehicle_attitude_setpoint` carries `thrust_cmd_n` \[N\]
//! instead of the normalised `thrust_body`.

use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::Path;

use nalgebra::UnitQuaternion;
use plumb_firmware::Params;
use plumb_firmware::nav::FlightMode;
use plumb_firmware::params::{PARAM_TABLE, ParamId, ParamKind};
use plumb_firmware::ulog::{Level, LogSink, Record, Topic, ULogError, ULogWriter};
use plumb_hal::BatteryStatus;

use crate::log::Row;

/// A file as a ULog sink.
#[derive(Debug)]
pub struct FileSink(BufWriter<File>);

impl LogSink for FileSink {
    type Error = std::io::Error;
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.0.write_all(bytes)
    }
}

const LOCAL_FIELDS: &str = "uint64_t timestamp;float x;float y;float z;float vx;float vy;float vz;float heading;\
bool xy_valid;bool z_valid;bool v_xy_valid;bool v_z_valid;bool xy_global;bool z_global;\
double ref_lat;double ref_lon;float ref_alt";

/// The topics, in subscription order (the index is the ULog message id).
pub const TOPICS: [Topic; 14] = [
    Topic { name: "vehicle_local_position", fields: LOCAL_FIELDS },
    Topic { name: "vehicle_local_position_groundtruth", fields: LOCAL_FIELDS },
    Topic { name: "vehicle_global_position", fields: "uint64_t timestamp;double lat;double lon;float alt" },
    Topic { name: "vehicle_attitude", fields: "uint64_t timestamp;float[4] q" },
    Topic { name: "vehicle_attitude_groundtruth", fields: "uint64_t timestamp;float[4] q" },
    Topic {
        name: "vehicle_attitude_setpoint",
        fields: "uint64_t timestamp;float roll_body;float pitch_body;float yaw_body;float[4] q_d;float thrust_cmd_n",
    },
    Topic {
        name: "vehicle_local_position_setpoint",
        fields: "uint64_t timestamp;float x;float y;float z;float yaw;float vx;float vy;float vz",
    },
    Topic { name: "actuator_outputs", fields: "uint64_t timestamp;uint32_t noutputs;float[16] output" },
    Topic {
        name: "vehicle_status",
        fields: "uint64_t timestamp;uint8_t arming_state;uint8_t nav_state;uint8_t vehicle_type;\
uint8_t system_id;uint8_t component_id",
    },
    Topic {
        name: "battery_status",
        fields: "uint64_t timestamp;float voltage_v;float current_a;float discharged_mah;float remaining;bool connected;\
uint8_t warning",
    },
    Topic {
        name: "plumb_payload",
        fields: "uint64_t timestamp;float alpha;float beta;float swing_n;float swing_e;float mass_kg",
    },
    Topic {
        name: "plumb_sogp",
        fields: "uint64_t timestamp;float[3] correction;float[3] effectiveness;uint16_t[3] basis",
    },
    Topic { name: "plumb_groundtruth", fields: "uint64_t timestamp;float tension_n;float[4] rotor_rad_s" },
    Topic { name: "plumb_command", fields: "uint64_t timestamp;float[3] cmd_ned;float[3] shaped_sp_ned" },
];

/// Message ids of [`TOPICS`].
mod id {
    pub const LPOS: u16 = 0;
    pub const LPOS_GT: u16 = 1;
    pub const GPOS: u16 = 2;
    pub const ATT: u16 = 3;
    pub const ATT_GT: u16 = 4;
    pub const ATT_SP: u16 = 5;
    pub const LPOS_SP: u16 = 6;
    pub const ACT: u16 = 7;
    pub const STATUS: u16 = 8;
    pub const BATTERY: u16 = 9;
    pub const PAYLOAD: u16 = 10;
    pub const SOGP: u16 = 11;
    pub const GT: u16 = 12;
    pub const CMD: u16 = 13;
}

/// Largest record of [`TOPICS`] \[bytes\].
const RECORD_MAX: usize = 96;

/// PX4's `vehicle_status.nav_state` of a navigator mode (`vehicle_status.msg`).
pub fn px4_nav_state(m: FlightMode) -> u8 {
    match m {
        FlightMode::Mission => 3,
        FlightMode::Hold => 4,
        FlightMode::Rtl => 5,
        FlightMode::Offboard => 14,
        FlightMode::Takeoff => 17,
        FlightMode::Land => 18,
    }
}

/// A vehicle estimate: position, velocity \[m, m/s, NED about home\] and attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Position \[m, NED\].
    pub pos_ned_m: [f32; 3],
    /// Velocity \[m/s, NED\].
    pub vel_ned_m_s: [f32; 3],
    /// Attitude FRD → NED.
    pub q_frd_to_ned: UnitQuaternion<f32>,
}

/// What one logged tick shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogFrame {
    /// Simulated time since boot \[µs\].
    pub t_us: u64,
    /// The plant's truth and the core's commands (as the CSV).
    pub row: Row,
    /// What the vehicle estimates and reports over MAVLink.
    pub est: Estimate,
    /// Home latitude, longitude \[deg\] and altitude AMSL \[m\].
    pub home: (f64, f64, f32),
    /// Global position of the estimate: latitude, longitude \[deg\], altitude AMSL \[m\].
    pub global: (f64, f64, f32),
    /// Armed.
    pub armed: bool,
    /// PX4 nav_state ([`px4_nav_state`]).
    pub nav_state: u8,
    /// MAVLink system id.
    pub system_id: u8,
    /// The battery, if the board has a monitor.
    pub battery: Option<BatteryStatus>,
    /// The core's battery level as PX4's `battery_status.warning`: 0 none, 1 low, 2 critical,
    /// 3 emergency.
    pub battery_warning: u8,
}

/// The global position of a local NED point about `home` (flat earth, as `Home::local_to_global`).
pub fn flat_earth_global(home: (f64, f64, f32), pos_ned_m: [f64; 3]) -> (f64, f64, f32) {
    const EARTH_RADIUS_M: f64 = 6_371_000.0;
    let (lat, lon, alt) = home;
    let dlat = (pos_ned_m[0] / EARTH_RADIUS_M).to_degrees();
    let dlon = (pos_ned_m[1] / (EARTH_RADIUS_M * lat.to_radians().cos().max(1e-6))).to_degrees();
    (lat + dlat, lon + dlon, alt - pos_ned_m[2] as f32)
}

impl LogFrame {
    /// A frame of the headless runner: the estimate is the truth, offboard, armed, the
    /// simulated pack full (the runner has no battery model).
    pub fn headless(row: &Row, home: (f64, f64, f32)) -> Self {
        let [r, p, y] = row.euler_rad;
        let q = UnitQuaternion::from_euler_angles(r as f32, p as f32, y as f32);
        Self {
            t_us: (row.t_s * 1e6).round() as u64,
            row: *row,
            est: Estimate {
                pos_ned_m: row.pos_ned_m.map(|v| v as f32),
                vel_ned_m_s: row.vel_ned_m_s.map(|v| v as f32),
                q_frd_to_ned: q,
            },
            home,
            global: flat_earth_global(home, row.pos_ned_m),
            armed: true,
            nav_state: px4_nav_state(FlightMode::Offboard),
            system_id: 1,
            battery: crate::board::SIM_STATUS.battery,
            battery_warning: 0,
        }
    }
}

/// Identification written as 'I' messages.
#[derive(Debug, Clone, Default)]
pub struct LogMeta {
    /// e.g. `serve instance 0` or the scenario name.
    pub scenario: String,
    /// Controller configuration name.
    pub controller: String,
    /// Sensor noise seed.
    pub seed: u64,
}

fn io_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(ULogError<E>) -> String + '_ {
    move |e| format!("cannot write {}: {e:?}", path.display())
}

fn q_wxyz(q: &UnitQuaternion<f32>) -> [f32; 4] {
    [q.w, q.i, q.j, q.k]
}

/// One ULog file being written.
#[derive(Debug)]
pub struct FlightLog {
    w: ULogWriter<FileSink>,
    path: std::path::PathBuf,
    /// Parameter values last written, to log changes.
    params: Vec<f32>,
    param_generation: u32,
    last_status: Option<(bool, u8)>,
    last_status_us: u64,
    /// Records refused by the sink (a full disk must not stop the vehicle).
    pub errors: u64,
}

/// The period of `vehicle_status` and `battery_status` records, besides changes \[µs\].
const STATUS_PERIOD_US: u64 = 1_000_000;

impl FlightLog {
    /// Create `path` and write the definitions: info, every parameter, the formats.
    pub fn create(path: &Path, start_us: u64, meta: &LogMeta, params: &Params) -> Result<Self, String> {
        let f = File::create(path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        let e = io_err(path);
        let mut w = ULogWriter::new(FileSink(BufWriter::new(f)), start_us).map_err(&e)?;
        w.info_str("sys_name", "Plumb").map_err(&e)?;
        w.info_str("ver_hw", "PLUMB_SITL").map_err(&e)?;
        w.info_str("ver_sw", env!("CARGO_PKG_VERSION")).map_err(&e)?;
        w.info_str("sys_toolchain", "rustc").map_err(&e)?;
        w.info_str("sys_mcu", "host (plumb-sitl)").map_err(&e)?;
        w.info_str("plumb_scenario", &meta.scenario).map_err(&e)?;
        w.info_str("plumb_controller", &meta.controller).map_err(&e)?;
        w.info_str("plumb_seed", &meta.seed.to_string()).map_err(&e)?;
        let values: Vec<f32> = ParamId::ALL.iter().map(|&id| params.get(id)).collect();
        for (info, &v) in PARAM_TABLE.iter().zip(&values) {
            write_param(&mut w, info.name, info.kind, v).map_err(&e)?;
        }
        for t in &TOPICS {
            w.format(t).map_err(&e)?;
        }
        for t in &TOPICS {
            w.subscribe(t).map_err(&e)?;
        }
        Ok(Self {
            w,
            path: path.to_path_buf(),
            params: values,
            param_generation: params.generation(),
            last_status: None,
            last_status_us: 0,
            errors: 0,
        })
    }

    /// Where the log goes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn data(&mut self, id: u16, r: &Record<RECORD_MAX>) {
        if self.w.data(id, r).is_err() {
            self.errors += 1;
        }
    }

    /// Log changed parameters ('P' in the data section, as PX4 does on a change).
    pub fn params(&mut self, params: &Params) {
        if params.generation() == self.param_generation {
            return;
        }
        self.param_generation = params.generation();
        for (i, (&id, info)) in ParamId::ALL.iter().zip(PARAM_TABLE).enumerate() {
            let v = params.get(id);
            if self.params.get(i).is_some_and(|&old| old.to_bits() != v.to_bits()) {
                if let Some(slot) = self.params.get_mut(i) {
                    *slot = v;
                }
                if write_param(&mut self.w, info.name, info.kind, v).is_err() {
                    self.errors += 1;
                }
            }
        }
    }

    /// A logged message (STATUSTEXT) with its MAVLink severity.
    pub fn text(&mut self, severity: u8, t_us: u64, text: &str) {
        if self.w.log(Level::from_severity(severity), t_us, text).is_err() {
            self.errors += 1;
        }
    }

    /// Every topic of one tick.
    pub fn frame(&mut self, f: &LogFrame) {
        let t = f.t_us;
        let row = &f.row;
        let local = |pos: [f32; 3], vel: [f32; 3], heading: f32| {
            let mut r = Record::<RECORD_MAX>::new(t);
            r.f32s(&pos).f32s(&vel).f32(heading);
            r.bool(true).bool(true).bool(true).bool(true).bool(true).bool(true);
            r.f64(f.home.0).f64(f.home.1).f32(f.home.2);
            r
        };
        let yaw_est = f.est.q_frd_to_ned.euler_angles().2;
        let rec = local(f.est.pos_ned_m, f.est.vel_ned_m_s, yaw_est);
        self.data(id::LPOS, &rec);
        let rec = local(
            row.pos_ned_m.map(|v| v as f32),
            row.vel_ned_m_s.map(|v| v as f32),
            row.euler_rad[2] as f32,
        );
        self.data(id::LPOS_GT, &rec);

        let mut r = Record::new(t);
        r.f64(f.global.0).f64(f.global.1).f32(f.global.2);
        self.data(id::GPOS, &r);

        let mut r = Record::new(t);
        r.f32s(&q_wxyz(&f.est.q_frd_to_ned));
        self.data(id::ATT, &r);
        let [ro, pi, ya] = row.euler_rad.map(|v| v as f32);
        let mut r = Record::new(t);
        r.f32s(&q_wxyz(&UnitQuaternion::from_euler_angles(ro, pi, ya)));
        self.data(id::ATT_GT, &r);

        let [cr, cp, cy] = row.euler_cmd_rad.map(|v| v as f32);
        let mut r = Record::new(t);
        r.f32(cr).f32(cp).f32(cy).f32s(&q_wxyz(&UnitQuaternion::from_euler_angles(cr, cp, cy)));
        r.f32(row.thrust_cmd_n as f32);
        self.data(id::ATT_SP, &r);

        let mut r = Record::new(t);
        r.f32s(&row.setpoint_ned_m.map(|v| v as f32)).f32(cy);
        // No velocity setpoint: NaN, as PX4 marks an unset field.
        r.f32s(&[f32::NAN; 3]);
        self.data(id::LPOS_SP, &r);

        let mut out = [0.0f32; 16];
        for (o, m) in out.iter_mut().zip(row.motor_cmd) {
            *o = m as f32;
        }
        let mut r = Record::new(t);
        r.u32(4).f32s(&out);
        self.data(id::ACT, &r);

        let status = (f.armed, f.nav_state);
        if self.last_status != Some(status) || t >= self.last_status_us + STATUS_PERIOD_US {
            self.last_status = Some(status);
            self.last_status_us = t;
            let mut r = Record::new(t);
            // arming_state: 1 STANDBY, 2 ARMED; vehicle_type 1 ROTARY_WING.
            r.u8(if f.armed { 2 } else { 1 }).u8(f.nav_state).u8(1).u8(f.system_id).u8(1);
            self.data(id::STATUS, &r);
            let b = f.battery.unwrap_or_default();
            let mut r = Record::new(t);
            r.f32(b.voltage_v)
                .f32(b.current_a.unwrap_or(-1.0))
                .f32(b.consumed_ah.map_or(-1.0, |ah| ah * 1000.0))
                .f32(b.remaining.unwrap_or(-1.0))
                .bool(f.battery.is_some())
                .u8(f.battery_warning);
            self.data(id::BATTERY, &r);
        }

        let (a, b) = (row.alpha_rad, row.beta_rad);
        let mut r = Record::new(t);
        r.f32(a as f32)
            .f32(b as f32)
            .f32((a * b.cos()) as f32)
            .f32((a * b.sin()) as f32)
            .f32(row.payload_kg as f32);
        self.data(id::PAYLOAD, &r);

        let mut r = Record::new(t);
        r.f32s(&row.gp_corr_m_s2.map(|v| v as f32)).f32s(&row.gp_eff.map(|v| v as f32));
        for n in row.gp_basis {
            r.u16(n);
        }
        self.data(id::SOGP, &r);

        let mut r = Record::new(t);
        r.f32(row.tension_n as f32).f32s(&row.rotor_rad_s.map(|v| v as f32));
        self.data(id::GT, &r);

        let mut r = Record::new(t);
        r.f32s(&row.cmd_ned_m.map(|v| v as f32)).f32s(&row.setpoint_ned_m.map(|v| v as f32));
        self.data(id::CMD, &r);
    }

    /// Flush and close.
    pub fn finish(self) -> Result<(), String> {
        let path = self.path;
        self.w.into_sink().0.flush().map_err(|e| format!("cannot write {}: {e}", path.display()))
    }
}

fn write_param<S: LogSink>(
    w: &mut ULogWriter<S>,
    name: &str,
    kind: ParamKind,
    v: f32,
) -> Result<(), ULogError<S::Error>> {
    match kind {
        ParamKind::Float => w.param_f32(name, v),
        // Integers are exact small integers in the f32 (params.rs).
        ParamKind::Int => w.param_i32(name, v as i32),
    }
}

/// A ULog of a headless run from its rows.
pub fn write_run_ulog(path: &Path, rows: &[Row], meta: &LogMeta, params: &Params) -> Result<(), String> {
    let home = crate::serve::DEFAULT_HOME;
    let start = rows.first().map_or(0, |r| (r.t_s * 1e6).round() as u64);
    let mut log = FlightLog::create(path, start, meta, params)?;
    for r in rows {
        log.frame(&LogFrame::headless(r, home));
    }
    let errors = log.errors;
    log.finish()?;
    if errors > 0 {
        return Err(format!("cannot write {}: {errors} records refused", path.display()));
    }
    Ok(())
}

/// UTC calendar date and time of a Unix time \[s\] (Howard Hinnant's `civil_from_days`).
pub fn utc_from_unix(secs: u64) -> (i64, u32, u32, u32, u32, u32) {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d, (rem / 3600) as u32, (rem / 60 % 60) as u32, (rem % 60) as u32)
}

/// Wall-clock Unix time \[µs\] (log file names and tlog timestamps only; never fed to the vehicle).
pub fn unix_now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// Split a byte stream into MAVLink frames (v1 0xFE and v2 0xFD, signed or not); bytes that do
/// not start a frame are skipped, a truncated tail is dropped.
pub fn split_frames(mut bytes: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    while let Some(start) = bytes.iter().position(|&b| b == 0xFD || b == 0xFE) {
        bytes = &bytes[start..];
        let Some(&len) = bytes.get(1) else { break };
        let total = if bytes[0] == 0xFD {
            let signed = bytes.get(2).is_some_and(|f| f & 1 != 0);
            12 + usize::from(len) + if signed { 13 } else { 0 }
        } else {
            8 + usize::from(len)
        };
        let Some(frame) = bytes.get(..total) else { break };
        out.push(frame);
        bytes = &bytes[total..];
    }
    out
}

/// A frame's message id and payload.
pub fn frame_message(frame: &[u8]) -> Option<(u32, &[u8])> {
    match *frame.first()? {
        0xFD => {
            let len = usize::from(*frame.get(1)?);
            let id = u32::from_le_bytes([*frame.get(7)?, *frame.get(8)?, *frame.get(9)?, 0]);
            Some((id, frame.get(10..10 + len)?))
        }
        0xFE => {
            let len = usize::from(*frame.get(1)?);
            Some((u32::from(*frame.get(5)?), frame.get(6..6 + len)?))
        }
        _ => None,
    }
}

/// The severity and text of a STATUSTEXT (253) frame (MAVLink 2 truncates trailing zeros).
pub fn statustext(frame: &[u8]) -> Option<(u8, String)> {
    let (id, p) = frame_message(frame)?;
    if id != 253 {
        return None;
    }
    let severity = *p.first().unwrap_or(&0);
    let text = p.get(1..51.min(p.len())).unwrap_or(&[]);
    let end = text.iter().position(|&b| b == 0).unwrap_or(text.len());
    Some((severity, String::from_utf8_lossy(&text[..end]).into_owned()))
}

/// A tlog: per frame, an 8-byte big-endian Unix time \[µs\] and the raw frame.
#[derive(Debug)]
pub struct Tlog {
    w: BufWriter<File>,
    /// Frames written.
    pub frames: u64,
}

impl Tlog {
    /// Create the file.
    pub fn create(path: &Path) -> Result<Self, String> {
        let f = File::create(path).map_err(|e| format!("cannot write --tlog {}: {e}", path.display()))?;
        Ok(Self { w: BufWriter::new(f), frames: 0 })
    }

    /// Record every frame of `bytes` at `unix_us`; best effort (a full disk does not stop the vehicle).
    pub fn record(&mut self, unix_us: u64, bytes: &[u8]) {
        for f in split_frames(bytes) {
            if self.w.write_all(&unix_us.to_be_bytes()).and_then(|()| self.w.write_all(f)).is_ok() {
                self.frames += 1;
            }
        }
    }

    /// Flush.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_fits_a_record_and_starts_with_its_timestamp() {
        for t in &TOPICS {
            let n = t.record_size().unwrap_or_else(|| panic!("{}: bad fields", t.name));
            assert!(n <= RECORD_MAX, "{}: {n} B", t.name);
            assert!(t.fields.starts_with("uint64_t timestamp;"));
        }
    }

    #[test]
    fn frames_split_across_versions_and_noise() {
        let v2 = [0xFD, 2, 0, 0, 7, 1, 1, 253, 0, 0, 6, b'h', 0xAA, 0xBB];
        let v1 = [0xFE, 1, 0, 1, 1, 0, 9, 0xCC, 0xDD];
        let stream: Vec<u8> = [&[0x00, 0x11][..], &v2, &v1, &[0xFD, 9]].concat();
        let frames = split_frames(&stream);
        assert_eq!(frames, vec![&v2[..], &v1[..]]);
        assert_eq!(statustext(frames[0]), Some((6, "h".to_string())));
        assert_eq!(frame_message(frames[1]), Some((0, &[9u8][..])));
    }

    #[test]
    fn unix_days_map_to_the_calendar() {
        assert_eq!(utc_from_unix(0), (1970, 1, 1, 0, 0, 0));
        assert_eq!(utc_from_unix(1_798_000_000), (2026, 12, 23, 4, 26, 40));
    }
}
