//! `meshmimic eval` and `meshmimic inspect`.

use anyhow::Context;
use clap::Args;
use meshmimic_core::bundle::read_bundle_with_warnings;
use meshmimic_core::eval::{
    CROP_STRIDE, check_result_dir, evaluate, evaluate_inputs, naive_prediction, read_result,
};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The clip bundle (must hold ground_truth.npz).
    clip: PathBuf,
    /// The result (export) folder to score: its human.npz and terrain.obj.
    #[arg(long, conflicts_with = "naive", required_unless_present = "naive")]
    result: Option<PathBuf>,
    /// Score the unoptimised input instead (π³ cameras at π³ scale, raw back-projected scene).
    #[arg(long)]
    naive: bool,
    /// Write the metrics JSON here (default: RESULT/metrics.json; nothing for --naive).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print JSON only.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &EvalArgs) -> anyhow::Result<()> {
    let metrics = match &a.result {
        // A result needs only the cameras, every 5th depth map and mask, and the truth
        // (a 300-frame 512×384 clip: 60 of its 540 MB).
        Some(dir) => {
            check_result_dir(dir)?;
            let (inputs, pred) = rayon::join(
                || meshmimic_core::bundle::read_scoring_inputs(&a.clip, CROP_STRIDE),
                || read_result(dir),
            );
            evaluate_inputs(&a.clip, &inputs?, &pred?)?
        }
        // The naive input is made from the whole bundle.
        None => {
            let clip = meshmimic_core::bundle::read_bundle(&a.clip)?;
            evaluate(&a.clip, &clip, &naive_prediction(&clip, 2))?
        }
    };
    let json = serde_json::json!({
        "clip": a.clip.display().to_string(),
        "result": a.result.as_ref().map(|p| p.display().to_string()),
        "naive": a.naive,
        "metrics": metrics,
    });
    let text = serde_json::to_string_pretty(&json)?;
    let out = a
        .out
        .clone()
        .or_else(|| a.result.as_ref().map(|r| r.join("metrics.json")));
    if let Some(out) = &out {
        std::fs::write(out, &text).with_context(|| format!("writing {}", out.display()))?;
    }
    if a.json {
        println!("{text}");
    } else {
        println!(
            "{}: W-MPJPE {:.1} mm, WA-MPJPE {:.1} mm, Chamfer {}",
            if a.naive { "naive input" } else { "result" },
            metrics.w_mpjpe_mm,
            metrics.wa_mpjpe_mm,
            metrics
                .chamfer_m
                .map_or("n/a".to_string(), |c| format!("{c:.3} m"))
        );
    }
    Ok(())
}

pub fn inspect(dir: &Path, json: bool) -> anyhow::Result<()> {
    let (clip, warnings) = read_bundle_with_warnings(dir)?;
    let m = &clip.meta;
    let v = serde_json::json!({
        "name": m.name,
        "frames": m.frames,
        "fps": m.fps,
        "depth_size": m.depth_size,
        "image_size": m.image_size,
        "joints": m.joint_names.len(),
        "keypoints": m.keypoint_joints.len(),
        "vertices": clip.human.num_vertices,
        "faces": clip.human.faces.len(),
        "has_conf": clip.scene.conf.is_some(),
        "has_vertex_part": clip.human.vertex_part.is_some(),
        "has_ground_truth": clip.ground_truth.is_some(),
        "has_frames": clip.frames.is_some(),
        "warnings": warnings,
    });
    if json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "{}: {} frames at {} fps, depth {}x{}, {} joints, {} vertices, ground truth: {}, frames: {}",
            m.name,
            m.frames,
            m.fps,
            m.depth_size[0],
            m.depth_size[1],
            m.joint_names.len(),
            clip.human.num_vertices,
            clip.ground_truth.is_some(),
            clip.frames.is_some()
        );
        for w in &warnings {
            println!("warning: {w}");
        }
    }
    Ok(())
}
