//! Delaunay tetrahedralisation timings for the interaction mesh.
//!
//! `cargo bench -p meshmimic-core --bench delaunay -- --warm-up-time 1 --measurement-time 3`
//!
//! - `delaunay/15kp_135grid`: 15 "keypoints" in a 0.6 × 0.6 × 1.8 m body box above a flat
//!   9 × 15 grid of terrain samples at z = 0 (10 cm spacing): the degenerate case
//!   (coplanar, cocircular/cospherical ties everywhere on the ground).
//! - `delaunay/15kp_135rough`: the same with random terrain samples with ±5 cm relief.
//! - `delaunay/adjacency_15kp_135grid`: `interaction_adjacency` of the first case
//!   (triangulation plus the neighbour lists).

use criterion::{Criterion, criterion_group, criterion_main};
use meshmimic_core::geometry::{delaunay_3d, interaction_adjacency};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn keypoints(rng: &mut ChaCha8Rng) -> Vec<Point3<f64>> {
    (0..15)
        .map(|_| {
            Point3::new(
                0.4 + rng.random_range(-0.3..0.3),
                0.7 + rng.random_range(-0.3..0.3),
                rng.random_range(0.05..1.8),
            )
        })
        .collect()
}

fn scene(flat: bool) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut pts = keypoints(&mut rng);
    for j in 0..15 {
        for i in 0..9 {
            let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
            let z = if flat {
                0.0
            } else {
                rng.random_range(-0.05..0.05)
            };
            pts.push(Point3::new(x, y, z));
        }
    }
    pts
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("delaunay");
    let grid = scene(true);
    let rough = scene(false);
    g.bench_function("15kp_135grid", |b| b.iter(|| delaunay_3d(black_box(&grid))));
    g.bench_function("15kp_135rough", |b| {
        b.iter(|| delaunay_3d(black_box(&rough)))
    });
    g.bench_function("adjacency_15kp_135grid", |b| {
        b.iter(|| interaction_adjacency(black_box(&grid)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
