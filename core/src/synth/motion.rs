//! Procedural, kinematically plausible motions whose feet and hands rest on the terrain.
//!
//! A motion is planned as a [`Script`]: contact intervals for each foot and hand (where and
//! when the limb rests on a surface), pelvis key positions, a heading and a torso lean.
//! [`animate`] turns it into a pose per frame:
//!
//! 1. feet: on their contact point during a contact; between two contacts a swing whose
//!    arc clears the terrain under the whole foot; hands likewise, blended in and out of a
//!    contact over [`HAND_BLEND_S`];
//! 2. the pelvis follows a C¹ spline through its keys; where a hand contact needs it the
//!    torso leans further and the pelvis drops (searched per frame), and the pelvis is
//!    lowered where a stance foot would be out of the leg's reach; both corrections are
//!    dilated and smoothed so they stay satisfied at every contact frame;
//! 3. legs and arms by analytic two-bone IK (knees forward, elbows back), joint rotations
//!    from the bone directions, feet flat on their support, palms flat on theirs.

use super::body::{ANKLE_HEIGHT_M, HAND_HALF_THICKNESS_M, HAND_LENGTH_M, Pose};
use super::terrain::Terrain;
use crate::skeleton::ContactState;
use crate::skeleton::{NUM_BODY_JOINTS, joint};
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

/// Time over which a hand blends into and out of a contact, seconds.
pub const HAND_BLEND_S: f64 = 0.3;

/// Height a free (not supporting) wrist keeps above the terrain under it, metres.
const FREE_HAND_CLEARANCE_M: f64 = 0.2;

/// Highest terrain within a hand's length of the wrist (horizontally).
fn terrain_under_hand(terrain: &Terrain, wrist: &Point3<f64>) -> f64 {
    let r = HAND_LENGTH_M;
    [
        (0.0, 0.0),
        (r, 0.0),
        (-r, 0.0),
        (0.0, r),
        (0.0, -r),
        (0.7 * r, 0.7 * r),
        (0.7 * r, -0.7 * r),
        (-0.7 * r, 0.7 * r),
        (-0.7 * r, -0.7 * r),
    ]
    .iter()
    .map(|(dx, dy)| terrain.height_at(wrist.x + dx, wrist.y + dy))
    .fold(0.0, f64::max)
}

/// A limb resting on a surface from `t0` to `t1` (seconds).
#[derive(Clone, Debug, PartialEq)]
pub struct Contact {
    pub t0: f64,
    pub t1: f64,
    /// The surface point under the ankle (feet) or under the palm centre (hands).
    pub point: Point3<f64>,
    /// Heading of the foot / hand, radians about z.
    pub yaw: f64,
}

/// A planned motion.
#[derive(Clone, Debug, Default)]
pub struct Script {
    pub duration_s: f64,
    /// Pelvis keys (time, position).
    pub pelvis: Vec<(f64, Point3<f64>)>,
    /// Heading keys (time, yaw).
    pub heading: Vec<(f64, f64)>,
    /// Torso lean keys (time, pitch forward, radians).
    pub lean: Vec<(f64, f64)>,
    /// Left, right.
    pub feet: [Vec<Contact>; 2],
    /// Left, right.
    pub hands: [Vec<Contact>; 2],
}

/// Result of [`animate`]: one pose per frame plus the planned contact flags.
#[derive(Clone, Debug)]
pub struct Animation {
    pub poses: Vec<Pose>,
    /// Per frame: left foot, right foot, left hand, right hand in planned contact.
    pub contacts: Vec<ContactState>,
}

/// Bone lengths and rest offsets the animator needs.
struct Rig {
    rest: [Point3<f64>; NUM_BODY_JOINTS],
    thigh: f64,
    shin: f64,
    upper_arm: f64,
    forearm: f64,
}

impl Rig {
    fn new(rest: [Point3<f64>; NUM_BODY_JOINTS]) -> Self {
        let d = |a: usize, b: usize| (rest[a] - rest[b]).norm();
        Self {
            rest,
            thigh: d(joint::L_HIP, joint::L_KNEE),
            shin: d(joint::L_KNEE, joint::L_ANKLE),
            upper_arm: d(joint::L_SHOULDER, joint::L_ELBOW),
            forearm: d(joint::L_ELBOW, joint::L_WRIST),
        }
    }
    fn off(&self, child: usize, parent: usize) -> Vector3<f64> {
        self.rest[child] - self.rest[parent]
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Cubic Hermite (Catmull-Rom tangents) through `(t, value)` keys; clamps outside.
fn spline<V>(keys: &[(f64, V)], t: f64) -> V
where
    V: Copy
        + std::ops::Add<Output = V>
        + std::ops::Sub<Output = V>
        + std::ops::Mul<f64, Output = V>,
{
    if t <= keys[0].0 || keys.len() == 1 {
        return keys[0].1;
    }
    let n = keys.len();
    if t >= keys[n - 1].0 {
        return keys[n - 1].1;
    }
    let i = keys.partition_point(|k| k.0 <= t) - 1;
    let (t0, p0) = keys[i];
    let (t1, p1) = keys[i + 1];
    let h = t1 - t0;
    let tangent = |k: usize| -> V {
        if k == 0 || k == n - 1 {
            // Zero velocity at the ends.
            p0 * 0.0
        } else {
            let (ta, pa) = keys[k - 1];
            let (tb, pb) = keys[k + 1];
            (pb - pa) * (1.0 / (tb - ta))
        }
    };
    let m0 = tangent(i) * h;
    let m1 = tangent(i + 1) * h;
    let s = (t - t0) / h;
    let (s2, s3) = (s * s, s * s * s);
    p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + m0 * (s3 - 2.0 * s2 + s)
        + p1 * (-2.0 * s3 + 3.0 * s2)
        + m1 * (s3 - s2)
}

fn spline_point(keys: &[(f64, Point3<f64>)], t: f64) -> Point3<f64> {
    let v: Vec<(f64, Vector3<f64>)> = keys.iter().map(|(t, p)| (*t, p.coords)).collect();
    Point3::from(spline(&v, t))
}

fn lerp_keys(keys: &[(f64, f64)], t: f64, default: f64) -> f64 {
    if keys.is_empty() {
        return default;
    }
    spline(keys, t)
}

/// Where a limb is at time `t` given its contacts: (point on / above the surface, yaw,
/// contact weight 0..1). `lift` is the minimum swing height; `footprint` the offsets
/// (along the limb's heading) whose terrain must be cleared.
fn limb_at(
    contacts: &[Contact],
    t: f64,
    terrain: &Terrain,
    lift: f64,
    footprint: &[f64],
) -> (Point3<f64>, f64, f64) {
    let first = &contacts[0];
    if t <= first.t0 {
        return (first.point, first.yaw, 1.0);
    }
    for (k, c) in contacts.iter().enumerate() {
        if t <= c.t1 {
            if t >= c.t0 {
                return (c.point, c.yaw, 1.0);
            }
            let prev = &contacts[k - 1];
            let s = smoothstep((t - prev.t1) / (c.t0 - prev.t1));
            let h = swing_height(prev, c, terrain, lift, footprint);
            let mut p = prev.point + (c.point - prev.point) * s;
            p.z += h * 4.0 * s * (1.0 - s);
            let yaw = prev.yaw + (c.yaw - prev.yaw) * s;
            return (p, yaw, 0.0);
        }
    }
    let last = &contacts[contacts.len() - 1];
    (last.point, last.yaw, 1.0)
}

/// The smallest arc height ≥ `lift` whose swing clears the terrain by 4 cm everywhere
/// under the footprint.
fn swing_height(a: &Contact, b: &Contact, terrain: &Terrain, lift: f64, footprint: &[f64]) -> f64 {
    let mut h: f64 = lift;
    for i in 1..40 {
        let s = i as f64 / 40.0;
        let p = a.point + (b.point - a.point) * s;
        let yaw = a.yaw + (b.yaw - a.yaw) * s;
        let (sy, cy) = yaw.sin_cos();
        let top = footprint
            .iter()
            .map(|f| terrain.height_at(p.x + cy * f, p.y + sy * f))
            .fold(0.0, f64::max);
        let need = top + 0.04 - p.z;
        h = h.max(need / (4.0 * s * (1.0 - s)));
    }
    h
}

/// Analytic two-bone IK: returns (middle joint, end joint) for a chain rooted at `root`
/// reaching for `target`, bending towards `hint`.
fn two_bone(
    root: Point3<f64>,
    target: Point3<f64>,
    l1: f64,
    l2: f64,
    hint: Vector3<f64>,
) -> (Point3<f64>, Point3<f64>) {
    let d = target - root;
    let dist = d.norm().clamp((l1 - l2).abs() + 1e-3, (l1 + l2) * 0.9995);
    let u = if d.norm() > 1e-9 {
        d / d.norm()
    } else {
        -Vector3::z()
    };
    let mut h = hint - u * hint.dot(&u);
    if h.norm() < 1e-9 {
        h = u.cross(&Vector3::y()).cross(&u);
    }
    let h = h.normalize();
    let cos_a = ((l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist)).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).sqrt();
    let mid = root + u * (l1 * cos_a) + h * (l1 * sin_a);
    (mid, root + u * dist)
}

/// The knee bend direction closest to `preferred` (rotating the bend plane about the
/// hip–ankle axis) that keeps the thigh and the shin clear of the terrain; the clearest
/// one when none is.
fn clear_bend(
    terrain: &Terrain,
    hip: Point3<f64>,
    target: Point3<f64>,
    l1: f64,
    l2: f64,
    preferred: Vector3<f64>,
) -> Vector3<f64> {
    let axis = target - hip;
    let Some(axis) = nalgebra::Unit::try_new(axis, 1e-9) else {
        return preferred;
    };
    let mut best = (f64::NEG_INFINITY, preferred);
    for k in 0..13u32 {
        // 0, +0.3, −0.3, +0.6, … radians.
        let angle = if k == 0 {
            0.0
        } else {
            (k.div_ceil(2)) as f64 * 0.3 * if k % 2 == 1 { 1.0 } else { -1.0 }
        };
        let hint = Rotation3::from_axis_angle(&axis, angle) * preferred;
        let (knee, ankle) = two_bone(hip, target, l1, l2, hint);
        let clearance = [0.5, 0.8, 1.0]
            .iter()
            .map(|s| terrain.distance(&(hip + (knee - hip) * *s)) - 0.085)
            .chain(
                [0.0, 0.3, 0.6]
                    .iter()
                    .map(|s| terrain.distance(&(knee + (ankle - knee) * *s)) - 0.06),
            )
            .fold(f64::INFINITY, f64::min);
        if clearance >= 0.005 {
            return hint;
        }
        if clearance > best.0 {
            best = (clearance, hint);
        }
    }
    best.1
}

/// Orthonormal frame with columns [front, bone × front, bone].
fn frame(bone: Vector3<f64>, front: Vector3<f64>) -> Matrix3<f64> {
    let b = bone.normalize();
    let mut f = front - b * front.dot(&b);
    if f.norm() < 1e-9 {
        f = b.cross(&Vector3::y()).cross(&b);
    }
    let f = f.normalize();
    Matrix3::from_columns(&[f, b.cross(&f), b])
}

/// Rotation taking the rest bone (with rest front) onto the posed bone (with posed front).
fn bone_rotation(
    rest_bone: Vector3<f64>,
    rest_front: Vector3<f64>,
    bone: Vector3<f64>,
    front: Vector3<f64>,
) -> Matrix3<f64> {
    frame(bone, front) * frame(rest_bone, rest_front).transpose()
}

fn rz(yaw: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner()
}
fn ry(pitch: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), pitch).into_inner()
}

/// Upper-body chain positions for a pelvis pose and a lean.
struct Upper {
    rot_pelvis: Matrix3<f64>,
    rot_spine: [Matrix3<f64>; 3],
    rot_neck: Matrix3<f64>,
    pos: [Point3<f64>; NUM_BODY_JOINTS],
}

fn upper_body(rig: &Rig, pelvis: Point3<f64>, yaw: f64, lean: f64) -> Upper {
    use joint::*;
    let h = rz(yaw);
    let rot_pelvis = h * ry(0.25 * lean);
    let rot_spine = [h * ry(0.55 * lean), h * ry(0.8 * lean), h * ry(lean)];
    let rot_neck = h * ry(0.55 * lean);
    let mut pos = [Point3::origin(); NUM_BODY_JOINTS];
    pos[PELVIS] = pelvis;
    pos[L_HIP] = pelvis + rot_pelvis * rig.off(L_HIP, PELVIS);
    pos[R_HIP] = pelvis + rot_pelvis * rig.off(R_HIP, PELVIS);
    pos[SPINE1] = pelvis + rot_pelvis * rig.off(SPINE1, PELVIS);
    pos[SPINE2] = pos[SPINE1] + rot_spine[0] * rig.off(SPINE2, SPINE1);
    pos[SPINE3] = pos[SPINE2] + rot_spine[1] * rig.off(SPINE3, SPINE2);
    pos[NECK] = pos[SPINE3] + rot_spine[2] * rig.off(NECK, SPINE3);
    pos[L_COLLAR] = pos[SPINE3] + rot_spine[2] * rig.off(L_COLLAR, SPINE3);
    pos[R_COLLAR] = pos[SPINE3] + rot_spine[2] * rig.off(R_COLLAR, SPINE3);
    pos[HEAD] = pos[NECK] + rot_neck * rig.off(HEAD, NECK);
    pos[L_SHOULDER] = pos[L_COLLAR] + rot_spine[2] * rig.off(L_SHOULDER, L_COLLAR);
    pos[R_SHOULDER] = pos[R_COLLAR] + rot_spine[2] * rig.off(R_SHOULDER, R_COLLAR);
    Upper {
        rot_pelvis,
        rot_spine,
        rot_neck,
        pos,
    }
}

/// Wrist target for a palm resting at `point` with the fingers along `yaw`.
fn wrist_on_surface(point: Point3<f64>, yaw: f64) -> Point3<f64> {
    let (s, c) = yaw.sin_cos();
    point + Vector3::new(0.0, 0.0, HAND_HALF_THICKNESS_M)
        - Vector3::new(c, s, 0.0) * (HAND_LENGTH_M * 0.5)
}

fn running_max(x: &[f64], radius: usize) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let a = i.saturating_sub(radius);
            let b = (i + radius + 1).min(x.len());
            x[a..b].iter().copied().fold(f64::NEG_INFINITY, f64::max)
        })
        .collect()
}

/// The value of largest magnitude within ±`radius`.
fn running_extreme(x: &[f64], radius: usize) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let a = i.saturating_sub(radius);
            let b = (i + radius + 1).min(x.len());
            x[a..b]
                .iter()
                .copied()
                .fold(0.0, |m: f64, v| if v.abs() > m.abs() { v } else { m })
        })
        .collect()
}

/// Gaussian smoothing with σ in frames, support ±3σ, edges renormalised.
fn smooth(x: &[f64], sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as isize;
    let w: Vec<f64> = (-r..=r)
        .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
        .collect();
    (0..x.len() as isize)
        .map(|i| {
            let (mut s, mut ws) = (0.0, 0.0);
            for k in -r..=r {
                let j = i + k;
                if j >= 0 && (j as usize) < x.len() {
                    let wk = w[(k + r) as usize];
                    s += wk * x[j as usize];
                    ws += wk;
                }
            }
            s / ws
        })
        .collect()
}

/// Turns a script into per-frame poses at `fps`.
pub fn animate(
    script: &Script,
    terrain: &Terrain,
    rest: [Point3<f64>; NUM_BODY_JOINTS],
    fps: f64,
) -> Animation {
    use joint::*;
    let rig = Rig::new(rest);
    let n = (script.duration_s * fps).round() as usize;
    let times: Vec<f64> = (0..n).map(|i| i as f64 / fps).collect();
    let foot_print = [-0.07, 0.0, 0.1, 0.2];

    // Limb end-effector plans.
    let feet: Vec<[(Point3<f64>, f64, f64); 2]> = times
        .iter()
        .map(|&t| {
            [0, 1].map(|s| {
                let (p, yaw, w) = limb_at(&script.feet[s], t, terrain, 0.06, &foot_print);
                (p + Vector3::new(0.0, 0.0, ANKLE_HEIGHT_M), yaw, w)
            })
        })
        .collect();
    let hand_weight = |s: usize, t: f64| -> (f64, Option<&Contact>) {
        let mut best = (0.0, None);
        for c in &script.hands[s] {
            let w = if t >= c.t0 && t <= c.t1 {
                1.0
            } else if t < c.t0 {
                smoothstep(1.0 - (c.t0 - t) / HAND_BLEND_S)
            } else {
                smoothstep(1.0 - (t - c.t1) / HAND_BLEND_S)
            };
            if w > best.0 {
                best = (w, Some(c));
            }
        }
        best
    };

    // Pass 1: per-frame planned pelvis, heading, lean; the extra lean / drop a full hand
    // contact needs, and the highest pelvis the stance feet allow.
    let mut plan = Vec::with_capacity(n);
    let mut need_lean = vec![0.0; n];
    let mut need_drop = vec![0.0; n];
    for (i, &t) in times.iter().enumerate() {
        let pelvis = spline_point(&script.pelvis, t);
        let yaw = lerp_keys(&script.heading, t, 0.0);
        let lean = lerp_keys(&script.lean, t, 0.05);
        plan.push((pelvis, yaw, lean));
        let targets: Vec<(usize, Point3<f64>)> = [0, 1]
            .into_iter()
            .filter_map(|s| match hand_weight(s, t) {
                (w, Some(c)) if w >= 1.0 => Some((s, wrist_on_surface(c.point, c.yaw))),
                _ => None,
            })
            .collect();
        if targets.is_empty() {
            continue;
        }
        let reach = (rig.upper_arm + rig.forearm) * 0.97;
        // Smallest pelvis drop first, then the smallest lean change (either way).
        let mut leans: Vec<f64> = (-12..=30).map(|k| k as f64 * 0.05).collect();
        leans.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
        let mut found = false;
        'search: for drop_i in 0..=25 {
            let drop = drop_i as f64 * 0.02;
            for &extra in &leans {
                let up = upper_body(
                    &rig,
                    pelvis - Vector3::new(0.0, 0.0, drop),
                    yaw,
                    lean + extra,
                );
                let ok = targets.iter().all(|(s, w)| {
                    let sh = if *s == 0 {
                        up.pos[L_SHOULDER]
                    } else {
                        up.pos[R_SHOULDER]
                    };
                    (w - sh).norm() <= reach
                });
                if ok {
                    need_lean[i] = extra;
                    need_drop[i] = drop;
                    found = true;
                    break 'search;
                }
            }
        }
        if !found {
            need_drop[i] = 0.3;
        }
    }
    let extra_lean = smooth(&running_extreme(&need_lean, 9), 3.0);
    let extra_drop = smooth(&running_max(&need_drop, 9), 3.0);

    // Highest pelvis height the stance feet allow (legs 1.5 % short of straight).
    let leg = (rig.thigh + rig.shin) * 0.985;
    let mut ceiling = vec![f64::INFINITY; n];
    for i in 0..n {
        let (pelvis, yaw, lean) = plan[i];
        let pelvis = pelvis - Vector3::new(0.0, 0.0, extra_drop[i]);
        let up = upper_body(&rig, pelvis, yaw, lean + extra_lean[i]);
        for (s, &(ankle, _, w)) in feet[i].iter().enumerate() {
            if w < 1.0 {
                continue;
            }
            let hip = if s == 0 { up.pos[L_HIP] } else { up.pos[R_HIP] };
            let dxy = ((hip.x - ankle.x).powi(2) + (hip.y - ankle.y).powi(2))
                .sqrt()
                .min(leg * 0.95);
            let max_hip_z = ankle.z + (leg * leg - dxy * dxy).sqrt();
            ceiling[i] = ceiling[i].min(pelvis.z + (max_hip_z - hip.z));
        }
    }
    let planned_z: Vec<f64> = (0..n).map(|i| plan[i].0.z - extra_drop[i]).collect();
    let lowered: Vec<f64> = (0..n)
        .map(|i| (planned_z[i] - ceiling[i]).max(0.0))
        .collect();
    let lowered = smooth(&running_max(&lowered, 6), 2.0);

    // Pass 2: poses.
    let mut poses = Vec::with_capacity(n);
    let mut contacts = Vec::with_capacity(n);
    for i in 0..n {
        let t = times[i];
        let (pelvis, yaw, lean) = plan[i];
        let pelvis = Point3::new(pelvis.x, pelvis.y, planned_z[i] - lowered[i]);
        let lean = lean + extra_lean[i];
        let up = upper_body(&rig, pelvis, yaw, lean);
        let mut pos = up.pos;
        let mut rot = [Matrix3::identity(); NUM_BODY_JOINTS];
        rot[PELVIS] = up.rot_pelvis;
        rot[SPINE1] = up.rot_spine[0];
        rot[SPINE2] = up.rot_spine[1];
        rot[SPINE3] = up.rot_spine[2];
        rot[NECK] = up.rot_neck;
        rot[HEAD] = up.rot_neck;
        rot[L_COLLAR] = up.rot_spine[2];
        rot[R_COLLAR] = up.rot_spine[2];
        let heading = rz(yaw);
        let fwd = heading * Vector3::x();
        let mut flags = [false; 4];
        for s in 0..2 {
            let (hip, knee, ankle, foot) = if s == 0 {
                (L_HIP, L_KNEE, L_ANKLE, L_FOOT)
            } else {
                (R_HIP, R_KNEE, R_ANKLE, R_FOOT)
            };
            let (target, foot_yaw, w) = feet[i][s];
            flags[s] = w >= 1.0;
            let preferred = rz(0.5 * (yaw + foot_yaw)) * Vector3::x();
            let knee_fwd = clear_bend(terrain, pos[hip], target, rig.thigh, rig.shin, preferred);
            let (k, a) = two_bone(pos[hip], target, rig.thigh, rig.shin, knee_fwd);
            pos[knee] = k;
            pos[ankle] = a;
            rot[hip] = bone_rotation(rig.off(knee, hip), Vector3::x(), k - pos[hip], knee_fwd);
            rot[knee] = bone_rotation(rig.off(ankle, knee), Vector3::x(), a - k, knee_fwd);
            rot[ankle] = rz(foot_yaw);
            rot[foot] = rot[ankle];
            pos[foot] = a + rot[ankle] * rig.off(foot, ankle);
        }
        for s in 0..2 {
            let (shoulder, elbow, wrist) = if s == 0 {
                (L_SHOULDER, L_ELBOW, L_WRIST)
            } else {
                (R_SHOULDER, R_ELBOW, R_WRIST)
            };
            let side = if s == 0 { 1.0 } else { -1.0 };
            let lateral = heading * Vector3::new(0.0, side, 0.0);
            // Free arm: swings opposite to the other leg, hanging from the shoulder.
            let other_ankle = pos[if s == 0 { R_ANKLE } else { L_ANKLE }];
            let swing = ((other_ankle - pelvis).dot(&fwd) * 0.55).clamp(-0.3, 0.3);
            let mut free =
                pos[shoulder] + fwd * swing + lateral * 0.07 + Vector3::new(0.0, 0.0, -0.52);
            // A hanging hand stays above the terrain under it (fingers included).
            free.z = free
                .z
                .max(terrain_under_hand(terrain, &free) + FREE_HAND_CLEARANCE_M);
            let (w, c) = hand_weight(s, t);
            flags[2 + s] = w >= 1.0;
            let target = match c {
                // Into and out of a contact the hand comes from above (an arc), never
                // through the surface.
                Some(c) => {
                    let on = wrist_on_surface(c.point, c.yaw);
                    // Up first, then across: the horizontal blend lags the vertical one.
                    let mut p = free + (on - free) * (w * w);
                    let clearance = FREE_HAND_CLEARANCE_M * (1.0 - w) + HAND_HALF_THICKNESS_M * w;
                    p.z = (free.z + (on.z - free.z) * w)
                        .max(on.z + 0.3 * (1.0 - w))
                        .max(
                            terrain_under_hand(terrain, &p) * (1.0 - w)
                                + terrain.height_at(p.x, p.y) * w
                                + clearance,
                        );
                    p
                }
                None => free,
            };
            let elbow_hint = -fwd + lateral * 0.4;
            let (e, wr) = two_bone(
                pos[shoulder],
                target,
                rig.upper_arm,
                rig.forearm,
                elbow_hint,
            );
            pos[elbow] = e;
            pos[wrist] = wr;
            let arm_front = fwd - lateral * 0.4;
            rot[shoulder] = bone_rotation(
                rig.off(elbow, shoulder),
                Vector3::x(),
                e - pos[shoulder],
                arm_front,
            );
            rot[elbow] = bone_rotation(rig.off(wrist, elbow), Vector3::x(), wr - e, arm_front);
            rot[wrist] = match c {
                Some(c) if w > 0.0 => {
                    // Rest hand: fingers −z, palm normal medial (−side·y).
                    let rest = frame(-Vector3::z(), Vector3::new(0.0, -side, 0.0));
                    let (sy, cy) = c.yaw.sin_cos();
                    let flat = frame(Vector3::new(cy, sy, 0.0), -Vector3::z()) * rest.transpose();
                    let a = UnitQuaternion::from_matrix(&rot[elbow]);
                    let b = UnitQuaternion::from_matrix(&flat);
                    a.slerp(&b, w).to_rotation_matrix().into_inner()
                }
                _ => rot[elbow],
            };
        }
        poses.push(Pose {
            rotation: rot,
            position: pos,
        });
        contacts.push(ContactState(flags));
    }
    Animation { poses, contacts }
}

/// Builds scripts step by step: feet, hands and pelvis keys advance together in time.
pub struct ScriptBuilder<'a> {
    terrain: &'a Terrain,
    pub t: f64,
    /// Current (or last) support point of each foot and the time its contact started.
    foot: [(Point3<f64>, f64); 2],
    pub script: Script,
    pub yaw: f64,
    /// Pelvis height above the support when standing, metres.
    pub stand_height: f64,
}

impl<'a> ScriptBuilder<'a> {
    /// Starts standing with the feet at x = `x`, y = ±0.1.
    pub fn new(terrain: &'a Terrain, x: f64) -> Self {
        let p = |y: f64| Point3::new(x, y, terrain.height_at(x, y));
        let mut b = Self {
            terrain,
            t: 0.0,
            foot: [(p(0.1), 0.0), (p(-0.1), 0.0)],
            script: Script::default(),
            yaw: 0.0,
            stand_height: 0.9,
        };
        b.key_pelvis_over_feet(0.0, 0.0);
        b.script.heading.push((0.0, 0.0));
        b.script.lean.push((0.0, 0.05));
        b
    }

    fn surface(&self, x: f64, y: f64) -> Point3<f64> {
        Point3::new(x, y, self.terrain.height_at(x, y))
    }

    /// Pelvis key above the feet midpoint, `dz` above standing height, `dx` ahead.
    pub fn key_pelvis_over_feet(&mut self, dx: f64, dz: f64) {
        let m = self.foot[0].0 + (self.foot[1].0 - self.foot[0].0) * 0.5;
        let z = self.foot[0].0.z.max(self.foot[1].0.z);
        let (s, c) = self.yaw.sin_cos();
        self.script.pelvis.push((
            self.t,
            Point3::new(m.x + c * dx, m.y + s * dx, z + self.stand_height + dz),
        ));
    }

    /// Pelvis key at an explicit position.
    pub fn key_pelvis(&mut self, t: f64, p: Point3<f64>) {
        self.script.pelvis.push((t, p));
    }

    /// Torso lean key at the current time.
    pub fn key_lean(&mut self, lean: f64) {
        self.script.lean.push((self.t, lean));
    }

    /// Heading key at the current time (the yaw is then held).
    pub fn key_heading(&mut self, yaw: f64) {
        self.yaw = yaw;
        self.script.heading.push((self.t, yaw));
    }

    /// Waits `dur` seconds with both feet down.
    pub fn hold(&mut self, dur: f64, dz: f64) {
        self.t += dur;
        self.key_pelvis_over_feet(0.0, dz);
    }

    /// Lifts foot `side` now (ends its contact).
    pub fn lift(&mut self, side: usize) {
        let (p, t0) = self.foot[side];
        self.script.feet[side].push(Contact {
            t0,
            t1: self.t,
            point: p,
            yaw: self.yaw,
        });
    }

    /// Puts foot `side` down at (x, y) at time `t`.
    pub fn land(&mut self, side: usize, x: f64, y: f64, t: f64) {
        self.foot[side] = (self.surface(x, y), t);
    }

    /// Current support point of a foot.
    pub fn foot(&self, side: usize) -> Point3<f64> {
        self.foot[side].0
    }

    /// One step of foot `side` to (x, y): swing `swing` s, then `double` s of double support.
    pub fn step(&mut self, side: usize, x: f64, y: f64, swing: f64, double: f64, dz: f64) {
        self.lift(side);
        self.t += swing;
        self.land(side, x, y, self.t);
        self.key_pelvis_over_feet(0.04, dz);
        self.t += double;
    }

    /// Walks (alternating steps, leading with the foot further back) until the feet are
    /// side by side at x = `x_end`. `stride` is one step's length.
    pub fn walk_to(&mut self, x_end: f64, stride: f64, swing: f64, double: f64, dz: f64) {
        let (s, c) = self.yaw.sin_cos();
        let lateral = Vector3::new(-s, c, 0.0);
        let along = |p: &Point3<f64>| p.x * c + p.y * s;
        let centre = self.foot[0].0 + (self.foot[1].0 - self.foot[0].0) * 0.5;
        let mut side = if along(&self.foot[0].0) <= along(&self.foot[1].0) {
            0
        } else {
            1
        };
        loop {
            let lead = along(&self.foot[1 - side].0);
            let remaining = x_end - lead;
            let (next, done) = if remaining <= stride * 0.6 {
                (x_end, true)
            } else {
                ((lead + stride).min(x_end), false)
            };
            let off = if side == 0 { 0.1 } else { -0.1 };
            let base = centre.coords.dot(&lateral);
            let p = Point3::new(next * c, next * s, 0.0) + lateral * (base + off);
            self.step(side, p.x, p.y, swing, double, dz);
            side = 1 - side;
            if done {
                // Bring the other foot alongside.
                let off = if side == 0 { 0.1 } else { -0.1 };
                let p = Point3::new(x_end * c, x_end * s, 0.0) + lateral * (base + off);
                self.step(side, p.x, p.y, swing, double, dz);
                return;
            }
        }
    }

    /// Both hands on the surface at x = `x` (±`half_span` sideways) from now for `dur`.
    pub fn hands_on(&mut self, which: &[usize], x: f64, half_span: f64, t0: f64, t1: f64) {
        for &s in which {
            let y = if s == 0 { half_span } else { -half_span };
            let (sn, c) = self.yaw.sin_cos();
            let centre = self.foot[0].0 + (self.foot[1].0 - self.foot[0].0) * 0.5;
            let lat = Vector3::new(-sn, c, 0.0);
            let base = centre.coords.dot(&lat);
            let p = Point3::new(x * c, x * sn, 0.0) + lat * (base + y);
            let point = self.surface(p.x, p.y);
            self.script.hands[s].push(Contact {
                t0,
                t1,
                point,
                yaw: self.yaw,
            });
        }
    }

    /// Two-footed jump to feet at x = `x` (same lateral line), flight `flight` s, the
    /// pelvis rising `apex` above the higher support.
    pub fn jump_to(&mut self, x: f64, flight: f64, apex: f64) {
        let y0 = self.foot[0].0.y;
        let y1 = self.foot[1].0.y;
        // Crouch.
        self.t += 0.35;
        self.key_pelvis_over_feet(-0.05, -0.22);
        self.key_lean(0.45);
        self.t += 0.15;
        self.key_pelvis_over_feet(0.05, 0.0);
        self.lift(0);
        self.lift(1);
        let start = self.foot[0].0.z.max(self.foot[1].0.z);
        let t_off = self.t;
        let dest = self.surface(x, y0).z.max(self.surface(x, y1).z);
        let p_off = spline_point(&self.script.pelvis, t_off);
        let apex_z = start.max(dest) + self.stand_height + apex;
        self.key_pelvis(
            t_off + flight * 0.5,
            Point3::new(0.5 * (p_off.x + x), p_off.y, apex_z),
        );
        self.t += flight;
        self.land(0, x, y0, self.t);
        self.land(1, x, y1, self.t);
        self.key_pelvis_over_feet(-0.02, -0.08);
        self.key_lean(0.3);
        self.t += 0.25;
        self.key_pelvis_over_feet(0.0, -0.2);
        self.t += 0.45;
        self.key_pelvis_over_feet(0.0, 0.0);
        self.key_lean(0.05);
    }

    /// Ends the script: closes the open contacts at the current time + `tail`.
    pub fn finish(mut self, tail: f64) -> Script {
        self.hold(tail, 0.0);
        for s in 0..2 {
            self.lift(s);
        }
        let mut script = self.script;
        script.duration_s = self.t;
        script.pelvis.sort_by(|a, b| a.0.total_cmp(&b.0));
        script.pelvis.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-9);
        script.lean.sort_by(|a, b| a.0.total_cmp(&b.0));
        script.lean.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-9);
        script.heading.sort_by(|a, b| a.0.total_cmp(&b.0));
        script.heading.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-9);
        for h in &mut script.hands {
            h.sort_by(|a, b| a.t0.total_cmp(&b.t0));
        }
        script
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_bone_reaches_and_keeps_lengths() {
        let root = Point3::new(0.0, 0.0, 1.0);
        let target = Point3::new(0.3, 0.1, 0.3);
        let (m, e) = two_bone(root, target, 0.4, 0.4, Vector3::x());
        assert!((e - target).norm() < 1e-9);
        assert!(((m - root).norm() - 0.4).abs() < 1e-9);
        assert!(((e - m).norm() - 0.4).abs() < 1e-9);
        // Bends towards the hint.
        let mid_line = root + (target - root) * 0.5;
        assert!((m - mid_line).dot(&Vector3::x()) > 0.0);
    }

    #[test]
    fn spline_interpolates_keys() {
        let keys = [(0.0, 1.0), (1.0, 3.0), (2.0, 2.0), (3.0, 5.0)];
        for (t, v) in keys {
            assert!((spline(&keys, t) - v).abs() < 1e-12);
        }
        let a = spline(&keys, 1.5 - 1e-6);
        let b = spline(&keys, 1.5 + 1e-6);
        assert!((a - b).abs() < 1e-4);
    }

    #[test]
    fn bone_rotation_maps_bone_and_is_proper() {
        let r = bone_rotation(
            -Vector3::z(),
            Vector3::x(),
            Vector3::new(0.3, 0.2, -0.9),
            Vector3::new(1.0, 0.1, 0.0),
        );
        let mapped = r * -Vector3::z();
        assert!((mapped - Vector3::new(0.3, 0.2, -0.9).normalize()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
    }
}
