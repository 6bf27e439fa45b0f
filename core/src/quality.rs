//! Per-frame quality figures (DESIGN.md, `report.json` `quality.human` / `quality.robot`):
//! penetration, foot skate, contact distance and jitter, as reusable functions over
//! per-frame data, each with a per-frame vector for the studio's quality strips.
//!
//! Conventions: metres, seconds, z up; the terrain is any [`SignedDistance`] (> 0
//! outside, < 0 inside the solid). Non-finite positions and distances are skipped.

use std::borrow::Borrow;

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::SignedDistance;

/// A frame counts towards `penetration_frames` when some vertex is deeper than this (m).
pub const PENETRATION_FRAME_DEPTH_M: f64 = 0.01;

/// A foot point is in stance in a frame when `|signed distance| ≤` this (m).
pub const STANCE_BAND_M: f64 = 0.02;

/// The quality figures of `report.json` (one block for the human, one for the robot).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QualityFigures {
    /// Deepest penetration of any vertex into the terrain over the clip (m).
    pub penetration_max_m: f64,
    /// Frames with some vertex deeper than 1 cm.
    pub penetration_frames: usize,
    /// Mean horizontal slide per frame of a foot in stance (m).
    pub foot_skate_m: f64,
    /// Mean |signed distance| at the contact vertices (m).
    pub contact_distance_m: f64,
    /// Mean acceleration magnitude of the joints (m/s²).
    pub jitter_m_s2: f64,
}

impl QualityFigures {
    /// Gathers the figures from the individual computations.
    pub fn new(
        penetration: &PenetrationStats,
        foot_skate: &FootSkate,
        contact_distance_m: f64,
        jitter: &Jitter,
    ) -> Self {
        Self {
            penetration_max_m: penetration.max_m,
            penetration_frames: penetration.frames_deeper_than_1cm,
            foot_skate_m: foot_skate.mean_m,
            contact_distance_m,
            jitter_m_s2: jitter.mean_m_s2,
        }
    }
}

/// Penetration of a vertex set into the terrain, per frame and over the clip.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PenetrationStats {
    /// Deepest penetration over all frames (m); 0 when nothing penetrates.
    pub max_m: f64,
    /// Frames whose deepest vertex is deeper than [`PENETRATION_FRAME_DEPTH_M`].
    pub frames_deeper_than_1cm: usize,
    /// Per frame: the deepest vertex's depth `max(0, −d)` (m).
    pub per_frame_max_m: Vec<f64>,
}

/// Penetration depth `max(0, −d)` of every vertex of every frame (`frames[t]` = the
/// vertices of frame `t`); frames are evaluated in parallel.
pub fn penetration<F, S>(frames: &[F], sdf: &S) -> PenetrationStats
where
    F: AsRef<[Vector3<f64>]> + Sync,
    S: SignedDistance + ?Sized,
{
    PenetrationStats::from_per_frame(
        frames
            .par_iter()
            .map(|frame| deepest_penetration(frame.as_ref().iter().copied(), sdf))
            .collect(),
    )
}

/// The deepest penetration `max(0, −d)` of one frame's vertices (non-finite distances
/// skipped; 0 when nothing penetrates).
pub fn deepest_penetration<I, S>(vertices: I, sdf: &S) -> f64
where
    I: IntoIterator<Item = Vector3<f64>>,
    S: SignedDistance + ?Sized,
{
    vertices
        .into_iter()
        .map(|p| -sdf.signed_distance(&p))
        .filter(|depth| depth.is_finite())
        .fold(0.0, f64::max)
}

impl PenetrationStats {
    /// The clip's figures from each frame's deepest penetration.
    pub fn from_per_frame(per_frame_max_m: Vec<f64>) -> Self {
        PenetrationStats {
            max_m: per_frame_max_m.iter().copied().fold(0.0, f64::max),
            frames_deeper_than_1cm: per_frame_max_m
                .iter()
                .filter(|&&d| d > PENETRATION_FRAME_DEPTH_M)
                .count(),
            per_frame_max_m,
        }
    }
}

/// [`penetration`] of a flat, frame-major vertex array with `vertices_per_frame`
/// vertices per frame (a trailing partial frame is ignored; 0 per frame gives no frames).
pub fn penetration_flat<S>(
    vertices: &[Vector3<f64>],
    vertices_per_frame: usize,
    sdf: &S,
) -> PenetrationStats
where
    S: SignedDistance + ?Sized,
{
    penetration(&split_frames(vertices, vertices_per_frame), sdf)
}

/// Foot skate: horizontal sliding of foot points while in stance.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FootSkate {
    /// Mean horizontal slide per frame over all (foot, frame-pair) stance steps (m); 0
    /// when no foot is ever in stance for two consecutive frames.
    pub mean_m: f64,
    /// Per frame `t`: the mean slide of the feet in stance from `t − 1` to `t` (m), 0 when
    /// none is (always 0 for frame 0).
    pub per_frame_m: Vec<f64>,
    /// Number of stance steps averaged in `mean_m`.
    pub stance_steps: usize,
}

/// Foot skate of foot points over time: `feet[k][t]` is the position of foot point `k`
/// (a foot joint, or one foot-sole vertex) in frame `t`. A foot point is in stance from
/// `t − 1` to `t` when it is within [`STANCE_BAND_M`] of the terrain (`|d| ≤ 2 cm`) in both
/// frames; the step then slides by the horizontal (xy) distance it moved. The mean is over
/// all stance steps of all feet. The figure is per frame (multiply by fps for m/s).
pub fn foot_skate<F, S>(feet: &[F], sdf: &S) -> FootSkate
where
    F: AsRef<[Vector3<f64>]>,
    S: SignedDistance + ?Sized,
{
    let frames = feet.iter().map(|f| f.as_ref().len()).max().unwrap_or(0);
    let mut sum_per_frame = vec![0.0; frames];
    let mut count_per_frame = vec![0usize; frames];
    for foot in feet {
        let track = foot.as_ref();
        let stance: Vec<bool> = track
            .iter()
            .map(|p| sdf.signed_distance(p).abs() <= STANCE_BAND_M)
            .collect();
        for t in 1..track.len() {
            if !(stance[t - 1] && stance[t]) {
                continue;
            }
            let slide = (track[t].xy() - track[t - 1].xy()).norm();
            if slide.is_finite() {
                sum_per_frame[t] += slide;
                count_per_frame[t] += 1;
            }
        }
    }
    let stance_steps: usize = count_per_frame.iter().sum();
    let total: f64 = sum_per_frame.iter().sum();
    FootSkate {
        mean_m: if stance_steps > 0 {
            total / stance_steps as f64
        } else {
            0.0
        },
        per_frame_m: sum_per_frame
            .iter()
            .zip(&count_per_frame)
            .map(|(&s, &c)| if c > 0 { s / c as f64 } else { 0.0 })
            .collect(),
        stance_steps,
    }
}

/// [`FootSkate::mean_m`] of [`foot_skate`].
pub fn foot_skate_m<F, S>(feet: &[F], sdf: &S) -> f64
where
    F: AsRef<[Vector3<f64>]>,
    S: SignedDistance + ?Sized,
{
    foot_skate(feet, sdf).mean_m
}

/// Mean `|signed distance|` (m) at the given contact vertex positions (all frames
/// pooled); 0 when there are none.
pub fn contact_distance_m<I, P, S>(contact_points: I, sdf: &S) -> f64
where
    I: IntoIterator<Item = P>,
    P: Borrow<Vector3<f64>>,
    S: SignedDistance + ?Sized,
{
    let (sum, count) = contact_points
        .into_iter()
        .map(|p| sdf.signed_distance(p.borrow()).abs())
        .filter(|d| d.is_finite())
        .fold((0.0, 0usize), |(s, c), d| (s + d, c + 1));
    if count > 0 { sum / count as f64 } else { 0.0 }
}

/// Jitter: acceleration magnitude of the joints.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Jitter {
    /// Mean over all interior frames and joints of `‖a‖` (m/s²); 0 under 3 frames.
    pub mean_m_s2: f64,
    /// Per frame: mean over the joints of `‖a‖` (m/s²); 0 for the first and last frame.
    pub per_frame_m_s2: Vec<f64>,
}

/// Jitter of joint positions sampled at `fps` (`frames[t]` = the joints of frame `t`):
/// `a_t = (p_{t+1} − 2 p_t + p_{t−1}) · fps²` for `0 < t < T − 1`. When frames hold
/// different joint counts, each difference uses the joints common to its three frames.
pub fn jitter<F>(frames: &[F], fps: f64) -> Jitter
where
    F: AsRef<[Vector3<f64>]> + Sync,
{
    let n = frames.len();
    let fps2 = fps * fps;
    let per_frame: Vec<(f64, usize)> = (0..n)
        .into_par_iter()
        .map(|t| {
            if t == 0 || t + 1 >= n {
                return (0.0, 0);
            }
            let (a, b, c) = (
                frames[t - 1].as_ref(),
                frames[t].as_ref(),
                frames[t + 1].as_ref(),
            );
            a.iter()
                .zip(b)
                .zip(c)
                .map(|((p0, p1), p2)| ((p2 - 2.0 * p1 + p0) * fps2).norm())
                .filter(|m| m.is_finite())
                .fold((0.0, 0), |(s, k), m| (s + m, k + 1))
        })
        .collect();
    let (sum, count) = per_frame
        .iter()
        .fold((0.0, 0usize), |(s, k), &(fs, fk)| (s + fs, k + fk));
    Jitter {
        mean_m_s2: if count > 0 { sum / count as f64 } else { 0.0 },
        per_frame_m_s2: per_frame
            .iter()
            .map(|&(s, k)| if k > 0 { s / k as f64 } else { 0.0 })
            .collect(),
    }
}

/// [`jitter`] of a flat, frame-major joint array with `joints_per_frame` joints per frame.
pub fn jitter_flat(joints: &[Vector3<f64>], joints_per_frame: usize, fps: f64) -> Jitter {
    jitter(&split_frames(joints, joints_per_frame), fps)
}

/// [`Jitter::mean_m_s2`] of [`jitter`].
pub fn jitter_m_s2<F>(frames: &[F], fps: f64) -> f64
where
    F: AsRef<[Vector3<f64>]> + Sync,
{
    jitter(frames, fps).mean_m_s2
}

/// Trajectories of selected points of a flat, frame-major array (`points_per_frame` per
/// frame): entry `k` is the track of point `indices[k]` over the frames, e.g. the foot
/// joints ([`crate::skeleton::joint::L_ANKLE`], …) for [`foot_skate`]. An index out of
/// range gives an empty track.
pub fn trajectories(
    points: &[Vector3<f64>],
    points_per_frame: usize,
    indices: &[usize],
) -> Vec<Vec<Vector3<f64>>> {
    let frames = split_frames(points, points_per_frame);
    indices
        .iter()
        .map(|&i| {
            if i >= points_per_frame {
                return Vec::new();
            }
            frames.iter().map(|f| f[i]).collect()
        })
        .collect()
}

fn split_frames(points: &[Vector3<f64>], per_frame: usize) -> Vec<&[Vector3<f64>]> {
    if per_frame == 0 {
        return Vec::new();
    }
    points.chunks_exact(per_frame).collect()
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use crate::geometry::HalfSpaceGround;
    use crate::skeleton::joint;

    const GROUND: HalfSpaceGround = HalfSpaceGround { height: 0.0 };

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn quality_penetration_depths() {
        let one = penetration(&[vec![v(0.0, 0.0, -0.03)]], &GROUND);
        assert!((one.max_m - 0.03).abs() < 1e-15);
        assert_eq!(one.frames_deeper_than_1cm, 1);

        let frames = vec![
            vec![v(0.0, 0.0, 0.1), v(1.0, 0.0, -0.03)],
            vec![v(0.0, 0.0, -0.005)],
            vec![v(0.0, 0.0, -0.02), v(0.0, 0.0, 0.5)],
            vec![v(0.0, 0.0, 0.2)],
            vec![],
        ];
        let stats = penetration(&frames, &GROUND);
        assert_eq!(stats.per_frame_max_m.len(), 5);
        let expected = [0.03, 0.005, 0.02, 0.0, 0.0];
        for (got, want) in stats.per_frame_max_m.iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
        assert!((stats.max_m - 0.03).abs() < 1e-15);
        assert_eq!(stats.frames_deeper_than_1cm, 2);

        // Raised ground; flat layout; trait object.
        let flat: Vec<_> = frames[..3].iter().flat_map(|f| f.iter().copied()).collect();
        let raised = HalfSpaceGround { height: 0.5 };
        let sdf: &dyn SignedDistance = &raised;
        let stats = penetration_flat(&flat[..4], 2, sdf);
        assert_eq!(stats.per_frame_max_m.len(), 2);
        assert!((stats.max_m - 0.53).abs() < 1e-12);
        assert!(
            penetration_flat(&flat, 0, &GROUND)
                .per_frame_max_m
                .is_empty()
        );
    }

    #[test]
    fn quality_foot_skate_sliding_and_airborne() {
        let sliding: Vec<_> = (0..50).map(|t| v(0.01 * t as f64, 0.0, 0.0)).collect();
        assert!((foot_skate_m(std::slice::from_ref(&sliding), &GROUND) - 0.01).abs() < 1e-12);

        let airborne: Vec<_> = (0..50).map(|t| v(0.01 * t as f64, 0.0, 0.5)).collect();
        assert_eq!(foot_skate_m(std::slice::from_ref(&airborne), &GROUND), 0.0);

        // A planted foot and a foot swinging 10 cm/frame in the air: only the planted one
        // counts. Diagonal sliding within the band counts by its xy length; vertical motion
        // does not.
        let hovering: Vec<_> = (0..50)
            .map(|t| v(0.006 * t as f64, 0.008 * t as f64, 0.015 * (t % 2) as f64))
            .collect();
        let swing: Vec<_> = (0..50).map(|t| v(0.1 * t as f64, 0.0, 0.3)).collect();
        let s = foot_skate(&[hovering, swing], &GROUND);
        assert!((s.mean_m - 0.01).abs() < 1e-12, "{s:?}");
        assert_eq!(s.stance_steps, 49);
        assert_eq!(s.per_frame_m.len(), 50);
        assert_eq!(s.per_frame_m[0], 0.0);
        assert!((s.per_frame_m[7] - 0.01).abs() < 1e-12);

        // Stance needs both frames within the band: lift-off and touch-down steps do not
        // count.
        let steps = vec![
            v(0.0, 0.0, 0.0),
            v(0.01, 0.0, 0.0),
            v(0.5, 0.0, 0.2),
            v(1.0, 0.0, 0.0),
            v(1.03, 0.0, 0.01),
        ];
        let s = foot_skate(&[steps], &GROUND);
        assert_eq!(s.stance_steps, 2);
        assert!((s.mean_m - 0.02).abs() < 1e-12);
        let expected = [0.0, 0.01, 0.0, 0.0, 0.03];
        for (got, want) in s.per_frame_m.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12);
        }

        // Below the band (deep inside the solid) is not stance either.
        let buried: Vec<_> = (0..10).map(|t| v(0.01 * t as f64, 0.0, -0.05)).collect();
        assert_eq!(foot_skate_m(&[buried], &GROUND), 0.0);
        assert_eq!(foot_skate_m::<Vec<Vector3<f64>>, _>(&[], &GROUND), 0.0);

        // Foot tracks taken from a flat joint array.
        let frames: Vec<Vector3<f64>> = (0..20)
            .flat_map(|t| {
                (0..22).map(move |j| {
                    if j == joint::L_FOOT {
                        v(0.01 * t as f64, 0.0, 0.0)
                    } else {
                        v(0.0, 0.0, 1.0)
                    }
                })
            })
            .collect();
        let feet = trajectories(&frames, 22, &[joint::L_FOOT, joint::R_FOOT, 99]);
        assert_eq!(feet[0].len(), 20);
        assert!(feet[2].is_empty());
        assert!((foot_skate_m(&feet[..1], &GROUND) - 0.01).abs() < 1e-12);
        assert_eq!(foot_skate_m(&feet[1..], &GROUND), 0.0);
    }

    #[test]
    fn quality_contact_distance() {
        let pts = [v(0.0, 0.0, 0.01), v(1.0, 2.0, -0.03)];
        assert!((contact_distance_m(pts, &GROUND) - 0.02).abs() < 1e-15);
        assert!((contact_distance_m(pts.iter().copied(), &GROUND) - 0.02).abs() < 1e-15);
        assert_eq!(
            contact_distance_m(std::iter::empty::<Vector3<f64>>(), &GROUND),
            0.0
        );
    }

    #[test]
    fn quality_jitter_constant_velocity_and_parabola() {
        let fps = 30.0;
        let dt = 1.0 / fps;
        let constant: Vec<Vec<Vector3<f64>>> = (0..40)
            .map(|t| {
                let s = t as f64 * dt;
                vec![v(1.0 + 2.0 * s, -0.5 * s, 0.9), v(0.0, 0.3 * s, 1.0 - s)]
            })
            .collect();
        let j = jitter(&constant, fps);
        assert!(j.mean_m_s2 < 1e-9, "{j:?}");
        assert_eq!(j.per_frame_m_s2.len(), 40);

        let a = v(0.5, 0.0, -9.81);
        let parabola: Vec<Vec<Vector3<f64>>> = (0..40)
            .map(|t| {
                let s = t as f64 * dt;
                let p = v(0.2, 1.0, 2.0) + v(1.0, 0.5, 3.0) * s + 0.5 * a * s * s;
                vec![p, p + v(0.0, 0.0, 0.3)]
            })
            .collect();
        let j = jitter(&parabola, fps);
        assert!((j.mean_m_s2 - a.norm()).abs() < 1e-6, "{}", j.mean_m_s2);
        assert_eq!(j.per_frame_m_s2[0], 0.0);
        assert_eq!(j.per_frame_m_s2[39], 0.0);
        assert!((j.per_frame_m_s2[20] - a.norm()).abs() < 1e-6);

        let flat: Vec<_> = parabola.iter().flatten().copied().collect();
        assert!((jitter_flat(&flat, 2, fps).mean_m_s2 - a.norm()).abs() < 1e-6);
        assert_eq!(jitter_m_s2(&parabola[..2], fps), 0.0);
    }

    #[test]
    fn quality_figures_json_keys() {
        let q = QualityFigures::new(
            &PenetrationStats {
                max_m: 0.03,
                frames_deeper_than_1cm: 4,
                per_frame_max_m: vec![],
            },
            &FootSkate {
                mean_m: 0.004,
                ..FootSkate::default()
            },
            0.01,
            &Jitter {
                mean_m_s2: 2.5,
                per_frame_m_s2: vec![],
            },
        );
        let v: serde_json::Value = serde_json::to_value(q).expect("serialise");
        let obj = v.as_object().expect("object");
        let mut keys: Vec<_> = obj.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "contact_distance_m",
                "foot_skate_m",
                "jitter_m_s2",
                "penetration_frames",
                "penetration_max_m"
            ]
        );
        assert_eq!(v["penetration_frames"], 4);
        assert_eq!(v["penetration_max_m"], 0.03);
        let back: QualityFigures = serde_json::from_value(v).expect("parse");
        assert_eq!(back, q);
    }
}
