//! Synthetic clip bundles as `meshmimic synth` writes them (shared with the demo project).

use anyhow::Context;
use meshmimic_core::bundle::write_bundle;
use meshmimic_core::eval::ExportHuman;
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::synth::{
    self, SceneKind, SynthClip, SynthOptions, check_motion, terrain::Terrain,
};
use std::path::Path;
use std::time::Instant;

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

/// Generates `kind` and writes it as a clip bundle at `out` (with `ground_truth.npz` and
/// `out/truth/`, the exact answer as an export folder). Returns the generated clip (for a
/// contact sheet) and a JSON summary.
pub fn write_synth_clip(
    kind: SceneKind,
    out: &Path,
    options: &SynthOptions,
    status: &mut dyn FnMut(&str),
) -> anyhow::Result<(SynthClip, serde_json::Value)> {
    status(&format!("{kind}: rendering"));
    let t0 = Instant::now();
    let s = synth::generate(kind, options);
    let gen_ms = t0.elapsed().as_secs_f64() * 1e3;
    write_generated(s, out, gen_ms, status)
}

/// Stages a motion capture on its terrain (`synth --motion`), renders it through `front`
/// and writes it as [`write_synth_clip`] does; the summary also says how it was staged.
pub fn write_capture_clip(
    clip: &meshmimic_core::mocap::MocapClip,
    staging: &meshmimic_core::synth::captured::CaptureOptions,
    front: &meshmimic_core::synth::FrontEnd,
    out: &Path,
    options: &SynthOptions,
    status: &mut dyn FnMut(&str),
) -> anyhow::Result<(SynthClip, serde_json::Value)> {
    status(&format!("{}: staging", clip.name));
    let t0 = Instant::now();
    let (motion, body, report) = meshmimic_core::synth::captured::capture_scene(clip, staging)?;
    status(&format!(
        "{}: rendering {} frames",
        clip.name,
        motion.poses.len()
    ));
    let s = synth::generate_scene(motion, body, options, front);
    let gen_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (s, mut summary) = write_generated(s, out, gen_ms, status)?;
    summary["source"] = serde_json::json!(clip.source.display().to_string());
    summary["staging"] = serde_json::to_value(&report)?;
    summary["errors"] = serde_json::to_value(&front.errors)?;
    Ok((s, summary))
}

fn write_generated(
    s: SynthClip,
    out: &Path,
    gen_ms: f64,
    status: &mut dyn FnMut(&str),
) -> anyhow::Result<(SynthClip, serde_json::Value)> {
    let kind = s.motion.name.clone();
    status(&format!("{kind}: writing {}", out.display()));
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
        num_vertices: s.body.num_vertices(),
        faces: s.body.faces.clone(),
        scale: s.clip.ground_truth.as_ref().map_or(1.0, |g| g.scale),
        translations: pelvis,
    };
    human.write(&truth_dir.join("human.npz"), &|t| {
        s.motion.vertices[t]
            .iter()
            .map(|q| [q.x as f32, q.y as f32, q.z as f32])
            .collect()
    })?;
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
    let check = check_motion(&s.motion, &s.body);
    let summary = serde_json::json!({
        "scene": kind,
        "out": out.display().to_string(),
        "frames": s.clip.meta.frames,
        "vertices": s.body.num_vertices(),
        "scale": s.clip.ground_truth.as_ref().map(|g| g.scale),
        "generate_ms": gen_ms,
        "write_ms": write_ms,
        "truth_foot_gap_max_m": check.foot_gap_max_m,
        "truth_hand_gap_max_m": check.hand_gap_max_m,
        "truth_penetration_max_m": check.penetration_max_m,
        "truth_penetration_at": {
            "frame": check.penetration_at.0,
            "part": synth::body::PART_NAMES.get(check.penetration_at.1 as usize).copied().unwrap_or("?"),
        },
    });
    Ok((s, summary))
}
