//! Any robot as the pipeline's input (issue 17): mesh geometry of a model file, colliders
//! fitted to its collision meshes (their cover of the official G1's and the Booster T1's
//! collision meshes), proposed retarget profiles, and the T1's FK against MuJoCo (fixture from
//! tools/t1_fk_fixture.py). Tests on the reference models skip with a line when
//! `$MESHMIMIC_REFERENCE` (or ../shared/reference beside the workspace) is absent.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use std::path::{Path, PathBuf};

use meshmimic_core::retarget::ProfileError;
use meshmimic_core::retarget::RetargetProfile;
use meshmimic_core::retarget::propose::propose_profile;
use meshmimic_core::robot::{LoadedRobot, MeshRole, RobotModel, RobotProfile, fit_colliders};
use meshmimic_core::skeleton::BODY_JOINT_NAMES;
use nalgebra::{Point3, UnitQuaternion, Vector3};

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

fn joint_names() -> Vec<String> {
    BODY_JOINT_NAMES.iter().map(|s| s.to_string()).collect()
}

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

/// World (root) frame point of a profile point at q = 0.
fn at_rest(model: &RobotModel, body: usize, offset: &Vector3<f64>) -> Vector3<f64> {
    let poses = model.fk(&Vector3::zeros(), &UnitQuaternion::identity(), &[]);
    (poses[0].inverse() * poses[body])
        .transform_point(&Point3::from(*offset))
        .coords
}

#[test]
fn t1_proposal_resolves_and_is_anatomical() {
    let Some(path) = reference(T1_MJCF) else {
        return;
    };
    let loaded = RobotModel::load_with_meshes(&path).unwrap();
    let proposed = propose_profile(&loaded.model, &loaded.meshes).unwrap();
    println!("{}", proposed.toml);
    println!("unmatched: {:#?}", proposed.unmatched);
    let model = &loaded.model;
    let profile =
        RetargetProfile::from_toml_str(&proposed.toml, "proposed t1", model, &joint_names())
            .unwrap();
    assert_eq!(profile.keypoints.len(), 16);
    let robot_profile = RobotProfile::from_toml_str(&proposed.toml, "proposed t1").unwrap();
    assert_eq!(robot_profile.velocity_limits.len(), 23);
    let mut m = model.clone();
    robot_profile.apply(&mut m).unwrap();
    let body_of = |human: &str| {
        let k = profile
            .keypoints
            .iter()
            .find(|k| k.human_name == human)
            .unwrap();
        (
            model.bodies[k.robot.body].name.as_str(),
            k.robot.body,
            k.robot.offset,
        )
    };
    for (human, body) in [
        ("left_knee", "Shank_Left"),
        ("right_knee", "Shank_Right"),
        ("left_ankle", "left_foot_link"),
        ("right_ankle", "right_foot_link"),
        ("left_wrist", "left_hand_link"),
        ("right_wrist", "right_hand_link"),
        ("left_shoulder", "AL2"),
        ("right_shoulder", "AR2"),
        ("pelvis", "Waist"),
        ("spine3", "Trunk"),
    ] {
        assert_eq!(body_of(human).0, body, "{human}");
    }
    for j in ["hip", "knee", "ankle", "foot", "shoulder", "elbow", "wrist"] {
        let (_, bl, ol) = body_of(&format!("left_{j}"));
        let (_, br, or) = body_of(&format!("right_{j}"));
        let (pl, pr) = (at_rest(model, bl, &ol), at_rest(model, br, &or));
        assert!(pl.y > 0.02 && pr.y < -0.02, "{j}: left {pl}, right {pr}");
        assert!((pl.y + pr.y).abs() < 0.01, "{j}: mirror {pl} {pr}");
    }
    // sole points: within 2 cm above the foot's lowest collision vertex
    for (side, points) in ["left", "right"].iter().zip(&profile.feet) {
        let foot = model.body_index(&format!("{side}_foot_link")).unwrap();
        assert!(points.iter().all(|p| p.body == foot));
        let zmin = loaded
            .meshes
            .iter()
            .filter(|m| m.body == foot && m.role == MeshRole::Collision)
            .flat_map(|m| m.body_points())
            .map(|p| at_rest(model, foot, &p).z)
            .fold(f64::INFINITY, f64::min);
        assert!(zmin.is_finite());
        assert_eq!(points.len(), 4);
        for p in points {
            let z = at_rest(model, foot, &p.offset).z;
            assert!(
                (0.0..=0.02).contains(&(z - zmin)),
                "{side}: sole {z} vs lowest {zmin}"
            );
        }
    }
    // the URDF's proposal carries its velocity limits
    if let Some(urdf) = reference(T1_URDF) {
        let loaded = RobotModel::load_with_meshes(&urdf).unwrap();
        let p = propose_profile(&loaded.model, &loaded.meshes).unwrap();
        let rp = RobotProfile::from_toml_str(&p.toml, "proposed t1 urdf").unwrap();
        assert_eq!(rp.velocity_limits["AAHead_yaw"], 12.56);
        assert!(
            !p.toml
                .contains("default: the model gives no velocity limit")
        );
        RetargetProfile::from_toml_str(&p.toml, "proposed t1 urdf", &loaded.model, &joint_names())
            .unwrap();
    }
}

#[test]
fn g1_proposal_agrees_with_the_handwritten_profile() {
    let Some(path) = reference(G1_MJCF) else {
        return;
    };
    let loaded = RobotModel::load_with_meshes(&path).unwrap();
    let proposed = propose_profile(&loaded.model, &loaded.meshes).unwrap();
    println!("{}", proposed.toml);
    println!("unmatched: {:#?}", proposed.unmatched);
    let model = &loaded.model;
    let names = joint_names();
    let ours =
        RetargetProfile::from_toml_str(&proposed.toml, "proposed g1", model, &names).unwrap();
    let hand = RetargetProfile::g1(model, &names).unwrap();
    let mut agree = 0;
    for k in &hand.keypoints {
        let p = ours
            .keypoints
            .iter()
            .find(|p| p.human_name == k.human_name)
            .unwrap();
        let (a, b) = (
            &model.bodies[k.robot.body].name,
            &model.bodies[p.robot.body].name,
        );
        let (pa, pb) = (
            at_rest(model, k.robot.body, &k.robot.offset),
            at_rest(model, p.robot.body, &p.robot.offset),
        );
        if a == b {
            agree += 1;
            println!(
                "  {:<15} {a}: points {:.3} m apart",
                k.human_name,
                (pa - pb).norm()
            );
        } else {
            println!(
                "  {:<15} DISAGREE: hand-written {a}, proposed {b}; points {:.3} m apart",
                k.human_name,
                (pa - pb).norm()
            );
        }
    }
    println!(
        "G1: {agree} of {} keypoint bodies agree",
        hand.keypoints.len()
    );
    assert!(agree >= 14, "{agree}");
    for s in 0..2 {
        assert_eq!(ours.feet[s][0].body, hand.feet[s][0].body);
        assert_eq!(ours.hands[s][0].body, hand.hands[s][0].body);
        let at =
            |p: &meshmimic_core::retarget::profile::RobotPoint| at_rest(model, p.body, &p.offset);
        let palm = (at(&ours.hands[s][0]) - at(&hand.hands[s][0])).norm();
        // the hand-written sole points are the centres of the official foot spheres, ours
        // the corners of their footprint (a sphere radius further out and down)
        let sole = ours.feet[s]
            .iter()
            .map(|p| {
                hand.feet[s]
                    .iter()
                    .map(|q| (at(p) - at(q)).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        println!(
            "G1 side {s}: palm {palm:.3} m from the hand-written one, sole corners within {sole:.3} m"
        );
        assert!(palm < 0.02 && sole < 0.015, "{palm} {sole}");
    }
}

/// A stick figure with `l_`/`r_` names and primitive colliders only (no reference needed).
fn stick_figure() -> String {
    let side = |s: &str, y: f64| {
        format!(
            r#"<body name="{s}_thigh" pos="0 {y} -0.1"><joint name="{s}_hip_pitch" axis="0 1 0"/>
              <body name="{s}_thigh_roll"><joint name="{s}_hip_roll" axis="1 0 0"/>
                <geom type="capsule" size="0.05" fromto="0 0 0 0 0 -0.4"/>
                <body name="{s}_shin" pos="0 0 -0.4"><joint name="{s}_knee" axis="0 1 0"/>
                  <geom type="capsule" size="0.04" fromto="0 0 0 0 0 -0.4"/>
                  <body name="{s}_foot" pos="0 0 -0.4"><joint name="{s}_ankle" axis="0 1 0"/>
                    <geom type="sphere" size="0.02" pos="0.12 0 -0.04"/>
                    <geom type="sphere" size="0.02" pos="-0.04 0 -0.04"/>
                  </body></body></body></body>"#
        )
    };
    let arm = |s: &str, y: f64| {
        format!(
            r#"<body name="{s}_upper_arm" pos="0 {y} 0.35"><joint name="{s}_shoulder_pitch" axis="0 1 0"/>
              <geom type="capsule" size="0.04" fromto="0 0 0 0 0 -0.3"/>
              <body name="{s}_forearm" pos="0 0 -0.3"><joint name="{s}_elbow" axis="0 1 0"/>
                <geom type="capsule" size="0.03" fromto="0 0 0 0 0 -0.25"/>
                <body name="{s}_hand" pos="0 0 -0.25"><joint name="{s}_wrist" axis="1 0 0"/>
                  <geom type="sphere" size="0.04" pos="0 0 -0.06"/>
                </body></body></body>"#
        )
    };
    format!(
        r#"<mujoco model="stick"><compiler angle="radian"/><worldbody>
          <body name="base" pos="0 0 1"><freejoint/>
            <geom type="capsule" size="0.1" fromto="0 0 0 0 0 0.3"/>
            {}{}
            <body name="chest" pos="0 0 0.1"><joint name="waist_yaw" axis="0 0 1"/>
              {}{}
              <body name="head" pos="0 0 0.45"><joint name="neck" axis="0 0 1"/></body>
            </body>
          </body></worldbody></mujoco>"#,
        side("l", 0.1),
        side("r", -0.1),
        arm("l", 0.2),
        arm("r", -0.2)
    )
}

#[test]
fn a_stick_figure_gets_a_profile_from_primitives() {
    let model = RobotModel::from_mjcf_str(&stick_figure(), "stick.xml").unwrap();
    let proposed = propose_profile(&model, &[]).unwrap();
    println!("{}", proposed.toml);
    let profile =
        RetargetProfile::from_toml_str(&proposed.toml, "stick", &model, &joint_names()).unwrap();
    let name = |human: &str| {
        let k = profile
            .keypoints
            .iter()
            .find(|k| k.human_name == human)
            .unwrap();
        model.bodies[k.robot.body].name.clone()
    };
    for (human, body) in [
        ("pelvis", "base"),
        ("left_hip", "l_thigh_roll"),
        ("right_knee", "r_shin"),
        ("left_ankle", "l_foot"),
        ("spine3", "chest"),
        ("right_shoulder", "r_upper_arm"),
        ("left_elbow", "l_forearm"),
        ("right_wrist", "r_hand"),
    ] {
        assert_eq!(name(human), body, "{human}");
    }
    // the sole: 4 corners 5 mm above the foot spheres' bottom (z = -0.96 in the root frame)
    for side in &profile.feet {
        for p in side {
            let z = at_rest(&model, p.body, &p.offset).z;
            assert!((z - (-0.96 + 0.005)).abs() < 1e-9, "{z}");
        }
    }
    // every joint without a limit gets the stated default
    assert!(
        proposed
            .unmatched
            .iter()
            .any(|u| u.contains("velocity_limits: 16 of 16"))
    );
    let rp = RobotProfile::from_toml_str(&proposed.toml, "stick").unwrap();
    assert_eq!(rp.velocity_limits["l_knee"], 20.0);
}

#[test]
fn a_robot_without_legs_is_a_specific_error() {
    // an arm on a table: a chain along x, nothing on either side
    let text = r#"<mujoco model="arm"><worldbody><body name="base">
        <body name="link1" pos="0.1 0 0"><joint name="j1" axis="0 0 1"/>
          <body name="link2" pos="0.3 0 0"><joint name="j2" axis="0 1 0"/>
            <body name="link3" pos="0.3 0 0"><joint name="j3" axis="0 1 0"/></body>
          </body></body></body></worldbody></mujoco>"#;
    let model = RobotModel::from_mjcf_str(text, "arm.xml").unwrap();
    let err = propose_profile(&model, &[]).unwrap_err();
    let msg = err.to_string();
    println!("{msg}");
    assert!(
        matches!(&err, ProfileError::Unmatched { joint, robot, .. } if joint == "left_ankle" && robot == "arm"),
        "{err:?}"
    );
    assert!(msg.contains("a leg") && msg.contains("y > 0"), "{msg}");
    // one leg only (every body on the left): the right one is missing
    let one = text
        .replace("pos=\"0.3 0 0\"", "pos=\"0 0.1 -0.3\"")
        .replace("pos=\"0.1 0 0\"", "pos=\"0 0.1 -0.1\"");
    let model = RobotModel::from_mjcf_str(&one, "arm.xml").unwrap();
    let err = propose_profile(&model, &[]).unwrap_err();
    assert!(
        matches!(&err, ProfileError::Unmatched { joint, .. } if joint == "right_ankle"),
        "{err:?}"
    );
}

#[test]
fn one_file_serves_both_profile_readers() {
    // the G1's two built-in files concatenated: one profile file with both parts
    let text = format!(
        "{}\n{}",
        meshmimic_core::retarget::profile::G1_PROFILE_TOML,
        meshmimic_core::robot::G1_PROFILE
    );
    let g1 = RobotModel::g1();
    let r = RetargetProfile::from_toml_str(&text, "both", &g1, &joint_names()).unwrap();
    assert_eq!(r, RetargetProfile::g1(&g1, &joint_names()).unwrap());
    let p = RobotProfile::from_toml_str(&text, "both").unwrap();
    assert_eq!(p.velocity_limits["left_knee_joint"], 20.0);
    // a velocity table of the wrong type is still an error of the retarget reader
    let bad = format!(
        "{}\n[velocity_limits]\nx = \"fast\"\n",
        meshmimic_core::retarget::profile::G1_PROFILE_TOML
    );
    let e = RetargetProfile::from_toml_str(&bad, "bad", &g1, &joint_names()).unwrap_err();
    assert!(
        e.to_string().contains("velocity_limits") || e.to_string().contains("fast"),
        "{e}"
    );
}
