//! holosoma mocap joint positions: a float32 `.npy` of shape `(T, 53, 3)` (world positions,
//! metres, z up, 120 fps, holosoma's `MOCAP_DEMO_JOINTS` order), with the terrain boxes as
//! OBJs in `box_models/*.obj` beside the file (8 vertices each → [`MocapClip::solids`]).

use super::bvh::stem;
use super::{Joints, MocapClip, MocapError, MotionFormat};
use crate::skeleton::BODY_JOINT_NAMES;
use nalgebra::Point3;
use std::path::{Path, PathBuf};

/// Frames per second of holosoma mocap.
pub const FPS: f64 = 120.0;

/// holosoma's `MOCAP_DEMO_JOINTS`, in file order.
pub const JOINT_NAMES: [&str; 53] = [
    "Hips",
    "Spine",
    "Spine1",
    "Neck",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftHandThumb1",
    "LeftHandThumb2",
    "LeftHandThumb3",
    "LeftHandIndex1",
    "LeftHandIndex2",
    "LeftHandIndex3",
    "LeftHandMiddle1",
    "LeftHandMiddle2",
    "LeftHandMiddle3",
    "LeftHandRing1",
    "LeftHandRing2",
    "LeftHandRing3",
    "LeftHandPinky1",
    "LeftHandPinky2",
    "LeftHandPinky3",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightHandThumb1",
    "RightHandThumb2",
    "RightHandThumb3",
    "RightHandIndex1",
    "RightHandIndex2",
    "RightHandIndex3",
    "RightHandMiddle1",
    "RightHandMiddle2",
    "RightHandMiddle3",
    "RightHandRing1",
    "RightHandRing2",
    "RightHandRing3",
    "RightHandPinky1",
    "RightHandPinky2",
    "RightHandPinky3",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "LeftFootMod",
    "RightFootMod",
];

/// Each SMPL-X body joint as (a, b, t): the point a + (b − a) t of two source joints.
const MAP: [(&str, &str, f64); 22] = [
    ("Hips", "Hips", 0.0),                   // pelvis
    ("LeftUpLeg", "LeftUpLeg", 0.0),         // left_hip
    ("RightUpLeg", "RightUpLeg", 0.0),       // right_hip
    ("Spine", "Spine1", 0.1),                // spine1
    ("LeftLeg", "LeftLeg", 0.0),             // left_knee
    ("RightLeg", "RightLeg", 0.0),           // right_knee
    ("Spine", "Spine1", 0.65),               // spine2
    ("LeftFoot", "LeftFoot", 0.0),           // left_ankle
    ("RightFoot", "RightFoot", 0.0),         // right_ankle
    ("Spine1", "Spine1", 0.0),               // spine3
    ("LeftToeBase", "LeftToeBase", 0.0),     // left_foot
    ("RightToeBase", "RightToeBase", 0.0),   // right_foot
    ("Neck", "Neck", 0.0),                   // neck
    ("LeftShoulder", "LeftShoulder", 0.0),   // left_collar
    ("RightShoulder", "RightShoulder", 0.0), // right_collar
    ("Head", "Head", 0.0),                   // head
    ("LeftArm", "LeftArm", 0.0),             // left_shoulder
    ("RightArm", "RightArm", 0.0),           // right_shoulder
    ("LeftForeArm", "LeftForeArm", 0.0),     // left_elbow
    ("RightForeArm", "RightForeArm", 0.0),   // right_elbow
    ("LeftHand", "LeftHand", 0.0),           // left_wrist
    ("RightHand", "RightHand", 0.0),         // right_wrist
];

fn index(name: &str) -> usize {
    JOINT_NAMES.iter().position(|n| *n == name).unwrap_or(0)
}

fn shape_text(shape: &[u64]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    format!("({})", parts.join(", "))
}

/// Reads the `(T, 53, 3)` joint positions and the boxes in `box_models/` beside the file.
pub fn read(path: &Path) -> Result<MocapClip, MocapError> {
    super::asap::guarded(path, || read_npy(path))
}

fn read_npy(path: &Path) -> Result<MocapClip, MocapError> {
    let io = |source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let file_len = file.metadata().map_err(io)?.len();
    const KEY: &str = "joint positions";
    super::asap::check_npy_preamble(path, KEY, EXPECTED, &mut file, file_len)?;
    std::io::Seek::rewind(&mut file).map_err(io)?;
    let npy = npyz::NpyFile::new(std::io::BufReader::new(file)).map_err(io)?;
    let array_err = |expected: &str, found: String| MocapError::Array {
        path: path.to_path_buf(),
        key: "joint positions".into(),
        expected: expected.into(),
        found,
    };
    const EXPECTED: &str = "shape (T, 53, 3) float32 (holosoma MOCAP_DEMO_JOINTS)";
    let shape = npy.shape().to_vec();
    if shape.len() != 3 || shape[1] != 53 || shape[2] != 3 {
        return Err(array_err(EXPECTED, format!("shape {}", shape_text(&shape))));
    }
    let dtype = match npy.dtype() {
        npyz::DType::Plain(t) => t.to_string(),
        other => format!("{other:?}"),
    };
    let item = match dtype.as_str() {
        "<f4" => 4,
        "<f8" => 8,
        _ => 0,
    };
    if item > 0 {
        super::asap::check_claim(
            path,
            "joint positions",
            EXPECTED,
            &shape,
            &dtype,
            item,
            file_len,
        )?;
    }
    let flat: Vec<f64> = match dtype.as_str() {
        "<f4" => npy
            .into_vec::<f32>()
            .map_err(io)?
            .into_iter()
            .map(f64::from)
            .collect(),
        "<f8" => npy.into_vec::<f64>().map_err(io)?,
        _ => return Err(array_err(EXPECTED, format!("dtype {dtype}"))),
    };
    // Checked: T · 159 may overflow (wrapping, it could equal the values read).
    if usize::try_from(shape[0])
        .ok()
        .and_then(|t| t.checked_mul(53 * 3))
        != Some(flat.len())
    {
        return Err(array_err(
            EXPECTED,
            format!("{} values for shape {}", flat.len(), shape_text(&shape)),
        ));
    }
    let t = flat.len() / (53 * 3);
    let at = |f: usize, j: usize| {
        let k = (f * 53 + j) * 3;
        Point3::new(flat[k], flat[k + 1], flat[k + 2])
    };
    let map: Vec<(usize, usize, f64)> = MAP
        .iter()
        .map(|(a, b, t)| (index(a), index(b), *t))
        .collect();
    let joints: Vec<Joints> = (0..t)
        .map(|f| {
            std::array::from_fn(|j| {
                let (a, b, s) = map[j];
                let (pa, pb) = (at(f, a), at(f, b));
                pa + (pb - pa) * s
            })
        })
        .collect();
    let (lm, rm) = (index("LeftHandMiddle1"), index("RightHandMiddle1"));
    let hand_tips = Some((0..t).map(|f| [at(f, lm), at(f, rm)]).collect());

    let mut notes = vec![
        "holosoma MOCAP_DEMO_JOINTS (53) → SMPL-X: pelvis Hips, hips *UpLeg, knees *Leg, \
         ankles *Foot, feet *ToeBase, collars *Shoulder, shoulders *Arm, elbows *ForeArm, \
         wrists *Hand, neck Neck, head Head, spine3 Spine1"
            .to_string(),
    ];
    for (j, (a, b, s)) in MAP.iter().enumerate() {
        if a != b {
            notes.push(format!(
                "{} is {s} of the way from {a} to {b}",
                BODY_JOINT_NAMES[j]
            ));
        }
    }
    notes.push("hand tips are *HandMiddle1 (the middle finger's base)".into());
    notes.push("the *FootMod joints (51, 52) are not used (the toe bases are 46, 50)".into());

    let solids = read_boxes(path, &mut notes)?;
    Ok(MocapClip {
        name: stem(path),
        source: path.to_path_buf(),
        format: MotionFormat::Holosoma,
        fps: FPS,
        joints,
        hand_tips,
        solids,
        notes,
    })
}

/// The 8-vertex OBJs in `box_models/` beside `path`, sorted by name; none when the folder
/// is absent.
fn read_boxes(path: &Path, notes: &mut Vec<String>) -> Result<Vec<[Point3<f64>; 8]>, MocapError> {
    let dir = path
        .parent()
        .map(|p| p.join("box_models"))
        .unwrap_or_else(|| PathBuf::from("box_models"));
    let Ok(entries) = std::fs::read_dir(&dir) else {
        notes.push("no box_models/ beside the file: no terrain".into());
        return Ok(Vec::new());
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")))
        .collect();
    files.sort();
    let mut solids = Vec::with_capacity(files.len());
    for file in &files {
        let corners = read_box_obj(file)?;
        let (lo, hi) = corners.iter().fold(
            (
                Point3::from([f64::INFINITY; 3]),
                Point3::from([f64::NEG_INFINITY; 3]),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let size = hi - lo;
        let name = stem(file);
        if size.x.max(size.y) > 5.0 && hi.z.abs() < 0.05 {
            notes.push(format!(
                "{name} is a ground slab ({:.1} × {:.1} m, top at z = {:.2} m): kept as a solid",
                size.x, size.y, hi.z
            ));
        } else {
            notes.push(format!(
                "{name}: box {:.2} × {:.2} m (axis extent), z {:.2} … {:.2} m",
                size.x, size.y, lo.z, hi.z
            ));
        }
        solids.push(corners);
    }
    Ok(solids)
}

/// The 8 `v` lines of a box OBJ, in file order.
pub fn read_box_obj(path: &Path) -> Result<[Point3<f64>; 8], MocapError> {
    let text = std::fs::read_to_string(path).map_err(|source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let syntax = |line: usize, expected: &str, found: String| MocapError::Syntax {
        path: path.to_path_buf(),
        line,
        expected: expected.into(),
        found,
    };
    let mut vertices = Vec::with_capacity(8);
    let mut last = 0;
    for (i, l) in text.lines().enumerate() {
        last = i + 1;
        let mut it = l.split_whitespace();
        if it.next() != Some("v") {
            continue;
        }
        let xyz: Vec<f64> = it
            .take(3)
            .map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .filter(|v| v.len() == 3)
            .ok_or_else(|| syntax(i + 1, "`v x y z` (three numbers)", format!("`{l}`")))?;
        vertices.push(Point3::new(xyz[0], xyz[1], xyz[2]));
    }
    <[Point3<f64>; 8]>::try_from(vertices.as_slice()).map_err(|_| {
        syntax(
            last,
            "8 vertices (a box)",
            format!("{} vertices", vertices.len()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::testing::{check_clip, reference_dir, sorted_files};
    use npyz::WriterBuilder;

    #[test]
    fn reads_every_holosoma_sequence() {
        let Some(dir) = reference_dir("holosoma_climb") else {
            return;
        };
        let files = sorted_files(&dir, "npy");
        // Frames: f900-3700, f0-2422, f100-3110 (inclusive ranges), f0-2303 (2303 frames).
        let expected = [(2801, 3), (2423, 2), (3011, 2), (2303, 3)];
        assert_eq!(files.len(), expected.len(), "{files:?}");
        for (file, (frames, boxes)) in files.iter().zip(expected) {
            let clip = match read(file) {
                Ok(c) => c,
                Err(e) => panic!("{e}"),
            };
            assert_eq!(clip.len(), frames, "{file:?}");
            assert_eq!(clip.fps, 120.0);
            assert_eq!(clip.solids.len(), boxes, "{file:?}");
            check_clip(&clip);
        }
        // seq_0: box1..3 tops at 0.95, 0.47, 0.18 m, bottoms on the ground.
        let clip = match read(&files[0]) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        };
        let tops: Vec<f64> = clip
            .solids
            .iter()
            .map(|b| b.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max))
            .collect();
        for (top, want) in tops.iter().zip([0.95, 0.47, 0.18]) {
            assert!((top - want).abs() < 1e-6, "{tops:?}");
        }
        assert!(
            clip.solids
                .iter()
                .all(|b| b.iter().map(|p| p.z).fold(f64::INFINITY, f64::min).abs() < 1e-6)
        );
        // seq_4's box3 is the 20 × 20 m ground slab: kept and said.
        let seq4 = match read(&files[3]) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        };
        assert!(
            seq4.notes
                .iter()
                .any(|n| n.contains("box3 is a ground slab (20.0 × 20.0 m")),
            "{:?}",
            seq4.notes
        );
    }

    #[test]
    fn map_names_are_holosoma_joints() {
        for (a, b, _) in MAP {
            assert!(
                JOINT_NAMES.contains(&a) && JOINT_NAMES.contains(&b),
                "{a} {b}"
            );
        }
        assert_eq!(index("LeftToeBase"), 46);
        assert_eq!(index("RightToeBase"), 50);
        assert_eq!(index("RightFootMod"), 52);
    }

    fn write_npy(path: &Path, shape: &[u64]) -> std::io::Result<()> {
        let n: u64 = shape.iter().product();
        let file = std::io::BufWriter::new(std::fs::File::create(path)?);
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(file)
            .begin_nd()?;
        w.extend((0..n).map(|i| i as f32))?;
        w.finish()
    }

    #[test]
    fn wrongly_shaped_npy_gives_array_error() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        for (shape, text) in [
            (vec![4u64, 52, 3], "shape (4, 52, 3)"),
            (vec![4, 159], "shape (4, 159)"),
        ] {
            let path = dir.path().join("bad.npy");
            write_npy(&path, &shape)?;
            match read(&path) {
                Err(MocapError::Array {
                    expected, found, ..
                }) => {
                    assert!(expected.contains("(T, 53, 3)"), "{expected}");
                    assert_eq!(found, text);
                }
                other => panic!("expected Array, got {other:?}"),
            }
        }
        // A good shape without box_models/: joints, no solids.
        let path = dir.path().join("good.npy");
        write_npy(&path, &[2, 53, 3])?;
        let clip = read(&path)?;
        assert_eq!(clip.len(), 2);
        assert!(clip.solids.is_empty());
        // Hips = joint 0 of frame 1: values 159, 160, 161.
        assert_eq!(clip.joints[1][0], Point3::new(159.0, 160.0, 161.0));
        Ok(())
    }

    /// Found in review for tests/fuzz.rs (its npy-shape mutations cover both): a first
    /// dimension T with T · 159 ≡ the values present (mod 2^64) passed the length check and
    /// indexing past the data panicked; a 10^12-frame claim was an I/O error at the end of
    /// the file. Both are Array errors now.
    #[test]
    fn huge_or_wrapping_shapes_are_array_errors() -> Result<(), Box<dyn std::error::Error>> {
        // The inverse of 159 modulo 2^64 (Newton): T · 159 wraps to exactly 317, the values
        // present.
        let mut inv: u64 = 159;
        for _ in 0..6 {
            inv = inv.wrapping_mul(2u64.wrapping_sub(159u64.wrapping_mul(inv)));
        }
        let wrap = 317u64.wrapping_mul(inv);
        assert_eq!(wrap.wrapping_mul(159), 317);
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("bad.npy");
        for shape in [
            "(1000000000000, 53, 3)".to_string(),
            format!("({wrap}, 53, 3)"),
        ] {
            let bytes = crate::mocap::npy_claiming(&shape, 317);
            std::fs::write(&path, &bytes)?;
            match read(&path) {
                Err(MocapError::Array {
                    expected, found, ..
                }) => {
                    assert!(expected.contains("(T, 53, 3)"), "{expected}");
                    assert!(
                        found.starts_with(&format!("shape {shape} of <f4, which needs ")),
                        "{found}"
                    );
                    assert!(
                        found.ends_with(&format!("only {} bytes are present", bytes.len())),
                        "{found}"
                    );
                }
                other => panic!("expected Array, got {other:?}"),
            }
        }
        Ok(())
    }

    /// Found by tests/fuzz.rs (in the ASAP reader, the same npyz call here): a version-2
    /// header length read from the header text made npyz allocate 662 MB first.
    #[test]
    fn a_header_length_past_the_file_is_an_array_error() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("bad.npy");
        let mut npy = crate::mocap::npy_claiming("(2, 53, 3)", 318);
        npy[6] = 2;
        std::fs::write(&path, &npy)?;
        match read(&path) {
            Err(MocapError::Array { found, .. }) => {
                let want = format!(
                    ".npy header claiming 662372482 bytes in {} bytes",
                    npy.len()
                );
                assert!(found.starts_with(&want), "{found}");
            }
            other => panic!("expected Array, got {other:?}"),
        }
        Ok(())
    }
}
