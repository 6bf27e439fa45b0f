//! Planar polygon primitives: the terrain as data the user can edit.
//!
//! A [`PlanarPolygon`] is a plane (an origin and two orthonormal in-plane axes `u`, `v`;
//! normal `u × v`, pointing to the free side) and a simple polygon outline in that plane's
//! 2D frame, counter-clockwise seen from the normal. Outlines may be concave; **holes are
//! not represented** (an outline is the outer boundary only). Polygons that bound a solid
//! (a box: a top and its walls, optionally a bottom) share a [`SolidId`], so exporters can
//! close them.
//!
//! Every change goes through [`PrimitiveSet::apply`], which returns the edit that undoes
//! it: undo/redo is data, and the studio's command stack stores these.

use super::polygon::{self, Polygon2};
use crate::mesh::TriangleMesh;
use nalgebra::{Point3, Rotation3, Unit, Vector3};
use serde::{Deserialize, Serialize};

/// Stable identity of a polygon within its set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PrimitiveId(pub u32);

/// Identity of a closed solid (a group of polygons).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SolidId(pub u32);

/// What a polygon is, as far as the fit could tell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum SurfaceKind {
    /// The dominant support plane.
    Ground,
    /// A horizontal surface above the ground (a box top, a step).
    Top,
    /// A vertical surface.
    Wall,
    #[default]
    Other,
}

impl SurfaceKind {
    /// As the studio lists it.
    pub fn label(self) -> &'static str {
        match self {
            SurfaceKind::Ground => "ground",
            SurfaceKind::Top => "top",
            SurfaceKind::Wall => "wall",
            SurfaceKind::Other => "surface",
        }
    }
}

/// A plane and a simple polygon in it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanarPolygon {
    pub id: PrimitiveId,
    /// A point on the plane: the 2D frame's origin.
    pub origin: Point3<f64>,
    /// In-plane unit axes; `u × v` is the normal (towards free space).
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
    /// Outline, counter-clockwise seen from the normal, in (u, v) coordinates.
    pub outline: Polygon2,
    pub kind: SurfaceKind,
    pub solid: Option<SolidId>,
}

impl PlanarPolygon {
    /// A polygon on the plane through `origin` with unit `normal`, outline in a frame whose
    /// `u` axis is the projection of `u_hint` (or any perpendicular when degenerate).
    pub fn new(
        id: PrimitiveId,
        origin: Point3<f64>,
        normal: Vector3<f64>,
        u_hint: Vector3<f64>,
        outline: Polygon2,
    ) -> Self {
        let n = normal.normalize();
        let mut u = u_hint - n * u_hint.dot(&n);
        if u.norm() < 1e-9 {
            u = n.cross(&Vector3::x());
            if u.norm() < 1e-9 {
                u = n.cross(&Vector3::y());
            }
        }
        let u = u.normalize();
        let v = n.cross(&u);
        let mut p = Self {
            id,
            origin,
            u,
            v,
            outline,
            kind: SurfaceKind::Other,
            solid: None,
        };
        p.outline.make_ccw();
        p
    }

    /// Unit normal (towards free space).
    pub fn normal(&self) -> Vector3<f64> {
        self.u.cross(&self.v)
    }

    /// Plane offset `d` in `n·x = d`.
    pub fn offset(&self) -> f64 {
        self.normal().dot(&self.origin.coords)
    }

    /// World position of an outline point.
    pub fn to_world(&self, p: [f64; 2]) -> Point3<f64> {
        self.origin + self.u * p[0] + self.v * p[1]
    }

    /// In-plane coordinates of a world point (projected onto the plane).
    pub fn to_plane(&self, p: &Point3<f64>) -> [f64; 2] {
        let d = p - self.origin;
        [d.dot(&self.u), d.dot(&self.v)]
    }

    /// Signed distance of a world point to the (infinite) plane.
    pub fn plane_distance(&self, p: &Point3<f64>) -> f64 {
        (p - self.origin).dot(&self.normal())
    }

    /// Outline vertices in world coordinates.
    pub fn world_outline(&self) -> Vec<Point3<f64>> {
        self.outline
            .points
            .iter()
            .map(|p| self.to_world(*p))
            .collect()
    }

    /// Area, m² (or π³ units²).
    pub fn area(&self) -> f64 {
        self.outline.area()
    }

    /// Centroid of the outline, world.
    pub fn centroid(&self) -> Point3<f64> {
        self.to_world(self.outline.centroid())
    }

    /// Triangulated (ear clipping), faces oriented with the normal.
    pub fn triangulate(&self) -> TriangleMesh {
        let tris = self.outline.triangulate();
        TriangleMesh {
            vertices: self.world_outline(),
            faces: tris,
        }
    }

    /// Re-expresses the outline in a new frame on the same plane (used after merges).
    fn reframe(&mut self, origin: Point3<f64>, u: Vector3<f64>, v: Vector3<f64>) {
        let world = self.world_outline();
        self.origin = origin;
        self.u = u;
        self.v = v;
        self.outline.points = world.iter().map(|p| self.to_plane(p)).collect();
    }
}

/// A closed group of polygons.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solid {
    pub id: SolidId,
    pub faces: Vec<PrimitiveId>,
}

/// The terrain: polygons and the solids they bound.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct PrimitiveSet {
    pub polygons: Vec<PlanarPolygon>,
    pub solids: Vec<Solid>,
    next_polygon: u32,
    next_solid: u32,
}

/// One change to a [`PrimitiveSet`]; applying it returns its inverse.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PrimitiveEdit {
    /// Move outline vertex `index` of `id` to `to` (plane coordinates).
    MoveVertex {
        id: PrimitiveId,
        index: usize,
        to: [f64; 2],
    },
    /// Replace the outline of `id`.
    SetOutline { id: PrimitiveId, outline: Polygon2 },
    /// Move the plane of `id` (and its outline) by `offset`.
    Translate {
        id: PrimitiveId,
        offset: Vector3<f64>,
    },
    /// Rotate the plane of `id` by `angle` (radians) about `axis` through `pivot`.
    Rotate {
        id: PrimitiveId,
        axis: Vector3<f64>,
        angle: f64,
        pivot: Point3<f64>,
    },
    /// Insert a polygon (its id must be unused).
    Add { polygon: PlanarPolygon },
    /// Remove a polygon (and from its solid).
    Delete { id: PrimitiveId },
    /// Replace `a` and `b` by one polygon on `a`'s plane covering both outlines.
    Merge { a: PrimitiveId, b: PrimitiveId },
    /// Extrude `id` by `depth` against its normal into a closed prism (walls + bottom).
    Extrude { id: PrimitiveId, depth: f64 },
    /// Set or clear the solid a polygon belongs to.
    SetSolid {
        id: PrimitiveId,
        solid: Option<SolidId>,
    },
    /// Several edits as one step (applied in order, undone in reverse).
    Batch(Vec<PrimitiveEdit>),
}

/// Why an edit could not be applied (nothing was changed).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EditError {
    #[error("no polygon with id {0:?}")]
    NoSuchPolygon(PrimitiveId),
    #[error("polygon {id:?} has {len} outline vertices; vertex {index} does not exist")]
    NoSuchVertex {
        id: PrimitiveId,
        index: usize,
        len: usize,
    },
    #[error("polygon id {0:?} is already used")]
    DuplicateId(PrimitiveId),
    #[error("the outline would not be a simple polygon with at least 3 vertices and positive area")]
    BadOutline,
    #[error("extrusion depth must be positive and finite, found {0}")]
    BadDepth(f64),
    #[error("cannot merge a polygon with itself ({0:?})")]
    SelfMerge(PrimitiveId),
    #[error("rotation axis must be non-zero and finite")]
    BadAxis,
}

impl PrimitiveSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A fresh polygon id.
    pub fn allocate_id(&mut self) -> PrimitiveId {
        let id = PrimitiveId(self.next_polygon);
        self.next_polygon += 1;
        id
    }

    /// A fresh solid id.
    pub fn allocate_solid(&mut self) -> SolidId {
        let id = SolidId(self.next_solid);
        self.next_solid += 1;
        id
    }

    /// The polygon with `id`.
    pub fn get(&self, id: PrimitiveId) -> Option<&PlanarPolygon> {
        self.polygons.iter().find(|p| p.id == id)
    }

    fn index(&self, id: PrimitiveId) -> Result<usize, EditError> {
        self.polygons
            .iter()
            .position(|p| p.id == id)
            .ok_or(EditError::NoSuchPolygon(id))
    }

    /// Inserts a polygon built elsewhere (ids are kept ahead of it).
    pub fn insert(&mut self, polygon: PlanarPolygon) -> Result<(), EditError> {
        if self.get(polygon.id).is_some() {
            return Err(EditError::DuplicateId(polygon.id));
        }
        self.next_polygon = self.next_polygon.max(polygon.id.0 + 1);
        if let Some(s) = polygon.solid {
            self.next_solid = self.next_solid.max(s.0 + 1);
            match self.solids.iter_mut().find(|x| x.id == s) {
                Some(solid) => {
                    if !solid.faces.contains(&polygon.id) {
                        solid.faces.push(polygon.id);
                    }
                }
                None => self.solids.push(Solid {
                    id: s,
                    faces: vec![polygon.id],
                }),
            }
        }
        self.polygons.push(polygon);
        Ok(())
    }

    fn remove(&mut self, id: PrimitiveId) -> Result<PlanarPolygon, EditError> {
        let i = self.index(id)?;
        let p = self.polygons.remove(i);
        for s in &mut self.solids {
            s.faces.retain(|f| *f != id);
        }
        self.solids.retain(|s| !s.faces.is_empty());
        Ok(p)
    }

    /// Applies `edit`; on success returns the edit that undoes it, on error changes nothing.
    pub fn apply(&mut self, edit: &PrimitiveEdit) -> Result<PrimitiveEdit, EditError> {
        match edit {
            PrimitiveEdit::MoveVertex { id, index, to } => {
                let i = self.index(*id)?;
                let p = &self.polygons[i];
                let len = p.outline.points.len();
                if *index >= len {
                    return Err(EditError::NoSuchVertex {
                        id: *id,
                        index: *index,
                        len,
                    });
                }
                let mut outline = p.outline.clone();
                let old = outline.points[*index];
                outline.points[*index] = *to;
                if !outline.is_valid() {
                    return Err(EditError::BadOutline);
                }
                self.polygons[i].outline = outline;
                Ok(PrimitiveEdit::MoveVertex {
                    id: *id,
                    index: *index,
                    to: old,
                })
            }
            PrimitiveEdit::SetOutline { id, outline } => {
                let i = self.index(*id)?;
                let mut o = outline.clone();
                if !o.is_valid() {
                    return Err(EditError::BadOutline);
                }
                o.make_ccw();
                let old = std::mem::replace(&mut self.polygons[i].outline, o);
                Ok(PrimitiveEdit::SetOutline {
                    id: *id,
                    outline: old,
                })
            }
            PrimitiveEdit::Translate { id, offset } => {
                let i = self.index(*id)?;
                self.polygons[i].origin += offset;
                Ok(PrimitiveEdit::Translate {
                    id: *id,
                    offset: -offset,
                })
            }
            PrimitiveEdit::Rotate {
                id,
                axis,
                angle,
                pivot,
            } => {
                let i = self.index(*id)?;
                let axis_u = Unit::try_new(*axis, 1e-12).ok_or(EditError::BadAxis)?;
                if !angle.is_finite() {
                    return Err(EditError::BadAxis);
                }
                let r = Rotation3::from_axis_angle(&axis_u, *angle);
                let p = &mut self.polygons[i];
                p.origin = pivot + r * (p.origin - pivot);
                p.u = r * p.u;
                p.v = r * p.v;
                Ok(PrimitiveEdit::Rotate {
                    id: *id,
                    axis: *axis,
                    angle: -angle,
                    pivot: *pivot,
                })
            }
            PrimitiveEdit::Add { polygon } => {
                if !polygon.outline.is_valid() {
                    return Err(EditError::BadOutline);
                }
                self.insert(polygon.clone())?;
                Ok(PrimitiveEdit::Delete { id: polygon.id })
            }
            PrimitiveEdit::Delete { id } => {
                let p = self.remove(*id)?;
                Ok(PrimitiveEdit::Add { polygon: p })
            }
            PrimitiveEdit::SetSolid { id, solid } => {
                let i = self.index(*id)?;
                let p = self.remove(self.polygons[i].id)?;
                let old = p.solid;
                let mut p = p;
                p.solid = *solid;
                self.insert(p)?;
                Ok(PrimitiveEdit::SetSolid {
                    id: *id,
                    solid: old,
                })
            }
            PrimitiveEdit::Merge { a, b } => {
                if a == b {
                    return Err(EditError::SelfMerge(*a));
                }
                let pa = self.get(*a).ok_or(EditError::NoSuchPolygon(*a))?.clone();
                let pb = self.get(*b).ok_or(EditError::NoSuchPolygon(*b))?.clone();
                let b_in_a: Vec<[f64; 2]> =
                    pb.world_outline().iter().map(|p| pa.to_plane(p)).collect();
                let merged_outline = polygon::union(&pa.outline, &Polygon2::new(b_in_a))
                    .ok_or(EditError::BadOutline)?;
                let mut merged = pa.clone();
                merged.id = self.allocate_id();
                merged.outline = merged_outline;
                let origin = merged.centroid();
                let (u, v) = (merged.u, merged.v);
                merged.reframe(origin, u, v);
                let edit = PrimitiveEdit::Batch(vec![
                    PrimitiveEdit::Delete { id: *a },
                    PrimitiveEdit::Delete { id: *b },
                    PrimitiveEdit::Add { polygon: merged },
                ]);
                self.apply(&edit)
            }
            PrimitiveEdit::Extrude { id, depth } => {
                if !(depth.is_finite() && *depth > 0.0) {
                    return Err(EditError::BadDepth(*depth));
                }
                let top = self.get(*id).ok_or(EditError::NoSuchPolygon(*id))?.clone();
                let solid = top.solid.unwrap_or_else(|| self.allocate_solid());
                let n = top.normal();
                let mut edits = vec![PrimitiveEdit::SetSolid {
                    id: *id,
                    solid: Some(solid),
                }];
                // Bottom: the same outline, mirrored so it faces away (−n).
                let world = top.world_outline();
                let mut bottom = PlanarPolygon::new(
                    self.allocate_id(),
                    top.origin - n * *depth,
                    -n,
                    top.u,
                    Polygon2::new(Vec::new()),
                );
                bottom.outline = Polygon2::new(
                    world
                        .iter()
                        .map(|p| bottom.to_plane(&(p - n * *depth)))
                        .collect(),
                );
                bottom.outline.make_ccw();
                bottom.solid = Some(solid);
                bottom.kind = SurfaceKind::Other;
                edits.push(PrimitiveEdit::Add { polygon: bottom });
                // Walls: one rectangle per outline edge, facing outwards.
                let k = world.len();
                for e in 0..k {
                    let (p0, p1) = (world[e], world[(e + 1) % k]);
                    let along = p1 - p0;
                    if along.norm() < 1e-9 {
                        continue;
                    }
                    // Outline is CCW about n, so the outward wall normal is along × n.
                    let out = along.cross(&n).normalize();
                    let mut wall = PlanarPolygon::new(
                        self.allocate_id(),
                        p0,
                        out,
                        along,
                        Polygon2::new(Vec::new()),
                    );
                    let corners = [p0, p1, p1 - n * *depth, p0 - n * *depth];
                    wall.outline =
                        Polygon2::new(corners.iter().map(|c| wall.to_plane(c)).collect());
                    wall.outline.make_ccw();
                    wall.kind = SurfaceKind::Wall;
                    wall.solid = Some(solid);
                    edits.push(PrimitiveEdit::Add { polygon: wall });
                }
                self.apply(&PrimitiveEdit::Batch(edits))
            }
            PrimitiveEdit::Batch(edits) => {
                let mut undo = Vec::with_capacity(edits.len());
                for e in edits {
                    match self.apply(e) {
                        Ok(inv) => undo.push(inv),
                        Err(err) => {
                            // Roll back what was applied so the set is unchanged.
                            for inv in undo.iter().rev() {
                                let _ = self.apply(inv);
                            }
                            return Err(err);
                        }
                    }
                }
                undo.reverse();
                Ok(PrimitiveEdit::Batch(undo))
            }
        }
    }

    /// All polygons triangulated into one mesh (faces oriented with each normal).
    pub fn to_mesh(&self) -> TriangleMesh {
        let mut m = TriangleMesh::default();
        for p in &self.polygons {
            m.append(&p.triangulate());
        }
        m
    }

    /// The polygons that are no face of a solid of the set (open sheets), in set order.
    pub fn open_polygons(&self) -> Vec<&PlanarPolygon> {
        let solids: std::collections::HashSet<SolidId> = self.solids.iter().map(|s| s.id).collect();
        self.polygons
            .iter()
            .filter(|p| p.solid.is_none_or(|s| !solids.contains(&s)))
            .collect()
    }

    /// Polygons of a solid.
    pub fn solid_faces(&self, id: SolidId) -> Vec<&PlanarPolygon> {
        self.polygons
            .iter()
            .filter(|p| p.solid == Some(id))
            .collect()
    }

    /// Signed distance to the nearest polygon's plane region, positive on the normal side
    /// (a convenience for tests and quality checks on simple scenes; the TSDF is the
    /// pipeline's distance).
    pub fn nearest_polygon(&self, p: &Point3<f64>) -> Option<(PrimitiveId, f64)> {
        self.polygons
            .iter()
            .map(|poly| {
                let q = poly.to_plane(p);
                let d_plane = poly.plane_distance(p);
                let d_out = poly.outline.distance_outside(q);
                (
                    poly.id,
                    d_plane.signum() * (d_plane * d_plane + d_out * d_out).sqrt(),
                )
            })
            .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(set: &mut PrimitiveSet, z: f64, half: f64) -> PrimitiveId {
        let id = set.allocate_id();
        let poly = PlanarPolygon::new(
            id,
            Point3::new(0.0, 0.0, z),
            Vector3::z(),
            Vector3::x(),
            Polygon2::new(vec![
                [-half, -half],
                [half, -half],
                [half, half],
                [-half, half],
            ]),
        );
        set.insert(poly).unwrap();
        id
    }

    fn roundtrip(set: &mut PrimitiveSet, edit: PrimitiveEdit) {
        let before = set.clone();
        let undo = set.apply(&edit).unwrap();
        assert_ne!(*set, before, "{edit:?} changed nothing");
        let redo = set.apply(&undo).unwrap();
        assert_eq!(set.polygons.len(), before.polygons.len());
        for (a, b) in set.polygons.iter().zip(&before.polygons) {
            assert_eq!(a.id, b.id);
            assert!((a.origin - b.origin).norm() < 1e-9, "{edit:?}");
            assert!((a.u - b.u).norm() < 1e-9 && (a.v - b.v).norm() < 1e-9);
            for (p, q) in a.outline.points.iter().zip(&b.outline.points) {
                assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9);
            }
        }
        // And redo brings the edit back.
        set.apply(&redo).unwrap();
        set.apply(&edit).ok();
    }

    #[test]
    fn every_edit_undoes_exactly() {
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        roundtrip(
            &mut set,
            PrimitiveEdit::MoveVertex {
                id: a,
                index: 2,
                to: [1.5, 1.2],
            },
        );
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        roundtrip(
            &mut set,
            PrimitiveEdit::Translate {
                id: a,
                offset: Vector3::new(0.1, 0.2, 0.3),
            },
        );
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        roundtrip(
            &mut set,
            PrimitiveEdit::Rotate {
                id: a,
                axis: Vector3::x(),
                angle: 0.2,
                pivot: Point3::new(0.0, 0.0, 0.0),
            },
        );
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        roundtrip(&mut set, PrimitiveEdit::Delete { id: a });
    }

    #[test]
    fn bad_edits_change_nothing() {
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        let before = set.clone();
        // A vertex moved across the opposite edge makes a self-intersecting outline.
        assert_eq!(
            set.apply(&PrimitiveEdit::MoveVertex {
                id: a,
                index: 0,
                to: [0.5, 2.0]
            }),
            Err(EditError::BadOutline)
        );
        assert!(
            set.apply(&PrimitiveEdit::MoveVertex {
                id: a,
                index: 9,
                to: [0.0, 0.0]
            })
            .is_err()
        );
        assert!(
            set.apply(&PrimitiveEdit::Delete {
                id: PrimitiveId(77)
            })
            .is_err()
        );
        assert!(
            set.apply(&PrimitiveEdit::Extrude { id: a, depth: -1.0 })
                .is_err()
        );
        // A batch that fails half-way rolls back.
        let batch = PrimitiveEdit::Batch(vec![
            PrimitiveEdit::Translate {
                id: a,
                offset: Vector3::z(),
            },
            PrimitiveEdit::Delete {
                id: PrimitiveId(77),
            },
        ]);
        assert!(set.apply(&batch).is_err());
        assert_eq!(set, before);
    }

    #[test]
    fn extrude_makes_a_closed_outward_prism() {
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.4, 0.5);
        let undo = set
            .apply(&PrimitiveEdit::Extrude { id: a, depth: 0.4 })
            .unwrap();
        assert_eq!(set.polygons.len(), 6);
        assert_eq!(set.solids.len(), 1);
        assert_eq!(set.solids[0].faces.len(), 6);
        let mesh = set.to_mesh();
        // Closed and outward: signed volume = 1 × 1 × 0.4 (vertices are duplicated per
        // face, so check the volume rather than edge twins).
        let vol: f64 = mesh
            .faces
            .iter()
            .map(|f| {
                let [p, q, r] = f.map(|i| mesh.vertices[i as usize].coords);
                p.dot(&q.cross(&r)) / 6.0
            })
            .sum();
        assert!((vol - 0.4).abs() < 1e-9, "volume {vol}");
        assert!((mesh.area() - (2.0 + 4.0 * 0.4)).abs() < 1e-9);
        set.apply(&undo).unwrap();
        assert_eq!(set.polygons.len(), 1);
        assert!(set.solids.is_empty());
    }

    #[test]
    fn merge_covers_both_and_undoes() {
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        let b = set.allocate_id();
        let pb = PlanarPolygon::new(
            b,
            Point3::new(1.5, 0.0, 0.01),
            Vector3::z(),
            Vector3::x(),
            Polygon2::new(vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]),
        );
        set.insert(pb).unwrap();
        let undo = set.apply(&PrimitiveEdit::Merge { a, b }).unwrap();
        assert_eq!(set.polygons.len(), 1);
        let area = set.polygons[0].area();
        // Union of [-1,1]² and [0.5,2.5]×[-1,1] = 3.5 × 2 = 7 (within the union's raster).
        assert!((area - 7.0).abs() < 0.1, "area {area}");
        set.apply(&undo).unwrap();
        assert_eq!(set.polygons.len(), 2);
        assert!(set.get(a).is_some() && set.get(b).is_some());
    }

    #[test]
    fn nearest_polygon_distance() {
        let mut set = PrimitiveSet::new();
        let a = square(&mut set, 0.0, 1.0);
        let (id, d) = set.nearest_polygon(&Point3::new(0.2, 0.3, 0.25)).unwrap();
        assert_eq!(id, a);
        assert!((d - 0.25).abs() < 1e-12);
        let (_, d) = set.nearest_polygon(&Point3::new(2.0, 0.0, -0.0)).unwrap();
        assert!((d.abs() - 1.0).abs() < 1e-12);
    }
}
