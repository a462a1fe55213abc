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

use plumb_firmware::params::ParamId;
use plumb_firmware::tick::BoardLoop;
use plumb_firmware::timing::PERIOD_US;
use plumb_firmware::{Controller, Params};
use plumb_hal::{Clock, Instant};
use plumb_mavlink::{Autopilot, Framing, Home, Link};

use crate::board::SimBoard;
use crate::ground::Ground;
use crate::log::{Row, csv_header};
use crate::pacer::{HostClock, LatenessStats, Pacer};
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
    /// Directory for the per-step CSV log.
    pub log_dir: Option<PathBuf>,
    /// Stop after this much simulated time \[s\] (None: until Ctrl-C).
    pub duration_s: Option<f64>,
    /// Print the live status line.
    pub status_line: bool,
    /// MAVLink 2 signing key (`--signing-key`): signing required on every link but
    /// `signing_trusted_link`.
    pub signing_key: Option<[u8; 32]>,
    /// The link that also takes unsigned frames while signing is on.
    pub signing_trusted_link: Option<Link>,
}

/// What a serve run reports when it ends.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ServeSummary {
    /// Simulated time \[s\].
    pub sim_time_s: f64,
    /// Tick lateness against the wall-clock deadlines.
    pub timing: LatenessStats,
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
         \x20 MAVSDK          udpin://0.0.0.0:{api} (vehicle link {al2})\n\
         \x20 pymavlink       mavutil.mavlink_connection('udpin:0.0.0.0:{api}')\n\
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
        api = API_REMOTE_BASE + i,
        al2 = API_LOCAL_BASE + i,
    )
}

/// Run the vehicle until `stop` is set (Ctrl-C) or the duration has passed.
pub fn serve(cfg: &ServeConfig, stop: Arc<AtomicBool>) -> Result<ServeSummary, String> {
    if !(cfg.speed.is_finite() && cfg.speed > 0.0) {
        return Err(format!(
            "--speed {}: must be a positive number of simulated seconds per second",
            cfg.speed
        ));
    }
    let (lat, lon, alt) = cfg.home;
    if !(lat.is_finite() && lon.is_finite() && alt.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(format!(
            "--home {lat},{lon},{alt}: latitude must be within ±90°, longitude within ±180°"
        ));
    }
    cfg.plant.validate().map_err(|e| e.to_string())?;
    cfg.sensors.validate()?;
    let i = cfg.instance;
    if i > 9 {
        return Err(format!("--instance {i}: PX4's layout allows 0 to 9 (API port 14540+i ≤ 14549)"));
    }
    // A silent peer keeps its link for DEFAULT_PEER_HOLD of wall time, whatever the speed: a
    // ground station's heartbeats come at 1 Hz of its own clock.
    let bind = |local: u16, remote: u16| {
        UdpLink::bind(addr(local, true), addr(remote, false))
            .map(|l| l.with_peer_hold(DEFAULT_PEER_HOLD))
            .map_err(|e| {
                format!("cannot bind UDP port {local}: {e} (is another plumb-sitl on --instance {i}?)")
            })
    };
    let mut links = [bind(GCS_LOCAL_BASE + i, GCS_REMOTE)?, bind(API_LOCAL_BASE + i, API_REMOTE_BASE + i)?];
    let mut log = match &cfg.log_dir {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create --log {}: {e}", dir.display()))?;
            let path = dir.join(format!("plumb-sitl-{i}.csv"));
            let f =
                std::fs::File::create(&path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "{}", csv_header()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            Some(w)
        }
        None => None,
    };

    let mut params = Params::new();
    params.set(ParamId::PLB_CTRL, cfg.controller.param_value()).map_err(|e| format!("PLB_CTRL: {e:?}"))?;
    let home = Home::from_degrees(lat, lon, alt);
    let mut ap: Box<Autopilot<GP_BUDGET>> = Box::new(Autopilot::new(params, system_id(i), home));
    // UDP: each datagram is parsed on its own (a frame never spans two).
    for link in Link::ALL {
        ap.set_framing(link, Framing::Datagram);
    }
    if let Some(key) = cfg.signing_key {
        ap.set_signing(
            Some(plumb_mavlink::signing::SecretKey(key)),
            signing_time(),
            cfg.signing_trusted_link,
        );
    }

    // On the ground at home, motors stopped.
    let mut initial = Plant::hover_state(&cfg.plant, false);
    initial.rotor_omega_rad_s = [0.0; 4];
    let plant = Plant::new(cfg.plant, initial).map_err(|e| e.to_string())?;
    let mut board = SimBoard::new(plant, Sensors::new(cfg.sensors, 0));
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
        if cfg.signing_key.is_some() {
            ap.signing_clock(signing_time());
        }
        let out = board_loop.tick(&mut board, &mut links, &mut *ap, now);
        if let Some(w) = log.as_mut() {
            let sp = v3(&ap.navigator().setpoint().pos.pos_ned_m);
            let row: Row = log_row(now.as_secs_f64(), &board, sp, sp, &out);
            // A full disk must not stop the vehicle: the log is best effort.
            let _ = writeln!(w, "{}", row.csv_line());
        }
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
    if let Some(mut w) = log {
        w.flush().map_err(|e| format!("cannot flush the log: {e}"))?;
    }
    if cfg.status_line {
        println!();
    }
    Ok(ServeSummary { sim_time_s: Instant::from_micros(k * PERIOD_US).as_secs_f64(), timing: pacer.stats() })
}
