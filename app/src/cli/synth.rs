//! `meshmimic synth`: synthetic clips with ground truth.

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::bundle::write_bundle;
use meshmimic_core::eval::ExportHuman;
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::synth::{
    self, SceneKind, SynthOptions, check_motion, preview::contact_sheet, terrain::Terrain,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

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

fn parse_size(s: &str) -> Result<[usize; 2], String> {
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

/// The terrain of a synthetic scene as a mesh: each box closed (12 triangles), and the
/// ground as one quad under the region the motion covers (± 4 m).
pub fn terrain_mesh(terrain: &Terrain, centre_xy: [f64; 2], half: f64) -> TriangleMesh {
    use nalgebra::Point3;
    let mut mesh = TriangleMesh::default();
    let [cx, cy] = centre_xy;
    mesh.vertices = vec![
        Point3::new(cx - half, cy - half, 0.0),
        Point3::new(cx + half, cy - half, 0.0),
        Point3::new(cx + half, cy + half, 0.0),
        Point3::new(cx - half, cy + half, 0.0),
    ];
    mesh.faces = vec![[0, 1, 2], [0, 2, 3]];
    for b in &terrain.boxes {
        let c = b.corners();
        // Corner i: bit0 = +x, bit1 = +y, bit2 = +z (box frame). Outward CCW faces.
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let base = mesh.vertices.len() as u32;
        mesh.vertices.extend_from_slice(&c);
        for q in quads {
            mesh.faces.push([base + q[0], base + q[1], base + q[2]]);
            mesh.faces.push([base + q[0], base + q[2], base + q[3]]);
        }
    }
    mesh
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
    bar.set_message(format!("{kind}: rendering"));
    let t0 = Instant::now();
    let s = synth::generate(kind, &options);
    let gen_ms = t0.elapsed().as_secs_f64() * 1e3;
    bar.set_message(format!("{kind}: writing {}", out.display()));
    let t1 = Instant::now();
    let frames = (!s.rgb.is_empty()).then_some(s.rgb.as_slice());
    write_bundle(out, &s.clip, frames).with_context(|| format!("writing the {kind} bundle"))?;
    // The exact truth as an export-style result folder, so `eval --result DIR/truth`
    // scores the metrics' zero and tests have a known-perfect prediction.
    let truth_dir = out.join("truth");
    std::fs::create_dir_all(&truth_dir)
        .with_context(|| format!("creating {}", truth_dir.display()))?;
    let pelvis: Vec<[f32; 3]> = s
        .motion
        .poses
        .iter()
        .map(|p| {
            let q = p.position[0];
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let human = ExportHuman {
        joint_names: s.clip.meta.joint_names.clone(),
        joints: s
            .motion
            .poses
            .iter()
            .flat_map(|p| {
                p.position
                    .iter()
                    .map(|q| [q.x as f32, q.y as f32, q.z as f32])
            })
            .collect(),
        vertices: s
            .motion
            .vertices
            .iter()
            .flat_map(|f| f.iter().map(|q| [q.x as f32, q.y as f32, q.z as f32]))
            .collect(),
        num_vertices: s.body.num_vertices(),
        faces: s.body.faces.clone(),
        scale: s.clip.ground_truth.as_ref().map_or(1.0, |g| g.scale),
        translations: pelvis,
    };
    human.write(&truth_dir.join("human.npz"))?;
    let p0 = &s.motion.poses[s.motion.poses.len() / 2].position[0];
    let mesh = terrain_mesh(&s.motion.terrain, [p0.x, p0.y], 14.0);
    std::fs::write(
        truth_dir.join("terrain.obj"),
        mesh.to_obj(&format!(
            "MeshMimic synthetic scene {kind}: true terrain, export frame (z up, metres)"
        )),
    )
    .with_context(|| format!("writing {}", truth_dir.join("terrain.obj").display()))?;
    let write_ms = t1.elapsed().as_secs_f64() * 1e3;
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
    let check = check_motion(&s.motion, &s.body);
    Ok(serde_json::json!({
        "scene": kind.name(),
        "out": out.display().to_string(),
        "frames": s.clip.meta.frames,
        "vertices": s.body.num_vertices(),
        "scale": s.clip.ground_truth.as_ref().map(|g| g.scale),
        "generate_ms": gen_ms,
        "write_ms": write_ms,
        "truth_foot_gap_max_m": check.foot_gap_max_m,
        "truth_hand_gap_max_m": check.hand_gap_max_m,
        "truth_penetration_max_m": check.penetration_max_m,
    }))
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
