//! Endpoint tests: a mock vehicle, a ground station that frames messages as MAVSDK does
//! (sysid 245, compid 190, MAVLink 2), and the wire behaviour of every service.

extern crate std;

use crate::frame::{Frame, FrameReader, FrameWriter, MAX_TX_FRAME_LEN};
use crate::*;
use mavlink::MessageData;
use mavlink::dialects::common::{self as mav, MavMessage, MavMissionResult, MavMissionType, MavParamType};
use plumb_hal::{BatteryStatus, GpsFix, GpsStatus, Instant, PayloadSample};
use proptest::prelude::*;
use std::collections::VecDeque;
use std::vec::Vec;

/// The messages of variant `$v` that `$out` holds for `$link`, in order.
macro_rules! received {
    ($out:expr, $link:expr, $v:ident) => {
        $out.msgs($link)
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::$v(x) => Some(x),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
}

const SYSID: u8 = 1;
const GCS: Peer = Peer { system_id: 245, component_id: 190 };
const ZURICH: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };

// ---------------------------------------------------------------------------------------------
// Mock vehicle

struct MockParam {
    name: &'static str,
    kind: ParamKind,
    value: f32,
    min: f32,
    max: f32,
}

const fn mp(name: &'static str, kind: ParamKind, value: f32, min: f32, max: f32) -> MockParam {
    MockParam { name, kind, value, min, max }
}

struct Mock {
    status: VehicleStatus,
    telem: Telemetry,
    params: Vec<MockParam>,
    mission: Vec<MissionItem>,
    events: VecDeque<Event>,
    setpoints: Vec<OffboardSetpoint>,
    arm_refusal: Option<&'static str>,
    refuse_mission: Option<MissionError>,
    takeoffs: Vec<Option<f32>>,
    repositions: Vec<Reposition>,
    other_commands: Vec<u16>,
}

impl Mock {
    fn new() -> Self {
        Self {
            status: VehicleStatus {
                armed: false,
                mode: Px4Mode::AutoLoiter,
                landed: LandedState::OnGround,
                state: SystemState::Standby,
            },
            telem: Telemetry {
                home: Some(ZURICH),
                health: Health::ALL_OK,
                gps: GpsStatus { fix: GpsFix::Fix3d, satellites: 12, hdop: Some(0.8), vdop: Some(1.2) },
                battery: BatteryStatus {
                    voltage_v: 50.4,
                    current_a: Some(12.5),
                    remaining: Some(0.9),
                    consumed_ah: None,
                },
                payload: PayloadSample {
                    t_valid: Instant::from_micros(0),
                    swing_alpha_rad: 0.1,
                    swing_beta_rad: -0.05,
                    mass_kg: 10.0,
                },
                ..Telemetry::default()
            },
            params: std::vec![
                mp("PLB_CTRL", ParamKind::Int, 5.0, 0.0, 5.0),
                mp("MIS_TAKEOFF_ALT", ParamKind::Float, 2.5, 0.0, 100.0),
                mp("RTL_RETURN_ALT", ParamKind::Float, 30.0, 0.0, 500.0),
                mp("COM_RC_IN_MODE", ParamKind::Int, 1.0, -1.0, 4.0),
                mp("PLB_MASS", ParamKind::Float, 17.0, 0.5, 200.0),
                mp("MPC_XY_VEL_MAX", ParamKind::Float, 5.0, 0.1, 20.0),
                mp("MPC_TILTMAX_AIR", ParamKind::Float, 30.0, 5.0, 60.0),
                mp("PLB_MOT_DELAY", ParamKind::Int, 0.0, 0.0, 4.0),
                mp("PLB_ATT_WN", ParamKind::Float, 12.0, 1.0, 60.0),
                mp("A_SIXTEEN_CHARS_", ParamKind::Float, 1.0, 0.0, 2.0),
            ],
            mission: Vec::new(),
            events: VecDeque::new(),
            setpoints: Vec::new(),
            arm_refusal: None,
            refuse_mission: None,
            takeoffs: Vec::new(),
            repositions: Vec::new(),
            other_commands: Vec::new(),
        }
    }
}

impl Vehicle for Mock {
    fn status(&self) -> VehicleStatus {
        self.status
    }
    fn telemetry(&self) -> Telemetry {
        self.telem
    }
    fn arm(&mut self, arm: bool, _force: bool) -> Outcome {
        if let (true, Some(why)) = (arm, self.arm_refusal) {
            return Outcome::failed(why);
        }
        self.status.armed = arm;
        self.status.state = if arm { SystemState::Active } else { SystemState::Standby };
        Outcome::ACCEPTED
    }
    fn takeoff(&mut self, alt_amsl_m: Option<f32>) -> Outcome {
        self.takeoffs.push(alt_amsl_m);
        if !self.status.armed {
            return Outcome::denied("Takeoff: not armed");
        }
        self.status.mode = Px4Mode::AutoTakeoff;
        Outcome::ACCEPTED
    }
    fn land(&mut self) -> Outcome {
        self.status.mode = Px4Mode::AutoLand;
        Outcome::ACCEPTED
    }
    fn return_to_launch(&mut self) -> Outcome {
        self.status.mode = Px4Mode::AutoRtl;
        Outcome::ACCEPTED
    }
    fn set_mode(&mut self, mode: Px4Mode) -> Outcome {
        self.status.mode = mode;
        Outcome::ACCEPTED
    }
    fn mission_start(&mut self, _first: u16, _last: Option<u16>) -> Outcome {
        Outcome::ACCEPTED
    }
    fn reposition(&mut self, target: &Reposition) -> Outcome {
        self.repositions.push(*target);
        Outcome::ACCEPTED
    }
    fn command(&mut self, cmd: &Command) -> Outcome {
        self.other_commands.push(cmd.command);
        Outcome::UNSUPPORTED
    }
    fn param_count(&self) -> u16 {
        self.params.len() as u16
    }
    fn param(&self, index: u16) -> Option<Param<'_>> {
        self.params.get(usize::from(index)).map(|p| Param { name: p.name, kind: p.kind, value: p.value })
    }
    fn param_set(&mut self, index: u16, value: f32) -> Result<(), ParamSetError> {
        let p = self.params.get_mut(usize::from(index)).ok_or(ParamSetError::DoesNotExist)?;
        if !value.is_finite() {
            return Err(ParamSetError::NotFinite);
        }
        if !(p.min..=p.max).contains(&value) {
            return Err(ParamSetError::OutOfRange);
        }
        p.value = value;
        Ok(())
    }
    fn mission_check_item(&self, _seq: u16, item: &MissionItem) -> Result<(), MissionError> {
        // A negative acceptance radius is the vehicle's business, not the endpoint's.
        if item.command == MissionCommand::Waypoint && item.params[1] < 0.0 {
            return Err(MissionError::InvalidParam(2));
        }
        Ok(())
    }
    fn mission_accept(&mut self, items: &[MissionItem]) -> Result<(), MissionError> {
        if let Some(e) = self.refuse_mission {
            return Err(e);
        }
        self.mission = items.to_vec();
        self.telem.mission_current = 0;
        self.telem.mission_state =
            if items.is_empty() { MissionState::NoMission } else { MissionState::NotStarted };
        Ok(())
    }
    fn mission_count(&self) -> u16 {
        self.mission.len() as u16
    }
    fn mission_item(&self, seq: u16) -> Option<MissionItem> {
        self.mission.get(usize::from(seq)).copied()
    }
    fn mission_set_current(&mut self, seq: u16) -> Result<(), MissionError> {
        if usize::from(seq) >= self.mission.len() {
            return Err(MissionError::InvalidSequence);
        }
        self.telem.mission_current = seq;
        Ok(())
    }
    fn mission_clear(&mut self) -> Result<(), MissionError> {
        self.mission.clear();
        self.telem.mission_state = MissionState::NoMission;
        Ok(())
    }
    fn offboard_setpoint(&mut self, sp: &OffboardSetpoint) {
        self.setpoints.push(*sp);
    }
    fn next_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }
}

// ---------------------------------------------------------------------------------------------
// Ground station and test rig

/// What came out of the endpoint: frames with their link.
struct Out(Vec<(Link, Frame)>);

impl Out {
    fn on(&self, link: Link) -> impl Iterator<Item = &Frame> {
        self.0.iter().filter(move |(l, _)| *l == link).map(|(_, f)| f)
    }
    fn msgs(&self, link: Link) -> Vec<MavMessage> {
        self.on(link).filter_map(|f| f.decode().ok()).collect()
    }
    fn count(&self, link: Link, msg_id: u32) -> usize {
        self.on(link).filter(|f| f.msg_id == msg_id).count()
    }
    /// MISSION_CURRENTs, raw (total and state are extension fields): (seq, total, state).
    fn mission_currents(&self, link: Link) -> Vec<(u16, u16, u8)> {
        self.on(link)
            .filter(|f| f.msg_id == mav::MISSION_CURRENT_DATA::ID)
            .map(|f| {
                let p: [u8; 18] = f.payload_padded();
                (u16::from_le_bytes([p[0], p[1]]), u16::from_le_bytes([p[2], p[3]]), p[4])
            })
            .collect()
    }
    /// COMMAND_ACKs, raw: (command, result, target_system, target_component).
    fn acks(&self, link: Link) -> Vec<(u16, u8, u8, u8)> {
        self.on(link)
            .filter(|f| f.msg_id == mav::COMMAND_ACK_DATA::ID)
            .map(|f| {
                let p: [u8; 10] = f.payload_padded();
                (u16::from_le_bytes([p[0], p[1]]), p[2], p[8], p[9])
            })
            .collect()
    }
}

struct Rig {
    ep: Endpoint,
    v: Mock,
    gcs: FrameWriter,
    now_us: u64,
    readers: [FrameReader; 2],
}

impl Rig {
    /// A rig past its first poll (the startup burst is discarded).
    fn new() -> Self {
        let mut rig = Self::fresh();
        rig.poll();
        rig
    }

    fn fresh() -> Self {
        Self {
            ep: Endpoint::new(Config::new(SYSID)),
            v: Mock::new(),
            gcs: FrameWriter::new(GCS.system_id, GCS.component_id),
            now_us: 1_000_000,
            readers: [FrameReader::new(), FrameReader::new()],
        }
    }

    fn now(&self) -> Instant {
        Instant::from_micros(self.now_us)
    }

    fn frame(&mut self, msg: &MavMessage) -> Vec<u8> {
        let mut buf = [0u8; MAX_TX_FRAME_LEN];
        let n = self.gcs.encode(msg, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn raw(&mut self, msg_id: u32, extra_crc: u8, payload: &[u8]) -> Vec<u8> {
        let mut buf = [0u8; MAX_TX_FRAME_LEN];
        let n = self.gcs.encode_raw(msg_id, extra_crc, payload, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn poll(&mut self) -> Out {
        let mut out = Vec::new();
        let now = self.now();
        let readers = &mut self.readers;
        self.ep.poll(now, &mut self.v, &mut |link, bytes| {
            // Each sink call is exactly one whole frame.
            let mut input = bytes;
            let f = readers[link.index()].next_frame(&mut input).expect("one frame per sink call");
            assert!(input.is_empty());
            out.push((link, f));
        });
        Out(out)
    }

    fn bytes(&mut self, link: Link, bytes: &[u8]) -> Out {
        let now = self.now();
        self.ep.handle(link, bytes, now, &mut self.v);
        self.poll()
    }

    fn send(&mut self, link: Link, msg: &MavMessage) -> Out {
        let b = self.frame(msg);
        self.bytes(link, &b)
    }

    /// Advance time in loop periods of 10 ms, polling each; all output.
    fn run_for(&mut self, us: u64) -> Out {
        let mut all = Vec::new();
        let end = self.now_us + us;
        while self.now_us < end {
            self.now_us += 10_000;
            all.extend(self.poll().0);
        }
        Out(all)
    }
}

fn command_long_payload(command: u16, p: [f32; 7]) -> Vec<u8> {
    let mut b = Vec::new();
    for v in p {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&command.to_le_bytes());
    b.extend_from_slice(&[SYSID, COMP_ID, 0]);
    b
}

fn command_long(rig: &mut Rig, command: u16, p: [f32; 7]) -> Vec<u8> {
    let payload = command_long_payload(command, p);
    rig.raw(mav::COMMAND_LONG_DATA::ID, mav::COMMAND_LONG_DATA::EXTRA_CRC, &payload)
}

fn command_int(rig: &mut Rig, command: u16, frame: u8, p: [f32; 4], x: i32, y: i32, z: f32) -> Vec<u8> {
    let mut b = Vec::new();
    for v in p {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&x.to_le_bytes());
    b.extend_from_slice(&y.to_le_bytes());
    b.extend_from_slice(&z.to_le_bytes());
    b.extend_from_slice(&command.to_le_bytes());
    b.extend_from_slice(&[SYSID, COMP_ID, frame, 0, 0]);
    rig.raw(mav::COMMAND_INT_DATA::ID, mav::COMMAND_INT_DATA::EXTRA_CRC, &b)
}

const NAN: f32 = f32::NAN;
const NAN7: [f32; 7] = [NAN; 7];

fn p1(v: f32) -> [f32; 7] {
    [v, NAN, NAN, NAN, NAN, NAN, NAN]
}

#[test]
fn the_endpoint_fits_its_documented_budget() {
    let size = core::mem::size_of::<Endpoint>();
    std::println!("Endpoint: {size} bytes");
    assert!(size <= 17 * 1024, "{size} bytes; update the budget in lib.rs if this grows");
}

// ---------------------------------------------------------------------------------------------
// HEARTBEAT

fn heartbeats(out: &Out, link: Link) -> Vec<(Frame, mav::HEARTBEAT_DATA)> {
    out.on(link)
        .filter_map(|f| match f.decode() {
            Ok(MavMessage::HEARTBEAT(h)) => Some((f.clone(), h)),
            _ => None,
        })
        .collect()
}

#[test]
fn heartbeat_is_a_px4_quadrotor_from_component_1_on_both_links() {
    let mut rig = Rig::fresh();
    let out = rig.poll();
    for link in Link::ALL {
        let hb = heartbeats(&out, link);
        assert_eq!(hb.len(), 1, "one heartbeat at start on {link:?}");
        let (f, h) = &hb[0];
        assert_eq!((f.system_id(), f.component_id()), (SYSID, 1));
        assert_eq!(f.version, mavlink::MavlinkVersion::V2);
        assert_eq!(h.mavtype, mav::MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(h.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_PX4);
        assert_eq!(h.base_mode, mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
        assert_eq!(h.custom_mode, 50593792, "AUTO.LOITER = 4 << 16 | 3 << 24");
        assert_eq!(h.system_status, mav::MavState::MAV_STATE_STANDBY);
        assert_eq!(h.mavlink_version, 3);
    }
}

#[test]
fn heartbeat_runs_at_1_hz() {
    let mut rig = Rig::new();
    let out = rig.run_for(5_000_000);
    for link in Link::ALL {
        assert_eq!(heartbeats(&out, link).len(), 5, "{link:?}");
    }
}

#[test]
fn arm_and_mode_changes_send_an_extra_heartbeat_right_after_the_ack() {
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_COMPONENT_ARM_DISARM, p1(1.0));
    let out = rig.bytes(Link::Api, &cmd);
    let api: Vec<u32> = out.on(Link::Api).map(|f| f.msg_id).collect();
    let ack_at = api.iter().position(|&id| id == mav::COMMAND_ACK_DATA::ID).unwrap();
    let hb_at = api.iter().position(|&id| id == mav::HEARTBEAT_DATA::ID).unwrap();
    assert!(ack_at < hb_at, "ACK first, then the heartbeat showing the new state: {api:?}");
    for link in Link::ALL {
        let hb = heartbeats(&out, link);
        assert_eq!(hb.len(), 1, "{link:?}");
        let h = &hb[0].1;
        assert!(h.base_mode.contains(mav::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!(h.base_mode.contains(mav::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
        assert_eq!(h.system_status, mav::MavState::MAV_STATE_ACTIVE);
    }
    // DO_SET_MODE(OFFBOARD) with MAVSDK's param1 = 1 | armed.
    let cmd = command_long(&mut rig, CMD_DO_SET_MODE, [129.0, 6.0, 0.0, NAN, NAN, NAN, NAN]);
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_DO_SET_MODE, 0, 245, 190)]);
    let hb = heartbeats(&out, Link::Gcs);
    assert_eq!(hb.len(), 1);
    assert_eq!(hb[0].1.custom_mode, Px4Mode::Offboard.custom_mode());
    assert_eq!(hb[0].1.custom_mode, 393216);
    // A change made by the vehicle itself (takeoff finished → hold) also shows at once.
    rig.v.status.mode = Px4Mode::AutoRtl;
    let out = rig.poll();
    assert_eq!(heartbeats(&out, Link::Gcs)[0].1.custom_mode, 84148224);
    // And the periodic heartbeat restarted its period: none in the next 0.9 s.
    let out = rig.run_for(900_000);
    assert!(heartbeats(&out, Link::Gcs).is_empty());
}

// ---------------------------------------------------------------------------------------------
// Commands

#[test]
fn command_long_and_command_int_each_get_exactly_one_ack() {
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_COMPONENT_ARM_DISARM, p1(1.0));
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_COMPONENT_ARM_DISARM, 0, 245, 190)]);
    assert!(out.acks(Link::Gcs).is_empty(), "the ACK goes to the asking link only");
    let ack = out.on(Link::Api).find(|f| f.msg_id == mav::COMMAND_ACK_DATA::ID).unwrap();
    assert_eq!((ack.system_id(), ack.component_id()), (SYSID, 1));
    assert!(rig.v.status.armed);

    // MAVSDK goto_location: DO_REPOSITION as COMMAND_INT, frame 0 (AMSL), yaw in rad.
    let cmd = command_int(
        &mut rig,
        CMD_DO_REPOSITION,
        0,
        [-1.0, 1.0, NAN, 0.5],
        ZURICH.lat_e7 + 900,
        ZURICH.lon_e7,
        498.0,
    );
    let out = rig.bytes(Link::Gcs, &cmd);
    assert_eq!(out.acks(Link::Gcs), [(CMD_DO_REPOSITION, 0, 245, 190)]);
    assert!(out.acks(Link::Api).is_empty());
    let r = rig.v.repositions[0];
    let [n, e] = r.north_east_m.unwrap();
    assert!((n - 10.0).abs() < 0.05 && e.abs() < 0.01, "{n} {e}");
    assert_eq!(r.down_m, Some(-10.0));
    assert_eq!(r.yaw_rad, Some(0.5));
    assert_eq!(r.ground_speed_m_s, None);
    assert!(r.change_mode);

    // Arm as COMMAND_INT works too (MAVSDK may send any command as either).
    let cmd = command_int(&mut rig, CMD_COMPONENT_ARM_DISARM, 0, [0.0, NAN, NAN, NAN], 0, 0, NAN);
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_COMPONENT_ARM_DISARM, 0, 245, 190)]);
    assert!(!rig.v.status.armed);
}

#[test]
fn replies_can_be_flushed_to_the_sender_before_the_poll_and_are_sent_once() {
    // Issue 11: a datagram link sends a datagram's replies to its sender right after it is
    // handled; the poll then has the streams and the rest, never the same ACK again.
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    let now = rig.now();
    rig.ep.handle(Link::Api, &cmd, now, &mut rig.v);
    let mut replies = Vec::new();
    rig.ep.flush_replies(Link::Api, &mut |bytes| {
        let mut input = bytes;
        replies.push((Link::Api, FrameReader::new().next_frame(&mut input).expect("one frame")));
        assert!(input.is_empty());
    });
    assert_eq!(Out(replies).acks(Link::Api), [(CMD_NAV_LAND, 0, 245, 190)]);
    let out = rig.poll();
    assert!(out.acks(Link::Api).is_empty(), "the ACK went out twice");
}

#[test]
fn retransmitted_commands_are_acked_again() {
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    for _ in 0..4 {
        let out = rig.bytes(Link::Api, &cmd);
        assert_eq!(out.acks(Link::Api), [(CMD_NAV_LAND, 0, 245, 190)]);
    }
}

#[test]
fn unknown_commands_are_unsupported() {
    let mut rig = Rig::new();
    // DO_SET_SERVO (183) is in the dialect but not handled; 45000 is not in the dialect at all.
    for command in [183u16, 45000] {
        let long = command_long(&mut rig, command, NAN7);
        let out = rig.bytes(Link::Api, &long);
        assert_eq!(out.acks(Link::Api), [(command, 3, 245, 190)]);
        let int = command_int(&mut rig, command, 0, [NAN; 4], 0, 0, NAN);
        let out = rig.bytes(Link::Gcs, &int);
        assert_eq!(out.acks(Link::Gcs), [(command, 3, 245, 190)]);
    }
    assert_eq!(rig.v.other_commands, [183, 183, 45000, 45000], "the vehicle saw them first");
}

#[test]
fn commands_for_another_system_or_component_are_ignored() {
    let mut rig = Rig::new();
    let mut payload = command_long_payload(CMD_NAV_LAND, NAN7);
    payload[30] = 7; // another system
    let f = rig.raw(mav::COMMAND_LONG_DATA::ID, mav::COMMAND_LONG_DATA::EXTRA_CRC, &payload);
    let out = rig.bytes(Link::Api, &f);
    assert!(out.acks(Link::Api).is_empty());
    payload[30] = SYSID;
    payload[31] = 100; // a camera
    let f = rig.raw(mav::COMMAND_LONG_DATA::ID, mav::COMMAND_LONG_DATA::EXTRA_CRC, &payload);
    let out = rig.bytes(Link::Api, &f);
    assert!(out.acks(Link::Api).is_empty());
    assert_eq!(rig.ep.stats(Link::Api).ignored, 2);
    // Broadcast 0/0 is for us.
    payload[30] = 0;
    payload[31] = 0;
    let f = rig.raw(mav::COMMAND_LONG_DATA::ID, mav::COMMAND_LONG_DATA::EXTRA_CRC, &payload);
    assert_eq!(rig.bytes(Link::Api, &f).acks(Link::Api).len(), 1);
}

#[test]
fn refused_arming_fails_with_a_prearm_statustext_on_every_link() {
    let mut rig = Rig::new();
    rig.v.arm_refusal = Some("PreArm: payload not detected");
    let cmd = command_long(&mut rig, CMD_COMPONENT_ARM_DISARM, p1(1.0));
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_COMPONENT_ARM_DISARM, 4, 245, 190)]);
    for link in Link::ALL {
        let texts: Vec<_> = received!(out, link, STATUSTEXT);
        assert_eq!(texts.len(), 1, "{link:?}");
        assert_eq!(texts[0].text.to_str().unwrap(), "PreArm: payload not detected");
        assert_eq!(texts[0].severity, mav::MavSeverity::MAV_SEVERITY_CRITICAL);
    }
    assert!(heartbeats(&out, Link::Api).is_empty(), "nothing changed, no extra heartbeat");
}

#[test]
fn takeoff_nan_means_default_altitude() {
    let mut rig = Rig::new();
    let arm = command_long(&mut rig, CMD_COMPONENT_ARM_DISARM, p1(1.0));
    rig.bytes(Link::Api, &arm);
    let cmd = command_long(&mut rig, CMD_NAV_TAKEOFF, NAN7);
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api), [(CMD_NAV_TAKEOFF, 0, 245, 190)]);
    let cmd = command_long(&mut rig, CMD_NAV_TAKEOFF, [NAN, NAN, NAN, NAN, NAN, NAN, 500.0]);
    rig.bytes(Link::Api, &cmd);
    assert_eq!(rig.v.takeoffs, [None, Some(500.0)]);
}

#[test]
fn set_mode_uses_only_the_custom_mode_bit_and_px4_main_sub() {
    let mut rig = Rig::new();
    // pymavlink's flag mix (157) with AUTO.MISSION: accepted, never arms.
    let cmd = command_long(&mut rig, CMD_DO_SET_MODE, [157.0, 4.0, 4.0, NAN, NAN, NAN, NAN]);
    assert_eq!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs), [(CMD_DO_SET_MODE, 0, 245, 190)]);
    assert_eq!(rig.v.status.mode, Px4Mode::AutoMission);
    assert!(!rig.v.status.armed);
    // POSCTL with a stray sub mode: the sub mode is ignored outside AUTO.
    let cmd = command_long(&mut rig, CMD_DO_SET_MODE, [1.0, 3.0, 7.0, NAN, NAN, NAN, NAN]);
    rig.bytes(Link::Gcs, &cmd);
    assert_eq!(rig.v.status.mode, Px4Mode::Posctl);
    // No custom-mode flag, AUTO without a sub mode, unknown main mode: denied.
    for p in [[0.0, 4.0, 3.0], [1.0, 4.0, 0.0], [1.0, 42.0, 0.0], [NAN, 4.0, 3.0]] {
        let cmd = command_long(&mut rig, CMD_DO_SET_MODE, [p[0], p[1], p[2], NAN, NAN, NAN, NAN]);
        assert_eq!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs), [(CMD_DO_SET_MODE, 2, 245, 190)], "{p:?}");
    }
    assert_eq!(rig.v.status.mode, Px4Mode::Posctl);
}

#[test]
fn in_progress_commands_finish_with_a_broadcast_ack() {
    let mut rig = Rig::new();
    rig.v.events.push_back(Event::CommandDone { command: 42000, result: CmdResult::Accepted });
    let out = rig.poll();
    for link in Link::ALL {
        assert_eq!(out.acks(link), [(42000, 0, 0, 0)]);
    }
}

proptest! {
    /// Whatever command and parameters arrive, there is exactly one ACK and its result is 0..=6.
    #[test]
    fn every_command_gets_one_ack_with_result_0_to_6(
        command in prop_oneof![0u16..600, any::<u16>()],
        p in proptest::array::uniform7(prop_oneof![Just(f32::NAN), Just(0.0f32), Just(1.0f32), -1e6f32..1e6, any::<f32>()]),
        as_int: bool,
    ) {
        let mut rig = Rig::new();
        let cmd = if as_int {
            command_int(&mut rig, command, (p[4].to_bits() % 12) as u8, [p[0], p[1], p[2], p[3]], p[4].to_bits() as i32, p[5].to_bits() as i32, p[6])
        } else {
            command_long(&mut rig, command, p)
        };
        let out = rig.bytes(Link::Api, &cmd);
        let acks = out.acks(Link::Api);
        prop_assert_eq!(acks.len(), 1);
        prop_assert_eq!(acks[0].0, command);
        prop_assert!(acks[0].1 <= 6);
    }
}

// ---------------------------------------------------------------------------------------------
// Message requests and intervals

fn autopilot_versions(out: &Out, link: Link) -> Vec<mav::AUTOPILOT_VERSION_DATA> {
    received!(out, link, AUTOPILOT_VERSION)
}

#[test]
#[allow(deprecated)] // PROTOCOL_VERSION
fn request_message_autopilot_version_advertises_mission_int() {
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_REQUEST_MESSAGE, p1(148.0));
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_REQUEST_MESSAGE, 0, 245, 190)]);
    let ids: Vec<u32> = out.on(Link::Api).map(|f| f.msg_id).collect();
    let ack_at = ids.iter().position(|&i| i == mav::COMMAND_ACK_DATA::ID).unwrap();
    let av_at = ids.iter().position(|&i| i == mav::AUTOPILOT_VERSION_DATA::ID).unwrap();
    assert!(ack_at < av_at, "ACK, then the message");
    let av = autopilot_versions(&out, Link::Api);
    assert_eq!(av.len(), 1);
    assert!(autopilot_versions(&out, Link::Gcs).is_empty());
    use mav::MavProtocolCapability as C;
    let caps = av[0].capabilities;
    assert_eq!(caps.bits() & 0x4, 0x4, "MISSION_INT");
    for c in [
        C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        C::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    ] {
        assert!(caps.contains(c), "{c:?}");
    }
    assert!(!caps.contains(C::MAV_PROTOCOL_CAPABILITY_FTP), "only what is implemented");
    assert!(
        caps.contains(C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)
            && caps.contains(C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
    );
    assert_eq!(av[0].flight_sw_version, sw_version(0, 1, 0, FIRMWARE_VERSION_TYPE_DEV));

    // PROTOCOL_VERSION handshake (older QGC): MAVLink 2.
    let cmd = command_long(&mut rig, CMD_REQUEST_PROTOCOL_VERSION, p1(1.0));
    let out = rig.bytes(Link::Gcs, &cmd);
    assert_eq!(out.acks(Link::Gcs), [(CMD_REQUEST_PROTOCOL_VERSION, 0, 245, 190)]);
    assert!(
        out.msgs(Link::Gcs).iter().any(|m| matches!(m, MavMessage::PROTOCOL_VERSION(v) if v.version == 200))
    );

    // The legacy request gets the same.
    let cmd = command_long(&mut rig, CMD_REQUEST_AUTOPILOT_CAPABILITIES, p1(1.0));
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 245, 190)]);
    assert_eq!(autopilot_versions(&out, Link::Api).len(), 1);
}

#[test]
fn request_message_home_position_and_unknown_ids() {
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_REQUEST_MESSAGE, p1(242.0));
    let out = rig.bytes(Link::Api, &cmd);
    assert_eq!(out.acks(Link::Api), [(CMD_REQUEST_MESSAGE, 0, 245, 190)]);
    let home: Vec<_> = received!(out, Link::Api, HOME_POSITION);
    assert_eq!(home.len(), 1);
    assert_eq!(
        (home[0].latitude, home[0].longitude, home[0].altitude),
        (ZURICH.lat_e7, ZURICH.lon_e7, 488_000)
    );

    // ODOMETRY (331) is not implemented; NaN is not a message id.
    let cmd = command_long(&mut rig, CMD_REQUEST_MESSAGE, p1(331.0));
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api), [(CMD_REQUEST_MESSAGE, 3, 245, 190)]);
    let cmd = command_long(&mut rig, CMD_REQUEST_MESSAGE, p1(NAN));
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api), [(CMD_REQUEST_MESSAGE, 2, 245, 190)]);

    // Before home is known, HOME_POSITION is temporarily rejected.
    rig.v.telem.home = None;
    let cmd = command_long(&mut rig, CMD_REQUEST_MESSAGE, p1(242.0));
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api), [(CMD_REQUEST_MESSAGE, 1, 245, 190)]);
}

#[test]
fn set_message_interval_changes_one_streams_rate_on_one_link() {
    let mut rig = Rig::new();
    let base = rig.run_for(1_000_000);
    assert_eq!(base.count(Link::Api, mav::ATTITUDE_DATA::ID), 10, "10 Hz default");

    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [30.0, 20_000.0, NAN, NAN, NAN, NAN, NAN]);
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api), [(CMD_SET_MESSAGE_INTERVAL, 0, 245, 190)]);
    assert_eq!(rig.ep.stream_interval_us(Link::Api, 30), Some(20_000));
    let out = rig.run_for(1_000_000);
    let api = out.count(Link::Api, mav::ATTITUDE_DATA::ID);
    assert!((49..=51).contains(&api), "50 Hz on the asking link, got {api}");
    assert_eq!(out.count(Link::Gcs, mav::ATTITUDE_DATA::ID), 10, "the other link keeps its rate");

    // -1 disables, 0 restores the default.
    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [30.0, -1.0, NAN, NAN, NAN, NAN, NAN]);
    rig.bytes(Link::Api, &cmd);
    assert_eq!(rig.run_for(1_000_000).count(Link::Api, mav::ATTITUDE_DATA::ID), 0);
    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [30.0, 0.0, NAN, NAN, NAN, NAN, NAN]);
    rig.bytes(Link::Api, &cmd);
    let n = rig.run_for(1_000_000).count(Link::Api, mav::ATTITUDE_DATA::ID);
    assert!((10..=11).contains(&n), "{n}");

    // MAVSDK's Action plugin: EXTENDED_SYS_STATE at 1 Hz. Unknown streams: UNSUPPORTED.
    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [245.0, 1e6, NAN, NAN, NAN, NAN, NAN]);
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api)[0].1, 0);
    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [331.0, 1e6, NAN, NAN, NAN, NAN, NAN]);
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api)[0].1, 3);
    // The heartbeat cannot be switched off.
    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [0.0, -1.0, NAN, NAN, NAN, NAN, NAN]);
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api)[0].1, 2);
    // Faster than the loop is clamped to the loop period.
    let cmd = command_long(&mut rig, CMD_SET_MESSAGE_INTERVAL, [30.0, 1.0, NAN, NAN, NAN, NAN, NAN]);
    rig.bytes(Link::Api, &cmd);
    assert_eq!(rig.ep.stream_interval_us(Link::Api, 30), Some(MIN_STREAM_INTERVAL_US));
}

// ---------------------------------------------------------------------------------------------
// Telemetry

#[test]
fn default_streams_cover_the_minimum_set() {
    let mut rig = Rig::new();
    let out = rig.run_for(2_000_000);
    for link in Link::ALL {
        for (id, at_least) in [
            (mav::SYS_STATUS_DATA::ID, 2),
            (mav::EXTENDED_SYS_STATE_DATA::ID, 2),
            (mav::GLOBAL_POSITION_INT_DATA::ID, 20),
            (mav::ATTITUDE_DATA::ID, 20),
            (mav::ATTITUDE_QUATERNION_DATA::ID, 20),
            (mav::LOCAL_POSITION_NED_DATA::ID, 20),
            (mav::GPS_RAW_INT_DATA::ID, 4),
            (mav::HOME_POSITION_DATA::ID, 1),
            (mav::BATTERY_STATUS_DATA::ID, 2),
            (mav::VFR_HUD_DATA::ID, 8),
            (mav::MISSION_CURRENT_DATA::ID, 2),
            (mav::NAMED_VALUE_FLOAT_DATA::ID, 30),
        ] {
            assert!(out.count(link, id) >= at_least, "{link:?} msg {id}: {}", out.count(link, id));
        }
    }
    for link in Link::ALL {
        assert_eq!(rig.ep.stats(link).tx_dropped, 0, "every message built is serialisable");
    }
}

#[test]
#[allow(deprecated)] // PING
fn ping_requests_are_answered_and_replies_ignored() {
    let mut rig = Rig::new();
    let ping = |target_system, target_component| {
        MavMessage::PING(mav::PING_DATA { time_usec: 123_456, seq: 7, target_system, target_component })
    };
    let out = rig.send(Link::Api, &ping(0, 0));
    let replies: Vec<_> = out
        .msgs(Link::Api)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::PING(p) => Some((p.time_usec, p.seq, p.target_system, p.target_component)),
            _ => None,
        })
        .collect();
    assert_eq!(replies, [(123_456, 7, 245, 190)]);
    let out = rig.send(Link::Api, &ping(SYSID, COMP_ID));
    assert_eq!(out.count(Link::Api, 4), 0, "a PING with a target is a reply: not answered");
    assert_eq!(rig.ep.stats(Link::Api).tx_dropped, 0);
}

#[test]
fn sys_status_health_bits_follow_the_vehicle_and_prearm() {
    use mav::MavSysStatusSensor as S;
    let mut rig = Rig::new();
    let status = |out: &Out| {
        out.msgs(Link::Api)
            .into_iter()
            .find_map(|m| match m {
                MavMessage::SYS_STATUS(s) => Some(s),
                _ => None,
            })
            .unwrap()
    };
    let s = status(&rig.run_for(1_000_000));
    let wanted = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    assert_eq!(s.onboard_control_sensors_present, wanted);
    assert_eq!(s.onboard_control_sensors_enabled, wanted);
    assert_eq!(s.onboard_control_sensors_health, wanted);
    assert_eq!(s.onboard_control_sensors_health.bits() & 0x1000_0000, 0x1000_0000, "is_armable");
    assert_eq!(s.voltage_battery, 50_400);
    assert_eq!(s.current_battery, 1250);
    assert_eq!(s.battery_remaining, 90);

    rig.v.telem.health.prearm = false;
    rig.v.telem.health.sensors.gps = false;
    rig.v.telem.health.rc = Some(false);
    let s = status(&rig.run_for(1_000_000));
    assert!(s.onboard_control_sensors_present.contains(S::MAV_SYS_STATUS_PREARM_CHECK));
    assert!(!s.onboard_control_sensors_health.contains(S::MAV_SYS_STATUS_PREARM_CHECK));
    assert!(!s.onboard_control_sensors_health.contains(S::MAV_SYS_STATUS_SENSOR_GPS));
    assert!(s.onboard_control_sensors_present.contains(S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER));
}

#[test]
fn global_position_is_the_local_position_projected_about_home() {
    let mut rig = Rig::new();
    rig.v.telem.pos_ned_m = [100.0, -50.0, -12.5];
    rig.v.telem.vel_ned_m_s = [1.0, -2.0, 0.5];
    // Yaw 90° (east).
    let h = core::f32::consts::FRAC_PI_4;
    rig.v.telem.q_frd_to_ned = [libm::cosf(h), 0.0, 0.0, libm::sinf(h)];
    let out = rig.run_for(200_000);
    let g = out
        .msgs(Link::Api)
        .into_iter()
        .find_map(|m| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some(g),
            _ => None,
        })
        .unwrap();
    let expect = ZURICH.local_to_global([100.0, -50.0, -12.5]);
    assert_eq!((g.lat, g.lon), (expect.lat_e7, expect.lon_e7));
    assert_eq!(g.alt, 500_500);
    assert_eq!(g.relative_alt, 12_500);
    assert_eq!((g.vx, g.vy, g.vz), (100, -200, 50));
    assert!((8999..=9001).contains(&g.hdg), "{}", g.hdg);
    let back = ZURICH.global_to_local(&GlobalPosition {
        lat_e7: g.lat,
        lon_e7: g.lon,
        alt_amsl_m: g.alt as f32 / 1000.0,
    });
    assert!((back[0] - 100.0).abs() < 0.02 && (back[1] + 50.0).abs() < 0.02 && (back[2] + 12.5).abs() < 1e-3);
}

#[test]
fn payload_swing_and_mass_go_out_as_named_values() {
    let mut rig = Rig::new();
    let out = rig.run_for(200_000);
    let named: Vec<_> = out
        .msgs(Link::Gcs)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::NAMED_VALUE_FLOAT(n) => {
                Some((std::string::String::from(n.name.to_str().unwrap()), n.value))
            }
            _ => None,
        })
        .collect();
    assert!(named.contains(&(NAME_SWING_ALPHA.into(), 0.1)));
    assert!(named.contains(&(NAME_SWING_BETA.into(), -0.05)));
    assert!(named.contains(&(NAME_PAYLOAD_MASS.into(), 10.0)));
}

#[test]
fn mission_current_is_sent_on_change_and_events_reach_every_link() {
    let mut rig = Rig::new();
    rig.v.telem.mission_current = 3;
    rig.v.telem.mission_state = MissionState::Active;
    rig.v.events.push_back(Event::MissionItemReached(2));
    rig.v.events.push_back(Event::StatusText(StatusText::new(Severity::Info, "Payload released")));
    let out = rig.poll();
    for link in Link::ALL {
        let msgs = out.msgs(link);
        assert!(out.mission_currents(link).contains(&(3, 0, mav::MissionState::MISSION_STATE_ACTIVE as u8)));
        assert!(msgs.iter().any(|m| matches!(m, MavMessage::MISSION_ITEM_REACHED(r) if r.seq == 2)));
        assert!(msgs.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(t)
            if t.text.to_str() == Ok("Payload released"))));
    }
}

#[test]
fn offboard_setpoints_follow_the_type_mask() {
    let mut rig = Rig::new();
    let sp = |mask: u16, frame: mav::MavFrame| {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(mav::SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.5,
            vy: 0.0,
            vz: NAN,
            afx: NAN,
            afy: NAN,
            afz: NAN,
            yaw: 0.25,
            yaw_rate: NAN,
            type_mask: mav::PositionTargetTypemask::from_bits_retain(mask),
            target_system: SYSID,
            target_component: COMP_ID,
            coordinate_frame: frame,
        })
    };
    // MAVSDK set_position_ned: 0x9F8 (ignore velocity, acceleration, yaw rate).
    rig.send(Link::Api, &sp(0x9F8, mav::MavFrame::MAV_FRAME_LOCAL_NED));
    let s = rig.v.setpoints[0];
    assert_eq!(s.frame, SetpointFrame::LocalNed);
    assert_eq!(s.pos_m, [Some(1.0), Some(2.0), Some(-3.0)]);
    assert_eq!(s.vel_m_s, [None; 3]);
    assert_eq!(s.yaw_rad, Some(0.25));
    assert_eq!(s.yaw_rate_rad_s, None);
    assert_eq!(s.t_received, rig.now());
    // A NaN in a used field (vz with velocity not ignored) is refused and counted.
    #[allow(deprecated)]
    let body = mav::MavFrame::MAV_FRAME_BODY_NED;
    rig.send(Link::Api, &sp(0x5C7, body));
    assert_eq!(rig.v.setpoints.len(), 1);
    assert_eq!(rig.ep.stats(Link::Api).rejected, 1);
}

// ---------------------------------------------------------------------------------------------
// Parameters

fn param_values(out: &Out, link: Link) -> Vec<mav::PARAM_VALUE_DATA> {
    received!(out, link, PARAM_VALUE)
}

fn param_errors(out: &Out, link: Link) -> Vec<mav::PARAM_ERROR_DATA> {
    received!(out, link, PARAM_ERROR)
}

fn request_read(name: &str, index: i16) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(mav::PARAM_REQUEST_READ_DATA {
        param_index: index,
        target_system: SYSID,
        target_component: COMP_ID,
        param_id: name.into(),
    })
}

fn param_set(name: &str, value: f32, ty: MavParamType) -> MavMessage {
    MavMessage::PARAM_SET(mav::PARAM_SET_DATA {
        param_value: value,
        target_system: SYSID,
        target_component: COMP_ID,
        param_id: name.into(),
        param_type: ty,
    })
}

#[test]
fn param_list_sends_every_parameter_paced_over_several_polls() {
    let mut rig = Rig::new();
    let list = MavMessage::PARAM_REQUEST_LIST(mav::PARAM_REQUEST_LIST_DATA {
        target_system: SYSID,
        target_component: COMP_ID,
    });
    let first = rig.send(Link::Api, &list);
    assert_eq!(param_values(&first, Link::Api).len(), 1, "one per 10 ms, not all at once");
    assert!(param_values(&first, Link::Gcs).is_empty(), "the list goes to the asking link only");
    let mut got = param_values(&first, Link::Api);
    let mut polls_with_values = 1;
    for _ in 0..50 {
        rig.now_us += 10_000;
        let out = rig.poll();
        let v = param_values(&out, Link::Api);
        assert!(v.len() <= 1);
        assert!(param_values(&out, Link::Gcs).is_empty());
        polls_with_values += usize::from(!v.is_empty());
        got.extend(v);
    }
    assert_eq!(polls_with_values, rig.v.params.len());
    let n = rig.v.params.len();
    assert_eq!(got.len(), n);
    let mut indices: Vec<u16> = got.iter().map(|v| v.param_index).collect();
    indices.sort();
    assert_eq!(indices, (0..n as u16).collect::<Vec<_>>());
    for v in &got {
        assert_eq!(usize::from(v.param_count), n);
        let p = &rig.v.params[usize::from(v.param_index)];
        assert_eq!(v.param_id.to_str().unwrap(), p.name);
        match p.kind {
            ParamKind::Int => {
                assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
                assert_eq!(wire_to_int(v.param_value), p.value as i32);
            }
            ParamKind::Float => {
                assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
                assert_eq!(v.param_value, p.value);
            }
        }
    }
    // A 16-character name is sent without a terminator, and read back whole.
    assert!(got.iter().any(|v| v.param_id.to_str() == Ok("A_SIXTEEN_CHARS_")));
    // Done: nothing more follows.
    assert!(param_values(&rig.run_for(100_000), Link::Api).is_empty());
}

#[test]
fn slow_polls_send_at_most_params_per_poll_max() {
    let mut rig = Rig::new();
    let list = MavMessage::PARAM_REQUEST_LIST(mav::PARAM_REQUEST_LIST_DATA {
        target_system: SYSID,
        target_component: COMP_ID,
    });
    rig.send(Link::Api, &list);
    rig.now_us += 100_000; // 10 values due
    assert_eq!(param_values(&rig.poll(), Link::Api).len(), PARAMS_PER_POLL_MAX);
}

#[test]
fn param_read_by_name_and_by_index() {
    let mut rig = Rig::new();
    let out = rig.send(Link::Api, &request_read("MIS_TAKEOFF_ALT", -1));
    let v = param_values(&out, Link::Api);
    assert_eq!(v.len(), 1);
    assert_eq!((v[0].param_index, v[0].param_value, v[0].param_count), (1, 2.5, 10));
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    assert!(param_values(&out, Link::Gcs).is_empty(), "a read is answered on the asking link");

    // By index, the name is ignored.
    let out = rig.send(Link::Gcs, &request_read("whatever", 3));
    let v = param_values(&out, Link::Gcs);
    assert_eq!(v[0].param_id.to_str(), Ok("COM_RC_IN_MODE"));
    // Bytewise: 1 arrives as the float with bit pattern 1 (1.4e-45).
    assert_eq!(v[0].param_value.to_bits(), 1);
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_INT32);

    // Unknown name and index: PARAM_ERROR(DOES_NOT_EXIST) at once.
    for (name, index) in [("NO_SUCH_PARAM", -1), ("", 99)] {
        let out = rig.send(Link::Api, &request_read(name, index));
        let e = param_errors(&out, Link::Api);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].error, mav::MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST);
        assert_eq!((e[0].target_system, e[0].target_component), (245, 190));
        assert_eq!(e[0].param_index, index);
        assert!(param_values(&out, Link::Api).is_empty());
    }
}

#[test]
fn param_set_echoes_the_new_value_on_every_link() {
    let mut rig = Rig::new();
    let out = rig.send(Link::Api, &param_set("MIS_TAKEOFF_ALT", 5.0, MavParamType::MAV_PARAM_TYPE_REAL32));
    for link in Link::ALL {
        let v = param_values(&out, link);
        assert_eq!(v.len(), 1, "{link:?}");
        assert_eq!((v[0].param_id.to_str().unwrap(), v[0].param_value), ("MIS_TAKEOFF_ALT", 5.0));
        assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    }
    assert_eq!(rig.v.params[1].value, 5.0);

    // MAVSDK set_param_int on PX4: INT32, bytewise; the echo carries the exact same bits.
    let out = rig
        .send(Link::Api, &param_set("COM_RC_IN_MODE", int_to_wire(-1), MavParamType::MAV_PARAM_TYPE_INT32));
    let v = param_values(&out, Link::Api);
    assert_eq!(v[0].param_value.to_bits(), int_to_wire(-1).to_bits());
    assert_eq!(rig.v.params[3].value, -1.0);
    // pymavlink's default REAL32 type on an integer parameter: read as a float.
    rig.send(Link::Gcs, &param_set("COM_RC_IN_MODE", 2.0, MavParamType::MAV_PARAM_TYPE_REAL32));
    assert_eq!(rig.v.params[3].value, 2.0);
}

#[test]
fn refused_param_values_get_param_error_and_the_old_value() {
    let mut rig = Rig::new();
    for (value, ty) in [
        (1000.0, MavParamType::MAV_PARAM_TYPE_REAL32),
        (f32::NAN, MavParamType::MAV_PARAM_TYPE_REAL32),
        (f32::INFINITY, MavParamType::MAV_PARAM_TYPE_REAL32),
        (-0.5, MavParamType::MAV_PARAM_TYPE_REAL32),
    ] {
        let out = rig.send(Link::Api, &param_set("MIS_TAKEOFF_ALT", value, ty));
        let e = param_errors(&out, Link::Api);
        assert_eq!(e.len(), 1, "{value}");
        assert_eq!(e[0].error, mav::MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE);
        assert_eq!(e[0].param_index, 1);
        let v = param_values(&out, Link::Api);
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].param_value, 2.5, "old value echoed unchanged");
        assert!(param_values(&out, Link::Gcs).is_empty(), "nothing changed, nothing broadcast");
    }
    assert_eq!(rig.v.params[1].value, 2.5);
    // A fractional value for an integer parameter.
    let out = rig.send(Link::Api, &param_set("PLB_CTRL", 2.5, MavParamType::MAV_PARAM_TYPE_REAL32));
    assert_eq!(param_errors(&out, Link::Api).len(), 1);
    assert_eq!(wire_to_int(param_values(&out, Link::Api)[0].param_value), 5);

    // Unknown name: PARAM_ERROR(DOES_NOT_EXIST), no PARAM_VALUE.
    let out = rig.send(Link::Api, &param_set("NO_SUCH_PARAM", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32));
    let e = param_errors(&out, Link::Api);
    assert_eq!(e[0].error, mav::MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST);
    assert_eq!(e[0].param_id.to_str(), Ok("NO_SUCH_PARAM"));
    assert!(param_values(&out, Link::Api).is_empty());
}

// ---------------------------------------------------------------------------------------------
// Missions

fn waypoint(seq: u16, dlat_e7: i32, rel_alt_m: f32) -> mav::MISSION_ITEM_INT_DATA {
    mav::MISSION_ITEM_INT_DATA {
        param1: 0.0,
        param2: 1.0,
        param3: 0.0,
        param4: NAN,
        x: ZURICH.lat_e7 + dlat_e7,
        y: ZURICH.lon_e7,
        z: rel_alt_m,
        seq,
        command: mav::MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: SYSID,
        target_component: COMP_ID,
        frame: mav::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: u8::from(seq == 0),
        autocontinue: 1,
    }
}

fn count(n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(mav::MISSION_COUNT_DATA {
        count: n,
        target_system: SYSID,
        target_component: COMP_ID,
    })
}

fn requests(out: &Out, link: Link) -> Vec<u16> {
    out.msgs(link)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_REQUEST_INT(r) => {
                assert_eq!((r.target_system, r.target_component), (245, 190));
                Some(r.seq)
            }
            _ => None,
        })
        .collect()
}

fn mission_acks(out: &Out, link: Link) -> Vec<MavMissionResult> {
    out.msgs(link)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
        .collect()
}

/// Upload `items` the way MAVSDK does: COUNT, then answer each request.
fn upload(rig: &mut Rig, link: Link, items: &[mav::MISSION_ITEM_INT_DATA]) -> Out {
    let mut out = rig.send(link, &count(items.len() as u16));
    loop {
        let reqs = requests(&out, link);
        if reqs.is_empty() {
            return out;
        }
        assert_eq!(reqs.len(), 1);
        out = rig.send(link, &MavMessage::MISSION_ITEM_INT(items[usize::from(reqs[0])].clone()));
    }
}

/// Missions compared bit-exactly (their NaN parameters make `==` false).
fn assert_same(got: &[MissionItem], want: &[MissionItem], after: MavMissionResult) {
    assert_eq!(std::format!("{got:?}"), std::format!("{want:?}"), "old mission kept after {after:?}");
}

fn three_waypoints() -> Vec<mav::MISSION_ITEM_INT_DATA> {
    std::vec![waypoint(0, 0, 10.0), waypoint(1, 2000, 10.0), waypoint(2, 4000, 15.0)]
}

#[test]
fn mission_upload_requests_each_item_and_acks_after_the_last() {
    let mut rig = Rig::new();
    let items = three_waypoints();
    let out = rig.send(Link::Api, &count(3));
    assert_eq!(requests(&out, Link::Api), [0]);
    assert!(requests(&out, Link::Gcs).is_empty());
    let out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[0].clone()));
    assert_eq!(requests(&out, Link::Api), [1]);
    assert!(mission_acks(&out, Link::Api).is_empty(), "no early ACK (MAVSDK: PROTOCOL_ERROR)");
    let out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[1].clone()));
    assert_eq!(requests(&out, Link::Api), [2]);
    let out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[2].clone()));
    assert!(requests(&out, Link::Api).is_empty());
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_ACCEPTED]);
    // The new mission shows in MISSION_CURRENT at once, on every link.
    assert!(out.mission_currents(Link::Gcs).contains(&(
        0,
        3,
        mav::MissionState::MISSION_STATE_NOT_STARTED as u8
    )));
    assert_eq!(rig.v.mission.len(), 3);
    let m = rig.v.mission[2];
    assert_eq!(m.command, MissionCommand::Waypoint);
    assert_eq!(m.frame, MissionFrame::GlobalRelativeAlt);
    assert_eq!((m.lat_e7, m.alt_m), (ZURICH.lat_e7 + 4000, 15.0));
    assert!(!rig.ep.upload_in_progress());
}

#[test]
fn a_lost_mission_request_is_repeated_after_the_timeout_then_the_upload_gives_up() {
    let mut rig = Rig::new();
    let items = three_waypoints();
    rig.send(Link::Api, &count(3));
    rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[0].clone()));
    // The request for item 1 is "lost": the ground says nothing.
    let out = rig.run_for(MISSION_RETRY_US - 20_000);
    assert!(requests(&out, Link::Api).is_empty(), "not before the timeout");
    let out = rig.run_for(40_000);
    assert_eq!(requests(&out, Link::Api), [1], "re-requested after the timeout");
    // The answer to the repeated request continues the upload.
    let out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[1].clone()));
    assert_eq!(requests(&out, Link::Api), [2]);
    // A duplicate of an old item is ignored.
    let out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[1].clone()));
    assert!(requests(&out, Link::Api).is_empty() && mission_acks(&out, Link::Api).is_empty());
    // Now the ground goes silent: MISSION_MAX_RETRIES re-requests, then the upload is dropped
    // without an ACK and the old (empty) mission stays.
    let out = rig.run_for(u64::from(MISSION_MAX_RETRIES) * MISSION_RETRY_US + 2 * MISSION_RETRY_US);
    assert_eq!(requests(&out, Link::Api), std::vec![2; usize::from(MISSION_MAX_RETRIES)]);
    assert!(mission_acks(&out, Link::Api).is_empty());
    assert!(out.msgs(Link::Api).iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));
    assert!(!rig.ep.upload_in_progress());
    assert!(rig.v.mission.is_empty());
}

#[test]
fn an_invalid_item_ends_the_upload_with_its_error_and_keeps_the_old_mission() {
    let mut rig = Rig::new();
    let out = upload(&mut rig, Link::Api, &three_waypoints());
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_ACCEPTED]);
    let old = rig.v.mission.clone();

    let mut bad_lat = three_waypoints();
    bad_lat[1].x = 950_000_000;
    let mut bad_alt = three_waypoints();
    bad_alt[2].z = NAN;
    let mut bad_cmd = three_waypoints();
    bad_cmd[1].command = mav::MavCmd::MAV_CMD_DO_SET_RELAY;
    bad_cmd[1].frame = mav::MavFrame::MAV_FRAME_MISSION;
    let mut bad_frame = three_waypoints();
    bad_frame[0].frame = mav::MavFrame::MAV_FRAME_LOCAL_NED;
    let mut no_position = three_waypoints();
    no_position[0].frame = mav::MavFrame::MAV_FRAME_MISSION;
    let mut vehicle_refuses = three_waypoints();
    vehicle_refuses[2].param2 = -1.0;
    for (items, expected, text) in [
        (bad_lat, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X, "Item 1 NAV_WAYPOINT: latitude invalid"),
        (bad_alt, MavMissionResult::MAV_MISSION_INVALID_PARAM7, "Item 2 NAV_WAYPOINT: altitude invalid"),
        (bad_cmd, MavMissionResult::MAV_MISSION_UNSUPPORTED, "Item 1 cmd 181: unsupported command"),
        (
            bad_frame,
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            "Item 0 NAV_WAYPOINT: unsupported frame",
        ),
        (
            no_position,
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            "Item 0 NAV_WAYPOINT: unsupported frame",
        ),
        (
            vehicle_refuses,
            MavMissionResult::MAV_MISSION_INVALID_PARAM2,
            "Item 2 NAV_WAYPOINT: param2 invalid",
        ),
    ] {
        let out = upload(&mut rig, Link::Api, &items);
        assert_eq!(mission_acks(&out, Link::Api), [expected]);
        // Issue 12: the refusal names the item and the reason, on the uploader's link.
        let texts: Vec<_> = received!(out, Link::Api, STATUSTEXT);
        let texts: Vec<&str> = texts.iter().map(|t| t.text.to_str().unwrap_or("")).collect();
        assert!(texts.contains(&text), "{texts:?} lacks {text:?}");
        assert!(!rig.ep.upload_in_progress());
        assert_same(&rig.v.mission, &old, expected);
    }

    // A command id the dialect does not know (raw frame) is UNSUPPORTED too.
    rig.send(Link::Api, &count(1));
    let mut payload = Vec::new();
    for v in [0.0f32; 4] {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    payload.extend_from_slice(&ZURICH.lat_e7.to_le_bytes());
    payload.extend_from_slice(&ZURICH.lon_e7.to_le_bytes());
    payload.extend_from_slice(&10.0f32.to_le_bytes());
    payload.extend_from_slice(&0u16.to_le_bytes());
    payload.extend_from_slice(&45000u16.to_le_bytes());
    payload.extend_from_slice(&[SYSID, COMP_ID, 3, 1, 1, 0]);
    let f = rig.raw(mav::MISSION_ITEM_INT_DATA::ID, mav::MISSION_ITEM_INT_DATA::EXTRA_CRC, &payload);
    assert_eq!(
        mission_acks(&rig.bytes(Link::Api, &f), Link::Api),
        [MavMissionResult::MAV_MISSION_UNSUPPORTED]
    );

    // The vehicle refusing the whole list: its error, old mission kept.
    rig.v.refuse_mission = Some(MissionError::Denied);
    let out = upload(&mut rig, Link::Api, &three_waypoints()[..2]);
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_DENIED]);
    assert_same(&rig.v.mission, &old, MavMissionResult::MAV_MISSION_DENIED);

    // Too many items: NO_SPACE before any request.
    let out = rig.send(Link::Api, &count(MISSION_CAPACITY as u16 + 1));
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_NO_SPACE]);
    assert!(requests(&out, Link::Api).is_empty());
}

#[test]
fn accepted_frames_and_commands_include_the_synonyms_mavsdk_and_qgc_use() {
    let mut rig = Rig::new();
    let mut items = Vec::new();
    let cmds = [
        (mav::MavCmd::MAV_CMD_NAV_TAKEOFF, 6u8),
        (mav::MavCmd::MAV_CMD_NAV_WAYPOINT, 0),
        (mav::MavCmd::MAV_CMD_DO_CHANGE_SPEED, 2),
        (mav::MavCmd::MAV_CMD_NAV_LOITER_TIME, 5),
        (mav::MavCmd::MAV_CMD_NAV_DELAY, 2),
        (mav::MavCmd::MAV_CMD_NAV_WAYPOINT, 10),
        (mav::MavCmd::MAV_CMD_NAV_WAYPOINT, 11),
        (mav::MavCmd::MAV_CMD_NAV_LAND, 3),
        (mav::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 2),
    ];
    #[allow(deprecated)]
    let frame_of = |f: u8| match f {
        0 => mav::MavFrame::MAV_FRAME_GLOBAL,
        2 => mav::MavFrame::MAV_FRAME_MISSION,
        3 => mav::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        5 => mav::MavFrame::MAV_FRAME_GLOBAL_INT,
        6 => mav::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        10 => mav::MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT,
        _ => mav::MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    };
    for (i, (cmd, frame)) in cmds.iter().enumerate() {
        let mut it = waypoint(i as u16, 100 * i as i32, 10.0);
        it.command = *cmd;
        it.frame = frame_of(*frame);
        items.push(it);
    }
    let out = upload(&mut rig, Link::Gcs, &items);
    assert_eq!(mission_acks(&out, Link::Gcs), [MavMissionResult::MAV_MISSION_ACCEPTED]);
    assert_eq!(rig.v.mission.len(), cmds.len());
    assert_eq!(rig.v.mission[5].frame.alt_ref(), AltRef::Terrain);
    assert_eq!(rig.v.mission[1].frame.alt_ref(), AltRef::Amsl);
}

#[test]
fn mission_download_returns_what_was_uploaded() {
    let mut rig = Rig::new();
    let items = three_waypoints();
    upload(&mut rig, Link::Api, &items);
    let list = MavMessage::MISSION_REQUEST_LIST(mav::MISSION_REQUEST_LIST_DATA {
        target_system: SYSID,
        target_component: COMP_ID,
    });
    let out = rig.send(Link::Gcs, &list);
    let counts: Vec<_> = out
        .msgs(Link::Gcs)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_COUNT(c) => Some((c.count, c.target_system, c.target_component)),
            _ => None,
        })
        .collect();
    assert_eq!(counts, [(3, 245, 190)]);
    for (seq, sent) in items.iter().enumerate() {
        let req = MavMessage::MISSION_REQUEST_INT(mav::MISSION_REQUEST_INT_DATA {
            seq: seq as u16,
            target_system: SYSID,
            target_component: COMP_ID,
        });
        let out = rig.send(Link::Gcs, &req);
        let got: Vec<_> = received!(out, Link::Gcs, MISSION_ITEM_INT);
        assert_eq!(got.len(), 1);
        let mut expect = sent.clone();
        expect.target_system = 245;
        expect.target_component = 190;
        // Bit-exact (NaN params included): compare the encodings.
        assert_eq!(std::format!("{:?}", got[0]), std::format!("{expect:?}"));
    }
    // Out of range: INVALID_SEQUENCE. Legacy MISSION_REQUEST: UNSUPPORTED.
    let req = MavMessage::MISSION_REQUEST_INT(mav::MISSION_REQUEST_INT_DATA {
        seq: 3,
        target_system: SYSID,
        target_component: COMP_ID,
    });
    assert_eq!(
        mission_acks(&rig.send(Link::Gcs, &req), Link::Gcs),
        [MavMissionResult::MAV_MISSION_INVALID_SEQUENCE]
    );
    #[allow(deprecated)]
    let legacy = MavMessage::MISSION_REQUEST(mav::MISSION_REQUEST_DATA {
        seq: 0,
        target_system: SYSID,
        target_component: COMP_ID,
    });
    assert_eq!(
        mission_acks(&rig.send(Link::Gcs, &legacy), Link::Gcs),
        [MavMissionResult::MAV_MISSION_UNSUPPORTED]
    );
    // Fence and rally are empty.
    let fence_type = MavMissionType::MAV_MISSION_TYPE_FENCE as u8;
    let fence = rig.raw(
        mav::MISSION_REQUEST_LIST_DATA::ID,
        mav::MISSION_REQUEST_LIST_DATA::EXTRA_CRC,
        &[SYSID, COMP_ID, fence_type],
    );
    let out = rig.bytes(Link::Gcs, &fence);
    let counts: Vec<[u8; 9]> = out
        .on(Link::Gcs)
        .filter(|f| f.msg_id == mav::MISSION_COUNT_DATA::ID)
        .map(|f| f.payload_padded())
        .collect();
    assert_eq!(counts, [[0, 0, 245, 190, fence_type, 0, 0, 0, 0]], "count 0, type echoed");
    // A vehicle that stores no fence (this mock) refuses a fence upload, as UNSUPPORTED, with its type.
    let upload_fence = rig.raw(
        mav::MISSION_COUNT_DATA::ID,
        mav::MISSION_COUNT_DATA::EXTRA_CRC,
        &[2, 0, SYSID, COMP_ID, fence_type],
    );
    let out = rig.bytes(Link::Gcs, &upload_fence);
    let acks: Vec<[u8; 8]> = out
        .on(Link::Gcs)
        .filter(|f| f.msg_id == mav::MISSION_ACK_DATA::ID)
        .map(|f| f.payload_padded())
        .collect();
    assert_eq!(acks, [[245, 190, MavMissionResult::MAV_MISSION_UNSUPPORTED as u8, fence_type, 0, 0, 0, 0]]);
    assert!(!rig.ep.upload_in_progress());
}

#[test]
fn mission_clear_and_set_current() {
    let mut rig = Rig::new();
    upload(&mut rig, Link::Api, &three_waypoints());
    #[allow(deprecated)]
    let set = |seq| {
        MavMessage::MISSION_SET_CURRENT(mav::MISSION_SET_CURRENT_DATA {
            seq,
            target_system: SYSID,
            target_component: COMP_ID,
        })
    };
    let out = rig.send(Link::Api, &set(2));
    for link in Link::ALL {
        assert_eq!(out.mission_currents(link), [(2, 3, mav::MissionState::MISSION_STATE_NOT_STARTED as u8)]);
    }
    assert_eq!(rig.v.telem.mission_current, 2);
    // An invalid seq: the unchanged current item, and a warning.
    let out = rig.send(Link::Api, &set(9));
    assert!(out.mission_currents(Link::Api).iter().any(|c| c.0 == 2));
    assert!(out.msgs(Link::Api).iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));

    let clear = MavMessage::MISSION_CLEAR_ALL(mav::MISSION_CLEAR_ALL_DATA {
        target_system: SYSID,
        target_component: COMP_ID,
    });
    let out = rig.send(Link::Api, &clear);
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_ACCEPTED]);
    assert!(rig.v.mission.is_empty());
    // An empty upload also clears, and ACKs at once.
    upload(&mut rig, Link::Api, &three_waypoints());
    let out = rig.send(Link::Api, &count(0));
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_ACCEPTED]);
    assert!(rig.v.mission.is_empty());
}

#[test]
fn a_second_uploader_is_denied_while_one_is_busy() {
    let mut rig = Rig::new();
    rig.send(Link::Api, &count(2));
    let out = rig.send(Link::Gcs, &count(2));
    assert_eq!(mission_acks(&out, Link::Gcs), [MavMissionResult::MAV_MISSION_DENIED]);
    assert!(rig.ep.upload_in_progress());
    // The first one carries on.
    let items = three_waypoints();
    rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[0].clone()));
    let out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(items[1].clone()));
    assert_eq!(mission_acks(&out, Link::Api), [MavMissionResult::MAV_MISSION_ACCEPTED]);
}

// ---------------------------------------------------------------------------------------------
// Framing and robustness

#[test]
fn garbage_then_a_valid_frame_in_one_chunk_is_answered() {
    let mut rig = Rig::new();
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    let mut chunk = std::vec![0x12, 0xFD, 0x40, 0x00, 0xFE, 0x05, 0x99, 0xFD, 0xFD];
    chunk.extend_from_slice(&cmd);
    let out = rig.bytes(Link::Api, &chunk);
    assert_eq!(out.acks(Link::Api), [(CMD_NAV_LAND, 0, 245, 190)]);
    assert!(rig.ep.stats(Link::Api).rx.dropped_bytes >= 9);
}

#[test]
fn several_frames_in_one_datagram_are_all_handled_and_a_split_frame_is_joined() {
    let mut rig = Rig::new();
    let mut datagram = Vec::new();
    datagram.extend(command_long(&mut rig, CMD_NAV_LAND, NAN7));
    datagram.extend(command_long(&mut rig, CMD_NAV_RETURN_TO_LAUNCH, NAN7));
    datagram.extend(rig.frame(&request_read("PLB_MASS", -1)));
    let out = rig.bytes(Link::Gcs, &datagram);
    assert_eq!(out.acks(Link::Gcs), [(CMD_NAV_LAND, 0, 245, 190), (CMD_NAV_RETURN_TO_LAUNCH, 0, 245, 190)]);
    assert_eq!(param_values(&out, Link::Gcs).len(), 1);
    // A frame split across two reads (a UART).
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    let (a, b) = cmd.split_at(7);
    assert!(rig.bytes(Link::Gcs, a).acks(Link::Gcs).is_empty());
    assert_eq!(rig.bytes(Link::Gcs, b).acks(Link::Gcs).len(), 1);
}

#[test]
fn a_burst_of_reads_costs_one_answer_per_parameter_and_never_the_ack() {
    // Issue 11.4: 20 datagrams of 40 PARAM_REQUEST_READ and then a COMMAND_LONG, all in one
    // tick, lost the ACK 20/20 (one 2 KiB outbox for everything).
    let mut rig = Rig::new();
    let names = ["PLB_MASS", "MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "MPC_XY_VEL_MAX", "PLB_ATT_WN"];
    let now = rig.now();
    for d in 0..20 {
        let mut datagram = Vec::new();
        for k in 0..40 {
            datagram.extend(rig.frame(&request_read(names[(d + k) % names.len()], -1)));
        }
        assert!(rig.ep.handle(Link::Api, &datagram, now, &mut rig.v));
    }
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    rig.ep.handle(Link::Api, &cmd, now, &mut rig.v);
    let out = rig.poll();
    assert_eq!(out.acks(Link::Api), [(CMD_NAV_LAND, 0, 245, 190)]);
    let mut answered: Vec<_> = param_values(&out, Link::Api)
        .iter()
        .map(|p| std::string::String::from(p.param_id.to_str().unwrap()))
        .collect();
    answered.sort();
    let mut want: Vec<_> = names.iter().map(|n| std::string::String::from(*n)).collect();
    want.sort();
    assert_eq!(answered, want, "every parameter read is answered once");
    // The ACK comes first: replies go before the streams.
    assert_eq!(out.on(Link::Api).next().map(|f| f.msg_id), Some(mav::COMMAND_ACK_DATA::ID));
}

#[test]
fn a_flood_from_other_systems_cannot_take_the_ground_stations_replies() {
    // Issue 11.4: a MISSION_REQUEST_LIST flood left the GCS nothing.
    // 20 ports of one system (pymavlink's defaults), then 20 systems against a GCS that sends
    // heartbeats (as QGC and MAVSDK do): its share of the replies is its own.
    for distinct_systems in [false, true] {
        flood_against_gcs(distinct_systems);
    }
}

fn flood_against_gcs(distinct_systems: bool) {
    let mut rig = Rig::new();
    if distinct_systems {
        rig.send(Link::Gcs, &MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA::default()));
    }
    let now = rig.now();
    let mut flooders: Vec<FrameWriter> =
        (0..20).map(|i| FrameWriter::new(if distinct_systems { 100 + i } else { 42 }, 1)).collect();
    let list = MavMessage::MISSION_REQUEST_LIST(mav::MISSION_REQUEST_LIST_DATA {
        target_system: SYSID,
        target_component: COMP_ID,
    });
    let (mut acks, mut reads, mut lists) = (0, 0, 0);
    let rounds = 50;
    for _ in 0..rounds {
        for w in &mut flooders {
            let mut datagram = Vec::new();
            let mut buf = [0u8; MAX_TX_FRAME_LEN];
            for _ in 0..20 {
                let n = w.encode(&list, &mut buf).unwrap();
                datagram.extend_from_slice(&buf[..n]);
            }
            rig.ep.handle(Link::Gcs, &datagram, now, &mut rig.v);
        }
        let mut gcs = rig.frame(&request_read("PLB_MASS", -1));
        gcs.extend(command_long(&mut rig, CMD_NAV_LAND, NAN7));
        gcs.extend(rig.frame(&list));
        rig.ep.handle(Link::Gcs, &gcs, rig.now(), &mut rig.v);
        let out = rig.poll();
        acks += out.acks(Link::Gcs).iter().filter(|a| (a.2, a.3) == (245, 190)).count();
        reads += param_values(&out, Link::Gcs).len();
        lists += received!(out, Link::Gcs, MISSION_COUNT).iter().filter(|c| c.target_system == 245).count();
        rig.now_us += 10_000;
    }
    assert_eq!((acks, reads, lists), (rounds, rounds, rounds));
    assert!(rig.ep.stats(Link::Gcs).reply_dropped > 0, "the flood was cut");
}

#[test]
fn on_a_datagram_link_a_lone_start_marker_or_a_truncated_signed_frame_does_not_eat_the_next() {
    // Issue 11.2/11.3: b"\xfd" alone, or a frame flagged signed without its 13-byte trailer,
    // took the start of the next datagram (from anyone) and lost 20/20 following requests.
    let mut rig = Rig::new();
    rig.ep.set_framing(Link::Gcs, Framing::Datagram);
    let now = rig.now();
    assert!(!rig.ep.handle(Link::Gcs, b"\xfd", now, &mut rig.v), "a start marker is not a frame");
    let mut lost = 0;
    for _ in 0..20 {
        let mut signed = command_long(&mut rig, CMD_NAV_RETURN_TO_LAUNCH, NAN7);
        signed[2] |= 0x01; // flagged signed, trailer missing
        assert!(!rig.ep.handle(Link::Gcs, &signed, now, &mut rig.v));
        let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
        assert!(rig.ep.handle(Link::Gcs, &cmd, now, &mut rig.v));
        let out = rig.poll();
        if out.acks(Link::Gcs) != [(CMD_NAV_LAND, 0, 245, 190)] {
            lost += 1;
        }
    }
    assert_eq!(lost, 0);
    assert_eq!(rig.v.status.mode, Px4Mode::AutoLand, "the unsigned-but-flagged RTL never ran");
}

#[test]
fn param_set_with_an_unknown_type_is_answered() {
    // Issue 11.6: param_type 0, 11 and 200 got no reply.
    let mut rig = Rig::new();
    for ty in [0u8, 11, 200] {
        let mut payload = Vec::new();
        payload.extend_from_slice(&3.0f32.to_le_bytes());
        payload.extend_from_slice(&[SYSID, COMP_ID]);
        let mut id = [0u8; 16];
        id[..15].copy_from_slice(b"MIS_TAKEOFF_ALT");
        payload.extend_from_slice(&id);
        payload.push(ty);
        let f = rig.raw(mav::PARAM_SET_DATA::ID, mav::PARAM_SET_DATA::EXTRA_CRC, &payload);
        let out = rig.bytes(Link::Api, &f);
        let values = param_values(&out, Link::Api);
        assert_eq!(values.len(), 1, "type {ty}");
        assert_eq!(values[0].param_value, 3.0);
        assert_eq!(values[0].param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    }
}

#[test]
fn an_uploader_answering_the_wrong_item_is_throttled_and_times_out() {
    // Issue 11.6: 1,601 MISSION_REQUEST_INT in 4 s, and the upload never timed out.
    let mut rig = Rig::new();
    let mut out = rig.send(Link::Api, &count(3));
    assert_eq!(requests(&out, Link::Api), [0]);
    let mut asked = 0;
    for _ in 0..400 {
        rig.now_us += 10_000;
        out = rig.send(Link::Api, &MavMessage::MISSION_ITEM_INT(waypoint(2, 0, 10.0)));
        asked += requests(&out, Link::Api).len();
    }
    assert!(asked <= usize::from(MISSION_MAX_RETRIES), "{asked} re-requests in 4 s");
    assert!(!rig.ep.upload_in_progress(), "the upload timed out");
}

#[test]
fn mission_clear_all_is_taken_only_from_the_ground_stations_system() {
    // Issue 11.6: MISSION_CLEAR_ALL was taken from any system id.
    let mut rig = Rig::new();
    upload(&mut rig, Link::Gcs, &three_waypoints());
    assert_eq!(rig.v.mission.len(), 3);
    rig.send(
        Link::Gcs,
        &MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            mavtype: mav::MavType::MAV_TYPE_GCS,
            ..mav::HEARTBEAT_DATA::default()
        }),
    );
    let clear = MavMessage::MISSION_CLEAR_ALL(mav::MISSION_CLEAR_ALL_DATA {
        target_system: SYSID,
        target_component: COMP_ID,
    });
    let mut other = FrameWriter::new(42, 1);
    let mut buf = [0u8; MAX_TX_FRAME_LEN];
    let n = other.encode(&clear, &mut buf).unwrap();
    let out = rig.bytes(Link::Gcs, &buf[..n]);
    assert_eq!(mission_acks(&out, Link::Gcs), [MavMissionResult::MAV_MISSION_DENIED]);
    assert_eq!(rig.v.mission.len(), 3);
    let out = rig.send(Link::Gcs, &clear);
    assert_eq!(mission_acks(&out, Link::Gcs), [MavMissionResult::MAV_MISSION_ACCEPTED]);
    assert!(rig.v.mission.is_empty());
}

#[test]
fn our_own_frames_echoed_back_are_ignored() {
    let mut rig = Rig::new();
    let mut own = FrameWriter::new(SYSID, 1);
    let mut buf = [0u8; MAX_TX_FRAME_LEN];
    let payload = command_long_payload(CMD_NAV_LAND, NAN7);
    let n = own
        .encode_raw(mav::COMMAND_LONG_DATA::ID, mav::COMMAND_LONG_DATA::EXTRA_CRC, &payload, &mut buf)
        .unwrap();
    assert!(rig.bytes(Link::Api, &buf[..n]).acks(Link::Api).is_empty());
}

#[test]
fn v1_frames_are_answered_in_v2() {
    let mut rig = Rig::new();
    let payload = command_long_payload(CMD_NAV_LAND, NAN7);
    let mut f = std::vec![0xFE, payload.len() as u8, 0, 245, 190, 76];
    f.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&f[1..], mav::COMMAND_LONG_DATA::EXTRA_CRC);
    f.extend_from_slice(&crc.to_le_bytes());
    let out = rig.bytes(Link::Api, &f);
    assert_eq!(out.acks(Link::Api), [(CMD_NAV_LAND, 0, 245, 190)]);
    assert!(out.on(Link::Api).all(|f| f.version == mavlink::MavlinkVersion::V2));
}

/// Message ids the endpoint handles, for CRC-valid fuzz frames (noise alone rarely passes
/// the CRC, so it would never reach the handlers).
const HANDLED_IDS: [u32; 19] = [0, 4, 20, 21, 23, 39, 40, 41, 42, 43, 44, 45, 47, 51, 73, 75, 76, 84, 86];

proptest! {
    #[test]
    fn random_bytes_never_panic_and_the_endpoint_keeps_answering(
        chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..300), 1..8),
    ) {
        let mut rig = Rig::new();
        for c in &chunks {
            rig.bytes(Link::Api, c);
            rig.now_us += 10_000;
        }
        // Whatever state the noise left, a frame after a full frame's worth of padding gets its
        // answer (the padding flushes any partial candidate at the head of the buffer).
        let mut tail = std::vec![0u8; crate::frame::MAX_RX_FRAME_LEN];
        tail.extend(command_long(&mut rig, CMD_NAV_LAND, NAN7));
        let out = rig.bytes(Link::Api, &tail);
        prop_assert_eq!(out.acks(Link::Api), std::vec![(CMD_NAV_LAND, 0, 245, 190)]);
    }

    #[test]
    fn crc_valid_frames_with_random_payloads_never_panic(
        frames in proptest::collection::vec(
            (
                proptest::sample::select(&HANDLED_IDS[..]),
                // Mostly 0 and 1 bytes, so that targets (0 = broadcast, 1 = us), small enums
                // and small counts are common and the frames get past the checks.
                proptest::collection::vec(prop_oneof![Just(0u8), Just(SYSID), any::<u8>()], 0..64),
            ),
            1..40,
        ),
    ) {
        let mut rig = Rig::new();
        for (id, payload) in frames {
            use mavlink::Message;
            let f = rig.raw(id, MavMessage::extra_crc(id), &payload);
            rig.bytes(Link::Api, &f);
            rig.now_us += 50_000;
        }
        rig.run_for(2_000_000);
        let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
        let out = rig.bytes(Link::Api, &cmd);
        prop_assert_eq!(out.acks(Link::Api).len(), 1);
    }
}

#[test]
fn with_signing_only_correctly_signed_new_frames_run_and_replies_are_signed() {
    use crate::signing::{SecretKey, Signing, Verdict};
    let key = SecretKey([0x5A; 32]);
    let t0 = 380_000_000 * crate::signing::TICKS_PER_S;
    let mut rig = Rig::new();
    rig.ep.set_signing(Some(key.clone()), t0, None);
    let mut gcs_sig = Signing::new(key.clone(), t0);
    let mut sign = |frame: &[u8]| {
        let mut out = [0u8; crate::frame::MAX_RX_FRAME_LEN];
        let n = crate::frame::sign_frame(frame, &mut gcs_sig, 0, &mut out).unwrap();
        out[..n].to_vec()
    };
    // Unsigned: refused and counted.
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    assert!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs).is_empty());
    assert_eq!(rig.ep.stats(Link::Gcs).rx_unsigned, 1);
    // Signed: accepted, and the reply is signed with the same key.
    let signed = sign(&cmd);
    let out = rig.bytes(Link::Gcs, &signed);
    assert_eq!(out.acks(Link::Gcs), [(CMD_NAV_LAND, 0, 245, 190)]);
    let mut verifier = Signing::new(key.clone(), t0);
    for f in out.on(Link::Gcs) {
        let (h, p, crc, t) = f.signed_parts();
        assert_eq!(verifier.verify(h, p, crc, t), Verdict::Ok);
    }
    // Replayed: refused. Forged (another key): refused.
    assert!(rig.bytes(Link::Gcs, &signed).acks(Link::Gcs).is_empty());
    assert_eq!(rig.ep.stats(Link::Gcs).rx_replay, 1);
    let mut forger = Signing::new(SecretKey([1; 32]), t0 + 10);
    let mut out = [0u8; crate::frame::MAX_RX_FRAME_LEN];
    let n = crate::frame::sign_frame(&cmd, &mut forger, 0, &mut out).unwrap();
    assert!(rig.bytes(Link::Gcs, &out[..n]).acks(Link::Gcs).is_empty());
    assert_eq!(rig.ep.stats(Link::Gcs).rx_bad_signature, 1);
    assert_eq!(rig.ep.signing_refused(), 3);
    // The refusals are reported (at most once a second), naming the newest one's reason, and
    // counted per reason in telemetry at 1 Hz.
    let out = rig.run_for(1_100_000);
    let texts = received!(out, Link::Gcs, STATUSTEXT);
    assert_eq!(texts.len(), 1);
    assert_eq!(texts[0].text.to_str().unwrap(), "Signing: 3 refused, bad signature 1");
    let counters = received!(out, Link::Gcs, NAMED_VALUE_INT);
    let value = |name: &str| {
        let v: Vec<i32> =
            counters.iter().filter(|c| c.name.to_str().unwrap() == name).map(|c| c.value).collect();
        assert!(v.len() == 1 || v.len() == 2, "{name} at 1 Hz over 1.1 s: {v:?}");
        *v.last().unwrap()
    };
    assert_eq!((value("SIGN_REJ_U"), value("SIGN_REJ_S"), value("SIGN_REJ_R")), (1, 1, 1));
    // A trusted link takes unsigned frames.
    rig.ep.set_signing(Some(key), t0, Some(Link::Api));
    assert_eq!(rig.bytes(Link::Api, &cmd).acks(Link::Api).len(), 1);
}

#[test]
fn setup_signing_is_taken_disarmed_and_then_only_over_a_signed_link() {
    use crate::signing::{SecretKey, Signing};
    let mut rig = Rig::new();
    let setup = |rig: &mut Rig, key: [u8; 32], ts: u64| {
        let mut p = ts.to_le_bytes().to_vec();
        p.extend_from_slice(&[SYSID, COMP_ID]);
        p.extend_from_slice(&key);
        rig.raw(mav::SETUP_SIGNING_DATA::ID, mav::SETUP_SIGNING_DATA::EXTRA_CRC, &p)
    };
    let t0 = 380_000_000 * crate::signing::TICKS_PER_S;
    // Signing off: taken; now unsigned commands are refused.
    let f = setup(&mut rig, [9; 32], t0);
    rig.bytes(Link::Gcs, &f);
    let cmd = command_long(&mut rig, CMD_NAV_LAND, NAN7);
    assert!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs).is_empty());
    // An unsigned SETUP_SIGNING cannot replace or remove the key.
    let off = setup(&mut rig, [0; 32], 0);
    rig.bytes(Link::Gcs, &off);
    assert!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs).is_empty());
    // Signed with the key: turns it off.
    let mut gcs = Signing::new(SecretKey([9; 32]), t0 + 1);
    let mut out = [0u8; crate::frame::MAX_RX_FRAME_LEN];
    let n = crate::frame::sign_frame(&off, &mut gcs, 0, &mut out).unwrap();
    rig.bytes(Link::Gcs, &out[..n]);
    assert_eq!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs).len(), 1);
    // Armed: refused.
    rig.v.status.armed = true;
    let f = setup(&mut rig, [9; 32], t0);
    let texts = received!(rig.bytes(Link::Gcs, &f), Link::Gcs, STATUSTEXT);
    assert!(texts.iter().any(|t| t.text.to_str().unwrap().contains("armed")));
    assert_eq!(rig.bytes(Link::Gcs, &cmd).acks(Link::Gcs).len(), 1);
}
