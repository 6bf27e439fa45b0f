//! Consistency optimisation speed: the live-update budget.
//!
//! `cargo bench -p meshmimic-core --bench consistency`
//!
//! Setup (not timed): the synthetic `cb1` clip (321 frames, 8 250-vertex body, 320×240
//! depth), its scene stage, the alignment solved, contacts paired.
//! - `consistency/solve_to_convergence`: a fresh consistency solver from the aligned
//!   state, stepped until it converges.
//! - `consistency/one_step`: the first Levenberg–Marquardt step from the aligned state
//!   (accumulate, factor, evaluate the trial); the solver's construction is not timed.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use meshmimic_core::recon::contacts::{BandEdits, PartOverrides, contact_candidates};
use meshmimic_core::recon::result::contacts_for_state;
use meshmimic_core::recon::solver::{Problem, Solver, Stage};
use meshmimic_core::run::RunSettings;
use meshmimic_core::scene::stage::run_scene_stage;
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use std::sync::Arc;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let s = synth::generate(
        SceneKind::Cb1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::default()
        },
    );
    let clip = &s.clip;
    let settings = RunSettings::default();
    let scene = run_scene_stage(clip, &settings.scene);
    let mut problem = Arc::new(Problem::new(clip, scene.tsdf_mesh.clone(), &settings.recon));
    let mut align = Solver::new(
        problem.clone(),
        settings.recon.clone(),
        Stage::Alignment,
        problem.initial_state(),
    );
    align.run();
    let aligned = align.state.clone();
    drop(align);
    let candidates = contact_candidates(clip, &settings.contacts, &BandEdits::default());
    let (_, pairs) = contacts_for_state(
        clip,
        &candidates,
        &aligned,
        &settings.contacts,
        &PartOverrides::default(),
    );
    if let Some(p) = Arc::get_mut(&mut problem) {
        p.set_contacts(pairs);
    }
    let mut g = c.benchmark_group("consistency");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("solve_to_convergence", |b| {
        b.iter(|| {
            let mut solver = Solver::new(
                problem.clone(),
                settings.recon.clone(),
                Stage::Consistency,
                aligned.clone(),
            );
            solver.run().len()
        })
    });
    // A step as the live loop takes it: from the aligned state (the solver's construction,
    // which refreshes correspondences, is set-up and not timed).
    g.bench_function("one_step", |b| {
        b.iter_batched(
            || {
                Solver::new(
                    problem.clone(),
                    settings.recon.clone(),
                    Stage::Consistency,
                    aligned.clone(),
                )
            },
            |mut solver| solver.step().losses.total,
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
