//! Mission files: QGroundControl `.plan` (JSON) and the plain-text `QGC WPL 110`, turned into
//! the MAVLink items an upload would carry ([`RawMissionItem`]), so that `--mission` and
//! `plumb-sitl mission check` go through the same checks as a MAVLink upload
//! ([`plumb_mavlink::Autopilot::load_mission`]).
//!
//! * `.plan` (QGC's documented format, `fileType: "Plan"`): `mission.items` are `SimpleItem`s
//!   (`command`, `frame`, `params[7]`, `autoContinue`, `doJumpId`) and `ComplexItem`s; a
//!   survey or corridor scan is flown as the items QGC pre-computed into its
//!   `TransectStyleComplexItem.Items` (QGC uploads exactly those). A DO_JUMP's param1 is the
//!   target's `doJumpId`, mapped to the target's index here, as QGC does before an upload.
//!   `geoFence` polygons and circles become FENCE_POLYGON_VERTEX_* / FENCE_CIRCLE_* items
//!   and `rallyPoints` NAV_RALLY_POINT items (mission types 1 and 2).
//! * `QGC WPL 110`: one item a line, `INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z
//!   AUTOCONTINUE`, X = latitude and Y = longitude (as pymavlink's `mavwp` and Mission Planner
//!   read it). A first line that is a NAV_WAYPOINT in MAV_FRAME_GLOBAL at index 0 is the home
//!   ArduPilot keeps as item 0: it is skipped (the vehicle's home is its own), and DO_JUMP
//!   targets are shifted by one.

use std::fmt::Write as _;

use plumb_firmware::Params;
use plumb_firmware::nav::{MissionItem, NavConfig};
use plumb_mavlink::fence::PlanKind;
use plumb_mavlink::fence::convert as convert_plan_item;
use plumb_mavlink::{Autopilot, Home, MissionCommand, MissionRefusal, RawMissionItem, mission_result_code};
use serde_json::Value;

/// MAV_CMD_NAV_WAYPOINT.
const CMD_WAYPOINT: u16 = 16;
/// MAV_CMD_DO_JUMP.
const CMD_DO_JUMP: u16 = 177;
/// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION.
const CMD_FENCE_POLYGON_INCLUSION: u16 = 5001;
const CMD_FENCE_POLYGON_EXCLUSION: u16 = 5002;
/// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION.
const CMD_FENCE_CIRCLE_INCLUSION: u16 = 5003;
const CMD_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
/// MAV_CMD_NAV_RALLY_POINT.
const CMD_RALLY_POINT: u16 = 5100;
/// MAV_FRAME_GLOBAL (AMSL) and MAV_FRAME_GLOBAL_RELATIVE_ALT.
const FRAME_GLOBAL: u8 = 0;
const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;
/// MAV_MISSION_TYPE_FENCE, _RALLY.
const MISSION_TYPE_FENCE: u8 = 1;
const MISSION_TYPE_RALLY: u8 = 2;

/// The formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// QGroundControl `.plan` (JSON).
    Plan,
    /// `QGC WPL 110` text.
    Wpl110,
}

/// A mission file as MAVLink items.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MissionFile {
    /// The mission (type 0), `seq` from 0.
    pub mission: Vec<RawMissionItem>,
    /// The geofence (type 1).
    pub fence: Vec<RawMissionItem>,
    /// The rally points (type 2).
    pub rally: Vec<RawMissionItem>,
    /// The home the file carries (`plannedHomePosition`, or a WPL's item 0): lat, lon \[deg\],
    /// alt \[m AMSL\]. Only reported: the vehicle flies about its own home.
    pub file_home: Option<(f64, f64, f64)>,
}

/// Read `text` as a `.plan` (it starts with `{`) or a WPL 110 file.
pub fn parse(text: &str) -> Result<(Format, MissionFile), String> {
    let t = text.trim_start_matches('\u{feff}').trim_start();
    if t.starts_with('{') {
        parse_plan(t).map(|m| (Format::Plan, m))
    } else if t.starts_with("QGC WPL") {
        parse_wpl(t).map(|m| (Format::Wpl110, m))
    } else {
        Err("not a mission file: expected a QGroundControl .plan (JSON) or a 'QGC WPL 110' file".into())
    }
}

/// Whether a frame carries latitude/longitude in x/y.
fn frame_is_global(frame: u8) -> bool {
    matches!(frame, 0 | 3 | 5 | 6 | 10 | 11)
}

/// One item from its 7 parameters (NaN for a missing/null one), as MISSION_ITEM_INT carries it.
fn raw_item(command: u16, frame: u8, p: [f64; 7], autocontinue: bool, mission_type: u8) -> RawMissionItem {
    let (x, y) = if frame_is_global(frame) {
        (deg_e7(p[4]), deg_e7(p[5]))
    } else {
        (int_param(p[4]), int_param(p[5]))
    };
    RawMissionItem {
        params: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
        x,
        y,
        z: p[6] as f32,
        command,
        frame,
        autocontinue: u8::from(autocontinue),
        mission_type,
        ..RawMissionItem::default()
    }
}

/// Degrees to degE7; a missing (NaN) coordinate is 0, as QGC sends it. A value off the
/// Earth saturates, and the vehicle's check refuses it.
fn deg_e7(deg: f64) -> i32 {
    if deg.is_nan() { 0 } else { (deg * 1e7).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32 }
}

fn int_param(v: f64) -> i32 {
    if v.is_nan() { 0 } else { v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32 }
}

fn num(v: &Value) -> Result<f64, String> {
    match v {
        Value::Null => Ok(f64::NAN),
        Value::Number(n) => n.as_f64().ok_or_else(|| format!("{n}: not a number")),
        other => Err(format!("{other}: expected a number or null")),
    }
}

fn field<'a>(v: &'a Value, key: &str, what: &str) -> Result<&'a Value, String> {
    v.get(key).ok_or_else(|| format!("{what}: no \"{key}\""))
}

fn array<'a>(v: &'a Value, what: &str) -> Result<&'a Vec<Value>, String> {
    v.as_array().ok_or_else(|| format!("{what}: expected an array"))
}

/// A `[lat, lon]` or `[lat, lon, alt]` point.
fn point(v: &Value, what: &str) -> Result<Vec<f64>, String> {
    let a = array(v, what)?;
    if !(2..=3).contains(&a.len()) {
        return Err(format!("{what}: expected [lat, lon] or [lat, lon, alt]"));
    }
    a.iter().map(num).collect::<Result<_, _>>().map_err(|e| format!("{what}: {e}"))
}

/// A SimpleItem: the raw item and its `doJumpId`.
fn simple_item(v: &Value, what: &str) -> Result<(RawMissionItem, Option<u64>), String> {
    let command = field(v, "command", what)?
        .as_u64()
        .and_then(|c| u16::try_from(c).ok())
        .ok_or_else(|| format!("{what}: \"command\" is not a MAV_CMD number"))?;
    let frame = field(v, "frame", what)?
        .as_u64()
        .and_then(|f| u8::try_from(f).ok())
        .ok_or_else(|| format!("{what}: \"frame\" is not a MAV_FRAME number"))?;
    let params = array(field(v, "params", what)?, what)?;
    if params.len() != 7 {
        return Err(format!("{what}: \"params\" has {} values, expected 7", params.len()));
    }
    let mut p = [f64::NAN; 7];
    for (slot, value) in p.iter_mut().zip(params) {
        *slot = num(value).map_err(|e| format!("{what}: params: {e}"))?;
    }
    let autocontinue = v.get("autoContinue").and_then(Value::as_bool).unwrap_or(true);
    Ok((raw_item(command, frame, p, autocontinue, 0), v.get("doJumpId").and_then(Value::as_u64)))
}

/// A QGroundControl `.plan`.
pub fn parse_plan(text: &str) -> Result<MissionFile, String> {
    let root: Value = serde_json::from_str(text).map_err(|e| format!(".plan: not valid JSON: {e}"))?;
    if root.get("fileType").and_then(Value::as_str) != Some("Plan") {
        return Err(".plan: \"fileType\" is not \"Plan\"".into());
    }
    let mission = field(&root, "mission", ".plan")?;
    let mut out = MissionFile::default();
    if let Some(h) = mission.get("plannedHomePosition") {
        let p = point(h, "mission.plannedHomePosition")?;
        out.file_home = Some((p[0], p[1], p.get(2).copied().unwrap_or(f64::NAN)));
    }
    // Flatten: simple items as they are, a transect-style complex item as its Items.
    let mut items: Vec<(RawMissionItem, Option<u64>)> = Vec::new();
    for (i, v) in array(field(mission, "items", "mission")?, "mission.items")?.iter().enumerate() {
        let what = format!("mission.items[{i}]");
        match v.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => items.push(simple_item(v, &what)?),
            Some("ComplexItem") => {
                let kind = v.get("complexItemType").and_then(Value::as_str).unwrap_or("?");
                let Some(sub) = v.get("TransectStyleComplexItem").and_then(|t| t.get("Items")) else {
                    return Err(format!(
                        "{what}: ComplexItem {kind:?} has no TransectStyleComplexItem.Items (QGC's \
                         pre-computed items) to fly; save it from QGroundControl 4 or later"
                    ));
                };
                for (j, s) in array(sub, &what)?.iter().enumerate() {
                    items.push(simple_item(s, &format!("{what} ({kind}) Items[{j}]"))?);
                }
            }
            other => return Err(format!("{what}: unknown item type {other:?}")),
        }
    }
    // DO_JUMP param1 is the target's doJumpId; an unknown one points past the end, so the
    // vehicle's check refuses it like any jump out of the mission.
    let index_of = |id: u64| items.iter().position(|(_, j)| *j == Some(id));
    let n = items.len();
    for (seq, (raw, _)) in items.iter().enumerate() {
        let mut raw = *raw;
        raw.seq = seq as u16;
        if raw.command == CMD_DO_JUMP {
            let target = f64::from(raw.params[0]);
            let id = (target.is_finite() && target >= 1.0 && target.fract() == 0.0).then_some(target as u64);
            raw.params[0] = id.and_then(index_of).unwrap_or(n) as f32;
        }
        out.mission.push(raw);
    }
    if let Some(fence) = root.get("geoFence") {
        out.fence = plan_fence(fence)?;
    }
    if let Some(rally) = root.get("rallyPoints") {
        let empty = Vec::new();
        let points = rally.get("points").map_or(Ok(&empty), |p| array(p, "rallyPoints.points"))?;
        for (i, p) in points.iter().enumerate() {
            let p = point(p, &format!("rallyPoints.points[{i}]"))?;
            let alt = p.get(2).copied().unwrap_or(0.0);
            let mut raw = raw_item(
                CMD_RALLY_POINT,
                FRAME_GLOBAL_RELATIVE_ALT,
                [0.0, 0.0, 0.0, 0.0, p[0], p[1], alt],
                true,
                MISSION_TYPE_RALLY,
            );
            raw.seq = i as u16;
            out.rally.push(raw);
        }
    }
    Ok(out)
}

/// `geoFence`: each polygon as its vertices (param1 = vertex count), each circle as one item
/// (param1 = radius), inclusion or exclusion; MAV_FRAME_GLOBAL, as QGC uploads them.
fn plan_fence(fence: &Value) -> Result<Vec<RawMissionItem>, String> {
    let mut out = Vec::new();
    let empty = Vec::new();
    let polygons = fence.get("polygons").map_or(Ok(&empty), |p| array(p, "geoFence.polygons"))?;
    for (i, poly) in polygons.iter().enumerate() {
        let what = format!("geoFence.polygons[{i}]");
        let inclusion = poly.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let vertices = array(field(poly, "polygon", &what)?, &what)?;
        if vertices.len() < 3 {
            return Err(format!("{what}: a polygon needs at least 3 vertices"));
        }
        let cmd = if inclusion { CMD_FENCE_POLYGON_INCLUSION } else { CMD_FENCE_POLYGON_EXCLUSION };
        for (j, v) in vertices.iter().enumerate() {
            let p = point(v, &format!("{what}.polygon[{j}]"))?;
            let count = vertices.len() as f64;
            out.push(raw_item(
                cmd,
                FRAME_GLOBAL,
                [count, 0.0, 0.0, 0.0, p[0], p[1], 0.0],
                true,
                MISSION_TYPE_FENCE,
            ));
        }
    }
    let circles = fence.get("circles").map_or(Ok(&empty), |c| array(c, "geoFence.circles"))?;
    for (i, c) in circles.iter().enumerate() {
        let what = format!("geoFence.circles[{i}]");
        let inclusion = c.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let circle = field(c, "circle", &what)?;
        let center = point(field(circle, "center", &what)?, &format!("{what}.circle.center"))?;
        let radius = num(field(circle, "radius", &what)?)?;
        let cmd = if inclusion { CMD_FENCE_CIRCLE_INCLUSION } else { CMD_FENCE_CIRCLE_EXCLUSION };
        out.push(raw_item(
            cmd,
            FRAME_GLOBAL,
            [radius, 0.0, 0.0, 0.0, center[0], center[1], 0.0],
            true,
            MISSION_TYPE_FENCE,
        ));
    }
    for (seq, raw) in out.iter_mut().enumerate() {
        raw.seq = seq as u16;
    }
    Ok(out)
}

/// A `QGC WPL 110` file.
pub fn parse_wpl(text: &str) -> Result<MissionFile, String> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    if header != "QGC WPL 110" {
        return Err(format!("WPL: first line {header:?}, expected \"QGC WPL 110\""));
    }
    let mut rows = Vec::new();
    for (n, line) in lines {
        let what = format!("line {}", n + 1);
        // Tab-separated; some writers use spaces, so any whitespace separates.
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 12 {
            return Err(format!(
                "{what}: {} fields, expected 12 (INDEX CURRENT FRAME COMMAND P1..P4 X Y Z AUTOCONTINUE)",
                f.len()
            ));
        }
        let int = |i: usize, name: &str| -> Result<u64, String> {
            f[i].parse::<u64>().map_err(|_| format!("{what}: {name} {:?} is not a whole number", f[i]))
        };
        let index = int(0, "INDEX")?;
        let current = int(1, "CURRENT")?;
        let frame = u8::try_from(int(2, "FRAME")?).map_err(|_| format!("{what}: FRAME out of range"))?;
        let command =
            u16::try_from(int(3, "COMMAND")?).map_err(|_| format!("{what}: COMMAND out of range"))?;
        let mut p = [0.0f64; 7];
        for (k, slot) in p.iter_mut().enumerate() {
            let s = f[4 + k];
            *slot = match s.to_ascii_lowercase().as_str() {
                "nan" => f64::NAN,
                _ => {
                    s.parse::<f64>().map_err(|_| format!("{what}: field {} {s:?} is not a number", 5 + k))?
                }
            };
        }
        let autocontinue = int(11, "AUTOCONTINUE")? != 0;
        if index != rows.len() as u64 {
            return Err(format!("{what}: INDEX {index}, expected {}", rows.len()));
        }
        rows.push((current, raw_item(command, frame, p, autocontinue, 0), p));
    }
    let mut out = MissionFile::default();
    // ArduPilot's item 0 is home (absolute altitude).
    let home_first =
        rows.first().is_some_and(|(_, r, _)| r.command == CMD_WAYPOINT && r.frame == FRAME_GLOBAL);
    let skip = usize::from(home_first);
    if home_first && let Some((_, _, p)) = rows.first() {
        out.file_home = Some((p[4], p[5], p[6]));
    }
    for (seq, (_, raw, _)) in rows.iter().skip(skip).enumerate() {
        let mut raw = *raw;
        raw.seq = seq as u16;
        if raw.command == CMD_DO_JUMP && skip > 0 {
            raw.params[0] -= skip as f32;
        }
        out.mission.push(raw);
    }
    Ok(out)
}

/// The fence and rally points of a mission file, for the vehicle.
///
/// The fence and rally lists go through the vehicle's whole-list loaders
/// (`Autopilot::load_fence_items`, `load_rally_items`): the checks of a MAVLink upload of
/// mission types 1 and 2, with the same STATUSTEXT. Load the fence before the mission: a
/// mission item outside the fence is then refused as PX4 refuses it.
pub fn load_fence_and_rally<const N: usize>(
    ap: &mut Autopilot<N>,
    fence: &[RawMissionItem],
    rally: &[RawMissionItem],
) -> Result<(), String> {
    for (list, kind, name) in [(fence, PlanKind::Fence, "fence"), (rally, PlanKind::Rally, "rally")] {
        let mut items = Vec::with_capacity(list.len());
        for (i, raw) in list.iter().enumerate() {
            let item = convert_plan_item(raw.command, raw.frame, raw.params, raw.x, raw.y, raw.z, kind)
                .map_err(|e| {
                    format!("{name} item {i} refused: {e:?} (MISSION_ACK {})", mission_result_code(e))
                })?;
            items.push(item);
        }
        if items.is_empty() {
            continue;
        }
        let r = match kind {
            PlanKind::Fence => ap.load_fence_items(&items),
            _ => ap.load_rally_items(&items),
        };
        r.map_err(|r| {
            format!(
                "{name} item {} refused: {} (MISSION_ACK {})",
                r.index,
                r.reason,
                mission_result_code(r.error)
            )
        })?;
    }
    Ok(())
}

/// Why a mission file cannot be flown.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadError {
    /// A mission item the vehicle refuses (as it would refuse its upload).
    Item(MissionRefusal),
    /// The fence or rally points.
    Fence(String),
}

impl std::fmt::Display for LoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoadError::Item(r) => write!(
                f,
                "item {} {} refused: {} (MISSION_ACK {})",
                r.seq,
                command_name(r.command),
                r.error.reason(),
                mission_result_code(r.error)
            ),
            LoadError::Fence(e) => f.write_str(e),
        }
    }
}

/// A MAV_CMD's name (without `MAV_CMD_`), or its number.
pub fn command_name(command: u16) -> String {
    match command {
        CMD_FENCE_POLYGON_INCLUSION => "NAV_FENCE_POLYGON_VERTEX_INCLUSION".into(),
        CMD_FENCE_POLYGON_EXCLUSION => "NAV_FENCE_POLYGON_VERTEX_EXCLUSION".into(),
        CMD_FENCE_CIRCLE_INCLUSION => "NAV_FENCE_CIRCLE_INCLUSION".into(),
        CMD_FENCE_CIRCLE_EXCLUSION => "NAV_FENCE_CIRCLE_EXCLUSION".into(),
        CMD_RALLY_POINT => "NAV_RALLY_POINT".into(),
        c => MissionCommand::from_id(c).map_or_else(|| format!("command {c}"), |m| m.name().into()),
    }
}

/// Load `file` into the vehicle as uploads would: the fence and rally points first (so a
/// mission item outside the fence is refused, as PX4 refuses it), then the mission through
/// [`Autopilot::load_mission`].
pub fn load_into<const N: usize>(ap: &mut Autopilot<N>, file: &MissionFile) -> Result<(), LoadError> {
    load_fence_and_rally(ap, &file.fence, &file.rally).map_err(LoadError::Fence)?;
    ap.load_mission(&file.mission).map_err(LoadError::Item)
}

/// What a mission flies, estimated from its items: straight legs at the cruise speed in force
/// (`MPC_XY_CRUISE`, then each DO_CHANGE_SPEED), climbs and descents at the auto speeds,
/// holds and loiters as given, jumps taken as the navigator takes them. No acceleration or
/// acceptance radius: a lower bound of the time a real flight takes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Length of the path flown \[m\].
    pub path_m: f64,
    /// Time \[s\].
    pub time_s: f64,
    /// Path flown with the sprayer on \[m\].
    pub spray_path_m: f64,
    /// Time with the sprayer on \[s\].
    pub spray_time_s: f64,
}

/// Longest walk through a mission for [`estimate`] (bounded jumps make it finite; this only
/// guards the estimate itself).
const ESTIMATE_MAX_STEPS: usize = 200_000;

/// The [`Estimate`] of the navigator's `items` flown from the ground at home.
pub fn estimate(items: &[MissionItem], cfg: &NavConfig) -> Estimate {
    let mut e = Estimate::default();
    let mut pos = [0.0f64; 3];
    let mut speed = f64::from(cfg.xy_cruise_m_s);
    let (up, down) = (f64::from(cfg.z_up_auto_m_s), f64::from(cfg.z_dn_auto_m_s));
    let mut spray = false;
    let mut jumps = vec![0u16; items.len()];
    let mut i = 0;
    let go = |e: &mut Estimate, pos: &mut [f64; 3], to: [f64; 3], speed: f64, spray: bool| {
        let h = ((to[0] - pos[0]).powi(2) + (to[1] - pos[1]).powi(2)).sqrt();
        let dz = to[2] - pos[2];
        let v = if dz < 0.0 { up } else { down };
        let t = (h / speed.max(1e-3)).max(dz.abs() / v.max(1e-3));
        let d = (h * h + dz * dz).sqrt();
        e.path_m += d;
        e.time_s += t;
        // The sprayer sprays only in the air.
        if spray && (pos[2] < 0.0 || to[2] < 0.0) {
            e.spray_path_m += d;
            e.spray_time_s += t;
        }
        *pos = to;
    };
    let takeoff_z = -f64::from(cfg.takeoff_alt_m);
    for _ in 0..ESTIMATE_MAX_STEPS {
        let Some(item) = items.get(i) else { break };
        let mut next = i + 1;
        let p0 = pos;
        match *item {
            MissionItem::Waypoint { pos_ned_m: p, hold_s, .. } => {
                let p = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
                if pos[2] >= 0.0 {
                    go(&mut e, &mut pos, [p0[0], p0[1], takeoff_z.min(p[2])], speed, spray);
                }
                go(&mut e, &mut pos, p, speed, spray);
                e.time_s += f64::from(hold_s);
            }
            MissionItem::Takeoff { alt_m } => {
                go(&mut e, &mut pos, [p0[0], p0[1], -f64::from(alt_m)], speed, spray)
            }
            MissionItem::Land { ne_m } => {
                let (n, east) = ne_m.map_or((p0[0], p0[1]), |ne| (f64::from(ne.x), f64::from(ne.y)));
                go(&mut e, &mut pos, [n, east, p0[2]], speed, spray);
                go(&mut e, &mut pos, [n, east, 0.0], speed, spray);
            }
            MissionItem::ReturnToLaunch => {
                go(&mut e, &mut pos, [0.0, 0.0, p0[2]], speed, false);
                go(&mut e, &mut pos, [0.0, 0.0, 0.0], speed, false);
                break;
            }
            MissionItem::ChangeSpeed { speed_m_s } => speed = f64::from(speed_m_s.min(cfg.xy_vel_max_m_s)),
            MissionItem::LoiterTime { time_s, pos_ned_m } => {
                if let Some(p) = pos_ned_m {
                    go(&mut e, &mut pos, [f64::from(p.x), f64::from(p.y), f64::from(p.z)], speed, spray);
                }
                e.time_s += f64::from(time_s);
                if spray && pos[2] < 0.0 {
                    e.spray_time_s += f64::from(time_s);
                }
            }
            MissionItem::Spray { on } => spray = on,
            MissionItem::Jump { target, repeat } => {
                if let Some(c) = jumps.get_mut(i)
                    && *c < repeat
                {
                    *c += 1;
                    next = usize::from(target);
                }
            }
            MissionItem::LandStart | MissionItem::Ignored => {}
        }
        i = next;
    }
    e
}

/// `plumb-sitl mission check`: load `file` into a vehicle at `home` with `params` (as serve
/// mode would), and describe what it flies: one line per item (seq, command, NED from home and
/// latitude/longitude, sprayer), then the path length and the estimated time. `Err` names the
/// refused item.
pub fn check(file: &MissionFile, home: (f64, f64, f32), params: Params) -> Result<String, LoadError> {
    let mut ap: Box<Autopilot<{ crate::runner::GP_BUDGET }>> =
        Box::new(Autopilot::new(params, 1, Home::from_degrees(home.0, home.1, home.2)));
    load_into(&mut ap, file)?;
    let items = ap.navigator().mission().items();
    let cfg = ap.navigator().config();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>4}  {:<22} {:>9} {:>9} {:>7}  {:>11} {:>12}  spray",
        "seq", "command", "north_m", "east_m", "alt_m", "lat", "lon"
    );
    let mut spray = false;
    for (raw, item) in file.mission.iter().zip(items) {
        let ned = match *item {
            MissionItem::Waypoint { pos_ned_m, .. } => Some(pos_ned_m),
            MissionItem::LoiterTime { pos_ned_m, .. } => pos_ned_m,
            MissionItem::Land { ne_m: Some(ne) } => Some(nalgebra::Vector3::new(ne.x, ne.y, f32::NAN)),
            MissionItem::Takeoff { alt_m } => Some(nalgebra::Vector3::new(f32::NAN, f32::NAN, -alt_m)),
            _ => None,
        };
        if let MissionItem::Spray { on } = *item {
            spray = on;
        }
        let _ = write!(out, "{:>4}  {:<22} ", raw.seq, command_name(raw.command));
        match ned {
            Some(p) => {
                let f = |v: f32| if v.is_nan() { "-".to_string() } else { format!("{v:.1}") };
                let _ = write!(out, "{:>9} {:>9} {:>7}  ", f(p.x), f(p.y), f(-p.z));
                if p.x.is_nan() {
                    let _ = write!(out, "{:>11} {:>12}", "-", "-");
                } else {
                    let _ =
                        write!(out, "{:>11.7} {:>12.7}", f64::from(raw.x) * 1e-7, f64::from(raw.y) * 1e-7);
                }
            }
            None => {
                let _ = write!(out, "{:>9} {:>9} {:>7}  {:>11} {:>12}", "-", "-", "-", "-", "-");
            }
        }
        let note = match *item {
            MissionItem::Jump { target, repeat } => format!("  (to {target}, {repeat} times)"),
            MissionItem::Ignored => "  (ignored: no camera/actuator)".into(),
            _ => String::new(),
        };
        let _ = writeln!(out, "  {}{note}", if spray { "on" } else { "off" });
    }
    let e = estimate(items, cfg);
    let _ = writeln!(
        out,
        "{} items; path {:.1} m, about {:.0} s at {:.1} m/s cruise ({:.1} m and {:.0} s spraying)",
        items.len(),
        e.path_m,
        e.time_s,
        cfg.xy_cruise_m_s,
        e.spray_path_m,
        e.spray_time_s
    );
    if let Some((lat, lon, alt)) = file.file_home {
        let _ = writeln!(
            out,
            "file home {lat:.7},{lon:.7},{alt:.1} (reported only: the vehicle flies about its own home {:.7},{:.7},{:.1})",
            home.0, home.1, home.2
        );
    }
    Ok(out)
}
