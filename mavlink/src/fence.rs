//! Geofence and rally items (mission types FENCE 1 and RALLY 2) and their conversion into the
//! navigator's [`Fence`] and [`RallyPoints`].
//!
//! The items are MISSION_ITEM_INT with the commands of PX4 and QGC:
//!
//! | command | id | param1 | x, y |
//! |---|---:|---|---|
//! | NAV_FENCE_POLYGON_VERTEX_INCLUSION | 5001 | vertex count of its polygon | a vertex |
//! | NAV_FENCE_POLYGON_VERTEX_EXCLUSION | 5002 | vertex count of its polygon | a vertex |
//! | NAV_FENCE_CIRCLE_INCLUSION | 5003 | radius \[m\] | the centre |
//! | NAV_FENCE_CIRCLE_EXCLUSION | 5004 | radius \[m\] | the centre |
//! | NAV_RALLY_POINT | 5100 | | the point (z: altitude) |
//!
//! A polygon is `param1` consecutive vertex items of one command, each carrying the same count
//! (QGC and MAVSDK write it so; PX4 checks it the same way). The whole list is validated before
//! anything is stored ([`fence_from_items`], [`rally_from_items`]); a refusal names the item and
//! the reason ([`PlanRefusal`]). [`crate::Autopilot::load_fence_items`] and
//! [`crate::Autopilot::load_rally_items`] run the same path in-process (plan files).
//!
//! Budget: at most [`FENCE_ITEMS_MAX`] = 72 fence items (64 vertices and 8 circles, the
//! navigator's [`FENCE_MAX_VERTICES`] and [`FENCE_MAX_SHAPES`]), [`RALLY_CAPACITY`] = 8 rally
//! points; an item is 32 B, so the vehicle's downloadable copy is 2.5 KiB and the upload staging
//! (shared by both types, one upload at a time) 2.3 KiB.

use nalgebra::{Vector2, Vector3};
use plumb_firmware::nav::{
    FENCE_MAX_SHAPES, FENCE_MAX_VERTICES, Fence, FenceError, FenceKind, RALLY_CAPACITY, RallyPoints,
};

use crate::geo::{Home, check_lat_lon};
use crate::vehicle::{AltRef, MissionError, MissionFrame, Severity, StatusText};

/// The STATUSTEXT of a refused fence or rally item: "Fence item 3: reason" (cut at 50 bytes).
pub fn refusal_text(kind: PlanKind, index: u16, reason: &str) -> StatusText {
    let mut s = crate::vehicle::Text::<80>::new();
    let what = if kind == PlanKind::Fence { "Fence" } else { "Rally" };
    s.s(what).s(" item ").u(u32::from(index)).s(": ").s(reason);
    StatusText::new(Severity::Warning, s.as_str())
}

/// Most items of a fence upload: every vertex and every circle.
pub const FENCE_ITEMS_MAX: usize = FENCE_MAX_VERTICES + FENCE_MAX_SHAPES;

/// The staging and download lists.
pub type PlanList = heapless::Vec<PlanItem, FENCE_ITEMS_MAX>;

/// Which plan (the MAVLink `mission_type`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlanKind {
    /// MAV_MISSION_TYPE_FENCE (1).
    Fence,
    /// MAV_MISSION_TYPE_RALLY (2).
    Rally,
}

impl PlanKind {
    /// Most items of this plan.
    pub const fn capacity(self) -> usize {
        match self {
            PlanKind::Fence => FENCE_ITEMS_MAX,
            PlanKind::Rally => RALLY_CAPACITY,
        }
    }
}

/// A fence or rally item command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlanCommand {
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001).
    PolygonInclusion,
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION (5002).
    PolygonExclusion,
    /// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (5003).
    CircleInclusion,
    /// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (5004).
    CircleExclusion,
    /// MAV_CMD_NAV_RALLY_POINT (5100).
    RallyPoint,
}

impl PlanCommand {
    /// The MAV_CMD id.
    pub const fn id(self) -> u16 {
        match self {
            PlanCommand::PolygonInclusion => 5001,
            PlanCommand::PolygonExclusion => 5002,
            PlanCommand::CircleInclusion => 5003,
            PlanCommand::CircleExclusion => 5004,
            PlanCommand::RallyPoint => 5100,
        }
    }

    /// The command of a MAV_CMD id, if it belongs to `kind`.
    pub const fn from_id(id: u16, kind: PlanKind) -> Option<Self> {
        match (id, kind) {
            (5001, PlanKind::Fence) => Some(PlanCommand::PolygonInclusion),
            (5002, PlanKind::Fence) => Some(PlanCommand::PolygonExclusion),
            (5003, PlanKind::Fence) => Some(PlanCommand::CircleInclusion),
            (5004, PlanKind::Fence) => Some(PlanCommand::CircleExclusion),
            (5100, PlanKind::Rally) => Some(PlanCommand::RallyPoint),
            _ => None,
        }
    }

    /// Inclusion or exclusion of a fence command.
    const fn fence_kind(self) -> FenceKind {
        match self {
            PlanCommand::PolygonExclusion | PlanCommand::CircleExclusion => FenceKind::Exclusion,
            _ => FenceKind::Inclusion,
        }
    }
}

/// One fence or rally item as uploaded (kept for download).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanItem {
    /// Command.
    pub command: PlanCommand,
    /// Frame of x/y/z (a global frame).
    pub frame: MissionFrame,
    /// param1..param4.
    pub params: [f32; 4],
    /// Latitude \[degE7\].
    pub lat_e7: i32,
    /// Longitude \[degE7\].
    pub lon_e7: i32,
    /// Altitude \[m\], relative to [`MissionFrame::alt_ref`] (rally points; fences ignore it).
    pub alt_m: f32,
}

/// Why a fence or rally list was refused: the item, the MISSION_ACK error and a reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanRefusal {
    /// Index (seq) of the item at fault.
    pub index: u16,
    /// MISSION_ACK type.
    pub error: MissionError,
    /// Why, for the STATUSTEXT.
    pub reason: &'static str,
}

impl PlanRefusal {
    fn at(index: usize, error: MissionError, reason: &'static str) -> Self {
        Self { index: u16::try_from(index).unwrap_or(u16::MAX), error, reason }
    }
}

fn fence_error(e: FenceError) -> MissionError {
    match e {
        FenceError::TooFewVertices | FenceError::Radius => MissionError::InvalidParam(1),
        FenceError::NotFinite | FenceError::TooFar | FenceError::Degenerate => MissionError::InvalidX,
        FenceError::TooManyShapes | FenceError::TooManyVertices | FenceError::TooManyRallyPoints => {
            MissionError::NoSpace
        }
    }
}

/// Structural checks of one uploaded item of `kind`: command, a global frame, coordinates on
/// Earth, a finite altitude.
pub fn convert(
    command: u16,
    frame: u8,
    params: [f32; 4],
    x: i32,
    y: i32,
    z: f32,
    kind: PlanKind,
) -> Result<PlanItem, MissionError> {
    let command = PlanCommand::from_id(command, kind).ok_or(MissionError::Unsupported)?;
    let frame = MissionFrame::from_id(frame).ok_or(MissionError::UnsupportedFrame)?;
    if frame.alt_ref() == AltRef::None {
        return Err(MissionError::UnsupportedFrame);
    }
    check_lat_lon(x, y)?;
    if kind == PlanKind::Rally && !z.is_finite() {
        return Err(MissionError::InvalidZ);
    }
    Ok(PlanItem { command, frame, params, lat_e7: x, lon_e7: y, alt_m: z })
}

fn item_ne(item: &PlanItem, home: &Home, index: usize) -> Result<Vector2<f32>, PlanRefusal> {
    check_lat_lon(item.lat_e7, item.lon_e7)
        .map_err(|e| PlanRefusal::at(index, e, "coordinate not on Earth"))?;
    let [n, e] = home.north_east_m(item.lat_e7, item.lon_e7);
    Ok(Vector2::new(n, e))
}

/// The fence of `items` about `home`, or the first item at fault.
pub fn fence_from_items(items: &[PlanItem], home: &Home) -> Result<Fence, PlanRefusal> {
    if items.len() > FENCE_ITEMS_MAX {
        return Err(PlanRefusal::at(FENCE_ITEMS_MAX, MissionError::NoSpace, "more than 72 fence items"));
    }
    let mut fence = Fence::new();
    let mut i = 0;
    while let Some(first) = items.get(i) {
        let kind = first.command.fence_kind();
        let push = |r: Result<(), FenceError>, at: usize| {
            r.map_err(|e| PlanRefusal::at(at, fence_error(e), e.reason()))
        };
        match first.command {
            PlanCommand::CircleInclusion | PlanCommand::CircleExclusion => {
                let c = item_ne(first, home, i)?;
                push(fence.push_circle(kind, c, first.params[0]), i)?;
                i += 1;
            }
            PlanCommand::PolygonInclusion | PlanCommand::PolygonExclusion => {
                let count = first.params[0];
                if !(count.is_finite()
                    && count >= 3.0
                    && count <= FENCE_MAX_VERTICES as f32
                    && libm::truncf(count) == count)
                {
                    return Err(PlanRefusal::at(
                        i,
                        MissionError::InvalidParam(1),
                        "polygon needs 3 vertices",
                    ));
                }
                let n = count as usize;
                let mut vertices: heapless::Vec<Vector2<f32>, FENCE_MAX_VERTICES> = heapless::Vec::new();
                for k in i..i + n {
                    let Some(v) = items.get(k).filter(|v| v.command == first.command) else {
                        return Err(PlanRefusal::at(
                            k,
                            MissionError::InvalidParam(1),
                            "polygon vertex missing",
                        ));
                    };
                    if v.params[0] != count {
                        return Err(PlanRefusal::at(
                            k,
                            MissionError::InvalidParam(1),
                            "polygon vertex count differs",
                        ));
                    }
                    let ne = item_ne(v, home, k)?;
                    vertices.push(ne).map_err(|_| {
                        PlanRefusal::at(k, MissionError::NoSpace, "more than 64 fence vertices")
                    })?;
                }
                push(fence.push_polygon(kind, &vertices), i)?;
                i += n;
            }
            PlanCommand::RallyPoint => {
                return Err(PlanRefusal::at(i, MissionError::Unsupported, "rally point in a fence"));
            }
        }
    }
    Ok(fence)
}

/// The rally points of `items` about `home`, or the first item at fault.
pub fn rally_from_items(items: &[PlanItem], home: &Home) -> Result<RallyPoints, PlanRefusal> {
    let mut rally = RallyPoints::new();
    for (i, item) in items.iter().enumerate() {
        if item.command != PlanCommand::RallyPoint {
            return Err(PlanRefusal::at(i, MissionError::Unsupported, "not a rally point"));
        }
        let ne = item_ne(item, home, i)?;
        let down = match item.frame.alt_ref() {
            AltRef::Amsl => home.alt_amsl_m - item.alt_m,
            _ => -item.alt_m,
        };
        rally
            .push(Vector3::new(ne.x, ne.y, down))
            .map_err(|e| PlanRefusal::at(i, fence_error(e), e.reason()))?;
    }
    Ok(rally)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    const HOME: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };

    /// An item `north`/`east` metres from home.
    fn at(command: PlanCommand, p1: f32, north: f32, east: f32) -> PlanItem {
        let g = HOME.local_to_global([north, east, 0.0]);
        PlanItem {
            command,
            frame: MissionFrame::GlobalRelativeAltInt,
            params: [p1, 0.0, 0.0, 0.0],
            lat_e7: g.lat_e7,
            lon_e7: g.lon_e7,
            alt_m: 10.0,
        }
    }

    fn square(cmd: PlanCommand, half: f32) -> [PlanItem; 4] {
        [
            at(cmd, 4.0, -half, -half),
            at(cmd, 4.0, half, -half),
            at(cmd, 4.0, half, half),
            at(cmd, 4.0, -half, half),
        ]
    }

    #[test]
    fn a_polygon_and_a_circle_become_the_fence() {
        let mut items: std::vec::Vec<PlanItem> = square(PlanCommand::PolygonInclusion, 50.0).to_vec();
        items.push(at(PlanCommand::CircleExclusion, 10.0, 20.0, 0.0));
        let f = fence_from_items(&items, &HOME).unwrap();
        assert_eq!(f.shapes().len(), 2);
        assert!(f.check_ne(&Vector2::new(0.0, 0.0)).is_ok());
        assert!(f.check_ne(&Vector2::new(20.0, 5.0)).is_err(), "in the circle");
        assert!(f.check_ne(&Vector2::new(55.0, 0.0)).is_err(), "outside the square");
    }

    #[test]
    fn inconsistent_polygons_are_refused_naming_the_item() {
        let mut items = square(PlanCommand::PolygonInclusion, 50.0);
        items[2].params[0] = 3.0;
        let r = fence_from_items(&items, &HOME).unwrap_err();
        assert_eq!((r.index, r.error), (2, MissionError::InvalidParam(1)));
        // Two vertices only.
        let two = [
            at(PlanCommand::PolygonExclusion, 2.0, 0.0, 0.0),
            at(PlanCommand::PolygonExclusion, 2.0, 1.0, 0.0),
        ];
        assert_eq!(fence_from_items(&two, &HOME).unwrap_err().reason, "polygon needs 3 vertices");
        // A count of 4 with 3 items.
        let short = &square(PlanCommand::PolygonInclusion, 50.0)[..3];
        assert_eq!(fence_from_items(short, &HOME).unwrap_err().index, 3);
        // A vertex of another kind in the middle.
        let mut mixed = square(PlanCommand::PolygonInclusion, 50.0);
        mixed[1].command = PlanCommand::PolygonExclusion;
        assert_eq!(fence_from_items(&mixed, &HOME).unwrap_err().index, 1);
        // A bad radius; a vertex 20 km away.
        let r = fence_from_items(&[at(PlanCommand::CircleInclusion, -1.0, 0.0, 0.0)], &HOME).unwrap_err();
        assert_eq!((r.index, r.error), (0, MissionError::InvalidParam(1)));
        let mut far = square(PlanCommand::PolygonInclusion, 50.0);
        far[3] = at(PlanCommand::PolygonInclusion, 4.0, 20_000.0, 0.0);
        let r = fence_from_items(&far, &HOME).unwrap_err();
        assert_eq!((r.index, r.reason), (0, "too far from home"));
    }

    #[test]
    fn rally_points_take_the_frame_altitude_and_refuse_other_commands() {
        let mut p = at(PlanCommand::RallyPoint, 0.0, 30.0, 40.0);
        let r = rally_from_items(&[p], &HOME).unwrap();
        let q = r.points()[0];
        assert!((q.x - 30.0).abs() < 0.05 && (q.y - 40.0).abs() < 0.05 && (q.z + 10.0).abs() < 1e-3);
        p.frame = MissionFrame::GlobalInt;
        p.alt_m = 498.0;
        assert!((rally_from_items(&[p], &HOME).unwrap().points()[0].z + 10.0).abs() < 1e-3);
        let bad = at(PlanCommand::CircleInclusion, 5.0, 0.0, 0.0);
        assert_eq!(rally_from_items(&[p, bad], &HOME).unwrap_err().index, 1);
        assert_eq!(PlanCommand::from_id(5100, PlanKind::Fence), None);
        assert_eq!(PlanCommand::from_id(5001, PlanKind::Fence), Some(PlanCommand::PolygonInclusion));
        for c in [
            PlanCommand::PolygonInclusion,
            PlanCommand::PolygonExclusion,
            PlanCommand::CircleInclusion,
            PlanCommand::CircleExclusion,
        ] {
            assert_eq!(PlanCommand::from_id(c.id(), PlanKind::Fence), Some(c));
        }
    }
}
