//! MeshRetarget speed: frames per second on one core, with collisions and the interaction
//! mesh.
//!
//! `cargo bench -p meshmimic-core --bench retarget`
//!
//! Setup (not timed): the synthetic `cb1` scene's true motion (321 frames at 30 fps, the
//! two-hand climb onto a 60 cm box) and its terrain as convex pieces; the built-in G1.
//! - `retarget/cb1_whole_clip`: build the problem (scaling, stance, terrain samples) and
//!   solve every frame (Delaunay mesh, SQP with the dense QP solver, constraints, translation
//!   correction). Frames per second = 321 / the median.
//! - `retarget/one_frame`: one warm-started frame in the middle of the clip.

use criterion::{Criterion, criterion_group, criterion_main};
use meshmimic_core::retarget::{RetargetProfile, RetargetSettings, Retargeter};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::synth::SceneKind;
use meshmimic_core::synth::SynthInputs;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    // One core, as the goal says.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
    let Ok(pool) = pool else { return };
    let inputs = SynthInputs::new(SceneKind::Cb1);
    let robot = RobotModel::g1();
    let Ok(profile) = RetargetProfile::g1(&robot, &inputs.joint_names) else {
        return;
    };
    let run = || inputs.retarget(&robot, &profile, RetargetSettings::default());
    let mut g = c.benchmark_group("retarget");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("cb1_whole_clip", |b| {
        b.iter(|| pool.install(|| run().frames.len()));
    });
    let whole = run();
    let mid = whole.frames.len() / 2;
    g.bench_function("one_frame", |b| {
        b.iter_batched(
            || {
                let mut s = Retargeter::new(whole.problem.clone());
                s.frames = whole.frames[..mid].to_vec();
                s.restart_from(mid);
                s
            },
            |mut s| {
                while s.frame() == mid {
                    s.step();
                }
                s.frames.len()
            },
            criterion::BatchSize::SmallInput,
        );
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
