//! Unitree G1 36-column CSV (no header): root position xyz, root quaternion **xyzw**, then
//! the 29 joint angles in MJCF order (left leg 6, right leg 6, waist 3, left arm 7, right
//! arm 7); z up, metres. Read through our own FK ([`RobotModel::g1`]), the G1 links are
//! mapped onto the SMPL-X body joints and the whole motion is scaled to human size.
//!
//! The frame rate is not in the file: the caller's `fps`, else the `fps` of a BeyondMimic
//! training `.npz` of the same name beside the CSV (the g1_moves layout), else
//! [`DEFAULT_FPS`] (the LAFAN1 retargets' 30 fps).

use super::bvh::stem;
use super::{Joints, MocapClip, MocapError, MotionFormat};
use crate::robot::RobotModel;
use crate::skeleton::NUM_BODY_JOINTS;
use nalgebra::{Isometry3, Point3, Quaternion, UnitQuaternion, Vector3};
use std::path::Path;

/// The frame rate assumed when neither the caller nor a sibling `.npz` gives one
/// (Unitree's LAFAN1 retargets, BeyondMimic `--input_fps 30`).
pub const DEFAULT_FPS: f64 = 30.0;

/// The human stature the G1 is scaled to, metres.
pub const HUMAN_HEIGHT: f64 = 1.72;

/// Columns per row: 3 root position + 4 quaternion + 29 joints.
pub const COLUMNS: usize = 36;

/// The crown of the G1's head in `torso_link`'s frame (our MJCF's head sphere: centre
/// 0.40 m above the torso origin, radius 0.08 m).
const HEAD_TOP: [f64; 3] = [0.01, 0.0, 0.48];
/// The sole in `*_ankle_roll_link`'s frame (the foot capsules' underside).
const SOLE_Z: f64 = -0.0352;

/// A point of the G1: a body's frame origin plus an offset in that frame, or the midpoint
/// of two bodies' origins.
#[derive(Clone, Copy)]
enum G1Point {
    Link(&'static str, [f64; 3]),
    Mid(&'static str, &'static str),
}

use G1Point::{Link, Mid};

/// Each SMPL-X body joint on the G1 (before scaling).
const MAP: [G1Point; NUM_BODY_JOINTS] = [
    Link("pelvis", [0.0, 0.0, 0.0]),
    Mid("left_hip_pitch_link", "left_hip_roll_link"),
    Mid("right_hip_pitch_link", "right_hip_roll_link"),
    Link("torso_link", [0.0, 0.0, 0.05]), // spine1
    Link("left_knee_link", [0.0, 0.0, 0.0]),
    Link("right_knee_link", [0.0, 0.0, 0.0]),
    Link("torso_link", [0.0, 0.0, 0.13]), // spine2
    Link("left_ankle_roll_link", [0.0, 0.0, 0.0]),
    Link("right_ankle_roll_link", [0.0, 0.0, 0.0]),
    Link("torso_link", [0.0, 0.0, 0.18]), // spine3
    Link("left_ankle_roll_link", [0.10, 0.0, -0.02]),
    Link("right_ankle_roll_link", [0.10, 0.0, -0.02]),
    Link("torso_link", [0.0, 0.0, 0.29]), // neck
    Link("torso_link", [0.0, 0.05, 0.25]),
    Link("torso_link", [0.0, -0.05, 0.25]),
    Link("torso_link", [0.01, 0.0, 0.40]), // head
    Link("left_shoulder_roll_link", [0.0, 0.0, 0.0]),
    Link("right_shoulder_roll_link", [0.0, 0.0, 0.0]),
    Link("left_elbow_link", [0.0, 0.0, 0.0]),
    Link("right_elbow_link", [0.0, 0.0, 0.0]),
    Mid("left_wrist_pitch_link", "left_wrist_yaw_link"),
    Mid("right_wrist_pitch_link", "right_wrist_yaw_link"),
];

/// Hand tips: about the knuckles of the G1's rubber hand (6 cm along the wrist yaw link's x).
const HAND_TIPS: [G1Point; 2] = [
    Link("left_wrist_yaw_link", [0.06, 0.0, 0.0]),
    Link("right_wrist_yaw_link", [0.06, 0.0, 0.0]),
];

const NOTES: [&str; 9] = [
    "G1 links → SMPL-X: pelvis = pelvis origin; hips = midpoint of hip_pitch_link and \
     hip_roll_link origins; knees = knee_link; ankles = ankle_roll_link",
    "feet (ball of the foot) = 0.10 m forward of and 0.02 m below ankle_roll_link (under the toes)",
    "spine1/2/3 = 0.05/0.13/0.18 m up torso_link's z axis (the G1 has no spine: the waist \
     joints sit 0.044 m above the pelvis)",
    "neck = 0.29 m and head = 0.40 m up torso_link's z (the G1 has no head joint: the head \
     sphere's centre); collars = 0.05 m either side at 0.25 m",
    "shoulders = shoulder_roll_link, elbows = elbow_link, wrists = midpoint of wrist_pitch_link \
     and wrist_yaw_link",
    "hand tips = 0.06 m along wrist_yaw_link's x (about the rubber hand's knuckles)",
    "the root quaternion columns are read as x y z w",
    "joint angles are the model's 29 joints in MJCF order (left leg, right leg, waist, left \
     arm, right arm)",
    "FK through our own MJCF (assets/robots/g1_29dof.xml, rev 1.0)",
];

struct Resolved {
    a: usize,
    b: usize,
    offset: Vector3<f64>,
}

fn resolve(model: &RobotModel, p: G1Point, path: &Path) -> Result<Resolved, MocapError> {
    let body = |n: &str| {
        model.body_index(n).ok_or_else(|| MocapError::JointMap {
            path: path.to_path_buf(),
            message: format!("the G1 model has no body `{n}`"),
        })
    };
    Ok(match p {
        Link(n, o) => {
            let i = body(n)?;
            Resolved {
                a: i,
                b: i,
                offset: Vector3::from(o),
            }
        }
        Mid(n, m) => Resolved {
            a: body(n)?,
            b: body(m)?,
            offset: Vector3::zeros(),
        },
    })
}

fn place(poses: &[Isometry3<f64>], r: &Resolved) -> Point3<f64> {
    if r.a == r.b {
        poses[r.a] * Point3::from(r.offset)
    } else {
        let (pa, pb) = (poses[r.a].translation.vector, poses[r.b].translation.vector);
        Point3::from((pa + pb) / 2.0)
    }
}

/// The G1's standing height (sole to crown) at the zero pose, from our FK.
pub fn g1_standing_height(model: &RobotModel) -> f64 {
    let poses = model.fk(
        &Vector3::new(0.0, 0.0, 0.793),
        &UnitQuaternion::identity(),
        &[],
    );
    let z = |name: &str, p: [f64; 3]| {
        model
            .body_index(name)
            .map(|i| (poses[i] * Point3::from(p)).z)
            .unwrap_or(f64::NAN)
    };
    z("torso_link", HEAD_TOP) - z("left_ankle_roll_link", [0.0, 0.0, SOLE_Z])
}

/// One parsed row: root position, root orientation, joint angles.
type Row = (Vector3<f64>, UnitQuaternion<f64>, Vec<f64>);

fn parse_rows(text: &str, path: &Path) -> Result<Vec<Row>, MocapError> {
    let syntax = |line: usize, expected: String, found: String| MocapError::Syntax {
        path: path.to_path_buf(),
        line,
        expected,
        found,
    };
    let mut rows = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let line = i + 1;
        let l = l.trim();
        if l.is_empty() {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() != COLUMNS {
            return Err(syntax(
                line,
                format!(
                    "{COLUMNS} comma-separated numbers (root x y z, quaternion x y z w, 29 \
                     joint angles)"
                ),
                format!("{} columns", fields.len()),
            ));
        }
        let mut v = Vec::with_capacity(COLUMNS);
        for (k, f) in fields.iter().enumerate() {
            let x = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    syntax(
                        line,
                        format!("a number in column {}", k + 1),
                        format!("`{f}`"),
                    )
                })?;
            v.push(x);
        }
        let q = Quaternion::new(v[6], v[3], v[4], v[5]);
        if q.norm() < 1e-6 {
            return Err(syntax(
                line,
                "a root quaternion (columns 4-7, x y z w) of non-zero norm".into(),
                format!("({}, {}, {}, {})", v[3], v[4], v[5], v[6]),
            ));
        }
        rows.push((
            Vector3::new(v[0], v[1], v[2]),
            UnitQuaternion::from_quaternion(q),
            v[7..].to_vec(),
        ));
    }
    Ok(rows)
}

/// The `fps` of `<stem>.npz` beside `path`, if there is one with a positive scalar `fps`.
fn sibling_fps(path: &Path) -> Option<f64> {
    // npyz on untrusted bytes: a panic in it (an overflowing shape product panics in a
    // debug build) means no rate from the sibling, not a crash.
    std::panic::catch_unwind(|| sibling_fps_unguarded(path))
        .ok()
        .flatten()
}

fn sibling_fps_unguarded(path: &Path) -> Option<f64> {
    let npz = path.with_extension("npz");
    let mut archive = npyz::npz::NpzArchive::open(&npz).ok()?;
    {
        // npyz allocates the header length the entry declares and backtracks
        // exponentially on deeply nested header text: both are checked first.
        let mut entry = archive.zip_archive().by_name("fps.npy").ok()?;
        let avail = entry.size();
        super::asap::check_npy_preamble(&npz, "fps", "a scalar", &mut entry, avail).ok()?;
    }
    let npy = archive.by_name("fps").ok()??;
    let dtype = match npy.dtype() {
        npyz::DType::Plain(t) => t.to_string(),
        _ => return None,
    };
    let v: Vec<f64> = match dtype.as_str() {
        "<f8" => npy.into_vec::<f64>().ok()?,
        "<f4" => npy
            .into_vec::<f32>()
            .ok()?
            .into_iter()
            .map(f64::from)
            .collect(),
        "<i8" => npy
            .into_vec::<i64>()
            .ok()?
            .into_iter()
            .map(|x| x as f64)
            .collect(),
        _ => return None,
    };
    v.first().copied().filter(|f| f.is_finite() && *f > 0.0)
}

/// Reads a G1 CSV at `fps` (see the module docs for the default).
pub fn read(path: &Path, fps: Option<f64>) -> Result<MocapClip, MocapError> {
    let text = std::fs::read_to_string(path).map_err(|source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let rows = parse_rows(&text, path)?;
    let model = RobotModel::g1();
    let map: Vec<Resolved> = MAP
        .iter()
        .map(|p| resolve(&model, *p, path))
        .collect::<Result<_, _>>()?;
    let tips: Vec<Resolved> = HAND_TIPS
        .iter()
        .map(|p| resolve(&model, *p, path))
        .collect::<Result<_, _>>()?;

    let g1_height = g1_standing_height(&model);
    let scale = HUMAN_HEIGHT / g1_height;
    // About the first frame's pelvis projected onto the ground (z = 0): the ground stays
    // at z = 0 and the root's path scales with the legs (steps stay in contact).
    let pivot = rows
        .first()
        .map(|r| Point3::new(r.0.x, r.0.y, 0.0))
        .unwrap_or_else(Point3::origin);
    let scaled = |p: Point3<f64>| pivot + (p - pivot) * scale;

    let mut joints: Vec<Joints> = Vec::with_capacity(rows.len());
    let mut hand_tips = Vec::with_capacity(rows.len());
    for (root, quat, q) in &rows {
        let poses = model.fk(root, quat, q);
        joints.push(std::array::from_fn(|j| scaled(place(&poses, &map[j]))));
        hand_tips.push([
            scaled(place(&poses, &tips[0])),
            scaled(place(&poses, &tips[1])),
        ]);
    }

    let mut notes: Vec<String> = NOTES.iter().map(|s| s.to_string()).collect();
    notes.push(format!(
        "scaled × {scale:.4} = {HUMAN_HEIGHT} m / the G1's standing height {g1_height:.3} m \
         (zero pose, sole to head crown), about the first frame's pelvis ground point \
         ({:.3}, {:.3}, 0)",
        pivot.x, pivot.y
    ));
    let fps = match fps {
        Some(f) => {
            notes.push(format!("fps {f} given by the caller"));
            f
        }
        None => match sibling_fps(path) {
            Some(f) => {
                notes.push(format!(
                    "fps {f} from the `fps` of {} beside the CSV (the CSV has no rate)",
                    path.with_extension("npz")
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                ));
                f
            }
            None => {
                notes.push(format!(
                    "fps not in the file: {DEFAULT_FPS} assumed (Unitree LAFAN1 retargets; \
                     g1_moves clips are 60: pass the rate)"
                ));
                DEFAULT_FPS
            }
        },
    };
    Ok(MocapClip {
        name: stem(path),
        source: path.to_path_buf(),
        format: MotionFormat::G1Csv,
        fps,
        joints,
        hand_tips: Some(hand_tips),
        solids: Vec::new(),
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::testing::{check_clip, reference_dir, sorted_files};

    #[test]
    fn g1_height_and_joint_order() {
        let model = RobotModel::g1();
        let h = g1_standing_height(&model);
        assert!((1.25..1.4).contains(&h), "G1 standing height {h}");
        assert_eq!(model.nq(), 29);
        // The CSV's MJCF order: left leg, right leg, waist, left arm, right arm.
        let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names[0], "left_hip_pitch_joint");
        assert_eq!(names[6], "right_hip_pitch_joint");
        assert_eq!(names[12], "waist_yaw_joint");
        assert_eq!(names[15], "left_shoulder_pitch_joint");
        assert_eq!(names[22], "right_shoulder_pitch_joint");
        assert_eq!(names[28], "right_wrist_yaw_joint");
    }

    #[test]
    fn wrong_column_count_gives_syntax_with_the_line() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("bad.csv");
        let good = {
            let mut v = vec!["0", "0", "0.793", "0", "0", "0", "1"];
            v.extend(std::iter::repeat_n("0", 29));
            v.join(",")
        };
        std::fs::write(
            &path,
            format!("{good}\n{good}\n{}\n", &good[..good.len() - 2]),
        )?;
        match read(&path, None) {
            Err(MocapError::Syntax {
                line,
                expected,
                found,
                ..
            }) => {
                assert_eq!(line, 3);
                assert!(expected.starts_with("36 comma-separated"), "{expected}");
                assert_eq!(found, "35 columns");
            }
            other => panic!("expected Syntax, got {other:?}"),
        }
        // The zero pose: a standing human-size skeleton, feet near the ground.
        std::fs::write(&path, format!("{good}\n"))?;
        let clip = read(&path, Some(50.0))?;
        assert_eq!(clip.fps, 50.0);
        let f = &clip.joints[0];
        assert!((f[15].z - 1.72).abs() < 0.2, "head {}", f[15].z);
        assert!(f[10].z.abs() < 0.05, "foot {}", f[10].z);
        assert!(f[1].y > f[2].y, "left hip on +y");
        Ok(())
    }

    #[test]
    fn reads_every_g1_csv() {
        for (folder, fps, expected) in [
            ("g1_lafan1_unitree", 30.0, vec![("dance1_subject2", 3945)]),
            (
                "g1_moves",
                60.0,
                vec![
                    ("B_HandsUp", 442),
                    ("J_Dance0_StepTouch", 1949),
                    ("M_Move8", 843),
                    ("M_ShortMove12", 467),
                ],
            ),
        ] {
            let Some(dir) = reference_dir(folder) else {
                continue;
            };
            let files = sorted_files(&dir, "csv");
            assert_eq!(files.len(), expected.len(), "{files:?}");
            for (file, (stem, frames)) in files.iter().zip(expected) {
                assert!(file.to_string_lossy().contains(stem), "{file:?}");
                // No rate given: g1_moves takes its sibling npz's fps, LAFAN1 the default.
                let clip = match read(file, None) {
                    Ok(c) => c,
                    Err(e) => panic!("{e}"),
                };
                assert_eq!(clip.len(), frames, "{file:?}");
                assert_eq!(clip.fps, fps, "{file:?}");
                check_clip(&clip);
            }
        }
    }
}
