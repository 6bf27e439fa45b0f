//! `meshmimic scene`: the scene stage alone — primitives, export frame, TSDFs, terrain files.

use anyhow::Context;
use clap::Args;
use meshmimic_core::bundle::read_bundle;
use meshmimic_core::eval::terrain_chamfer_vs_truth;
use meshmimic_core::scene::SurfaceKind;
use meshmimic_core::scene::export::{
    DEFAULT_SLAB_THICKNESS_M, convex_pieces, scene_xml_terrain_only, terrain_mesh, write_obj,
    write_stl,
};
use meshmimic_core::scene::preview::{overlay_on_frame, side_by_side, top_down};
use meshmimic_core::scene::stage::{SceneSettings, run_scene_stage, top_heights};
use nalgebra::{Matrix3, Matrix4, Vector3};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SceneArgs {
    /// The clip bundle.
    clip: PathBuf,
    /// Output folder (terrain.obj, terrain.stl, terrain.xml, primitives.json, scene_report.json).
    #[arg(long)]
    out: PathBuf,
    /// Metric scale α of the π³ units: a number, or `truth` to take the clip's ground
    /// truth (for evaluating the stage alone). Default 1 (π³ units).
    #[arg(long, default_value = "1")]
    scale: String,
    /// Settings file (TOML, the `SceneSettings` fields; missing fields take defaults).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Also write a picture: polygons over the middle frame and a top-down map.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &SceneArgs) -> anyhow::Result<()> {
    let clip = read_bundle(&a.clip)?;
    let settings: SceneSettings = match &a.settings {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml_from_str(&text).with_context(|| format!("settings file {}", p.display()))?
        }
        None => SceneSettings::default(),
    };
    let alpha = match a.scale.as_str() {
        "truth" => clip.ground_truth.as_ref().map(|g| g.scale).ok_or_else(|| {
            anyhow::anyhow!(
                "--scale truth: the clip has no ground_truth.npz: {}",
                a.clip.display()
            )
        })?,
        s => {
            let v: f64 = s.parse().map_err(|_| {
                anyhow::anyhow!("--scale: expected a number or `truth`, found \"{s}\"")
            })?;
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "--scale must be positive, found {v}"
            );
            v
        }
    };
    let stage = run_scene_stage(&clip, &settings);
    let frame = stage.frame.with_scale(alpha);
    let set = frame.primitives(&stage.fit.primitives);
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mesh = terrain_mesh(&set);
    write_obj(
        &a.out.join("terrain.obj"),
        &mesh,
        &format!(
            "MeshMimic terrain of {}: export frame, z up, scale α = {alpha}",
            clip.meta.name
        ),
    )?;
    write_stl(&a.out.join("terrain.stl"), &mesh)?;
    let pieces = convex_pieces(&set, DEFAULT_SLAB_THICKNESS_M);
    std::fs::write(a.out.join("terrain.xml"), scene_xml_terrain_only(&pieces))
        .context("writing terrain.xml")?;
    std::fs::write(
        a.out.join("primitives.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "frame": frame, "primitives": set }))?,
    )
    .context("writing primitives.json")?;

    let count = |k: SurfaceKind| set.polygons.iter().filter(|p| p.kind == k).count();
    let metrics = clip.ground_truth.as_ref().map(|gt| {
        // Chamfer of the terrain against the truth scan, placed with the truth's rigid
        // transform at the chosen scale (the protocol's rigid alignment, then ICP).
        let w = Matrix4::from_fn(|r, c| gt.world_from_pi3[r][c]);
        let cd = terrain_chamfer_vs_truth(&clip, gt, &stage.fit.primitives.to_mesh(), alpha).ok();
        let up_true = (w.fixed_view::<3, 3>(0, 0).transpose() * Vector3::z()).normalize();
        serde_json::json!({
            "true_scale": gt.scale,
            "up_error_deg": stage.fit.up.dot(&up_true).clamp(-1.0, 1.0).acos().to_degrees(),
            "chamfer_m": cd.as_ref().map(|c| c.chamfer_m),
            "accuracy_m": cd.as_ref().map(|c| c.accuracy_m),
            "completeness_m": cd.as_ref().map(|c| c.completeness_m),
        })
    });
    // π³ units: the corner of voxel (0, 0, 0) of the points' TSDF.
    let tsdf_origin = {
        let o = stage.tsdf_points.origin();
        [o.x, o.y, o.z]
    };
    let report = serde_json::json!({
        "clip": clip.meta.name,
        "scale": alpha,
        "units": if a.scale == "1" { "pi3" } else { "m" },
        "points": stage.cloud.points.len(),
        "voxel": stage.cloud.voxel * alpha,
        "regions": stage.fit.regions.len(),
        "polygons": set.polygons.len(),
        "ground": count(SurfaceKind::Ground),
        "tops": count(SurfaceKind::Top),
        "walls": count(SurfaceKind::Wall),
        "solids": set.solids.len(),
        "top_heights": top_heights(&stage, &frame),
        "convex_pieces": pieces.len(),
        "tsdf_points_dims": stage.tsdf_points.dims(),
        "tsdf_points_origin": tsdf_origin,
        "tsdf_points_voxel": stage.tsdf_points.voxel_size(),
        "tsdf_mesh_dims": stage.tsdf_mesh.dims(),
        "timings_ms": stage.timings,
        "metrics": metrics,
    });
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(a.out.join("scene_report.json"), &text).context("writing scene_report.json")?;
    if let Some(path) = &a.preview {
        let (w, h) = (clip.meta.depth_w() as u32, clip.meta.depth_h() as u32);
        // The middle frame: the person is usually at the obstacles by then.
        let t = clip.meta.frames / 2;
        let mut base = match &clip.frames {
            Some(f) => image::open(&f.paths[t])
                .map(|i| {
                    image::imageops::resize(
                        &i.to_rgb8(),
                        w,
                        h,
                        image::imageops::FilterType::Triangle,
                    )
                })
                .ok(),
            None => None,
        }
        .unwrap_or_else(|| image::RgbImage::from_pixel(w, h, image::Rgb([40, 40, 44])));
        let m = Matrix4::from_fn(|r, c| clip.scene.world_from_camera[t][r][c]);
        let k = Matrix3::from_fn(|r, c| clip.scene.intrinsics[r][c]);
        let n = (w * h) as usize;
        overlay_on_frame(
            &mut base,
            &stage.fit.primitives,
            &m,
            &k,
            Some(&clip.masks.person[t * n..(t + 1) * n]),
        );
        let map = top_down(&stage.fit.primitives, &frame, h);
        side_by_side(&base, &map)
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        println!("{text}");
    } else {
        println!(
            "{}: {} polygons ({} ground, {} tops, {} walls), {} solids, top heights {:?}, {} convex pieces → {}",
            clip.meta.name,
            set.polygons.len(),
            count(SurfaceKind::Ground),
            count(SurfaceKind::Top),
            count(SurfaceKind::Wall),
            set.solids.len(),
            top_heights(&stage, &frame),
            pieces.len(),
            a.out.display()
        );
    }
    Ok(())
}

fn toml_from_str(text: &str) -> anyhow::Result<SceneSettings> {
    Ok(toml::from_str(text)?)
}
