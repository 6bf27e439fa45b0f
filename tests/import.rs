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
use meshmimic_core::import::sam3d::EXTRA_JOINTS;
use meshmimic_core::npz::{Compression, NpzWriter};
use meshmimic_core::skeleton::{NUM_BODY_JOINTS, joint};

#[path = "support/frontend.rs"]
mod frontend;
use frontend::{MISSED, PERSON_ID, SAM_FOCAL_FACTOR, write_masks, write_pi3, write_sam3d};

#[path = "support/cli.rs"]
mod cli;
use cli::{json, meshmimic};

fn have_ffmpeg() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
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

/// `meshmimic synth --scene SCENE` into `dir` (with frames), read back.
fn synth_clip(scene: &str, dir: &Path, seed: u64, depth: &str, image: &str) -> Clip {
    cli::synth_scene(scene, dir, seed, depth, image, true);
    read_bundle(dir).unwrap()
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
    let clip = synth_clip("jb1", &synth, 5, "96x72", "192x144");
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
    let clip = synth_clip("walk1", &synth, 2, "64x48", "64x48");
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
