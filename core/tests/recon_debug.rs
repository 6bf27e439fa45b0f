#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code")]
use meshmimic_core::eval::naive_prediction;
use meshmimic_core::metrics::{JointTrack, w_mpjpe_mm, wa_mpjpe_mm};
use meshmimic_core::recon::settings::ReconSettings;
use meshmimic_core::recon::solver::{Problem, Solver, Stage, world_joints};
use meshmimic_core::scene::stage::{SceneSettings, run_scene_stage};
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use nalgebra::Vector3;
use std::sync::Arc;

#[test]
#[ignore]
fn debug_alignment() {
    let kind: SceneKind = std::env::var("DBG_SCENE")
        .unwrap_or("jb1".into())
        .parse()
        .unwrap();
    let s = synth::generate(
        kind,
        &SynthOptions {
            frames: false,
            ..SynthOptions::default()
        },
    );
    let clip = &s.clip;
    let gt = clip.ground_truth.as_ref().unwrap();
    let truth: Vec<Vector3<f64>> = gt
        .joints_world
        .chunks(3)
        .map(|c| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64))
        .collect();
    let tt = JointTrack::new(&truth, 22).unwrap();
    let naive = naive_prediction(clip, 4);
    let nt = JointTrack::new(&naive.joints, 22).unwrap();
    println!(
        "naive: W {:.1} WA {:.1}",
        w_mpjpe_mm(nt, tt).unwrap(),
        wa_mpjpe_mm(nt, tt).unwrap()
    );
    let t0 = std::time::Instant::now();
    let scene = run_scene_stage(clip, &SceneSettings::default());
    println!("scene {:?}", t0.elapsed());
    let settings = ReconSettings::default();
    let t1 = std::time::Instant::now();
    let problem = Arc::new(Problem::new(
        clip,
        Arc::new(scene.tsdf_mesh.clone()),
        &settings,
    ));
    println!("problem {:?}", t1.elapsed());
    let init = problem.initial_state();
    println!("initial alpha {:.4} truth {:.4}", init.alpha, gt.scale);
    for stage in [Stage::Alignment, Stage::Consistency] {
        let mut solver = Solver::new(problem.clone(), settings.clone(), stage, init.clone());
        let t2 = std::time::Instant::now();
        for _ in 0..40 {
            let snap = solver.step();
            println!(
                "{stage:?} it {} total {:.6} j2d {:.6} depth {:.6} c {:.6} p {:.6} sm {:.3} fs {:.6} alpha {:.4} acc {} conv {} damp {:.1e}",
                snap.iteration,
                snap.losses.total,
                snap.losses.j2d,
                snap.losses.depth,
                snap.losses.contact,
                snap.losses.penetration,
                snap.losses.smooth,
                snap.losses.foot_snap,
                snap.alpha,
                snap.accepted,
                snap.converged,
                snap.damping
            );
            if snap.converged {
                break;
            }
        }
        println!("{stage:?} took {:?}", t2.elapsed());
        let joints: Vec<Vector3<f64>> = (0..clip.meta.frames)
            .flat_map(|t| {
                world_joints(clip, t, &solver.state)
                    .into_iter()
                    .map(|p| p.coords)
            })
            .collect();
        let jt = JointTrack::new(&joints, 22).unwrap();
        println!(
            "{stage:?}: W {:.1} WA {:.1} alpha err {:.2}%",
            w_mpjpe_mm(jt, tt).unwrap(),
            wa_mpjpe_mm(jt, tt).unwrap(),
            (solver.state.alpha / gt.scale - 1.0) * 100.0
        );
    }
}

#[test]
#[ignore]
fn debug_penetration() {
    use meshmimic_core::geometry::SignedDistance;
    use meshmimic_core::recon::pipeline::{
        ExportSdf, ReconEdits, RunSettings, export_human, reconstruct,
    };
    let kind: SceneKind = std::env::var("DBG_SCENE")
        .unwrap_or("jb1".into())
        .parse()
        .unwrap();
    let s = synth::generate(
        kind,
        &SynthOptions {
            frames: false,
            ..SynthOptions::default()
        },
    );
    let clip = &s.clip;
    let rec = reconstruct(
        clip,
        &RunSettings::default(),
        &ReconEdits::default(),
        &mut |_, _| {},
    );
    let (_, verts) = export_human(clip, &rec.state, &rec.frame);
    let sdf = ExportSdf {
        tsdf: &rec.scene.tsdf_mesh,
        frame: rec.frame.clone(),
    };
    let nv = clip.human.num_vertices;
    let parts = clip.human.vertex_part.clone().unwrap();
    let mut by_part = [0.0f64; 6];
    let mut worst_frames = Vec::new();
    for t in 0..clip.meta.frames {
        let mut worst = (0.0, 0u8, 0usize);
        for i in 0..nv {
            let d = sdf.signed_distance(&verts[t * nv + i].coords);
            if -d > worst.0 {
                worst = (-d, parts[i], i);
            }
            by_part[parts[i] as usize] = by_part[parts[i] as usize].max(-d);
        }
        worst_frames.push((worst.0, t, worst.1, s.body.part_of_vertex[worst.2]));
    }
    worst_frames.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("by vertex_part label: {by_part:?}");
    println!(
        "worst frames (depth, frame, label, body part): {:?}",
        &worst_frames[..10]
    );
    println!(
        "contact state frames: {:?}",
        (0..4)
            .map(|k| rec.contacts.state.iter().filter(|s| s[k]).count())
            .collect::<Vec<_>>()
    );
}
