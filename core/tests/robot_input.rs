//! Any robot as the pipeline's input (issue 17): mesh geometry of a model file, colliders
//! fitted to its collision meshes (their cover of the official G1's and the Booster T1's
//! collision meshes), proposed retarget profiles, and the T1's FK against MuJoCo (fixture from
//! tools/t1_fk_fixture.py). Tests on the reference models skip with a line when
//! `$MESHMIMIC_REFERENCE` (or ../shared/reference beside the workspace) is absent.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use std::path::{Path, PathBuf};

use meshmimic_core::robot::{LoadedRobot, MeshRole, RobotModel, fit_colliders};

#[path = "common/fk.rs"]
mod fk;

/// `reference/<sub>`: from `MESHMIMIC_REFERENCE` (the `reference` folder) or
/// `../shared/reference` beside the workspace; `None` (with a line) when absent.
fn reference(sub: &str) -> Option<PathBuf> {
    let base = match std::env::var_os("MESHMIMIC_REFERENCE") {
        Some(r) => PathBuf::from(r),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference"),
    };
    let p = base.join(sub);
    if p.exists() {
        Some(p)
    } else {
        println!("skipped: {} is absent", p.display());
        None
    }
}

const T1_MJCF: &str = "robots/booster_t1/t1_23dof.xml";
const T1_URDF: &str = "robots/booster_t1/t1_23dof.urdf";
const G1_MJCF: &str = "unitree_g1/g1_29dof_rev_1_0.xml";
const G1_URDF: &str = "unitree_g1/g1_29dof_rev_1_0.urdf";

#[test]
fn t1_mjcf_fk_matches_mujoco() {
    let fx = fk::fixture(include_str!("fixtures/t1_fk.json"));
    assert_eq!(fx.configs.len(), 21);
    let Some(path) = reference(T1_MJCF) else {
        return;
    };
    let t1 = RobotModel::load(&path).unwrap();
    assert!(t1.floating);
    assert_eq!(t1.nq(), 23);
    let names: Vec<&str> = t1.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(
        names,
        fx.bodies.iter().map(String::as_str).collect::<Vec<_>>()
    );
    let jn: Vec<&str> = t1.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(jn, fx.joints.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(
        fk::compare_with_fixture(&t1, &fx, "T1 MJCF", 1e-9),
        36 * fx.configs.len()
    );
    // the hand and foot contact spheres are the only primitive colliders of the file
    let n: usize = t1.bodies.iter().map(|b| b.colliders.len()).sum();
    assert_eq!(n, 12);
}

#[test]
fn t1_urdf_matches_the_mjcf() {
    let fx = fk::fixture(include_str!("fixtures/t1_fk.json"));
    let (Some(_), Some(path)) = (reference(T1_MJCF), reference(T1_URDF)) else {
        return;
    };
    let urdf = RobotModel::load(&path).unwrap();
    assert!(urdf.floating);
    assert_eq!(urdf.nq(), 23);
    assert_eq!(urdf.bodies[0].name, "Trunk");
    // every MJCF body is a link of the URDF, every hinge a joint
    for b in &fx.bodies {
        assert!(urdf.body_index(b).is_some(), "{b}");
    }
    for j in &fx.joints {
        assert!(urdf.joint_index(j).is_some(), "{j}");
    }
    // the URDF writes the shoulders' tilt with fewer digits than the MJCF's quaternion
    assert_eq!(
        fk::compare_with_fixture(&urdf, &fx, "T1 URDF", 1e-5),
        36 * fx.configs.len()
    );
    let v = urdf.joints[urdf.joint_index("AAHead_yaw").unwrap()].velocity_limit;
    assert_eq!(v, 12.56);
}

/// Per body with collision meshes: every collision-mesh vertex within the body's colliders
/// (1 mm), and the fitted colliders' volume over the meshes' hull volume (printed).
fn check_cover(what: &str, loaded: &LoadedRobot) {
    let model = &loaded.model;
    let mut ratios = Vec::new();
    let (mut total_hull, mut total_cols) = (0.0, 0.0);
    println!(
        "{what}: body, mesh, fitted colliders, hull volume (cm³), collider volume (cm³), ratio"
    );
    for m in loaded
        .meshes
        .iter()
        .filter(|m| m.role == MeshRole::Collision)
    {
        let body = &model.bodies[m.body];
        let pts = m.body_points();
        let worst = pts
            .iter()
            .map(|p| {
                body.colliders
                    .iter()
                    .map(|c| c.distance(p))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            worst <= 1e-3,
            "{what}: {} ({}): a vertex {worst} m outside",
            body.name,
            m.file.display()
        );
        let fit = fit_colliders(&pts).unwrap();
        let ratio = fit.collider_volume_m3 / fit.hull_volume_m3;
        println!(
            "  {:<26} {:<28} {} {:>8.1} {:>8.1} {:>5.2}",
            body.name,
            m.file.file_name().unwrap().to_string_lossy(),
            fit.colliders.len(),
            fit.hull_volume_m3 * 1e6,
            fit.collider_volume_m3 * 1e6,
            ratio
        );
        total_hull += fit.hull_volume_m3;
        total_cols += fit.collider_volume_m3;
        ratios.push(ratio);
    }
    ratios.sort_by(f64::total_cmp);
    let n = ratios.len();
    assert!(n > 0);
    println!(
        "{what}: {n} collision meshes covered; ratio median {:.2}, max {:.2}, all together {:.2}",
        ratios[n / 2],
        ratios[n - 1],
        total_cols / total_hull
    );
}

#[test]
fn fitted_colliders_cover_the_official_collision_meshes() {
    for (sub, collision_meshes) in [(G1_MJCF, 24), (G1_URDF, 24), (T1_MJCF, 24), (T1_URDF, 24)] {
        let Some(path) = reference(sub) else {
            continue;
        };
        let loaded = RobotModel::load_with_meshes(&path).unwrap();
        assert!(loaded.warnings.is_empty(), "{sub}: {:?}", loaded.warnings);
        let n = loaded
            .meshes
            .iter()
            .filter(|m| m.role == MeshRole::Collision)
            .count();
        assert_eq!(n, collision_meshes, "{sub}");
        // the file's own primitives stay, first
        let plain = RobotModel::load(&path).unwrap();
        for (a, b) in plain.bodies.iter().zip(&loaded.model.bodies) {
            assert_eq!(
                a.colliders[..],
                b.colliders[..a.colliders.len()],
                "{}",
                a.name
            );
        }
        check_cover(sub, &loaded);
    }
}

#[test]
fn absent_mesh_files_are_warnings() {
    let Some(src) = reference(T1_MJCF) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("t1_23dof.xml");
    std::fs::copy(&src, &copy).unwrap();
    let loaded = RobotModel::load_with_meshes(&copy).unwrap();
    assert!(loaded.meshes.is_empty());
    // 24 meshes, each a visual and a collision geom
    assert_eq!(loaded.warnings.len(), 48, "{:#?}", loaded.warnings);
    let w = &loaded.warnings[1];
    assert!(
        w.contains("geom name=\"Trunk\"")
            && w.contains("meshes/Trunk.STL")
            && w.contains("not found"),
        "{w}"
    );
    // without meshes: the model `load` reads, nothing fitted
    assert_eq!(loaded.model, RobotModel::load(&copy).unwrap());
}
