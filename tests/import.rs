//! `meshmimic import` end to end: a synthetic clip's frames and front-end arrays written in
//! the tools' own output layouts — π³'s `local_points`/`camera_poses`/`conf` with the batch
//! dimension, SAM2's palette PNGs at video resolution, SAM 3D Body's per-person npz with its
//! own camera (another focal length, the principal point at the image centre) and a decoy
//! person, an mp4 made with ffmpeg — imported, then run and scored against the clip's truth.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use std::path::Path;
use std::process::Command;

use meshmimic_core::bundle::{Clip, read_bundle};
use meshmimic_core::import::sam3d::{EXTRA_JOINTS, MHR70, derive_joints};
use meshmimic_core::npz::{Compression, NpzWriter};
use meshmimic_core::skeleton::{NUM_BODY_JOINTS, joint};

fn meshmimic(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_meshmimic"))
        .args(args)
        .output()
        .expect("run meshmimic");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("not JSON ({e}): {s}"))
}

fn have_ffmpeg() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// SAM 3D Body's camera in this test: 20 % longer focal length than the clip's, principal
/// point at the image centre.
const SAM_FOCAL_FACTOR: f64 = 1.2;
/// The person's SAM2 object id; a distractor is object 1.
const PERSON_ID: u8 = 2;
/// Frames where SAM 3D Body misses the person.
const MISSED: [usize; 3] = [10, 11, 12];

fn npy_bytes_i32(shape: &[usize], data: &[i32]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!(
        "{{'descr': '<i4', 'fortran_order': False, 'shape': ({},), }}",
        dims.join(", ")
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for v in data {
        out.extend(v.to_le_bytes());
    }
    out
}

fn write_palette_png(path: &Path, ids: &[u8], w: usize, h: usize) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    let mut palette = vec![0u8; 768];
    for i in 0..256 {
        palette[i * 3] = (i * 53 % 256) as u8;
        palette[i * 3 + 1] = (i * 97 % 256) as u8;
    }
    enc.set_palette(palette);
    enc.write_header().unwrap().write_image_data(ids).unwrap();
}

/// K at image resolution from the bundle's depth-resolution K (DESIGN.md: rows scaled).
fn image_k(clip: &Clip) -> [[f64; 3]; 3] {
    let k = clip.scene.intrinsics;
    let sx = clip.meta.image_size[0] as f64 / clip.meta.depth_size[0] as f64;
    let sy = clip.meta.image_size[1] as f64 / clip.meta.depth_size[1] as f64;
    [
        [k[0][0] * sx, 0.0, k[0][2] * sx],
        [0.0, k[1][1] * sy, k[1][2] * sy],
        [0.0, 0.0, 1.0],
    ]
}

/// π³'s output for the clip: camera-frame points from depth and K (invalid pixels at z = 0),
/// poses, confidence, world points; batch dimension 1.
fn write_pi3(clip: &Clip, path: &Path) {
    let [w, h] = clip.meta.depth_size;
    let t = clip.meta.frames;
    let k = clip.scene.intrinsics;
    let mut local = Vec::with_capacity(t * h * w * 3);
    let mut world = Vec::with_capacity(t * h * w * 3);
    for f in 0..t {
        let m = clip.scene.world_from_camera[f];
        for v in 0..h {
            for u in 0..w {
                let z = f64::from(clip.scene.depth[(f * h + v) * w + u]);
                let z = if z.is_finite() && z > 0.0 { z } else { 0.0 };
                let x = (u as f64 - k[0][2]) / k[0][0] * z;
                let y = (v as f64 - k[1][2]) / k[1][1] * z;
                local.extend([x as f32, y as f32, z as f32]);
                for row in &m[..3] {
                    let p = row[0] * x + row[1] * y + row[2] * z + row[3];
                    world.push(p as f32);
                }
            }
        }
    }
    let poses: Vec<f32> = clip
        .scene
        .world_from_camera
        .iter()
        .flat_map(|m| m.iter().flatten().map(|&x| x as f32))
        .collect();
    let conf = clip
        .scene
        .conf
        .clone()
        .unwrap_or_else(|| vec![1.0; t * h * w]);
    let mut z = NpzWriter::create(path).unwrap();
    z.write("points", &[1, t, h, w, 3], &world, Compression::Stored)
        .unwrap();
    z.write(
        "local_points",
        &[1, t, h, w, 3],
        &local,
        Compression::Stored,
    )
    .unwrap();
    z.write("conf", &[1, t, h, w, 1], &conf, Compression::Stored)
        .unwrap();
    z.write("camera_poses", &[1, t, 4, 4], &poses, Compression::Stored)
        .unwrap();
    z.finish().unwrap();
}

/// SAM2's masks at image resolution: the person (object 2, upsampled from the bundle's
/// depth-resolution mask) and a distractor rectangle (object 1) in the top-left corner.
fn write_masks(clip: &Clip, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let [dw, dh] = clip.meta.depth_size;
    let [iw, ih] = clip.meta.image_size;
    for f in 0..clip.meta.frames {
        let ids: Vec<u8> = (0..iw * ih)
            .map(|i| {
                let (u, v) = (i % iw, i / iw);
                let (x, y) = (u * dw / iw, v * dh / ih);
                if clip.masks.person[(f * dh + y) * dw + x] == 1 {
                    PERSON_ID
                } else if u < iw / 8 && v < ih / 8 {
                    1
                } else {
                    0
                }
            })
            .collect();
        write_palette_png(&dir.join(format!("{f:05}.png")), &ids, iw, ih);
    }
}

/// MHR70 keypoints (camera frame) from the bundle's 22 joints and its mesh that make the
/// importer's derivation give back the same hips, knees, ankles, shoulders, elbows, wrists,
/// neck and head; heel and toe tips 2 cm inside the sole's back and front ends.
fn mhr70_from_joints(j: &[[f64; 3]], verts: &[[f64; 3]], parts: &[u8]) -> Vec<[f64; 3]> {
    let mut kp = vec![j[joint::PELVIS]; MHR70];
    let at = |i: usize| nalgebra::Vector3::from(j[i]);
    for (k, ji) in [
        (9, joint::L_HIP),
        (10, joint::R_HIP),
        (11, joint::L_KNEE),
        (12, joint::R_KNEE),
        (13, joint::L_ANKLE),
        (14, joint::R_ANKLE),
        (5, joint::L_SHOULDER),
        (6, joint::R_SHOULDER),
        (7, joint::L_ELBOW),
        (8, joint::R_ELBOW),
        (62, joint::L_WRIST),
        (41, joint::R_WRIST),
        (69, joint::NECK),
    ] {
        kp[k] = j[ji];
    }
    let head = at(joint::HEAD);
    let side = (at(joint::L_SHOULDER) - at(joint::R_SHOULDER)).normalize() * 0.07;
    kp[3] = (head + side).into();
    kp[4] = (head - side).into();
    kp[0] = head.into();
    let up = (at(joint::NECK) - at(joint::PELVIS)).normalize();
    let across = (at(joint::L_HIP) - at(joint::R_HIP)).normalize() * 0.03;
    for (ankle, foot, toes, heel, label) in [
        (joint::L_ANKLE, joint::L_FOOT, [15, 16], 17, 1u8),
        (joint::R_ANKLE, joint::R_FOOT, [18, 19], 20, 2u8),
    ] {
        let ahead = at(foot) - at(ankle);
        let ahead = (ahead - up * ahead.dot(&up)).normalize();
        let sole: Vec<nalgebra::Vector3<f64>> = verts
            .iter()
            .zip(parts)
            .filter(|&(_, &p)| p == label)
            .map(|(v, _)| nalgebra::Vector3::from(*v))
            .collect();
        let by = |a: &&nalgebra::Vector3<f64>, b: &&nalgebra::Vector3<f64>| {
            a.dot(&ahead).total_cmp(&b.dot(&ahead))
        };
        let back = *sole.iter().min_by(by).unwrap();
        let front = *sole.iter().max_by(by).unwrap();
        kp[heel] = (back + up * 0.02 + ahead * 0.02).into();
        let toe = front + up * 0.02 - ahead * 0.02;
        kp[toes[0]] = (toe - across).into();
        kp[toes[1]] = (toe + across).into();
    }
    for (wrist, elbow, range) in [
        (joint::L_WRIST, joint::L_ELBOW, 42..62),
        (joint::R_WRIST, joint::R_ELBOW, 21..41),
    ] {
        let dir = (at(wrist) - at(elbow)).normalize();
        for (n, k) in range.enumerate() {
            kp[k] = (at(wrist) + dir * (0.02 + 0.004 * n as f64)).into();
        }
    }
    kp
}

/// SAM 3D Body's output folder: per frame the person (file 01) as SAM 3D Body would see it
/// with its own camera, a decoy (file 00) 2 m to the side, and faces.npy; the person is
/// missed in [`MISSED`].
fn write_sam3d(clip: &Clip, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let [iw, ih] = clip.meta.image_size;
    let ki = image_k(clip);
    let f_sam = ki[0][0] * SAM_FOCAL_FACTOR;
    let c_sam = [iw as f64 / 2.0, ih as f64 / 2.0];
    let v = clip.human.num_vertices;
    let nj = clip.meta.joint_names.len();
    let faces: Vec<i32> = clip
        .human
        .faces
        .iter()
        .flatten()
        .map(|&i| i as i32)
        .collect();
    std::fs::write(
        dir.join("faces.npy"),
        npy_bytes_i32(&[clip.human.faces.len(), 3], &faces),
    )
    .unwrap();
    for f in 0..clip.meta.frames {
        let verts: Vec<[f64; 3]> = clip.human.vertices[f * v * 3..(f + 1) * v * 3]
            .chunks_exact(3)
            .map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])])
            .collect();
        let joints: Vec<[f64; 3]> = clip.human.joints[f * nj * 3..(f + 1) * nj * 3]
            .chunks_exact(3)
            .map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])])
            .collect();
        // The importer's pelvis (derived from the keypoints): its pixel under the clip's
        // camera; SAM's camera places it at depth ×1.2.
        let kp = mhr70_from_joints(&joints, &verts, clip.human.vertex_part.as_ref().unwrap());
        let pel = derive_joints(&kp)[joint::PELVIS];
        let u0 = ki[0][0] * pel[0] / pel[2] + ki[0][2];
        let v0 = ki[1][1] * pel[1] / pel[2] + ki[1][2];
        let z = pel[2] * SAM_FOCAL_FACTOR;
        let cam_t = [z * (u0 - c_sam[0]) / f_sam, z * (v0 - c_sam[1]) / f_sam, z];
        for (person, offset) in [(1usize, 0.0), (0, 2.0)] {
            if person == 1 && MISSED.contains(&f) {
                continue;
            }
            let t = [cam_t[0] + offset, cam_t[1], cam_t[2]];
            let rel = |p: [f64; 3]| [p[0] - pel[0], p[1] - pel[1], p[2] - pel[2]];
            let project = |p: [f64; 3]| {
                let c = [p[0] + t[0], p[1] + t[1], p[2] + t[2]];
                [
                    f_sam * c[0] / c[2] + c_sam[0],
                    f_sam * c[1] / c[2] + c_sam[1],
                ]
            };
            let pv: Vec<f32> = verts
                .iter()
                .flat_map(|p| rel(*p))
                .map(|x| x as f32)
                .collect();
            let k3: Vec<f32> = kp.iter().flat_map(|p| rel(*p)).map(|x| x as f32).collect();
            let k2: Vec<f32> = kp
                .iter()
                .flat_map(|p| project(rel(*p)))
                .map(|x| x as f32)
                .collect();
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for p in &verts {
                let uv = project(rel(*p));
                for a in 0..2 {
                    lo[a] = lo[a].min(uv[a]);
                    hi[a] = hi[a].max(uv[a]);
                }
            }
            let bbox = [lo[0] as f32, lo[1] as f32, hi[0] as f32, hi[1] as f32];
            let mut z = NpzWriter::create(dir.join(format!("{f:06}_{person:02}.npz"))).unwrap();
            z.write("bbox", &[4], &bbox, Compression::Stored).unwrap();
            z.write("focal_length", &[], &[f_sam as f32], Compression::Stored)
                .unwrap();
            z.write("pred_keypoints_3d", &[MHR70, 3], &k3, Compression::Stored)
                .unwrap();
            z.write("pred_keypoints_2d", &[MHR70, 2], &k2, Compression::Stored)
                .unwrap();
            z.write("pred_vertices", &[v, 3], &pv, Compression::Stored)
                .unwrap();
            let t32 = t.map(|x| x as f32);
            z.write("pred_cam_t", &[3], &t32, Compression::Stored)
                .unwrap();
            z.write(
                "pred_joint_coords",
                &[127, 3],
                &vec![0.0f32; 127 * 3],
                Compression::Stored,
            )
            .unwrap();
            z.finish().unwrap();
        }
    }
}

/// The clip's truth, with the imported clip's extra joints (toes, heels, nose: not scored,
/// the metrics take the 22 body joints) copied from the nearest body joint.
fn write_truth_for_imported(truth: &Clip, dir: &Path) {
    let gt = truth.ground_truth.as_ref().unwrap();
    let t = truth.meta.frames;
    let extra_from = [
        joint::L_FOOT,
        joint::L_FOOT,
        joint::L_ANKLE,
        joint::R_FOOT,
        joint::R_FOOT,
        joint::R_ANKLE,
        joint::HEAD,
    ];
    assert_eq!(extra_from.len(), EXTRA_JOINTS.len());
    let nj = NUM_BODY_JOINTS + EXTRA_JOINTS.len();
    let mut joints = Vec::with_capacity(t * nj * 3);
    for f in 0..t {
        let body = &gt.joints_world[f * NUM_BODY_JOINTS * 3..(f + 1) * NUM_BODY_JOINTS * 3];
        joints.extend_from_slice(body);
        for &j in &extra_from {
            joints.extend_from_slice(&body[j * 3..j * 3 + 3]);
        }
    }
    let pts: Vec<f32> = gt.scene_points.iter().flatten().copied().collect();
    let m: Vec<f64> = gt.world_from_pi3.iter().flatten().copied().collect();
    let mut z = NpzWriter::create(dir.join("ground_truth.npz")).unwrap();
    z.write("joints_world", &[t, nj, 3], &joints, Compression::Stored)
        .unwrap();
    z.write(
        "scene_points",
        &[gt.scene_points.len(), 3],
        &pts,
        Compression::Stored,
    )
    .unwrap();
    z.write_scalar("scale", gt.scale).unwrap();
    z.write("world_from_pi3", &[4, 4], &m, Compression::Stored)
        .unwrap();
    z.finish().unwrap();
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from((x - y).abs()))
        .fold(0.0, f64::max)
}

fn run_and_eval(clip: &Path, out: &Path) -> serde_json::Value {
    let (ok, _, err) = meshmimic(&[
        "run",
        clip.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "run {}: {err}", clip.display());
    let (ok, stdout, err) = meshmimic(&[
        "eval",
        clip.to_str().unwrap(),
        "--result",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "eval: {err}");
    json(&stdout)
}

#[test]
fn the_tools_own_layouts_import_and_come_back_with_the_truths_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let synth = tmp.path().join("synth");
    let (ok, _, err) = meshmimic(&[
        "synth",
        "--scene",
        "jb1",
        "--out",
        synth.to_str().unwrap(),
        "--seed",
        "5",
        "--depth-size",
        "96x72",
        "--image-size",
        "192x144",
    ]);
    assert!(ok, "synth: {err}");
    let clip = read_bundle(&synth).unwrap();
    let t = clip.meta.frames;

    // The front end's files, in the tools' layouts.
    let front = tmp.path().join("front");
    std::fs::create_dir_all(&front).unwrap();
    write_pi3(&clip, &front.join("pi3.npz"));
    write_masks(&clip, &front.join("masks"));
    write_sam3d(&clip, &front.join("sam3d"));
    let video = if have_ffmpeg() {
        let mp4 = front.join("video.mp4");
        let st = Command::new("ffmpeg")
            .args(["-v", "error", "-framerate", "30", "-i"])
            .arg(synth.join("frames/%06d.png"))
            .args(["-c:v", "libx264", "-qp", "0", "-pix_fmt", "yuv444p"])
            .arg(&mp4)
            .status()
            .unwrap();
        assert!(st.success(), "ffmpeg could not encode the test video");
        mp4
    } else {
        println!("skipped the mp4: ffmpeg is absent; importing the frame folder instead");
        synth.join("frames")
    };

    let imported = tmp.path().join("imported");
    let front_s = |p: &str| front.join(p).to_str().unwrap().to_string();
    let args = [
        "import",
        "--video",
        video.to_str().unwrap(),
        "--fps",
        "30",
        "--pi3",
        &front_s("pi3.npz"),
        "--masks",
        &front_s("masks"),
        "--sam3d",
        &front_s("sam3d"),
        "--out",
        imported.to_str().unwrap(),
        "--json",
    ];
    let (ok, out, err) = meshmimic(&args);
    assert!(ok, "import: {err}");
    let report = json(&out);
    assert_eq!(report["frames"].as_u64(), Some(t as u64));
    assert_eq!(
        report["person_object"].as_u64(),
        Some(u64::from(PERSON_ID)),
        "{report}"
    );
    assert_eq!(
        report["frames_without_person"],
        serde_json::json!(MISSED.to_vec()),
        "{report}"
    );
    assert!(err.contains("10–12"), "the missed frames are named: {err}");
    let f_ratio =
        report["focal_sam3d_px"].as_f64().unwrap() / report["focal_pi3_px"].as_f64().unwrap();
    assert!((f_ratio - SAM_FOCAL_FACTOR).abs() < 1e-3, "{report}");

    // What came back equals what went in.
    let got = read_bundle(&imported).unwrap();
    assert_eq!(got.meta.frames, t);
    assert_eq!(got.meta.depth_size, clip.meta.depth_size);
    assert_eq!(got.meta.image_size, clip.meta.image_size);
    assert!(got.frames.is_some());
    for r in 0..3 {
        for c in 0..3 {
            let (a, b) = (got.scene.intrinsics[r][c], clip.scene.intrinsics[r][c]);
            assert!(
                (a - b).abs() < 1e-3 * b.abs().max(1.0),
                "K[{r}][{c}] {a} vs {b}"
            );
        }
    }
    assert_eq!(
        got.masks.person, clip.masks.person,
        "the person's mask, exactly"
    );
    for (f, (a, b)) in got
        .scene
        .world_from_camera
        .iter()
        .zip(&clip.scene.world_from_camera)
        .enumerate()
    {
        for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
            assert!((x - y).abs() < 1e-6, "pose of frame {f}");
        }
    }
    let valid = |d: f32| d.is_finite() && d > 0.0;
    for (a, b) in got.scene.depth.iter().zip(&clip.scene.depth) {
        assert_eq!(valid(*a), valid(*b));
        if valid(*b) {
            assert_eq!(a, b);
        }
    }
    // The body: SAM 3D Body's camera undone (depth × f_π/f_S along the pelvis ray).
    let v = clip.human.num_vertices;
    assert_eq!(got.human.num_vertices, v);
    let detected: Vec<usize> = (0..t).filter(|f| !MISSED.contains(f)).collect();
    let mut worst = 0.0f64;
    for &f in &detected {
        worst = worst.max(max_abs_diff(
            &got.human.vertices[f * v * 3..(f + 1) * v * 3],
            &clip.human.vertices[f * v * 3..(f + 1) * v * 3],
        ));
    }
    assert!(
        worst < 2e-3,
        "vertices within 2 mm where detected, worst {worst} m"
    );
    let nj_in = clip.meta.joint_names.len();
    let nj_out = got.meta.joint_names.len();
    for &f in &detected {
        for j in [
            joint::L_KNEE,
            joint::R_ANKLE,
            joint::L_WRIST,
            joint::NECK,
            joint::HEAD,
        ] {
            let a = &got.human.joints[(f * nj_out + j) * 3..(f * nj_out + j) * 3 + 3];
            let b = &clip.human.joints[(f * nj_in + j) * 3..(f * nj_in + j) * 3 + 3];
            assert!(max_abs_diff(a, b) < 2e-3, "joint {j} of frame {f}");
        }
    }
    // Missed frames are between their neighbours.
    for &f in &MISSED {
        let d = max_abs_diff(
            &got.human.vertices[f * v * 3..(f + 1) * v * 3],
            &clip.human.vertices[f * v * 3..(f + 1) * v * 3],
        );
        assert!(d < 0.15, "interpolated frame {f} is {d} m off");
        let k = &got.human.keypoints_2d[f * got.meta.keypoint_joints.len() * 3..];
        assert_eq!(
            k[2], 0.0,
            "an interpolated frame's keypoints have confidence 0"
        );
    }
    let parts = got.human.vertex_part.as_ref().unwrap();
    assert!(
        parts.contains(&1) && parts.contains(&2),
        "feet contact parts"
    );

    // The whole pipeline on the imported clip scores like the original clip.
    write_truth_for_imported(&clip, &imported);
    let m_imported = run_and_eval(&imported, &tmp.path().join("run_imported"));
    let m_synth = run_and_eval(&synth, &tmp.path().join("run_synth"));
    for f in [
        "motion.csv",
        "motion.npz",
        "scene.xml",
        "human.npz",
        "report.json",
    ] {
        assert!(tmp.path().join("run_imported").join(f).is_file(), "{f}");
    }
    let get = |m: &serde_json::Value, k: &str| {
        m.get(k)
            .or_else(|| m.get("metrics").and_then(|x| x.get(k)))
            .and_then(serde_json::Value::as_f64)
            .unwrap_or_else(|| panic!("no {k} in {m}"))
    };
    println!("imported: {m_imported}\nsynthetic: {m_synth}");
    let w = (get(&m_imported, "w_mpjpe_mm"), get(&m_synth, "w_mpjpe_mm"));
    let wa = (
        get(&m_imported, "wa_mpjpe_mm"),
        get(&m_synth, "wa_mpjpe_mm"),
    );
    let ch = (get(&m_imported, "chamfer_m"), get(&m_synth, "chamfer_m"));
    // The imported clip meets the fidelity goals as the original does (its 2D keypoints
    // are SAM 3D Body's 20 rather than the synthetic detector's 22, its pelvis, spine and
    // collars derived: measured 45 vs 20 mm W-MPJPE, 24 vs 10 mm WA-MPJPE, α −1.6 % vs
    // +0.6 %).
    assert!(w.0 < 150.0, "W-MPJPE {} (original {})", w.0, w.1);
    assert!(wa.0 < 40.0, "WA-MPJPE {} (original {})", wa.0, wa.1);
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("run_imported/report.json")).unwrap(),
    )
    .unwrap();
    let alpha = report["scale"].as_f64().unwrap();
    let truth = clip.ground_truth.as_ref().unwrap().scale;
    assert!(
        (alpha / truth - 1.0).abs() < 0.03,
        "α {alpha} vs truth {truth}"
    );
    assert!((ch.0 - ch.1).abs() < 0.01, "Chamfer {} vs {}", ch.0, ch.1);
}

#[test]
fn bad_front_end_outputs_fail_with_specific_errors_and_leave_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let synth = tmp.path().join("synth");
    let (ok, _, err) = meshmimic(&[
        "synth",
        "--scene",
        "walk1",
        "--out",
        synth.to_str().unwrap(),
        "--seed",
        "2",
        "--depth-size",
        "64x48",
        "--image-size",
        "64x48",
    ]);
    assert!(ok, "synth: {err}");
    let clip = read_bundle(&synth).unwrap();
    let front = tmp.path().join("front");
    std::fs::create_dir_all(&front).unwrap();
    write_pi3(&clip, &front.join("pi3.npz"));
    write_masks(&clip, &front.join("masks"));
    write_sam3d(&clip, &front.join("sam3d"));
    let out = tmp.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let run = |video: &Path, pi3: &Path, sam3d: &Path| {
        meshmimic(&[
            "import",
            "--video",
            &s(video),
            "--pi3",
            &s(pi3),
            "--masks",
            &s(&front.join("masks")),
            "--sam3d",
            &s(sam3d),
            "--out",
            &s(&out),
        ])
    };
    // Fewer frames in the folder than π³ has.
    let few = tmp.path().join("few");
    std::fs::create_dir_all(&few).unwrap();
    for i in 0..5 {
        std::fs::copy(
            synth.join(format!("frames/{i:06}.png")),
            few.join(format!("{i:06}.png")),
        )
        .unwrap();
    }
    let (ok, _, err) = run(&few, &front.join("pi3.npz"), &front.join("sam3d"));
    assert!(!ok);
    assert!(
        err.contains("frame counts disagree") && err.contains("5 frames"),
        "{err}"
    );
    assert!(!out.exists(), "nothing half-written");
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains("import-"))
        .collect();
    assert!(leftovers.is_empty(), "the temporary folder is removed");
    // A SAM 3D Body file without pred_cam_t.
    let bad = tmp.path().join("sam3d_bad");
    std::fs::create_dir_all(&bad).unwrap();
    for e in std::fs::read_dir(front.join("sam3d")).unwrap().flatten() {
        std::fs::copy(e.path(), bad.join(e.file_name())).unwrap();
    }
    let mut z = NpzWriter::create(bad.join("000003_01.npz")).unwrap();
    z.write("bbox", &[4], &[0.0f32; 4], Compression::Stored)
        .unwrap();
    z.finish().unwrap();
    let (ok, _, err) = run(&synth.join("frames"), &front.join("pi3.npz"), &bad);
    assert!(!ok);
    assert!(
        err.contains("000003_01.npz") && err.contains("pred_vertices"),
        "{err}"
    );
    // No π³ file.
    let (ok, _, err) = run(
        &synth.join("frames"),
        &tmp.path().join("nope.npz"),
        &front.join("sam3d"),
    );
    assert!(!ok);
    assert!(
        err.contains("π³ output") && err.contains("nope.npz"),
        "{err}"
    );
    // An undecodable video.
    let junk = tmp.path().join("junk.mp4");
    std::fs::write(&junk, b"not a video").unwrap();
    if have_ffmpeg() {
        let (ok, _, err) = run(&junk, &front.join("pi3.npz"), &front.join("sam3d"));
        assert!(!ok);
        assert!(err.contains("ffmpeg") || err.contains("ffprobe"), "{err}");
    }
    assert!(!out.exists());
    // And the good inputs import.
    let (ok, _, err) = run(
        &synth.join("frames"),
        &front.join("pi3.npz"),
        &front.join("sam3d"),
    );
    assert!(ok, "{err}");
    // A second import into the finished folder is refused.
    let (ok, _, err) = run(
        &synth.join("frames"),
        &front.join("pi3.npz"),
        &front.join("sam3d"),
    );
    assert!(!ok && err.contains("already exists"), "{err}");
}

/// The front-end runner (`frontend/`, Python) with the models' inference replaced by arrays
/// of their documented layouts: everything after inference is its real code, and its output
/// is imported by this binary (`MESHMIMIC_FRONTEND_PY=1`, set by `.ci/run` when NumPy and
/// Pillow are installed).
#[test]
fn frontend_runner_writes_what_import_reads() {
    if std::env::var_os("MESHMIMIC_FRONTEND_PY").is_none() {
        println!("skipped: set MESHMIMIC_FRONTEND_PY=1 (needs python3 with numpy and Pillow)");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new("python3")
        .args(["-m", "unittest", "discover", "-s", "frontend/tests", "-v"])
        .current_dir(&root)
        .env("MESHMIMIC_BIN", env!("CARGO_BIN_EXE_meshmimic"))
        .output()
        .expect("run python3");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "frontend tests failed:\n{err}");
    assert!(
        err.contains("test_meshmimic_imports_fake_output")
            && !err.contains("skipped 'MESHMIMIC_BIN"),
        "the import test ran:\n{err}"
    );
}
