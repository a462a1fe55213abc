//! Serve mode: the vehicle in real time (or `--speed` times faster), on the ground at home,
//! speaking MAVLink over UDP with PX4's SITL port layout, for QGroundControl, MAVProxy,
//! pymavlink and MAVSDK.
//!
//! One board tick ([`BoardLoop::tick`]) per 10 ms of simulated time: read every datagram both
//! links received, hand them to the autopilot, step it with the sensor sample, write its motor
//! commands, send what it has to send; then the plant flies 10 ms and the loop waits for the
//! tick's wall-clock deadline
//! (`deadline += period / speed`). Simulated time only advances by ticks, so what the vehicle
//! does does not depend on how busy the host is; only the pacing does.

use std::io::Write as _;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use plumb_firmware::nav::BatteryLevel;
use plumb_firmware::params::ParamId;
use plumb_firmware::tick::BoardLoop;
use plumb_firmware::timing::PERIOD_US;
use plumb_firmware::{Controller, Params};
use plumb_hal::{ByteLink, Clock, ErrorKind, Instant, KeyStore as _};
use plumb_mavlink::signing::SignPolicy;
use plumb_mavlink::{Autopilot, Framing, Home, Link};

use crate::battery::{Battery, BatteryParams, CAPACITY_RANGE_MAH};
use crate::board::SimBoard;
use crate::flightlog::{
    Estimate, FlightLog, LogFrame, LogMeta, Tlog, px4_nav_state, split_frames, statustext, unix_now_us,
    utc_from_unix,
};
use crate::ground::Ground;
use crate::keystore::FileKeyStore;
use crate::log::{Row, csv_header, csv_metadata};
use crate::mission_file::{MissionFile, load_into};
use crate::pacer::{HostClock, LatenessStats, Pacer};
use crate::plant::spray_flow_kg_s;
use crate::plant::{Plant, PlantParams};
use crate::runner::{GP_BUDGET, PERIOD_S, log_row, v3};
use crate::sensors::{SensorConfig, Sensors};
use crate::udp::{DEFAULT_PEER_HOLD, MAX_DATAGRAM, UdpLink};

/// PX4 SITL ports (`px4-rc.mavlink`): the vehicle's GCS link binds 18570+i and sends to 14550;
/// its API/offboard link binds 14580+i and sends to 14540+i.
pub const GCS_LOCAL_BASE: u16 = 18570;
/// Where QGroundControl and MAVProxy listen.
pub const GCS_REMOTE: u16 = 14550;
/// Base of the API link's local port.
pub const API_LOCAL_BASE: u16 = 14580;
/// Base of the API link's remote port (MAVSDK's default 14540).
pub const API_REMOTE_BASE: u16 = 14540;

/// PX4's default home (Zurich), as `PX4_HOME_LAT/LON/ALT`.
pub const DEFAULT_HOME: (f64, f64, f32) = (47.397742, 8.545594, 488.0);

/// Ticks per ULog record in serve mode: 50 Hz, PX4's rate for its estimator topics.
const ULOG_EVERY_TICKS: u64 = 2;

/// Wall time between two refreshes of the status line \[µs\].
const STATUS_PERIOD_US: u64 = 500_000;

/// Plant steps per control period (RK4 at 1 kHz, as the headless runner).
const PLANT_SUBSTEPS: u32 = crate::runner::PLANT_SUBSTEPS;

/// Everything serve mode needs.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// PX4 instance number i: ports 18570+i, 14580+i → 14540+i; system id i+1.
    pub instance: u16,
    /// Simulated seconds per wall second.
    pub speed: f64,
    /// Home latitude \[deg\], longitude \[deg\], altitude AMSL \[m\].
    pub home: (f64, f64, f32),
    /// The vehicle.
    pub plant: PlantParams,
    /// The controller configuration at boot (`PLB_CTRL`).
    pub controller: Controller,
    /// Steady wind \[m/s, NED\] (the velocity of the air).
    pub wind_ned_m_s: [f64; 3],
    /// Sensor model.
    pub sensors: SensorConfig,
    /// Directory for the per-step CSV log and one ULog per arming.
    pub log_dir: Option<PathBuf>,
    /// File for the tlog of every MAVLink frame sent and received.
    pub tlog: Option<PathBuf>,
    /// Stop after this much simulated time \[s\] (None: until Ctrl-C).
    pub duration_s: Option<f64>,
    /// Print the live status line.
    pub status_line: bool,
    /// MAVLink 2 signing key (`--signing-key`): replaces the stored one at start and sets
    /// `MAV_SIGN_CFG` 2 (1 with `signing_trusted_link`).
    pub signing_key: Option<[u8; 32]>,
    /// The board's trusted link (PX4: USB), unsigned under `MAV_SIGN_CFG` 1 (default: the API
    /// link); given, it also makes the start policy 1.
    pub signing_trusted_link: Option<Link>,
    /// The key store file (`--signing-store`; default `plumb-sitl-<i>.signing` in the working
    /// directory, see [`crate::keystore`]).
    pub signing_store: PathBuf,
    /// The flight battery's capacity \[mAh\] (`--battery-mah`).
    pub battery_mah: f64,
    /// Its charge at boot, percent (`--battery-start`).
    pub battery_start_pct: f64,
    /// A mission (and fence/rally points) loaded at start, as an upload would load it.
    pub mission: Option<MissionFile>,
    /// Sprayer flow while the autopilot's sprayer output is on \[kg/s\].
    pub spray_flow_kg_s: f64,
}

/// Largest sprayer flow accepted \[kg/s\] (a 40 L agricultural drone pumps about 0.1–0.2 kg/s
/// per nozzle pair; 5 kg/s would empty the paper's tank in two seconds).
pub const SPRAY_FLOW_MAX_KG_S: f64 = 5.0;

/// Check a home as serve mode does (latitude, longitude, altitude plausible on Earth).
pub fn validate_home(home: (f64, f64, f32)) -> Result<(), String> {
    let (lat, lon, alt) = home;
    if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(format!("home {lat},{lon}: latitude must be within ±90°, longitude within ±180°"));
    }
    if !(alt.is_finite() && (HOME_ALT_RANGE_M.0..=HOME_ALT_RANGE_M.1).contains(&alt)) {
        return Err(format!(
            "home altitude {alt} m: must be within {} to {} m AMSL",
            HOME_ALT_RANGE_M.0, HOME_ALT_RANGE_M.1
        ));
    }
    Ok(())
}

/// What a serve run reports when it ends.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ServeSummary {
    /// Simulated time \[s\].
    pub sim_time_s: f64,
    /// Tick lateness against the wall-clock deadlines.
    pub timing: LatenessStats,
    /// What each link did, in `plumb_mavlink::Link::ALL` order (GCS, API).
    pub links: [LinkSummary; plumb_mavlink::LINK_COUNT],
}

/// The counters of one link a user checks after a session: what arrived, what was refused and
/// what the vehicle could not send.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LinkSummary {
    /// Frames that passed the CRC.
    pub rx_frames: u32,
    /// Frames refused by signing (unsigned, bad signature, replay or stale).
    pub rx_refused: u32,
    /// Replies dropped because their sender used up its share of one tick's reply queue
    /// (`plumb_mavlink::REPLY_QUOTA_BYTES`): a client that waits for them resends.
    pub reply_dropped: u32,
    /// Frames dropped because the outbox was full.
    pub tx_dropped: u32,
}

impl LinkSummary {
    fn of(s: plumb_mavlink::LinkStats) -> Self {
        Self {
            rx_frames: s.rx.frames,
            rx_refused: s.rx_unsigned.saturating_add(s.rx_bad_signature).saturating_add(s.rx_replay),
            reply_dropped: s.reply_dropped,
            tx_dropped: s.tx_dropped,
        }
    }
}

/// Largest instance: system ids are 1..=254 and MAVSDK/QGC keep 245 and 255 for themselves,
/// so i + 1 ≤ 244 keeps clear of both.
pub const INSTANCE_MAX: u16 = 243;

/// Where the API link of instance `i` sends: 14540+i, capped at 14549 as PX4 does for i > 9.
pub fn api_remote_port(instance: u16) -> u16 {
    API_REMOTE_BASE + instance.min(9)
}

/// Payloads a 17 kg quadrotor with 4 × 132 N of thrust could lift at all \[kg\].
pub const PAYLOAD_MAX_KG: f64 = 30.0;
/// Longest cable \[m\] (and shortest: a cable shorter than the arm is not a slung payload).
pub const CABLE_RANGE_M: (f64, f64) = (0.05, 20.0);
/// Strongest steady wind accepted \[m/s\] (PX4's SIM_WIND_SPD tops out near storm force).
pub const WIND_MAX_M_S: f64 = 30.0;
/// Home altitudes on Earth \[m AMSL\]: the Dead Sea shore to above Everest.
pub const HOME_ALT_RANGE_M: (f32, f32) = (-500.0, 9000.0);
/// Fastest speed factor (`--speed`).
pub const SPEED_MAX: f64 = 1000.0;

impl ServeConfig {
    /// Check every figure before anything is printed or bound: one line saying which and why.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.speed.is_finite() && self.speed > 0.0 && self.speed <= SPEED_MAX) {
            return Err(format!(
                "--speed {}: must be in (0, {SPEED_MAX}] simulated seconds per second",
                self.speed
            ));
        }
        validate_home(self.home)?;
        let f = self.spray_flow_kg_s;
        if !(f.is_finite() && (0.0..=SPRAY_FLOW_MAX_KG_S).contains(&f)) {
            return Err(format!("--spray-flow-kg-s {f}: must be within 0 to {SPRAY_FLOW_MAX_KG_S} kg/s"));
        }
        let kg = self.plant.payload_kg;
        if !(kg.is_finite() && (0.0..=PAYLOAD_MAX_KG).contains(&kg)) {
            return Err(format!("--payload-kg {kg}: must be within 0 to {PAYLOAD_MAX_KG} kg"));
        }
        let l = self.plant.cable_m;
        if !(l.is_finite() && (CABLE_RANGE_M.0..=CABLE_RANGE_M.1).contains(&l)) {
            return Err(format!(
                "--cable-m {l}: must be within {} to {} m",
                CABLE_RANGE_M.0, CABLE_RANGE_M.1
            ));
        }
        let w = self.wind_ned_m_s;
        let speed = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        if !(speed.is_finite() && speed <= WIND_MAX_M_S) {
            return Err(format!("--wind {speed:.1} m/s: at most {WIND_MAX_M_S} m/s"));
        }
        if self.instance > INSTANCE_MAX {
            return Err(format!(
                "--instance {}: 0 to {INSTANCE_MAX} (system id i+1 must stay below MAVSDK's 245)",
                self.instance
            ));
        }
        let (lo, hi) = CAPACITY_RANGE_MAH;
        if !(self.battery_mah.is_finite() && (lo..=hi).contains(&self.battery_mah)) {
            return Err(format!("--battery-mah {}: must be within {lo} to {hi} mAh", self.battery_mah));
        }
        if !(self.battery_start_pct.is_finite() && (0.0..=100.0).contains(&self.battery_start_pct)) {
            return Err(format!("--battery-start {}: must be within 0 to 100 %", self.battery_start_pct));
        }
        self.plant.validate().map_err(|e| e.to_string())?;
        self.sensors.validate()?;
        // The mission as the vehicle will take it: a refused item stops serve mode here,
        // before anything is printed or bound.
        if let Some(m) = &self.mission {
            let mut ap = Box::new(Autopilot::<GP_BUDGET>::new(self.boot_params()?, 1, self.home_point()));
            load_into(&mut ap, m).map_err(|e| format!("--mission: {e}"))?;
        }
        Ok(())
    }

    /// The parameters at boot.
    fn boot_params(&self) -> Result<Params, String> {
        let mut params = Params::new();
        params
            .set(ParamId::PLB_CTRL, self.controller.param_value())
            .map_err(|e| format!("PLB_CTRL: {e:?}"))?;
        Ok(params)
    }

    fn home_point(&self) -> Home {
        Home::from_degrees(self.home.0, self.home.1, self.home.2)
    }
}

/// The host's clock as MAVLink signing time \[10 µs since 2015\]: signing time is wall time,
/// whatever the simulation's speed (the ground station signs with its own clock).
fn signing_time() -> u64 {
    let unix_us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    unix_us.saturating_sub(plumb_mavlink::signing::EPOCH_UNIX_S * 1_000_000) / 10
}

/// The system id of instance `i` (PX4: i + 1).
pub fn system_id(instance: u16) -> u8 {
    u8::try_from(instance + 1).unwrap_or(u8::MAX)
}

fn addr(port: u16, any: bool) -> SocketAddr {
    let ip = if any { Ipv4Addr::UNSPECIFIED } else { Ipv4Addr::LOCALHOST };
    SocketAddr::V4(SocketAddrV4::new(ip, port))
}

/// The banner: where to connect.
pub fn banner(cfg: &ServeConfig) -> String {
    let i = cfg.instance;
    format!(
        "plumb-sitl: instance {i} (system id {sid}), {ctrl}, payload {kg} kg on {l} m, speed {sp}x, home {la:.6},{lo:.6},{al}\n\
         \x20 QGroundControl  listens on UDP {gcs} by default (vehicle link {gl})\n\
         \x20 MAVProxy        mavproxy.py --master=udpin:0.0.0.0:{gcs}\n\
         \x20 MAVSDK          udpin://0.0.0.0:{api_remote} (vehicle link {al2})\n\
         \x20 pymavlink       mavutil.mavlink_connection('udpin:0.0.0.0:{api_remote}')\n\
         \x20 Ctrl-C stops the vehicle.",
        sid = system_id(i),
        ctrl = cfg.controller.name(),
        kg = cfg.plant.payload_kg,
        l = cfg.plant.cable_m,
        sp = cfg.speed,
        la = cfg.home.0,
        lo = cfg.home.1,
        al = cfg.home.2,
        gcs = GCS_REMOTE,
        gl = GCS_LOCAL_BASE + i,
        al2 = API_LOCAL_BASE + i,
        api_remote = api_remote_port(i),
    )
}

/// Run the vehicle until `stop` is set (Ctrl-C) or the duration has passed.
pub fn serve(cfg: &ServeConfig, stop: Arc<AtomicBool>) -> Result<ServeSummary, String> {
    cfg.validate()?;
    let (lat, lon, alt) = cfg.home;
    let i = cfg.instance;
    // A silent peer keeps its link for DEFAULT_PEER_HOLD of wall time, whatever the speed: a
    // ground station's heartbeats come at 1 Hz of its own clock.
    let bind = |local: u16, remote: u16| {
        UdpLink::bind(addr(local, true), addr(remote, false))
            .map(|l| l.with_peer_hold(DEFAULT_PEER_HOLD))
            .map_err(|e| {
                format!("cannot bind UDP port {local}: {e} (is another plumb-sitl on --instance {i}?)")
            })
    };
    let tap = cfg.tlog.is_some() || cfg.log_dir.is_some();
    let mut links = [
        Tapped::new(bind(GCS_LOCAL_BASE + i, GCS_REMOTE)?, tap),
        Tapped::new(bind(API_LOCAL_BASE + i, api_remote_port(i))?, tap),
    ];
    let mut tlog = cfg.tlog.as_deref().map(Tlog::create).transpose()?;
    let unix_start_us = unix_now_us();
    let meta = LogMeta {
        scenario: format!("serve instance {i}"),
        controller: cfg.controller.name().into(),
        seed: 0,
    };
    let mut ulog: Option<FlightLog> = None;
    let mut ulogs_written = 0u32;
    let mut log = match &cfg.log_dir {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create --log {}: {e}", dir.display()))?;
            let path = dir.join(format!("plumb-sitl-{i}.csv"));
            let f =
                std::fs::File::create(&path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            let meta = LogMeta {
                scenario: format!("serve instance {i}"),
                controller: cfg.controller.name().into(),
                seed: 0,
            };
            let mut p = Params::new();
            p.set(ParamId::PLB_CTRL, cfg.controller.param_value()).map_err(|e| format!("PLB_CTRL: {e:?}"))?;
            write!(w, "{}", csv_metadata(&meta, &p))
                .and_then(|()| writeln!(w, "{}", csv_header()))
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            Some(w)
        }
        None => None,
    };

    let home = Home::from_degrees(lat, lon, alt);
    let mut ap: Box<Autopilot<GP_BUDGET>> = Box::new(Autopilot::new(cfg.boot_params()?, system_id(i), home));
    if let Some(m) = &cfg.mission {
        load_into(&mut ap, m).map_err(|e| format!("--mission: {e}"))?;
    }
    ap.set_unix_time_at_boot_us(unix_start_us);
    // UDP: each datagram is parsed on its own (a frame never spans two).
    for link in Link::ALL {
        ap.set_framing(link, Framing::Datagram);
    }
    // Signing: the stored key (with its time), then the command line, which wins at start;
    // after that MAV_SIGN_CFG and SETUP_SIGNING decide (README "Message signing").
    let mut key_store = FileKeyStore::new(&cfg.signing_store);
    ap.set_trusted_link(Some(cfg.signing_trusted_link.unwrap_or(Link::Api)));
    let stored = ap
        .load_signing_key(&mut key_store, signing_time())
        .map_err(|e| format!("--signing-store {}: unreadable ({e:?})", cfg.signing_store.display()))?;
    let start_policy =
        if cfg.signing_trusted_link.is_some() { SignPolicy::ExceptTrusted } else { SignPolicy::Always };
    if let Some(key) = cfg.signing_key {
        let ts = ap.endpoint().key_record().map_or(0, |r| r.timestamp).max(signing_time());
        ap.set_signing(Some(plumb_mavlink::signing::SecretKey(key)), ts, cfg.signing_trusted_link);
        ap.set_signing_policy(start_policy);
    } else if stored {
        // A stored key turns signing on, as a key on PX4 1.18's SD card does.
        ap.set_signing_policy(start_policy);
    }

    // On the ground at home, motors stopped.
    let mut initial = Plant::hover_state(&cfg.plant, false);
    initial.rotor_omega_rad_s = [0.0; 4];
    let plant = Plant::new(cfg.plant, initial).map_err(|e| e.to_string())?;
    let pack = BatteryParams { capacity_mah: cfg.battery_mah, ..BatteryParams::default() };
    let mut board = SimBoard::new(plant, Sensors::new(cfg.sensors, 0))
        .with_battery(Battery::new(pack, cfg.battery_start_pct / 100.0));
    board.ground = Some(Ground { z_ned_m: 0.0 });
    board.on_ground = true;
    board.inputs.wind_ned_m_s = nalgebra::Vector3::from(cfg.wind_ned_m_s);

    let period = Duration::try_from_secs_f64(PERIOD_S / cfg.speed)
        .map_err(|_| format!("--speed {}: too slow or too fast to pace", cfg.speed))?;
    let mut pacer = Pacer::new(HostClock::default(), period);
    let mut board_loop = Box::new(BoardLoop::<MAX_DATAGRAM>::default());
    let mut last_status = pacer.clock().now();
    let max_ticks = cfg.duration_s.map(|d| (d / PERIOD_S).round() as u64);
    let mut k: u64 = 0;
    while !stop.load(Ordering::Relaxed) && max_ticks.is_none_or(|m| k < m) {
        let now = Instant::from_micros(k * PERIOD_US);
        board.set_time(now);
        ap.signing_clock(signing_time());
        let out = board_loop.tick(&mut board, &mut links, &mut *ap, now);
        // A failed write is counted by the store and retried at the next period.
        let _ = ap.sync_key_store(&mut key_store, now);
        let t_us = now.as_micros();
        let mut texts = Vec::new();
        for (li, link) in links.iter_mut().enumerate() {
            for (sent, bytes) in link.taken.drain(..) {
                if let Some(t) = tlog.as_mut() {
                    t.record(unix_start_us + t_us, &bytes);
                }
                // Every link carries the same STATUSTEXTs: the GCS link's are the log's.
                if sent && li == 0 {
                    texts.extend(split_frames(&bytes).into_iter().filter_map(statustext));
                }
            }
        }
        let sp = v3(&ap.navigator().setpoint().pos.pos_ned_m);
        let row: Row = log_row(now.as_secs_f64(), &board, sp, sp, &out);
        if let Some(w) = log.as_mut() {
            // A full disk must not stop the vehicle: the log is best effort.
            let _ = writeln!(w, "{}", row.csv_line_compact());
        }
        if let Some(dir) = &cfg.log_dir {
            let armed = ap.navigator().is_armed();
            if armed && ulog.is_none() {
                ulogs_written += 1;
                let (y, mo, d, h, mi, se) = utc_from_unix((unix_start_us + t_us) / 1_000_000);
                let name =
                    format!("{y:04}-{mo:02}-{d:02}_{h:02}_{mi:02}_{se:02}_i{i}_{ulogs_written:03}.ulg");
                ulog = Some(FlightLog::create(&dir.join(name), t_us, &meta, ap.core().params())?);
            }
            if let Some(l) = ulog.as_mut() {
                l.params(ap.core().params());
                for (severity, text) in &texts {
                    l.text(*severity, t_us, text);
                }
                if k.is_multiple_of(ULOG_EVERY_TICKS) || !armed {
                    l.frame(&serve_frame(t_us, row, &ap, cfg, board.status.battery));
                }
            }
            if !armed && let Some(l) = ulog.take() {
                l.finish()?;
            }
        }
        // The sprayer as the autopilot drives it: the tank empties only while it sprays.
        board.inputs.flow_kg_s = spray_flow_kg_s(ap.spray_on(), cfg.spray_flow_kg_s);
        board.advance(PLANT_SUBSTEPS, PERIOD_S / PLANT_SUBSTEPS as f64);
        if cfg.status_line && pacer.clock().now().micros_since(last_status) >= STATUS_PERIOD_US {
            last_status = pacer.clock().now();
            let nav_state = ap.navigator();
            print!(
                "\r t {:7.1} s  {:<9} {:<8} alt {:6.2} m  swing {:5.1}°  payload {:5.2} kg ",
                now.as_secs_f64(),
                format!("{:?}", nav_state.mode()),
                if nav_state.is_armed() { "ARMED" } else { "disarmed" },
                ap.altitude_m(),
                board.plant.swing_angles().0.to_degrees(),
                if board.plant.state.payload_attached { board.plant.state.payload_kg } else { 0.0 }
            );
            let _ = std::io::stdout().flush();
        }
        k += 1;
        pacer.wait();
    }
    // The newest signing time, at shutdown (as PX4 does).
    if let Some(r) = ap.endpoint().key_record() {
        let _ = key_store.store(Some(&r));
    }
    if let Some(mut w) = log {
        w.flush().map_err(|e| format!("cannot flush the log: {e}"))?;
    }
    if let Some(l) = ulog {
        l.finish()?;
    }
    if let Some(t) = tlog.as_mut() {
        t.flush().map_err(|e| format!("cannot flush the tlog: {e}"))?;
    }
    if cfg.status_line {
        println!();
    }
    let links = plumb_mavlink::Link::ALL.map(|l| LinkSummary::of(ap.endpoint().stats(l)));
    Ok(ServeSummary {
        sim_time_s: Instant::from_micros(k * PERIOD_US).as_secs_f64(),
        timing: pacer.stats(),
        links,
    })
}

/// What the ULog shows of one serve tick: the autopilot's estimate (as its telemetry) and the
/// plant's truth.
fn serve_frame(
    t_us: u64,
    row: Row,
    ap: &Autopilot<GP_BUDGET>,
    cfg: &ServeConfig,
    battery: Option<plumb_hal::BatteryStatus>,
) -> LogFrame {
    let est = ap.last_sample().map_or(
        Estimate {
            pos_ned_m: row.pos_ned_m.map(|v| v as f32),
            vel_ned_m_s: row.vel_ned_m_s.map(|v| v as f32),
            q_frd_to_ned: nalgebra::UnitQuaternion::identity(),
        },
        |n| Estimate {
            pos_ned_m: n.pos_ned_m.into(),
            vel_ned_m_s: n.vel_ned_m_s.into(),
            q_frd_to_ned: n.q_frd_to_ned,
        },
    );
    let g = ap.home().local_to_global(est.pos_ned_m);
    LogFrame {
        t_us,
        row,
        est,
        home: cfg.home,
        global: (f64::from(g.lat_e7) * 1e-7, f64::from(g.lon_e7) * 1e-7, g.alt_amsl_m),
        armed: ap.navigator().is_armed(),
        nav_state: px4_nav_state(ap.navigator().mode()),
        system_id: system_id(cfg.instance),
        battery,
        battery_warning: match ap.navigator().battery_level() {
            BatteryLevel::Ok => 0,
            BatteryLevel::Low => 1,
            BatteryLevel::Critical => 2,
            BatteryLevel::Emergency => 3,
        },
    }
}

/// A link whose traffic is also kept for the tlog and the ULog's messages (`tap` on).
#[derive(Debug)]
struct Tapped {
    link: UdpLink,
    tap: bool,
    /// (sent, bytes) since the last drain.
    taken: Vec<(bool, Vec<u8>)>,
}

impl Tapped {
    fn new(link: UdpLink, tap: bool) -> Self {
        Self { link, tap, taken: Vec::new() }
    }
}

impl ByteLink for Tapped {
    type Error = ErrorKind;

    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        let n = self.link.read(buf)?;
        if self.tap && n > 0 {
            self.taken.push((false, buf.get(..n).unwrap_or(&[]).to_vec()));
        }
        Ok(n)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<usize, ErrorKind> {
        if self.tap {
            self.taken.push((true, bytes.to_vec()));
        }
        self.link.write(bytes)
    }

    fn accept_sender(&mut self) {
        self.link.accept_sender();
    }

    fn reply(&mut self, bytes: &[u8]) -> Result<usize, ErrorKind> {
        if self.tap {
            self.taken.push((true, bytes.to_vec()));
        }
        self.link.reply(bytes)
    }
}
