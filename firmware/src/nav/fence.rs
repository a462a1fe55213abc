//! The geofence and the rally points, with PX4's names and semantics.
//!
//! # Geometry
//!
//! A [`Fence`] is up to [`FENCE_MAX_SHAPES`] inclusion and exclusion polygons and circles in the
//! local NED frame about home, horizontal only (north, east; PX4's fence polygons have no
//! altitude either). A point is allowed when it is inside at least one inclusion shape (if
//! there is any) and outside every exclusion shape, as PX4's `Geofence::checkPolygons`. The
//! boundary belongs to the shape (closed sets): a point on an inclusion's edge is inside and
//! allowed, a point on an exclusion's edge is inside and refused; "on" is within
//! [`BOUNDARY_TOL_M`].
//!
//! On top of the shapes, [`FenceConfig`] carries PX4's `GF_MAX_HOR_DIST` (horizontal distance
//! from home) and `GF_MAX_VER_DIST` (height above home), 0 = off, and `GF_ACTION`.
//!
//! # Budget
//!
//! Fixed sizes, no heap: at most [`FENCE_MAX_SHAPES`] = 8 shapes and [`FENCE_MAX_VERTICES`] = 64
//! polygon vertices in all (a QGC plan with an inclusion boundary and a few no-fly polygons and
//! circles; a polygon's check is O(vertices)), so a fence is 64 × 8 B of vertices plus 8 shapes
//! (≈ 0.7 KiB), and at most [`RALLY_CAPACITY`] = 8 rally points (12 B each). The worst check
//! walks every vertex once: 64 edges and 8 circles.
//!
//! # Rally points
//!
//! RTL (PX4 `RTL_TYPE` 0) returns to the closest of home and the rally points, measured
//! horizontally from where the RTL starts, and lands there (see `navigator/land.rs`).

use heapless::Vec;
use nalgebra::{Vector2, Vector3};

use crate::math::finite3;
use crate::params::{ParamId as P, Params};

use super::mission::{MAX_ITEM_ALT_M, MAX_ITEM_DISTANCE_M};

/// Most shapes (polygons and circles) of a fence.
pub const FENCE_MAX_SHAPES: usize = 8;
/// Most polygon vertices of a fence, over all its polygons.
pub const FENCE_MAX_VERTICES: usize = 64;
/// Most rally points.
pub const RALLY_CAPACITY: usize = 8;
/// Fewest vertices of a polygon.
pub const POLYGON_MIN_VERTICES: usize = 3;
/// A point this close to a polygon's edge \[m\] is on the boundary (inside the shape).
pub const BOUNDARY_TOL_M: f32 = 1.0e-3;
/// Smallest polygon area \[m²\] (smaller ones are degenerate: collinear vertices).
pub const POLYGON_MIN_AREA_M2: f32 = 1.0;

/// Whether a shape keeps the vehicle in or out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FenceKind {
    /// The vehicle must stay inside (of at least one inclusion shape).
    Inclusion,
    /// The vehicle must stay outside.
    Exclusion,
}

/// One shape of a fence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FenceShape {
    /// A polygon: `len` vertices of the fence's vertex table from `first`, in order (either sense).
    Polygon {
        /// Inclusion or exclusion.
        kind: FenceKind,
        /// Index of its first vertex.
        first: u8,
        /// Number of vertices (≥ [`POLYGON_MIN_VERTICES`]).
        len: u8,
    },
    /// A circle.
    Circle {
        /// Inclusion or exclusion.
        kind: FenceKind,
        /// Centre \[m, north-east\].
        center_ne_m: Vector2<f32>,
        /// Radius \[m\], > 0.
        radius_m: f32,
    },
}

impl FenceShape {
    /// Inclusion or exclusion.
    pub fn kind(&self) -> FenceKind {
        match self {
            FenceShape::Polygon { kind, .. } | FenceShape::Circle { kind, .. } => *kind,
        }
    }
}

/// Why a shape or a rally point was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FenceError {
    /// A polygon with fewer than [`POLYGON_MIN_VERTICES`] vertices.
    TooFewVertices,
    /// A coordinate or radius is not finite.
    NotFinite,
    /// A point farther than [`MAX_ITEM_DISTANCE_M`] from home, or above [`MAX_ITEM_ALT_M`].
    TooFar,
    /// A circle's radius is not positive or larger than [`MAX_ITEM_DISTANCE_M`].
    Radius,
    /// A polygon whose edges cross, or with (nearly) no area.
    Degenerate,
    /// More than [`FENCE_MAX_SHAPES`] shapes.
    TooManyShapes,
    /// More than [`FENCE_MAX_VERTICES`] vertices in all.
    TooManyVertices,
    /// More than [`RALLY_CAPACITY`] rally points.
    TooManyRallyPoints,
}

impl FenceError {
    /// The reason, for a STATUSTEXT.
    pub const fn reason(self) -> &'static str {
        match self {
            FenceError::TooFewVertices => "polygon needs 3 vertices",
            FenceError::NotFinite => "coordinate not finite",
            FenceError::TooFar => "too far from home",
            FenceError::Radius => "bad circle radius",
            FenceError::Degenerate => "polygon edges cross or no area",
            FenceError::TooManyShapes => "more than 8 fence shapes",
            FenceError::TooManyVertices => "more than 64 fence vertices",
            FenceError::TooManyRallyPoints => "more than 8 rally points",
        }
    }
}

/// Which rule a point breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FenceViolation {
    /// Outside every inclusion shape.
    OutsideInclusion,
    /// Inside an exclusion shape.
    InsideExclusion,
    /// Farther from home than `GF_MAX_HOR_DIST`.
    MaxHorizontal,
    /// Higher above home than `GF_MAX_VER_DIST`.
    MaxVertical,
}

impl FenceViolation {
    /// Short reason for STATUSTEXT.
    pub const fn reason(self) -> &'static str {
        match self {
            FenceViolation::OutsideInclusion => "outside the inclusion fence",
            FenceViolation::InsideExclusion => "inside an exclusion fence",
            FenceViolation::MaxHorizontal => "beyond GF_MAX_HOR_DIST",
            FenceViolation::MaxVertical => "above GF_MAX_VER_DIST",
        }
    }
}

/// What a breach does (`GF_ACTION`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FenceAction {
    /// 0: nothing (the breach is still reported in SYS_STATUS).
    None,
    /// 1: a critical STATUSTEXT only.
    Warning,
    /// 2: Hold (AUTO.LOITER), PX4's default.
    Hold,
    /// 3: RTL.
    Rtl,
    /// 5: Land here. `GF_ACTION` 4 (flight termination) is also taken as Land: Plumb has no
    /// termination (a 27 kg vehicle with a slung payload falling is worse than a landing; PX4
    /// too keeps termination behind a circuit breaker that is engaged by default).
    Land,
}

/// The fence settings of the parameter table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FenceConfig {
    /// `GF_ACTION`.
    pub action: FenceAction,
    /// `GF_MAX_HOR_DIST` \[m\]; `None`: off (0).
    pub max_hor_m: Option<f32>,
    /// `GF_MAX_VER_DIST` \[m\]; `None`: off (0).
    pub max_ver_m: Option<f32>,
}

impl Default for FenceConfig {
    fn default() -> Self {
        Self::from_params(&Params::new())
    }
}

impl FenceConfig {
    /// Read `GF_ACTION`, `GF_MAX_HOR_DIST`, `GF_MAX_VER_DIST`.
    pub fn from_params(p: &Params) -> Self {
        let action = match p.get(P::GF_ACTION) as u8 {
            0 => FenceAction::None,
            1 => FenceAction::Warning,
            3 => FenceAction::Rtl,
            4 | 5 => FenceAction::Land,
            _ => FenceAction::Hold,
        };
        let on = |v: f32| (v > 0.0).then_some(v);
        Self { action, max_hor_m: on(p.get(P::GF_MAX_HOR_DIST)), max_ver_m: on(p.get(P::GF_MAX_VER_DIST)) }
    }
}

fn check_point(ne: &Vector2<f32>) -> Result<(), FenceError> {
    if !(ne.x.is_finite() && ne.y.is_finite()) {
        return Err(FenceError::NotFinite);
    }
    if ne.norm() > MAX_ITEM_DISTANCE_M {
        return Err(FenceError::TooFar);
    }
    Ok(())
}

fn cross(a: &Vector2<f32>, b: &Vector2<f32>) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Distance of `p` from the segment `a`–`b` \[m\].
fn segment_distance(p: &Vector2<f32>, a: &Vector2<f32>, b: &Vector2<f32>) -> f32 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// Segments `a`–`b` and `c`–`d` cross at a point inside both (touching ends do not count).
fn segments_cross(a: &Vector2<f32>, b: &Vector2<f32>, c: &Vector2<f32>, d: &Vector2<f32>) -> bool {
    let d1 = cross(&(b - a), &(c - a));
    let d2 = cross(&(b - a), &(d - a));
    let d3 = cross(&(d - c), &(a - c));
    let d4 = cross(&(d - c), &(b - c));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// `p` inside or on the polygon `v` (even-odd rule, boundary within [`BOUNDARY_TOL_M`]).
pub fn polygon_contains(v: &[Vector2<f32>], p: &Vector2<f32>) -> bool {
    let mut inside = false;
    let mut j = v.len().wrapping_sub(1);
    for (i, a) in v.iter().enumerate() {
        let Some(b) = v.get(j) else { return false };
        // On the edge: only near its bounding box is the distance worth computing.
        let t = BOUNDARY_TOL_M;
        let near = p.x >= a.x.min(b.x) - t
            && p.x <= a.x.max(b.x) + t
            && p.y >= a.y.min(b.y) - t
            && p.y <= a.y.max(b.y) + t;
        if near && segment_distance(p, a, b) <= t {
            return true;
        }
        // The edge a–b crosses the horizontal (east) ray from p.
        if (a.x > p.x) != (b.x > p.x) {
            let y = a.y + (p.x - a.x) * (b.y - a.y) / (b.x - a.x);
            if p.y < y {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// `p` inside or on the circle.
pub fn circle_contains(center: &Vector2<f32>, radius_m: f32, p: &Vector2<f32>) -> bool {
    (p - center).norm() <= radius_m + BOUNDARY_TOL_M
}

/// Inclusion and exclusion shapes about home; see the [module docs](self).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Fence {
    shapes: Vec<FenceShape, FENCE_MAX_SHAPES>,
    vertices: Vec<Vector2<f32>, FENCE_MAX_VERTICES>,
}

impl Fence {
    /// No shapes: everything is inside.
    pub const fn new() -> Self {
        Self { shapes: Vec::new(), vertices: Vec::new() }
    }

    /// Add a polygon of `vertices` \[m, north-east\]: at least 3, finite, within
    /// [`MAX_ITEM_DISTANCE_M`] of home, edges not crossing, an area of at least
    /// [`POLYGON_MIN_AREA_M2`]. On error the fence is unchanged.
    pub fn push_polygon(&mut self, kind: FenceKind, vertices: &[Vector2<f32>]) -> Result<(), FenceError> {
        let n = vertices.len();
        if n < POLYGON_MIN_VERTICES {
            return Err(FenceError::TooFewVertices);
        }
        for v in vertices {
            check_point(v)?;
        }
        let edge = |i: usize| {
            let a = vertices.get(i).copied().unwrap_or_default();
            let b = vertices.get((i + 1) % n).copied().unwrap_or_default();
            (a, b)
        };
        let mut twice_area = 0.0;
        for i in 0..n {
            let (a, b) = edge(i);
            twice_area += cross(&a, &b);
            // Non-adjacent edges must not cross.
            for j in (i + 2)..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                let (c, d) = edge(j);
                if segments_cross(&a, &b, &c, &d) {
                    return Err(FenceError::Degenerate);
                }
            }
        }
        // The vertices are finite, so the area is too.
        if 0.5 * twice_area.abs() < POLYGON_MIN_AREA_M2 {
            return Err(FenceError::Degenerate);
        }
        if self.shapes.is_full() {
            return Err(FenceError::TooManyShapes);
        }
        if self.vertices.len() + n > FENCE_MAX_VERTICES {
            return Err(FenceError::TooManyVertices);
        }
        let first = self.vertices.len() as u8; // < 64
        for v in vertices {
            self.vertices.push(*v).map_err(|_| FenceError::TooManyVertices)?;
        }
        self.shapes
            .push(FenceShape::Polygon { kind, first, len: n as u8 })
            .map_err(|_| FenceError::TooManyShapes)
    }

    /// Add a circle about `center_ne_m` \[m\] of `radius_m` \[m\] (> 0, ≤ [`MAX_ITEM_DISTANCE_M`]).
    pub fn push_circle(
        &mut self,
        kind: FenceKind,
        center_ne_m: Vector2<f32>,
        radius_m: f32,
    ) -> Result<(), FenceError> {
        check_point(&center_ne_m)?;
        if !radius_m.is_finite() {
            return Err(FenceError::NotFinite);
        }
        if !(radius_m > 0.0 && radius_m <= MAX_ITEM_DISTANCE_M) {
            return Err(FenceError::Radius);
        }
        self.shapes
            .push(FenceShape::Circle { kind, center_ne_m, radius_m })
            .map_err(|_| FenceError::TooManyShapes)
    }

    /// The shapes, in the order added.
    pub fn shapes(&self) -> &[FenceShape] {
        &self.shapes
    }

    /// The vertices of a polygon shape (empty for a circle).
    pub fn polygon_vertices(&self, shape: &FenceShape) -> &[Vector2<f32>] {
        match *shape {
            FenceShape::Polygon { first, len, .. } => {
                let (a, n) = (usize::from(first), usize::from(len));
                self.vertices.get(a..a + n).unwrap_or(&[])
            }
            FenceShape::Circle { .. } => &[],
        }
    }

    /// No shapes.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    fn shape_contains(&self, shape: &FenceShape, p: &Vector2<f32>) -> bool {
        match shape {
            FenceShape::Polygon { .. } => polygon_contains(self.polygon_vertices(shape), p),
            FenceShape::Circle { center_ne_m, radius_m, .. } => circle_contains(center_ne_m, *radius_m, p),
        }
    }

    /// The shapes' rule at `ne` \[m\]: inside an inclusion (if any) and outside every exclusion.
    pub fn check_ne(&self, ne: &Vector2<f32>) -> Result<(), FenceViolation> {
        let mut has_inclusion = false;
        let mut included = false;
        for s in &self.shapes {
            match s.kind() {
                FenceKind::Exclusion if self.shape_contains(s, ne) => {
                    return Err(FenceViolation::InsideExclusion);
                }
                FenceKind::Exclusion => {}
                FenceKind::Inclusion => {
                    has_inclusion = true;
                    included = included || self.shape_contains(s, ne);
                }
            }
        }
        if has_inclusion && !included { Err(FenceViolation::OutsideInclusion) } else { Ok(()) }
    }

    /// Every rule at `p` \[m, NED\]: the shapes, then `GF_MAX_HOR_DIST` and `GF_MAX_VER_DIST`
    /// from `home` \[m, NED\]. A non-finite point is outside.
    pub fn check(
        &self,
        cfg: &FenceConfig,
        home: &Vector3<f32>,
        p: &Vector3<f32>,
    ) -> Result<(), FenceViolation> {
        if !finite3(p) {
            return Err(FenceViolation::OutsideInclusion);
        }
        self.check_ne(&p.xy())?;
        if let Some(max) = cfg.max_hor_m
            && (p - home).xy().norm() > max
        {
            return Err(FenceViolation::MaxHorizontal);
        }
        if let Some(max) = cfg.max_ver_m
            && home.z - p.z > max
        {
            return Err(FenceViolation::MaxVertical);
        }
        Ok(())
    }

    /// Any rule in force (a shape, or a distance limit).
    pub fn is_active(&self, cfg: &FenceConfig) -> bool {
        !self.is_empty() || cfg.max_hor_m.is_some() || cfg.max_ver_m.is_some()
    }
}

/// Rally points \[m, NED about home\]: where RTL may land instead of home.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RallyPoints {
    points: Vec<Vector3<f32>, RALLY_CAPACITY>,
}

impl RallyPoints {
    /// None.
    pub const fn new() -> Self {
        Self { points: Vec::new() }
    }

    /// Add a point: finite, within [`MAX_ITEM_DISTANCE_M`] of home and at most
    /// [`MAX_ITEM_ALT_M`] above it.
    pub fn push(&mut self, p: Vector3<f32>) -> Result<(), FenceError> {
        if !finite3(&p) {
            return Err(FenceError::NotFinite);
        }
        check_point(&p.xy())?;
        if -p.z > MAX_ITEM_ALT_M {
            return Err(FenceError::TooFar);
        }
        self.points.push(p).map_err(|_| FenceError::TooManyRallyPoints)
    }

    /// The points.
    pub fn points(&self) -> &[Vector3<f32>] {
        &self.points
    }

    /// The closest of `home` and the rally points to `from`, horizontally (PX4 `RTL_TYPE` 0);
    /// home wins a tie.
    pub fn closest_safe_point(&self, home: &Vector3<f32>, from: &Vector3<f32>) -> Vector3<f32> {
        let d = |p: &Vector3<f32>| (p - from).xy().norm();
        let mut best = (*home, d(home));
        for p in &self.points {
            let dp = d(p);
            if dp < best.1 {
                best = (*p, dp);
            }
        }
        best.0
    }
}

/// The geofence state the navigator keeps: the fence, the rally points, the breach in force
/// (the settings are [`NavConfig::fence`](super::NavConfig::fence)).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geofence {
    /// The shapes.
    pub fence: Fence,
    /// The rally points.
    pub rally: RallyPoints,
    /// The breach in force (set when the vehicle left the fence in the air, cleared when back).
    pub breach: Option<FenceViolation>,
    /// Where the RTL in progress lands (chosen when it starts).
    pub rtl_dest: Option<Vector3<f32>>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(n: f32, e: f32) -> Vector2<f32> {
        Vector2::new(n, e)
    }

    /// A concave "U" 0..30 × 0..30 m with a notch from the north side: north 10..30, east 10..20.
    fn u_shape() -> [Vector2<f32>; 8] {
        [
            v(0.0, 0.0),
            v(30.0, 0.0),
            v(30.0, 10.0),
            v(10.0, 10.0),
            v(10.0, 20.0),
            v(30.0, 20.0),
            v(30.0, 30.0),
            v(0.0, 30.0),
        ]
    }

    #[test]
    fn point_in_a_concave_polygon() {
        let u = u_shape();
        assert!(polygon_contains(&u, &v(5.0, 15.0)), "the base of the U");
        assert!(polygon_contains(&u, &v(20.0, 5.0)), "the left arm");
        assert!(polygon_contains(&u, &v(20.0, 25.0)), "the right arm");
        assert!(!polygon_contains(&u, &v(20.0, 15.0)), "the notch is outside");
        assert!(!polygon_contains(&u, &v(-1.0, 15.0)));
        assert!(!polygon_contains(&u, &v(15.0, 31.0)));
        // A ray from the notch crosses the arms' edges twice: still outside.
        assert!(!polygon_contains(&u, &v(29.9, 15.0)));
        // The same polygon clockwise.
        let mut r = u;
        r.reverse();
        assert!(polygon_contains(&r, &v(20.0, 5.0)) && !polygon_contains(&r, &v(20.0, 15.0)));
    }

    #[test]
    fn the_boundary_belongs_to_the_shape() {
        let sq = [v(0.0, 0.0), v(10.0, 0.0), v(10.0, 10.0), v(0.0, 10.0)];
        assert!(polygon_contains(&sq, &v(10.0, 5.0)), "on an edge");
        assert!(polygon_contains(&sq, &v(0.0, 0.0)), "on a vertex");
        assert!(!polygon_contains(&sq, &v(10.01, 5.0)), "1 cm out");
        assert!(circle_contains(&v(0.0, 0.0), 5.0, &v(3.0, 4.0)), "on the circle");
        assert!(!circle_contains(&v(0.0, 0.0), 5.0, &v(3.0, 4.01)));
        // An exclusion's boundary is refused, an inclusion's allowed.
        let mut f = Fence::new();
        f.push_polygon(FenceKind::Inclusion, &sq).unwrap();
        assert_eq!(f.check_ne(&v(10.0, 5.0)), Ok(()));
        f.push_circle(FenceKind::Exclusion, v(5.0, 5.0), 2.0).unwrap();
        assert_eq!(f.check_ne(&v(7.0, 5.0)), Err(FenceViolation::InsideExclusion));
    }

    #[test]
    fn exclusion_inside_inclusion_and_several_inclusions() {
        let mut f = Fence::new();
        assert_eq!(f.check_ne(&v(1.0e3, 0.0)), Ok(()), "no shapes: anywhere");
        f.push_polygon(
            FenceKind::Inclusion,
            &[v(-50.0, -50.0), v(50.0, -50.0), v(50.0, 50.0), v(-50.0, 50.0)],
        )
        .unwrap();
        f.push_circle(FenceKind::Exclusion, v(20.0, 0.0), 10.0).unwrap();
        assert_eq!(f.check_ne(&v(0.0, 0.0)), Ok(()));
        assert_eq!(f.check_ne(&v(20.0, 5.0)), Err(FenceViolation::InsideExclusion));
        assert_eq!(f.check_ne(&v(60.0, 0.0)), Err(FenceViolation::OutsideInclusion));
        // A second inclusion: inside either is enough (PX4).
        f.push_circle(FenceKind::Inclusion, v(100.0, 0.0), 20.0).unwrap();
        assert_eq!(f.check_ne(&v(110.0, 0.0)), Ok(()));
        assert_eq!(f.check_ne(&v(75.0, 0.0)), Err(FenceViolation::OutsideInclusion));
        // An exclusion alone: everything else allowed.
        let mut g = Fence::new();
        g.push_polygon(FenceKind::Exclusion, &u_shape()).unwrap();
        assert_eq!(g.check_ne(&v(20.0, 15.0)), Ok(()), "the notch is outside the exclusion");
        assert_eq!(g.check_ne(&v(5.0, 15.0)), Err(FenceViolation::InsideExclusion));
    }

    #[test]
    fn distance_limits_are_from_home() {
        let f = Fence::new();
        let cfg = FenceConfig { action: FenceAction::Hold, max_hor_m: Some(100.0), max_ver_m: Some(50.0) };
        let home = Vector3::new(10.0, 0.0, 0.0);
        assert_eq!(f.check(&cfg, &home, &Vector3::new(109.0, 0.0, -49.0)), Ok(()));
        assert_eq!(f.check(&cfg, &home, &Vector3::new(111.0, 0.0, -5.0)), Err(FenceViolation::MaxHorizontal));
        assert_eq!(f.check(&cfg, &home, &Vector3::new(0.0, 0.0, -51.0)), Err(FenceViolation::MaxVertical));
        assert_eq!(
            f.check(&cfg, &home, &Vector3::new(f32::NAN, 0.0, -5.0)),
            Err(FenceViolation::OutsideInclusion)
        );
        let off = FenceConfig { max_hor_m: None, max_ver_m: None, ..cfg };
        assert_eq!(f.check(&off, &home, &Vector3::new(5000.0, 0.0, -200.0)), Ok(()));
        assert!(!f.is_active(&off) && f.is_active(&cfg));
    }

    #[test]
    fn bad_shapes_are_refused_and_the_fence_is_unchanged() {
        let mut f = Fence::new();
        assert_eq!(
            f.push_polygon(FenceKind::Inclusion, &[v(0.0, 0.0), v(1.0, 0.0)]),
            Err(FenceError::TooFewVertices)
        );
        assert_eq!(
            f.push_polygon(FenceKind::Inclusion, &[v(0.0, 0.0), v(f32::NAN, 0.0), v(0.0, 1.0)]),
            Err(FenceError::NotFinite)
        );
        assert_eq!(
            f.push_polygon(FenceKind::Inclusion, &[v(0.0, 0.0), v(2.0e4, 0.0), v(0.0, 1.0)]),
            Err(FenceError::TooFar)
        );
        // A bow tie: edges cross.
        assert_eq!(
            f.push_polygon(FenceKind::Inclusion, &[v(0.0, 0.0), v(10.0, 10.0), v(10.0, 0.0), v(0.0, 10.0)]),
            Err(FenceError::Degenerate)
        );
        assert_eq!(
            f.push_polygon(FenceKind::Inclusion, &[v(0.0, 0.0), v(5.0, 0.0), v(10.0, 0.0)]),
            Err(FenceError::Degenerate)
        );
        assert_eq!(f.push_circle(FenceKind::Exclusion, v(0.0, 0.0), 0.0), Err(FenceError::Radius));
        assert_eq!(
            f.push_circle(FenceKind::Exclusion, v(0.0, 0.0), f32::INFINITY),
            Err(FenceError::NotFinite)
        );
        assert!(f.is_empty());
        // Capacity: 8 shapes, 64 vertices.
        for _ in 0..FENCE_MAX_SHAPES {
            f.push_circle(FenceKind::Exclusion, v(0.0, 0.0), 1.0).unwrap();
        }
        assert_eq!(f.push_circle(FenceKind::Exclusion, v(0.0, 0.0), 1.0), Err(FenceError::TooManyShapes));
        let mut g = Fence::new();
        let ring: std::vec::Vec<_> = (0..40)
            .map(|k| {
                let a = k as f32 * core::f32::consts::TAU / 40.0;
                v(100.0 * libm::cosf(a), 100.0 * libm::sinf(a))
            })
            .collect();
        g.push_polygon(FenceKind::Inclusion, &ring).unwrap();
        assert_eq!(g.push_polygon(FenceKind::Exclusion, &ring[..30]), Err(FenceError::TooManyVertices));
        assert_eq!(g.shapes().len(), 1);
        std::println!("Fence {} B, RallyPoints {} B", size_of::<Fence>(), size_of::<RallyPoints>());
        assert!(size_of::<Fence>() <= 64 * 8 + 8 * 20 + 16);
    }

    #[test]
    fn the_closest_of_home_and_the_rally_points_is_chosen() {
        let home = Vector3::zeros();
        let mut r = RallyPoints::new();
        assert_eq!(r.closest_safe_point(&home, &Vector3::new(100.0, 0.0, -10.0)), home, "none: home");
        r.push(Vector3::new(80.0, 0.0, -5.0)).unwrap();
        r.push(Vector3::new(0.0, 60.0, -5.0)).unwrap();
        assert_eq!(
            r.closest_safe_point(&home, &Vector3::new(100.0, 0.0, -10.0)),
            Vector3::new(80.0, 0.0, -5.0)
        );
        assert_eq!(
            r.closest_safe_point(&home, &Vector3::new(0.0, 50.0, -10.0)),
            Vector3::new(0.0, 60.0, -5.0)
        );
        assert_eq!(r.closest_safe_point(&home, &Vector3::new(10.0, 10.0, -10.0)), home, "home nearer");
        // Height does not count: a rally point straight below is at distance 0.
        assert_eq!(
            r.closest_safe_point(&home, &Vector3::new(80.0, 0.0, -60.0)),
            Vector3::new(80.0, 0.0, -5.0)
        );
        assert_eq!(r.push(Vector3::new(f32::NAN, 0.0, 0.0)), Err(FenceError::NotFinite));
        assert_eq!(r.push(Vector3::new(0.0, 0.0, -2000.0)), Err(FenceError::TooFar));
        for _ in 2..RALLY_CAPACITY {
            r.push(Vector3::new(1.0e3, 1.0e3, 0.0)).unwrap();
        }
        assert_eq!(r.push(Vector3::new(1.0, 1.0, 0.0)), Err(FenceError::TooManyRallyPoints));
    }

    #[test]
    fn gf_action_maps_px4_values_and_terminate_lands() {
        let mut p = Params::new();
        assert_eq!(FenceConfig::from_params(&p).action, FenceAction::Hold, "PX4's default: 2, hold");
        assert_eq!(FenceConfig::from_params(&p).max_hor_m, None);
        for (val, action) in [
            (0.0, FenceAction::None),
            (1.0, FenceAction::Warning),
            (2.0, FenceAction::Hold),
            (3.0, FenceAction::Rtl),
            (4.0, FenceAction::Land),
            (5.0, FenceAction::Land),
        ] {
            p.set(P::GF_ACTION, val).unwrap();
            assert_eq!(FenceConfig::from_params(&p).action, action, "GF_ACTION {val}");
        }
        p.set(P::GF_MAX_HOR_DIST, 100.0).unwrap();
        assert_eq!(FenceConfig::from_params(&p).max_hor_m, Some(100.0));
    }
}
