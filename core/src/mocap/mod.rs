//! Real motion capture in: readers for the motion files users have (BVH of any rig,
//! holosoma joint-position `.npy`, ASAP `.npz`, Unitree G1 36-column CSV), each mapped to
//! the 22 SMPL-X body joints of [`crate::skeleton`], metres, z up.
//!
//! Every reader returns a [`MocapClip`] at the file's own frame rate; [`MocapClip::resampled`]
//! brings it to a clip's rate. The mapping from each source skeleton to SMPL-X is an
//! approximation (a source has no joint exactly where SMPL-X has one); each reader says
//! which in [`MocapClip::notes`].

pub mod asap;
pub mod bvh;
pub mod error;
pub mod g1csv;
pub mod holosoma;

pub use error::MocapError;

use crate::skeleton::NUM_BODY_JOINTS;
use nalgebra::Point3;
use std::path::{Path, PathBuf};

/// The 22 SMPL-X body joints of one frame, metres, z up.
pub type Joints = [Point3<f64>; NUM_BODY_JOINTS];

/// Which reader a motion file goes through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MotionFormat {
    /// BVH of any rig, with a joint-name map (see `bvh`).
    Bvh,
    /// holosoma mocap joint positions: `(T, 53, 3)` float32 `.npy`, 120 fps, z up, metres.
    Holosoma,
    /// ASAP `.npz` with `smpl_joints (T, 24, 3)` (SMPL-24 world joints) and `fps`.
    Asap,
    /// Unitree G1 36-column CSV (root xyz, quaternion xyzw, 29 joints), through our FK,
    /// scaled to human size.
    G1Csv,
}

/// A motion read from a file, at the file's own rate.
#[derive(Clone, Debug, PartialEq)]
pub struct MocapClip {
    /// File stem.
    pub name: String,
    pub source: PathBuf,
    pub format: MotionFormat,
    /// Frames per second of `joints`.
    pub fps: f64,
    /// The 22 SMPL-X body joints per frame, metres, z up, in the capture's own world
    /// (not moved onto the ground: the caller places it).
    pub joints: Vec<Joints>,
    /// Per frame, a point at the end of each hand (left, right) beyond the wrist (the
    /// middle finger's base or the hand bone's end), when the source has one; it fixes
    /// the hand's direction for skinning and hand contacts.
    pub hand_tips: Option<Vec<[Point3<f64>; 2]>>,
    /// The terrain the motion ships with (holosoma's boxes), each solid as its eight
    /// corners in the same frame and units as `joints`. Empty when the source has none.
    pub solids: Vec<[Point3<f64>; 8]>,
    /// The approximations the mapping made, one line each (documented in `synth --json`).
    pub notes: Vec<String>,
}

impl MocapClip {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether the clip has no frames.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The clip resampled to `fps` by linear interpolation of every point (frame i at
    /// time i / fps, over the clip's duration (len − 1) / self.fps).
    pub fn resampled(&self, fps: f64) -> MocapClip {
        let n = self.joints.len();
        if n == 0 || (fps - self.fps).abs() < 1e-12 {
            return self.clone();
        }
        let duration = (n - 1) as f64 / self.fps;
        let m = (duration * fps + 1e-9).floor() as usize + 1;
        let at = |i: usize| -> (usize, usize, f64) {
            let s = i as f64 / fps * self.fps;
            let a = (s.floor() as usize).min(n - 1);
            let b = (a + 1).min(n - 1);
            (a, b, s - a as f64)
        };
        let lerp = |p: &Point3<f64>, q: &Point3<f64>, t: f64| p + (q - p) * t;
        let joints = (0..m)
            .map(|i| {
                let (a, b, t) = at(i);
                std::array::from_fn(|j| lerp(&self.joints[a][j], &self.joints[b][j], t))
            })
            .collect();
        let hand_tips = self.hand_tips.as_ref().map(|h| {
            (0..m)
                .map(|i| {
                    let (a, b, t) = at(i);
                    std::array::from_fn(|k| lerp(&h[a][k], &h[b][k], t))
                })
                .collect()
        });
        MocapClip {
            fps,
            joints,
            hand_tips,
            ..self.clone()
        }
    }
}

impl MotionFormat {
    /// The reader a file name's extension suggests: `.bvh`, `.npy` (holosoma), `.npz`
    /// (ASAP), `.csv` (G1); case-insensitive.
    pub fn from_extension(path: &Path) -> Option<MotionFormat> {
        let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
        Some(match ext.as_str() {
            "bvh" => MotionFormat::Bvh,
            "npy" => MotionFormat::Holosoma,
            "npz" => MotionFormat::Asap,
            "csv" => MotionFormat::G1Csv,
            _ => return None,
        })
    }
}

/// Reads a motion file with the given reader, or the one its extension suggests
/// ([`MotionFormat::from_extension`]). BVH goes through the first built-in joint map that
/// fits the rig; a G1 CSV is read at [`g1csv::DEFAULT_FPS`].
pub fn read_motion(path: &Path, format: Option<MotionFormat>) -> Result<MocapClip, MocapError> {
    let format = match format.or_else(|| MotionFormat::from_extension(path)) {
        Some(f) => f,
        None => {
            return Err(MocapError::UnknownFormat {
                path: path.to_path_buf(),
                message: format!(
                    "no motion reader for the extension {:?} (known: .bvh (BVH), .npy \
                     (holosoma joint positions), .npz (ASAP smpl_joints), .csv (Unitree G1 \
                     36 columns))",
                    path.extension()
                        .map(|e| e.to_string_lossy().into_owned())
                        .unwrap_or_default()
                ),
            });
        }
    };
    match format {
        MotionFormat::Bvh => bvh::read(path),
        MotionFormat::Holosoma => holosoma::read(path),
        MotionFormat::Asap => asap::read(path),
        MotionFormat::G1Csv => g1csv::read(path, None),
    }
}

/// Shared test helpers: the reference folder and the plausibility checks every reader's
/// real-data test runs.
#[cfg(test)]
pub(crate) mod testing {
    use super::MocapClip;
    use crate::skeleton::joint;
    use nalgebra::Vector3;
    use std::path::{Path, PathBuf};

    /// `reference/motions/<folder>`: from `MESHMIMIC_REFERENCE` (the `reference` folder)
    /// or `../shared/reference` beside the workspace; `None` (with a line) when absent.
    pub fn reference_dir(folder: &str) -> Option<PathBuf> {
        let base = match std::env::var_os("MESHMIMIC_REFERENCE") {
            Some(r) => PathBuf::from(r),
            None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference"),
        };
        let dir = base.join("motions").join(folder);
        if dir.is_dir() {
            Some(dir)
        } else {
            println!("skipped: {} is absent", dir.display());
            None
        }
    }

    /// Files under `dir` (recursively) ending in `.ext`, sorted.
    pub fn sorted_files(dir: &Path, ext: &str) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in entries.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case(ext)) {
                    out.push(p);
                }
            }
        }
        out.sort();
        out
    }

    fn median(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    }

    fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
        v.sort_by(f64::total_cmp);
        let i = ((v.len() as f64 - 1.0) * q).round() as usize;
        v.get(i).copied().unwrap_or(f64::NAN)
    }

    /// Measured sizes of a clip (metres; medians over frames).
    #[derive(Debug)]
    pub struct Sizes {
        pub stature: f64,
        pub thigh: f64,
        pub shin: f64,
        pub foot: f64,
        pub upper_arm: f64,
        pub forearm: f64,
        pub pelvis_head: f64,
        pub hip_width: f64,
        pub shoulder_width: f64,
    }

    pub fn sizes(clip: &MocapClip) -> Sizes {
        let len = |a: usize, b: usize| -> f64 {
            let (l, r) = (a, b);
            median(clip.joints.iter().map(|f| (f[l] - f[r]).norm()).collect())
        };
        let pair = |a: (usize, usize), b: (usize, usize)| (len(a.0, a.1) + len(b.0, b.1)) / 2.0;
        // Standing height: the 90th percentile over frames of head joint − lowest foot
        // joint, plus 0.15 m (head joint → crown ≈ 0.12 m, toe base → sole ≈ 0.03 m).
        let stature = percentile(
            clip.joints
                .iter()
                .map(|f| {
                    let low = [joint::L_ANKLE, joint::R_ANKLE, joint::L_FOOT, joint::R_FOOT]
                        .iter()
                        .map(|&j| f[j].z)
                        .fold(f64::INFINITY, f64::min);
                    f[joint::HEAD].z - low
                })
                .collect(),
            0.9,
        ) + 0.15;
        Sizes {
            stature,
            thigh: pair((joint::L_HIP, joint::L_KNEE), (joint::R_HIP, joint::R_KNEE)),
            shin: pair(
                (joint::L_KNEE, joint::L_ANKLE),
                (joint::R_KNEE, joint::R_ANKLE),
            ),
            foot: pair(
                (joint::L_ANKLE, joint::L_FOOT),
                (joint::R_ANKLE, joint::R_FOOT),
            ),
            upper_arm: pair(
                (joint::L_SHOULDER, joint::L_ELBOW),
                (joint::R_SHOULDER, joint::R_ELBOW),
            ),
            forearm: pair(
                (joint::L_ELBOW, joint::L_WRIST),
                (joint::R_ELBOW, joint::R_WRIST),
            ),
            pelvis_head: len(joint::PELVIS, joint::HEAD),
            hip_width: len(joint::L_HIP, joint::R_HIP),
            shoulder_width: len(joint::L_SHOULDER, joint::R_SHOULDER),
        }
    }

    /// The checks every real clip must pass; prints its sizes.
    pub fn check_clip(clip: &MocapClip) {
        let name = &clip.name;
        assert!(!clip.is_empty(), "{name}: no frames");
        assert!(
            clip.joints
                .iter()
                .flatten()
                .all(|p| p.coords.iter().all(|c| c.is_finite())),
            "{name}: non-finite joints"
        );
        if let Some(h) = &clip.hand_tips {
            assert_eq!(h.len(), clip.len(), "{name}: hand tips per frame");
            assert!(
                h.iter()
                    .flatten()
                    .all(|p| p.coords.iter().all(|c| c.is_finite()))
            );
            // A hand tip is beyond the wrist (not a zero-length End Site).
            let reach = median(
                h.iter()
                    .zip(&clip.joints)
                    .flat_map(|(t, f)| {
                        [
                            (t[0] - f[joint::L_WRIST]).norm(),
                            (t[1] - f[joint::R_WRIST]).norm(),
                        ]
                    })
                    .collect(),
            );
            println!("{name}: wrist → hand tip {reach:.3} m");
            assert!(
                (0.04..=0.2).contains(&reach),
                "{name}: wrist → hand tip {reach}"
            );
        }
        let s = sizes(clip);
        println!(
            "{name}: {} frames @ {} fps; stature {:.3} m, thigh {:.3}, shin {:.3}, foot {:.3}, \
             upper arm {:.3}, forearm {:.3}, pelvis-head {:.3}, hip width {:.3}, shoulder \
             width {:.3}",
            clip.len(),
            clip.fps,
            s.stature,
            s.thigh,
            s.shin,
            s.foot,
            s.upper_arm,
            s.forearm,
            s.pelvis_head,
            s.hip_width,
            s.shoulder_width
        );
        assert!(
            (1.4..=2.1).contains(&s.stature),
            "{name}: stature {}",
            s.stature
        );
        assert!((0.3..=0.6).contains(&s.thigh), "{name}: thigh {}", s.thigh);
        assert!((0.3..=0.6).contains(&s.shin), "{name}: shin {}", s.shin);
        let n = clip.len() as f64;
        let upright = clip
            .joints
            .iter()
            .filter(|f| {
                let ankles = (f[joint::L_ANKLE].z + f[joint::R_ANKLE].z) / 2.0;
                f[joint::HEAD].z > f[joint::PELVIS].z && f[joint::PELVIS].z > ankles
            })
            .count() as f64;
        assert!(
            upright > 0.5 * n,
            "{name}: upright on {upright} of {n} frames"
        );
        // The soles are the lowest point: an ankle or a ball of the foot is the lowest
        // joint on most frames.
        let feet_lowest = clip
            .joints
            .iter()
            .filter(|f| {
                let lowest = (0..f.len())
                    .min_by(|&a, &b| f[a].z.total_cmp(&f[b].z))
                    .unwrap_or(0);
                [joint::L_ANKLE, joint::R_ANKLE, joint::L_FOOT, joint::R_FOOT].contains(&lowest)
            })
            .count() as f64;
        println!(
            "{name}: feet lowest on {:.0}% of frames",
            100.0 * feet_lowest / n
        );
        assert!(
            feet_lowest > 0.5 * n,
            "{name}: feet lowest on {feet_lowest} of {n} frames"
        );
        // Left of right relative to the facing direction, which comes from the feet
        // (ankle → ball of the foot), so a mirrored axis conversion cannot fool it.
        let up = Vector3::z();
        let left_ok = clip
            .joints
            .iter()
            .filter(|f| {
                let forward =
                    (f[joint::L_FOOT] - f[joint::L_ANKLE]) + (f[joint::R_FOOT] - f[joint::R_ANKLE]);
                let left_dir = up.cross(&forward);
                let left = (f[joint::L_HIP] - f[joint::R_HIP])
                    + (f[joint::L_SHOULDER] - f[joint::R_SHOULDER]);
                left.dot(&left_dir) > 0.0
            })
            .count() as f64;
        assert!(
            left_ok > 0.7 * n,
            "{name}: left on the left on {left_ok} of {n} frames"
        );
    }
}

/// A `.npy` (1.0) of `values` f32s whose header says `shape` (any text): the readers'
/// tests of shapes that claim more than the data holds.
#[cfg(test)]
pub(crate) fn npy_claiming(shape: &str, values: usize) -> Vec<u8> {
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    npy.extend_from_slice(dict.as_bytes());
    for i in 0..values {
        npy.extend_from_slice(&(i as f32).to_le_bytes());
    }
    npy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_motion_picks_the_reader_by_extension() {
        assert_eq!(
            MotionFormat::from_extension(Path::new("a/b.BVH")),
            Some(MotionFormat::Bvh)
        );
        assert_eq!(
            MotionFormat::from_extension(Path::new("x.npy")),
            Some(MotionFormat::Holosoma)
        );
        assert_eq!(
            MotionFormat::from_extension(Path::new("x.npz")),
            Some(MotionFormat::Asap)
        );
        assert_eq!(
            MotionFormat::from_extension(Path::new("x.csv")),
            Some(MotionFormat::G1Csv)
        );
        match read_motion(Path::new("motion.fbx"), None) {
            Err(MocapError::UnknownFormat { message, .. }) => {
                assert!(
                    message.contains("fbx") && message.contains(".bvh"),
                    "{message}"
                )
            }
            other => panic!("expected UnknownFormat, got {other:?}"),
        }
        // A missing file through a known reader is an Io error naming the file.
        match read_motion(Path::new("/nonexistent/walk.bvh"), None) {
            Err(MocapError::Io { path, .. }) => assert!(path.ends_with("walk.bvh")),
            other => panic!("expected Io, got {other:?}"),
        }
    }

    #[test]
    fn read_motion_reads_each_kind_of_reference_file() {
        let Some(dir) = testing::reference_dir("") else {
            return;
        };
        for (file, format, fps) in [
            (
                "bandai_namco_1/dataset-1_run_normal_001.bvh",
                MotionFormat::Bvh,
                30.0,
            ),
            ("cmu_iclone/003_02.bvh", MotionFormat::Bvh, 60.0),
            (
                "holosoma_climb/mocap_climb_seq_1/mocap_climb_seq_1_joint_positions_f0-2422.npy",
                MotionFormat::Holosoma,
                120.0,
            ),
            (
                "asap_video_smpl/g1_23dof/video_walk_level1_filter_amass.npz",
                MotionFormat::Asap,
                30.0,
            ),
            (
                "g1_moves/B_HandsUp/B_HandsUp.csv",
                MotionFormat::G1Csv,
                60.0,
            ),
        ] {
            let clip = match read_motion(&dir.join(file), None) {
                Ok(c) => c,
                Err(e) => panic!("{e}"),
            };
            assert_eq!(clip.format, format);
            assert_eq!(clip.fps, fps, "{file}");
            assert!(!clip.notes.is_empty());
            println!("{file}:\n  {}", clip.notes.join("\n  "));
            // Resampling to 30 fps keeps the duration.
            let r = clip.resampled(30.0);
            let d0 = (clip.len() - 1) as f64 / clip.fps;
            let d1 = (r.len() - 1) as f64 / 30.0;
            assert!((d0 - d1).abs() < 1.0 / 30.0, "{file}: {d0} vs {d1}");
        }
        // An AMASS npz through the ASAP reader: the missing key, the keys found, the reason.
        let amass = dir.join("asap_video_smpl/smpl/video_walk_level1_filter_amass.npz");
        match read_motion(&amass, None) {
            Err(e @ MocapError::Array { .. }) => {
                let text = e.to_string();
                assert!(
                    text.contains("smpl_joints") && text.contains("trans"),
                    "{text}"
                );
            }
            other => panic!("expected Array, got {other:?}"),
        }
    }
}

/// [`read_motion`], with the frame rate of a G1 CSV (which does not store one; `None`:
/// as [`g1csv::read`] decides).
pub fn read_motion_with(
    path: &Path,
    format: Option<MotionFormat>,
    csv_fps: Option<f64>,
) -> Result<MocapClip, MocapError> {
    match format.or_else(|| MotionFormat::from_extension(path)) {
        Some(MotionFormat::G1Csv) => g1csv::read(path, csv_fps),
        f => read_motion(path, f),
    }
}
