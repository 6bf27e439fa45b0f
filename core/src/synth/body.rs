//! A procedural, closed, skinned human body with the 22 SMPL-X body joints.
//!
//! The body is a set of closed parts (torso, neck, head, upper/lower arms, hands, thighs,
//! shins, feet), each a tube of superelliptic cross-section with domed caps, so every part
//! is watertight and consistently oriented (outward normals, counter-clockwise faces).
//! Vertices are skinned to the joints with linear blend skinning: the torso blends over
//! pelvis → spine1 → spine2 → spine3 by height, the limbs follow one joint each.
//!
//! Rest pose: standing, arms down, x forward, y left, z up, soles at z = 0, 1.72 m tall,
//! all rest joint rotations the identity. A [`Pose`] gives each joint's world rotation
//! relative to that rest pose and its world position.

use crate::mesh::vertex_normals;
use crate::skeleton::{NUM_BODY_JOINTS, VertexPart, joint};
use nalgebra::{Matrix3, Point3, Vector3};

/// World rotation (relative to the rest pose) and world position of each body joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    pub rotation: [Matrix3<f64>; NUM_BODY_JOINTS],
    pub position: [Point3<f64>; NUM_BODY_JOINTS],
}

/// Rest positions of the 22 joints (metres, x forward, y left, z up, soles at z = 0).
pub fn rest_joints() -> [Point3<f64>; NUM_BODY_JOINTS] {
    let p = Point3::new;
    [
        p(0.0, 0.0, 0.95),     // pelvis
        p(-0.01, 0.09, 0.87),  // left_hip
        p(-0.01, -0.09, 0.87), // right_hip
        p(-0.01, 0.0, 1.06),   // spine1
        p(0.0, 0.10, 0.49),    // left_knee
        p(0.0, -0.10, 0.49),   // right_knee
        p(-0.005, 0.0, 1.19),  // spine2
        p(-0.02, 0.10, 0.08),  // left_ankle
        p(-0.02, -0.10, 0.08), // right_ankle
        p(0.0, 0.0, 1.27),     // spine3
        p(0.12, 0.11, 0.025),  // left_foot
        p(0.12, -0.11, 0.025), // right_foot
        p(-0.01, 0.0, 1.49),   // neck
        p(-0.01, 0.07, 1.42),  // left_collar
        p(-0.01, -0.07, 1.42), // right_collar
        p(0.02, 0.0, 1.60),    // head
        p(-0.01, 0.18, 1.42),  // left_shoulder
        p(-0.01, -0.18, 1.42), // right_shoulder
        p(-0.02, 0.20, 1.14),  // left_elbow
        p(-0.02, -0.20, 1.14), // right_elbow
        p(-0.01, 0.21, 0.89),  // left_wrist
        p(-0.01, -0.21, 0.89), // right_wrist
    ]
}

/// The body's parts, in the order `part_of_vertex` indexes them.
pub const PART_NAMES: [&str; 15] = [
    "torso",
    "neck",
    "head",
    "left upper arm",
    "left forearm",
    "left hand",
    "left thigh",
    "left shin",
    "left foot",
    "right upper arm",
    "right forearm",
    "right hand",
    "right thigh",
    "right shin",
    "right foot",
];

/// Height of the ankle joint above the sole, metres.
pub const ANKLE_HEIGHT_M: f64 = 0.08;
/// Half the thickness of the hand (wrist centre to palm), metres.
pub const HAND_HALF_THICKNESS_M: f64 = 0.022;
/// Length of the hand from the wrist joint to the finger tips, metres.
pub const HAND_LENGTH_M: f64 = 0.17;

/// The skinned body mesh.
#[derive(Clone, Debug)]
pub struct BodyModel {
    pub rest_joints: [Point3<f64>; NUM_BODY_JOINTS],
    pub rest_vertices: Vec<Point3<f64>>,
    /// Outward rest normals, one per vertex.
    pub rest_normals: Vec<Vector3<f64>>,
    pub faces: Vec<[u32; 3]>,
    /// Up to two (joint, weight) influences per vertex; weights sum to 1.
    pub skin: Vec<[(u8, f32); 2]>,
    /// `vertex_part` labels (see [`VertexPart`]).
    pub vertex_part: Vec<u8>,
    /// Which part (index into the part list) each vertex belongs to.
    pub part_of_vertex: Vec<u8>,
}

/// One closed tube part before skinning.
struct Part {
    /// Start and end of the axis (rest, world).
    start: Point3<f64>,
    end: Point3<f64>,
    /// Unit "front" direction, perpendicular to the axis; the second lateral axis is
    /// `axis × front`.
    front: Vector3<f64>,
    /// Cross-section half-extents (along front, along axis × front) at normalised
    /// positions along the axis: (s, a, b), s increasing from 0 to 1.
    profile: Vec<(f64, f64, f64)>,
    /// Fraction of the length used by the domed caps at the start and the end.
    caps: (f64, f64),
    /// Superellipse exponent of the cross-section (2 = ellipse, larger = boxier).
    exponent: f64,
    rings: usize,
    segments: usize,
    skin: Skin,
    label: fn(rest: &Point3<f64>, normal: &Vector3<f64>) -> VertexPart,
}

enum Skin {
    Rigid(usize),
    /// Torso: blend over joints by height between the given knots (z, joint).
    ByHeight(Vec<(f64, usize)>),
}

fn no_label(_: &Point3<f64>, _: &Vector3<f64>) -> VertexPart {
    VertexPart::None
}

fn interp_profile(profile: &[(f64, f64, f64)], s: f64) -> (f64, f64) {
    let first = profile[0];
    if s <= first.0 {
        return (first.1, first.2);
    }
    for w in profile.windows(2) {
        let (s0, a0, b0) = w[0];
        let (s1, a1, b1) = w[1];
        if s <= s1 {
            let t = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
            return (a0 + (a1 - a0) * t, b0 + (b1 - b0) * t);
        }
    }
    let last = profile[profile.len() - 1];
    (last.1, last.2)
}

/// Signed superellipse coordinate: sign(c)·|c|^(2/n).
fn se(c: f64, n: f64) -> f64 {
    c.signum() * c.abs().powf(2.0 / n)
}

impl Part {
    /// Appends the part's vertices and faces.
    fn tessellate(&self, verts: &mut Vec<Point3<f64>>, faces: &mut Vec<[u32; 3]>) {
        let axis_v = self.end - self.start;
        let len = axis_v.norm();
        let u = axis_v / len;
        let e1 = (self.front - u * self.front.dot(&u)).normalize();
        let e2 = u.cross(&e1);
        let base = verts.len() as u32;
        // Pole at the start.
        verts.push(self.start);
        let ring_s = |k: usize| -> f64 { k as f64 / self.rings as f64 };
        for k in 1..self.rings {
            let s = ring_s(k);
            let (a, b) = interp_profile(&self.profile, s);
            let f = if s < self.caps.0 {
                let x = (self.caps.0 - s) / self.caps.0;
                (1.0 - x * x).max(0.0).sqrt()
            } else if s > 1.0 - self.caps.1 {
                let x = (s - (1.0 - self.caps.1)) / self.caps.1;
                (1.0 - x * x).max(0.0).sqrt()
            } else {
                1.0
            };
            let c = self.start + u * (s * len);
            for m in 0..self.segments {
                let th = std::f64::consts::TAU * m as f64 / self.segments as f64;
                let x = se(th.cos(), self.exponent) * a * f;
                let y = se(th.sin(), self.exponent) * b * f;
                verts.push(c + e1 * x + e2 * y);
            }
        }
        verts.push(self.end);
        let seg = self.segments as u32;
        let ring = |k: u32, m: u32| base + 1 + (k - 1) * seg + (m % seg);
        let last_pole = base + 1 + (self.rings as u32 - 1) * seg;
        // The lateral frame (e1, e2, u) is right-handed, so increasing θ turns
        // counter-clockwise seen from +u: faces below are outward for that winding.
        for m in 0..seg {
            faces.push([base, ring(1, m + 1), ring(1, m)]);
        }
        for k in 1..(self.rings as u32 - 1) {
            for m in 0..seg {
                let a = ring(k, m);
                let b = ring(k, m + 1);
                let c = ring(k + 1, m);
                let d = ring(k + 1, m + 1);
                faces.push([a, b, d]);
                faces.push([a, d, c]);
            }
        }
        let k = self.rings as u32 - 1;
        for m in 0..seg {
            faces.push([last_pole, ring(k, m), ring(k, m + 1)]);
        }
    }
}

fn parts(rest: &[Point3<f64>; NUM_BODY_JOINTS]) -> Vec<Part> {
    use joint::*;
    let x = Vector3::x();
    let z = Vector3::z();
    let mut out = Vec::new();
    // Torso: from below the pelvis to the base of the neck, blended by height.
    out.push(Part {
        start: Point3::new(-0.01, 0.0, 0.80),
        end: Point3::new(-0.01, 0.0, 1.53),
        front: x,
        profile: vec![
            (0.0, 0.10, 0.14),
            (0.15, 0.11, 0.165),
            (0.40, 0.10, 0.145),
            (0.62, 0.11, 0.155),
            (0.82, 0.10, 0.175),
            (1.0, 0.07, 0.09),
        ],
        caps: (0.12, 0.12),
        exponent: 2.3,
        rings: 44,
        segments: 48,
        skin: Skin::ByHeight(vec![
            (0.95, PELVIS),
            (1.06, SPINE1),
            (1.19, SPINE2),
            (1.30, SPINE3),
        ]),
        label: no_label,
    });
    // Neck and head.
    out.push(Part {
        start: rest[NECK] + Vector3::new(0.0, 0.0, -0.04),
        end: rest[HEAD],
        front: x,
        profile: vec![(0.0, 0.05, 0.055), (1.0, 0.05, 0.055)],
        caps: (0.2, 0.2),
        exponent: 2.0,
        rings: 10,
        segments: 20,
        skin: Skin::Rigid(NECK),
        label: no_label,
    });
    out.push(Part {
        start: rest[HEAD] + Vector3::new(0.0, 0.0, -0.08),
        end: rest[HEAD] + Vector3::new(0.0, 0.0, 0.13),
        front: x,
        profile: vec![(0.0, 0.09, 0.075), (0.6, 0.10, 0.083), (1.0, 0.09, 0.075)],
        caps: (0.5, 0.5),
        exponent: 2.0,
        rings: 26,
        segments: 32,
        skin: Skin::Rigid(HEAD),
        label: no_label,
    });
    for (side, sign) in [(0usize, 1.0f64), (1, -1.0)] {
        let (shoulder, elbow, wrist) = if side == 0 {
            (L_SHOULDER, L_ELBOW, L_WRIST)
        } else {
            (R_SHOULDER, R_ELBOW, R_WRIST)
        };
        let (hip, knee, ankle) = if side == 0 {
            (L_HIP, L_KNEE, L_ANKLE)
        } else {
            (R_HIP, R_KNEE, R_ANKLE)
        };
        let hand_label: fn(&Point3<f64>, &Vector3<f64>) -> VertexPart = if side == 0 {
            |_, n| {
                // Left palm faces medially (−y) in the rest pose.
                if n.y < -0.3 {
                    VertexPart::LeftHand
                } else {
                    VertexPart::None
                }
            }
        } else {
            |_, n| {
                if n.y > 0.3 {
                    VertexPart::RightHand
                } else {
                    VertexPart::None
                }
            }
        };
        let foot_label: fn(&Point3<f64>, &Vector3<f64>) -> VertexPart = if side == 0 {
            |p, n| {
                if p.z < 0.012 && n.z < -0.5 {
                    VertexPart::LeftFoot
                } else {
                    VertexPart::None
                }
            }
        } else {
            |p, n| {
                if p.z < 0.012 && n.z < -0.5 {
                    VertexPart::RightFoot
                } else {
                    VertexPart::None
                }
            }
        };
        let lateral = Vector3::new(0.0, sign, 0.0);
        out.push(Part {
            start: rest[shoulder] + Vector3::new(0.0, 0.0, 0.03),
            end: rest[elbow],
            front: x,
            profile: vec![(0.0, 0.05, 0.052), (1.0, 0.04, 0.042)],
            caps: (0.15, 0.12),
            exponent: 2.0,
            rings: 18,
            segments: 20,
            skin: Skin::Rigid(shoulder),
            label: no_label,
        });
        out.push(Part {
            start: rest[elbow],
            end: rest[wrist],
            front: x,
            profile: vec![(0.0, 0.04, 0.042), (1.0, 0.03, 0.034)],
            caps: (0.12, 0.1),
            exponent: 2.0,
            rings: 18,
            segments: 20,
            skin: Skin::Rigid(elbow),
            label: no_label,
        });
        // Hand: a flat paddle continuing the forearm; front = the palm normal axis is the
        // lateral direction (thickness), width along x.
        out.push(Part {
            start: rest[wrist],
            end: rest[wrist] + Vector3::new(0.0, 0.0, -HAND_LENGTH_M),
            front: lateral,
            profile: vec![
                (0.0, HAND_HALF_THICKNESS_M, 0.04),
                (0.5, HAND_HALF_THICKNESS_M, 0.046),
                (1.0, 0.015, 0.04),
            ],
            caps: (0.12, 0.2),
            exponent: 3.0,
            rings: 16,
            segments: 20,
            skin: Skin::Rigid(wrist),
            label: hand_label,
        });
        out.push(Part {
            start: rest[hip] + Vector3::new(0.0, 0.0, 0.05),
            end: rest[knee],
            front: x,
            profile: vec![(0.0, 0.085, 0.08), (1.0, 0.055, 0.052)],
            caps: (0.12, 0.1),
            exponent: 2.0,
            rings: 24,
            segments: 24,
            skin: Skin::Rigid(hip),
            label: no_label,
        });
        out.push(Part {
            start: rest[knee],
            end: rest[ankle],
            front: x,
            profile: vec![(0.0, 0.055, 0.052), (0.3, 0.058, 0.05), (1.0, 0.04, 0.036)],
            caps: (0.1, 0.08),
            exponent: 2.0,
            rings: 24,
            segments: 24,
            skin: Skin::Rigid(knee),
            label: no_label,
        });
        let a = rest[ankle];
        out.push(Part {
            start: Point3::new(a.x - 0.07, a.y + 0.005 * sign, 0.045),
            end: Point3::new(a.x + 0.20, a.y + 0.012 * sign, 0.045),
            front: z,
            profile: vec![(0.0, 0.045, 0.042), (0.5, 0.045, 0.05), (1.0, 0.03, 0.045)],
            caps: (0.12, 0.12),
            exponent: 5.0,
            rings: 22,
            segments: 24,
            skin: Skin::Rigid(ankle),
            label: foot_label,
        });
    }
    out
}

impl BodyModel {
    /// Builds the body (≈ 8 000 vertices).
    pub fn new() -> Self {
        let rest_joints = rest_joints();
        let mut rest_vertices = Vec::new();
        let mut faces = Vec::new();
        let mut skin = Vec::new();
        let mut part_of_vertex = Vec::new();
        let mut labels = Vec::new();
        let all = parts(&rest_joints);
        for (pi, part) in all.iter().enumerate() {
            let v0 = rest_vertices.len();
            let f0 = faces.len();
            part.tessellate(&mut rest_vertices, &mut faces);
            let normals = vertex_normals(&rest_vertices[v0..], &faces[f0..], v0 as u32);
            for (k, p) in rest_vertices[v0..].iter().enumerate() {
                skin.push(match &part.skin {
                    Skin::Rigid(j) => [(*j as u8, 1.0), (*j as u8, 0.0)],
                    Skin::ByHeight(knots) => height_weights(knots, p.z),
                });
                part_of_vertex.push(pi as u8);
                labels.push((part.label)(p, &normals[k]) as u8);
            }
        }
        let rest_normals = vertex_normals(&rest_vertices, &faces, 0);
        Self {
            rest_joints,
            rest_vertices,
            rest_normals,
            faces,
            skin,
            vertex_part: labels,
            part_of_vertex,
        }
    }

    /// The body fitted to a skeleton's proportions: every bone of the SMPL-X tree takes
    /// the length `lengths[child]` (the distance from the child joint to its parent; the
    /// pelvis entry is unused), the ankles sit `ankle_height` above the soles, and the
    /// body's girth follows the hip and shoulder widths. The template's tessellation,
    /// faces, skinning and part labels are kept; its rest vertices are deformed: limb
    /// parts stretch along their bone and scale across it, the torso maps its heights
    /// piecewise-linearly between the spine joints, the feet stretch along their length
    /// and scale in height. `fitted(&template lengths, ANKLE_HEIGHT_M)` is the template.
    pub fn fitted(lengths: &[f64; NUM_BODY_JOINTS], ankle_height: f64) -> Self {
        use crate::skeleton::BODY_JOINT_PARENTS;
        use joint::*;
        let template = Self::new();
        let rest0 = template.rest_joints;
        let len0 = Self::bone_lengths(&rest0);
        let ratio: [f64; NUM_BODY_JOINTS] = std::array::from_fn(|c| {
            if len0[c] > 1e-9 && lengths[c].is_finite() && lengths[c] > 0.0 {
                (lengths[c] / len0[c]).clamp(0.6, 1.6)
            } else {
                1.0
            }
        });
        let width = |a: &[Point3<f64>; NUM_BODY_JOINTS], l: usize, r: usize| (a[l] - a[r]).norm();
        let mut rest = rest0;
        for c in 1..NUM_BODY_JOINTS {
            let Some(p) = BODY_JOINT_PARENTS[c] else {
                continue;
            };
            let d = rest0[c] - rest0[p];
            rest[c] = rest[p]
                + if c == L_FOOT || c == R_FOOT {
                    // The foot bone stretches along the ground only; its height is the
                    // ankle's.
                    Vector3::new(
                        d.x * ratio[c],
                        d.y * ratio[c],
                        d.z * ankle_height / ANKLE_HEIGHT_M,
                    )
                } else {
                    d * ratio[c]
                };
        }
        // Soles on z = 0: ankles `ankle_height` up.
        let lift = ankle_height - (rest[L_ANKLE].z + rest[R_ANKLE].z) / 2.0;
        for p in &mut rest {
            p.z += lift;
        }
        let girth = (0.5
            * (width(&rest, L_HIP, R_HIP) / width(&rest0, L_HIP, R_HIP)
                + width(&rest, L_SHOULDER, R_SHOULDER) / width(&rest0, L_SHOULDER, R_SHOULDER)))
        .clamp(0.8, 1.25);
        let knots0 = [
            rest0[PELVIS].z,
            rest0[SPINE1].z,
            rest0[SPINE2].z,
            rest0[SPINE3].z,
            rest0[NECK].z,
        ];
        let knots = [
            rest[PELVIS].z,
            rest[SPINE1].z,
            rest[SPINE2].z,
            rest[SPINE3].z,
            rest[NECK].z,
        ];
        let torso_z = |z: f64| -> f64 {
            let k = if z <= knots0[1] {
                0
            } else if z <= knots0[2] {
                1
            } else if z <= knots0[3] {
                2
            } else {
                3
            };
            let t = (z - knots0[k]) / (knots0[k + 1] - knots0[k]);
            knots[k] + t * (knots[k + 1] - knots[k])
        };
        // The bone each rigid part runs along (its joint → this child).
        let child_of = |j: usize| -> Option<usize> {
            match j {
                L_HIP => Some(L_KNEE),
                R_HIP => Some(R_KNEE),
                L_KNEE => Some(L_ANKLE),
                R_KNEE => Some(R_ANKLE),
                L_SHOULDER => Some(L_ELBOW),
                R_SHOULDER => Some(R_ELBOW),
                L_ELBOW => Some(L_WRIST),
                R_ELBOW => Some(R_WRIST),
                NECK => Some(HEAD),
                _ => None,
            }
        };
        let rest_vertices: Vec<Point3<f64>> = template
            .rest_vertices
            .iter()
            .zip(&template.skin)
            .map(|(v, infl)| {
                let j = infl[0].0 as usize;
                let d = v - rest0[j];
                match j {
                    PELVIS | SPINE1 | SPINE2 | SPINE3 => Point3::new(
                        rest[PELVIS].x + girth * (v.x - rest0[PELVIS].x),
                        rest[PELVIS].y + girth * (v.y - rest0[PELVIS].y),
                        torso_z(v.z),
                    ),
                    L_ANKLE | R_ANKLE => {
                        let f = if j == L_ANKLE { L_FOOT } else { R_FOOT };
                        rest[j]
                            + Vector3::new(
                                d.x * ratio[f],
                                d.y * girth,
                                d.z * ankle_height / ANKLE_HEIGHT_M,
                            )
                    }
                    _ => match child_of(j) {
                        Some(c) => {
                            let u = (rest0[c] - rest0[j]).normalize();
                            let a = d.dot(&u);
                            rest[j] + u * (a * ratio[c]) + (d - u * a) * girth
                        }
                        None => rest[j] + d * girth,
                    },
                }
            })
            .collect();
        let rest_normals = vertex_normals(&rest_vertices, &template.faces, 0);
        Self {
            rest_joints: rest,
            rest_vertices,
            rest_normals,
            ..template
        }
    }

    /// Length of each joint's bone to its parent (0 for the pelvis).
    pub fn bone_lengths(joints: &[Point3<f64>; NUM_BODY_JOINTS]) -> [f64; NUM_BODY_JOINTS] {
        std::array::from_fn(|c| {
            crate::skeleton::BODY_JOINT_PARENTS[c].map_or(0.0, |p| (joints[c] - joints[p]).norm())
        })
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.rest_vertices.len()
    }

    /// The rest pose itself (identity rotations, rest positions).
    pub fn rest_pose(&self) -> Pose {
        Pose {
            rotation: [Matrix3::identity(); NUM_BODY_JOINTS],
            position: self.rest_joints,
        }
    }

    /// Linear blend skinning: posed world vertices for `pose`.
    pub fn skin(&self, pose: &Pose) -> Vec<Point3<f64>> {
        self.rest_vertices
            .iter()
            .zip(&self.skin)
            .map(|(v, infl)| {
                let mut acc = Vector3::zeros();
                for &(j, w) in infl {
                    if w == 0.0 {
                        continue;
                    }
                    let j = j as usize;
                    let local = v - self.rest_joints[j];
                    let p = pose.rotation[j] * local + pose.position[j].coords;
                    acc += p * f64::from(w);
                }
                Point3::from(acc)
            })
            .collect()
    }
}

impl Default for BodyModel {
    fn default() -> Self {
        Self::new()
    }
}

fn height_weights(knots: &[(f64, usize)], z: f64) -> [(u8, f32); 2] {
    let first = knots[0];
    if z <= first.0 {
        return [(first.1 as u8, 1.0), (first.1 as u8, 0.0)];
    }
    for w in knots.windows(2) {
        let (z0, j0) = w[0];
        let (z1, j1) = w[1];
        if z <= z1 {
            let t = ((z - z0) / (z1 - z0)) as f32;
            return [(j0 as u8, 1.0 - t), (j1 as u8, t)];
        }
    }
    let last = knots[knots.len() - 1];
    [(last.1 as u8, 1.0), (last.1 as u8, 0.0)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn vertex_count_in_range() {
        let b = BodyModel::new();
        let n = b.num_vertices();
        assert!((6000..=12000).contains(&n), "{n} vertices");
    }

    #[test]
    fn every_part_is_closed_and_outward() {
        let b = BodyModel::new();
        // Closed: every undirected edge is used by exactly two faces, once each way.
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for f in &b.faces {
            for k in 0..3 {
                let (a, c) = (f[k], f[(k + 1) % 3]);
                *edges.entry((a, c)).or_default() += 1;
            }
        }
        for (&(a, c), &n) in &edges {
            assert_eq!(n, 1, "directed edge {a}->{c} used {n} times");
            assert_eq!(edges.get(&(c, a)), Some(&1), "edge {a}-{c} has no twin");
        }
        // Outward: the signed volume of each part is positive.
        let nparts = *b.part_of_vertex.iter().max().unwrap_or(&0) as usize + 1;
        let mut vol = vec![0.0; nparts];
        for f in &b.faces {
            let [p, q, r] = f.map(|i| b.rest_vertices[i as usize].coords);
            vol[b.part_of_vertex[f[0] as usize] as usize] += p.dot(&q.cross(&r)) / 6.0;
        }
        for (i, v) in vol.iter().enumerate() {
            assert!(*v > 0.0, "part {i} volume {v}");
        }
        let total: f64 = vol.iter().sum();
        // A 1.72 m adult's body is ~0.06–0.08 m³; overlaps at joints make ours a bit more.
        assert!((0.04..0.12).contains(&total), "body volume {total} m³");
    }

    #[test]
    fn soles_and_palms_are_labelled() {
        let b = BodyModel::new();
        let count = |p: VertexPart| b.vertex_part.iter().filter(|&&v| v == p as u8).count();
        for p in [
            VertexPart::LeftFoot,
            VertexPart::RightFoot,
            VertexPart::LeftHand,
            VertexPart::RightHand,
        ] {
            assert!(count(p) >= 20, "{p:?}: {}", count(p));
        }
        // Soles lie on the ground in the rest pose.
        for (v, &l) in b.rest_vertices.iter().zip(&b.vertex_part) {
            if l == VertexPart::LeftFoot as u8 || l == VertexPart::RightFoot as u8 {
                assert!(v.z.abs() < 0.012, "sole vertex at z = {}", v.z);
            }
        }
        let min_z = b
            .rest_vertices
            .iter()
            .map(|v| v.z)
            .fold(f64::INFINITY, f64::min);
        assert!(min_z.abs() < 1e-3, "lowest vertex at {min_z}");
        let max_z = b
            .rest_vertices
            .iter()
            .map(|v| v.z)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!((1.65..1.80).contains(&max_z), "height {max_z}");
    }

    #[test]
    fn skinning_rest_pose_is_identity_and_rigid_motion_is_rigid() {
        let b = BodyModel::new();
        let v = b.skin(&b.rest_pose());
        for (a, c) in v.iter().zip(&b.rest_vertices) {
            assert!((a - c).norm() < 1e-6);
        }
        // Rotating every joint by the same R about the origin rotates the whole body.
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 1.1).into_inner();
        let mut pose = b.rest_pose();
        for j in 0..NUM_BODY_JOINTS {
            pose.rotation[j] = r;
            pose.position[j] = Point3::from(r * b.rest_joints[j].coords);
        }
        let v = b.skin(&pose);
        for (a, c) in v.iter().zip(&b.rest_vertices) {
            assert!((a.coords - r * c.coords).norm() < 1e-6);
        }
    }
}
