//! Clips from real motion capture (`synth --motion`) and the fidelity benchmark
//! (`bench fidelity --quick`), end to end through the `meshmimic` binary. The motion files
//! stay in `../shared/reference/motions` (or `$MESHMIMIC_REFERENCE/motions`); without
//! them these tests say so and pass.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "support/cli.rs"]
mod cli;
use cli::meshmimic;

fn motions() -> Option<PathBuf> {
    let r = std::env::var_os("MESHMIMIC_REFERENCE")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference"));
    let m = r.join("motions");
    if m.is_dir() {
        Some(m)
    } else {
        println!("skipped: no reference motions at {}", m.display());
        None
    }
}

/// `synth --motion FILE` at 96×72 without frames; its `--json` summary.
fn synth_motion(file: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "synth",
        "--motion",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--depth-size",
        "96x72",
        "--image-size",
        "96x72",
        "--no-frames",
        "--json",
    ];
    args.extend_from_slice(extra);
    let (ok, stdout, stderr) = meshmimic(&args);
    assert!(ok, "synth --motion {} failed: {stderr}", file.display());
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"))
}

/// Every kind of motion file becomes a valid bundle whose true motion rests on its terrain.
#[test]
fn every_kind_of_motion_becomes_a_clip_on_its_terrain() {
    let Some(m) = motions() else { return };
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[&str], usize); 5] = [
        // (file, extra arguments, boxes expected at least)
        (
            "holosoma_climb/mocap_climb_seq_0/mocap_climb_seq_0_joint_positions_f900-3700.npy",
            &["--start", "12", "--frames", "90"],
            3,
        ),
        (
            "bandai_namco_1/dataset-1_walk_normal_001.bvh",
            &["--frames", "60"],
            0,
        ),
        ("cmu_iclone/003_01.bvh", &["--frames", "60"], 0),
        (
            "asap_video_smpl/g1_23dof/video_jump_forward_level3_filter_amass.npz",
            &[],
            0,
        ),
        (
            "g1_moves/B_HandsUp/B_HandsUp.csv",
            &["--source-fps", "60", "--frames", "60"],
            0,
        ),
    ];
    for (i, (file, extra, boxes)) in cases.iter().enumerate() {
        let out = dir.path().join(format!("clip{i}"));
        let s = synth_motion(&m.join(file), &out, extra);
        println!("{file}: {}", s["staging"]);
        let st = &s["staging"];
        assert!(
            st["boxes"].as_u64().unwrap() as usize >= *boxes,
            "{file}: {st}"
        );
        // A person: 1.4–2.1 m tall, feet on the ground on some frames.
        let h = st["body_height_m"].as_f64().unwrap();
        assert!((1.4..2.1).contains(&h), "{file}: body {h} m");
        let contacts = st["contact_frames"].as_array().unwrap();
        assert!(
            contacts[0].as_u64().unwrap() + contacts[1].as_u64().unwrap() > 0,
            "{file}: no foot contact"
        );
        // The true motion's contacts rest on the terrain it was staged on.
        assert!(
            s["truth_foot_gap_max_m"].as_f64().unwrap() < 0.04,
            "{file}: {s}"
        );
        if i == 0 {
            // holosoma seq_0 ships three boxes, tops at 0.95, 0.47 and 0.18 m.
            let mut tops: Vec<f64> = st["box_tops_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            tops.sort_by(f64::total_cmp);
            for (got, want) in tops.iter().zip([0.18, 0.47, 0.95]) {
                assert!((got - want).abs() < 0.01, "{tops:?}");
            }
        }
        let (ok, _, err) = meshmimic(&["inspect", out.to_str().unwrap()]);
        assert!(ok, "{file}: inspect: {err}");
    }
}

/// `--noise none` is a perfect front end: α = 1, and the naive input is the truth itself.
#[test]
fn noise_none_is_a_perfect_front_end() {
    let Some(m) = motions() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("clean");
    let file = m.join("asap_video_smpl/g1_23dof/video_walk_level1_filter_amass.npz");
    let s = synth_motion(&file, &out, &["--noise", "none", "--frames", "40"]);
    assert_eq!(s["scale"].as_f64().unwrap(), 1.0);
    let (ok, stdout, err) = meshmimic(&["eval", out.to_str().unwrap(), "--naive", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    // The naive input is the true body placed with the true cameras at scale 1.
    assert!(v["metrics"]["w_mpjpe_mm"].as_f64().unwrap() < 1.0, "{v}");
}

/// Bad input names the file and what was wrong.
#[test]
fn bad_motion_files_give_specific_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("cut.bvh");
    std::fs::write(
        &bvh,
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 10 0\n }\n}\nMOTION\nFrames: 3\nFrame Time: 0.0333\n0 0 0 0 0 0\n0 0 0\n",
    )
    .unwrap();
    let out = dir.path().join("x");
    let (ok, _, err) = meshmimic(&[
        "synth",
        "--motion",
        bvh.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("cut.bvh"), "{err}");
    let txt = dir.path().join("motion.txt");
    std::fs::write(&txt, "1 2 3").unwrap();
    let (ok, _, err) = meshmimic(&[
        "synth",
        "--motion",
        txt.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("motion.txt"), "{err}");
}

/// The quick benchmark: two clips of 100 frames through the whole pipeline, a complete
/// table with finite figures.
#[test]
fn quick_fidelity_benchmark_writes_a_complete_table() {
    let Some(m) = motions() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let reference = m.parent().unwrap();
    let (ok, stdout, err) = meshmimic(&[
        "bench",
        "fidelity",
        "--quick",
        "--out",
        out.to_str().unwrap(),
        "--reference",
        reference.to_str().unwrap(),
        "--depth-size",
        "128x96",
        "--image-size",
        "256x192",
    ]);
    assert!(ok, "bench failed: {err}");
    println!("{stdout}");
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        for key in [
            "w_mpjpe_mm",
            "wa_mpjpe_mm",
            "alpha_error_pct",
            "human_penetration_max_m",
            "human_penetration_true_max_m",
            "robot_penetration_max_m",
            "human_skate_m_per_frame",
            "robot_skate_m_per_frame",
            "robot_feet_stance_mean_m",
            "robot_feet_stance_max_m",
            "robot_feet_true_stance_mean_m",
            "joint_limit_frames_pct",
            "wall_ms",
        ] {
            let v = r[key].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite(), "{}: {key} = {}", r["clip"], r[key]);
        }
        assert!(r["chamfer_m"].as_f64().is_some_and(f64::is_finite), "{r}");
        assert_eq!(r["frames"].as_u64(), Some(100), "{r}");
        // The scale holds under the calibrated errors (a 1-px mask shift once let the
        // alignment slide to α → 0 on the holosoma climbs: −98 % on climb0's 300 frames).
        let alpha = r["alpha_error_pct"].as_f64().unwrap();
        assert!(alpha.abs() <= 5.0, "{}: α error {alpha} %", r["clip"]);
    }
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| climb0") || l.starts_with("| asap_jump"))
            .count(),
        2,
        "{md}"
    );
}

/// `tools/robot_terrain.py` (the official G1 in MuJoCo against an export's terrain) on its
/// own synthetic exports: standing gives no penetration, 5 cm lower gives 5 cm. Needs
/// python3 with mujoco (`MESHMIMIC_MUJOCO=1`) and the official model in the reference.
#[test]
fn robot_terrain_tool_measures_a_known_penetration() {
    if std::env::var_os("MESHMIMIC_MUJOCO").is_none() || motions().is_none() {
        println!("skipped: MESHMIMIC_MUJOCO is not set or the reference data is absent");
        return;
    }
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/test_robot_terrain.py");
    let out = Command::new("python3")
        .arg(&tool)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
