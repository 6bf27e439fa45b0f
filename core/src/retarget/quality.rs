//! The robot's quality figures (`report.json` → `quality.robot`): DESIGN.md's common block
//! plus limit hits, keypoint tracking and hand contact.

use super::solver::{RetargetProblem, RobotConfig};
use crate::quality::{self, QualityFigures};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Tracking error of one keypoint against its (scaled human) target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeypointError {
    pub human: String,
    pub mean_m: f64,
    pub max_m: f64,
}

/// Everything `quality.robot` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotQuality {
    #[serde(flatten)]
    pub common: QualityFigures,
    /// (frame, joint) pairs outside the joint's range (must be 0).
    pub joint_limit_violations: usize,
    /// (frame, joint) pairs within 1e-3 of a range end (the limit was active).
    pub joint_limit_hits: usize,
    /// (frame, joint) pairs whose speed from the previous frame exceeds the limit.
    pub velocity_limit_violations: usize,
    /// (frame, joint) pairs at ≥ 99 % of the velocity limit.
    pub velocity_limit_hits: usize,
    /// Largest |q̇| / limit over the clip.
    pub velocity_ratio_max: f64,
    pub keypoint_error_mean_m: f64,
    pub keypoints: Vec<KeypointError>,
    /// Frames where the human's hand is in contact, per hand (left, right).
    pub hand_contact_frames: [usize; 2],
    /// Over those frames: mean and max distance of the robot hand's collision surface to
    /// the terrain (m).
    pub hand_contact_distance_mean_m: [f64; 2],
    pub hand_contact_distance_max_m: [f64; 2],
    /// Per frame: deepest penetration of a collision sphere (m) and the stance foot slide.
    pub per_frame_penetration_m: Vec<f64>,
    pub per_frame_foot_skate_m: Vec<f64>,
    /// Frames with at least one joint within 1e-3 of a range end.
    #[serde(default)]
    pub joint_limit_frames: usize,
    /// Per robot joint (model order), the frames it is within 1e-3 of a range end.
    #[serde(default)]
    pub joint_limit_frames_per_joint: Vec<usize>,
    /// Where the robot's links are against the person's joints they stand for (unscaled,
    /// export frame): what a tracking policy sees as the reference's fidelity.
    #[serde(default)]
    pub tracking: Option<RobotTracking>,
    /// How each foot's ball target was turned to the robot's foot (left, right; `null`
    /// where the clip had too few stance frames to measure it).
    #[serde(default)]
    pub foot_calibration: [Option<super::feet::FootCalibration>; 2],
    /// Per frame, the hard constraints that hold the robot there: `limit:JOINT` (within
    /// 1 mrad of a range end), `velocity:JOINT` (at ≥ 99 % of its velocity limit) and
    /// `anchor:left_foot` / `anchor:right_foot` (a stance foot held where it was the frame
    /// before). A curator reads why a frame is bad; the studio's "binds" strip shows it.
    #[serde(default)]
    pub per_frame_binding: Vec<Vec<String>>,
}

/// Robot keypoint links against their human joints, metres, export frame: the feet
/// (ankle links) horizontally on every frame and on the person's stance frames, the
/// pelvis horizontally, the hands (wrist links) in 3-D. Each `[left, right]` where two.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotTracking {
    pub feet_horizontal_mean_m: [f64; 2],
    pub feet_horizontal_max_m: [f64; 2],
    pub feet_stance_horizontal_mean_m: [f64; 2],
    pub feet_stance_horizontal_max_m: [f64; 2],
    pub stance_frames: [usize; 2],
    pub pelvis_horizontal_mean_m: f64,
    pub pelvis_horizontal_max_m: f64,
    pub hands_mean_m: [f64; 2],
    pub hands_max_m: [f64; 2],
    /// Per frame, the larger of the two feet's horizontal errors (the studio's strip).
    pub per_frame_feet_horizontal_m: Vec<f64>,
}

/// [`robot_quality`] with the [`RobotTracking`] figures against `human` (every joint of
/// the clip per frame, export frame) on the person's stance frames.
pub fn robot_quality_tracked(
    p: &RetargetProblem,
    configs: &[RobotConfig],
    human: &[Vec<Vector3<f64>>],
) -> RobotQuality {
    let mut q = robot_quality(p, configs);
    let links: Vec<Vec<Vector3<f64>>> = configs
        .iter()
        .map(|c| p.keypoints_at(&p.robot.fk(&c.root_pos, &c.root_rot, &c.q)))
        .collect();
    q.tracking = tracking_figures(p, &links, human, &p.stance);
    q
}

/// The tracking figures of `robot` link positions (`links[t]`, profile keypoint order, as
/// [`RetargetProblem::keypoints_at`] gives) against `human[t]` (the clip's joints, export
/// frame), with the person's `stance` per frame. `None` when the profile lacks the pelvis,
/// ankle or wrist keypoints.
pub fn tracking_figures(
    p: &RetargetProblem,
    links: &[Vec<Vector3<f64>>],
    human: &[Vec<Vector3<f64>>],
    stance: &[[bool; 2]],
) -> Option<RobotTracking> {
    let kp = |name: &str| {
        p.profile
            .keypoints
            .iter()
            .position(|k| k.human_name == name)
    };
    let pelvis = kp("pelvis")?;
    let feet = [kp("left_ankle")?, kp("right_ankle")?];
    let hands = [kp("left_wrist")?, kp("right_wrist")?];
    let t_len = links.len().min(human.len());
    let joint_of = |k: usize| p.profile.keypoints[k].human_joint;
    let horiz = |a: &Vector3<f64>, b: &Vector3<f64>| (a.xy() - b.xy()).norm();
    let mut out = RobotTracking::default();
    let mean = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    out.per_frame_feet_horizontal_m = vec![0.0; t_len];
    for side in 0..2 {
        let all: Vec<f64> = (0..t_len)
            .map(|t| horiz(&links[t][feet[side]], &human[t][joint_of(feet[side])]))
            .collect();
        let on: Vec<f64> = (0..t_len)
            .filter(|&t| stance.get(t).is_some_and(|s| s[side]))
            .map(|t| all[t])
            .collect();
        for (t, e) in all.iter().enumerate() {
            out.per_frame_feet_horizontal_m[t] = out.per_frame_feet_horizontal_m[t].max(*e);
        }
        out.feet_horizontal_mean_m[side] = mean(&all);
        out.feet_horizontal_max_m[side] = max(&all);
        out.feet_stance_horizontal_mean_m[side] = mean(&on);
        out.feet_stance_horizontal_max_m[side] = max(&on);
        out.stance_frames[side] = on.len();
        let h: Vec<f64> = (0..t_len)
            .map(|t| (links[t][hands[side]] - human[t][joint_of(hands[side])]).norm())
            .collect();
        out.hands_mean_m[side] = mean(&h);
        out.hands_max_m[side] = max(&h);
    }
    let pe: Vec<f64> = (0..t_len)
        .map(|t| horiz(&links[t][pelvis], &human[t][joint_of(pelvis)]))
        .collect();
    out.pelvis_horizontal_mean_m = mean(&pe);
    out.pelvis_horizontal_max_m = max(&pe);
    Some(out)
}

/// The figures of a retargeted motion.
pub fn robot_quality(p: &RetargetProblem, configs: &[RobotConfig]) -> RobotQuality {
    let robot = &p.robot;
    let t_len = configs.len();
    let poses: Vec<_> = configs
        .iter()
        .map(|c| robot.fk(&c.root_pos, &c.root_rot, &c.q))
        .collect();
    let at = |t: usize, pt: &super::profile::RobotPoint| {
        (poses[t][pt.body] * Point3::from(pt.offset)).coords
    };
    // Penetration of the collision spheres.
    let per_frame_pen: Vec<f64> = poses
        .iter()
        .map(|ps| {
            p.spheres
                .iter()
                .map(|s| {
                    let c = (ps[s.body] * Point3::from(s.center)).coords;
                    (s.radius - p.terrain.distance(&c)).max(0.0)
                })
                .fold(0.0, f64::max)
        })
        .collect();
    let pen = quality::PenetrationStats {
        max_m: per_frame_pen.iter().copied().fold(0.0, f64::max),
        frames_deeper_than_1cm: per_frame_pen
            .iter()
            .filter(|&&d| d > quality::PENETRATION_FRAME_DEPTH_M)
            .count(),
        per_frame_max_m: per_frame_pen.clone(),
    };
    // Foot skate of the sole points.
    let tracks: Vec<Vec<Vector3<f64>>> = p
        .profile
        .feet
        .iter()
        .flatten()
        .map(|pt| (0..t_len).map(|t| at(t, pt)).collect())
        .collect();
    let skate = quality::foot_skate(&tracks, &p.terrain);
    // Contact distance: the hand surface where the human's hand is in contact, the lowest sole point
    // where the foot is in stance.
    let mut contact = Vec::new();
    let mut hand_frames = [0usize; 2];
    let mut hand_sum = [0.0; 2];
    let mut hand_max = [0.0f64; 2];
    #[allow(
        clippy::needless_range_loop,
        reason = "t indexes poses, hand_contact and stance alike"
    )]
    for t in 0..t_len {
        for h in 0..2 {
            if p.hand_contact[t][h] {
                // The hand's collision surface: its body's nearest sphere.
                let d = p
                    .nearest_hand_sphere(&poses[t], h)
                    .map_or(p.terrain.far_m, |x| x.0);
                if d.is_finite() {
                    contact.push(d.abs());
                    hand_frames[h] += 1;
                    hand_sum[h] += d.abs();
                    hand_max[h] = hand_max[h].max(d.abs());
                }
            }
        }
        for f in 0..2 {
            if p.stance[t][f] {
                let d = p.profile.feet[f]
                    .iter()
                    .map(|pt| p.terrain.distance(&at(t, pt)))
                    .fold(f64::INFINITY, f64::min);
                if d.is_finite() {
                    contact.push(d.abs());
                }
            }
        }
    }
    let contact_distance = if contact.is_empty() {
        0.0
    } else {
        contact.iter().sum::<f64>() / contact.len() as f64
    };
    // Jitter and tracking of the keypoints.
    let kps: Vec<Vec<Vector3<f64>>> = poses.iter().map(|ps| p.keypoints_at(ps)).collect();
    let jitter = quality::jitter(&kps, p.fps);
    let keypoints: Vec<KeypointError> = p
        .profile
        .keypoints
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let e: Vec<f64> = (0..t_len)
                .map(|t| (kps[t][i] - p.targets[t][i]).norm())
                .collect();
            KeypointError {
                human: k.human_name.clone(),
                mean_m: e.iter().sum::<f64>() / e.len().max(1) as f64,
                max_m: e.iter().copied().fold(0.0, f64::max),
            }
        })
        .collect();
    let lim = limit_figures(p, configs);
    RobotQuality {
        common: QualityFigures::new(&pen, &skate, contact_distance, &jitter),
        joint_limit_violations: lim.violations,
        joint_limit_hits: lim.hits,
        velocity_limit_violations: lim.velocity_violations,
        velocity_limit_hits: lim.velocity_hits,
        velocity_ratio_max: lim.velocity_ratio_max,
        keypoint_error_mean_m: keypoints.iter().map(|k| k.mean_m).sum::<f64>()
            / keypoints.len().max(1) as f64,
        keypoints,
        hand_contact_frames: hand_frames,
        hand_contact_distance_mean_m: [0, 1].map(|h| {
            if hand_frames[h] > 0 {
                hand_sum[h] / hand_frames[h] as f64
            } else {
                0.0
            }
        }),
        hand_contact_distance_max_m: hand_max,
        per_frame_penetration_m: per_frame_pen,
        per_frame_foot_skate_m: skate.per_frame_m,
        joint_limit_frames: lim.frames,
        joint_limit_frames_per_joint: lim.frames_per_joint,
        tracking: None,
        foot_calibration: p.foot_calibration.clone(),
        per_frame_binding: lim.binding,
    }
}

/// The joint and velocity limit figures of [`RobotQuality`] and its per-frame binding
/// constraints.
struct LimitFigures {
    violations: usize,
    hits: usize,
    velocity_violations: usize,
    velocity_hits: usize,
    velocity_ratio_max: f64,
    frames: usize,
    frames_per_joint: Vec<usize>,
    binding: Vec<Vec<String>>,
}

fn limit_figures(p: &RetargetProblem, configs: &[RobotConfig]) -> LimitFigures {
    let robot = &p.robot;
    let dt = 1.0 / p.fps.max(1e-6);
    let (mut viol, mut hits, mut vviol, mut vhits, mut vmax) = (0, 0, 0, 0, 0.0f64);
    let mut limit_frames = 0;
    let mut per_joint = vec![0usize; robot.joints.len()];
    let mut binding = Vec::with_capacity(configs.len());
    for (t, c) in configs.iter().enumerate() {
        let hits_before = hits;
        let mut binds = Vec::new();
        for (i, j) in robot.joints.iter().enumerate() {
            let q = c.q[i];
            if q < j.range.0 - 1e-9 || q > j.range.1 + 1e-9 {
                viol += 1;
                binds.push(format!("limit:{}", j.name));
            } else if q < j.range.0 + 1e-3 || q > j.range.1 - 1e-3 {
                hits += 1;
                per_joint[i] += 1;
                binds.push(format!("limit:{}", j.name));
            }
            if t > 0 && j.velocity_limit.is_finite() && j.velocity_limit > 0.0 {
                let ratio = ((q - configs[t - 1].q[i]) / dt).abs() / j.velocity_limit;
                vmax = vmax.max(ratio);
                if ratio > 1.0 + 1e-9 {
                    vviol += 1;
                } else if ratio >= 0.99 {
                    vhits += 1;
                }
                if ratio >= 0.99 {
                    binds.push(format!("velocity:{}", j.name));
                }
            }
        }
        for (f, foot) in ["left_foot", "right_foot"].iter().enumerate() {
            if t > 0 && p.stance[t][f] && p.stance[t - 1][f] {
                binds.push(format!("anchor:{foot}"));
            }
        }
        binding.push(binds);
        limit_frames += usize::from(hits > hits_before);
    }
    LimitFigures {
        violations: viol,
        hits,
        velocity_violations: vviol,
        velocity_hits: vhits,
        velocity_ratio_max: vmax,
        frames: limit_frames,
        frames_per_joint: per_joint,
        binding,
    }
}
