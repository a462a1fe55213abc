//! The mission service (MISSION_ITEM_INT only), as MAVSDK and QGC run it.
//!
//! Upload: MISSION_COUNT → the endpoint requests each item with MISSION_REQUEST_INT (re-requesting
//! after [`MISSION_RETRY_US`], giving up after [`MISSION_MAX_RETRIES`]) → each item is checked
//! (here, then by the vehicle) → after the last one the whole list goes to
//! [`Vehicle::mission_accept`] → MISSION_ACK. Any refusal ends the transfer with the matching
//! MISSION_ACK error and the old mission stays. Download, clear and set-current are stateless.
//! Mission types MISSION, FENCE and RALLY ([`crate::fence`]) run the same transfer; a fence or
//! rally list is checked as a whole after its last item ([`Vehicle::plan_accept`]), and every
//! refusal of one is also a STATUSTEXT naming the item and the reason.

// MAVSDK 4.1, QGC and pymavlink still use PING, MISSION_SET_CURRENT, BODY_NED and the *_INT
// frames, which the dialect marks deprecated; a vehicle must keep answering them.
#![allow(deprecated)]

use crate::endpoint::{Endpoint, Link, Peer, bump};
use crate::fence::{self, PlanKind};
use crate::geo::check_lat_lon;
use crate::streams;
use crate::vehicle::{
    AltRef, ItemError, MissionCommand, MissionError, MissionFrame, MissionItem, MissionRefusal, Severity,
    StatusText, Vehicle,
};
use crate::wire::{
    self, MISSION_TYPE_ALL, MISSION_TYPE_FENCE, MISSION_TYPE_MISSION, MISSION_TYPE_RALLY, RawMissionItem,
};
use crate::{MISSION_CAPACITY, MISSION_MAX_RETRIES, MISSION_RETRY_US};
use mavlink::MessageData;
use mavlink::dialects::common::{self as mav, MavCmd, MavFrame, MavMessage, MavMissionResult};
use plumb_hal::Instant;

/// An upload in progress.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Upload {
    link: Link,
    peer: Peer,
    count: u16,
    next: u16,
    last_request: Instant,
    retries: u8,
    /// `None`: the mission; else a fence or rally list.
    kind: Option<PlanKind>,
}

/// The plan of a `mission_type`: `Ok(None)` the mission, `Err` a type not served.
fn plan_of(mission_type: u8) -> Result<Option<PlanKind>, ()> {
    match mission_type {
        MISSION_TYPE_MISSION => Ok(None),
        MISSION_TYPE_FENCE => Ok(Some(PlanKind::Fence)),
        MISSION_TYPE_RALLY => Ok(Some(PlanKind::Rally)),
        _ => Err(()),
    }
}

fn type_of(kind: Option<PlanKind>) -> u8 {
    match kind {
        None => MISSION_TYPE_MISSION,
        Some(PlanKind::Fence) => MISSION_TYPE_FENCE,
        Some(PlanKind::Rally) => MISSION_TYPE_RALLY,
    }
}

/// Clear a fence or rally list; a vehicle without that storage has nothing to clear.
fn clear_plan(vehicle: &mut impl Vehicle, kind: PlanKind) -> Result<(), MissionError> {
    match vehicle.plan_accept(kind, &[]) {
        Err(MissionError::Unsupported) => Ok(()),
        r => r,
    }
}

fn convert_error_reason(e: MissionError) -> &'static str {
    match e {
        MissionError::Unsupported => "unsupported command",
        MissionError::UnsupportedFrame => "unsupported frame",
        MissionError::InvalidX | MissionError::InvalidY => "coordinate not on Earth",
        MissionError::InvalidZ => "altitude not finite",
        _ => "refused",
    }
}

fn result_of(e: MissionError) -> MavMissionResult {
    use MavMissionResult as R;
    match e {
        MissionError::Error => R::MAV_MISSION_ERROR,
        MissionError::UnsupportedFrame => R::MAV_MISSION_UNSUPPORTED_FRAME,
        MissionError::Unsupported => R::MAV_MISSION_UNSUPPORTED,
        MissionError::NoSpace => R::MAV_MISSION_NO_SPACE,
        MissionError::Invalid => R::MAV_MISSION_INVALID,
        MissionError::InvalidParam(1) => R::MAV_MISSION_INVALID_PARAM1,
        MissionError::InvalidParam(2) => R::MAV_MISSION_INVALID_PARAM2,
        MissionError::InvalidParam(3) => R::MAV_MISSION_INVALID_PARAM3,
        MissionError::InvalidParam(4) => R::MAV_MISSION_INVALID_PARAM4,
        MissionError::InvalidParam(_) => R::MAV_MISSION_INVALID,
        MissionError::InvalidX => R::MAV_MISSION_INVALID_PARAM5_X,
        MissionError::InvalidY => R::MAV_MISSION_INVALID_PARAM6_Y,
        MissionError::InvalidZ => R::MAV_MISSION_INVALID_PARAM7,
        MissionError::InvalidSequence => R::MAV_MISSION_INVALID_SEQUENCE,
        MissionError::Denied => R::MAV_MISSION_DENIED,
        MissionError::Item(e) => item_result(e),
    }
}

/// The MAV_MISSION_RESULT of the field a navigator refusal is about.
fn item_result(e: ItemError) -> MavMissionResult {
    use MavMissionResult as R;
    match e {
        ItemError::Time | ItemError::JumpTarget | ItemError::Servo | ItemError::Actuator => {
            R::MAV_MISSION_INVALID_PARAM1
        }
        ItemError::AcceptRadius | ItemError::Speed | ItemError::JumpRepeat | ItemError::Pwm => {
            R::MAV_MISSION_INVALID_PARAM2
        }
        ItemError::Yaw => R::MAV_MISSION_INVALID_PARAM4,
        ItemError::North => R::MAV_MISSION_INVALID_PARAM5_X,
        ItemError::East => R::MAV_MISSION_INVALID_PARAM6_Y,
        ItemError::Altitude => R::MAV_MISSION_INVALID_PARAM7,
        ItemError::NoSpace | ItemError::TooManyJumps => R::MAV_MISSION_NO_SPACE,
        ItemError::Sequence => R::MAV_MISSION_INVALID_SEQUENCE,
    }
}

/// The MISSION_ACK `type` of an error (public for the tools that load missions from files).
pub fn mission_result_code(e: MissionError) -> u8 {
    result_of(e) as u8
}

/// Every check an uploaded item passes before it is stored: the endpoint's structural checks,
/// then the vehicle's. One function for a MAVLink upload and for a mission loaded from a file
/// ([`crate::Autopilot::load_mission`]), so both refuse the same items for the same reasons.
pub(crate) fn check_item(
    raw: &RawMissionItem,
    vehicle: &impl Vehicle,
) -> Result<MissionItem, MissionRefusal> {
    convert(raw)
        .and_then(|item| vehicle.mission_check_item(raw.seq, &item).map(|()| item))
        .map_err(|error| MissionRefusal { seq: raw.seq, command: raw.command, error })
}

fn result(r: Result<(), MissionError>) -> MavMissionResult {
    r.map_or_else(result_of, |()| MavMissionResult::MAV_MISSION_ACCEPTED)
}

/// Structural checks of an uploaded item: supported command and frame, a global frame and
/// valid coordinates for items with a position. Semantics are the vehicle's.
fn convert(raw: &RawMissionItem) -> Result<MissionItem, MissionError> {
    let command = MissionCommand::from_id(raw.command).ok_or(MissionError::Unsupported)?;
    let frame = MissionFrame::from_id(raw.frame).ok_or(MissionError::UnsupportedFrame)?;
    if command.has_position() {
        if frame.alt_ref() == AltRef::None {
            return Err(MissionError::UnsupportedFrame);
        }
        check_lat_lon(raw.x, raw.y)?;
        if !raw.z.is_finite() {
            return Err(MissionError::InvalidZ);
        }
    }
    Ok(MissionItem {
        command,
        frame,
        params: raw.params,
        lat_e7: raw.x,
        lon_e7: raw.y,
        alt_m: raw.z,
        autocontinue: raw.autocontinue != 0,
    })
}

fn mav_cmd(c: MissionCommand) -> MavCmd {
    match c {
        MissionCommand::Waypoint => MavCmd::MAV_CMD_NAV_WAYPOINT,
        MissionCommand::LoiterTime => MavCmd::MAV_CMD_NAV_LOITER_TIME,
        MissionCommand::ReturnToLaunch => MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        MissionCommand::Land => MavCmd::MAV_CMD_NAV_LAND,
        MissionCommand::Takeoff => MavCmd::MAV_CMD_NAV_TAKEOFF,
        MissionCommand::Delay => MavCmd::MAV_CMD_NAV_DELAY,
        MissionCommand::ChangeSpeed => MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        MissionCommand::Jump => MavCmd::MAV_CMD_DO_JUMP,
        MissionCommand::SetServo => MavCmd::MAV_CMD_DO_SET_SERVO,
        MissionCommand::SetActuator => MavCmd::MAV_CMD_DO_SET_ACTUATOR,
        MissionCommand::LandStart => MavCmd::MAV_CMD_DO_LAND_START,
        MissionCommand::DigicamControl => MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
        MissionCommand::CamTriggerDistance => MavCmd::MAV_CMD_DO_SET_CAM_TRIGG_DIST,
        MissionCommand::ImageStartCapture => MavCmd::MAV_CMD_IMAGE_START_CAPTURE,
        MissionCommand::ImageStopCapture => MavCmd::MAV_CMD_IMAGE_STOP_CAPTURE,
    }
}

fn mav_frame(f: MissionFrame) -> MavFrame {
    match f {
        MissionFrame::Global => MavFrame::MAV_FRAME_GLOBAL,
        MissionFrame::Mission => MavFrame::MAV_FRAME_MISSION,
        MissionFrame::GlobalRelativeAlt => MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MissionFrame::GlobalInt => MavFrame::MAV_FRAME_GLOBAL_INT,
        MissionFrame::GlobalRelativeAltInt => MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        MissionFrame::GlobalTerrainAlt => MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT,
        MissionFrame::GlobalTerrainAltInt => MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
}

/// MISSION_ITEM_INT for a download.
fn item_msg(item: &MissionItem, seq: u16, current: bool, to: Peer) -> MavMessage {
    let [param1, param2, param3, param4] = item.params;
    MavMessage::MISSION_ITEM_INT(mav::MISSION_ITEM_INT_DATA {
        param1,
        param2,
        param3,
        param4,
        x: item.lat_e7,
        y: item.lon_e7,
        z: item.alt_m,
        seq,
        command: mav_cmd(item.command),
        target_system: to.system_id,
        target_component: to.component_id,
        frame: mav_frame(item.frame),
        current: u8::from(current),
        autocontinue: u8::from(item.autocontinue),
    })
}

impl Endpoint {
    fn mission_ack(&mut self, link: Link, to: Peer, r: MavMissionResult, mission_type: u8) {
        let ack = wire::mission_ack(to.system_id, to.component_id, r as u8, mission_type);
        self.link_mut(link).push_raw(mav::MISSION_ACK_DATA::ID, mav::MISSION_ACK_DATA::EXTRA_CRC, &ack);
    }

    fn request_next_item(&mut self, now: Instant) {
        let Some(u) = &mut self.upload else { return };
        u.last_request = now;
        let (link, u) = (u.link, *u);
        // Raw: the dialect's struct has no `mission_type`, which a fence upload needs.
        let req = wire::mission_request_int(u.next, u.peer.system_id, u.peer.component_id, type_of(u.kind));
        let (id, crc) = (mav::MISSION_REQUEST_INT_DATA::ID, mav::MISSION_REQUEST_INT_DATA::EXTRA_CRC);
        self.link_mut(link).push_raw(id, crc, &req);
    }

    /// End the upload with an error ACK; the accepted mission (fence, rally) is untouched.
    fn abort_upload(&mut self, e: MissionError) {
        if let Some(u) = self.upload.take() {
            self.staging.clear();
            self.plan_staging.clear();
            self.mission_ack(u.link, u.peer, result_of(e), type_of(u.kind));
        }
    }

    /// End the upload refusing one item: a STATUSTEXT naming it and why, then the error ACK
    /// (issue 12: an ACK code alone does not say which item or why).
    fn refuse_item(&mut self, r: &MissionRefusal) {
        if let Some(u) = self.upload {
            self.queue(u.link, &streams::status_text(&r.text()));
        }
        self.abort_upload(r.error);
    }

    /// True if `src` on `link` owns the upload in progress.
    fn is_uploader(&self, link: Link, src: Peer) -> bool {
        self.upload.is_some_and(|u| u.link == link && u.peer == src)
    }

    pub(crate) fn on_mission_count(
        &mut self,
        link: Link,
        src: Peer,
        m: &mav::MISSION_COUNT_DATA,
        mission_type: u8,
        now: Instant,
        vehicle: &mut impl Vehicle,
    ) {
        if !self.for_us(m.target_system, m.target_component) {
            return self.count_ignored(link);
        }
        let kind = match plan_of(mission_type) {
            Ok(Some(_)) if !vehicle.plans_supported() => Err(()),
            k => k,
        };
        let Ok(kind) = kind else {
            return self.mission_ack(link, src, MavMissionResult::MAV_MISSION_UNSUPPORTED, mission_type);
        };
        if self.upload.is_some() && !self.is_uploader(link, src) {
            // Another peer is uploading; it times out if it went away.
            return self.mission_ack(link, src, MavMissionResult::MAV_MISSION_DENIED, mission_type);
        }
        // A repeated MISSION_COUNT (our first request was lost) restarts the transfer.
        self.upload = None;
        self.staging.clear();
        self.plan_staging.clear();
        if usize::from(m.count) > kind.map_or(MISSION_CAPACITY, PlanKind::capacity) {
            if let Some(k) = kind {
                self.queue_text_all(&fence::refusal_text(k, m.count, "too many items"));
            }
            return self.mission_ack(link, src, MavMissionResult::MAV_MISSION_NO_SPACE, mission_type);
        }
        if m.count == 0 {
            let r = match kind {
                None => vehicle.mission_accept(&[]),
                Some(k) => vehicle.plan_accept(k, &[]),
            };
            return self.mission_ack(link, src, result(r), mission_type);
        }
        self.upload =
            Some(Upload { link, peer: src, count: m.count, next: 0, last_request: now, retries: 0, kind });
        self.request_next_item(now);
    }

    pub(crate) fn on_mission_item(
        &mut self,
        link: Link,
        src: Peer,
        raw: &RawMissionItem,
        now: Instant,
        vehicle: &mut impl Vehicle,
    ) {
        let Some(mut u) = self.upload.filter(|_| self.is_uploader(link, src)) else {
            return bump(&mut self.link_mut(link).stats.unhandled);
        };
        if raw.mission_type != type_of(u.kind) {
            return self.count_ignored(link);
        }
        if raw.seq != u.next {
            // An old item is a duplicate (ignore it); a newer one means ours got lost: ask again,
            // but at most once per MISSION_RETRY_US and as one of the MISSION_MAX_RETRIES (issue
            // 11: an uploader answering the wrong item got 1,601 requests in 4 s, and the upload
            // never timed out). PX4 also re-requests on its retry timer only.
            if raw.seq > u.next {
                self.run_mission_timeouts(now);
            }
            return;
        }
        if let Some(kind) = u.kind {
            let r = fence::convert(raw.command, raw.frame, raw.params, raw.x, raw.y, raw.z, kind);
            match r.map(|item| self.plan_staging.push(item)) {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return self.abort_upload(MissionError::NoSpace),
                Err(e) => {
                    self.queue_text_all(&fence::refusal_text(kind, raw.seq, convert_error_reason(e)));
                    return self.abort_upload(e);
                }
            }
        } else {
            let item = match check_item(raw, vehicle) {
                Ok(item) => item,
                Err(r) => return self.refuse_item(&r),
            };
            if self.staging.push(item).is_err() {
                let r = MissionRefusal { seq: raw.seq, command: raw.command, error: MissionError::NoSpace };
                return self.refuse_item(&r);
            }
        }
        u.next += 1;
        u.retries = 0;
        if u.next < u.count {
            self.upload = Some(u);
            return self.request_next_item(now);
        }
        self.upload = None;
        let r = match u.kind {
            None => vehicle.mission_accept(&self.staging),
            Some(k) => vehicle.plan_accept(k, &self.plan_staging),
        };
        self.staging.clear();
        self.plan_staging.clear();
        self.mission_ack(link, src, result(r), type_of(u.kind));
    }

    /// Re-request a lost item, or give up on a silent uploader.
    pub(crate) fn run_mission_timeouts(&mut self, now: Instant) {
        let Some(mut u) = self.upload else { return };
        if now.micros_since(u.last_request) < MISSION_RETRY_US {
            return;
        }
        if u.retries >= MISSION_MAX_RETRIES {
            // No ACK: a late one could be taken as the answer to the peer's next upload.
            self.upload = None;
            self.staging.clear();
            self.plan_staging.clear();
            let text = StatusText::new(Severity::Warning, "Mission upload timed out");
            return self.queue(u.link, &streams::status_text(&text));
        }
        u.retries += 1;
        self.upload = Some(u);
        self.request_next_item(now);
    }

    pub(crate) fn on_mission_request_list(
        &mut self,
        link: Link,
        src: Peer,
        m: &mav::MISSION_REQUEST_LIST_DATA,
        mission_type: u8,
        vehicle: &impl Vehicle,
    ) {
        if !self.for_us(m.target_system, m.target_component) {
            return self.count_ignored(link);
        }
        let count = match plan_of(mission_type) {
            Ok(None) => vehicle.mission_count(),
            Ok(Some(k)) => vehicle.plan_count(k),
            Err(()) => 0,
        };
        let reply = wire::mission_count(count, src.system_id, src.component_id, mission_type);
        self.link_mut(link).push_raw(mav::MISSION_COUNT_DATA::ID, mav::MISSION_COUNT_DATA::EXTRA_CRC, &reply);
    }

    pub(crate) fn on_mission_request_int(
        &mut self,
        link: Link,
        src: Peer,
        m: &mav::MISSION_REQUEST_INT_DATA,
        mission_type: u8,
        vehicle: &impl Vehicle,
    ) {
        if !self.for_us(m.target_system, m.target_component) {
            return self.count_ignored(link);
        }
        if let Ok(Some(k)) = plan_of(mission_type) {
            return match vehicle.plan_item(k, m.seq) {
                Some(item) => {
                    let raw = RawMissionItem {
                        params: item.params,
                        x: item.lat_e7,
                        y: item.lon_e7,
                        z: item.alt_m,
                        seq: m.seq,
                        command: item.command.id(),
                        target_system: src.system_id,
                        target_component: src.component_id,
                        frame: item.frame.id(),
                        autocontinue: 0,
                        mission_type,
                    };
                    let (id, crc) = (mav::MISSION_ITEM_INT_DATA::ID, mav::MISSION_ITEM_INT_DATA::EXTRA_CRC);
                    self.link_mut(link).push_raw(id, crc, &wire::mission_item_int_payload(&raw, 0));
                }
                None => {
                    self.mission_ack(link, src, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, mission_type)
                }
            };
        }
        let item = (mission_type == MISSION_TYPE_MISSION).then(|| vehicle.mission_item(m.seq)).flatten();
        match item {
            Some(item) => {
                let current = vehicle.telemetry().mission_current == m.seq;
                self.queue(link, &item_msg(&item, m.seq, current, src));
            }
            None => self.mission_ack(link, src, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, mission_type),
        }
    }

    /// Legacy MISSION_REQUEST: UNSUPPORTED (MAVSDK and QGC then use the INT variant).
    pub(crate) fn on_mission_request_legacy(
        &mut self,
        link: Link,
        src: Peer,
        m: &mav::MISSION_REQUEST_DATA,
        mission_type: u8,
    ) {
        if !self.for_us(m.target_system, m.target_component) {
            return self.count_ignored(link);
        }
        self.mission_ack(link, src, MavMissionResult::MAV_MISSION_UNSUPPORTED, mission_type);
    }

    /// Legacy MISSION_ITEM during an upload: end it as UNSUPPORTED.
    pub(crate) fn on_mission_item_legacy(
        &mut self,
        link: Link,
        src: Peer,
        target_system: u8,
        target_component: u8,
    ) {
        if self.for_us(target_system, target_component) && self.is_uploader(link, src) {
            self.abort_upload(MissionError::Unsupported);
        } else {
            self.count_ignored(link);
        }
    }

    /// MISSION_ACK from the ground: the end of a download (nothing to do), or the uploader
    /// cancelling.
    pub(crate) fn on_mission_ack(&mut self, link: Link, src: Peer, m: &mav::MISSION_ACK_DATA) {
        if self.for_us(m.target_system, m.target_component)
            && self.is_uploader(link, src)
            && m.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED
        {
            self.upload = None;
            self.staging.clear();
            self.plan_staging.clear();
        }
    }

    pub(crate) fn on_mission_clear_all(
        &mut self,
        link: Link,
        src: Peer,
        m: &mav::MISSION_CLEAR_ALL_DATA,
        mission_type: u8,
        vehicle: &mut impl Vehicle,
    ) {
        if !self.for_us(m.target_system, m.target_component) {
            return self.count_ignored(link);
        }
        // Issue 11.6: any system id could clear the mission. Once a ground station has sent a
        // HEARTBEAT on this link, only its system may (another GCS that takes over is heard
        // by its own heartbeat first).
        if let Some((gcs, _)) = self.peer(link)
            && gcs.system_id != src.system_id
        {
            return self.mission_ack(link, src, MavMissionResult::MAV_MISSION_DENIED, mission_type);
        }
        let upload_type = self.upload.map(|u| type_of(u.kind));
        if self.is_uploader(link, src)
            && (mission_type == MISSION_TYPE_ALL || upload_type == Some(mission_type))
        {
            self.upload = None;
            self.staging.clear();
            self.plan_staging.clear();
        }
        let r = match mission_type {
            MISSION_TYPE_FENCE => clear_plan(vehicle, PlanKind::Fence),
            MISSION_TYPE_RALLY => clear_plan(vehicle, PlanKind::Rally),
            MISSION_TYPE_ALL => clear_plan(vehicle, PlanKind::Fence)
                .and_then(|()| clear_plan(vehicle, PlanKind::Rally))
                .and_then(|()| vehicle.mission_clear()),
            MISSION_TYPE_MISSION => vehicle.mission_clear(),
            _ => Err(MissionError::Unsupported),
        };
        let r = result(r);
        self.mission_ack(link, src, r, mission_type);
    }

    /// MISSION_SET_CURRENT: answered by MISSION_CURRENT (MAVSDK waits for the new seq), sent on
    /// every link at once (it is the on-change send too).
    pub(crate) fn on_mission_set_current(
        &mut self,
        link: Link,
        m: &mav::MISSION_SET_CURRENT_DATA,
        now: Instant,
        vehicle: &mut impl Vehicle,
    ) {
        if !self.for_us(m.target_system, m.target_component) {
            return self.count_ignored(link);
        }
        if vehicle.mission_set_current(m.seq).is_err() {
            let text = StatusText::new(Severity::Warning, "Mission: cannot set current item");
            self.queue_text_all(&text);
        }
        let t = vehicle.telemetry();
        self.send_mission_current(
            now,
            (t.mission_current, vehicle.mission_count(), t.mission_state),
            &vehicle.status(),
        );
    }
}
