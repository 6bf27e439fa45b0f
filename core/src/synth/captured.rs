//! A scene from real motion capture: a [`MocapClip`] (22 SMPL-X joints per frame) becomes a
//! [`SceneMotion`] — the closed skinned body fitted to the skeleton's bone lengths, posed
//! from the joint positions, on terrain: the motion's own solids when it ships them
//! (holosoma's boxes), else boxes under the places where the feet rest above the ground,
//! plus the ground plane; contacts from where the soles and palms rest.
//!
//! Posing from positions: every bone's rotation is the smallest rotation that takes its
//! parent's rotated rest direction onto the captured direction (the twist comes from the
//! parent), corrected about the bone so that a bent knee or elbow keeps its hinge. The
//! torso's frame comes from the hip and shoulder lines. Feet take their heading and pitch
//! from the ankle → toe-base bone and lie flat while they are in stance (real captures put
//! toe markers where our template has none; flat soles are what the contacts need).

use super::body::{BodyModel, Pose};
use super::terrain::{Terrain, TerrainBox};
use super::{FPS, SceneMotion};
use crate::mocap::{Joints, MocapClip};
use crate::skeleton::ContactState;
use crate::skeleton::{NUM_BODY_JOINTS, VertexPart, joint};
use nalgebra::{Matrix3, Point3, Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Where the terrain comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum TerrainSource {
    /// The motion's own solids when it has them, else boxes under raised supports.
    Auto,
    /// The ground plane only.
    Flat,
    /// These solids (eight corners each, the motion's frame), plus the ground.
    Solids(Vec<[Point3<f64>; 8]>),
}

/// How a capture is cut and staged.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureOptions {
    pub terrain: TerrainSource,
    /// First frame, seconds into the capture.
    pub start_s: f64,
    /// Frames at [`FPS`] (`None`: to the end).
    pub frames: Option<usize>,
    /// Untouched boxes placed around the path (they are terrain: the scene stage should
    /// find them, the person never touches them).
    pub distractors: usize,
    pub seed: u64,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        Self {
            terrain: TerrainSource::Auto,
            start_s: 0.0,
            frames: None,
            distractors: 0,
            seed: 0,
        }
    }
}

/// What staging did, for the synth summary.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CaptureReport {
    pub source_fps: f64,
    pub source_frames: usize,
    pub frames: usize,
    /// Standing height of the fitted body (head top above the soles), m.
    pub body_height_m: f64,
    pub ankle_height_m: f64,
    /// Where the terrain came from: "motion", "supports" or "flat".
    pub terrain: String,
    pub boxes: usize,
    /// Top height of each box (the highest point of an inclined one), m.
    pub box_tops_m: Vec<f64>,
    pub distractors: usize,
    /// Frames with each contact (left foot, right foot, left hand, right hand).
    pub contact_frames: [usize; 4],
    pub notes: Vec<String>,
}

/// Why a capture cannot be staged.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("{name}: the cut starts at {start_s} s but the capture is {duration_s:.2} s long")]
    StartPastEnd {
        name: String,
        start_s: f64,
        duration_s: f64,
    },
    #[error("{name}: {frames} frames after the cut; at least 10 are needed")]
    TooShort { name: String, frames: usize },
    #[error("{name}: frame {frame}, joint {joint}: not a finite position")]
    NotFinite {
        name: String,
        frame: usize,
        joint: usize,
    },
}

/// Horizontal speed below which a limb counts as resting, m/s.
const REST_SPEED: f64 = 0.35;
/// A sole or palm within this of the surface under it rests on it, m.
const REST_GAP: f64 = 0.035;
/// A resting sole this far above the ground stands on something, m.
const RAISED_SUPPORT: f64 = 0.06;

/// Stages a capture: cut, resampled to [`FPS`], body fitted, posed, on its terrain, in the
/// export frame (x along the mean facing direction, origin on the ground under the first
/// pelvis, z up, ground z = 0).
pub fn capture_scene(
    clip: &MocapClip,
    options: &CaptureOptions,
) -> Result<(SceneMotion, BodyModel, CaptureReport), CaptureError> {
    let (joints, hand_tips) = cut(clip, options)?;
    let mut report = CaptureReport {
        source_fps: clip.fps,
        source_frames: clip.len(),
        frames: joints.len(),
        notes: clip.notes.clone(),
        ..Default::default()
    };

    // The motion's own solids (a ground slab among them is the ground plane itself).
    let solids: Vec<[Point3<f64>; 8]> = match &options.terrain {
        TerrainSource::Auto => clip.solids.clone(),
        TerrainSource::Flat => Vec::new(),
        TerrainSource::Solids(s) => s.clone(),
    };
    let boxes = motion_boxes(&solids, &mut report.notes);
    let has_terrain = !solids.is_empty();

    // Resting feet from the joints alone (the soles are fitted below).
    let n = joints.len();
    let speed = |k: usize| -> Vec<f64> {
        (0..n)
            .map(|f| {
                let a = joints[f.saturating_sub(2)][k];
                let b = joints[(f + 2).min(n - 1)][k];
                let dt = ((f + 2).min(n - 1) - f.saturating_sub(2)) as f64 / FPS;
                Vector3::new(b.x - a.x, b.y - a.y, 0.0).norm() / dt
            })
            .collect()
    };
    let ankles = [joint::L_ANKLE, joint::R_ANKLE];
    let foot_speed = [speed(joint::L_ANKLE), speed(joint::R_ANKLE)];
    let slow = |side: usize, f: usize| foot_speed[side][f] < REST_SPEED;

    // Ground and ankle height. With the motion's terrain, the ground is its z = 0 and the
    // ankle height is measured on the slow frames near it; else the ground is under the
    // lowest slow ankles at the template's ankle height.
    let (ground_z, ankle_height) = ground_and_ankle(&joints, &foot_speed, has_terrain);
    report.ankle_height_m = ankle_height;
    let joints: Vec<Joints> = joints
        .iter()
        .map(|j| j.map(|p| Point3::new(p.x, p.y, p.z - ground_z)))
        .collect();
    let hand_tips = hand_tips.map(|h| {
        h.iter()
            .map(|t| t.map(|p| Point3::new(p.x, p.y, p.z - ground_z)))
            .collect::<Vec<_>>()
    });

    // The body, fitted to the median bone lengths.
    let mut lengths = [0.0; NUM_BODY_JOINTS];
    for (c, l) in lengths.iter_mut().enumerate().skip(1) {
        let mut v: Vec<f64> = joints
            .iter()
            .map(|j| BodyModel::bone_lengths(j)[c])
            .collect();
        v.sort_by(f64::total_cmp);
        *l = v[v.len() / 2];
    }
    let body = BodyModel::fitted(&lengths, ankle_height);
    report.body_height_m = body
        .rest_vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::NEG_INFINITY, f64::max);

    // Terrain from supports: where a slow sole stays raised, a box holds it.
    let sole = |f: usize, side: usize| joints[f][ankles[side]].z - ankle_height;
    let mut terrain = Terrain { boxes };
    if !has_terrain && options.terrain == TerrainSource::Auto {
        terrain.boxes = support_boxes(&joints, &foot_speed, ankle_height);
        report.terrain = if terrain.boxes.is_empty() {
            "flat".into()
        } else {
            "supports".into()
        };
    } else {
        report.terrain = if has_terrain {
            "motion".into()
        } else {
            "flat".into()
        };
    }

    // Stance: slow and on the surface under the ankle.
    let stance: Vec<[bool; 2]> = (0..n)
        .map(|f| {
            std::array::from_fn(|side| {
                let a = joints[f][ankles[side]];
                let under = terrain.height_at(a.x, a.y);
                slow(side, f) && (sole(f, side) - under).abs() < REST_GAP + 0.02
            })
        })
        .collect();
    let flat_w: Vec<[f64; 2]> = (0..n)
        .map(|f| {
            std::array::from_fn(|side| {
                let r = 3usize;
                let lo = f.saturating_sub(r);
                let hi = (f + r).min(n - 1);
                (lo..=hi).filter(|&g| stance[g][side]).count() as f64 / (hi - lo + 1) as f64
            })
        })
        .collect();

    let poses: Vec<Pose> = (0..n)
        .map(|f| {
            pose_from_joints(
                &body,
                &joints[f],
                hand_tips.as_ref().map(|h| &h[f]),
                flat_w[f],
            )
        })
        .collect();
    let mut vertices: Vec<Vec<Point3<f64>>> = poses.par_iter().map(|p| body.skin(p)).collect();

    // Boxes built from supports must not swallow the body elsewhere.
    if report.terrain == "supports" {
        trim_boxes(&mut terrain, &vertices, &body, &stance);
    }
    report.boxes = terrain.boxes.len();
    report.box_tops_m = terrain.boxes.iter().map(|b| b.height).collect();

    // Contacts: soles and palms resting on the surface.
    let palm_speed = [speed(joint::L_WRIST), speed(joint::R_WRIST)];
    let contacts = rest_contacts(&vertices, &body, &terrain, &stance, &palm_speed);
    for c in &contacts {
        for (n, &on) in report.contact_frames.iter_mut().zip(c) {
            *n += usize::from(on);
        }
    }

    // Distractors, away from where the body goes.
    let path: Vec<Point3<f64>> = poses.iter().map(|p| p.position[joint::PELVIS]).collect();
    report.distractors = place_distractors(&mut terrain, &path, options.distractors, options.seed);

    // Export frame.
    let (poses, terrain) = to_export_frame(&poses, &terrain);
    vertices = poses.par_iter().map(|p| body.skin(p)).collect();
    Ok((
        SceneMotion {
            name: clip.name.clone(),
            terrain,
            poses,
            vertices,
            contacts,
        },
        body,
        report,
    ))
}

type Cut = (Vec<Joints>, Option<Vec<[Point3<f64>; 2]>>);

/// The capture resampled to [`FPS`] and cut to `options`' frames, checked finite.
fn cut(clip: &MocapClip, options: &CaptureOptions) -> Result<Cut, CaptureError> {
    let name = clip.name.clone();
    let full = clip.resampled(FPS);
    let duration_s = full.len().saturating_sub(1) as f64 / FPS;
    if options.start_s > duration_s || options.start_s < 0.0 {
        return Err(CaptureError::StartPastEnd {
            name,
            start_s: options.start_s,
            duration_s,
        });
    }
    let first = (options.start_s * FPS).round() as usize;
    let last = options
        .frames
        .map_or(full.len(), |n| (first + n).min(full.len()));
    let joints: Vec<Joints> = full.joints[first..last].to_vec();
    let hand_tips = full.hand_tips.as_ref().map(|h| h[first..last].to_vec());
    if joints.len() < 10 {
        return Err(CaptureError::TooShort {
            name,
            frames: joints.len(),
        });
    }
    for (f, j) in joints.iter().enumerate() {
        if let Some(k) = j
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(CaptureError::NotFinite {
                name,
                frame: first + f,
                joint: k,
            });
        }
    }
    Ok((joints, hand_tips))
}

/// The motion's own solids as terrain boxes; a slab over 8 m wide standing at the
/// ground is the ground plane itself (said in `notes`) and left out.
fn motion_boxes(solids: &[[Point3<f64>; 8]], notes: &mut Vec<String>) -> Vec<TerrainBox> {
    let mut boxes = Vec::new();
    for s in solids {
        let Some(b) = TerrainBox::from_corners(s) else {
            continue;
        };
        let is_ground = b.frame.is_none() && b.half_xy[0].min(b.half_xy[1]) > 4.0;
        if is_ground {
            notes.push(format!(
                "a {:.0} × {:.0} m slab with its top at z = {:.3} m is the ground plane",
                2.0 * b.half_xy[0],
                2.0 * b.half_xy[1],
                b.height
            ));
        } else {
            boxes.push(b);
        }
    }
    boxes
}

/// Per frame, which of the soles (in stance) and palms (slow) rest within [`REST_GAP`] of
/// the terrain: left foot, right foot, left hand, right hand.
fn rest_contacts(
    vertices: &[Vec<Point3<f64>>],
    body: &BodyModel,
    terrain: &Terrain,
    stance: &[[bool; 2]],
    palm_speed: &[Vec<f64>; 2],
) -> Vec<ContactState> {
    let n = vertices.len();
    (0..n)
        .map(|f| {
            let mut lowest = [f64::INFINITY; 4];
            for (v, &part) in vertices[f].iter().zip(&body.vertex_part) {
                let slot = match VertexPart::from_u8(part) {
                    Some(VertexPart::LeftFoot) => 0,
                    Some(VertexPart::RightFoot) => 1,
                    Some(VertexPart::LeftHand) => 2,
                    Some(VertexPart::RightHand) => 3,
                    _ => continue,
                };
                lowest[slot] = lowest[slot].min(terrain.distance(v));
            }
            ContactState([
                stance[f][0] && lowest[0].abs() < REST_GAP,
                stance[f][1] && lowest[1].abs() < REST_GAP,
                palm_speed[0][f] < REST_SPEED && lowest[2].abs() < REST_GAP,
                palm_speed[1][f] < REST_SPEED && lowest[3].abs() < REST_GAP,
            ])
        })
        .collect()
}

/// Up to `count` untouched boxes 1.3–3.3 m from the pelvis path, clear of it by a metre
/// and of the other boxes; returns how many were placed.
fn place_distractors(
    terrain: &mut Terrain,
    path: &[Point3<f64>],
    count: usize,
    seed: u64,
) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6469_7374_7261_6374);
    let mut placed = 0;
    for _ in 0..200 * count.max(1) {
        if placed == count {
            break;
        }
        let anchor = path[rng.random_range(0..path.len())];
        let ang = rng.random::<f64>() * std::f64::consts::TAU;
        let dist = 1.3 + 2.0 * rng.random::<f64>();
        let c = [anchor.x + dist * ang.cos(), anchor.y + dist * ang.sin()];
        let half = [
            0.15 + 0.3 * rng.random::<f64>(),
            0.15 + 0.3 * rng.random::<f64>(),
        ];
        let clear = 1.0 + half[0].hypot(half[1]);
        if path.iter().any(|p| (p.x - c[0]).hypot(p.y - c[1]) < clear) {
            continue;
        }
        if terrain.boxes.iter().any(|b| {
            (b.center_xy[0] - c[0]).hypot(b.center_xy[1] - c[1])
                < b.half_xy[0].hypot(b.half_xy[1]) + half[0].hypot(half[1]) + 0.2
        }) {
            continue;
        }
        let mut b = TerrainBox::aligned(
            c[0] - half[0],
            c[0] + half[0],
            c[1] - half[1],
            c[1] + half[1],
            0.2 + 0.6 * rng.random::<f64>(),
        );
        b.yaw = rng.random::<f64>() * std::f64::consts::PI;
        terrain.boxes.push(b);
        placed += 1;
    }
    placed
}

/// The ground height and the ankle height above the sole: with the motion's own terrain
/// the ground is its z = 0 and the ankle height the lower quartile of the slow ankles near
/// it; else the template's ankle height over the lowest slow ankles (5th percentile).
fn ground_and_ankle(
    joints: &[Joints],
    foot_speed: &[Vec<f64>; 2],
    has_terrain: bool,
) -> (f64, f64) {
    let ankles = [joint::L_ANKLE, joint::R_ANKLE];
    let slow = |side: usize, f: usize| foot_speed[side][f] < REST_SPEED;
    let mut ankle_z: Vec<f64> = Vec::new();
    for (f, js) in joints.iter().enumerate() {
        for (side, &a) in ankles.iter().enumerate() {
            if slow(side, f) {
                ankle_z.push(js[a].z);
            }
        }
    }
    if ankle_z.is_empty() {
        ankle_z = joints.iter().flat_map(|j| ankles.map(|a| j[a].z)).collect();
    }
    ankle_z.sort_by(f64::total_cmp);
    if has_terrain {
        let near: Vec<f64> = ankle_z
            .iter()
            .copied()
            .filter(|z| *z > 0.0 && *z < 0.2)
            .collect();
        let h = if near.is_empty() {
            super::body::ANKLE_HEIGHT_M
        } else {
            near[near.len() / 4]
        };
        (0.0, h.clamp(0.05, 0.13))
    } else {
        (
            percentile(&ankle_z, 0.05) - super::body::ANKLE_HEIGHT_M,
            super::body::ANKLE_HEIGHT_M,
        )
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// x along the mean facing direction, origin on the ground under the first pelvis.
pub(super) fn to_export_frame(poses: &[Pose], terrain: &Terrain) -> (Vec<Pose>, Terrain) {
    let mut facing = Vector3::zeros();
    for p in poses {
        let across = (p.position[joint::L_HIP] - p.position[joint::R_HIP])
            + (p.position[joint::L_SHOULDER] - p.position[joint::R_SHOULDER]);
        let f = across.cross(&Vector3::z());
        facing += Vector3::new(f.x, f.y, 0.0);
    }
    let yaw = facing.y.atan2(facing.x);
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), -yaw);
    let o = poses[0].position[joint::PELVIS];
    let origin = Vector3::new(o.x, o.y, 0.0);
    let to_export = |p: &Point3<f64>| Point3::from(rot * (p.coords - origin));
    let out = poses
        .iter()
        .map(|p| Pose {
            rotation: p.rotation.map(|r| rot.matrix() * r),
            position: p.position.map(|x| to_export(&x)),
        })
        .collect();
    let shift = rot * -origin;
    (out, terrain.transformed(-yaw, [shift.x, shift.y]))
}

/// Boxes under the places where a slow sole, the lower of the two, stays raised above the
/// ground for a while:
/// samples of (ankle xy, sole z) grouped when within 0.6 m and 5 cm of each other; each
/// group of ≥ 6 frames gives a box whose top is the group's median sole height and whose
/// footprint covers its feet (principal axes of the samples, heel and toes included).
fn support_boxes(
    joints: &[Joints],
    foot_speed: &[Vec<f64>; 2],
    ankle_height: f64,
) -> Vec<TerrainBox> {
    // The toe base's height above the sole, the template's scaled like the ankle's.
    let toe_height = 0.025 * ankle_height / super::body::ANKLE_HEIGHT_M;
    let mut samples: Vec<(Point3<f64>, Point3<f64>)> = Vec::new(); // (ankle, toe) with z = sole
    for (f, j) in joints.iter().enumerate() {
        // A support carries weight: only the lower foot (or both, level) rests on one; a
        // foot held still in the air while the other stands is not on anything.
        // A sole is as high as the lower of its heel (under the ankle) and its ball (under
        // the toe base): a dancer on tiptoe stands on the ground.
        let sole_of = |a: usize, t: usize| (j[a].z - ankle_height).min(j[t].z - toe_height);
        let lowest =
            sole_of(joint::L_ANKLE, joint::L_FOOT).min(sole_of(joint::R_ANKLE, joint::R_FOOT));
        for (side, (a, t)) in [
            (joint::L_ANKLE, joint::L_FOOT),
            (joint::R_ANKLE, joint::R_FOOT),
        ]
        .into_iter()
        .enumerate()
        {
            let sole = sole_of(a, t);
            if foot_speed[side][f] < REST_SPEED && sole > RAISED_SUPPORT && sole - lowest < 0.05 {
                samples.push((
                    Point3::new(j[a].x, j[a].y, sole),
                    Point3::new(j[t].x, j[t].y, sole),
                ));
            }
        }
    }
    // Single-linkage groups.
    let mut group: Vec<usize> = (0..samples.len()).collect();
    fn find(g: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while g[r] != r {
            r = g[r];
        }
        let mut k = i;
        while g[k] != r {
            let next = g[k];
            g[k] = r;
            k = next;
        }
        r
    }
    for i in 0..samples.len() {
        for k in (i + 1)..samples.len() {
            let (a, b) = (samples[i].0, samples[k].0);
            if (a.z - b.z).abs() < 0.05 && (a.x - b.x).hypot(a.y - b.y) < 0.6 {
                let (ri, rk) = (find(&mut group, i), find(&mut group, k));
                group[ri] = rk;
            }
        }
    }
    let mut members: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for i in 0..samples.len() {
        let r = find(&mut group, i);
        members.entry(r).or_default().push(i);
    }
    let mut out = Vec::new();
    for ids in members.values().filter(|m| m.len() >= 6) {
        let mut tops: Vec<f64> = ids.iter().map(|&i| samples[i].0.z).collect();
        tops.sort_by(f64::total_cmp);
        let top = tops[tops.len() / 2];
        // Footprint points: ankle, heel (behind the ankle) and toe of each sample.
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for &i in ids {
            let (a, t) = samples[i];
            let fwd = Vector3::new(t.x - a.x, t.y - a.y, 0.0)
                .try_normalize(1e-6)
                .unwrap_or_else(Vector3::x);
            pts.push([a.x, a.y]);
            pts.push([a.x - 0.09 * fwd.x, a.y - 0.09 * fwd.y]);
            pts.push([t.x + 0.07 * fwd.x, t.y + 0.07 * fwd.y]);
        }
        let m = pts
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
        let m = [m[0] / pts.len() as f64, m[1] / pts.len() as f64];
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in &pts {
            let (dx, dy) = (p[0] - m[0], p[1] - m[1]);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        let yaw = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let (s, c) = yaw.sin_cos();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &pts {
            let (dx, dy) = (p[0] - m[0], p[1] - m[1]);
            let l = [c * dx + s * dy, -s * dx + c * dy];
            for k in 0..2 {
                lo[k] = lo[k].min(l[k]);
                hi[k] = hi[k].max(l[k]);
            }
        }
        let margin = 0.08;
        let mid = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        out.push(TerrainBox {
            center_xy: [
                m[0] + c * mid[0] - s * mid[1],
                m[1] + s * mid[0] + c * mid[1],
            ],
            half_xy: [
                (hi[0] - lo[0]) / 2.0 + margin,
                (hi[1] - lo[1]) / 2.0 + margin,
            ],
            height: top,
            yaw,
            frame: None,
        });
    }
    out
}

/// Shrinks support boxes away from body vertices that sink more than 1 cm into them on
/// frames where those vertices do not rest on them (a swinging foot, a knee), up to ten
/// times per box.
fn trim_boxes(
    terrain: &mut Terrain,
    vertices: &[Vec<Point3<f64>>],
    body: &BodyModel,
    stance: &[[bool; 2]],
) {
    for b in &mut terrain.boxes {
        for _ in 0..10 {
            let mut worst: Option<(f64, Point3<f64>)> = None;
            for (f, verts) in vertices.iter().enumerate() {
                for (v, &part) in verts.iter().zip(&body.vertex_part) {
                    let resting = match VertexPart::from_u8(part) {
                        Some(VertexPart::LeftFoot) => stance[f][0],
                        Some(VertexPart::RightFoot) => stance[f][1],
                        _ => false,
                    };
                    if resting {
                        continue;
                    }
                    let d = b.signed_distance(v);
                    if d < -0.01 && worst.is_none_or(|(w, _)| d < w) {
                        worst = Some((d, *v));
                    }
                }
            }
            let Some((_, v)) = worst else { break };
            // Move the nearest side face in past the vertex.
            let (s, c) = b.yaw.sin_cos();
            let (dx, dy) = (v.x - b.center_xy[0], v.y - b.center_xy[1]);
            let l = [c * dx + s * dy, -s * dx + c * dy];
            let gaps = [b.half_xy[0] - l[0].abs(), b.half_xy[1] - l[1].abs()];
            let k = if gaps[0] < gaps[1] { 0 } else { 1 };
            let cut = gaps[k] + 0.01;
            if cut >= 2.0 * b.half_xy[k] - 0.1 {
                break;
            }
            b.half_xy[k] -= cut / 2.0;
            let sign = -l[k].signum();
            let shift = sign * cut / 2.0;
            let axis = if k == 0 { [c, s] } else { [-s, c] };
            b.center_xy[0] += axis[0] * shift;
            b.center_xy[1] += axis[1] * shift;
        }
    }
}

/// An orthonormal frame whose first column is `d` and whose second lies in the plane of
/// `d` and `s`.
fn frame(d: &Vector3<f64>, s: &Vector3<f64>) -> Matrix3<f64> {
    let a = d.normalize();
    let b = (s - a * s.dot(&a))
        .try_normalize(1e-9)
        .unwrap_or_else(|| any_perpendicular(&a));
    Matrix3::from_columns(&[a, b, a.cross(&b)])
}

fn any_perpendicular(a: &Vector3<f64>) -> Vector3<f64> {
    let t = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    a.cross(&t).normalize()
}

/// The smallest rotation taking unit `a` onto unit `b` (through `fallback_axis` when they
/// are opposite).
fn swing(a: &Vector3<f64>, b: &Vector3<f64>, fallback_axis: &Vector3<f64>) -> Matrix3<f64> {
    match Rotation3::rotation_between(a, b) {
        Some(r) => *r.matrix(),
        None => {
            let axis = (fallback_axis - a * fallback_axis.dot(a))
                .try_normalize(1e-9)
                .unwrap_or_else(|| any_perpendicular(a));
            *Rotation3::from_axis_angle(&Unit::new_unchecked(axis), std::f64::consts::PI).matrix()
        }
    }
}

/// Rotation about unit `d` that turns `from` onto `to` (both projected off `d`), scaled by `w`.
fn twist(d: &Vector3<f64>, from: &Vector3<f64>, to: &Vector3<f64>, w: f64) -> Matrix3<f64> {
    let f = from - d * from.dot(d);
    let t = to - d * to.dot(d);
    if f.norm() < 1e-9 || t.norm() < 1e-9 || w <= 0.0 {
        return Matrix3::identity();
    }
    let ang = f.cross(&t).dot(d).atan2(f.dot(&t));
    *Rotation3::from_axis_angle(&Unit::new_unchecked(*d), ang * w).matrix()
}

/// The torso's frame at a joint: up along `up`, left along the blended hip / shoulder lines.
fn torso_frame(j: &Joints, up: Vector3<f64>, shoulder_share: f64) -> Matrix3<f64> {
    let hips = j[joint::L_HIP] - j[joint::R_HIP];
    let shoulders = j[joint::L_SHOULDER] - j[joint::R_SHOULDER];
    let left = hips.normalize() * (1.0 - shoulder_share) + shoulders.normalize() * shoulder_share;
    frame(&up, &left)
}

/// A pose of `body` whose joints are `j`: rotations as the module doc says. `flat[side]`
/// in [0, 1] lays that foot flat (1: sole level, heading kept).
pub fn pose_from_joints(
    body: &BodyModel,
    j: &Joints,
    hand_tips: Option<&[Point3<f64>; 2]>,
    flat: [f64; 2],
) -> Pose {
    use joint::*;
    let r0 = &body.rest_joints;
    let mut rot = [Matrix3::identity(); NUM_BODY_JOINTS];
    // Torso: pelvis, spine1..3, neck, head from the spine direction and hip/shoulder lines.
    let torso = [
        (PELVIS, SPINE1, 0.0),
        (SPINE1, SPINE2, 1.0 / 3.0),
        (SPINE2, SPINE3, 2.0 / 3.0),
        (SPINE3, NECK, 1.0),
        (NECK, HEAD, 1.0),
    ];
    for (a, b, share) in torso {
        let cur = torso_frame(j, j[b] - j[a], share);
        let rest = torso_frame(r0, r0[b] - r0[a], share);
        rot[a] = cur * rest.transpose();
    }
    rot[HEAD] = rot[NECK];
    for (collar, _) in [(L_COLLAR, 0), (R_COLLAR, 1)] {
        rot[collar] = rot[SPINE3];
    }
    // Limbs: (root joint, middle, end, parent rotation, hinge axis of a normal bend in rest).
    let limbs = [
        (L_HIP, L_KNEE, L_ANKLE, PELVIS, Vector3::y()),
        (R_HIP, R_KNEE, R_ANKLE, PELVIS, Vector3::y()),
        (L_SHOULDER, L_ELBOW, L_WRIST, SPINE3, -Vector3::y()),
        (R_SHOULDER, R_ELBOW, R_WRIST, SPINE3, -Vector3::y()),
    ];
    for (a, b, c, parent, hinge0) in limbs {
        let upper = (j[b] - j[a]).normalize();
        let lower = (j[c] - j[b]).normalize();
        let rp = rot[parent];
        let front = rp * Vector3::x();
        let u0 = rp * (r0[b] - r0[a]).normalize();
        let s_upper = swing(&u0, &upper, &front) * rp;
        // Keep the hinge of a bent joint: the rotated rest hinge onto the captured one.
        let hinge = upper.cross(&lower);
        let bend = smooth((hinge.norm() - 0.15) / 0.35);
        let r_upper = twist(&upper, &(s_upper * hinge0), &hinge, bend) * s_upper;
        rot[a] = r_upper;
        let l0 = r_upper * (r0[c] - r0[b]).normalize();
        rot[b] = swing(&l0, &lower, &(r_upper * hinge0)) * r_upper;
    }
    // Hands: along the hand tips when known, else the forearm's.
    for (side, (w, e)) in [(L_WRIST, L_ELBOW), (R_WRIST, R_ELBOW)]
        .into_iter()
        .enumerate()
    {
        rot[w] = rot[e];
        if let Some(tips) = hand_tips {
            let d = tips[side] - j[w];
            if d.norm() > 0.03 {
                let cur = rot[e] * Vector3::new(0.0, 0.0, -1.0);
                rot[w] = swing(&cur, &d.normalize(), &(rot[e] * Vector3::x())) * rot[e];
            }
        }
    }
    // Feet: heading and pitch from ankle → foot, flattened in stance.
    for (side, (a, t)) in [(L_ANKLE, L_FOOT), (R_ANKLE, R_FOOT)]
        .into_iter()
        .enumerate()
    {
        let d0 = r0[t] - r0[a];
        let d1 = j[t] - j[a];
        let yaw = d1.y.atan2(d1.x) - d0.y.atan2(d0.x);
        let pitch = |d: &Vector3<f64>| (-d.z).atan2(d.xy().norm());
        let dp = (pitch(&d1) - pitch(&d0)) * (1.0 - flat[side].clamp(0.0, 1.0));
        rot[a] = *(Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), dp))
        .matrix();
        rot[t] = rot[a];
    }
    Pose {
        rotation: rot,
        position: *j,
    }
}

fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_template_pose_comes_back_as_the_rest_pose() {
        let body = BodyModel::new();
        let pose = pose_from_joints(&body, &body.rest_joints, None, [0.0; 2]);
        for (k, r) in pose.rotation.iter().enumerate() {
            assert!((r - Matrix3::identity()).norm() < 1e-9, "joint {k}: {r}");
        }
    }

    #[test]
    fn a_fitted_body_keeps_its_bones_and_soles() {
        use crate::skeleton::joint::*;
        let mut lengths = BodyModel::bone_lengths(&BodyModel::new().rest_joints);
        for (c, l) in lengths.iter_mut().enumerate() {
            *l *= match c {
                L_KNEE | R_KNEE => 1.1,
                L_ANKLE | R_ANKLE => 0.95,
                L_ELBOW | R_ELBOW | SPINE2 => 1.05,
                R_WRIST | L_WRIST | HEAD => 0.9,
                _ => 1.0,
            };
        }
        let body = BodyModel::fitted(&lengths, 0.09);
        let got = BodyModel::bone_lengths(&body.rest_joints);
        for c in [L_KNEE, L_ANKLE, R_ELBOW, R_WRIST, SPINE2, HEAD] {
            assert!(
                (got[c] - lengths[c]).abs() < 1e-9,
                "bone {c}: {} vs {}",
                got[c],
                lengths[c]
            );
        }
        // Soles at z = 0, ankles 9 cm up.
        let min_z = body
            .rest_vertices
            .iter()
            .map(|v| v.z)
            .fold(f64::INFINITY, f64::min);
        assert!(min_z.abs() < 2e-3, "{min_z}");
        assert!((body.rest_joints[L_ANKLE].z - 0.09).abs() < 1e-9);
        // The unchanged proportions give the template back.
        let same = BodyModel::fitted(
            &BodyModel::bone_lengths(&BodyModel::new().rest_joints),
            super::super::body::ANKLE_HEIGHT_M,
        );
        let t = BodyModel::new();
        let err = same
            .rest_vertices
            .iter()
            .zip(&t.rest_vertices)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "{err}");
    }

    /// A skinned pose of the template, re-posed from its own joints, puts every limb
    /// vertex back within a few millimetres (twist about a straight bone is free).
    #[test]
    fn posing_from_joints_reproduces_a_bent_pose() {
        let body = BodyModel::new();
        let mut j = body.rest_joints;
        // Bend the left knee 57° (the shin swings back) and lift the right arm forward.
        let knee = j[joint::L_KNEE];
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 1.0);
        for k in [joint::L_ANKLE, joint::L_FOOT] {
            j[k] = knee + r * (j[k] - knee);
        }
        let sh = j[joint::R_SHOULDER];
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), -1.2);
        for k in [joint::R_ELBOW, joint::R_WRIST] {
            j[k] = sh + r * (j[k] - sh);
        }
        let pose = pose_from_joints(&body, &j, None, [0.0; 2]);
        // The bones point where the joints are.
        let check = |a: usize, b: usize| {
            let want = (j[b] - j[a]).normalize();
            let got = (pose.rotation[a] * (body.rest_joints[b] - body.rest_joints[a])).normalize();
            assert!((want - got).norm() < 1e-9, "{a}→{b}");
        };
        check(joint::L_KNEE, joint::L_ANKLE);
        check(joint::R_SHOULDER, joint::R_ELBOW);
        check(joint::L_HIP, joint::L_KNEE);
        // The knee's hinge stays the left axis.
        let hinge = pose.rotation[joint::L_KNEE] * Vector3::y();
        assert!(hinge.y > 0.99, "{hinge}");
    }
}
