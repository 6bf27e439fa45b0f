//! Bundle reader/writer tests: exact round trips, one test per kind of corruption (the
//! variant and the message's file / key / frame), random byte damage never panics.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::npz::{ArrayData, Compression, NpzArray, NpzReader, NpzWriter};
use crate::skeleton::BODY_JOINT_NAMES;

const T: usize = 4;
const W: usize = 8;
const H: usize = 6;
const V: usize = 10;
const IW: usize = 16;
const IH: usize = 12;

fn rot_y(a: f64, p: [f64; 3]) -> [[f64; 4]; 4] {
    let (s, c) = a.sin_cos();
    [
        [c, 0.0, s, p[0]],
        [0.0, 1.0, 0.0, p[1]],
        [-s, 0.0, c, p[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// A small valid clip with every optional part (frames paths are filled by the reader).
fn sample_clip() -> Clip {
    let j = 22;
    let k = 22;
    let hw = H * W;
    let meta = ClipMeta {
        format: FORMAT_V1.into(),
        name: "tiny".into(),
        fps: 29.97,
        frames: T,
        depth_size: [W, H],
        image_size: [IW, IH],
        joint_names: BODY_JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        keypoint_joints: (0..k).collect(),
        frames_dir: Some("frames".into()),
        video: None,
    };
    let depth: Vec<f32> = (0..T * hw)
        .map(|i| match i % 17 {
            0 => f32::NAN, // invalid pixels are allowed
            1 => -1.0,
            2 => 0.0,
            _ => 1.0 + i as f32 * 0.01,
        })
        .collect();
    let conf = Some((0..T * hw).map(|i| (i as f32 * 0.37).sin() * 3.0).collect());
    let scene = SceneArrays {
        depth,
        conf,
        world_from_camera: (0..T)
            .map(|t| rot_y(0.1 * t as f64, [0.1 * t as f64, -0.2, 0.3]))
            .collect(),
        intrinsics: [[5.0, 0.0, 3.5], [0.0, 5.5, 2.5], [0.0, 0.0, 1.0]],
    };
    let masks = MaskArrays {
        person: (0..T * hw).map(|i| u8::from(i % 5 == 0)).collect(),
    };
    let human = HumanArrays {
        num_vertices: V,
        vertices: (0..T * V * 3).map(|i| (i as f32 * 0.013).cos()).collect(),
        faces: vec![[0, 1, 2], [2, 3, 4], [5, 6, 9], [7, 8, 9]],
        joints: (0..T * j * 3).map(|i| (i as f32 * 0.021).sin()).collect(),
        keypoints_2d: (0..T * k * 3).map(|i| (i % 13) as f32 * 1.25).collect(),
        transl: (0..T).map(|t| [0.0, 0.1 * t as f32, 2.0]).collect(),
        vertex_part: Some((0..V).map(|i| (i % 6) as u8).collect()),
        smplx_params: vec![
            NamedArray {
                name: "betas".into(),
                shape: vec![10],
                data: (0..10).map(|i| i as f32 * 0.1).collect(),
            },
            NamedArray {
                name: "global_orient".into(),
                shape: vec![T, 3],
                data: vec![0.5; T * 3],
            },
            NamedArray {
                name: "body_pose".into(),
                shape: vec![T, 21, 3],
                data: (0..T * 63).map(|i| i as f32 * 1e-3).collect(),
            },
        ],
    };
    let ground_truth = Some(GroundTruth {
        joints_world: (0..T * j * 3).map(|i| i as f32 * 0.5).collect(),
        scene_points: (0..7).map(|i| [i as f32, 0.0, -(i as f32)]).collect(),
        scale: 1.75,
        world_from_pi3: rot_y(-0.7, [1.0, 2.0, 0.0]),
    });
    Clip {
        meta,
        scene,
        masks,
        human,
        ground_truth,
        frames: None,
    }
}

fn sample_rgb() -> Vec<Vec<u8>> {
    (0..T)
        .map(|t| {
            (0..IW * IH * 3)
                .map(|i| ((i * 7 + t * 31) % 256) as u8)
                .collect()
        })
        .collect()
}

fn frame_paths(dir: &Path, ext: &str) -> FrameFiles {
    FrameFiles {
        paths: (0..T)
            .map(|i| dir.join("frames").join(format!("{i:06}.{ext}")))
            .collect(),
    }
}

/// A tempdir holding the full sample bundle, and the clip as the reader returns it.
fn written() -> (tempfile::TempDir, PathBuf, Clip) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("clip");
    let mut clip = sample_clip();
    write_bundle(&dir, &clip, Some(&sample_rgb())).unwrap();
    clip.frames = Some(frame_paths(&dir, "png"));
    (tmp, dir, clip)
}

/// The bundle's files as the web studio holds them: everything read whole except the
/// frames after the first, which are only listed.
fn in_memory(dir: &Path) -> BundleFiles {
    let mut files = BundleFiles::default();
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_dir() {
            for f in std::fs::read_dir(&p).unwrap() {
                let f = f.unwrap().path();
                let rel = format!("{name}/{}", f.file_name().unwrap().to_string_lossy());
                if rel.ends_with("000000.png") {
                    files.contents.insert(rel, std::fs::read(&f).unwrap());
                } else {
                    files.listed.insert(rel);
                }
            }
        } else {
            files.contents.insert(name, std::fs::read(&p).unwrap());
        }
    }
    files
}

/// Rewrites one npz of a bundle: `edit` changes the arrays (in file order).
fn rewrite_npz(path: &Path, edit: impl FnOnce(&mut Vec<(String, NpzArray)>)) {
    let mut arrays = NpzReader::open(path).unwrap().read_all().unwrap();
    edit(&mut arrays);
    let mut w = NpzWriter::create(path).unwrap();
    for (k, a) in &arrays {
        w.write_array(k, a, Compression::Stored).unwrap();
    }
    w.finish().unwrap();
}

fn set(arrays: &mut Vec<(String, NpzArray)>, key: &str, a: NpzArray) {
    match arrays.iter_mut().find(|(k, _)| k == key) {
        Some(slot) => slot.1 = a,
        None => arrays.push((key.into(), a)),
    }
}

fn get<'a>(arrays: &'a mut [(String, NpzArray)], key: &str) -> &'a mut NpzArray {
    &mut arrays.iter_mut().find(|(k, _)| k == key).unwrap().1
}

fn f32s(a: &mut NpzArray) -> &mut Vec<f32> {
    match &mut a.data {
        ArrayData::F32(v) => v,
        other => panic!("not f32: {other:?}"),
    }
}

fn f64s(a: &mut NpzArray) -> &mut Vec<f64> {
    match &mut a.data {
        ArrayData::F64(v) => v,
        other => panic!("not f64: {other:?}"),
    }
}

fn edit_toml(dir: &Path, edit: impl FnOnce(&mut toml::Table)) {
    let p = dir.join("clip.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut t);
    std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
}

/// Reads the (corrupted) bundle, expecting an error whose message names every `needle`
/// and ends with a path inside the bundle.
fn read_err(dir: &Path, needles: &[&str]) -> BundleError {
    let e = read_bundle(dir).expect_err("the corrupted bundle must be rejected");
    let msg = e.to_string();
    for n in needles {
        assert!(msg.contains(n), "message lacks {n:?}: {msg}");
    }
    assert!(
        msg.ends_with(&*dir.display().to_string()) || msg.contains(&*dir.display().to_string()),
        "message lacks the path: {msg}"
    );
    e
}

// ---------------------------------------------------------------- round trips

/// The scoring read holds exactly the full read's cameras, ground truth and every
/// `stride`-th depth map and mask, bit for bit; a bad depth shape is the same error.
#[test]
fn scoring_inputs_are_the_full_reads_frames() {
    let (_tmp, dir, _) = written();
    let full = read_bundle(&dir).unwrap();
    let n = full.meta.depth_w() * full.meta.depth_h();
    for stride in [1, 2, 5] {
        let s = read_scoring_inputs(&dir, stride).unwrap();
        let keep: Vec<usize> = (0..full.meta.frames).step_by(stride).collect();
        assert_eq!(s.frames, keep);
        assert_eq!(s.meta, full.meta);
        assert_eq!(s.world_from_camera, full.scene.world_from_camera);
        assert_eq!(s.intrinsics, full.scene.intrinsics);
        assert_eq!(s.ground_truth, full.ground_truth);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let want_depth: Vec<f32> = keep
            .iter()
            .flat_map(|&t| full.scene.depth[t * n..(t + 1) * n].iter().copied())
            .collect();
        let want_person: Vec<u8> = keep
            .iter()
            .flat_map(|&t| full.masks.person[t * n..(t + 1) * n].iter().copied())
            .collect();
        assert_eq!(bits(&s.depth), bits(&want_depth));
        assert_eq!(s.person, want_person);
    }
    // One frame short.
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let d = get(a, "depth");
        d.shape[0] -= 1;
        let keep = d.shape.iter().product();
        f32s(d).truncate(keep);
    });
    let full_err = read_bundle(&dir).unwrap_err().to_string();
    let lean_err = read_scoring_inputs(&dir, 5).unwrap_err().to_string();
    assert!(
        lean_err.contains("scene.npz") && lean_err.contains("depth"),
        "{lean_err}"
    );
    assert_eq!(lean_err, full_err);
}

#[test]
fn bundle_round_trip_is_exact() {
    let (_tmp, dir, clip) = written();
    let (back, warnings) = read_bundle_with_warnings(&dir).unwrap();
    // NaN depth pixels: compare bitwise (NaN != NaN under PartialEq).
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&back.scene.depth), bits(&clip.scene.depth));
    let mut back_no_nan = back.clone();
    let mut clip_no_nan = clip.clone();
    back_no_nan.scene.depth.clear();
    clip_no_nan.scene.depth.clear();
    assert_eq!(back_no_nan, clip_no_nan);
    assert!(warnings.is_empty(), "{warnings:?}");
    // The PNGs decode to the RGB given.
    let img = image::open(dir.join("frames/000002.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(img.as_raw(), &sample_rgb()[2]);
}

#[test]
fn bundle_from_memory_equals_bundle_from_disk() {
    let (_tmp, dir, _clip) = written();
    let from_disk = read_bundle_with_warnings(&dir).unwrap();
    let files = in_memory(&dir);
    let from_memory = read_bundle_from_files(&dir, files.clone()).unwrap();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&from_memory.0.scene.depth),
        bits(&from_disk.0.scene.depth)
    );
    let (mut a, mut b) = (from_memory.0.clone(), from_disk.0.clone());
    a.scene.depth.clear();
    b.scene.depth.clear();
    assert_eq!(a, b);
    assert_eq!(from_memory.1, from_disk.1);

    // The same errors, naming the same file and path.
    let mut no_human = files.clone();
    no_human.contents.remove("human.npz");
    let e = read_bundle_from_files(&dir, no_human).unwrap_err();
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e}");
    assert!(e.to_string().contains("human.npz"), "{e}");
    let mut bad = files.clone();
    bad.contents
        .insert("masks.npz".into(), b"this is not a zip file".to_vec());
    let mem = read_bundle_from_files(&dir, bad).unwrap_err().to_string();
    std::fs::write(dir.join("masks.npz"), "this is not a zip file").unwrap();
    let disk = read_bundle(&dir).unwrap_err().to_string();
    assert_eq!(mem, disk);
    let mut no_frame = files.clone();
    no_frame.listed.remove("frames/000002.png");
    let e = read_bundle_from_files(&dir, no_frame).unwrap_err();
    assert!(
        matches!(e, BundleError::MissingFrame { frame: 2, .. }),
        "{e}"
    );
}

fn strip_optional(clip: &mut Clip) {
    clip.scene.conf = None;
    clip.human.vertex_part = None;
    clip.human.smplx_params.clear();
    clip.ground_truth = None;
    clip.meta.frames_dir = None;
    clip.frames = None;
    clip.scene.depth.iter_mut().for_each(|d| {
        if d.is_nan() {
            *d = -2.0;
        }
    });
}

#[test]
fn bundle_round_trip_without_optional_parts() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bare");
    let mut clip = sample_clip();
    strip_optional(&mut clip);
    write_bundle(&dir, &clip, None).unwrap();
    let (back, warnings) = read_bundle_with_warnings(&dir).unwrap();
    assert_eq!(back, clip);
    let all = warnings.join("\n");
    for w in ["conf", "vertex_part", "ground_truth.npz", "frames_dir"] {
        assert!(all.contains(w), "no warning about {w}: {all}");
    }
    assert!(!dir.join("ground_truth.npz").exists());
}

#[test]
fn bundle_rewrite_removes_stale_ground_truth_and_copies_frames() {
    let (tmp, dir, clip) = written();
    // Re-save elsewhere without RGB: the frame files are copied from the clip.
    let other = tmp.path().join("copy");
    write_bundle(&other, &clip, None).unwrap();
    let back = read_bundle(&other).unwrap();
    assert_eq!(back.frames, Some(frame_paths(&other, "png")));
    assert_eq!(
        std::fs::read(other.join("frames/000003.png")).unwrap(),
        std::fs::read(dir.join("frames/000003.png")).unwrap()
    );
    // Re-save in place with the frames reversed (sources inside the destination folder).
    let mut rev = back.clone();
    if let Some(f) = rev.frames.as_mut() {
        f.paths.reverse();
    }
    rev.ground_truth = None;
    write_bundle(&other, &rev, None).unwrap();
    assert!(!other.join("ground_truth.npz").exists());
    assert_eq!(
        std::fs::read(other.join("frames/000000.png")).unwrap(),
        std::fs::read(dir.join("frames/000003.png")).unwrap()
    );
    let again = read_bundle(&other).unwrap();
    assert!(again.ground_truth.is_none());
    // Unknown keys load, with a warning.
    edit_toml(&other, |t| {
        t.insert("future_key".into(), toml::Value::Integer(3));
    });
    rewrite_npz(&other.join("human.npz"), |a| {
        set(
            a,
            "extra",
            NpzArray {
                shape: vec![2],
                data: ArrayData::U8(vec![1, 2]),
            },
        )
    });
    let (_, warnings) = read_bundle_with_warnings(&other).unwrap();
    let all = warnings.join("\n");
    assert!(
        all.contains("future_key") && all.contains("\"extra\""),
        "{all}"
    );
}

#[test]
fn bundle_reads_numpy_style_variants() {
    // f32 cam_to_world / intrinsics, u32 faces, f32 scale, jpg frame names.
    let (_tmp, dir, mut clip) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        for key in ["cam_to_world", "intrinsics"] {
            let m = get(a, key);
            let v: Vec<f32> = f64s(m).iter().map(|&x| x as f32).collect();
            m.data = ArrayData::F32(v);
        }
    });
    rewrite_npz(&dir.join("human.npz"), |a| {
        let f = get(a, "faces");
        if let ArrayData::I32(v) = &f.data {
            f.data = ArrayData::U32(v.iter().map(|&i| i as u32).collect());
        }
    });
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        set(
            a,
            "scale",
            NpzArray {
                shape: vec![],
                data: ArrayData::F32(vec![1.75]),
            },
        )
    });
    for i in 0..T {
        let p = dir.join(format!("frames/{i:06}.png"));
        std::fs::rename(&p, p.with_extension("jpg")).unwrap();
    }
    let back = read_bundle(&dir).unwrap();
    let round = |m: &mut [[f64; 4]; 4]| {
        m.iter_mut()
            .flatten()
            .for_each(|x| *x = f64::from(*x as f32))
    };
    clip.scene.world_from_camera.iter_mut().for_each(round);
    clip.scene
        .intrinsics
        .iter_mut()
        .flatten()
        .for_each(|x| *x = f64::from(*x as f32));
    clip.frames = Some(frame_paths(&dir, "jpg"));
    assert_eq!(back.scene.world_from_camera, clip.scene.world_from_camera);
    assert_eq!(back.scene.intrinsics, clip.scene.intrinsics);
    assert_eq!(back.human.faces, clip.human.faces);
    assert_eq!(back.frames, clip.frames);
}

// ---------------------------------------------------------------- corruptions

#[test]
fn corrupt_missing_clip_toml() {
    let (_t, dir, _) = written();
    std::fs::remove_file(dir.join("clip.toml")).unwrap();
    let e = read_err(&dir, &["clip.toml", "not found"]);
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e:?}");
}

#[test]
fn corrupt_missing_human_npz() {
    let (_t, dir, _) = written();
    std::fs::remove_file(dir.join("human.npz")).unwrap();
    let e = read_err(&dir, &["human.npz", "not found"]);
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e:?}");
}

#[test]
fn corrupt_unknown_format_version() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("format".into(), "meshmimic-clip/2".into());
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"format\"",
            "meshmimic-clip/2",
            "meshmimic-clip/1",
        ],
    );
    assert!(matches!(e, BundleError::UnknownFormat { .. }), "{e:?}");
}

#[test]
fn corrupt_toml_syntax_error() {
    let (_t, dir, _) = written();
    let p = dir.join("clip.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replacen("fps = ", "fps = = ", 1)).unwrap();
    let e = read_err(&dir, &["clip.toml", "TOML syntax error at line"]);
    assert!(
        matches!(e, BundleError::Toml { line, .. } if line >= 1),
        "{e:?}"
    );
}

#[test]
fn corrupt_missing_toml_key_fps() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.remove("fps");
    });
    let e = read_err(&dir, &["clip.toml", "missing key \"fps\"", "(a number)"]);
    assert!(matches!(e, BundleError::MissingTomlKey { .. }), "{e:?}");
}

#[test]
fn corrupt_fps_not_positive_and_not_a_number() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("fps".into(), toml::Value::Float(-1.0));
    });
    let e = read_err(&dir, &["clip.toml", "\"fps\"", "> 0", "-1"]);
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
    edit_toml(&dir, |t| {
        t.insert("fps".into(), "thirty".into());
    });
    let e = read_err(&dir, &["clip.toml", "\"fps\"", "thirty"]);
    assert!(matches!(e, BundleError::BadTomlValue { .. }), "{e:?}");
}

#[test]
fn corrupt_zero_frames() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("frames".into(), toml::Value::Integer(0));
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"frames\"",
            "expected at least 1 frame",
            "found 0",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_depth_as_f64() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let d = get(a, "depth");
        let v: Vec<f64> = f32s(d).iter().map(|&x| f64::from(x)).collect();
        d.data = ArrayData::F64(v);
    });
    let e = read_err(
        &dir,
        &["scene.npz", "\"depth\"", "expected dtype <f4, found <f8"],
    );
    assert!(matches!(e, BundleError::WrongDtype { .. }), "{e:?}");
}

#[test]
fn corrupt_vertices_wrong_rank() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        get(a, "vertices").shape = vec![T, V * 3];
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"vertices\"",
            "expected 3 dimensions [4, V, 3]",
            "[4, 30]",
        ],
    );
    assert!(matches!(e, BundleError::WrongRank { .. }), "{e:?}");
}

#[test]
fn corrupt_joints_frame_count_mismatch() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let j = get(a, "joints");
        j.shape[0] = T - 1;
        f32s(j).truncate((T - 1) * 22 * 3);
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"joints\"",
            "expected shape [4, 22, 3]",
            "T from clip.toml frames = 4",
            "found [3, 22, 3]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_vertex_part_length_mismatch() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let p = get(a, "vertex_part");
        p.shape = vec![V - 1];
        if let ArrayData::U8(v) = &mut p.data {
            v.pop();
        }
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"vertex_part\"",
            "expected shape [10]",
            "V from vertices = 10",
            "[9]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_depth_size_mismatch() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert(
            "depth_size".into(),
            toml::Value::Array(vec![toml::Value::Integer(8), toml::Value::Integer(7)]),
        );
    });
    let e = read_err(
        &dir,
        &["scene.npz", "\"depth\"", "[4, 7, 8]", "found [4, 6, 8]"],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_nan_in_intrinsics() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "intrinsics"))[2] = f64::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "expected finite values",
            "found non-finite value NaN",
            "element [0, 2]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: None, .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_nan_in_vertices_at_frame_2() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "vertices"))[2 * V * 3 + 5 * 3 + 1] = f32::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"vertices\"",
            "expected finite values",
            "found non-finite value NaN",
            "frame 2, element [5, 1]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(2), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_inf_in_gt_joints() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        f32s(get(a, "joints_world"))[3 * 22 * 3] = f32::INFINITY;
    });
    let e = read_err(
        &dir,
        &[
            "ground_truth.npz",
            "\"joints_world\"",
            "expected finite values",
            "found non-finite value inf",
            "frame 3, element [0, 0]",
        ],
    );
    assert!(matches!(e, BundleError::NonFinite { .. }), "{e:?}");
}

#[test]
fn corrupt_truncated_npz() {
    let (_t, dir, _) = written();
    let p = dir.join("human.npz");
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_err(&dir, &["human.npz", "corrupt or truncated"]);
    assert!(matches!(e, BundleError::CorruptNpz { .. }), "{e:?}");
}

#[test]
fn corrupt_not_a_zip() {
    let (_t, dir, _) = written();
    std::fs::write(dir.join("masks.npz"), "this is not a zip file").unwrap();
    let e = read_err(&dir, &["masks.npz", "not an npz"]);
    assert!(matches!(e, BundleError::NotAnNpz { .. }), "{e:?}");
}

#[test]
fn corrupt_missing_key_transl() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| a.retain(|(k, _)| k != "transl"));
    let e = read_err(&dir, &["human.npz", "missing key \"transl\""]);
    assert!(matches!(e, BundleError::MissingKey { .. }), "{e:?}");
}

#[test]
fn corrupt_keypoint_joint_out_of_range() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        let Some(toml::Value::Array(a)) = t.get_mut("keypoint_joints") else {
            panic!()
        };
        a[4] = toml::Value::Integer(22);
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"keypoint_joints\"",
            "keypoint 4",
            "22",
            "J = 22",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_face_index_out_of_range_and_negative() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        if let ArrayData::I32(v) = &mut get(a, "faces").data {
            v[4] = V as i32;
        }
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"faces\"",
            "face 1 corner 1",
            "vertex index 10",
            "V = 10",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
    rewrite_npz(&dir.join("human.npz"), |a| {
        if let ArrayData::I32(v) = &mut get(a, "faces").data {
            v[4] = -1;
        }
    });
    let e = read_err(&dir, &["human.npz", "\"faces\"", "-1"]);
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_faces_as_float() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let f = get(a, "faces");
        if let ArrayData::I32(v) = &f.data {
            f.data = ArrayData::F32(v.iter().map(|&i| i as f32).collect());
        }
    });
    let e = read_err(&dir, &["human.npz", "\"faces\"", "<i4 or <u4", "<f4"]);
    assert!(matches!(e, BundleError::WrongDtype { .. }), "{e:?}");
}

#[test]
fn corrupt_joint_name_order() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        let Some(toml::Value::Array(a)) = t.get_mut("joint_names") else {
            panic!()
        };
        a.swap(1, 2);
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"joint_names\"",
            "index 1",
            "\"left_hip\"",
            "\"right_hip\"",
        ],
    );
    assert!(
        matches!(e, BundleError::JointNames { index: 1, .. }),
        "{e:?}"
    );
    edit_toml(&dir, |t| {
        t.insert(
            "joint_names".into(),
            toml::Value::Array(vec!["pelvis".into(), "left_hip".into()]),
        );
    });
    let e = read_err(&dir, &["clip.toml", "index 2", "too short"]);
    assert!(
        matches!(e, BundleError::JointNames { found: None, .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_mask_value_2() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("masks.npz"), |a| {
        if let ArrayData::U8(v) = &mut get(a, "person").data {
            v[3 * H * W + 2 * W + 5] = 2;
        }
    });
    let e = read_err(
        &dir,
        &[
            "masks.npz",
            "\"person\"",
            "frame 3",
            "x = 5, y = 2",
            "value 2",
            "expected 0 or 1",
        ],
    );
    assert!(
        matches!(e, BundleError::InvalidValue { frame: Some(3), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_vertex_part_label() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        if let ArrayData::U8(v) = &mut get(a, "vertex_part").data {
            v[7] = 6;
        }
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"vertex_part\"",
            "vertex 7",
            "part 6",
            "expected 0..=5",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_cam_to_world_not_rigid() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "cam_to_world"))[16] *= 1.01; // frame 1, R[0][0]
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"cam_to_world\"",
            "frame 1",
            "not orthonormal",
            "expected max |RᵀR − I| ≤ 1e-3",
            "found 1.",
        ],
    );
    assert!(
        matches!(e, BundleError::InvalidValue { frame: Some(1), .. }),
        "{e:?}"
    );
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let m = f64s(get(a, "cam_to_world"));
        m[16] /= 1.01;
        m[2 * 16 + 14] = 0.5; // frame 2, bottom row
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"cam_to_world\"",
            "frame 2",
            "bottom row: expected [0, 0, 0, 1], found [0.0, 0.0, 0.5, 1.0]",
        ],
    );
    assert!(
        matches!(e, BundleError::InvalidValue { frame: Some(2), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_intrinsics_not_a_k() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "intrinsics"))[4] = 0.0;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "fy = K[1][1] > 0",
            "found fx = 5, fy = 0",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let k = f64s(get(a, "intrinsics"));
        k[4] = 5.5;
        k[7] = 0.2;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "bottom row: expected [0, 0, 1], found [0.0, 0.2, 1.0]",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_world_from_pi3_not_rigid() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        let m = f64s(get(a, "world_from_pi3"));
        m[0] = -m[0];
    });
    let e = read_err(
        &dir,
        &[
            "ground_truth.npz",
            "\"world_from_pi3\"",
            "rotation part is not orthonormal: expected max |RᵀR − I| ≤ 1e-3",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_missing_frame_file() {
    let (_t, dir, _) = written();
    std::fs::remove_file(dir.join("frames/000002.png")).unwrap();
    let e = read_err(&dir, &["frames/", "frame 2", "000002.png"]);
    assert!(
        matches!(e, BundleError::MissingFrame { frame: 2, .. }),
        "{e:?}"
    );
    std::fs::remove_dir_all(dir.join("frames")).unwrap();
    let e = read_err(&dir, &["frames/", "not found"]);
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e:?}");
}

#[test]
fn corrupt_frame_image_wrong_size() {
    let (_t, dir, _) = written();
    image::RgbImage::new(5, 5)
        .save(dir.join("frames/000000.png"))
        .unwrap();
    let e = read_err(
        &dir,
        &[
            "frames/000000.png",
            "expected 16×12 (clip.toml image_size = [16, 12])",
            "found an image of 5×5",
        ],
    );
    assert!(matches!(e, BundleError::BadFrame { frame: 0, .. }), "{e:?}");
}

#[test]
fn corrupt_missing_video() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("video".into(), "video.mp4".into());
    });
    let e = read_err(&dir, &["video.mp4", "not found"]);
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e:?}");
    std::fs::write(dir.join("video.mp4"), b"x").unwrap();
    assert!(read_bundle(&dir).is_ok());
}

#[test]
fn corrupt_gt_scale_wrong_dtype_and_rank() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        set(
            a,
            "scale",
            NpzArray {
                shape: vec![],
                data: ArrayData::I32(vec![2]),
            },
        )
    });
    let e = read_err(
        &dir,
        &["ground_truth.npz", "\"scale\"", "<f8 or <f4", "<i4"],
    );
    assert!(matches!(e, BundleError::WrongDtype { .. }), "{e:?}");
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        set(
            a,
            "scale",
            NpzArray {
                shape: vec![1],
                data: ArrayData::F64(vec![2.0]),
            },
        )
    });
    let e = read_err(&dir, &["ground_truth.npz", "\"scale\"", "0 dimensions"]);
    assert!(matches!(e, BundleError::WrongRank { .. }), "{e:?}");
}

#[test]
fn corrupt_smplx_param_wrong_dtype() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        set(
            a,
            "betas",
            NpzArray {
                shape: vec![2],
                data: ArrayData::F64(vec![1.0, 2.0]),
            },
        )
    });
    let e = read_err(&dir, &["human.npz", "\"betas\"", "<f4", "<f8"]);
    assert!(matches!(e, BundleError::WrongDtype { .. }), "{e:?}");
}

// ---------------------------------------------------------------- corruptions: counts and sizes

/// A `.npy` entry written by hand (for dtypes and layouts the writer never produces).
fn raw_npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

/// Writes an npz of raw `.npy` entries (names without `.npy`); duplicates are allowed.
fn write_raw_npz(path: &Path, entries: &[(&str, Vec<u8>)]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in entries {
        let opts =
            zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Stored);
        z.start_file(format!("{name}.npy"), opts).unwrap();
        std::io::Write::write_all(&mut z, bytes).unwrap();
    }
    z.finish().unwrap();
}

#[test]
fn corrupt_frame_count_in_clip_toml_disagrees_with_arrays() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("frames".into(), toml::Value::Integer(5));
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"depth\"",
            "expected shape [5, 6, 8]",
            "T from clip.toml frames = 5",
            "found [4, 6, 8]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_negative_frame_count() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("frames".into(), toml::Value::Integer(-3));
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"frames\"",
            "expected a non-negative integer",
            "found integer -3",
        ],
    );
    assert!(matches!(e, BundleError::BadTomlValue { .. }), "{e:?}");
}

#[test]
fn corrupt_joint_names_count_disagrees_with_joints() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        let Some(toml::Value::Array(a)) = t.get_mut("joint_names") else {
            panic!()
        };
        a.push("left_big_toe".into());
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"joints\"",
            "expected shape [4, 23, 3]",
            "J from clip.toml joint_names = 23",
            "found [4, 22, 3]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_keypoint_joints_count_disagrees_with_keypoints_2d() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        let Some(toml::Value::Array(a)) = t.get_mut("keypoint_joints") else {
            panic!()
        };
        a.pop();
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"keypoints_2d\"",
            "expected shape [4, 21, 3]",
            "K from clip.toml keypoint_joints = 21",
            "found [4, 22, 3]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_duplicate_joint_name() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        let Some(toml::Value::Array(a)) = t.get_mut("joint_names") else {
            panic!()
        };
        a.push("left_big_toe".into());
        a.push("left_big_toe".into());
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"joint_names\"",
            "index 23",
            "expected a joint name not used before",
            "found \"left_big_toe\" a second time",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_duplicate_toml_key() {
    let (_t, dir, _) = written();
    let p = dir.join("clip.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, format!("{text}fps = 25.0\n")).unwrap();
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "TOML syntax error at line",
            "column 1: duplicate key, at `fps`",
        ],
    );
    assert!(matches!(e, BundleError::Toml { .. }), "{e:?}");
}

#[test]
fn corrupt_duplicate_npz_key() {
    let (_t, dir, clip) = written();
    let shape = [T, H, W];
    let zeros = vec![0u8; T * H * W];
    write_raw_npz(
        &dir.join("masks.npz"),
        &[
            ("person", raw_npy("|u1", &shape, &clip.masks.person)),
            ("person", raw_npy("|u1", &shape, &zeros)),
        ],
    );
    let e = read_err(
        &dir,
        &[
            "masks.npz",
            "key \"person\"",
            "expected one entry named \"person.npy\"",
            "found a second one",
        ],
    );
    assert!(matches!(e, BundleError::CorruptNpz { .. }), "{e:?}");
}

#[test]
fn corrupt_depth_size_zero_width() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert(
            "depth_size".into(),
            toml::Value::Array(vec![toml::Value::Integer(0), toml::Value::Integer(6)]),
        );
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"depth_size\"",
            "expected [W, H] with W, H ≥ 1",
            "found [0, 6]",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_depth_array_zero_width() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let d = get(a, "depth");
        d.shape = vec![T, H, 0];
        f32s(d).clear();
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"depth\"",
            "expected shape [4, 6, 8]",
            "depth_size = [8, 6]",
            "found [4, 6, 0]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_depth_stored_width_by_height() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        get(a, "depth").shape = vec![T, W, H];
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"depth\"",
            "expected shape [4, 6, 8]",
            "found [4, 8, 6]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_image_size_zero() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert(
            "image_size".into(),
            toml::Value::Array(vec![toml::Value::Integer(16), toml::Value::Integer(0)]),
        );
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"image_size\"",
            "expected [W, H]",
            "found [16, 0]",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_nan_fps() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("fps".into(), toml::Value::Float(f64::NAN));
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"fps\"",
            "expected a finite number > 0",
            "found NaN",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_infinite_fps() {
    let (_t, dir, _) = written();
    edit_toml(&dir, |t| {
        t.insert("fps".into(), toml::Value::Float(f64::INFINITY));
    });
    let e = read_err(
        &dir,
        &[
            "clip.toml",
            "\"fps\"",
            "expected a finite number > 0",
            "found inf",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_missing_scene_npz() {
    let (_t, dir, _) = written();
    std::fs::remove_file(dir.join("scene.npz")).unwrap();
    let e = read_err(&dir, &["scene.npz", "not found"]);
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e:?}");
}

#[test]
fn corrupt_missing_masks_npz() {
    let (_t, dir, _) = written();
    std::fs::remove_file(dir.join("masks.npz")).unwrap();
    let e = read_err(&dir, &["masks.npz", "not found"]);
    assert!(matches!(e, BundleError::MissingFile { .. }), "{e:?}");
}

#[test]
fn corrupt_missing_key_cam_to_world() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        a.retain(|(k, _)| k != "cam_to_world")
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "missing key \"cam_to_world\"",
            "keys present: depth, conf, intrinsics",
        ],
    );
    assert!(matches!(e, BundleError::MissingKey { .. }), "{e:?}");
}

#[test]
fn corrupt_cam_to_world_3x4() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let m = get(a, "cam_to_world");
        let v: Vec<f64> = f64s(m)
            .chunks_exact(16)
            .flat_map(|c| c[..12].to_vec())
            .collect();
        m.shape = vec![T, 3, 4];
        m.data = ArrayData::F64(v);
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"cam_to_world\"",
            "expected shape [4, 4, 4]",
            "found [4, 3, 4]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_intrinsics_per_frame() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let k = get(a, "intrinsics");
        let one = f64s(k).clone();
        k.shape = vec![T, 3, 3];
        k.data = ArrayData::F64(one.repeat(T));
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "expected 2 dimensions [3, 3]",
            "found 3 dimensions [4, 3, 3]",
        ],
    );
    assert!(matches!(e, BundleError::WrongRank { .. }), "{e:?}");
}

#[test]
fn corrupt_zero_intrinsics() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "intrinsics")).fill(0.0);
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "expected fx = K[0][0] > 0 and fy = K[1][1] > 0",
            "found fx = 0, fy = 0",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_intrinsics_fx_zero() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "intrinsics"))[0] = 0.0;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "expected fx = K[0][0] > 0",
            "found fx = 0, fy = 5.5",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_negative_focal_length() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "intrinsics"))[0] = -5.0;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"intrinsics\"",
            "expected fx = K[0][0] > 0",
            "found fx = -5, fy = 5.5",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_zero_vertices() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let v = get(a, "vertices");
        v.shape = vec![T, 0, 3];
        f32s(v).clear();
        set(
            a,
            "faces",
            NpzArray {
                shape: vec![0, 3],
                data: ArrayData::I32(vec![]),
            },
        );
        a.retain(|(k, _)| k != "vertex_part");
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"vertices\"",
            "expected at least 1 vertex",
            "found V = 0",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

// ---------------------------------------------------------------- corruptions: masks

#[test]
fn corrupt_mask_wrong_size() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("masks.npz"), |a| {
        let m = get(a, "person");
        m.shape = vec![T, H / 2, W * 2];
    });
    let e = read_err(
        &dir,
        &[
            "masks.npz",
            "\"person\"",
            "expected shape [4, 6, 8]",
            "depth_size = [8, 6]",
            "found [4, 3, 16]",
        ],
    );
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e:?}");
}

#[test]
fn corrupt_mask_as_bool() {
    let (_t, dir, clip) = written();
    write_raw_npz(
        &dir.join("masks.npz"),
        &[("person", raw_npy("|b1", &[T, H, W], &clip.masks.person))],
    );
    let e = read_err(
        &dir,
        &["masks.npz", "\"person\"", "expected dtype |u1", "found |b1"],
    );
    assert!(matches!(e, BundleError::WrongDtype { .. }), "{e:?}");
}

#[test]
fn corrupt_mask_as_float() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("masks.npz"), |a| {
        let m = get(a, "person");
        if let ArrayData::U8(v) = &m.data {
            m.data = ArrayData::F32(v.iter().map(|&x| f32::from(x)).collect());
        }
    });
    let e = read_err(
        &dir,
        &["masks.npz", "\"person\"", "expected dtype |u1", "found <f4"],
    );
    assert!(matches!(e, BundleError::WrongDtype { .. }), "{e:?}");
}

/// A frame with no person pixel is a frame where the tracker lost the person (occluded,
/// out of view): the bundle loads, with a warning naming the frames.
#[test]
fn corrupt_empty_mask_frames_warn() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("masks.npz"), |a| {
        if let ArrayData::U8(v) = &mut get(a, "person").data {
            v[H * W..3 * H * W].fill(0);
        }
    });
    let (_, warnings) = read_bundle_with_warnings(&dir).unwrap();
    let w = warnings.join("\n");
    for n in [
        "masks.npz",
        "\"person\"",
        "no person pixel in frame(s) 1–2",
        "(2 of 4)",
    ] {
        assert!(w.contains(n), "warning lacks {n:?}: {w}");
    }
}

#[test]
fn corrupt_all_masks_empty() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("masks.npz"), |a| {
        if let ArrayData::U8(v) = &mut get(a, "person").data {
            v.fill(0);
        }
    });
    let e = read_err(
        &dir,
        &[
            "masks.npz",
            "\"person\"",
            "expected the tracked person (value 1) in at least one frame",
            "found an empty mask",
            "all 4 frames",
        ],
    );
    assert!(
        matches!(e, BundleError::InvalidValue { frame: None, .. }),
        "{e:?}"
    );
}

// ---------------------------------------------------------------- corruptions: depth

/// The sample clip with a flat depth (every pixel 2.0: no depth edge anywhere), no
/// confidence, the same camera in every frame and the person only at pixel (0, 0): every
/// inner pixel is a background point unless its depth (or a neighbour's) is invalid.
fn plane_clip() -> Clip {
    let mut clip = sample_clip();
    clip.scene.depth = vec![2.0; T * H * W];
    clip.scene.conf = None;
    clip.scene.world_from_camera = vec![rot_y(0.0, [0.0; 3]); T];
    clip.masks.person = (0..T * H * W).map(|i| u8::from(i % (H * W) == 0)).collect();
    clip
}

/// Writes `clip`, reads it back (it must load), back-projects every pixel and returns
/// the pixels (x, y) that became background points; every point and normal is finite.
fn background_pixels(clip: &Clip) -> std::collections::BTreeSet<(u16, u16)> {
    use crate::scene::points::{PointOptions, background_points};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("plane");
    write_bundle(&dir, clip, Some(&sample_rgb())).unwrap();
    let back = read_bundle(&dir).unwrap();
    let opt = PointOptions {
        stride: 1,
        mask_dilate_px: 0,
        ..PointOptions::default()
    };
    let pts = background_points(&back.meta, &back.scene, &back.masks, &opt);
    assert!(!pts.points.is_empty());
    assert!(
        pts.points
            .iter()
            .chain(&pts.normals)
            .all(|p| p.iter().all(|c| c.is_finite())),
        "a non-finite point or normal"
    );
    assert_eq!(
        pts.median_depth, 2.0,
        "invalid pixels are not in the median"
    );
    pts.source.iter().map(|s| (s.u, s.v)).collect()
}

/// The inner pixels of the plane clip minus `bad` and their 4-neighbours (a pixel next to
/// an invalid one is a depth edge).
fn expected_pixels(bad: &[(u16, u16)]) -> std::collections::BTreeSet<(u16, u16)> {
    let near = |x: u16, y: u16| {
        bad.iter()
            .any(|&(bx, by)| (x == bx && y.abs_diff(by) <= 1) || (y == by && x.abs_diff(bx) <= 1))
    };
    (1..H as u16 - 1)
        .flat_map(|y| (1..W as u16 - 1).map(move |x| (x, y)))
        .filter(|&(x, y)| !near(x, y))
        .collect()
}

/// DESIGN.md: non-finite depth is an invalid pixel ("no measurement"). It is not an error;
/// it is treated as missing: the pixel and its neighbours give no scene point, and no NaN
/// reaches the points, normals or the clip's depth scale.
#[test]
fn corrupt_nan_depth_is_treated_as_missing() {
    let mut clip = plane_clip();
    assert_eq!(background_pixels(&clip), expected_pixels(&[]));
    for t in 0..T {
        clip.scene.depth[t * H * W + 2 * W + 3] = f32::NAN;
    }
    assert_eq!(background_pixels(&clip), expected_pixels(&[(3, 2)]));
}

#[test]
fn corrupt_inf_depth_is_treated_as_missing() {
    let mut clip = plane_clip();
    for t in 0..T {
        clip.scene.depth[t * H * W + 2 * W + 3] = f32::INFINITY;
        clip.scene.depth[t * H * W + 3 * W + 5] = f32::NEG_INFINITY;
    }
    assert_eq!(background_pixels(&clip), expected_pixels(&[(3, 2), (5, 3)]));
}

#[test]
fn corrupt_depth_frame_without_valid_pixel_warns() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f32s(get(a, "depth"))[2 * H * W..3 * H * W].fill(f32::NAN);
    });
    let (_, warnings) = read_bundle_with_warnings(&dir).unwrap();
    let w = warnings.join("\n");
    for n in [
        "scene.npz",
        "\"depth\"",
        "no valid pixel (finite and > 0) in frame(s) 2",
        "(1 of 4)",
    ] {
        assert!(w.contains(n), "warning lacks {n:?}: {w}");
    }
}

#[test]
fn corrupt_depth_without_any_valid_pixel() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        let d = f32s(get(a, "depth"));
        for (i, x) in d.iter_mut().enumerate() {
            *x = [f32::NAN, f32::INFINITY, 0.0, -1.0][i % 4];
        }
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"depth\"",
            "expected at least one valid pixel (finite and > 0)",
            "found none in any of the 4 frames",
            "48 NaN, 48 infinite, 96 ≤ 0",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

#[test]
fn corrupt_nan_in_conf() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f32s(get(a, "conf"))[H * W + 2 * W + 3] = f32::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"conf\"",
            "expected finite values",
            "found non-finite value NaN",
            "frame 1, element [2, 3]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(1), .. }),
        "{e:?}"
    );
}

// ---------------------------------------------------------------- corruptions: non-finite

#[test]
fn corrupt_nan_in_cam_to_world() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "cam_to_world"))[2 * 16 + 4 + 3] = f64::NAN; // frame 2, t_y
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"cam_to_world\"",
            "expected finite values",
            "found non-finite value NaN",
            "frame 2, element [1, 3]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(2), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_inf_in_cam_to_world_rotation() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("scene.npz"), |a| {
        f64s(get(a, "cam_to_world"))[0] = f64::INFINITY;
    });
    let e = read_err(
        &dir,
        &[
            "scene.npz",
            "\"cam_to_world\"",
            "expected finite values",
            "found non-finite value inf",
            "frame 0, element [0, 0]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(0), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_nan_in_keypoints_2d() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "keypoints_2d"))[22 * 3 + 5 * 3] = f32::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"keypoints_2d\"",
            "expected finite values",
            "found non-finite value NaN",
            "frame 1, element [5, 0]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(1), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_inf_in_keypoints_2d_confidence() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "keypoints_2d"))[3 * 22 * 3 + 21 * 3 + 2] = f32::INFINITY;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"keypoints_2d\"",
            "expected finite values",
            "found non-finite value inf",
            "frame 3, element [21, 2]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(3), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_nan_in_joints() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "joints"))[3 * 3 + 2] = f32::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"joints\"",
            "expected finite values",
            "found non-finite value NaN",
            "frame 0, element [3, 2]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(0), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_inf_in_transl() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "transl"))[3 * 3 + 2] = f32::INFINITY;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"transl\"",
            "expected finite values",
            "found non-finite value inf",
            "frame 3, element [2]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(3), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_negative_inf_in_vertices() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "vertices"))[9 * 3] = f32::NEG_INFINITY;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"vertices\"",
            "expected finite values",
            "found non-finite value -inf",
            "frame 0, element [9, 0]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(0), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_nan_in_gt_scene_points() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        f32s(get(a, "scene_points"))[4 * 3 + 1] = f32::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "ground_truth.npz",
            "\"scene_points\"",
            "expected finite values",
            "found non-finite value NaN",
            "element [4, 1]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: None, .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_gt_scale_zero() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("ground_truth.npz"), |a| {
        f64s(get(a, "scale"))[0] = 0.0;
    });
    let e = read_err(
        &dir,
        &[
            "ground_truth.npz",
            "\"scale\"",
            "expected a scale > 0",
            "found 0",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

// ---------------------------------------------------------------- corruptions: SMPL-X

#[test]
fn corrupt_nan_in_smplx_betas() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "betas"))[3] = f32::NAN;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"betas\"",
            "expected finite values",
            "found non-finite value NaN",
            "element [3]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: None, .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_inf_in_smplx_body_pose() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "body_pose"))[2 * 63 + 7 * 3 + 1] = f32::INFINITY;
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"body_pose\"",
            "expected finite values",
            "found non-finite value inf",
            "frame 2, element [7, 1]",
        ],
    );
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(2), .. }),
        "{e:?}"
    );
}

#[test]
fn corrupt_smplx_pose_frame_count_mismatch() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let g = get(a, "global_orient");
        g.shape = vec![T - 1, 3];
        f32s(g).truncate((T - 1) * 3);
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"global_orient\"",
            "expected a per-frame array of shape [4, …]",
            "T from clip.toml frames = 4",
            "found shape [3, 3]",
        ],
    );
    assert!(matches!(e, BundleError::InvalidValue { .. }), "{e:?}");
}

fn identity_rotations(n: usize) -> Vec<f32> {
    (0..n)
        .flat_map(|_| [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
        .collect()
}

#[test]
fn corrupt_smplx_global_orient_matrix_not_orthonormal() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let mut m = identity_rotations(T);
        m[9 + 4] = 1.1; // frame 1, R[1][1]
        set(
            a,
            "global_orient",
            NpzArray {
                shape: vec![T, 3, 3],
                data: ArrayData::F32(m),
            },
        );
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"global_orient\"",
            "at frame 1",
            "the rotation matrix is not orthonormal",
            "expected max |RᵀR − I| ≤ 1e-3",
            "found 2.100e-1",
        ],
    );
    assert!(
        matches!(e, BundleError::InvalidValue { frame: Some(1), .. }),
        "{e:?}"
    );
    // A valid rotation-matrix pose loads.
    rewrite_npz(&dir.join("human.npz"), |a| {
        f32s(get(a, "global_orient"))[9 + 4] = 1.0;
    });
    read_bundle(&dir).unwrap();
}

#[test]
fn corrupt_smplx_body_pose_matrix_is_a_reflection() {
    let (_t, dir, _) = written();
    rewrite_npz(&dir.join("human.npz"), |a| {
        let mut m = identity_rotations(T * 21);
        m[(3 * 21 + 4) * 9 + 8] = -1.0; // frame 3, joint 4: diag(1, 1, −1)
        set(
            a,
            "body_pose",
            NpzArray {
                shape: vec![T, 21, 3, 3],
                data: ArrayData::F32(m),
            },
        );
    });
    let e = read_err(
        &dir,
        &[
            "human.npz",
            "\"body_pose\"",
            "at frame 3",
            "rotation matrix [4] is a reflection",
            "expected determinant +1",
            "found -1.0000",
        ],
    );
    assert!(
        matches!(e, BundleError::InvalidValue { frame: Some(3), .. }),
        "{e:?}"
    );
}

// ---------------------------------------------------------------- writer refusals

#[test]
fn writer_refuses_invalid_clips() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("w");
    let mut clip = sample_clip();
    clip.human.vertices[2 * V * 3] = f32::NAN;
    let e = write_bundle(&dir, &clip, Some(&sample_rgb())).unwrap_err();
    assert!(
        matches!(e, BundleError::NonFinite { frame: Some(2), .. }),
        "{e}"
    );
    assert!(!dir.exists(), "nothing written for an invalid clip");

    let mut clip = sample_clip();
    clip.human.joints.pop();
    let e = write_bundle(&dir, &clip, Some(&sample_rgb())).unwrap_err();
    assert!(matches!(e, BundleError::WrongShape { .. }), "{e}");
    assert!(e.to_string().contains("\"joints\""), "{e}");

    let mut clip = sample_clip();
    clip.meta.frames_dir = None;
    let e = write_bundle(&dir, &clip, Some(&sample_rgb())).unwrap_err();
    assert!(e.to_string().contains("frames_dir"), "{e}");

    let clip = sample_clip();
    let mut rgb = sample_rgb();
    rgb[1].pop();
    let e = write_bundle(&dir, &clip, Some(&rgb)).unwrap_err();
    assert!(matches!(e, BundleError::BadFrame { frame: 1, .. }), "{e}");

    // frames_dir set, no RGB and no frame files anywhere: the reader would reject it.
    let e = write_bundle(&dir, &clip, None).unwrap_err();
    assert!(
        matches!(e, BundleError::MissingFrame { frame: 0, .. }),
        "{e}"
    );

    let mut clip = sample_clip();
    clip.human.smplx_params[0].name = "not_smplx".into();
    let e = write_bundle(&dir, &clip, Some(&sample_rgb())).unwrap_err();
    assert!(e.to_string().contains("not_smplx"), "{e}");
}

#[test]
fn bundle_error_is_small() {
    // Kept under clippy's `result_large_err` threshold (128 bytes).
    assert!(std::mem::size_of::<BundleError>() <= 128);
}

// ---------------------------------------------------------------- random damage

#[test]
fn random_byte_damage_never_panics() {
    let (_t, dir, _) = written();
    let files = [
        "clip.toml",
        "scene.npz",
        "masks.npz",
        "human.npz",
        "ground_truth.npz",
        "frames/000000.png",
    ];
    let mut rejected = 0;
    let mut runs = 0;
    for file in files {
        let p = dir.join(file);
        let good = std::fs::read(&p).unwrap();
        // MESHMIMIC_FUZZ_SEEDS=2000 for a longer manual run.
        let seeds: u64 = std::env::var("MESHMIMIC_FUZZ_SEEDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(12);
        for seed in 0..seeds {
            let mut rng = ChaCha8Rng::seed_from_u64(seed * 1000 + file.len() as u64);
            let mut bad = good.clone();
            if seed % 4 == 3 {
                bad.truncate(rng.random_range(0..good.len()));
            } else {
                for _ in 0..rng.random_range(1..=8) {
                    let i = rng.random_range(0..bad.len());
                    bad[i] ^= 1 << rng.random_range(0..8);
                }
            }
            std::fs::write(&p, &bad).unwrap();
            runs += 1;
            if read_bundle(&dir).is_err() {
                rejected += 1;
            }
        }
        std::fs::write(&p, &good).unwrap();
    }
    assert!(read_bundle(&dir).is_ok());
    // Most damage is caught (CRC, headers); some (e.g. a zip timestamp) is harmless.
    assert!(rejected * 2 > runs, "{rejected} of {runs} rejected");
}

// ---------------------------------------------------------------- speed

/// `cargo test -p meshmimic-core bundle_write_speed -- --ignored --nocapture`
#[test]
#[ignore]
fn bundle_write_speed() {
    let (t, w, h, v, j) = (300, 320, 240, 8000, 55);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut clip = sample_clip();
    clip.meta.frames = t;
    clip.meta.depth_size = [w, h];
    clip.meta.frames_dir = None;
    clip.meta
        .joint_names
        .extend((22..j).map(|i| format!("extra_{i}")));
    clip.meta.keypoint_joints = (0..j).collect();
    clip.scene.depth = (0..t * w * h)
        .map(|_| rng.random_range(0.5f32..5.0))
        .collect();
    clip.scene.conf = Some(
        (0..t * w * h)
            .map(|_| rng.random_range(-2.0f32..8.0))
            .collect(),
    );
    clip.scene.world_from_camera = (0..t).map(|i| rot_y(i as f64 * 0.01, [0.0; 3])).collect();
    clip.masks.person = (0..t * w * h)
        .map(|i| u8::from((i % w) > w / 3 && (i % w) < w / 2))
        .collect();
    clip.human.num_vertices = v;
    clip.human.vertices = (0..t * v * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    clip.human.faces = (0..16000)
        .map(|i| [i % v as u32, (i + 1) % v as u32, (i + 2) % v as u32])
        .collect();
    clip.human.joints = vec![0.1; t * j * 3];
    clip.human.keypoints_2d = vec![3.0; t * j * 3];
    clip.human.transl = vec![[0.0, 0.0, 2.0]; t];
    clip.human.vertex_part = Some(vec![1; v]);
    clip.human.smplx_params.clear();
    clip.ground_truth = None;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("big");
    let t0 = std::time::Instant::now();
    write_bundle(&dir, &clip, None).unwrap();
    let tw = t0.elapsed();
    let t0 = std::time::Instant::now();
    let back = read_bundle(&dir).unwrap();
    let tr = t0.elapsed();
    assert_eq!(back.human.num_vertices, v);
    let size = |f: &str| std::fs::metadata(dir.join(f)).unwrap().len() as f64 / 1e6;
    eprintln!(
        "write {tw:?}, read {tr:?}; scene {:.1} MB, masks {:.2} MB, human {:.1} MB",
        size("scene.npz"),
        size("masks.npz"),
        size("human.npz")
    );
}

/// Manual check that NumPy loads a written bundle with the DESIGN.md dtypes and shapes:
/// `MESHMIMIC_NPZ_PY=1 cargo test -p meshmimic-core bundle_numpy` (needs python3 + numpy).
#[test]
fn bundle_numpy_loads_written_bundle() {
    if std::env::var_os("MESHMIMIC_NPZ_PY").is_none() {
        return;
    }
    let (_t, dir, _) = written();
    let script = r#"
import sys, numpy as np
d = sys.argv[1]
s = np.load(d + '/scene.npz'); m = np.load(d + '/masks.npz')
h = np.load(d + '/human.npz'); g = np.load(d + '/ground_truth.npz')
assert s['depth'].dtype == np.float32 and s['depth'].shape == (4, 6, 8)
assert s['conf'].shape == (4, 6, 8)
assert s['cam_to_world'].dtype == np.float64 and s['cam_to_world'].shape == (4, 4, 4)
assert s['intrinsics'].dtype == np.float64 and s['intrinsics'][0, 0] == 5.0
assert m['person'].dtype == np.uint8 and m['person'].shape == (4, 6, 8)
assert h['vertices'].dtype == np.float32 and h['vertices'].shape == (4, 10, 3)
assert h['faces'].dtype == np.int32 and h['faces'].shape == (4, 3)
assert h['joints'].shape == (4, 22, 3) and h['keypoints_2d'].shape == (4, 22, 3)
assert h['transl'].shape == (4, 3) and h['vertex_part'].dtype == np.uint8
assert h['body_pose'].shape == (4, 21, 3)
assert g['scale'].dtype == np.float64 and g['scale'].shape == () and float(g['scale']) == 1.75
assert g['world_from_pi3'].dtype == np.float64 and g['scene_points'].shape == (7, 3)
"#;
    let st = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&dir)
        .status()
        .unwrap();
    assert!(st.success());
}

#[test]
fn slash_paths_are_the_normal_components_joined_by_slashes() {
    use super::slash_path;
    use std::path::Path;
    assert_eq!(slash_path(Path::new("clips/walk1")), "clips/walk1");
    assert_eq!(slash_path(Path::new("./clips/walk1/")), "clips/walk1");
    assert_eq!(
        slash_path(&Path::new("walk1").join("frames").join("000000.png")),
        "walk1/frames/000000.png"
    );
    assert_eq!(slash_path(Path::new("")), "");
}

#[test]
fn frame_ranges_read_as_text() {
    assert_eq!(super::frame_ranges(&[1, 2, 3, 7, 9, 10]), "1–3, 7, 9–10");
    assert_eq!(super::frame_ranges(&[]), "");
}
