//! The hard penetration bound after consistency (`recon::bound`): met on every vertex,
//! with the smallest move, and reported where it cannot be met.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::geometry::SignedDistance;
use meshmimic_core::recon::bound::{deepest_per_frame, enforce_penetration_bound};
use meshmimic_core::recon::result::{ExportSdf, export_human, optimised_frame};
use meshmimic_core::recon::solver::Problem;
use meshmimic_core::run::{ReconEdits, RobotSpec, RunSettings, run_clip};
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use std::sync::Arc;

/// The person of a real run sunk 6 cm into the terrain on every frame: the bound lifts
/// every vertex of every frame to within 2 cm, by about the 4 cm it must (not more), and
/// the export's own signed distance (the one `quality.human` uses) agrees. With the move
/// limited to 1 cm it cannot, and every frame left is named with that reason.
#[test]
fn a_penetration_bound_is_met_after_consistency_on_every_vertex() {
    let s = synth::generate(
        SceneKind::Cb1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::small(3)
        },
    );
    let clip = Arc::new(s.clip);
    let settings = RunSettings::default();
    let bound = settings.recon.penetration_bound_m;
    assert!(bound > 0.0, "the bound is on by default");
    let result = run_clip(
        clip.clone(),
        &settings,
        &ReconEdits::default(),
        Arc::new(RobotSpec::g1()),
        &mut |_, _| {},
        &mut |_| {},
    )
    .unwrap();
    // The pipeline's own result already meets it.
    assert!(
        result.bound.after_max_m <= bound + 1e-9 && result.bound.unmet.is_empty(),
        "{:?}",
        result.bound
    );
    let tsdf = result.scene.stage.tsdf_mesh.clone();
    let problem = Problem::new(&clip, tsdf.clone(), &settings.recon);
    // Sink every frame 6 cm along the scene's up axis.
    let up = result.scene.stage.fit.up;
    let mut sunk = result.state.clone();
    for t in 0..problem.frames() {
        sunk.delta[t] -= problem.frame_rotation(t).transpose() * up * 0.06;
    }
    let before = deepest_per_frame(&problem, &clip, &sunk);
    let deep = before.iter().filter(|d| **d > 0.05).count();
    assert!(deep * 10 >= problem.frames() * 9, "sunk: {before:?}");

    let (fixed, report) = enforce_penetration_bound(&problem, &clip, &sunk, bound, 0.1);
    assert!(report.unmet.is_empty(), "{:?}", report.unmet);
    assert!(report.passes >= 1);
    assert!(report.before_max_m > 0.05);
    let after = deepest_per_frame(&problem, &clip, &fixed);
    let worst = after.iter().copied().fold(0.0, f64::max);
    assert!(worst <= bound, "deepest after the bound {worst}");
    assert!((report.after_max_m - worst).abs() < 1e-12);
    // The smallest move: the sink less what the bound allows, not a leap.
    let mut moves = report.per_frame_correction_m.clone();
    moves.sort_by(f64::total_cmp);
    let median = moves[moves.len() / 2];
    assert!(
        (0.03..=0.06).contains(&median),
        "median move {median} (sunk 6 cm, bound 2 cm)"
    );
    // The export's signed distance over every exported vertex agrees.
    let frame = optimised_frame(&clip, &result.scene.stage, &fixed);
    let (_, vertices) = export_human(&clip, &fixed, &frame);
    let sdf = ExportSdf {
        tsdf: &tsdf,
        frame: frame.clone(),
    };
    let deepest_export = vertices
        .iter()
        .map(|v| -sdf.signed_distance(&v.coords))
        .fold(0.0, f64::max);
    assert!(deepest_export <= bound + 1e-6, "export {deepest_export}");

    // Limited to 1 cm of move, the bound cannot be met, and says why on each frame left.
    let (_, limited) = enforce_penetration_bound(&problem, &clip, &sunk, bound, 0.01);
    assert!(limited.frames_over_after * 10 >= problem.frames() * 9);
    assert_eq!(limited.unmet.len(), limited.frames_over_after);
    for u in &limited.unmet {
        assert!(u.depth_m > bound);
        assert!(
            u.reason.contains("needs a move of more than 1 cm"),
            "{}",
            u.reason
        );
    }
    assert!(limited.max_correction_m <= 0.01 * 3f64.sqrt() + 1e-6);
}
