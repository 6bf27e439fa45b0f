//! The person's ankle→ball direction, turned per clip to the robot's foot geometry.
//!
//! The interaction mesh matches the robot's ankle→ball direction to the person's. The SMPL-X
//! ankle joint sits ~9 cm above the sole and the ball joint ~2 cm, so on the person's flat
//! stance foot the ankle→ball vector points 9–47° below the ground (median per foot over
//! the stance frames of each of the fidelity benchmark's 14 real-motion clips; 21° on the
//! built-in scenes). The robot's ball keypoint lies at its ankle's height (on the ankle
//! roll axis, see `g1_retarget.toml`). Matched as they were, the robot's toe was pulled
//! that far down: on the benchmark the robot's stance feet stood 7.7 cm from the person's
//! (the mean of the 14 clips' means) instead of 6.2 cm with the turn, and 72 % of the
//! frames had a joint at a limit instead of 65 %.
//!
//! Per foot, the slope of the person's flat foot is measured on the stance frames (against
//! the terrain's normal under the ankle), the robot's from its profile points (against its
//! sole plane), and every frame's ankle→ball target is turned towards the shank by the
//! difference: a flat person's foot then asks for a flat robot foot, and a pointed one for
//! the same ankle angle. The target keeps its length, and the turn is about the foot's own
//! lateral axis (perpendicular to the foot and the shank), so it follows the foot in swing.

use super::profile::{RetargetProfile, RobotPoint};
use super::terrain::TerrainSdf;
use crate::stats::median;
use nalgebra::{Matrix3xX, Vector3};
use serde::{Deserialize, Serialize};

/// Stance frames needed for the person's slope to be measured (otherwise no turn).
const MIN_STANCE_FRAMES: usize = 10;

/// What the calibration measured and did for one foot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FootCalibration {
    /// The person's ankle→ball angle below the terrain plane, median over stance frames (°).
    pub person_slope_deg: f64,
    pub stance_frames: usize,
    /// The profile's ankle→ball angle below the robot's sole plane (°).
    pub robot_slope_deg: f64,
    /// Frames whose ball target was turned (those where foot and shank are not parallel).
    pub turned_frames: usize,
}

/// A foot's sole plane in its body's frame: the body, the sole points' centre and their
/// least-squares normal (towards the foot's ankle keypoint, else the body origin).
fn sole_plane(
    profile: &RetargetProfile,
    side: usize,
) -> Option<(usize, Vector3<f64>, Vector3<f64>)> {
    let body = profile.feet[side].first()?.body;
    let sole: Vec<Vector3<f64>> = profile.feet[side]
        .iter()
        .filter(|p| p.body == body)
        .map(|p| p.offset)
        .collect();
    if sole.len() < 3 {
        return None;
    }
    let centre = sole.iter().sum::<Vector3<f64>>() / sole.len() as f64;
    let m = Matrix3xX::from_columns(&sole.iter().map(|p| p - centre).collect::<Vec<_>>());
    let eig = (&m * m.transpose()).symmetric_eigen();
    let (i_min, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut n: Vector3<f64> = eig.eigenvectors.column(i_min).into_owned();
    let above = keypoint(profile, side, "ankle")
        .map(|k| &profile.keypoints[k].robot)
        .filter(|p| p.body == body)
        .map_or(Vector3::zeros(), |p| p.offset);
    if n.dot(&(above - centre)) < 0.0 {
        n = -n;
    }
    Some((body, centre, n))
}

fn keypoint(profile: &RetargetProfile, side: usize, joint: &str) -> Option<usize> {
    let name = format!("{}_{joint}", ["left", "right"][side]);
    profile.keypoints.iter().position(|k| k.human_name == name)
}

/// The profile's ankle→ball slope below the foot's sole plane (rad).
fn robot_slope(profile: &RetargetProfile, side: usize, ankle: usize, ball: usize) -> Option<f64> {
    let (body, _, n) = sole_plane(profile, side)?;
    let (a, b) = (
        &profile.keypoints[ankle].robot,
        &profile.keypoints[ball].robot,
    );
    if a.body != body || b.body != body {
        return None;
    }
    Some(slope_below(&(b.offset - a.offset), &n))
}

/// The two ends of a foot's sole across its width, through the sole points' centre, in the
/// foot body's frame: the retargeter's level-sole term levels the line between them. The
/// width is across the ankle → ball direction within the sole plane (the body's x axis
/// where the profile has no ball point on the foot).
pub fn sole_edges(profile: &RetargetProfile, side: usize) -> Option<[RobotPoint; 2]> {
    let (body, centre, n) = sole_plane(profile, side)?;
    let along = match (
        keypoint(profile, side, "ankle"),
        keypoint(profile, side, "foot"),
    ) {
        (Some(a), Some(b))
            if profile.keypoints[a].robot.body == body
                && profile.keypoints[b].robot.body == body =>
        {
            profile.keypoints[b].robot.offset - profile.keypoints[a].robot.offset
        }
        _ => Vector3::x(),
    };
    let forward = (along - n * along.dot(&n)).try_normalize(1e-9)?;
    let lateral = n.cross(&forward);
    let half = profile.feet[side]
        .iter()
        .filter(|p| p.body == body)
        .map(|p| lateral.dot(&(p.offset - centre)).abs())
        .fold(0.0, f64::max);
    (half > 1e-4).then(|| {
        [1.0, -1.0].map(|sign| RobotPoint {
            body,
            offset: centre + lateral * (sign * half),
        })
    })
}

/// Angle of `v` below the plane of unit normal `n` (rad).
fn slope_below(v: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    let along = v.dot(n);
    (-along).atan2((v - n * along).norm())
}

/// `v` turned by `angle` towards `up` in the plane of the two (its length kept); `None`
/// where they are parallel.
fn turned_towards(v: &Vector3<f64>, up: &Vector3<f64>, angle: f64) -> Option<Vector3<f64>> {
    let len = v.norm();
    let dir = v.try_normalize(1e-9)?;
    let w = (up - dir * up.dot(&dir)).try_normalize(1e-6)?;
    Some((dir * angle.cos() + w * angle.sin()) * len)
}

/// Turns each foot's ball target of `targets` (profile keypoint order, per frame) by the
/// difference between the person's flat-foot slope and the robot's (module docs). `joints`
/// are the person's (clip joint order), `stance` the stance frames of each foot.
pub fn calibrate_feet(
    profile: &RetargetProfile,
    joints: &[Vec<Vector3<f64>>],
    stance: &[[bool; 2]],
    terrain: &TerrainSdf,
    targets: &mut [Vec<Vector3<f64>>],
) -> [Option<FootCalibration>; 2] {
    let mut out = [None, None];
    for (side, slot) in out.iter_mut().enumerate() {
        let kp = |j: &str| keypoint(profile, side, j);
        let (Some(knee), Some(ankle), Some(ball)) = (kp("knee"), kp("ankle"), kp("foot")) else {
            continue;
        };
        let Some(robot) = robot_slope(profile, side, ankle, ball) else {
            continue;
        };
        let (ja, jb) = (
            profile.keypoints[ankle].human_joint,
            profile.keypoints[ball].human_joint,
        );
        let slopes: Vec<f64> = joints
            .iter()
            .zip(stance)
            .filter(|(_, s)| s[side])
            .map(|(js, _)| {
                let (_, g) = terrain.distance_and_gradient(&js[ja]);
                let n = g.try_normalize(1e-9).unwrap_or_else(Vector3::z);
                slope_below(&(js[jb] - js[ja]), &n)
            })
            .collect();
        let stance_frames = slopes.len();
        if stance_frames < MIN_STANCE_FRAMES {
            continue;
        }
        let Some(person) = median(slopes) else {
            continue;
        };
        let turn = person - robot;
        let mut turned_frames = 0;
        for t in targets.iter_mut() {
            let v = t[ball] - t[ankle];
            if let Some(v) = turned_towards(&v, &(t[knee] - t[ankle]), turn) {
                t[ball] = t[ankle] + v;
                turned_frames += 1;
            }
        }
        *slot = Some(FootCalibration {
            person_slope_deg: person.to_degrees(),
            stance_frames,
            robot_slope_deg: robot.to_degrees(),
            turned_frames,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vector_turned_towards_up_keeps_its_length_and_gains_the_angle() {
        let v = Vector3::new(0.1, 0.0, -0.05);
        let up = Vector3::new(0.0, 0.0, 1.0);
        let n = Vector3::z();
        let turned = turned_towards(&v, &up, 0.2).unwrap();
        assert!((turned.norm() - v.norm()).abs() < 1e-12);
        assert!((slope_below(&v, &n) - slope_below(&turned, &n) - 0.2).abs() < 1e-12);
        assert!(turned.y.abs() < 1e-12);
        assert!(turned_towards(&up, &up, 0.2).is_none());
    }
}
