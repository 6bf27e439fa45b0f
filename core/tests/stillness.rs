//! The stillness term L_st: a vertex in contact on two consecutive frames does not slide
//! along the surface, so the per-frame translation error of the front end (the body's
//! depth along the ray jitters by centimetres) does not show as foot skate.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::metrics::{JointTrack, wa_mpjpe_mm};
use meshmimic_core::recon::result::{ExportSdf, export_human, human_quality};
use meshmimic_core::run::{ReconEdits, RobotSpec, RunSettings, run_clip};
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use nalgebra::Vector3;
use std::sync::Arc;

/// The walk's stance feet slide less with L_st than without it, and the reconstruction
/// is no further from the true joints.
#[test]
fn stance_feet_hold_still_with_the_stillness_term() {
    let s = synth::generate(
        SceneKind::Walk1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::small(6)
        },
    );
    let clip = Arc::new(s.clip);
    let run = |lambda_still: f64| {
        let mut settings = RunSettings::default();
        settings.recon.lambda_still = lambda_still;
        let r = run_clip(
            clip.clone(),
            &settings,
            &ReconEdits::default(),
            Arc::new(RobotSpec::g1()),
            &mut |_, _| {},
            &mut |_| {},
        )
        .unwrap();
        let (joints, vertices) = export_human(&clip, &r.state, &r.frame);
        let nv = clip.human.num_vertices;
        let frame_vertices = |t: usize| vertices[t * nv..(t + 1) * nv].to_vec();
        let sdf = ExportSdf {
            tsdf: &r.scene.stage.tsdf_mesh,
            frame: r.frame.clone(),
        };
        let q = human_quality(&clip, &joints, &frame_vertices, &r.contacts, &sdf);
        // WA-MPJPE against the truth (a similarity per segment).
        let gt = clip.ground_truth.as_ref().unwrap();
        let truth: Vec<Vector3<f64>> = gt
            .joints_world
            .chunks(3)
            .map(|p| Vector3::new(p[0].into(), p[1].into(), p[2].into()))
            .collect();
        let pred: Vec<Vector3<f64>> = joints.iter().map(|p| p.coords).collect();
        let nj = clip.meta.joint_names.len();
        let err = wa_mpjpe_mm(
            JointTrack::new(&pred, nj).unwrap(),
            JointTrack::new(&truth, nj).unwrap(),
        )
        .unwrap();
        (q.foot_skate_m, err)
    };
    let (skate_off, err_off) = run(0.0);
    let (skate_on, err_on) = run(RunSettings::default().recon.lambda_still);
    println!(
        "skate {:.2} → {:.2} mm/frame, WA-MPJPE {err_off:.1} → {err_on:.1} mm",
        1e3 * skate_off,
        1e3 * skate_on,
    );
    assert!(skate_on < 0.8 * skate_off, "skate {skate_off} → {skate_on}");
    assert!(err_on < err_off * 1.05, "WA-MPJPE {err_off} → {err_on}");
}
