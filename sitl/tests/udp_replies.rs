//! Issue 11, the e2e flood test in process: the vehicle's board loop over a real UDP link, a
//! ground station that holds the link and 20 other senders on their own ports flooding it with
//! MISSION_REQUEST_LIST and PARAM_REQUEST_LIST, as `tests/e2e/test_link.py` does.
//!
//! The first COMMAND_ACK after the flood started was lost there (round 0, every run): every
//! reply went to the address holding the link, so the ground station's socket received the
//! replies to the 20 others' requests (~24 MISSION_COUNTs a tick), filled up (Linux's default
//! 208 KiB holds 256 small datagrams) and dropped its own ACK. A reply belongs to whoever asked.
//!
//! Ports: all ephemeral on 127.0.0.1 (far from PX4's 14540–14600 and 18570–18600).

use std::net::{SocketAddr, UdpSocket};

use plumb_firmware::params::Params;
use plumb_firmware::tick::BoardLoop;
use plumb_firmware::timing::PERIOD_US;
use plumb_hal::Instant;
use plumb_mavlink::frame::{FrameReader, FrameWriter, MAX_TX_FRAME_LEN};
use plumb_mavlink::{Autopilot, Framing, Home, Link};
use plumb_sitl::board::SimBoard;
use plumb_sitl::ground::Ground;
use plumb_sitl::plant::{Plant, PlantParams};
use plumb_sitl::runner::GP_BUDGET;
use plumb_sitl::sensors::{SensorConfig, Sensors};
use plumb_sitl::udp::{MAX_DATAGRAM, UdpLink};

// Message ids and CRC_EXTRAs of MAVLink's common.xml.
const HEARTBEAT: (u32, u8) = (0, 50);
const PARAM_REQUEST_LIST: (u32, u8) = (21, 159);
const MISSION_REQUEST_LIST: (u32, u8) = (43, 132);
const MISSION_COUNT_ID: u32 = 44;
const COMMAND_LONG: (u32, u8) = (76, 152);
const COMMAND_ACK_ID: u32 = 77;
const MAV_CMD_REQUEST_MESSAGE: u16 = 512;
const MAV_TYPE_GCS: u8 = 6;

const VEHICLE: u8 = 1;
/// MAVSDK's and QGC's system id, and the e2e strangers' (they share it: one MAVLink identity on
/// 20 ports, as in the e2e).
const GCS_SYSID: u8 = 245;
const STRANGER_SYSID: u8 = 42;
const STRANGERS: usize = 20;

/// The ground station's receive buffer as Linux gives a socket by default (`rmem_default`
/// 212992; the kernel doubles what is set): 256 small datagrams.
const GCS_RCVBUF: usize = 212_992 / 2;

fn local() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn frame(w: &mut FrameWriter, (id, extra): (u32, u8), payload: &[u8]) -> Vec<u8> {
    let mut buf = [0u8; MAX_TX_FRAME_LEN];
    let n = w.encode_raw(id, extra, payload, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// Every frame waiting on `sock`: (msg id, payload).
fn drain(sock: &UdpSocket) -> Vec<(u32, Vec<u8>)> {
    let mut out = Vec::new();
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut reader = FrameReader::new();
    while let Ok(n) = sock.recv(&mut buf) {
        let mut input = &buf[..n];
        while let Some(f) = reader.next_frame(&mut input) {
            out.push((f.msg_id, f.payload_padded::<64>().to_vec()));
        }
        reader.discard();
    }
    out
}

struct Vehicle {
    ap: Box<Autopilot<GP_BUDGET>>,
    board: SimBoard,
    board_loop: Box<BoardLoop<MAX_DATAGRAM>>,
    links: [UdpLink; 1],
    k: u64,
}

impl Vehicle {
    /// On the ground at home; its one link sends to `default_peer` until someone talks.
    fn new(default_peer: SocketAddr) -> Self {
        let home = Home::from_degrees(47.397742, 8.545594, 488.0);
        let mut ap = Box::new(Autopilot::<GP_BUDGET>::new(Params::new(), VEHICLE, home));
        ap.set_framing(Link::Gcs, Framing::Datagram);
        let params = PlantParams::default();
        let mut initial = Plant::hover_state(&params, false);
        initial.rotor_omega_rad_s = [0.0; 4];
        let mut board =
            SimBoard::new(Plant::new(params, initial).unwrap(), Sensors::new(SensorConfig::default(), 0));
        board.ground = Some(Ground { z_ned_m: 0.0 });
        board.on_ground = true;
        let link = UdpLink::bind(local(), default_peer).unwrap();
        Self { ap, board, board_loop: Box::default(), links: [link], k: 0 }
    }

    fn addr(&self) -> SocketAddr {
        self.links[0].local_addr().unwrap()
    }

    /// One board tick (10 ms of simulated time), as serve mode runs it.
    fn tick(&mut self) {
        let now = Instant::from_micros(self.k * PERIOD_US);
        self.board.set_time(now);
        self.board_loop.tick(&mut self.board, &mut self.links, &mut *self.ap, now);
        self.k += 1;
    }
}

#[test]
fn another_senders_replies_go_to_it_and_a_flood_of_them_does_not_cost_the_gcs_its_ack() {
    let gcs = UdpSocket::bind(local()).unwrap();
    gcs.set_nonblocking(true).unwrap();
    #[cfg(unix)]
    nix::sys::socket::setsockopt(&gcs, nix::sys::socket::sockopt::RcvBuf, &GCS_RCVBUF).unwrap();
    // The ground station listens where the vehicle sends by default (pymavlink udpin).
    let mut v = Vehicle::new(gcs.local_addr().unwrap());
    let mut gw = FrameWriter::new(GCS_SYSID, 190);
    let hb = frame(&mut gw, HEARTBEAT, &[0, 0, 0, 0, MAV_TYPE_GCS, 8, 0, 0, 3]);
    gcs.send_to(&hb, v.addr()).unwrap();
    for _ in 0..10 {
        v.tick();
        drain(&gcs);
    }

    let strangers: Vec<UdpSocket> = (0..STRANGERS)
        .map(|_| {
            let s = UdpSocket::bind(local()).unwrap();
            s.set_nonblocking(true).unwrap();
            s
        })
        .collect();
    let mut sw = FrameWriter::new(STRANGER_SYSID, 1);
    let mut flood = Vec::new();
    for _ in 0..10 {
        flood.extend(frame(&mut sw, MISSION_REQUEST_LIST, &[VEHICLE, 1, 0]));
    }
    for _ in 0..10 {
        flood.extend(frame(&mut sw, PARAM_REQUEST_LIST, &[VEHICLE, 1]));
    }
    let flood_tick = |v: &mut Vehicle| {
        for s in &strangers {
            s.send_to(&flood, v.addr()).unwrap();
        }
        v.tick();
    };
    // 50 ticks of flood (1/8 s at the e2e's --speed 4) while the ground station is busy and
    // reads nothing: what it finds afterwards must still hold what it asks for next.
    for _ in 0..50 {
        flood_tick(&mut v);
    }
    let mut p = Vec::new();
    for x in [148.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
        p.extend_from_slice(&x.to_le_bytes());
    }
    p.extend_from_slice(&MAV_CMD_REQUEST_MESSAGE.to_le_bytes());
    p.extend_from_slice(&[VEHICLE, 1, 0]);
    gcs.send_to(&frame(&mut gw, COMMAND_LONG, &p), v.addr()).unwrap();
    for _ in 0..3 {
        flood_tick(&mut v);
    }

    let got = drain(&gcs);
    let others = got.iter().filter(|(id, p)| *id == MISSION_COUNT_ID && p[2] == STRANGER_SYSID).count();
    let acks = got
        .iter()
        .filter(|(id, p)| {
            *id == COMMAND_ACK_ID && u16::from_le_bytes([p[0], p[1]]) == MAV_CMD_REQUEST_MESSAGE
        })
        .count();
    let first = drain(&strangers[0]);
    let theirs = first.iter().filter(|(id, p)| *id == MISSION_COUNT_ID && p[2] == STRANGER_SYSID).count();
    println!(
        "ground station: {} frames, {others} MISSION_COUNTs for system {STRANGER_SYSID}, {acks} ACK; \
         first stranger: {theirs} MISSION_COUNTs",
        got.len()
    );
    assert_eq!(others, 0, "the replies to another sender went to the ground station");
    assert!(theirs > 0, "the sender that asked got no MISSION_COUNT");
    assert_eq!(acks, 1, "the ground station lost its COMMAND_ACK under the flood");
}
