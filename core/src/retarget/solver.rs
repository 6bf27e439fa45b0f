//! The MeshRetarget solver: per frame, SQP on the interaction-mesh Laplacian energy under
//! hard linearised constraints, then the TSDF-style global-translation correction.
//!
//! Why SQP with a QP solver and not a penalty method: the constraints are the point of the
//! stage (no penetration, no skating, limits), and a penalty trades them off against the
//! energy; an interior-point QP on 35 variables and ~100 rows solves in well under a
//! millisecond with the dense solver of [`super::qp`], so the hard version is affordable.
//! Each step QP is first solved without slacks (the usual, feasible case); infeasible
//! linearisations (a stance foot that must move, a contact that cannot be kept) are then
//! resolved by slack variables with an exact L1 penalty (`slack_penalty`), one per group
//! (collision, stance): that QP is always feasible and the constraints hold exactly
//! whenever they can. clarabel solves the slack QP when the dense solver fails. A step is
//! kept only when it lowers the merit (objective + penalty on violations beyond a 1 cm
//! band, each group's violation its largest row's, as the QP's slacks measure it);
//! otherwise the box trust region shrinks and the QP is solved again.
//!
//! Variables of one QP: `Δ = [Δp_root (3, world), ω_root (3, world rotation vector),
//! Δq (nq)]`, then the two group slacks. Steppable: [`Retargeter::step`] runs one SQP
//! iteration (or finishes a frame) and returns a snapshot; no thread, no UI type.

use super::mesh::InteractionMesh;
use super::profile::{RetargetProfile, RobotPoint};
use super::qp::{DenseQp, QpSettings};
use super::settings::RetargetSettings;
use super::terrain::TerrainSdf;
use crate::geometry::PointIndex;
use crate::robot::{Collider, RobotModel};
use crate::skeleton::ContactState;
use crate::stats::median;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, UnitQuaternion, Vector3};
use serde::Serialize;
use std::sync::Arc;

/// Constraint violations below this do not count against a step (m).
const MERIT_BAND_M: f64 = 0.01;
/// The level-sole term needs the terrain's normal at every sole point within 10° of the
/// normal under the sole's centre (cos 10°).
const SOLE_PLANE_COS: f64 = 0.985;
/// ... and that normal within 45° of up (cos 45°): a surface a foot can stand on.
const SOLE_SUPPORT_COS: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// A robot configuration: root pose and joint values (model order).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotConfig {
    pub root_pos: Vector3<f64>,
    pub root_rot: UnitQuaternion<f64>,
    pub q: Vec<f64>,
}

/// One collision sphere of the robot (capsules are covered by spheres along their axis).
#[derive(Clone, Debug, PartialEq)]
pub struct CollisionSphere {
    pub body: usize,
    pub center: Vector3<f64>,
    pub radius: f64,
}

/// The spheres covering a robot's colliders: a capsule gets spheres along its segment no
/// farther apart than 0.6 of its radius (the covering's surface then dips at most 5 % of the
/// radius between spheres).
pub fn collision_spheres(robot: &RobotModel) -> Vec<CollisionSphere> {
    let mut out = Vec::new();
    for (b, body) in robot.bodies.iter().enumerate() {
        for c in &body.colliders {
            match c {
                Collider::Sphere { center, radius } => out.push(CollisionSphere {
                    body: b,
                    center: *center,
                    radius: *radius,
                }),
                Collider::Capsule { a, b: e, radius } => {
                    let len = (e - a).norm();
                    let n = ((len / (0.6 * radius.max(1e-3))).ceil() as usize).max(1);
                    for i in 0..=n {
                        let s = i as f64 / n as f64;
                        out.push(CollisionSphere {
                            body: b,
                            center: a + (e - a) * s,
                            radius: *radius,
                        });
                    }
                }
            }
        }
    }
    out
}

/// Everything the retargeter needs that does not change while it runs.
pub struct RetargetProblem {
    pub robot: RobotModel,
    pub profile: RetargetProfile,
    pub settings: RetargetSettings,
    pub terrain: TerrainSdf,
    pub fps: f64,
    /// Human-to-robot size ratio.
    pub scale: f64,
    /// Per frame, the scaled human keypoints (profile order): the robot's targets.
    pub targets: Vec<Vec<Vector3<f64>>>,
    /// Per frame, left / right foot in stance.
    pub stance: Vec<[bool; 2]>,
    /// How the ball-of-foot keypoints were turned to the person's feet (left, right).
    pub foot_calibration: [Option<super::feet::FootCalibration>; 2],
    /// Per frame, left / right hand in contact (the reconstruction's contact state).
    pub hand_contact: Vec<[bool; 2]>,
    pub spheres: Vec<CollisionSphere>,
    /// Per foot, the two ends of its sole's width through the sole's centre, in the foot
    /// body's frame (the level-sole term's points; `None` without a sole or a ball point).
    pub sole_edges: [Option<[RobotPoint; 2]>; 2],
    /// Keypoints that get dense terrain samples around them: those on the bodies of the
    /// feet and hands (where contacts happen).
    near_keypoints: Vec<usize>,
    global_samples: Vec<Point3<f64>>,
    dense_samples: Vec<Point3<f64>>,
    dense_index: PointIndex,
}

/// The human as the retargeter takes it: metric, export frame (z up, terrain at z ≥ 0).
pub struct HumanMotion<'a> {
    pub fps: f64,
    /// Per frame, all joints (the clip's `joint_names` order).
    pub joints: &'a [Vec<Vector3<f64>>],
    /// Per frame, the reconstruction's contact state: left foot, right foot, left hand,
    /// right hand.
    pub contacts: &'a [ContactState],
}

fn world_point(poses: &[Isometry3<f64>], p: &RobotPoint) -> Vector3<f64> {
    (poses[p.body] * Point3::from(p.offset)).coords
}

/// The targets with every limb segment at the robot's length: each keypoint whose human
/// joint has a keypoint ancestor in the SMPL-X tree is placed at its parent's target plus the
/// human's segment (joint minus parent joint) times that segment's robot/human length ratio
/// (robot keypoints at the default pose, human median over the clip); the others keep
/// `uniform` (the whole body scaled by `scale`).
///
/// Why: one scale from the legs made the G1's trunk too long for its targets (hips to
/// shoulders 0.42 m on the robot, 0.31 m on a scaled real walker): the solver pitched the
/// pelvis forward (median 23° on the benchmark's walk, kicks and dance) against the waist,
/// and waist_pitch sat at its limit on 71–100 % of the benchmark's frames and on 91–99 % of
/// the eight built-in scenes' (true motion and terrain). Scaling each segment to the
/// robot's (as GMR's per-body scale table does) keeps the person's directions with the
/// robot's proportions. The lower ankle is then put back where the uniform scaling had it,
/// so the body stands on the ground at the robot's own height.
fn segment_scaled(
    profile: &RetargetProfile,
    joints: &[Vec<Vector3<f64>>],
    uniform: &[Vec<Vector3<f64>>],
    robot_kp: &[Vector3<f64>],
    scale: f64,
) -> Vec<Vec<Vector3<f64>>> {
    use crate::skeleton::{BODY_JOINT_NAMES, BODY_JOINT_PARENTS};
    let n = profile.keypoints.len();
    let of_name = |name: &str| profile.keypoints.iter().position(|k| k.human_name == name);
    // Nearest keypoint ancestor of each keypoint in the SMPL-X tree.
    let parent: Vec<Option<usize>> = profile
        .keypoints
        .iter()
        .map(|k| {
            let mut j = BODY_JOINT_NAMES.iter().position(|n| *n == k.human_name)?;
            loop {
                j = BODY_JOINT_PARENTS[j]?;
                if let Some(p) = of_name(BODY_JOINT_NAMES[j]) {
                    return Some(p);
                }
            }
        })
        .collect();
    let ratio: Vec<f64> = (0..n)
        .map(|k| {
            let Some(p) = parent[k] else { return scale };
            let (hj, hp) = (
                profile.keypoints[k].human_joint,
                profile.keypoints[p].human_joint,
            );
            let human = median(joints.iter().map(|js| (js[hj] - js[hp]).norm()).collect());
            let robot = (robot_kp[k] - robot_kp[p]).norm();
            match human {
                Some(h) if h > 1e-3 && robot > 1e-3 => (robot / h).clamp(0.2, 5.0),
                _ => scale,
            }
        })
        .collect();
    // Parents before children: BODY_JOINT_NAMES lists every joint after its parent.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&k| {
        BODY_JOINT_NAMES
            .iter()
            .position(|j| *j == profile.keypoints[k].human_name)
    });
    let ankles = ["left_ankle", "right_ankle"].map(of_name);
    joints
        .iter()
        .zip(uniform)
        .map(|(js, u)| {
            let mut t = u.clone();
            for &k in &order {
                if let Some(p) = parent[k] {
                    let (hj, hp) = (
                        profile.keypoints[k].human_joint,
                        profile.keypoints[p].human_joint,
                    );
                    t[k] = t[p] + (js[hj] - js[hp]) * ratio[k];
                }
            }
            // Back on the ground: the lower ankle where the uniform scaling put it (at the
            // robot's ankle height over the person's sole level), the body above it at the
            // robot's proportions.
            let lower = ankles
                .iter()
                .flatten()
                .min_by(|&&a, &&b| {
                    let z = |k: usize| js[profile.keypoints[k].human_joint].z;
                    z(a).total_cmp(&z(b))
                })
                .copied();
            if let Some(a) = lower {
                let dz = u[a].z - t[a].z;
                for p in &mut t {
                    p.z += dz;
                }
            }
            t
        })
        .collect()
}

/// Per frame, left / right foot in stance: the human's ankle near the terrain and slow —
/// under [`STANCE_SPEED_M_S`] horizontally, or under [`CONTACT_STANCE_SPEED_M_S`] where the
/// reconstruction says the foot is in contact. The speed is taken over ±2 frames so a
/// reconstruction's frame-to-frame jitter does not break a stance.
///
/// The reconstruction's contact alone is not enough: its contacts are proximity to the
/// terrain, and a walking foot swings within 10 cm of the ground — on the benchmark's
/// bn_walk the reconstruction has each foot in contact on 175 of 195 frames. Anchored on
/// those, the robot's swing foot stayed behind at 3 m/s of the person's and lagged by up
/// to 60 cm.
fn detect_stance(
    human: &HumanMotion,
    terrain: &TerrainSdf,
    ankles: [Option<usize>; 2],
    e_h: f64,
    stance_height_m: f64,
) -> Vec<[bool; 2]> {
    let t_len = human.joints.len();
    let dt = 1.0 / human.fps.max(1e-6);
    (0..t_len)
        .map(|t| {
            let mut s = [false; 2];
            for f in 0..2 {
                let Some(a) = ankles[f] else { continue };
                let p = human.joints[t][a];
                let near = terrain.distance(&p) - e_h < stance_height_m;
                let (t0, t1) = (t.saturating_sub(2), (t + 2).min(t_len - 1));
                let speed = if t1 > t0 {
                    (human.joints[t1][a] - human.joints[t0][a]).xy().norm()
                        / ((t1 - t0) as f64 * dt)
                } else {
                    0.0
                };
                let contact = human.contacts.get(t).is_some_and(|c| c[f]);
                let limit = if contact {
                    CONTACT_STANCE_SPEED_M_S
                } else {
                    STANCE_SPEED_M_S
                };
                s[f] = near && speed < limit;
            }
            s
        })
        .collect()
}

/// A foot slower than this near the terrain is in stance (m/s, horizontal).
const STANCE_SPEED_M_S: f64 = 0.4;
/// The same where the reconstruction has the foot in contact.
const CONTACT_STANCE_SPEED_M_S: f64 = 1.0;

/// Moves the scaled targets so that a stance foot's ankle is where the person's was.
///
/// Scaling the human about the pelvis column pulls every foot towards the pelvis by
/// (1 − scale) of its offset: 8–40 cm on real motion (the fidelity benchmark), so the robot
/// stepped beside the boxes the person stood on. Per foot, the correction on a stance frame
/// is the person's ankle (lifted from the person's to the robot's ankle height, `lift`)
/// minus the scaled ankle; between stance frames it is interpolated linearly (held before
/// the first and after the last), so it is continuous in time and a landing foot arrives
/// where the person's did. The ankle and ball keypoints of a leg take its foot's
/// correction, the knee half of it and half of the body's, everything else the body's: the
/// mean of the two feet's.
fn support_corrections(
    profile: &RetargetProfile,
    human: &HumanMotion,
    stance: &[[bool; 2]],
    lift: Vector3<f64>,
    targets: &mut [Vec<Vector3<f64>>],
) {
    let kp = |name: &str| profile.keypoints.iter().position(|k| k.human_name == name);
    let sides = ["left", "right"];
    let ankle = sides.map(|s| kp(&format!("{s}_ankle")));
    let t_len = targets.len().min(stance.len()).min(human.joints.len());
    let mut corr: [Vec<Option<Vector3<f64>>>; 2] = [vec![None; t_len], vec![None; t_len]];
    for f in 0..2 {
        let Some(k) = ankle[f] else { continue };
        let j = profile.keypoints[k].human_joint;
        for t in (0..t_len).filter(|&t| stance[t][f]) {
            corr[f][t] = Some(human.joints[t][j] + lift - targets[t][k]);
        }
    }
    let filled = corr.map(|c| interpolate_gaps(&c));
    let (Some(left), Some(right)) = (&filled[0], &filled[1]) else {
        // One foot never stands: the body follows the other one; neither: no correction.
        let Some(only) = filled.iter().flatten().next() else {
            return;
        };
        for (row, c) in targets.iter_mut().zip(only) {
            for p in row.iter_mut() {
                *p += c;
            }
        }
        return;
    };
    let leg_of = |name: &str| -> Option<(usize, bool)> {
        let (f, part) = sides
            .iter()
            .enumerate()
            .find_map(|(f, s)| Some((f, name.strip_prefix(s)?.strip_prefix('_')?)))?;
        match part {
            "ankle" | "foot" | "heel" | "toe" | "toes" | "big_toe" | "small_toe" => Some((f, true)),
            "knee" => Some((f, false)),
            _ => None,
        }
    };
    let legs: Vec<Option<(usize, bool)>> = profile
        .keypoints
        .iter()
        .map(|k| leg_of(&k.human_name))
        .collect();
    for t in 0..t_len {
        let feet = [left[t], right[t]];
        let body = (feet[0] + feet[1]) * 0.5;
        for (p, leg) in targets[t].iter_mut().zip(&legs) {
            *p += match leg {
                Some((f, true)) => feet[*f],
                Some((f, false)) => (feet[*f] + body) * 0.5,
                None => body,
            };
        }
    }
}

/// Fills the gaps of a per-frame series linearly between known values, holding the first
/// and last known ones at the ends; `None` when no value is known.
fn interpolate_gaps(v: &[Option<Vector3<f64>>]) -> Option<Vec<Vector3<f64>>> {
    let known: Vec<usize> = (0..v.len()).filter(|&t| v[t].is_some()).collect();
    let (&first, &last) = (known.first()?, known.last()?);
    let mut out = vec![Vector3::zeros(); v.len()];
    for t in 0..v.len() {
        out[t] = if t <= first {
            v[first]?
        } else if t >= last {
            v[last]?
        } else if let Some(x) = v[t] {
            x
        } else {
            let i = known.partition_point(|&k| k < t);
            let (a, b) = (known[i - 1], known[i]);
            let w = (t - a) as f64 / (b - a) as f64;
            v[a]? * (1.0 - w) + v[b]? * w
        };
    }
    Some(out)
}

impl RetargetProblem {
    /// Scales the human to the robot, detects stance, samples the terrain.
    pub fn new(
        robot: RobotModel,
        profile: RetargetProfile,
        settings: RetargetSettings,
        terrain: TerrainSdf,
        terrain_mesh: &crate::mesh::TriangleMesh,
        human: &HumanMotion,
    ) -> Self {
        let t_len = human.joints.len();
        let kp_index = |name: &str| profile.keypoints.iter().position(|k| k.human_name == name);
        let joint = |name: &str| kp_index(name).map(|i| profile.keypoints[i].human_joint);
        let ankles = [joint("left_ankle"), joint("right_ankle")];
        let hips = [joint("left_hip"), joint("right_hip")];
        let knees = [joint("left_knee"), joint("right_knee")];
        let pelvis = joint("pelvis").unwrap_or(profile.keypoints[0].human_joint);

        // Human ankle height above the terrain in stance (e_h) and leg length.
        let mut heights = Vec::new();
        for (t, js) in human.joints.iter().enumerate() {
            for f in 0..2 {
                if let Some(a) = ankles[f]
                    && human.contacts.get(t).is_some_and(|c| c[f])
                {
                    let d = terrain.distance(&js[a]);
                    if d.is_finite() && d < terrain.far_m {
                        heights.push(d);
                    }
                }
            }
        }
        let e_h = median(heights).unwrap_or(0.08).clamp(0.0, 0.3);
        let mut legs = Vec::new();
        for js in human.joints {
            for f in 0..2 {
                if let (Some(h), Some(k), Some(a)) = (hips[f], knees[f], ankles[f]) {
                    legs.push((js[h] - js[k]).norm() + (js[k] - js[a]).norm());
                }
            }
        }
        let human_leg = median(legs).unwrap_or(0.8) + e_h;

        // The robot's: at its default pose.
        let zero = vec![0.0; robot.nq()];
        let poses = robot.fk(&Vector3::zeros(), &UnitQuaternion::identity(), &zero);
        let kp_world =
            |i: Option<usize>| i.map(|i| world_point(&poses, &profile.keypoints[i].robot));
        let spheres = collision_spheres(&robot);
        let foot_bottom = |f: usize| -> Option<f64> {
            let body = profile.feet[f].first()?.body;
            let lowest = spheres
                .iter()
                .filter(|s| s.body == body)
                .map(|s| (poses[body] * Point3::from(s.center)).z - s.radius)
                .fold(f64::INFINITY, f64::min);
            lowest.is_finite().then_some(lowest)
        };
        let mut e_rs = Vec::new();
        let mut robot_legs = Vec::new();
        for f in 0..2 {
            let (h, k, a) = (
                kp_world(kp_index(["left_hip", "right_hip"][f])),
                kp_world(kp_index(["left_knee", "right_knee"][f])),
                kp_world(kp_index(["left_ankle", "right_ankle"][f])),
            );
            if let (Some(h), Some(k), Some(a), Some(bottom)) = (h, k, a, foot_bottom(f)) {
                e_rs.push(a.z - bottom);
                robot_legs.push((h - k).norm() + (k - a).norm());
            }
        }
        let e_r = median(e_rs).unwrap_or(0.04);
        let robot_leg = median(robot_legs).unwrap_or(0.6) + e_r;
        let scale = (robot_leg / human_leg).clamp(0.2, 5.0);

        // Targets: scale about the pelvis column at the lowest ankle's sole level, then lift
        // so a stance ankle sits at the robot's ankle height; then each limb segment takes
        // the robot's own length (below).
        let uniform: Vec<Vec<Vector3<f64>>> = human
            .joints
            .iter()
            .map(|js| {
                let low = ankles
                    .iter()
                    .flatten()
                    .map(|&a| js[a].z)
                    .fold(f64::INFINITY, f64::min);
                let low = if low.is_finite() {
                    low
                } else {
                    js[pelvis].z - 0.9
                };
                let c = Vector3::new(js[pelvis].x, js[pelvis].y, low - e_h);
                let lift = Vector3::new(0.0, 0.0, e_r - scale * e_h);
                profile
                    .keypoints
                    .iter()
                    .map(|k| c + (js[k.human_joint] - c) * scale + lift)
                    .collect()
            })
            .collect();
        let robot_kp: Vec<Vector3<f64>> = (0..profile.keypoints.len())
            .map(|i| kp_world(Some(i)).unwrap_or_default())
            .collect();
        let mut targets = segment_scaled(&profile, human.joints, &uniform, &robot_kp, scale);
        let stance = detect_stance(human, &terrain, ankles, e_h, settings.stance_height_m);
        let foot_calibration =
            super::feet::calibrate_feet(&profile, human.joints, &stance, &terrain, &mut targets);
        let lift = Vector3::new(0.0, 0.0, e_r - e_h);
        support_corrections(&profile, human, &stance, lift, &mut targets);
        let hand_contact = (0..t_len)
            .map(|t| human.contacts.get(t).map_or([false; 2], |c| [c[2], c[3]]))
            .collect();

        // Terrain samples over the clip's region.
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for ps in &targets {
            for p in ps {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
        }
        let pad = Vector3::new(1.5, 1.5, 0.5);
        let (lo, hi) = if lo.x.is_finite() {
            (lo - pad, hi + pad)
        } else {
            (Vector3::repeat(-3.0), Vector3::repeat(3.0))
        };
        // One sampling of the surface: the dense set, thinned again for the global one.
        let dense_samples = super::terrain::surface_samples(
            terrain_mesh,
            &terrain,
            &lo,
            &hi,
            settings.near_spacing_m,
        );
        let dense: Vec<Vector3<f64>> = dense_samples.iter().map(|p| p.coords).collect();
        let global_samples = super::terrain::thin(&dense, settings.global_spacing_m);
        let dense_index = PointIndex::new(&dense);
        let contact_bodies: Vec<usize> = profile
            .feet
            .iter()
            .chain(&profile.hands)
            .flatten()
            .map(|p| p.body)
            .collect();
        let near_keypoints = profile
            .keypoints
            .iter()
            .enumerate()
            .filter(|(_, k)| contact_bodies.contains(&k.robot.body))
            .map(|(i, _)| i)
            .collect();
        let sole_edges = [0, 1].map(|f| super::feet::sole_edges(&profile, f));
        Self {
            near_keypoints,
            foot_calibration,
            robot,
            profile,
            settings,
            terrain,
            fps: human.fps,
            scale,
            targets,
            stance,
            hand_contact,
            spheres,
            sole_edges,
            global_samples,
            dense_samples,
            dense_index,
        }
    }

    /// The level-sole term of frame `t`: for each foot in the human's stance within
    /// `collision_active_m` of the terrain, the terrain's normal under it and the height
    /// of the sole's one side above its other along that normal (0 when the sole lies level
    /// across its width). Only the foot's roll enters: not where it stands (the person's
    /// footprint), nor its pitch, which the person's ankle → ball direction gives (a heel
    /// raised to step up stays raised). A sole over more than one plane (a box edge) or
    /// over a surface steeper than 45° gets no term.
    fn stance_soles<'p>(&'p self, poses: &[Isometry3<f64>], t: usize) -> Vec<StanceSole<'p>> {
        let mut out = Vec::new();
        for f in 0..2 {
            let Some([sa, sb]) = &self.sole_edges[f] else {
                continue;
            };
            if !self.stance[t][f] {
                continue;
            }
            let (a, b) = (world_point(poses, sa), world_point(poses, sb));
            let centre = 0.5 * (a + b);
            let (d, grad) = self.terrain.distance_and_gradient(&centre);
            let Some(normal) = grad.try_normalize(1e-9) else {
                continue;
            };
            // One plane under the whole sole: where the foot straddles a box edge the
            // distance's gradient turns diagonal, and levelling the sole to it would tilt
            // the foot off the box top; the collision rows alone hold such a foot.
            let one_plane = self.profile.feet[f].iter().all(|pt| {
                let (_, g) = self.terrain.distance_and_gradient(&world_point(poses, pt));
                g.try_normalize(1e-9)
                    .is_some_and(|g| g.dot(&normal) > SOLE_PLANE_COS)
            });
            // A surface one can stand on (within 45° of level): beside a box's side the
            // distance's gradient is horizontal, and "level" against it would yaw the foot.
            // The term acts from `collision_active_m` above the surface, so a landing foot
            // arrives level. (Acting only within the 2 cm stance band, the benchmark's frames
            // with a joint at a limit went from 55.9 to 60.6 %: the jumps' feet landed
            // rolled and their anchors held them so. It did keep cb1's right leg out of the
            // hip-yaw branch it falls into as its foot nears the box top.)
            if d >= self.settings.collision_active_m || !one_plane || normal.z < SOLE_SUPPORT_COS {
                continue;
            }
            out.push(StanceSole {
                edges: [(sa, a), (sb, b)],
                normal,
                residual: normal.dot(&(a - b)),
            });
        }
        out
    }

    /// World positions of the keypoints (profile order) at body `poses`.
    pub fn keypoints_at(&self, poses: &[Isometry3<f64>]) -> Vec<Vector3<f64>> {
        self.profile
            .keypoints
            .iter()
            .map(|k| world_point(poses, &k.robot))
            .collect()
    }

    /// The collision sphere of a hand's body nearest the terrain at `poses`:
    /// (φ = d − r, centre, ∇d, body).
    pub fn nearest_hand_sphere(
        &self,
        poses: &[Isometry3<f64>],
        hand: usize,
    ) -> Option<(f64, Vector3<f64>, Vector3<f64>, usize)> {
        let body = self.profile.hands[hand].first()?.body;
        self.spheres
            .iter()
            .filter(|sp| sp.body == body)
            .map(|sp| {
                let c = (poses[sp.body] * Point3::from(sp.center)).coords;
                let (d, g) = self.terrain.distance_and_gradient(&c);
                (d - sp.radius, c, g, body)
            })
            .filter(|x| x.2.norm_squared() > 0.0)
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.targets.len()
    }

    /// The terrain samples of frame `t`'s interaction mesh: the global set plus the dense
    /// samples within `near_radius_m` of a keypoint.
    pub fn frame_samples(&self, t: usize) -> Vec<Point3<f64>> {
        let mut out = self.global_samples.clone();
        if self.settings.near_radius_m > 0.0 {
            let mut ids: Vec<usize> = self
                .near_keypoints
                .iter()
                .flat_map(|&k| {
                    self.dense_index
                        .within(&self.targets[t][k], self.settings.near_radius_m)
                })
                .collect();
            ids.sort_unstable();
            ids.dedup();
            out.extend(ids.into_iter().map(|i| self.dense_samples[i]));
        }
        out
    }

    /// The interaction mesh of frame `t`.
    pub fn frame_mesh(&self, t: usize) -> InteractionMesh {
        let weights: Vec<f64> = self.profile.keypoints.iter().map(|k| k.weight).collect();
        InteractionMesh::new(&self.targets[t], &weights, &self.frame_samples(t))
    }

    /// The starting configuration of frame 0: the robot's default joints, its pelvis on
    /// the pelvis target, facing like the human's hips.
    pub fn initial_config(&self) -> RobotConfig {
        let kp = |name: &str| {
            self.profile
                .keypoints
                .iter()
                .position(|k| k.human_name == name)
                .map(|i| self.targets[0][i])
        };
        let root_rot = match (kp("left_hip"), kp("right_hip")) {
            (Some(l), Some(r)) => {
                let left = Vector3::new(l.x - r.x, l.y - r.y, 0.0);
                let yaw = (-left.x).atan2(left.y);
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            }
            _ => UnitQuaternion::identity(),
        };
        // The pelvis keypoint is a point of the root body (an offset from its frame).
        let pelvis = self
            .profile
            .keypoints
            .iter()
            .position(|k| k.human_name == "pelvis");
        let root_pos = match pelvis {
            Some(i) if self.profile.keypoints[i].robot.body == 0 => {
                self.targets[0][i] - root_rot * self.profile.keypoints[i].robot.offset
            }
            Some(i) => self.targets[0][i],
            None => self.targets[0][0],
        };
        let q = vec![0.0; self.robot.nq()];
        // Lift onto the terrain: the default pose's straight legs are longer than the
        // (crouched, scaled) human's, so the pelvis target alone would sink the feet.
        let poses = self.robot.fk(&root_pos, &root_rot, &q);
        let lowest = self
            .spheres
            .iter()
            .map(|s| {
                let c = (poses[s.body] * Point3::from(s.center)).coords;
                self.terrain.distance(&c) - s.radius
            })
            .fold(f64::INFINITY, f64::min);
        let lift = (self.settings.collision_margin_m - lowest).max(0.0);
        RobotConfig {
            root_pos: root_pos + Vector3::z() * if lift.is_finite() { lift } else { 0.0 },
            root_rot,
            q,
        }
    }
}

/// One stance foot's level-sole term (see [`RetargetProblem::stance_soles`]): the two
/// ends of the sole's width, in the world, and the terrain's normal under them.
struct StanceSole<'p> {
    edges: [(&'p RobotPoint, Vector3<f64>); 2],
    normal: Vector3<f64>,
    residual: f64,
}

/// What one step reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RetargetSnapshot {
    pub frame: usize,
    pub iteration: usize,
    /// Laplacian energy `Σ w ‖ΔL‖²` (m²) at the start of the iteration.
    pub laplacian: f64,
    /// Total objective (Laplacian + smoothness) at the start of the iteration.
    pub total: f64,
    /// Largest variable change of the step (m or rad).
    pub step: f64,
    /// Sum of slacks (m): 0 when every hard constraint could be kept.
    pub slack: f64,
    pub active_collisions: usize,
    pub stance: [bool; 2],
    /// Translation correction applied when the frame finished (m).
    pub correction_m: f64,
    pub frame_done: bool,
    pub finished: bool,
}

/// The result of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameResult {
    pub config: RobotConfig,
    pub laplacian: f64,
    pub iterations: usize,
    pub slack: f64,
    pub correction_m: f64,
}

/// The steppable retargeter.
pub struct Retargeter {
    pub problem: Arc<RetargetProblem>,
    /// Finished frames, in order.
    pub frames: Vec<FrameResult>,
    current: RobotConfig,
    state: Option<FrameState>,
    iteration: usize,
    /// Trust-region radius of the frame being solved.
    radius: f64,
    /// The merit of `current` in the frame being solved, once known (the accepted trial's).
    merit_current: Option<f64>,
    /// Step QPs the dense solver could not solve (clarabel solved them).
    pub qp_fallbacks: usize,
    /// Step QPs solved.
    pub qp_solves: usize,
}

/// One foot's sole points against the previous frame's result.
struct FootAnchor {
    /// In the human's stance in this frame and the previous one: hard anchoring.
    anchored: bool,
    /// How far the anchored sole may rise (m): the depth below the collision margin of the
    /// foot's deepest sphere in the previous frame. Without it a foot that ended a frame
    /// slightly in the terrain (the translation correction tolerates `tau_safety_m`) is
    /// held there by its anchoring and pushed out by its collision rows at once.
    lift: f64,
    /// Each sole point, its previous-frame position, and whether that was within the
    /// stance band of the terrain (anti-skate applies to those when not anchored).
    points: Vec<(RobotPoint, Vector3<f64>, bool)>,
}

/// What a frame's iterations share: its interaction mesh and the previous frame's feet,
/// computed once when the frame starts.
struct FrameState {
    mesh: InteractionMesh,
    /// Empty on frame 0.
    feet: Vec<FootAnchor>,
}

struct Linearisation {
    h: DMatrix<f64>,
    g: DVector<f64>,
    laplacian: f64,
    total: f64,
    /// Soft rows `a·Δ ≤ b + slack_g`, two groups (collision, stance), one slack each.
    soft: [Vec<(DVector<f64>, f64)>; 2],
    active_collisions: usize,
}

impl Retargeter {
    pub fn new(problem: Arc<RetargetProblem>) -> Self {
        let current = problem.initial_config();
        Self {
            problem,
            frames: Vec::new(),
            current,
            state: None,
            iteration: 0,
            radius: 0.0,
            merit_current: None,
            qp_fallbacks: 0,
            qp_solves: 0,
        }
    }

    /// Warm restart from frame `t` (keeps frames before it).
    pub fn restart_from(&mut self, t: usize) {
        self.frames.truncate(t);
        self.current = self
            .frames
            .last()
            .map_or_else(|| self.problem.initial_config(), |f| f.config.clone());
        self.state = None;
        self.iteration = 0;
    }

    /// The frame being solved (== frames() when finished).
    pub fn frame(&self) -> usize {
        self.frames.len()
    }

    pub fn is_finished(&self) -> bool {
        self.frames.len() >= self.problem.frames()
    }

    /// The configuration being solved.
    pub fn current(&self) -> &RobotConfig {
        &self.current
    }

    /// Runs to the end; returns the last snapshot of each frame.
    pub fn run(&mut self) -> Vec<RetargetSnapshot> {
        let mut out = Vec::new();
        while !self.is_finished() {
            let s = self.step();
            if s.frame_done {
                out.push(s);
            }
        }
        out
    }

    /// One SQP iteration on the current frame; when it converges (or hits its iteration
    /// limit) the frame is corrected, stored, and the next frame is warm-started.
    pub fn step(&mut self) -> RetargetSnapshot {
        let p = self.problem.clone();
        let t = self.frames.len();
        if t >= p.frames() {
            return RetargetSnapshot {
                frame: t,
                iteration: 0,
                laplacian: 0.0,
                total: 0.0,
                step: 0.0,
                slack: 0.0,
                active_collisions: 0,
                stance: [false; 2],
                correction_m: 0.0,
                frame_done: true,
                finished: true,
            };
        }
        let state = match self.state.take() {
            Some(st) => st,
            None => {
                self.iteration = 0;
                self.radius = p.settings.trust_region;
                self.merit_current = None;
                self.frame_state(t)
            }
        };
        let lin = self.linearise(&state, t);
        // Trust-region SQP: a step is accepted when it lowers the merit (objective + exact
        // penalty on the violated hard constraints); otherwise the region shrinks and the
        // QP is solved again from the same point.
        let merit0 = match self.merit_current.take() {
            Some(m) => m,
            None => self.merit(&state, t, &self.current),
        };
        let mut merit1 = merit0;
        let mut radius = self.radius;
        let mut step = 0.0;
        let mut slack = 0.0;
        let mut accepted = false;
        for _ in 0..4 {
            let (delta, sl, fallback) = self.solve_qp(&lin, t, radius);
            self.qp_fallbacks += usize::from(fallback);
            self.qp_solves += 1;
            let trial = self.applied(&self.current, &delta, t);
            let m1 = self.merit(&state, t, &trial);
            let size = delta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if m1 <= merit0 || size < p.settings.step_tolerance {
                step = size;
                slack = sl;
                merit1 = m1;
                self.current = trial;
                accepted = true;
                radius = (radius * 2.0).min(p.settings.trust_region);
                break;
            }
            radius *= 0.4;
            if radius < 1e-5 {
                break;
            }
        }
        self.radius = radius;
        self.merit_current = Some(merit1);
        self.iteration += 1;
        let limit = if t == 0 {
            p.settings.first_frame_iterations
        } else {
            p.settings.max_iterations
        }
        .max(1.0) as usize;
        let small_gain =
            merit0 - merit1 <= p.settings.objective_tolerance * merit0.abs().max(1e-12);
        // A small gain only ends the frame when the step was not cut by the region.
        let done = !accepted
            || step < p.settings.step_tolerance
            || (self.iteration >= 2 && small_gain && step < 0.5 * radius)
            || self.iteration >= limit;
        let mut snap = RetargetSnapshot {
            frame: t,
            iteration: self.iteration,
            laplacian: lin.laplacian,
            total: lin.total,
            step,
            slack,
            active_collisions: lin.active_collisions,
            stance: p.stance[t],
            correction_m: 0.0,
            frame_done: false,
            finished: false,
        };
        if done {
            self.merit_current = None;
            let correction = self.correct_translation();
            let poses = p.robot.fk(
                &self.current.root_pos,
                &self.current.root_rot,
                &self.current.q,
            );
            let kps = p.keypoints_at(&poses);
            let laplacian = state.mesh.energy(&kps);
            self.frames.push(FrameResult {
                config: self.current.clone(),
                laplacian,
                iterations: self.iteration,
                slack,
                correction_m: correction,
            });
            snap.correction_m = correction;
            snap.frame_done = true;
            snap.finished = self.is_finished();
        } else {
            self.state = Some(state);
        }
        snap
    }

    /// The current frame's objective (Laplacian + smoothness, without damping) and its
    /// gradient in the step variables `[Δp_root, ω_root, Δq]` at `config` (for tests and
    /// the studio's read-outs).
    pub fn objective_and_gradient(&mut self, config: &RobotConfig) -> (f64, DVector<f64>) {
        let t = self
            .frames
            .len()
            .min(self.problem.frames().saturating_sub(1));
        let state = self.state.take().unwrap_or_else(|| self.frame_state(t));
        let saved = std::mem::replace(&mut self.current, config.clone());
        let lin = self.linearise(&state, t);
        self.current = saved;
        self.state = Some(state);
        (lin.total, lin.g)
    }

    /// The state frame `t`'s iterations share (see [`FrameState`]).
    fn frame_state(&self, t: usize) -> FrameState {
        let p = &self.problem;
        let mut feet = Vec::new();
        if t > 0
            && let Some(prev) = self.prev()
        {
            let prev_poses = p.robot.fk(&prev.root_pos, &prev.root_rot, &prev.q);
            for f in 0..2 {
                let body = p.profile.feet[f].first().map(|pt| pt.body);
                let lift = p
                    .spheres
                    .iter()
                    .filter(|sp| Some(sp.body) == body)
                    .map(|sp| {
                        let c = (prev_poses[sp.body] * Point3::from(sp.center)).coords;
                        p.settings.collision_margin_m - (p.terrain.distance(&c) - sp.radius)
                    })
                    .fold(0.0f64, f64::max);
                feet.push(FootAnchor {
                    anchored: p.stance[t][f] && p.stance[t - 1][f],
                    lift,
                    points: p.profile.feet[f]
                        .iter()
                        .map(|pt| {
                            let before = world_point(&prev_poses, pt);
                            let near = p.terrain.distance(&before) <= crate::quality::STANCE_BAND_M;
                            (pt.clone(), before, near)
                        })
                        .collect(),
                });
            }
        }
        FrameState {
            mesh: p.frame_mesh(t),
            feet,
        }
    }

    fn prev(&self) -> Option<&RobotConfig> {
        self.frames.last().map(|f| &f.config)
    }

    fn linearise(&self, state: &FrameState, t: usize) -> Linearisation {
        let mesh = &state.mesh;
        let p = &self.problem;
        let s = &p.settings;
        let robot = &p.robot;
        let nq = robot.nq();
        let n = 6 + nq;
        let c = &self.current;
        let poses = robot.fk(&c.root_pos, &c.root_rot, &c.q);
        let kps = p.keypoints_at(&poses);
        let jac: Vec<nalgebra::Matrix3xX<f64>> = p
            .profile
            .keypoints
            .iter()
            .zip(&kps)
            .map(|(k, w)| robot.point_jacobian(&poses, &c.q, k.robot.body, w))
            .collect();
        // Gauss–Newton model of the Laplacian energy. Each row's Jacobian is a combination
        // Σ_k c_rk J_k of keypoint Jacobians, so JᵀWJ = Σ_kl M_kl J_kᵀ J_l with the K×K
        // matrix M = Σ_r w_r c_r c_rᵀ (the mesh's, computed once per frame).
        let residuals = mesh.residuals(&kps);
        let kn = kps.len();
        let mut laplacian = 0.0;
        let mut coeff_r = vec![Vector3::zeros(); kn];
        for (row, r) in mesh.rows.iter().zip(&residuals) {
            let w = row.weight * s.laplacian_weight;
            if let Some(i) = row.keypoint {
                coeff_r[i] += r * w;
            }
            for &k in &row.neighbours {
                coeff_r[k] -= r * (w * row.inv_degree);
            }
            laplacian += row.weight * r.norm_squared();
        }
        let m = mesh.keypoint_gram();
        let mut stacked = DMatrix::<f64>::zeros(3 * kn, n);
        for (k, jk) in jac.iter().enumerate() {
            stacked.view_mut((3 * k, 0), (3, n)).copy_from(jk);
        }
        let mut weighted = DMatrix::<f64>::zeros(3 * kn, n);
        for k in 0..kn {
            for l in 0..kn {
                let mkl = m[(k, l)] * s.laplacian_weight;
                if mkl != 0.0 {
                    for col in 0..n {
                        for r in 0..3 {
                            weighted[(3 * k + r, col)] += mkl * stacked[(3 * l + r, col)];
                        }
                    }
                }
            }
        }
        let jtj = stacked.transpose() * weighted;
        let mut jtr = DVector::<f64>::zeros(n);
        for (k, jk) in jac.iter().enumerate() {
            jtr += jk.transpose() * coeff_r[k];
        }
        let mut h = jtj * 2.0;
        let mut g = jtr * 2.0;
        let mut total = laplacian * s.laplacian_weight;
        if let Some(prev) = self.prev() {
            for i in 0..nq {
                let d = c.q[i] - prev.q[i];
                h[(6 + i, 6 + i)] += 2.0 * s.smooth_weight;
                g[6 + i] += 2.0 * s.smooth_weight * d;
                total += s.smooth_weight * d * d;
            }
        }
        total += self.contact_pulls(t, &poses, c, &mut h, &mut g);
        for i in 0..nq {
            h[(6 + i, 6 + i)] += 2.0 * s.rest_weight;
            g[6 + i] += 2.0 * s.rest_weight * c.q[i];
            total += s.rest_weight * c.q[i] * c.q[i];
        }
        for i in 0..n {
            h[(i, i)] += 2.0 * s.damping;
        }
        // Soft rows: collision.
        let mut collision = Vec::new();
        let mut near: Vec<(usize, f64, Vector3<f64>, Vector3<f64>)> = Vec::new();
        for sph in &p.spheres {
            let centre = (poses[sph.body] * Point3::from(sph.center)).coords;
            let (d, grad) = p.terrain.distance_and_gradient(&centre);
            let phi = d - sph.radius;
            if phi < s.collision_active_m && grad.norm_squared() > 0.0 {
                near.push((sph.body, phi, centre, grad));
            }
        }
        // Spheres of one body that are close together see nearly the same constraint:
        // keep, per body, the closest sphere and those more than 3 cm from every kept one.
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        let mut kept: Vec<(usize, Vector3<f64>)> = Vec::new();
        for (body, phi, centre, grad) in near {
            if kept
                .iter()
                .any(|(b, c)| *b == body && (c - centre).norm() < 0.03)
            {
                continue;
            }
            kept.push((body, centre));
            let j = robot.point_jacobian(&poses, &c.q, body, &centre);
            // φ + ∇dᵀ J Δ ≥ margin  ⇔  −∇dᵀ J Δ ≤ φ − margin.
            let a = -(j.transpose() * grad);
            collision.push((a, phi - s.collision_margin_m));
        }
        let active = collision.len();
        // Feet against the previous frame: anchored (stance in both frames) → hard rows;
        // otherwise sole points that rested within 2 cm of the terrain get a soft pull
        // against sliding (w_skate ‖Δxy‖²).
        let mut stance = Vec::new();
        for foot in &state.feet {
            for (pt, before, near) in &foot.points {
                if !foot.anchored && !near {
                    continue;
                }
                let now = world_point(&poses, pt);
                let j = robot.point_jacobian(&poses, &c.q, pt.body, &now);
                if foot.anchored {
                    for k in 0..3 {
                        let row: DVector<f64> = j.row(k).transpose();
                        let want = before[k] - now[k];
                        let up = if k == 2 { foot.lift } else { 0.0 };
                        stance.push((row.clone(), want + s.stance_tolerance_m + up));
                        stance.push((-row, -want + s.stance_tolerance_m));
                    }
                } else {
                    for k in 0..2 {
                        let a: DVector<f64> = j.row(k).transpose();
                        let r = now[k] - before[k];
                        h += &a * a.transpose() * (2.0 * s.skate_weight);
                        g += &a * (2.0 * s.skate_weight * r);
                        total += s.skate_weight * r * r;
                    }
                }
            }
        }
        Linearisation {
            h,
            g,
            laplacian,
            total,
            soft: [collision, stance],
            active_collisions: active,
        }
    }

    /// The pulls onto the surface the person touches, added to the Gauss–Newton model
    /// `h`, `g` at `c`; returns their energy. Hands in contact onto the terrain, stance
    /// soles level on it.
    fn contact_pulls(
        &self,
        t: usize,
        poses: &[Isometry3<f64>],
        c: &RobotConfig,
        h: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
    ) -> f64 {
        let p = &self.problem;
        let s = &p.settings;
        let robot = &p.robot;
        let mut total = 0.0;
        // Hand contact: where the human's hand touches the terrain, its nearest robot hand
        // sphere is pulled onto the surface (w_hand (φ − margin)²).
        for hand in 0..2 {
            if !p.hand_contact[t][hand] {
                continue;
            }
            if let Some((phi, centre, grad, body)) = p.nearest_hand_sphere(poses, hand) {
                let j = robot.point_jacobian(poses, &c.q, body, &centre);
                let a: DVector<f64> = j.transpose() * grad;
                let r = phi - s.collision_margin_m;
                *h += &a * a.transpose() * (2.0 * s.hand_contact_weight);
                *g += &a * (2.0 * s.hand_contact_weight * r);
                total += s.hand_contact_weight * r * r;
            }
        }
        // Level sole: where the human's foot is in stance, the robot's sole is pulled level
        // across its width on the terrain (w_sole (n · (p_side − p_other side))²). The
        // person's joints do not show the foot's roll; without this a stance foot stood on
        // its edge.
        for sole in p.stance_soles(poses, t) {
            let [(pa, wa), (pb, wb)] = sole.edges;
            let ja = robot.point_jacobian(poses, &c.q, pa.body, &wa);
            let jb = robot.point_jacobian(poses, &c.q, pb.body, &wb);
            let a: DVector<f64> = (ja - jb).transpose() * sole.normal;
            let r = sole.residual;
            *h += &a * a.transpose() * (2.0 * s.sole_weight);
            *g += &a * (2.0 * s.sole_weight * r);
            total += s.sole_weight * r * r;
        }
        total
    }

    /// Box bounds of Δ: trust region, joint limits, velocity limits.
    fn bounds(&self, t: usize, tr: f64) -> (Vec<f64>, Vec<f64>) {
        let p = &self.problem;
        let s = &p.settings;
        let nq = p.robot.nq();
        let mut lo = vec![-tr; 6 + nq];
        let mut hi = vec![tr; 6 + nq];
        let dt = 1.0 / p.fps.max(1e-6);
        let prev = if t > 0 { self.prev() } else { None };
        for (i, j) in p.robot.joints.iter().enumerate() {
            let q = self.current.q[i];
            let (mut l, mut u) = (j.range.0 - q, j.range.1 - q);
            if let Some(prev) = prev
                && j.velocity_limit.is_finite()
            {
                let v = j.velocity_limit * s.velocity_limit_scale * dt;
                l = l.max(prev.q[i] - v - q);
                u = u.min(prev.q[i] + v - q);
            }
            lo[6 + i] = lo[6 + i].max(l);
            hi[6 + i] = hi[6 + i].min(u);
            if lo[6 + i] > hi[6 + i] {
                // Only when q already violates a bound: move straight to the nearest feasible.
                let mid = 0.5 * (lo[6 + i] + hi[6 + i]);
                lo[6 + i] = mid;
                hi[6 + i] = mid;
            }
        }
        (lo, hi)
    }

    /// The step's QP: the dense interior-point solver ([`super::qp`]) first, clarabel when
    /// that fails. Returns the step, the sum of slacks and whether clarabel was needed.
    fn solve_qp(&self, lin: &Linearisation, t: usize, radius: f64) -> (DVector<f64>, f64, bool) {
        let n = lin.g.len();
        let (lo, hi) = self.bounds(t, radius);
        // The accuracy an SQP step needs (the merit test judges the step; clarabel below
        // runs at the same level): relative 1e-6.
        let settings = QpSettings {
            tolerance: 1e-6,
            ..QpSettings::default()
        };
        // First the hard QP (no slacks): usually feasible, and without the slacks' large
        // penalty the interior point converges in fewer iterations. Where it fails (an
        // infeasible linearisation) the QP with the two group slacks.
        let hard = self.dense_qp(lin, &lo, &hi, false);
        let quick = QpSettings {
            max_iterations: 25,
            ..settings
        };
        if let Ok(sol) = hard.solve(&quick) {
            return (sol.x, 0.0, false);
        }
        let qp = self.dense_qp(lin, &lo, &hi, true);
        if let Ok(sol) = qp.solve(&settings) {
            let delta = sol.x.rows(0, n).clone_owned();
            let slack = sol.x.rows(n, 2).iter().map(|v| v.max(0.0)).sum();
            return (delta, slack, false);
        }
        let (delta, slack) = self.solve_qp_clarabel(lin, &lo, &hi);
        (delta, slack, true)
    }

    /// The step's QP in the dense solver's form: variables `Δ`, then (with `slacks`) one
    /// slack per group of soft rows, each with the L1 penalty `slack_penalty`.
    fn dense_qp(&self, lin: &Linearisation, lo: &[f64], hi: &[f64], slacks: bool) -> DenseQp {
        let n = lin.g.len();
        let ns = if slacks { 2 } else { 0 };
        let nx = n + ns;
        let mut pm = DMatrix::zeros(nx, nx);
        pm.view_mut((0, 0), (n, n)).copy_from(&lin.h);
        let mut q = DVector::zeros(nx);
        q.rows_mut(0, n).copy_from(&lin.g);
        for g in 0..ns {
            pm[(n + g, n + g)] = 1.0;
            q[n + g] = self.problem.settings.slack_penalty;
        }
        let n_soft: usize = lin.soft.iter().map(Vec::len).sum();
        let mut a = DMatrix::zeros(n_soft, nx);
        let mut row_hi = Vec::with_capacity(n_soft);
        let mut r = 0;
        for (g, rows) in lin.soft.iter().enumerate() {
            for (row, rhs) in rows {
                a.view_mut((r, 0), (1, n)).copy_from(&row.transpose());
                if slacks {
                    a[(r, n + g)] = -1.0;
                }
                row_hi.push(*rhs);
                r += 1;
            }
        }
        let mut lb = lo.to_vec();
        let mut ub = hi.to_vec();
        lb.extend(std::iter::repeat_n(0.0, ns));
        ub.extend(std::iter::repeat_n(f64::INFINITY, ns));
        DenseQp {
            p: pm,
            q,
            a,
            row_lo: vec![f64::NEG_INFINITY; n_soft],
            row_hi,
            lb,
            ub,
        }
    }

    /// The step's QP by clarabel (the fallback of [`Self::solve_qp`]).
    fn solve_qp_clarabel(
        &self,
        lin: &Linearisation,
        lo: &[f64],
        hi: &[f64],
    ) -> (DVector<f64>, f64) {
        let p = &self.problem;
        let n = lin.g.len();
        // One slack per group of soft rows (an L∞ relaxation with an exact L1 penalty):
        // two extra variables instead of one per row keeps the KKT system small.
        let ns = 2;
        let nx = n + ns;
        // P: upper triangle of blockdiag(H, ε I) in CSC.
        let mut colptr = Vec::with_capacity(nx + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..nx {
            if j < n {
                for i in 0..=j {
                    let v = lin.h[(i, j)];
                    if v != 0.0 {
                        rowval.push(i);
                        nzval.push(v);
                    }
                }
            } else {
                rowval.push(j);
                nzval.push(1.0);
            }
            colptr.push(rowval.len());
        }
        let pm = CscMatrix::new(nx, nx, colptr, rowval, nzval);
        let mut q: Vec<f64> = lin.g.iter().copied().collect();
        q.extend(std::iter::repeat_n(p.settings.slack_penalty, ns));
        // A x ≤ b rows: box (2n), soft rows, slack ≥ 0 (ns).
        let n_soft: usize = lin.soft.iter().map(Vec::len).sum();
        let m = 2 * n + n_soft + ns;
        let mut trip: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nx];
        let mut b = vec![0.0; m];
        for i in 0..n {
            trip[i].push((2 * i, 1.0));
            b[2 * i] = hi[i];
            trip[i].push((2 * i + 1, -1.0));
            b[2 * i + 1] = -lo[i];
        }
        let mut r = 2 * n;
        for (g, rows) in lin.soft.iter().enumerate() {
            for (a, rhs) in rows {
                for (i, v) in a.iter().enumerate() {
                    if *v != 0.0 {
                        trip[i].push((r, *v));
                    }
                }
                trip[n + g].push((r, -1.0));
                b[r] = *rhs;
                r += 1;
            }
        }
        for g in 0..ns {
            trip[n + g].push((r + g, -1.0));
        }
        let mut colptr = vec![0];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for col in &mut trip {
            col.sort_by_key(|e| e.0);
            for (r, v) in col.iter() {
                rowval.push(*r);
                nzval.push(*v);
            }
            colptr.push(rowval.len());
        }
        let am = CscMatrix::new(m, nx, colptr, rowval, nzval);
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(40)
            .presolve_enable(false)
            // An SQP step needs ~1e-6, not the default 1e-8: fewer interior-point iterations.
            .tol_gap_abs(1e-6)
            .tol_gap_rel(1e-5)
            .tol_feas(1e-6)
            .tol_ktratio(1e-5)
            .build();
        let zero = (DVector::zeros(n), f64::NAN);
        let Ok(settings) = settings else { return zero };
        let Ok(mut solver) = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings) else {
            return zero;
        };
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved
            | SolverStatus::AlmostSolved
            | SolverStatus::InsufficientProgress
            | SolverStatus::MaxIterations
                if solver.solution.x.iter().all(|v| v.is_finite()) =>
            {
                let x = &solver.solution.x;
                let delta = DVector::from_iterator(n, x[..n].iter().copied());
                let slack = x[n..].iter().map(|v| v.max(0.0)).sum();
                (delta, slack)
            }
            _ => zero,
        }
    }

    /// `base` moved by the step `delta`, held exactly within the joint and velocity limits
    /// (the QP's interior point is within ~1e-8 of them).
    fn applied(&self, base: &RobotConfig, delta: &DVector<f64>, t: usize) -> RobotConfig {
        let p = &self.problem;
        let mut c = base.clone();
        c.root_pos += Vector3::new(delta[0], delta[1], delta[2]);
        let w = Vector3::new(delta[3], delta[4], delta[5]);
        c.root_rot = UnitQuaternion::from_scaled_axis(w) * c.root_rot;
        let dt = 1.0 / p.fps.max(1e-6);
        let prev = if t > 0 { self.prev() } else { None };
        for (i, j) in p.robot.joints.iter().enumerate() {
            let mut v = c.q[i] + delta[6 + i];
            if let Some(prev) = prev
                && j.velocity_limit.is_finite()
            {
                let lim = j.velocity_limit * p.settings.velocity_limit_scale * dt;
                v = v.clamp(prev.q[i] - lim, prev.q[i] + lim);
            }
            c.q[i] = v.clamp(j.range.0, j.range.1);
        }
        c
    }

    /// Merit of a configuration for frame `t`: the objective (Laplacian + smoothness) plus
    /// `slack_penalty` × the violation of the hard constraints (collision below the
    /// margin, stance points beyond their tolerance).
    fn merit(&self, state: &FrameState, t: usize, c: &RobotConfig) -> f64 {
        let mesh = &state.mesh;
        let p = &self.problem;
        let s = &p.settings;
        let poses = p.robot.fk(&c.root_pos, &c.root_rot, &c.q);
        let kps = p.keypoints_at(&poses);
        let mut total = mesh.energy(&kps) * s.laplacian_weight
            + s.rest_weight * c.q.iter().map(|q| q * q).sum::<f64>();
        for hand in 0..2 {
            if p.hand_contact[t][hand]
                && let Some((phi, ..)) = p.nearest_hand_sphere(&poses, hand)
            {
                total += s.hand_contact_weight * (phi - s.collision_margin_m).powi(2);
            }
        }
        for sole in p.stance_soles(&poses, t) {
            total += s.sole_weight * sole.residual * sole.residual;
        }
        // The violation is measured as the QP's slacks are: per group (stance, collision)
        // the largest violation of any of its rows. (A sum over the sole points would rate
        // the QP's chosen step up to 8× worse than the QP does, and refuse it every frame.)
        let mut stance_worst = 0.0f64;
        if let Some(prev) = self.prev() {
            for (q, q0) in c.q.iter().zip(&prev.q) {
                total += s.smooth_weight * (q - q0) * (q - q0);
            }
        }
        for foot in &state.feet {
            for (pt, before, near) in &foot.points {
                let d = world_point(&poses, pt) - before;
                if foot.anchored {
                    for (k, v) in d.iter().enumerate() {
                        let up = if k == 2 { foot.lift } else { 0.0 };
                        let over = (v - s.stance_tolerance_m - up)
                            .max(-v - s.stance_tolerance_m)
                            .max(0.0);
                        stance_worst = stance_worst.max(over);
                    }
                } else if *near {
                    total += s.skate_weight * d.xy().norm_squared();
                }
            }
        }
        let mut worst = 0.0f64;
        for sph in &p.spheres {
            let centre = (poses[sph.body] * Point3::from(sph.center)).coords;
            let phi = p.terrain.distance(&centre) - sph.radius;
            worst = worst.max(s.collision_margin_m - phi);
        }
        let violation = stance_worst + worst.max(0.0);
        // Violations within the band are the linearisation's second-order error, which the
        // next iteration removes; only a step that breaks a constraint by more is refused.
        total + s.slack_penalty * (violation - MERIT_BAND_M).max(0.0)
    }

    /// The paper's correction: direction = mean SDF gradient over penetrating or
    /// near-surface spheres; the smallest η ≥ 0 along it with min d ≥ τ_safety.
    fn correct_translation(&mut self) -> f64 {
        let p = self.problem.clone();
        let s = &p.settings;
        let c = &self.current;
        let poses = p.robot.fk(&c.root_pos, &c.root_rot, &c.q);
        let centres: Vec<(Vector3<f64>, f64)> = p
            .spheres
            .iter()
            .map(|sp| ((poses[sp.body] * Point3::from(sp.center)).coords, sp.radius))
            .collect();
        let min_phi = |offset: &Vector3<f64>| {
            centres
                .iter()
                .map(|(x, r)| p.terrain.distance(&(x + offset)) - r)
                .fold(f64::INFINITY, f64::min)
        };
        if min_phi(&Vector3::zeros()) >= s.tau_safety_m {
            return 0.0;
        }
        let mut dir = Vector3::zeros();
        for (x, r) in &centres {
            let (d, g) = p.terrain.distance_and_gradient(x);
            if d - r < s.tau_safety_m.max(0.0) + s.correction_near_m {
                dir += g;
            }
        }
        let u = dir.try_normalize(1e-9).unwrap_or_else(Vector3::z);
        let ok = |eta: f64| min_phi(&(u * eta)) >= s.tau_safety_m;
        let mut hi = 1e-3;
        while !ok(hi) {
            hi *= 2.0;
            if hi > 1.0 {
                return 0.0;
            }
        }
        let mut lo = 0.0;
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        self.current.root_pos += u * hi;
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_filled_linearly_and_held_at_the_ends() {
        let x = |v: f64| Some(Vector3::new(v, -v, 0.0));
        let v = [None, x(1.0), None, None, x(4.0), None];
        let got: Vec<f64> = interpolate_gaps(&v).unwrap().iter().map(|p| p.x).collect();
        assert_eq!(got, vec![1.0, 1.0, 2.0, 3.0, 4.0, 4.0]);
        assert!(interpolate_gaps(&[None, None]).is_none());
    }
}
