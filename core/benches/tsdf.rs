//! TSDF build and query timings.
//!
//! `cargo bench -p meshmimic-core --bench tsdf` (all), or e.g.
//! `cargo bench -p meshmimic-core --bench tsdf -- tsdf/query_1M`.
//!
//! - `tsdf/build_mesh_terrain_2cm`: `Tsdf::from_mesh` of a 98-triangle heightfield
//!   over 10 × 10 m (±0.5 m relief), 2 cm voxels, 10 cm band, 0.5 m margin
//!   (11 × 11 × 2 m, ~30 M voxels).
//! - `tsdf/build_points_200k_2cm`: `Tsdf::from_oriented_points` of 200k samples of a
//!   10 × 6 × 2 m room (floor, four walls, a 1 m step), 2 cm voxels, 8 cm truncation.
//! - `tsdf/query_1M`, `tsdf/query_grad_1M`: batch queries of 1M points uniform over the
//!   terrain grid; `tsdf/query_1M_near`: 1M points within ±0.2 m of the terrain.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::tsdf::Tsdf;
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

const N: usize = 8;
const SPAN: f64 = 10.0;

fn height(x: f64, y: f64) -> f64 {
    0.5 * (0.6 * x).sin() * (0.45 * y + 0.3).cos()
}

/// 8 × 8 vertices, 98 triangles, normals up.
fn terrain() -> TriangleMesh {
    let s = SPAN / (N - 1) as f64;
    let vertices = (0..N * N)
        .map(|v| {
            let (x, y) = ((v % N) as f64 * s, (v / N) as f64 * s);
            Point3::new(x, y, height(x, y))
        })
        .collect();
    let mut faces = Vec::new();
    for j in 0..N - 1 {
        for i in 0..N - 1 {
            let v = |di: usize, dj: usize| ((j + dj) * N + i + di) as u32;
            faces.push([v(0, 0), v(1, 0), v(1, 1)]);
            faces.push([v(0, 0), v(1, 1), v(0, 1)]);
        }
    }
    TriangleMesh { vertices, faces }
}

/// 200k oriented samples of a 10 × 6 × 2 m room, normals into the room, area-uniform.
fn room_samples() -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    // (corner, edge u, edge v, normal)
    let quads = [
        // floor, with a 1 m deep, 0.2 m high step along x = 9..10
        (
            [0.0, 0.0, 0.0],
            [9.0, 0.0, 0.0],
            [0.0, 6.0, 0.0],
            [0.0, 0.0, 1.0],
        ),
        (
            [9.0, 0.0, 0.2],
            [1.0, 0.0, 0.0],
            [0.0, 6.0, 0.0],
            [0.0, 0.0, 1.0],
        ),
        (
            [9.0, 0.0, 0.0],
            [0.0, 6.0, 0.0],
            [0.0, 0.0, 0.2],
            [-1.0, 0.0, 0.0],
        ),
        // walls
        (
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 0.0, 2.0],
            [0.0, 1.0, 0.0],
        ),
        (
            [0.0, 6.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 0.0, 2.0],
            [0.0, -1.0, 0.0],
        ),
        (
            [0.0, 0.0, 0.0],
            [0.0, 6.0, 0.0],
            [0.0, 0.0, 2.0],
            [1.0, 0.0, 0.0],
        ),
        (
            [10.0, 0.0, 0.2],
            [0.0, 6.0, 0.0],
            [0.0, 0.0, 1.8],
            [-1.0, 0.0, 0.0],
        ),
    ];
    let area = |q: &([f64; 3], [f64; 3], [f64; 3], [f64; 3])| {
        Vector3::from(q.1).cross(&Vector3::from(q.2)).norm()
    };
    let total: f64 = quads.iter().map(area).sum();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    for q in &quads {
        let count = (200_000.0 * area(q) / total).round() as usize;
        for _ in 0..count {
            let (a, b): (f64, f64) = (rng.random(), rng.random());
            points.push(Vector3::from(q.0) + Vector3::from(q.1) * a + Vector3::from(q.2) * b);
            normals.push(Vector3::from(q.3));
        }
    }
    (points, normals)
}

fn bench(c: &mut Criterion) {
    let mesh = terrain();
    let (points, normals) = room_samples();
    let tsdf = Tsdf::from_mesh(&mesh, 0.02, 0.1, 0.5);

    let mut group = c.benchmark_group("tsdf");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    group.bench_function("build_mesh_terrain_2cm", |b| {
        b.iter(|| black_box(Tsdf::from_mesh(&mesh, 0.02, 0.1, 0.5)))
    });
    group.bench_function("build_points_200k_2cm", |b| {
        b.iter(|| {
            black_box(Tsdf::from_oriented_points(
                &points, &normals, 0.02, 0.08, 0.1,
            ))
        })
    });

    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let o = tsdf.origin();
    let hi = o + Vector3::from(tsdf.dims().map(|n| (n - 1) as f64)) * tsdf.voxel_size();
    let uniform: Vec<Vector3<f64>> = (0..1_000_000)
        .map(|_| {
            Vector3::new(
                rng.random_range(o.x..hi.x),
                rng.random_range(o.y..hi.y),
                rng.random_range(o.z..hi.z),
            )
        })
        .collect();
    let near: Vec<Vector3<f64>> = (0..1_000_000)
        .map(|_| {
            let (x, y) = (rng.random_range(0.0..SPAN), rng.random_range(0.0..SPAN));
            Vector3::new(x, y, height(x, y) + rng.random_range(-0.2..0.2))
        })
        .collect();
    let mut out = vec![0.0; uniform.len()];
    let mut grad = vec![Vector3::zeros(); uniform.len()];
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(5))
        .throughput(Throughput::Elements(uniform.len() as u64));
    group.bench_function("query_1M", |b| {
        b.iter(|| tsdf.distances(black_box(&uniform), &mut out))
    });
    group.bench_function("query_1M_near", |b| {
        b.iter(|| tsdf.distances(black_box(&near), &mut out))
    });
    group.bench_function("query_grad_1M", |b| {
        b.iter(|| tsdf.distances_and_gradients(black_box(&uniform), &mut out, &mut grad))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
