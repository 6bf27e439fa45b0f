//! MeshRetarget speed: frames per second on one core, with collisions and the interaction
//! mesh.
//!
//! `cargo bench -p meshmimic-core --bench retarget`
//!
//! Setup (not timed): the synthetic `cb1` scene's true motion (321 frames at 30 fps, the
//! two-hand climb onto a 60 cm box) and its terrain as convex pieces; the built-in G1.
//! - `retarget/cb1_whole_clip`: build the problem (scaling, stance, terrain samples) and
//!   solve every frame (Delaunay mesh, SQP with clarabel, constraints, translation
//!   correction). Frames per second = 321 / the median.
//! - `retarget/one_frame`: one warm-started frame in the middle of the clip.

use criterion::{Criterion, criterion_group, criterion_main};
use meshmimic_core::retarget::terrain::{pieces_mesh, synth_pieces};
use meshmimic_core::retarget::{RetargetProfile, RetargetSettings, Retargeter, retarget};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::skeleton::BODY_JOINT_NAMES;
use meshmimic_core::synth::body::BodyModel;
use meshmimic_core::synth::{SceneKind, scene_motion};
use nalgebra::Vector3;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    // One core, as the goal says.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
    let Ok(pool) = pool else { return };
    let body = BodyModel::new();
    let m = scene_motion(SceneKind::Cb1, &body);
    let pieces = synth_pieces(&m.terrain);
    let mesh = pieces_mesh(&pieces);
    let joints: Vec<Vec<Vector3<f64>>> = m
        .poses
        .iter()
        .map(|p| p.position.iter().map(|x| x.coords).collect())
        .collect();
    let names: Vec<String> = BODY_JOINT_NAMES.iter().map(|s| s.to_string()).collect();
    let robot = RobotModel::g1();
    let Ok(profile) = RetargetProfile::g1(&robot, &names) else {
        return;
    };
    let mut g = c.benchmark_group("retarget");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("cb1_whole_clip", |b| {
        b.iter(|| {
            pool.install(|| {
                retarget(
                    robot.clone(),
                    profile.clone(),
                    RetargetSettings::default(),
                    &pieces,
                    &mesh,
                    &joints,
                    &m.contacts,
                    30.0,
                    &mut |_| {},
                )
                .frames
                .len()
            })
        });
    });
    let whole = retarget(
        robot.clone(),
        profile.clone(),
        RetargetSettings::default(),
        &pieces,
        &mesh,
        &joints,
        &m.contacts,
        30.0,
        &mut |_| {},
    );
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
