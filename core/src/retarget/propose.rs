//! A proposed retarget profile for a robot we have no profile for: the keypoint
//! correspondence (the human joints `assets/robots/g1_retarget.toml` uses), the sole points of
//! each foot, a palm point per hand and the velocity limits, as one commented TOML file that
//! both [`super::RetargetProfile::from_toml_str`] and [`crate::robot::RobotProfile`] read.
//!
//! From the robot's names and its geometry in the default pose (q = 0, `fk`), in the root
//! frame (+x forward, +y left, +z up):
//! - legs: on each side (sign of y) the lowest jointed body is the foot; the body where the two
//!   legs branch is the pelvis; the chain between them is the leg (3 jointed bodies at least);
//! - arms: on each side the jointed body outside the legs with the most joints above it is the
//!   hand; the body where the two arms branch is the chest (`spine3`);
//! - in a chain, names pick the groups (case-insensitive tokens of the body's and its joint's
//!   names, split at `_`, `-`, digits and camel case: hip/thigh, knee/shank/calf/shin,
//!   ankle/foot, shoulder, elbow/forearm, wrist/hand), geometry the member: the knee is the
//!   knee-named body nearest mid-height between hip and ankle (or, unnamed, the body nearest
//!   it); the elbow is the elbow-named body whose joint bends the arm (axis most across the
//!   bone; a twist about the bone is not an elbow); a hip, ankle, shoulder or wrist is the
//!   member of its group whose pivot lies nearest the group's other joint axes (where a
//!   multi-axis joint's axes meet; ties go to the deeper body);
//! - feet: the footprint (x/y box) of the lowest centimetre of the foot's collision geometry,
//!   its 4 corners [`SOLE_LIFT_M`] above the lowest point; the ball of the foot at
//!   [`BALL_OF_FOOT`] of its length, at the height of the foot's pivot (see `retarget::feet`);
//! - hands: the palm halfway from the wrist to the far end of the hand's geometry along the
//!   forearm; a hand without a wrist joint gets its wrist at [`WRIST_ALONG_HAND`] of the way
//!   from the elbow to that end.
//!
//! What could only be guessed is listed in [`ProposedProfile::unmatched`]; a keypoint for
//! which nothing can be found is a [`ProfileError::Unmatched`] naming the human joint and
//! what was searched for.

use std::fmt::Write as _;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use super::profile::ProfileError;
use crate::robot::{BodyMesh, Collider, JointKind, MeshRole, RobotModel};

/// Velocity limit proposed for a hinge whose model gives none, rad/s.
pub const DEFAULT_HINGE_VELOCITY_RAD_S: f64 = 20.0;
/// Velocity limit proposed for a slide joint whose model gives none, m/s.
pub const DEFAULT_SLIDE_VELOCITY_M_S: f64 = 1.0;
/// Sole points this far above the foot's lowest point, m.
pub const SOLE_LIFT_M: f64 = 0.005;
/// The sole region: the foot's geometry up to this far above its lowest point, m.
pub const SOLE_BAND_M: f64 = 0.01;
/// Ball of the foot: this fraction of the footprint's length from the heel.
pub const BALL_OF_FOOT: f64 = 0.85;
/// The human pelvis joint is about this far above the hip joints, m (as in g1_retarget.toml).
pub const PELVIS_ABOVE_HIPS_M: f64 = 0.02;
/// SMPL-X's spine3 (upper chest) is about this far below the shoulder joints, m.
pub const SPINE3_BELOW_SHOULDERS_M: f64 = 0.12;
/// For a hand without a wrist joint: the wrist this fraction of the way from the elbow to the
/// far end of the hand.
pub const WRIST_ALONG_HAND: f64 = 0.6;

/// A proposed profile: TOML text (commented: each entry says why) and what was guessed.
#[derive(Clone, Debug, PartialEq)]
pub struct ProposedProfile {
    pub toml: String,
    /// Entries found by a fallback rather than by name and geometry, for a person to check.
    pub unmatched: Vec<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Left,
    Right,
}

impl Side {
    fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// One proposed robot point.
struct Point {
    body: usize,
    /// In the body frame.
    offset: Vector3<f64>,
    why: String,
}

struct Robot<'a> {
    model: &'a RobotModel,
    meshes: &'a [BodyMesh],
    /// root_from_body at q = 0.
    poses: Vec<Isometry3<f64>>,
    children: Vec<Vec<usize>>,
    tokens: Vec<Vec<String>>,
    /// Joints from the root down to each body.
    joints_above: Vec<usize>,
}

/// Lower-case tokens of a name: split at non-alphanumerics, letter/digit changes and camel
/// case (`AAHead_yaw` → aa, head, yaw; `Shank_Left` → shank, left; `l_knee` → l, knee).
pub(crate) fn tokens(name: &str) -> Vec<String> {
    let chars: Vec<char> = name.chars().collect();
    let mut out = Vec::new();
    let mut cur = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if !c.is_alphanumeric() {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        // The previous character as written (`cur` is lower case).
        if let Some(&p) = chars.get(i.wrapping_sub(1)).filter(|_| !cur.is_empty()) {
            let next_lower = chars.get(i + 1).is_some_and(|n| n.is_lowercase());
            let boundary = (p.is_ascii_digit() != c.is_ascii_digit())
                || (p.is_lowercase() && c.is_uppercase())
                || (p.is_uppercase() && c.is_uppercase() && next_lower);
            if boundary {
                out.push(std::mem::take(&mut cur));
            }
        }
        cur.extend(c.to_lowercase());
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

const HIP: &[&str] = &["hip", "thigh"];
const KNEE: &[&str] = &["knee", "shank", "calf", "shin"];
const ANKLE: &[&str] = &["ankle", "foot"];
const SHOULDER: &[&str] = &["shoulder"];
const ELBOW: &[&str] = &["elbow", "forearm"];
const WRIST: &[&str] = &["wrist", "hand"];

fn fmt_m(x: f64) -> String {
    let s = format!("{x:.4}");
    if s == "-0.0000" {
        "0.0000".to_owned()
    } else {
        s
    }
}

fn fmt_v(v: &Vector3<f64>) -> String {
    format!("[{}, {}, {}]", fmt_m(v.x), fmt_m(v.y), fmt_m(v.z))
}

/// A TOML key: bare when it can be, quoted otherwise.
fn toml_key(name: &str) -> String {
    if !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        name.to_owned()
    } else {
        toml_str(name)
    }
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_owned()).to_string()
}

impl<'a> Robot<'a> {
    fn new(model: &'a RobotModel, meshes: &'a [BodyMesh]) -> Self {
        let poses = model.fk(&Vector3::zeros(), &UnitQuaternion::identity(), &[]);
        let root_inv = poses.first().map_or(Isometry3::identity(), |p| p.inverse());
        let poses: Vec<Isometry3<f64>> = poses.iter().map(|p| root_inv * p).collect();
        let mut children = vec![Vec::new(); model.bodies.len()];
        let mut joints_above = vec![0; model.bodies.len()];
        for (i, b) in model.bodies.iter().enumerate() {
            if let Some(p) = b.parent {
                children[p].push(i);
                joints_above[i] = joints_above[p];
            }
            if b.joint.is_some() {
                joints_above[i] += 1;
            }
        }
        let tokens = model
            .bodies
            .iter()
            .map(|b| {
                let mut t = tokens(&b.name);
                if let Some(j) = b.joint {
                    t.extend(tokens(&model.joints[j].name));
                }
                t
            })
            .collect();
        Robot {
            model,
            meshes,
            poses,
            children,
            tokens,
            joints_above,
        }
    }

    fn name(&self, i: usize) -> &str {
        &self.model.bodies[i].name
    }

    /// The body and its joint, for comments: `Shank_Left (joint Left_Knee_Pitch)`.
    fn described(&self, i: usize) -> String {
        match self.model.bodies[i].joint {
            Some(j) => format!("{} (joint {})", self.name(i), self.model.joints[j].name),
            None => self.name(i).to_owned(),
        }
    }

    /// The joint's pivot in the body frame (the body origin for a welded body).
    fn anchor(&self, i: usize) -> Vector3<f64> {
        match self.model.bodies[i].joint {
            Some(j) if self.model.joints[j].kind == JointKind::Hinge => self.model.joints[j].anchor,
            _ => Vector3::zeros(),
        }
    }

    /// The pivot in the root frame.
    fn pivot(&self, i: usize) -> Vector3<f64> {
        self.poses[i]
            .transform_point(&Point3::from(self.anchor(i)))
            .coords
    }

    fn side(&self, i: usize) -> Option<Side> {
        let y = self.pivot(i).y;
        if y > 0.005 {
            Some(Side::Left)
        } else if y < -0.005 {
            Some(Side::Right)
        } else {
            None
        }
    }

    fn named(&self, i: usize, words: &[&str]) -> Option<&str> {
        self.tokens[i]
            .iter()
            .find(|t| words.contains(&t.as_str()))
            .map(String::as_str)
    }

    fn name_side(&self, i: usize) -> Option<Side> {
        let t = &self.tokens[i];
        let has = |w: &[&str]| t.iter().any(|x| w.contains(&x.as_str()));
        match (has(&["left", "l"]), has(&["right", "r"])) {
            (true, false) => Some(Side::Left),
            (false, true) => Some(Side::Right),
            _ => None,
        }
    }

    fn path_to_root(&self, mut i: usize) -> Vec<usize> {
        let mut out = vec![i];
        while let Some(p) = self.model.bodies[i].parent {
            out.push(p);
            i = p;
        }
        out
    }

    fn common_ancestor(&self, a: usize, b: usize) -> Option<usize> {
        let pa = self.path_to_root(a);
        self.path_to_root(b).into_iter().find(|x| pa.contains(x))
    }

    /// Jointed bodies strictly below `top` down to `end` (inclusive), top first.
    fn chain(&self, top: usize, end: usize) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .path_to_root(end)
            .into_iter()
            .take_while(|&b| b != top)
            .filter(|&b| self.model.bodies[b].joint.is_some())
            .collect();
        out.reverse();
        out
    }

    fn subtree(&self, i: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut stack = vec![i];
        while let Some(b) = stack.pop() {
            out.push(b);
            stack.extend(self.children[b].iter().copied());
        }
        out
    }

    /// The body and its descendants welded to it (no joint in between).
    fn welded(&self, i: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut stack = vec![i];
        while let Some(b) = stack.pop() {
            out.push(b);
            stack.extend(
                self.children[b]
                    .iter()
                    .copied()
                    .filter(|&c| self.model.bodies[c].joint.is_none()),
            );
        }
        out
    }

    /// The geometry of a body and its welded descendants in the root frame: collision meshes
    /// (and visual ones with `visual_too`: a hand's visual fingers reach further than its
    /// collision mesh on the G1); else primitive colliders (points on their spheres); else
    /// visual meshes. With what it was.
    fn geometry(&self, i: usize, visual_too: bool) -> (Vec<Vector3<f64>>, &'static str) {
        let group = self.welded(i);
        let mesh_points = |role: MeshRole| -> Vec<Vector3<f64>> {
            self.meshes
                .iter()
                .filter(|m| m.role == role && group.contains(&m.body))
                .flat_map(|m| {
                    let pose = self.poses[m.body] * m.pose;
                    m.vertices.iter().map(move |v| {
                        let p = Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
                        (pose * p).coords
                    })
                })
                .collect()
        };
        let mut pts = mesh_points(MeshRole::Collision);
        if !pts.is_empty() {
            if visual_too {
                let visual = mesh_points(MeshRole::Visual);
                if !visual.is_empty() {
                    pts.extend(visual);
                    return (pts, "collision and visual meshes");
                }
            }
            return (pts, "collision meshes");
        }
        let mut pts = Vec::new();
        for &b in &group {
            for c in &self.model.bodies[b].colliders {
                let (centres, r) = match c {
                    Collider::Sphere { center, radius } => (vec![*center], *radius),
                    Collider::Capsule { a, b, radius } => (vec![*a, *b], *radius),
                };
                // The sphere(s) sampled every 30° of latitude, 45° of longitude.
                for c in centres {
                    let c = self.poses[b].transform_point(&Point3::from(c)).coords;
                    pts.push(c + Vector3::new(0.0, 0.0, r));
                    pts.push(c - Vector3::new(0.0, 0.0, r));
                    for lat in [-60.0f64, -30.0, 0.0, 30.0, 60.0] {
                        for k in 0..8 {
                            let lon = f64::from(k) * 45f64.to_radians();
                            let (sl, cl) = lat.to_radians().sin_cos();
                            pts.push(c + r * Vector3::new(cl * lon.cos(), cl * lon.sin(), sl));
                        }
                    }
                }
            }
        }
        if !pts.is_empty() {
            return (pts, "primitive colliders");
        }
        (mesh_points(MeshRole::Visual), "visual meshes")
    }

    fn point_at(&self, body: usize, root_point: &Vector3<f64>, why: String) -> Point {
        Point {
            body,
            offset: self.poses[body]
                .inverse_transform_point(&Point3::from(*root_point))
                .coords,
            why,
        }
    }

    fn pivot_point(&self, body: usize, why: String) -> Point {
        Point {
            body,
            offset: self.anchor(body),
            why,
        }
    }

    /// The member of `group` whose pivot is nearest the other members' joint axes (ties
    /// within 1 mm to the deeper one, `group` being top first).
    fn axes_meet(&self, group: &[usize]) -> Option<(usize, f64)> {
        let axis_line = |g: usize| -> Option<(Vector3<f64>, Vector3<f64>)> {
            let j = self.model.bodies[g].joint?;
            let joint = &self.model.joints[j];
            (joint.kind == JointKind::Hinge)
                .then(|| (self.pivot(g), self.poses[g].rotation * joint.axis))
        };
        let mut best: Option<(usize, f64)> = None;
        for &c in group {
            let p = self.pivot(c);
            let score: f64 = group
                .iter()
                .filter(|&&g| g != c)
                .filter_map(|&g| axis_line(g))
                .map(|(o, d)| {
                    let v = p - o;
                    (v - d * v.dot(&d)).norm()
                })
                .sum();
            if best.is_none_or(|(_, s)| score <= s + 1e-3) {
                best = Some((c, score));
            }
        }
        best
    }
}

/// One side's leg or arm.
struct Limb {
    side: Side,
    /// The body the two limbs branch from.
    top: usize,
    /// Jointed bodies below `top`, top first; the last is the foot or hand.
    chain: Vec<usize>,
}

fn leg_search(side: Side) -> String {
    format!(
        "a leg: the lowest jointed body with y {} 0 in the default pose (the foot), a body both feet \
         hang from (the pelvis), and at least 3 jointed bodies between them, the foot at least 5 cm \
         below the pelvis",
        if side == Side::Left { ">" } else { "<" }
    )
}

fn arm_search(side: Side) -> String {
    format!(
        "an arm: outside the legs, the jointed body with y {} 0 with the most joints above it (the \
         hand), a body both hands hang from (the chest) and at least 3 jointed bodies between them",
        if side == Side::Left { ">" } else { "<" }
    )
}

fn unmatched(robot: &Robot, joint: String, searched: String) -> ProfileError {
    ProfileError::Unmatched {
        robot: robot.model.name.clone(),
        joint,
        searched,
    }
}

fn find_legs(r: &Robot) -> Result<[Limb; 2], ProfileError> {
    let lowest = |side: Side| {
        (0..r.model.bodies.len())
            .filter(|&i| r.model.bodies[i].joint.is_some() && r.side(i) == Some(side))
            .min_by(|&a, &b| {
                r.pivot(a)
                    .z
                    .total_cmp(&r.pivot(b).z)
                    .then(r.joints_above[b].cmp(&r.joints_above[a]))
            })
    };
    let fail = |side: Side| unmatched(r, format!("{}_ankle", side.name()), leg_search(side));
    let fl = lowest(Side::Left).ok_or_else(|| fail(Side::Left))?;
    let fr = lowest(Side::Right).ok_or_else(|| fail(Side::Right))?;
    let top = r.common_ancestor(fl, fr).ok_or_else(|| fail(Side::Left))?;
    let mut out = Vec::new();
    for (side, foot) in [(Side::Left, fl), (Side::Right, fr)] {
        let chain = r.chain(top, foot);
        if chain.len() < 3 || r.pivot(top).z - r.pivot(foot).z < 0.05 {
            return Err(fail(side));
        }
        out.push(Limb { side, top, chain });
    }
    let [l, rt]: [Limb; 2] = out.try_into().map_err(|_| fail(Side::Left))?;
    Ok([l, rt])
}

fn find_arms(r: &Robot, legs: &[Limb; 2]) -> Result<[Limb; 2], ProfileError> {
    let leg_bodies: Vec<usize> = legs.iter().flat_map(|l| r.subtree(l.chain[0])).collect();
    let hand = |side: Side| {
        (0..r.model.bodies.len())
            .filter(|&i| {
                r.model.bodies[i].joint.is_some()
                    && r.side(i) == Some(side)
                    && !leg_bodies.contains(&i)
            })
            .max_by(|&a, &b| r.joints_above[a].cmp(&r.joints_above[b]).then(b.cmp(&a)))
    };
    let fail = |side: Side| unmatched(r, format!("{}_wrist", side.name()), arm_search(side));
    let hl = hand(Side::Left).ok_or_else(|| fail(Side::Left))?;
    let hr = hand(Side::Right).ok_or_else(|| fail(Side::Right))?;
    let top = r.common_ancestor(hl, hr).ok_or_else(|| fail(Side::Left))?;
    let mut out = Vec::new();
    for (side, h) in [(Side::Left, hl), (Side::Right, hr)] {
        let chain = r.chain(top, h);
        if chain.len() < 3 {
            return Err(fail(side));
        }
        out.push(Limb { side, top, chain });
    }
    let [l, rt]: [Limb; 2] = out.try_into().map_err(|_| fail(Side::Left))?;
    Ok([l, rt])
}

/// The proposal's entries for one leg: hip, knee, ankle, foot (ball), sole corners.
struct LegPoints {
    hip: Point,
    knee: Point,
    ankle: Point,
    ball: Point,
    sole: (usize, Vec<Vector3<f64>>, String),
}

/// The members of `chain[range]` named by `words`, or all of them when none is.
fn group_of(r: &Robot, members: &[usize], words: &[&str]) -> (Vec<usize>, bool) {
    let named: Vec<usize> = members
        .iter()
        .copied()
        .filter(|&b| r.named(b, words).is_some())
        .collect();
    if named.is_empty() {
        (members.to_vec(), false)
    } else {
        (named, true)
    }
}

fn pick_in_group(
    r: &Robot,
    members: &[usize],
    words: &[&str],
    joint: &str,
    notes: &mut Vec<String>,
) -> Option<Point> {
    let (group, by_name) = group_of(r, members, words);
    let (b, score) = r.axes_meet(&group)?;
    let names: Vec<&str> = group.iter().map(|&g| r.name(g)).collect();
    let why = if group.len() == 1 {
        format!("the only body named {}", words.join("/"))
    } else {
        format!(
            "of {} ({}), the pivot nearest the others' joint axes ({} m in all)",
            if by_name {
                format!("the bodies named {}", words.join("/"))
            } else {
                "the unnamed bodies here".to_owned()
            },
            names.join(", "),
            fmt_m(score)
        )
    };
    if !by_name {
        notes.push(format!(
            "{joint}: no body named {} in the chain; {} chosen by geometry",
            words.join("/"),
            r.name(b)
        ));
    }
    Some(r.pivot_point(b, format!("{}: {why}", r.described(b))))
}

fn leg_points(r: &Robot, leg: &Limb, notes: &mut Vec<String>) -> Result<LegPoints, ProfileError> {
    let side = leg.side.name();
    let chain = &leg.chain;
    let foot = chain[chain.len() - 1];
    let fail = |what: &str, searched: String| unmatched(r, format!("{side}_{what}"), searched);
    // Knee: named, nearest mid-height between the top of the leg and the foot.
    let (ztop, zfoot) = (r.pivot(chain[0]).z, r.pivot(foot).z);
    let mid = 0.5 * (ztop + zfoot);
    let inner = &chain[1..chain.len() - 1];
    let (knees, by_name) = group_of(r, inner, KNEE);
    let knee = knees
        .iter()
        .copied()
        .min_by(|&a, &b| {
            (r.pivot(a).z - mid)
                .abs()
                .total_cmp(&(r.pivot(b).z - mid).abs())
        })
        .ok_or_else(|| {
            fail(
                "knee",
                format!(
                    "a jointed body between the hip and the foot {}",
                    r.name(foot)
                ),
            )
        })?;
    if !by_name {
        notes.push(format!(
            "{side}_knee: no body named {} in the leg; {} is the one nearest mid-height",
            KNEE.join("/"),
            r.name(knee)
        ));
    }
    let k = chain.iter().position(|&b| b == knee).unwrap_or(1);
    let knee_point = r.pivot_point(
        knee,
        format!(
            "{}: {}, {} m below the top of the leg and {} m above the foot",
            r.described(knee),
            if by_name {
                format!("named {}", r.named(knee, KNEE).unwrap_or("knee"))
            } else {
                "unnamed, nearest mid-height".to_owned()
            },
            fmt_m(ztop - r.pivot(knee).z),
            fmt_m(r.pivot(knee).z - zfoot)
        ),
    );
    let hip = pick_in_group(r, &chain[..k], HIP, &format!("{side}_hip"), notes)
        .ok_or_else(|| fail("hip", "a jointed body above the knee".to_owned()))?;
    let ankle = pick_in_group(r, &chain[k + 1..], ANKLE, &format!("{side}_ankle"), notes)
        .ok_or_else(|| fail("ankle", "a jointed body below the knee".to_owned()))?;
    // The foot's sole.
    let (pts, what) = r.geometry(foot, false);
    let zmin = pts.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    let (ball, sole) = if pts.is_empty() {
        notes.push(format!(
            "{side} foot {}: no geometry; the sole is a 16 × 6 cm box 3 cm below its pivot",
            r.name(foot)
        ));
        let p = r.pivot(foot);
        let corners: Vec<Vector3<f64>> =
            [(-0.05, 0.03), (-0.05, -0.03), (0.11, 0.03), (0.11, -0.03)]
                .iter()
                .map(|&(x, y)| p + Vector3::new(x, y, -0.03))
                .collect();
        let ball = p + Vector3::new(0.08, 0.0, 0.0);
        (
            r.point_at(
                foot,
                &ball,
                format!("{}: no geometry, 8 cm ahead of the pivot", r.name(foot)),
            ),
            (foot, corners, "no geometry: a default box".to_owned()),
        )
    } else {
        let band: Vec<&Vector3<f64>> = pts.iter().filter(|p| p.z <= zmin + SOLE_BAND_M).collect();
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for p in &band {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let z = zmin + SOLE_LIFT_M;
        let corners: Vec<Vector3<f64>> = [(lo.x, hi.y), (lo.x, lo.y), (hi.x, hi.y), (hi.x, lo.y)]
            .iter()
            .map(|&(x, y)| Vector3::new(x, y, z))
            .collect();
        // At the foot's pivot height and across from it: on a roll axis through the pivot,
        // so the ball keypoint cannot drive the roll (`retarget::feet`).
        let pivot = r.pivot(foot);
        let ball = Vector3::new(lo.x + BALL_OF_FOOT * (hi.x - lo.x), pivot.y, pivot.z);
        let why = format!(
            "corners of the footprint ({} × {} m) of the lowest {} m of its {what}, {} m above its lowest point",
            fmt_m(hi.x - lo.x),
            fmt_m(hi.y - lo.y),
            fmt_m(SOLE_BAND_M),
            fmt_m(SOLE_LIFT_M)
        );
        (
            r.point_at(
                foot,
                &ball,
                format!(
                    "{}: the lowest jointed body of the leg; the ball of the foot, {} of the footprint's length from the heel, at the height of its pivot",
                    r.described(foot),
                    BALL_OF_FOOT,
                ),
            ),
            (foot, corners, why),
        )
    };
    let sole_body = sole.0;
    let offsets = sole
        .1
        .iter()
        .map(|p| {
            r.poses[sole_body]
                .inverse_transform_point(&Point3::from(*p))
                .coords
        })
        .collect();
    Ok(LegPoints {
        hip,
        knee: knee_point,
        ankle,
        ball,
        sole: (sole_body, offsets, sole.2),
    })
}

struct ArmPoints {
    shoulder: Point,
    elbow: Point,
    wrist: Point,
    palm: Point,
}

fn arm_points(r: &Robot, arm: &Limb, notes: &mut Vec<String>) -> Result<ArmPoints, ProfileError> {
    let side = arm.side.name();
    let chain = &arm.chain;
    let hand = chain[chain.len() - 1];
    let fail = |what: &str, searched: String| unmatched(r, format!("{side}_{what}"), searched);
    let (hand_pts, hand_what) = r.geometry(hand, true);
    let hand_centre = if hand_pts.is_empty() {
        None
    } else {
        Some(hand_pts.iter().sum::<Vector3<f64>>() / hand_pts.len() as f64)
    };
    // The bone below a body: towards the next pivot down the chain, or the hand's geometry.
    let bone = |i: usize| -> Option<Vector3<f64>> {
        let k = chain.iter().position(|&b| b == i)?;
        let to = match chain.get(k + 1) {
            Some(&n) => r.pivot(n),
            None => hand_centre?,
        };
        (to - r.pivot(i)).try_normalize(1e-9)
    };
    // Elbow: the named body whose joint bends the arm most.
    let (elbows, by_name) = group_of(r, &chain[1..], ELBOW);
    let bend = |i: usize| -> f64 {
        let Some(j) = r.model.bodies[i].joint else {
            return 0.0;
        };
        let axis = r.poses[i].rotation * r.model.joints[j].axis;
        bone(i).map_or(0.5, |b| 1.0 - axis.dot(&b).abs())
    };
    let elbow = if by_name {
        elbows
            .iter()
            .copied()
            .max_by(|&a, &b| bend(a).total_cmp(&bend(b)).then(b.cmp(&a)))
    } else {
        // Unnamed: the body nearest halfway along the arm.
        let (s, h) = (r.pivot(chain[0]), r.pivot(hand));
        let mid = 0.5 * (s + h);
        notes.push(format!(
            "{side}_elbow: no body named {} in the arm; the one nearest halfway from shoulder to hand",
            ELBOW.join("/")
        ));
        chain[1..]
            .iter()
            .copied()
            .min_by(|&a, &b| (r.pivot(a) - mid).norm().total_cmp(&(r.pivot(b) - mid).norm()))
    }
    .ok_or_else(|| fail("elbow", "a jointed body below the shoulder".to_owned()))?;
    let k = chain.iter().position(|&b| b == elbow).unwrap_or(1);
    let elbow_point = r.pivot_point(
        elbow,
        format!(
            "{}: {}, its axis {} across the bone",
            r.described(elbow),
            if by_name {
                format!("named {}", r.named(elbow, ELBOW).unwrap_or("elbow"))
            } else {
                "unnamed, halfway down the arm".to_owned()
            },
            fmt_m(bend(elbow))
        ),
    );
    let shoulder = pick_in_group(r, &chain[..k], SHOULDER, &format!("{side}_shoulder"), notes)
        .ok_or_else(|| fail("shoulder", "a jointed body above the elbow".to_owned()))?;
    // Along the forearm: from the elbow towards the hand.
    let forearm = {
        let to = match chain.get(k + 1) {
            Some(&n) => Some(r.pivot(n)),
            None => hand_centre,
        };
        to.and_then(|t| (t - r.pivot(elbow)).try_normalize(1e-9))
    };
    let below = &chain[k + 1..];
    let far_end = |from: &Vector3<f64>, u: &Vector3<f64>| -> Option<f64> {
        hand_pts.iter().map(|p| (p - from).dot(u)).reduce(f64::max)
    };
    let (wrist, wrist_root) = if !below.is_empty() {
        let p = pick_in_group(r, below, WRIST, &format!("{side}_wrist"), notes)
            .ok_or_else(|| fail("wrist", "a jointed body below the elbow".to_owned()))?;
        let root = r.poses[p.body]
            .transform_point(&Point3::from(p.offset))
            .coords;
        (p, root)
    } else {
        // No joint below the elbow: the hand is one body with the forearm.
        let e = r.pivot(elbow);
        match (forearm, forearm.and_then(|u| far_end(&e, &u))) {
            (Some(u), Some(d)) if d > 0.0 => {
                let w = e + u * (WRIST_ALONG_HAND * d);
                notes.push(format!(
                    "{side}_wrist: no joint below the elbow {}; the wrist is {} of the way to the hand's far end",
                    r.name(elbow),
                    WRIST_ALONG_HAND
                ));
                (
                    r.point_at(
                        elbow,
                        &w,
                        format!(
                            "{}: no joint below the elbow; {} of the way from the elbow to the far end of its {hand_what} ({} m)",
                            r.name(elbow),
                            WRIST_ALONG_HAND,
                            fmt_m(d)
                        ),
                    ),
                    w,
                )
            }
            _ => {
                return Err(fail(
                    "wrist",
                    format!(
                        "a jointed body below the elbow {}, or geometry of the hand beyond it",
                        r.name(elbow)
                    ),
                ));
            }
        }
    };
    // Palm: halfway from the wrist to the far end of the hand.
    let u = hand_centre
        .and_then(|c| (c - r.pivot(elbow)).try_normalize(1e-9))
        .or(forearm);
    let palm = match u.and_then(|u| far_end(&wrist_root, &u).map(|d| (u, d))) {
        Some((u, d)) if d > 0.0 => r.point_at(
            hand,
            &(wrist_root + u * (0.5 * d)),
            format!(
                "halfway from the wrist to the far end of the hand's {hand_what} ({} m beyond the wrist)",
                fmt_m(d)
            ),
        ),
        _ => {
            notes.push(format!(
                "{side} hand {}: no geometry beyond the wrist; the palm is 8 cm beyond it along the forearm",
                r.name(hand)
            ));
            let u = u.unwrap_or_else(Vector3::x);
            r.point_at(hand, &(wrist_root + u * 0.08), "no geometry: 8 cm beyond the wrist".to_owned())
        }
    };
    Ok(ArmPoints {
        shoulder,
        elbow: elbow_point,
        wrist,
        palm,
    })
}

/// Proposes a profile for `model` from its names and geometry (`meshes` as
/// [`RobotModel::load_with_meshes`] gives them; may be empty, the colliders then serve).
pub fn propose_profile(
    model: &RobotModel,
    meshes: &[BodyMesh],
) -> Result<ProposedProfile, ProfileError> {
    let r = Robot::new(model, meshes);
    let mut notes = Vec::new();
    let legs = find_legs(&r)?;
    let arms = find_arms(&r, &legs)?;
    let lp = [
        leg_points(&r, &legs[0], &mut notes)?,
        leg_points(&r, &legs[1], &mut notes)?,
    ];
    let ap = [
        arm_points(&r, &arms[0], &mut notes)?,
        arm_points(&r, &arms[1], &mut notes)?,
    ];
    // Side names that contradict the geometry.
    for limb in legs.iter().chain(&arms) {
        for &b in &limb.chain {
            if let Some(s) = r.name_side(b)
                && s != limb.side
            {
                notes.push(format!(
                    "{}: named {} but on the {} (y = {}) in the default pose",
                    r.name(b),
                    s.name(),
                    limb.side.name(),
                    fmt_m(r.pivot(b).y)
                ));
            }
        }
    }
    let root = |p: &Point| {
        r.poses[p.body]
            .transform_point(&Point3::from(p.offset))
            .coords
    };
    // Pelvis: where the legs branch, at the height of the hips + PELVIS_ABOVE_HIPS_M.
    let pelvis_body = legs[0].top;
    let hips_z = 0.5 * (root(&lp[0].hip).z + root(&lp[1].hip).z);
    let po = r.pivot(pelvis_body);
    let pelvis = r.point_at(
        pelvis_body,
        &Vector3::new(po.x, po.y, hips_z + PELVIS_ABOVE_HIPS_M),
        format!(
            "{}: the body both legs hang from; at the hips' height + {} m (the human pelvis joint's)",
            r.described(pelvis_body),
            fmt_m(PELVIS_ABOVE_HIPS_M)
        ),
    );
    // spine3: where the arms branch, SPINE3_BELOW_SHOULDERS_M below the shoulders.
    let chest = arms[0].top;
    let shoulders_z = 0.5 * (root(&ap[0].shoulder).z + root(&ap[1].shoulder).z);
    let co = r.pivot(chest);
    let chest_named = r
        .named(chest, &["torso", "trunk", "chest", "waist", "spine"])
        .map_or(String::new(), |t| format!(", named {t}"));
    let spine3 = r.point_at(
        chest,
        &Vector3::new(co.x, co.y, (shoulders_z - SPINE3_BELOW_SHOULDERS_M).max(co.z)),
        format!(
            "{}: the body both arms hang from{chest_named}; {} m below the shoulders (not below its origin)",
            r.described(chest),
            fmt_m(SPINE3_BELOW_SHOULDERS_M)
        ),
    );

    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Retarget profile of `{}` PROPOSED by meshmimic_core::retarget::propose from the robot's\n\
         # names and its geometry in the default pose (q = 0; root frame: +x forward, +y left, +z up).\n\
         # Review it before use: each entry says why it was chosen. Robot points are a body plus an\n\
         # offset in its frame (m). One file for both readers: the retarget profile and\n\
         # [velocity_limits] (the robot profile).",
        model.name
    );
    if !notes.is_empty() {
        let _ = writeln!(t, "#\n# Guessed (check these):");
        for n in &notes {
            let _ = writeln!(t, "#   - {n}");
        }
    }
    let _ = writeln!(t, "\nrobot = {}\n", toml_str(&model.name));
    let mut keypoint = |human: &str, p: &Point| {
        let _ = writeln!(t, "# {human} → {}", p.why);
        let _ = writeln!(
            t,
            "[[keypoints]]\nhuman = \"{human}\"\nbody = {}\noffset = {}\n",
            toml_str(r.name(p.body)),
            fmt_v(&p.offset)
        );
    };
    keypoint("pelvis", &pelvis);
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_hip"), &lp[k].hip);
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_knee"), &lp[k].knee);
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_ankle"), &lp[k].ankle);
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_foot"), &lp[k].ball);
    }
    keypoint("spine3", &spine3);
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_shoulder"), &ap[k].shoulder);
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_elbow"), &ap[k].elbow);
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        keypoint(&format!("{s}_wrist"), &ap[k].wrist);
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        let (body, pts, why) = &lp[k].sole;
        let pts: Vec<String> = pts.iter().map(fmt_v).collect();
        let _ = writeln!(
            t,
            "# Sole points of the {s} foot: {why}.\n[feet.{s}]\nbody = {}\npoints = [{}]\n",
            toml_str(r.name(*body)),
            pts.join(", ")
        );
    }
    for (k, s) in [(0, "left"), (1, "right")] {
        let p = &ap[k].palm;
        let _ = writeln!(
            t,
            "# Palm of the {s} hand: {}.\n[hands.{s}]\nbody = {}\npoints = [{}]\n",
            p.why,
            toml_str(r.name(p.body)),
            fmt_v(&p.offset)
        );
    }
    let _ = writeln!(
        t,
        "# Joint velocity limits (rad/s for hinges, m/s for slides): the model's own where it has\n\
         # them (URDF <limit velocity>), else a default ({DEFAULT_HINGE_VELOCITY_RAD_S} rad/s, \
         {DEFAULT_SLIDE_VELOCITY_M_S} m/s), marked.\n[velocity_limits]"
    );
    let mut defaults = 0;
    for j in &model.joints {
        if j.velocity_limit.is_finite() && j.velocity_limit > 0.0 {
            let _ = writeln!(t, "{} = {:?}", toml_key(&j.name), j.velocity_limit);
        } else {
            defaults += 1;
            let v = match j.kind {
                JointKind::Hinge => DEFAULT_HINGE_VELOCITY_RAD_S,
                JointKind::Slide => DEFAULT_SLIDE_VELOCITY_M_S,
            };
            let _ = writeln!(
                t,
                "{} = {v:.1}  # default: the model gives no velocity limit",
                toml_key(&j.name)
            );
        }
    }
    if defaults > 0 {
        notes.push(format!(
            "velocity_limits: {defaults} of {} joints have no limit in the model; defaults proposed",
            model.joints.len()
        ));
    }
    Ok(ProposedProfile {
        toml: t,
        unmatched: notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn name_tokens() {
        assert_eq!(tokens("left_knee_link"), ["left", "knee", "link"]);
        assert_eq!(tokens("Left_Knee_Pitch"), ["left", "knee", "pitch"]);
        assert_eq!(tokens("Shank_Left"), ["shank", "left"]);
        assert_eq!(tokens("l_knee"), ["l", "knee"]);
        assert_eq!(tokens("AAHead_yaw"), ["aa", "head", "yaw"]);
        assert_eq!(tokens("AL1"), ["al", "1"]);
        assert_eq!(tokens("leftHipPitch2"), ["left", "hip", "pitch", "2"]);
        assert_eq!(toml_key("a_b-1"), "a_b-1");
        assert_eq!(toml_key("a b"), "\"a b\"");
    }
}
