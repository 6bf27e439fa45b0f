//! The paper's metrics (§4.1; DESIGN.md "Evaluation protocol"): W-MPJPE and WA-MPJPE on
//! the 22 body joints, and the scene Chamfer distance.
//!
//! - Segments: 100 frames from frame 0; a remainder shorter than 100 frames joins the
//!   last segment; a clip under 100 frames is one segment ([`segments`]). This is
//!   DESIGN.md's rule. It differs from TRAM / VideoMimic's `eval_utils.py`, whose last
//!   segment also absorbs the remainder but stops at frame `N − 1` (the last frame is
//!   never scored), and from WHAM, which scores a short tail segment on its own.
//! - Per segment, a similarity (Umeyama, with scale) takes the prediction onto the truth:
//!   fitted on the segment's first two frames (all 22 joints of each) for **W-MPJPE**, on
//!   the whole segment for **WA-MPJPE**, then applied to every frame of the segment. A
//!   frame's error is the mean over the 22 joints of the Euclidean distance; the metric
//!   is the mean over all frames of all segments, in millimetres.
//! - **Chamfer**: prediction rigidly aligned to the truth (no scale), both
//!   voxel-downsampled to 2 cm, mean of the two mean nearest-neighbour distances
//!   (accuracy pred→truth, completeness truth→pred), in metres.

use std::ops::Range;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::geometry::{
    IcpOptions, IcpResult, PointIndex, Similarity, icp_point_to_point, mean_nn_distance, umeyama,
    voxel_downsample,
};
use crate::skeleton::NUM_BODY_JOINTS;

/// Frames per evaluation segment.
pub const SEGMENT_FRAMES: usize = 100;

/// Voxel edge (m) both clouds are downsampled to before the Chamfer distance.
pub const CHAMFER_VOXEL_M: f64 = 0.02;

/// Why a metric could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// The flat joint array is not a whole number of frames.
    #[error("{len} joint positions are not a whole number of frames of {joints_per_frame} joints")]
    RaggedJoints {
        /// Number of positions given.
        len: usize,
        /// Joints per frame claimed.
        joints_per_frame: usize,
    },
    /// Fewer joints per frame than the 22 body joints.
    #[error(
        "{joints_per_frame} joints per frame; the metrics need the first {NUM_BODY_JOINTS} body joints"
    )]
    TooFewJoints {
        /// Joints per frame given.
        joints_per_frame: usize,
    },
    /// Prediction and truth cover different frame counts.
    #[error("the prediction has {pred} frames, the ground truth {truth}")]
    FrameCountMismatch {
        /// Predicted frames.
        pred: usize,
        /// Ground-truth frames.
        truth: usize,
    },
    /// Nothing to evaluate.
    #[error("no frames to evaluate")]
    NoFrames,
    /// A body joint is NaN or infinite.
    #[error("non-finite {which} joint position in frame {frame}")]
    NonFinite {
        /// `"predicted"` or `"ground-truth"`.
        which: &'static str,
        /// Frame index.
        frame: usize,
    },
    /// The similarity of a segment is undetermined (collinear or coincident joints).
    #[error("cannot fit a similarity on the segment starting at frame {start}: degenerate joints")]
    DegenerateSegment {
        /// First frame of the segment.
        start: usize,
    },
    /// Corresponding point clouds of different sizes.
    #[error("{pred} predicted points do not correspond to {truth} ground-truth points")]
    PointCountMismatch {
        /// Predicted points.
        pred: usize,
        /// Ground-truth points.
        truth: usize,
    },
    /// The rigid fit of corresponding clouds is undetermined (collinear points).
    #[error("cannot fit a rigid transform between the corresponding point clouds")]
    DegenerateAlignment,
    /// A point cloud has no finite point.
    #[error("the {which} point cloud is empty")]
    EmptyPointCloud {
        /// `"predicted"` or `"ground-truth"`.
        which: &'static str,
    },
}

/// The metrics block of `report.json` / `meshmimic eval`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// W-MPJPE (mm).
    pub w_mpjpe_mm: f64,
    /// WA-MPJPE (mm).
    pub wa_mpjpe_mm: f64,
    /// Scene Chamfer distance (m); `null` when the ground truth has no scene points.
    #[serde(default)]
    pub chamfer_m: Option<f64>,
}

/// The two scene point clouds of a Chamfer evaluation, in the same metric frame.
#[derive(Clone, Copy, Debug)]
pub struct ScenePoints<'a> {
    /// Points sampled on the predicted scene (the exported terrain, where the cameras
    /// saw).
    pub predicted: &'a [Vector3<f64>],
    /// The ground-truth `scene_points`.
    pub truth: &'a [Vector3<f64>],
}

impl Metrics {
    /// W- and WA-MPJPE of `pred` against `truth`, and, given the scene clouds, the
    /// Chamfer distance with ICP alignment ([`chamfer_m`], 2 cm voxels).
    pub fn evaluate(
        pred: JointTrack<'_>,
        truth: JointTrack<'_>,
        scene: Option<ScenePoints<'_>>,
    ) -> Result<Self, MetricsError> {
        Ok(Self {
            w_mpjpe_mm: w_mpjpe_mm(pred, truth)?,
            wa_mpjpe_mm: wa_mpjpe_mm(pred, truth)?,
            chamfer_m: match scene {
                Some(s) => Some(chamfer_m(s.predicted, s.truth, CHAMFER_VOXEL_M)?),
                None => None,
            },
        })
    }
}

/// The evaluation segments of a clip of `n_frames` frames: `[0, 100), [100, 200), …`,
/// the remainder (< 100 frames) appended to the last one; a clip under 100 frames is a
/// single segment, an empty clip has none.
///
/// 99 → `[0..99]`; 250 → `[0..100, 100..250]`; 350 → `[0..100, 100..200, 200..350]`.
pub fn segments(n_frames: usize) -> Vec<Range<usize>> {
    if n_frames == 0 {
        return Vec::new();
    }
    let count = (n_frames / SEGMENT_FRAMES).max(1);
    (0..count)
        .map(|k| {
            let start = k * SEGMENT_FRAMES;
            let end = if k + 1 == count {
                n_frames
            } else {
                start + SEGMENT_FRAMES
            };
            start..end
        })
        .collect()
}

/// A read-only view of per-frame joint positions: frame-major, `joints_per_frame ≥ 22`
/// joints per frame, of which the metrics use the first 22 (the SMPL-X body joints, in
/// bundle order).
#[derive(Clone, Copy, Debug)]
pub struct JointTrack<'a> {
    points: &'a [Vector3<f64>],
    joints_per_frame: usize,
}

impl<'a> JointTrack<'a> {
    /// A view of `points` (length `T · joints_per_frame`, frame-major).
    pub fn new(points: &'a [Vector3<f64>], joints_per_frame: usize) -> Result<Self, MetricsError> {
        if joints_per_frame < NUM_BODY_JOINTS {
            return Err(MetricsError::TooFewJoints { joints_per_frame });
        }
        if !points.len().is_multiple_of(joints_per_frame) {
            return Err(MetricsError::RaggedJoints {
                len: points.len(),
                joints_per_frame,
            });
        }
        Ok(Self {
            points,
            joints_per_frame,
        })
    }

    /// A view of frames of exactly the 22 body joints.
    pub fn from_frames(frames: &'a [[Vector3<f64>; NUM_BODY_JOINTS]]) -> Self {
        Self {
            points: frames.as_flattened(),
            joints_per_frame: NUM_BODY_JOINTS,
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.points.len() / self.joints_per_frame
    }

    /// Joints per frame of the underlying array.
    pub fn joints_per_frame(&self) -> usize {
        self.joints_per_frame
    }

    /// The 22 body joints of frame `t` (panics when `t` is out of range).
    pub fn body(&self, t: usize) -> &'a [Vector3<f64>] {
        let start = t * self.joints_per_frame;
        &self.points[start..start + NUM_BODY_JOINTS]
    }

    /// The body joints of frames `range`, concatenated.
    fn body_points(&self, range: Range<usize>) -> Vec<Vector3<f64>> {
        range.flat_map(|t| self.body(t).iter().copied()).collect()
    }
}

/// Where each segment's similarity is fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentFit {
    /// The segment's first two frames (W-MPJPE).
    FirstTwoFrames,
    /// All frames of the segment (WA-MPJPE).
    WholeSegment,
}

/// Per-frame error (m) after per-segment similarity alignment: entry `t` is the mean over
/// the 22 body joints of `‖truth − (s R pred + t)‖`, with the segment's similarity
/// fitted as `fit` says. The W-/WA-MPJPE are the mean of this vector × 1000.
pub fn aligned_errors_m(
    pred: JointTrack<'_>,
    truth: JointTrack<'_>,
    fit: SegmentFit,
) -> Result<Vec<f64>, MetricsError> {
    let n = pred.frames();
    if n != truth.frames() {
        return Err(MetricsError::FrameCountMismatch {
            pred: n,
            truth: truth.frames(),
        });
    }
    if n == 0 {
        return Err(MetricsError::NoFrames);
    }
    for (track, which) in [(&pred, "predicted"), (&truth, "ground-truth")] {
        if let Some(frame) = (0..n).find(|&t| {
            !track
                .body(t)
                .iter()
                .all(|p| p.iter().all(|c| c.is_finite()))
        }) {
            return Err(MetricsError::NonFinite { which, frame });
        }
    }

    let mut errors = Vec::with_capacity(n);
    for segment in segments(n) {
        let fit_frames = match fit {
            SegmentFit::FirstTwoFrames => segment.start..(segment.start + 2).min(segment.end),
            SegmentFit::WholeSegment => segment.clone(),
        };
        let sim = umeyama(
            &pred.body_points(fit_frames.clone()),
            &truth.body_points(fit_frames),
            true,
        )
        .ok_or(MetricsError::DegenerateSegment {
            start: segment.start,
        })?;
        for t in segment {
            let sum: f64 = pred
                .body(t)
                .iter()
                .zip(truth.body(t))
                .map(|(p, y)| (y - sim.apply(p)).norm())
                .sum();
            errors.push(sum / NUM_BODY_JOINTS as f64);
        }
    }
    Ok(errors)
}

fn mean_mm(errors: &[f64]) -> f64 {
    1000.0 * errors.iter().sum::<f64>() / errors.len() as f64
}

/// W-MPJPE (mm): per-segment similarity fitted on the first two frames.
pub fn w_mpjpe_mm(pred: JointTrack<'_>, truth: JointTrack<'_>) -> Result<f64, MetricsError> {
    Ok(mean_mm(&aligned_errors_m(
        pred,
        truth,
        SegmentFit::FirstTwoFrames,
    )?))
}

/// WA-MPJPE (mm): per-segment similarity fitted on the whole segment.
pub fn wa_mpjpe_mm(pred: JointTrack<'_>, truth: JointTrack<'_>) -> Result<f64, MetricsError> {
    Ok(mean_mm(&aligned_errors_m(
        pred,
        truth,
        SegmentFit::WholeSegment,
    )?))
}

/// How the predicted cloud is aligned to the truth before the Chamfer distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ChamferAlignment {
    /// The caller already aligned them.
    None,
    /// Rigid point-to-point ICP from the identity (the prediction must already be
    /// roughly in the truth's frame).
    Icp(IcpOptions),
    /// `pred[i]` corresponds to `truth[i]` (equal lengths): one rigid Umeyama fit on all
    /// pairs, as the reference evaluation does with its pixel correspondences.
    Correspondences,
}

/// A Chamfer evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chamfer {
    /// `(accuracy + completeness) / 2` (m).
    pub chamfer_m: f64,
    /// Mean distance from the downsampled prediction to the downsampled truth (m).
    pub accuracy_m: f64,
    /// Mean distance from the downsampled truth to the downsampled prediction (m).
    pub completeness_m: f64,
    /// Rigid transform applied to the prediction.
    pub alignment: Similarity,
    /// The ICP run, for [`ChamferAlignment::Icp`].
    pub icp: Option<IcpResult>,
    /// Points after downsampling: prediction, truth.
    pub downsampled: (usize, usize),
}

/// Chamfer distance between `pred` and `truth` (metres; both in the same metric frame):
/// align `pred` rigidly as `alignment` says, voxel-downsample both to `voxel_m`, and
/// average the mean nearest-neighbour distances both ways. Each k-d tree is built once:
/// one on the full truth for ICP, one on each downsampled cloud for the distances.
pub fn chamfer(
    pred: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    voxel_m: f64,
    alignment: &ChamferAlignment,
) -> Result<Chamfer, MetricsError> {
    let truth_ds = voxel_downsample(truth, voxel_m);
    if truth_ds.is_empty() {
        return Err(MetricsError::EmptyPointCloud {
            which: "ground-truth",
        });
    }
    let pred_ds0 = voxel_downsample(pred, voxel_m);
    if pred_ds0.is_empty() {
        return Err(MetricsError::EmptyPointCloud { which: "predicted" });
    }
    let truth_index = PointIndex::new(&truth_ds);

    let (transform, icp) = match alignment {
        ChamferAlignment::None => (Similarity::identity(), None),
        ChamferAlignment::Icp(options) => {
            // ICP runs on the full-resolution clouds (the source subsampled by stride):
            // voxel centroids of differently-placed grids do not sit on the same spots,
            // which would bias the fit by about a millimetre.
            let truth_full = PointIndex::new(truth);
            let run = icp_point_to_point(pred, &truth_full, Similarity::identity(), options);
            (run.transform, Some(run))
        }
        ChamferAlignment::Correspondences => {
            if pred.len() != truth.len() {
                return Err(MetricsError::PointCountMismatch {
                    pred: pred.len(),
                    truth: truth.len(),
                });
            }
            let (p, t): (Vec<_>, Vec<_>) = pred
                .iter()
                .zip(truth)
                .filter(|(a, b)| a.iter().chain(b.iter()).all(|c| c.is_finite()))
                .map(|(a, b)| (*a, *b))
                .unzip();
            let fit = umeyama(&p, &t, false).ok_or(MetricsError::DegenerateAlignment)?;
            (fit, None)
        }
    };

    // Align, then downsample (the protocol's order). A numerically-identity transform is
    // not re-applied, so an already-aligned cloud is downsampled exactly once.
    let pred_ds = if transform.is_identity(1e-12) {
        pred_ds0
    } else {
        voxel_downsample(&transform.apply_all(pred), voxel_m)
    };
    let pred_index = PointIndex::new(&pred_ds);
    let accuracy_m = mean_nn_distance(&pred_ds, &truth_index)
        .ok_or(MetricsError::EmptyPointCloud { which: "predicted" })?;
    let completeness_m =
        mean_nn_distance(&truth_ds, &pred_index).ok_or(MetricsError::EmptyPointCloud {
            which: "ground-truth",
        })?;
    Ok(Chamfer {
        chamfer_m: 0.5 * (accuracy_m + completeness_m),
        accuracy_m,
        completeness_m,
        alignment: transform,
        icp,
        downsampled: (pred_ds.len(), truth_ds.len()),
    })
}

/// Chamfer distance (m) after rigid ICP alignment of `pred` to `truth` (default
/// [`IcpOptions`], starting from the identity: pass a prediction already expressed in
/// the truth's frame). We have no correspondences between an exported terrain surface
/// and the ground-truth scan, so ICP stands in for the reference's correspondence-based
/// rigid Umeyama fit.
pub fn chamfer_m(
    pred: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    voxel_m: f64,
) -> Result<f64, MetricsError> {
    Ok(chamfer(
        pred,
        truth,
        voxel_m,
        &ChamferAlignment::Icp(IcpOptions::default()),
    )?
    .chamfer_m)
}

/// Chamfer distance (m) of clouds the caller has already aligned.
pub fn chamfer_m_no_align(
    pred: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    voxel_m: f64,
) -> Result<f64, MetricsError> {
    Ok(chamfer(pred, truth, voxel_m, &ChamferAlignment::None)?.chamfer_m)
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    type Frame = [Vector3<f64>; NUM_BODY_JOINTS];

    /// A walking, turning, non-rigid "body": fixed random joint layout in a 0.6 × 0.4 ×
    /// 1.7 m box, yawing and translating, each joint swinging on its own phase.
    fn truth_frames(n: usize, seed: u64) -> Vec<Frame> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let base: Vec<Vector3<f64>> = (0..NUM_BODY_JOINTS)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(0.0..1.7),
                )
            })
            .collect();
        (0..n)
            .map(|t| {
                let tf = t as f64;
                let yaw = Rotation3::from_euler_angles(0.0, 0.0, 0.01 * tf);
                let root = Vector3::new(0.02 * tf, 0.3 * (tf / 40.0).sin(), 0.0);
                std::array::from_fn(|j| {
                    let swing = 0.05 * (0.1 * tf + j as f64).sin();
                    yaw * (base[j] + Vector3::new(swing, 0.0, 0.5 * swing)) + root
                })
            })
            .collect()
    }

    fn track(frames: &[Frame]) -> JointTrack<'_> {
        JointTrack::from_frames(frames)
    }

    #[test]
    fn metrics_segments_follow_design_rule() {
        assert_eq!(segments(0), Vec::<Range<usize>>::new());
        assert_eq!(segments(1), vec![0..1]);
        assert_eq!(segments(99), vec![0..99]);
        assert_eq!(segments(100), vec![0..100]);
        assert_eq!(segments(199), vec![0..199]);
        assert_eq!(segments(250), vec![0..100, 100..250]);
        assert_eq!(segments(300), vec![0..100, 100..200, 200..300]);
        assert_eq!(segments(350), vec![0..100, 100..200, 200..350]);
    }

    #[test]
    fn metrics_perfect_prediction_scores_zero() {
        let truth = truth_frames(250, 1);
        let w = w_mpjpe_mm(track(&truth), track(&truth)).expect("valid");
        let wa = wa_mpjpe_mm(track(&truth), track(&truth)).expect("valid");
        assert!(w.abs() < 1e-9, "{w}");
        assert!(wa.abs() < 1e-9, "{wa}");
    }

    #[test]
    fn metrics_global_similarity_scores_zero() {
        let truth = truth_frames(300, 2);
        let sim = Similarity::new(
            0.7,
            *Rotation3::from_euler_angles(0.3, -1.1, 2.0).matrix(),
            Vector3::new(4.0, -3.0, 1.5),
        );
        let pred: Vec<Frame> = truth
            .iter()
            .map(|f| std::array::from_fn(|j| sim.apply(&f[j])))
            .collect();
        let w = w_mpjpe_mm(track(&pred), track(&truth)).expect("valid");
        let wa = wa_mpjpe_mm(track(&pred), track(&truth)).expect("valid");
        assert!(w < 1e-6, "{w}");
        assert!(wa < 1e-6, "{wa}");
    }

    #[test]
    fn metrics_offset_on_second_half_of_each_segment() {
        // Truth and prediction agree on each segment's first half; the second half of the
        // prediction is shifted by 10 cm. W fits the identity on the first two frames, so
        // half the frames score 0 and half 100 mm: W = 50 mm. WA spreads the error.
        let offset = Vector3::new(0.06, -0.08, 0.0);
        for n in [300, 250, 99] {
            let truth = truth_frames(n, 3);
            let mut pred = truth.clone();
            let mut shifted = 0;
            for seg in segments(n) {
                let mid = seg.start + seg.len() / 2;
                for frame in &mut pred[mid..seg.end] {
                    for p in frame.iter_mut() {
                        *p += offset;
                    }
                    shifted += 1;
                }
            }
            let expected = 100.0 * shifted as f64 / n as f64;
            let w = w_mpjpe_mm(track(&pred), track(&truth)).expect("valid");
            let wa = wa_mpjpe_mm(track(&pred), track(&truth)).expect("valid");
            assert!((w - expected).abs() < 1e-9, "n={n}: W {w} vs {expected}");
            assert!(wa < w && wa > 0.0, "n={n}: WA {wa} vs W {w}");
        }
    }

    #[test]
    fn metrics_noise_gives_expected_wa_mpjpe() {
        // E‖N(0, σ²I₃)‖ = σ·2√2/√π. 1000 frames × 22 joints: the standard error is ~0.5 % of
        // the mean; the 7-parameter fit per 2200 points shrinks it by ~0.1 %.
        let sigma = 0.02;
        let truth = truth_frames(1000, 4);
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        // Box–Muller.
        let mut normal = || {
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random();
            sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let pred: Vec<Frame> = truth
            .iter()
            .map(|f| std::array::from_fn(|j| f[j] + Vector3::new(normal(), normal(), normal())))
            .collect();
        let expected = 1000.0 * sigma * 2.0 * 2f64.sqrt() / std::f64::consts::PI.sqrt();
        let wa = wa_mpjpe_mm(track(&pred), track(&truth)).expect("valid");
        assert!(
            (wa - expected).abs() < 0.02 * expected,
            "WA {wa} vs {expected}"
        );
        // W extrapolates a fit made on two noisy frames: worse than WA.
        let w = w_mpjpe_mm(track(&pred), track(&truth)).expect("valid");
        assert!(w > wa, "W {w} vs WA {wa}");
    }

    #[test]
    fn metrics_extra_joints_are_ignored_and_inputs_checked() {
        let truth = truth_frames(120, 5);
        let mut pred = truth.clone();
        for (t, f) in pred.iter_mut().enumerate() {
            f[3].z += 0.01 * (t % 7) as f64;
        }
        let reference = w_mpjpe_mm(track(&pred), track(&truth)).expect("valid");

        // Same frames with 3 extra (garbage) joints each.
        let widen = |frames: &[Frame], junk: f64| -> Vec<Vector3<f64>> {
            frames
                .iter()
                .flat_map(|f| {
                    f.iter()
                        .copied()
                        .chain(std::iter::repeat_n(Vector3::repeat(junk), 3))
                })
                .collect()
        };
        let pred25 = widen(&pred, 1e3);
        let truth25 = widen(&truth, -7.0);
        let p = JointTrack::new(&pred25, 25).expect("valid");
        let t = JointTrack::new(&truth25, 25).expect("valid");
        assert_eq!(p.frames(), 120);
        assert_eq!(w_mpjpe_mm(p, t).expect("valid"), reference);
        // Different joint counts on the two sides are fine.
        assert_eq!(w_mpjpe_mm(p, track(&truth)).expect("valid"), reference);

        assert_eq!(
            JointTrack::new(&pred25, 21).err(),
            Some(MetricsError::TooFewJoints {
                joints_per_frame: 21
            })
        );
        assert!(matches!(
            JointTrack::new(&pred25[1..], 25),
            Err(MetricsError::RaggedJoints { .. })
        ));
        assert_eq!(
            w_mpjpe_mm(track(&pred[..100]), track(&truth)),
            Err(MetricsError::FrameCountMismatch {
                pred: 100,
                truth: 120
            })
        );
        assert_eq!(
            w_mpjpe_mm(track(&[]), track(&[])),
            Err(MetricsError::NoFrames)
        );
        let mut bad = pred.clone();
        bad[42][5].x = f64::NAN;
        assert_eq!(
            wa_mpjpe_mm(track(&bad), track(&truth)),
            Err(MetricsError::NonFinite {
                which: "predicted",
                frame: 42
            })
        );
        let frozen = vec![[Vector3::new(1.0, 2.0, 3.0); NUM_BODY_JOINTS]; 120];
        assert_eq!(
            w_mpjpe_mm(track(&frozen), track(&truth)),
            Err(MetricsError::DegenerateSegment { start: 0 })
        );
    }

    #[test]
    fn metrics_json_keys() {
        let m = Metrics {
            w_mpjpe_mm: 120.5,
            wa_mpjpe_mm: 80.25,
            chamfer_m: None,
        };
        let v: serde_json::Value = serde_json::to_value(m).expect("serialise");
        assert_eq!(v["w_mpjpe_mm"], 120.5);
        assert_eq!(v["wa_mpjpe_mm"], 80.25);
        assert!(v["chamfer_m"].is_null());
        let back: Metrics =
            serde_json::from_str(r#"{"w_mpjpe_mm":1.0,"wa_mpjpe_mm":2.0,"chamfer_m":0.05}"#)
                .expect("parse");
        assert_eq!(back.chamfer_m, Some(0.05));
        let back: Metrics =
            serde_json::from_str(r#"{"w_mpjpe_mm":1.0,"wa_mpjpe_mm":2.0}"#).expect("parse");
        assert_eq!(back.chamfer_m, None);
    }

    #[test]
    fn metrics_evaluate_combines_everything() {
        let truth = truth_frames(150, 6);
        let scene = random_box_corner(7, 3000);
        let m = Metrics::evaluate(
            track(&truth),
            track(&truth),
            Some(ScenePoints {
                predicted: &scene,
                truth: &scene,
            }),
        )
        .expect("valid");
        assert!(m.w_mpjpe_mm < 1e-9 && m.wa_mpjpe_mm < 1e-9);
        assert_eq!(m.chamfer_m, Some(0.0));
    }

    /// Three 1 m faces of a box meeting at the origin, uniformly random (~1 cm spacing
    /// for `per_face = 10_000`).
    fn random_box_corner(seed: u64, per_face: usize) -> Vec<Vector3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = Vec::with_capacity(3 * per_face);
        for _ in 0..per_face {
            let (a, b) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            pts.push(Vector3::new(a, b, 0.0));
            let (a, b) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            pts.push(Vector3::new(a, 0.0, b));
            let (a, b) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            pts.push(Vector3::new(0.0, a, b));
        }
        pts
    }

    #[test]
    fn metrics_chamfer_perfect_is_zero() {
        let pts = random_box_corner(1, 10_000);
        assert_eq!(
            chamfer_m_no_align(&pts, &pts, CHAMFER_VOXEL_M).expect("valid"),
            0.0
        );
        let with_icp = chamfer(
            &pts,
            &pts,
            CHAMFER_VOXEL_M,
            &ChamferAlignment::Icp(IcpOptions::default()),
        )
        .expect("valid");
        assert_eq!(with_icp.chamfer_m, 0.0);
        assert!(with_icp.icp.is_some_and(|r| r.converged));
    }

    #[test]
    fn metrics_chamfer_plane_shifted_along_normal() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let plane: Vec<_> = (0..40_000)
            .map(|_| Vector3::new(rng.random_range(0.0..2.0), rng.random_range(0.0..2.0), 0.0))
            .collect();
        let shifted: Vec<_> = plane
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.05))
            .collect();
        let raw = chamfer_m_no_align(&shifted, &plane, CHAMFER_VOXEL_M).expect("valid");
        assert!((raw - 0.05).abs() < 1e-9, "{raw}");
        let aligned = chamfer(
            &shifted,
            &plane,
            CHAMFER_VOXEL_M,
            &ChamferAlignment::Icp(IcpOptions::default()),
        )
        .expect("valid");
        assert!(aligned.chamfer_m < 1e-6, "{aligned:?}");
        assert!((aligned.alignment.translation.z + 0.05).abs() < 1e-9);
    }

    #[test]
    fn metrics_chamfer_box_corner_rigid_motion() {
        let truth = random_box_corner(3, 10_000);
        let motion = Similarity::rigid(
            *Rotation3::from_euler_angles(0.04, -0.03, 0.05).matrix(),
            Vector3::new(0.05, -0.04, 0.03),
        );
        let icp = ChamferAlignment::Icp(IcpOptions::default());

        // The same samples, moved: ICP finds the exact inverse.
        let pred = motion.apply_all(&truth);
        let raw = chamfer_m_no_align(&pred, &truth, CHAMFER_VOXEL_M).expect("valid");
        assert!(raw > 0.02, "{raw}");
        let c = chamfer(&pred, &truth, CHAMFER_VOXEL_M, &icp).expect("valid");
        assert!(c.chamfer_m < 1e-9, "{c:?}");
        assert!(c.alignment.compose(&motion).is_identity(1e-9));
        let corr = chamfer(
            &pred,
            &truth,
            CHAMFER_VOXEL_M,
            &ChamferAlignment::Correspondences,
        )
        .expect("valid");
        assert!(corr.chamfer_m < 1e-9, "{corr:?}");
        assert!(corr.alignment.compose(&motion).is_identity(1e-9));

        // An independent sampling of the same surface, moved: after ICP the distance is
        // back at the sampling floor (that of the unmoved independent sample), and the
        // motion is recovered to about a millimetre.
        let other = random_box_corner(9, 10_000);
        let floor = chamfer_m_no_align(&other, &truth, CHAMFER_VOXEL_M).expect("valid");
        let pred = motion.apply_all(&other);
        let raw = chamfer_m_no_align(&pred, &truth, CHAMFER_VOXEL_M).expect("valid");
        let c = chamfer(&pred, &truth, CHAMFER_VOXEL_M, &icp).expect("valid");
        assert!(raw > 0.02, "{raw}");
        assert!(
            c.chamfer_m < floor + 5e-4,
            "{} vs floor {floor}",
            c.chamfer_m
        );
        let residual = c.alignment.compose(&motion);
        assert!(residual.rotation_angle() < 2e-3 && residual.translation.norm() < 2e-3);
    }

    #[test]
    fn metrics_chamfer_accuracy_and_completeness_are_directional() {
        // Prediction covers only half the truth: accurate, incomplete.
        let truth = random_box_corner(4, 5000);
        let half: Vec<_> = truth.iter().copied().filter(|p| p.x < 0.5).collect();
        let c = chamfer(&half, &truth, CHAMFER_VOXEL_M, &ChamferAlignment::None).expect("valid");
        assert!(c.accuracy_m < 0.01, "{c:?}");
        assert!(c.completeness_m > 0.05, "{c:?}");
        assert!((c.chamfer_m - 0.5 * (c.accuracy_m + c.completeness_m)).abs() < 1e-15);

        assert_eq!(
            chamfer_m_no_align(&[], &truth, CHAMFER_VOXEL_M),
            Err(MetricsError::EmptyPointCloud { which: "predicted" })
        );
        assert_eq!(
            chamfer_m(&truth, &[Vector3::repeat(f64::NAN)], CHAMFER_VOXEL_M),
            Err(MetricsError::EmptyPointCloud {
                which: "ground-truth"
            })
        );
        assert!(matches!(
            chamfer(
                &half,
                &truth,
                CHAMFER_VOXEL_M,
                &ChamferAlignment::Correspondences
            ),
            Err(MetricsError::PointCountMismatch { .. })
        ));
    }

    /// `cargo test --release -p meshmimic-core metrics_chamfer_timing -- --ignored --nocapture`
    #[test]
    #[ignore = "timing; run in release"]
    fn metrics_chamfer_timing_200k() {
        // ~200k points each side over a 4 × 4 m floor plus two walls, ~1 cm apart.
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut cloud = |n: usize| -> Vec<Vector3<f64>> {
            (0..n)
                .map(|i| {
                    let (a, b) = (rng.random_range(0.0..4.0), rng.random_range(0.0..2.0));
                    match i % 3 {
                        0 => Vector3::new(a, 2.0 * b, 0.0),
                        1 => Vector3::new(a, 0.0, b),
                        _ => Vector3::new(0.0, a, b),
                    }
                })
                .collect()
        };
        let truth = cloud(200_000);
        let motion = Similarity::rigid(
            *Rotation3::from_euler_angles(0.01, -0.01, 0.02).matrix(),
            Vector3::new(0.03, -0.02, 0.02),
        );
        let pred = motion.apply_all(&cloud(200_000));
        let start = std::time::Instant::now();
        let c = chamfer(
            &pred,
            &truth,
            CHAMFER_VOXEL_M,
            &ChamferAlignment::Icp(IcpOptions::default()),
        )
        .expect("valid");
        let elapsed = start.elapsed();
        eprintln!("chamfer 200k/200k: {elapsed:?} {c:?}");
        assert!(c.chamfer_m < 0.01);
    }
}
