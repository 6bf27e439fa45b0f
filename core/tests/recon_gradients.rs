//! Finite-difference checks of every analytic gradient of the reconstruction energy.

#![allow(clippy::needless_range_loop, reason = "indices are frames and axes")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::recon::settings::ReconSettings;
use meshmimic_core::recon::solver::{ContactPair, Problem, Solver, Stage};
use meshmimic_core::scene::stage::{SceneSettings, run_scene_stage};
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use nalgebra::Vector3;
use std::sync::Arc;

fn check(stage: Stage, only: Option<&str>) {
    check_with(
        stage,
        only,
        ReconSettings::default().contact_tangential_weight,
    );
}

fn check_with(stage: Stage, only: Option<&str>, tangential: f64) {
    let s = synth::generate(
        SceneKind::Jb1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::small(4)
        },
    );
    let clip = &s.clip;
    let scene = run_scene_stage(clip, &SceneSettings::default());
    let mut settings = ReconSettings {
        lambda_smooth: 0.01,
        contact_tangential_weight: tangential,
        ..Default::default()
    };
    if let Some(term) = only {
        for name in [
            "lambda_j2d",
            "lambda_depth",
            "lambda_contact",
            "lambda_penetration",
            "lambda_smooth",
            "lambda_foot_snap",
            "lambda_still",
        ] {
            if name != term {
                settings.set(name, 0.0);
            }
        }
    }
    let mut problem = Problem::new(clip, scene.tsdf_mesh.clone(), &settings);
    // Contacts: a few body vertices each paired with a scene point 5 cm away.
    let nv = clip.human.num_vertices;
    let contacts = (0..clip.meta.frames)
        .map(|t| {
            (0..5)
                .map(|k| {
                    // Three vertices in contact on every frame (L_st), two that change.
                    let i = if k < 3 {
                        (k * 997) % nv
                    } else {
                        (k * 997 + t * 13) % nv
                    };
                    let o = (t * nv + i) * 3;
                    let v = &clip.human.vertices[o..o + 3];
                    let vc = Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64);
                    ContactPair {
                        vertex: i as u32,
                        vertex_c: vc,
                        point: Vector3::new(0.3, -0.2, 2.0 + 0.01 * k as f64),
                    }
                })
                .collect()
        })
        .collect();
    problem.set_contacts(contacts);
    let problem = Arc::new(problem);
    let mut state = problem.initial_state();
    // Push the body around so every term is active somewhere (some frames into the ground).
    for (t, d) in state.delta.iter_mut().enumerate() {
        *d = Vector3::new(
            0.03 * ((t as f64) * 0.7).sin(),
            0.06 * ((t as f64) * 0.3).cos(),
            0.02 * ((t as f64) * 1.1).sin(),
        );
    }
    state.alpha *= 1.01;
    let solver = Solver::new(problem, settings, stage, state.clone());
    let losses = solver.losses();
    if only == Some("lambda_still") {
        assert!(losses.still > 0.0, "L_st is active: {losses:?}");
    }
    let (grad, grad_alpha) = solver.gradient();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for t in (0..state.delta.len()).step_by(7) {
        for k in 0..3 {
            let mut a = state.clone();
            let mut b = state.clone();
            a.delta[t][k] += h;
            b.delta[t][k] -= h;
            let fd = (solver.total_at(&a) - solver.total_at(&b)) / (2.0 * h);
            let err = (fd - grad[t][k]).abs() / (fd.abs().max(grad[t][k].abs()).max(1e-7));
            worst = worst.max(err);
            assert!(
                err < 2e-3,
                "{stage:?} {only:?}: ∂/∂δ[{t}][{k}] analytic {} vs FD {fd} ({losses:?})",
                grad[t][k]
            );
        }
    }
    let mut a = state.clone();
    let mut b = state.clone();
    a.alpha += h;
    b.alpha -= h;
    let fd = (solver.total_at(&a) - solver.total_at(&b)) / (2.0 * h);
    let err = (fd - grad_alpha).abs() / fd.abs().max(grad_alpha.abs()).max(1e-7);
    assert!(
        err < 2e-3,
        "{stage:?} {only:?}: ∂/∂α analytic {grad_alpha} vs FD {fd}"
    );
    println!(
        "{stage:?} {only:?}: worst relative error {worst:.2e}, α {err:.2e}; losses {losses:?}"
    );
}

#[test]
fn alignment_gradient_matches_finite_differences() {
    check(Stage::Alignment, None);
}

#[test]
fn every_consistency_term_gradient_matches_finite_differences() {
    for term in [
        "lambda_j2d",
        "lambda_depth",
        "lambda_contact",
        "lambda_penetration",
        "lambda_smooth",
        "lambda_foot_snap",
        "lambda_still",
    ] {
        check(Stage::Consistency, Some(term));
    }
    check(Stage::Consistency, None);
    // The paper's point-to-point contact and a blend.
    check_with(Stage::Consistency, Some("lambda_contact"), 1.0);
    check_with(Stage::Consistency, Some("lambda_contact"), 0.3);
}
