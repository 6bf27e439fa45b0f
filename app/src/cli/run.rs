//! `meshmimic run`: the pipeline on one clip — scene → contacts → alignment → consistency —
//! writing the export folder (human.npz, terrain.obj/.stl, report.json).

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::bundle::read_bundle;
use meshmimic_core::eval::{ExportHuman, evaluate, read_result};
use meshmimic_core::export::motion::{
    RobotMotion, write_motion_csv, write_motion_gmr_pkl, write_motion_npz,
};
use meshmimic_core::export::scene::scene_xml;
use meshmimic_core::recon::pipeline::{
    ExportSdf, ReconEdits, RunSettings, export_human, human_quality, reconstruct,
};
use meshmimic_core::retarget::terrain::pieces_mesh;
use meshmimic_core::retarget::{RetargetProfile, RobotConfig, retarget, robot_quality};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::scene::export::{convex_pieces, terrain_mesh, write_obj, write_stl};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The clip bundle.
    clip: PathBuf,
    /// The export folder to write.
    #[arg(long)]
    out: PathBuf,
    /// Settings file (TOML: [recon], [contacts], [scene] tables and tsdf_source; missing
    /// fields take their defaults, unknown ones are an error).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Edits file (TOML or JSON: contact band strokes and part overrides).
    #[arg(long)]
    edits: Option<PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &RunArgs) -> anyhow::Result<()> {
    let t_all = Instant::now();
    let clip = read_bundle(&a.clip)?;
    let settings: RunSettings = match &a.settings {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml::from_str(&text).with_context(|| format!("settings file {}", p.display()))?
        }
        None => RunSettings::default(),
    };
    let edits: ReconEdits = match &a.edits {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            if p.extension().is_some_and(|e| e == "json") {
                serde_json::from_str(&text)
                    .with_context(|| format!("edits file {}", p.display()))?
            } else {
                toml::from_str(&text).with_context(|| format!("edits file {}", p.display()))?
            }
        }
        None => ReconEdits::default(),
    };
    let bar = ProgressBar::new(100);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:30}] {percent:>3}% {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let rec = reconstruct(&clip, &settings, &edits, &mut |stage, f| {
        bar.set_message(format!("{}: {stage}", clip.meta.name));
        bar.set_position((f * 100.0) as u64);
    })?;
    bar.set_message(format!("{}: writing", clip.meta.name));
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let (joints, vertices) = export_human(&clip, &rec.state, &rec.frame);
    let nj = clip.meta.joint_names.len();
    let f32x3 = |p: &nalgebra::Point3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    let human = ExportHuman {
        joint_names: clip.meta.joint_names.clone(),
        joints: joints.iter().map(f32x3).collect(),
        vertices: vertices.iter().map(f32x3).collect(),
        num_vertices: clip.human.num_vertices,
        faces: clip.human.faces.clone(),
        scale: rec.state.alpha,
        translations: (0..clip.meta.frames)
            .map(|t| f32x3(&joints[t * nj]))
            .collect(),
    };
    human.write(&a.out.join("human.npz"))?;
    let set = rec.frame.primitives(&rec.scene.fit.primitives);
    let mesh = terrain_mesh(&set);
    write_obj(
        &a.out.join("terrain.obj"),
        &mesh,
        &format!(
            "MeshMimic terrain of {}: export frame, z up, metres",
            clip.meta.name
        ),
    )?;
    write_stl(&a.out.join("terrain.stl"), &mesh)?;
    let sdf = ExportSdf {
        tsdf: &rec.scene.tsdf_mesh,
        frame: rec.frame.clone(),
    };
    let quality = human_quality(&clip, &joints, &vertices, &rec.contacts, &sdf);

    // The robot: MeshRetarget over the convex terrain MuJoCo will see.
    bar.set_message(format!("{}: retarget", clip.meta.name));
    let pieces = convex_pieces(&set, 0.0);
    let robot = RobotModel::g1();
    let profile = RetargetProfile::g1(&robot, &clip.meta.joint_names)?;
    let human_joints: Vec<Vec<nalgebra::Vector3<f64>>> = joints
        .chunks(nj)
        .map(|c| c.iter().map(|p| p.coords).collect())
        .collect();
    let ret = retarget(
        robot.clone(),
        profile,
        settings.retarget.clone(),
        &pieces,
        &pieces_mesh(&pieces),
        &human_joints,
        &rec.contacts.state,
        clip.meta.fps,
        &mut |f| bar.set_position((f * 100.0) as u64),
    );
    let configs = ret.configs();
    let robot_q = robot_quality(&ret.problem, &configs);
    let motion = robot_motion(&robot, &configs, clip.meta.fps);
    let fk = |p: &[f64; 3], q: &[f64; 4], j: &[f64]| body_poses(&robot, p, q, j);
    write_motion_csv(&a.out.join("motion.csv"), &motion)?;
    write_motion_npz(&a.out.join("motion.npz"), &motion, &fk)?;
    write_motion_gmr_pkl(&a.out.join("motion_gmr.pkl"), &motion, &fk)?;
    std::fs::write(
        a.out.join("scene.xml"),
        scene_xml(
            &robot,
            &pieces,
            &format!(
                "MeshMimic scene of {}: export frame, z up, metres; robot {}",
                clip.meta.name, robot.name
            ),
        ),
    )
    .context("writing scene.xml")?;
    let retarget_fps = configs.len() as f64 / (ret.solve_ms / 1e3).max(1e-9);
    // Left foot, right foot, left hand, right hand.
    let frames_in_contact: Vec<usize> = (0..4)
        .map(|k| rec.contacts.state.iter().filter(|s| s[k]).count())
        .collect();
    let mut report = serde_json::json!({
        "clip": clip.meta.name,
        "fps": clip.meta.fps,
        "scale": rec.state.alpha,
        "timings_ms": {
            "scene": rec.timings.scene_ms,
            "problem": rec.timings.problem_ms,
            "alignment": rec.timings.alignment_ms,
            "contacts": rec.timings.contacts_ms,
            "consistency": rec.timings.consistency_ms,
            "consistency_iterations": rec.timings.consistency_iterations,
            "consistency_step_median": rec.timings.consistency_step_ms_median,
            "retarget_setup": ret.setup_ms,
            "retarget": ret.solve_ms,
            "retarget_frames_per_s": retarget_fps,
            "total": t_all.elapsed().as_secs_f64() * 1e3,
        },
        "losses": {
            "alignment": rec.alignment.last().map(|s| s.losses),
            "consistency": rec.consistency.last().map(|s| s.losses),
            "alignment_history": rec.alignment,
            "consistency_history": rec.consistency,
        },
        "contacts": {
            "pairs": rec.contacts.pairs.iter().map(Vec::len).sum::<usize>(),
            "frames_in_contact": frames_in_contact,
        },
        "settings": settings,
        "quality": { "human": quality, "robot": robot_q },
        "robot": {
            "name": robot.name,
            "scale": ret.problem.scale,
            "joint_names": motion.joint_names,
            "frames": configs.len(),
            "slack_total_m": ret.frames.iter().map(|f| f.slack).sum::<f64>(),
            "translation_corrections": ret.frames.iter().filter(|f| f.correction_m > 0.0).count(),
            "retarget_iterations": ret.frames.iter().map(|f| f.iterations).sum::<usize>(),
        },
    });
    std::fs::write(
        a.out.join("report.json"),
        serde_json::to_string_pretty(&report)?,
    )
    .context("writing report.json")?;
    if clip.ground_truth.is_some() {
        let pred = read_result(&a.out)?;
        let metrics = evaluate(&a.clip, &clip, &pred)?;
        report["metrics"] = serde_json::to_value(metrics)?;
        std::fs::write(
            a.out.join("report.json"),
            serde_json::to_string_pretty(&report)?,
        )
        .context("writing report.json")?;
    }
    bar.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let m = &report["metrics"];
        println!(
            "{}: α = {:.4}, {} + {} iterations, penetration max {:.3} m, foot skate {:.4} m/frame, W-MPJPE {} mm, WA-MPJPE {} mm → {}",
            clip.meta.name,
            rec.state.alpha,
            rec.alignment.len(),
            rec.consistency.len(),
            quality.penetration_max_m,
            quality.foot_skate_m,
            m["w_mpjpe_mm"]
                .as_f64()
                .map_or("n/a".into(), |v| format!("{v:.1}")),
            m["wa_mpjpe_mm"]
                .as_f64()
                .map_or("n/a".into(), |v| format!("{v:.1}")),
            a.out.display()
        );
    }
    Ok(())
}

/// The retargeted configurations as the export's motion (MJCF joint and body order).
pub fn robot_motion(robot: &RobotModel, configs: &[RobotConfig], fps: f64) -> RobotMotion {
    RobotMotion {
        fps,
        joint_names: robot.joints.iter().map(|j| j.name.clone()).collect(),
        body_names: robot.bodies.iter().map(|b| b.name.clone()).collect(),
        root_pos: configs.iter().map(|c| c.root_pos.into()).collect(),
        root_quat_wxyz: configs
            .iter()
            .map(|c| {
                let q = c.root_rot.quaternion();
                [q.w, q.i, q.j, q.k]
            })
            .collect(),
        joint_pos: configs.iter().map(|c| c.q.clone()).collect(),
    }
}

/// World (position, quaternion w x y z) of every body for a root pose and joints.
pub fn body_poses(
    robot: &RobotModel,
    p: &[f64; 3],
    q: &[f64; 4],
    joints: &[f64],
) -> Vec<([f64; 3], [f64; 4])> {
    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0], q[1], q[2], q[3],
    ));
    robot
        .fk(&nalgebra::Vector3::from(*p), &rot, joints)
        .iter()
        .map(|iso| {
            let t = iso.translation.vector;
            let r = iso.rotation.quaternion();
            ([t.x, t.y, t.z], [r.w, r.i, r.j, r.k])
        })
        .collect()
}
