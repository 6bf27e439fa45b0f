//! `meshmimic synth`: synthetic clips with ground truth.

use crate::synth::write_synth_clip;
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::synth::{SceneKind, SynthOptions, preview::contact_sheet};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Scene: walk1 jb1 jb2 cb1 cb2 sv1 sv2 jcd1, or `all` (then OUT is a parent folder).
    #[arg(long)]
    scene: String,
    /// Output bundle folder.
    #[arg(long)]
    out: PathBuf,
    /// Random seed of the front-end errors.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Depth and mask resolution, WxH.
    #[arg(long, default_value = "320x240", value_parser = parse_size)]
    depth_size: [usize; 2],
    /// RGB frame and keypoint resolution, WxH.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    image_size: [usize; 2],
    /// Skip the RGB frames (faster).
    #[arg(long)]
    no_frames: bool,
    /// Also write a contact sheet PNG (frames, depth, mask) to this path.
    #[arg(long)]
    sheet: Option<PathBuf>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

pub fn parse_size(s: &str) -> Result<[usize; 2], String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("expected WxH such as 320x240, found \"{s}\""))?;
    let w: usize = w.parse().map_err(|_| format!("bad width in \"{s}\""))?;
    let h: usize = h.parse().map_err(|_| format!("bad height in \"{s}\""))?;
    if w < 16 || h < 16 || w > 4096 || h > 4096 {
        return Err(format!("size {w}x{h} outside 16..=4096"));
    }
    Ok([w, h])
}

fn write_one(
    kind: SceneKind,
    out: &Path,
    a: &SynthArgs,
    bar: &ProgressBar,
) -> anyhow::Result<serde_json::Value> {
    let options = SynthOptions {
        seed: a.seed,
        depth_size: a.depth_size,
        image_size: a.image_size,
        frames: !a.no_frames,
    };
    let (s, summary) =
        write_synth_clip(kind, out, &options, &mut |m| bar.set_message(m.to_string()))?;
    if let Some(sheet) = &a.sheet {
        let sheet_path = if a.scene == "all" {
            sheet.join(format!("{kind}.png"))
        } else {
            sheet.clone()
        };
        if let Some(parent) = sheet_path.parent() {
            std::fs::create_dir_all(parent).ok();
        }
        contact_sheet(&s.clip, &s.rgb, 4)
            .save(&sheet_path)
            .with_context(|| format!("writing {}", sheet_path.display()))?;
    }
    Ok(summary)
}

pub fn run(a: &SynthArgs) -> anyhow::Result<()> {
    let kinds: Vec<SceneKind> = if a.scene == "all" {
        SceneKind::ALL.to_vec()
    } else {
        vec![a.scene.parse::<SceneKind>()?]
    };
    let bar = ProgressBar::new(kinds.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut summary = Vec::new();
    for kind in kinds {
        let out = if a.scene == "all" {
            a.out.join(kind.name())
        } else {
            a.out.clone()
        };
        let s = write_one(kind, &out, a, &bar)?;
        bar.inc(1);
        if !a.json {
            bar.println(format!(
                "{kind}: {} frames, {} vertices, α* = {:.3}, generated in {:.0} ms, written in {:.0} ms → {}",
                s["frames"], s["vertices"], s["scale"].as_f64().unwrap_or(f64::NAN), s["generate_ms"].as_f64().unwrap_or(0.0), s["write_ms"].as_f64().unwrap_or(0.0), out.display()
            ));
        }
        summary.push(s);
    }
    bar.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    Ok(())
}
