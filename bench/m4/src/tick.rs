//! The whole autopilot tick: what a board runs every 10 ms, counted.
//!
//! `plumb_firmware::tick::BoardLoop::tick` with the `plumb-mavlink` autopilot (`Autopilot<N>`),
//! over a board made of the canned-flight model started on the ground ([`canned::CannedFlight::on_ground`])
//! and two links (GCS, API) whose receive side a scripted ground station fills before each tick
//! and whose transmit side only queues the bytes (a UART's DMA buffer); the ground station reads
//! them after the tick, outside the count, and answers the mission protocol's requests.
//!
//! The ground station's load, as QGroundControl sends it ([`TICKS`] periods of 10 ms):
//! - a HEARTBEAT a second on both links;
//! - at 0.05 s, REQUEST_MESSAGE AUTOPILOT_VERSION, SET_MESSAGE_INTERVAL and PARAM_REQUEST_LIST
//!   (the vehicle then sends its whole parameter table, paced);
//! - at 0.2 s, a mission upload of [`WAYPOINTS`] waypoints (MISSION_COUNT, then each
//!   MISSION_ITEM_INT the tick after the vehicle's MISSION_REQUEST_INT);
//! - at 1 s ARM, at 1.1 s TAKEOFF to [`TAKEOFF_M`], at 5 s MISSION_START;
//! - at 3 s, a burst of [`PARAM_BURST`] PARAM_REQUEST_READs in one chunk (QGC re-requesting the
//!   values it missed), and at 7 s another.
//!
//! Counted per tick: the whole `BoardLoop::tick`, and inside it the autopilot's receive, step
//! (navigator + flight core) and transmit.

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use mavlink::MessageData;
use mavlink::dialects::common as mav;
use plumb_firmware::Controller;
use plumb_firmware::flight::Outputs;
use plumb_firmware::nav::FlightMode;
use plumb_firmware::tick::{BoardLoop, Stack};
use plumb_firmware::timing::LOOP_RATE_HZ;
use plumb_hal::{
    BatteryStatus, BoardStatus, ByteLink, GpsFix, GpsStatus, Instant, MotorCommands, Motors, NavSample,
    NavSource, PayloadSample, PayloadSensor, Readings, SensorHealth, StatusSource,
};
use plumb_mavlink::frame::{FrameReader, FrameWriter};
use plumb_mavlink::{Autopilot, Home, LINK_COUNT};

use crate::out::Line;
use crate::{Meter, N, canned, paint_stack, stack_used};

/// Periods of the whole-tick flight (12 s).
pub const TICKS: usize = 12 * LOOP_RATE_HZ as usize;
/// Receive buffer of the board loop: one signed MAVLink 2 frame with a full payload.
const RX: usize = 280;
/// Bytes a link can hold in each direction between two ticks (a UART DMA ring).
const LINK_BUF: usize = 4096;
/// Takeoff altitude above home \[m\].
const TAKEOFF_M: f32 = 2.5;
/// PARAM_REQUEST_READs in one burst.
const PARAM_BURST: u16 = 20;
/// The mission's waypoints: north, east \[m\], altitude above home \[m\].
const WAYPOINTS: [(f32, f32, f32); 4] = [(3.0, 0.0, 2.5), (3.0, 2.0, 3.5), (0.0, 2.0, 3.5), (0.0, 0.0, 2.5)];
/// Home (PX4 SITL's default).
const HOME: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };
/// The ground station's ids (QGroundControl's).
const GCS_SYS: u8 = 255;
const GCS_COMP: u8 = 190;
/// Metres per 1e-7 degree of latitude.
const M_PER_E7: f32 = 0.011_132;

/// The autopilot of this image (N = 100: ~140 KB), written in place.
static mut AUTOPILOT: MaybeUninit<Autopilot<N>> = MaybeUninit::uninit();
/// Per-tick counts: whole tick, receive, step, transmit.
static mut TICK_COUNTS: [[u32; TICKS]; 4] = [[0; TICKS]; 4];

/// One byte link: what the ground station queued for the vehicle, and what the vehicle sent.
pub struct Link {
    rx: [u8; LINK_BUF],
    rx_len: usize,
    rx_at: usize,
    tx: [u8; LINK_BUF],
    tx_len: usize,
    /// Bytes received and sent over the flight.
    pub rx_total: usize,
    pub tx_total: usize,
}

impl Link {
    const fn new() -> Self {
        Self {
            rx: [0; LINK_BUF],
            rx_len: 0,
            rx_at: 0,
            tx: [0; LINK_BUF],
            tx_len: 0,
            rx_total: 0,
            tx_total: 0,
        }
    }
}

impl ByteLink for Link {
    type Error = plumb_hal::ErrorKind;
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let n = buf.len().min(self.rx_len - self.rx_at);
        buf[..n].copy_from_slice(&self.rx[self.rx_at..self.rx_at + n]);
        self.rx_at += n;
        Ok(n)
    }
    fn write(&mut self, bytes: &[u8]) -> Result<usize, Self::Error> {
        let n = bytes.len().min(LINK_BUF - self.tx_len);
        self.tx[self.tx_len..self.tx_len + n].copy_from_slice(&bytes[..n]);
        self.tx_len += n;
        Ok(n)
    }
}

/// The board: the canned model, its sensors read at the tick's instant.
struct Board {
    sim: canned::CannedFlight,
    motors: MotorCommands,
    payload: PayloadSample,
}

impl NavSource for Board {
    type Error = plumb_hal::ErrorKind;
    fn read(&mut self) -> Result<NavSample, Self::Error> {
        Ok(self.sim.inputs().nav)
    }
}

impl Motors for Board {
    type Error = plumb_hal::ErrorKind;
    fn write(&mut self, cmd: &MotorCommands) -> Result<(), Self::Error> {
        self.motors = *cmd;
        Ok(())
    }
}

impl PayloadSensor for Board {
    type Error = plumb_hal::ErrorKind;
    fn read(&mut self) -> Result<PayloadSample, Self::Error> {
        Ok(self.payload)
    }
}

impl Board {
    /// The payload sensor's sample of the current period (computed outside the count: a board's
    /// sensor driver delivers the angles).
    fn sense_payload(&mut self) {
        let d = self.sim.cable_ned_m();
        let l = d.norm().max(1e-3);
        self.payload = PayloadSample {
            t_valid: canned::time(self.sim.period()),
            swing_alpha_rad: libm::acosf(plumb_firmware::math::clamp(d.z / l, -1.0, 1.0)),
            swing_beta_rad: libm::atan2f(d.y, d.x),
            mass_kg: canned::PAYLOAD_KG,
        };
    }
}

impl StatusSource for Board {
    type Error = plumb_hal::ErrorKind;
    fn status(&mut self) -> Result<BoardStatus, Self::Error> {
        Ok(BoardStatus {
            battery: Some(BatteryStatus {
                voltage_v: 46.8,
                current_a: Some(20.0),
                remaining: Some(0.9),
                consumed_ah: None,
            }),
            gps: Some(GpsStatus { fix: GpsFix::Fix3d, satellites: 14, hdop: Some(0.7), vdop: Some(1.0) }),
            health: Some(SensorHealth::ALL_OK),
        })
    }
}

/// The autopilot, with the instructions of its receive, step and transmit in this tick.
struct Timed<'a> {
    ap: &'a mut Autopilot<N>,
    meter: Meter,
    receive: u64,
    step: u64,
    transmit: u64,
}

impl Stack for Timed<'_> {
    fn begin(&mut self, now: Instant) {
        self.ap.begin(now);
    }
    fn receive(&mut self, link: usize, bytes: &[u8]) -> bool {
        let (valid, n) = self.meter.count(|| self.ap.receive(link, bytes));
        self.receive += n;
        valid
    }
    fn step(&mut self, readings: &Readings) -> Outputs {
        let (o, n) = self.meter.count(|| self.ap.step(readings));
        self.step += n;
        o
    }
    fn transmit(&mut self, sink: &mut dyn FnMut(usize, &[u8])) {
        let ((), n) = self.meter.count(|| self.ap.transmit(sink));
        self.transmit += n;
    }
}

/// The ground station: its encoder per link and the mission it uploads.
struct Gcs {
    writer: [FrameWriter; LINK_COUNT],
    reader: FrameReader,
    items_sent: usize,
    mission_acked: bool,
}

impl Gcs {
    fn send(&mut self, link: &mut Link, l: usize, id: u32, crc: u8, payload: &[u8]) {
        let out = &mut link.rx[link.rx_len..];
        if let Some(n) = self.writer[l].encode_raw(id, crc, payload, out) {
            link.rx_len += n;
        }
    }

    fn command(&mut self, link: &mut Link, l: usize, command: u16, p: [f32; 7]) {
        let mut b = [0u8; 33];
        for (i, v) in p.iter().enumerate() {
            b[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        b[28..30].copy_from_slice(&command.to_le_bytes());
        b[30] = 1;
        b[31] = 1;
        self.send(link, l, mav::COMMAND_LONG_DATA::ID, mav::COMMAND_LONG_DATA::EXTRA_CRC, &b);
    }

    fn heartbeat(&mut self, link: &mut Link, l: usize) {
        // custom_mode 0, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, base_mode 0, MAV_STATE_ACTIVE, v3.
        let b = [0, 0, 0, 0, 6, 8, 0, 4, 3];
        self.send(link, l, mav::HEARTBEAT_DATA::ID, mav::HEARTBEAT_DATA::EXTRA_CRC, &b);
    }

    fn param_read(&mut self, link: &mut Link, l: usize, index: u16) {
        let mut b = [0u8; 20];
        b[0..2].copy_from_slice(&(index as i16).to_le_bytes());
        b[2] = 1;
        b[3] = 1;
        self.send(link, l, mav::PARAM_REQUEST_READ_DATA::ID, mav::PARAM_REQUEST_READ_DATA::EXTRA_CRC, &b);
    }

    fn mission_item(&mut self, link: &mut Link, l: usize, seq: u16) {
        let Some(&(n, e, alt)) = WAYPOINTS.get(usize::from(seq)) else { return };
        let lat = HOME.lat_e7 + (n / M_PER_E7) as i32;
        // cos(47.4°) = 0.677: a degree of longitude is shorter there.
        let lon = HOME.lon_e7 + (e / (M_PER_E7 * 0.677)) as i32;
        let mut b = [0u8; 38];
        // param1 hold 0, param2 acceptance radius 0.5 m, param3 0, param4 yaw NaN.
        b[4..8].copy_from_slice(&0.5f32.to_le_bytes());
        b[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
        b[16..20].copy_from_slice(&lat.to_le_bytes());
        b[20..24].copy_from_slice(&lon.to_le_bytes());
        b[24..28].copy_from_slice(&alt.to_le_bytes());
        b[28..30].copy_from_slice(&seq.to_le_bytes());
        b[30..32].copy_from_slice(&16u16.to_le_bytes()); // MAV_CMD_NAV_WAYPOINT
        b[32] = 1;
        b[33] = 1;
        b[34] = 6; // MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        b[35] = 0;
        b[36] = 1;
        self.send(link, l, mav::MISSION_ITEM_INT_DATA::ID, mav::MISSION_ITEM_INT_DATA::EXTRA_CRC, &b);
        self.items_sent += 1;
    }

    /// What the ground station sends before tick `k`, given what it read after the last one.
    fn script(&mut self, k: usize, links: &mut [Link; LINK_COUNT], requested: Option<u16>) {
        let [gcs, api] = links;
        if k % LOOP_RATE_HZ as usize == 0 {
            self.heartbeat(gcs, 0);
            self.heartbeat(api, 1);
        }
        match k {
            5 => {
                self.command(
                    gcs,
                    0,
                    512,
                    [f32::from(mav::AUTOPILOT_VERSION_DATA::ID as u16), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                );
                // ATTITUDE at 50 Hz on the API link.
                self.command(api, 1, 511, [30.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
                let b = [1u8, 1];
                self.send(
                    gcs,
                    0,
                    mav::PARAM_REQUEST_LIST_DATA::ID,
                    mav::PARAM_REQUEST_LIST_DATA::EXTRA_CRC,
                    &b,
                );
            }
            20 => {
                let mut b = [0u8; 5];
                b[0..2].copy_from_slice(&(WAYPOINTS.len() as u16).to_le_bytes());
                b[2] = 1;
                b[3] = 1;
                self.send(gcs, 0, mav::MISSION_COUNT_DATA::ID, mav::MISSION_COUNT_DATA::EXTRA_CRC, &b);
            }
            100 => self.command(gcs, 0, 400, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            110 => self.command(
                gcs,
                0,
                22,
                [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, HOME.alt_amsl_m + TAKEOFF_M],
            ),
            300 | 700 => {
                for i in 0..PARAM_BURST {
                    self.param_read(gcs, 0, i * 3);
                }
            }
            500 => self.command(gcs, 0, 300, [0.0; 7]),
            _ => {}
        }
        if let Some(seq) = requested {
            self.mission_item(gcs, 0, seq);
        }
    }

    /// Read what the vehicle sent on the GCS link: the mission item it asks for, if any.
    fn read(&mut self, link: &mut Link) -> Option<u16> {
        let mut input = &link.tx[..link.tx_len];
        let mut requested = None;
        while let Some(f) = self.reader.next_frame(&mut input) {
            let p = f.payload_padded::<8>();
            if f.msg_id == mav::MISSION_REQUEST_INT_DATA::ID {
                requested = Some(u16::from_le_bytes([p[0], p[1]]));
            } else if f.msg_id == mav::MISSION_ACK_DATA::ID {
                self.mission_acked = p[2] == 0;
            }
        }
        requested
    }
}

static mut LINKS: [Link; LINK_COUNT] = [Link::new(), Link::new()];

/// Fly the whole-tick flight with configuration `c` and report its counts.
pub fn fly(meter: &Meter, c: Controller) {
    // SAFETY: single-threaded; each static is reached through this one reference.
    let ap = unsafe { (*addr_of_mut!(AUTOPILOT)).write(Autopilot::new(canned::params(c), 1, HOME)) };
    // SAFETY: as above.
    let counts = unsafe { &mut *addr_of_mut!(TICK_COUNTS) };
    // SAFETY: as above.
    let links = unsafe { &mut *addr_of_mut!(LINKS) };
    for l in links.iter_mut() {
        *l = Link::new();
    }
    let mut board = Board {
        sim: canned::CannedFlight::on_ground(ap.core().gains()),
        motors: MotorCommands::default(),
        payload: PayloadSample::default(),
    };
    let mut tick_loop = BoardLoop::<RX>::default();
    let mut gcs = Gcs {
        writer: [FrameWriter::new(GCS_SYS, GCS_COMP), FrameWriter::new(GCS_SYS, GCS_COMP)],
        reader: FrameReader::new(),
        items_sent: 0,
        mission_acked: false,
    };
    let mut requested = None;
    let mut max_alt_m: f32 = 0.0;
    let mut rx_max = 0;
    let mut tx_max = 0;
    let mut gp_updates = 0;
    let top = paint_stack();
    for k in 0..TICKS {
        gcs.script(k, links, requested);
        board.sense_payload();
        rx_max = rx_max.max(links[0].rx_len + links[1].rx_len);
        let now = canned::time(k);
        let mut timed = Timed { ap: &mut *ap, meter: *meter, receive: 0, step: 0, transmit: 0 };
        let (out, whole) = meter.count(|| tick_loop.tick(&mut board, &mut links[..], &mut timed, now));
        counts[0][k] = whole as u32;
        counts[1][k] = timed.receive as u32;
        counts[2][k] = timed.step as u32;
        counts[3][k] = timed.transmit as u32;
        gp_updates = out.telemetry.gp.updates;
        board.sim.advance(&out.motors);
        max_alt_m = max_alt_m.max(-board.sim.pos_ned_m().z);
        tx_max = tx_max.max(links[0].tx_len + links[1].tx_len);
        requested = gcs.read(&mut links[0]);
        for l in links.iter_mut() {
            l.rx_total += l.rx_len;
            l.tx_total += l.tx_len;
            l.rx_len = 0;
            l.rx_at = 0;
            l.tx_len = 0;
        }
    }
    let stack = stack_used(top);
    let stats = tick_loop.stats();
    let mut fig = [(0u64, 0u32, 0u32, 0usize); 4];
    for (f, c) in fig.iter_mut().zip(counts.iter_mut()) {
        *f = figures(c);
    }
    let nav = ap.navigator();
    let mode = match nav.mode() {
        FlightMode::Hold => "Hold",
        FlightMode::Takeoff => "Takeoff",
        FlightMode::Mission => "Mission",
        FlightMode::Rtl => "Rtl",
        FlightMode::Land => "Land",
        FlightMode::Offboard => "Offboard",
    };
    Line::new("tick")
        .s("controller", c.name())
        .u("ticks", TICKS as u64)
        .u("mean", fig[0].0)
        .u("p99", fig[0].1)
        .u("worst", fig[0].2)
        .u("worst_k", fig[0].3 as u64)
        .u("receive_mean", fig[1].0)
        .u("receive_worst", fig[1].2)
        .u("step_mean", fig[2].0)
        .u("step_p99", fig[2].1)
        .u("step_worst", fig[2].2)
        .u("transmit_mean", fig[3].0)
        .u("transmit_worst", fig[3].2)
        .u("stack_bytes", stack as u64)
        .u("rx_bytes", (links[0].rx_total + links[1].rx_total) as u64)
        .u("tx_bytes", (links[0].tx_total + links[1].tx_total) as u64)
        .u("rx_max_tick", rx_max as u64)
        .u("tx_max_tick", tx_max as u64)
        .u("mission_items_sent", gcs.items_sent as u64)
        .b("mission_accepted", gcs.mission_acked)
        .b("armed", nav.is_armed())
        .s("mode", mode)
        .i("max_alt_mm", i64::from((max_alt_m * 1000.0) as i32))
        .u("link_errors", stats.link_errors)
        .u("gp_updates", gp_updates)
        .end();
}

/// Mean, p99, worst and the tick of the worst of one series (sorted in place); one copy for the
/// four series.
#[inline(never)]
fn figures(c: &mut [u32; TICKS]) -> (u64, u32, u32, usize) {
    let sum: u64 = c.iter().map(|&n| u64::from(n)).sum();
    let (worst_k, _) = c.iter().enumerate().fold((0, 0), |b, (k, &n)| if n > b.1 { (k, n) } else { b });
    crate::sort_counts(c);
    (sum / TICKS as u64, c[(TICKS - 1) * 99 / 100], c[TICKS - 1], worst_k)
}

/// Bytes of the autopilot (endpoint, navigator, core).
pub fn autopilot_bytes() -> usize {
    core::mem::size_of::<Autopilot<N>>()
}

/// Bytes of this module's own buffers (the links' queues and the counts), not the board's.
pub fn harness_bytes() -> usize {
    core::mem::size_of::<[Link; LINK_COUNT]>() + core::mem::size_of::<[[u32; TICKS]; 4]>()
}
