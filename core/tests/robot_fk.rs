//! Robot models: G1 FK vs MuJoCo (fixture from tools/g1_fk_fixture.py), the official MJCF/URDF through
//! our loaders, point Jacobians vs finite differences, MJCF/URDF parsing semantics, body-tree export.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use std::path::Path;

use meshmimic_core::robot::{Collider, JointKind, RobotError, RobotModel};
use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const REFERENCE: &str = "/work/shared/reference/unitree_g1";

#[path = "common/fk.rs"]
mod fk;
use fk::{compare_with_fixture as compare, quat_err};

fn fixture() -> fk::Fixture {
    fk::fixture(include_str!("fixtures/g1_fk.json"))
}

fn compare_with_fixture(model: &RobotModel, fx: &fk::Fixture, what: &str) -> usize {
    compare(model, fx, what, 1e-5)
}

#[test]
fn robot_g1_fk_matches_mujoco_fixture() {
    let fx = fixture();
    assert!(fx.configs.len() >= 26);
    let g1 = RobotModel::g1();
    let names: Vec<&str> = g1.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(
        names,
        fx.bodies.iter().map(String::as_str).collect::<Vec<_>>()
    );
    let jn: Vec<&str> = g1.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(jn, fx.joints.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(
        compare_with_fixture(&g1, &fx, "g1()"),
        30 * fx.configs.len()
    );
}

#[test]
fn robot_official_mjcf_and_urdf_match_fixture() {
    let dir = Path::new(REFERENCE);
    if !dir.is_dir() {
        println!("skipped: {REFERENCE} is absent");
        return;
    }
    let fx = fixture();
    let mjcf = RobotModel::load(&dir.join("g1_29dof_rev_1_0.xml")).unwrap();
    assert!(mjcf.floating);
    assert_eq!(mjcf.nq(), 29);
    assert_eq!(mjcf.bodies.len(), 30);
    assert_eq!(
        compare_with_fixture(&mjcf, &fx, "official MJCF"),
        30 * fx.configs.len()
    );
    // the official model's collision primitives: 4 foot spheres per foot, shoulder cylinders
    let foot = &mjcf.bodies[mjcf.body_index("left_ankle_roll_link").unwrap()];
    assert_eq!(foot.colliders.len(), 4);
    let sp = &mjcf.bodies[mjcf.body_index("left_shoulder_pitch_link").unwrap()];
    match &sp.colliders[..] {
        [Collider::Capsule { a, b, radius }] => {
            // cylinder size 0.03 0.025 at (0, 0.04, -0.01), local z turned onto x
            assert!((radius - 0.03).abs() < 1e-12);
            assert!(((a - b).norm() - 0.05).abs() < 1e-6);
            assert!(((a + b) / 2.0 - Vector3::new(0.0, 0.04, -0.01)).norm() < 1e-9);
            assert!((a - b).x.abs() > 0.0499);
        }
        other => panic!("shoulder colliders {other:?}"),
    }

    let urdf = RobotModel::load(&dir.join("g1_29dof_rev_1_0.urdf")).unwrap();
    assert!(urdf.floating);
    assert_eq!(urdf.nq(), 29);
    assert_eq!(urdf.bodies[0].name, "pelvis");
    let jn: Vec<&str> = urdf.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(jn, fx.joints.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(
        compare_with_fixture(&urdf, &fx, "official URDF"),
        30 * fx.configs.len()
    );
    for (a, b) in urdf.joints.iter().zip(&mjcf.joints) {
        // the URDF's wrist roll limits carry more digits (1.972222054 vs 1.97222)
        assert!(
            (a.range.0 - b.range.0).abs() < 1e-5 && (a.range.1 - b.range.1).abs() < 1e-5,
            "{}",
            a.name
        );
        assert_eq!(a.effort_limit, b.effort_limit, "{}", a.name);
    }
    let hip = &urdf.joints[urdf.joint_index("left_hip_roll_joint").unwrap()];
    assert_eq!(hip.velocity_limit, 20.0);
    let head = urdf.body_index("head_link").unwrap();
    assert!(urdf.bodies[head].joint.is_none());
    assert_eq!(
        urdf.bodies[urdf.bodies[head].parent.unwrap()].name,
        "torso_link"
    );
}

#[allow(
    clippy::approx_constant,
    reason = "published joint limits (README table), not approximations of pi"
)]
const G1_TABLE: [(&str, f64, f64); 29] = [
    ("left_hip_pitch_joint", -2.5307, 2.8798),
    ("left_hip_roll_joint", -0.5236, 2.9671),
    ("left_hip_yaw_joint", -2.7576, 2.7576),
    ("left_knee_joint", -0.087267, 2.8798),
    ("left_ankle_pitch_joint", -0.87267, 0.5236),
    ("left_ankle_roll_joint", -0.2618, 0.2618),
    ("right_hip_pitch_joint", -2.5307, 2.8798),
    ("right_hip_roll_joint", -2.9671, 0.5236),
    ("right_hip_yaw_joint", -2.7576, 2.7576),
    ("right_knee_joint", -0.087267, 2.8798),
    ("right_ankle_pitch_joint", -0.87267, 0.5236),
    ("right_ankle_roll_joint", -0.2618, 0.2618),
    ("waist_yaw_joint", -2.618, 2.618),
    ("waist_roll_joint", -0.52, 0.52),
    ("waist_pitch_joint", -0.52, 0.52),
    ("left_shoulder_pitch_joint", -3.0892, 2.6704),
    ("left_shoulder_roll_joint", -1.5882, 2.2515),
    ("left_shoulder_yaw_joint", -2.618, 2.618),
    ("left_elbow_joint", -1.0472, 2.0944),
    ("left_wrist_roll_joint", -1.97222, 1.97222),
    ("left_wrist_pitch_joint", -1.61443, 1.61443),
    ("left_wrist_yaw_joint", -1.61443, 1.61443),
    ("right_shoulder_pitch_joint", -3.0892, 2.6704),
    ("right_shoulder_roll_joint", -2.2515, 1.5882),
    ("right_shoulder_yaw_joint", -2.618, 2.618),
    ("right_elbow_joint", -1.0472, 2.0944),
    ("right_wrist_roll_joint", -1.97222, 1.97222),
    ("right_wrist_pitch_joint", -1.61443, 1.61443),
    ("right_wrist_yaw_joint", -1.61443, 1.61443),
];

#[test]
fn robot_g1_joint_table_and_profile() {
    let g1 = RobotModel::g1();
    assert_eq!(g1.name, "g1_29dof");
    assert!(g1.floating);
    assert_eq!(g1.nq(), 29);
    for (j, (joint, (name, lo, hi))) in g1.joints.iter().zip(G1_TABLE).enumerate() {
        assert_eq!(joint.name, name);
        assert_eq!(joint.kind, JointKind::Hinge);
        assert!(
            (joint.range.0 - lo).abs() < 1e-9 && (joint.range.1 - hi).abs() < 1e-9,
            "{name}"
        );
        assert_eq!(g1.joint_index(name), Some(j));
        assert_eq!(g1.bodies[joint.body].joint, Some(j));
        assert!(joint.effort_limit.is_finite() && joint.effort_limit > 0.0);
    }
    let v = |n: &str| g1.joints[g1.joint_index(n).unwrap()].velocity_limit;
    assert_eq!(v("left_hip_pitch_joint"), 32.0);
    assert_eq!(v("left_knee_joint"), 20.0);
    assert_eq!(v("left_ankle_pitch_joint"), 37.0);
    assert_eq!(v("right_wrist_yaw_joint"), 22.0);
    assert_eq!(
        g1.joints[g1.joint_index("left_knee_joint").unwrap()].effort_limit,
        139.0
    );
    assert_eq!(g1.bodies[0].name, "pelvis");
    assert!(
        (g1.total_mass() - 33.34).abs() < 0.01,
        "{}",
        g1.total_mass()
    );
    assert!(g1.bodies.iter().all(|b| !b.colliders.is_empty()));
}

fn bottom(c: &Collider) -> f64 {
    match c {
        Collider::Sphere { center, radius } => center.z - radius,
        Collider::Capsule { a, b, radius } => a.z.min(b.z) - radius,
    }
}

#[test]
fn robot_g1_soles_at_mesh_sole_height() {
    let g1 = RobotModel::g1();
    let poses = g1.fk(
        &Vector3::new(0.0, 0.0, 0.793),
        &UnitQuaternion::identity(),
        &[0.0; 29],
    );
    let cols = g1.world_colliders(&poses);
    for foot in ["left_ankle_roll_link", "right_ankle_roll_link"] {
        let b = g1.body_index(foot).unwrap();
        let z = cols
            .iter()
            .filter(|(i, _)| *i == b)
            .map(|(_, c)| bottom(c))
            .fold(f64::INFINITY, f64::min);
        // the official foot mesh's lowest point is 0.7-1.1 mm above the ground here
        assert!((z - 0.0009).abs() < 0.0005, "{foot}: sole at {z}");
    }
    let lowest = cols
        .iter()
        .map(|(_, c)| bottom(c))
        .fold(f64::INFINITY, f64::min);
    assert!(lowest > 0.0 && lowest < 0.0012, "{lowest}");
}

#[test]
fn robot_point_jacobian_matches_finite_differences() {
    let g1 = RobotModel::g1();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let h = 1e-6;
    for trial in 0..4 {
        let root_pos = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            0.8,
        );
        let root_quat = UnitQuaternion::from_scaled_axis(Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ));
        let q: Vec<f64> = g1
            .joints
            .iter()
            .map(|j| rng.random_range(j.range.0..j.range.1))
            .collect();
        let poses = g1.fk(&root_pos, &root_quat, &q);
        for body in [
            g1.body_index("left_ankle_roll_link").unwrap(),
            g1.body_index("right_wrist_yaw_link").unwrap(),
            0,
        ] {
            let local = Vector3::new(0.05, -0.02, 0.03);
            let p = poses[body].transform_point(&local.into()).coords;
            let jac = g1.point_jacobian(&poses, &q, body, &p);
            assert_eq!(jac.ncols(), 6 + g1.nq());
            let point = |rp: &Vector3<f64>, rq: &UnitQuaternion<f64>, q: &[f64]| -> Vector3<f64> {
                g1.fk(rp, rq, q)[body].transform_point(&local.into()).coords
            };
            let mut fd = nalgebra::Matrix3xX::zeros(6 + g1.nq());
            for k in 0..3 {
                let d = Vector3::ith(k, h);
                let col = (point(&(root_pos + d), &root_quat, &q)
                    - point(&(root_pos - d), &root_quat, &q))
                    / (2.0 * h);
                fd.set_column(k, &col);
                let rp = UnitQuaternion::from_scaled_axis(d) * root_quat;
                let rm = UnitQuaternion::from_scaled_axis(-d) * root_quat;
                let col = (point(&root_pos, &rp, &q) - point(&root_pos, &rm, &q)) / (2.0 * h);
                fd.set_column(3 + k, &col);
            }
            for j in 0..g1.nq() {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[j] += h;
                qm[j] -= h;
                let col = (point(&root_pos, &root_quat, &qp) - point(&root_pos, &root_quat, &qm))
                    / (2.0 * h);
                fd.set_column(6 + j, &col);
            }
            let rel = (&jac - &fd).norm() / jac.norm().max(1.0);
            assert!(
                rel <= 1e-6,
                "trial {trial} body {body}: relative error {rel}"
            );
            // joints off the chain are zero
            for (j, joint) in g1.joints.iter().enumerate() {
                let mut b = Some(body);
                let mut on_chain = false;
                while let Some(i) = b {
                    on_chain |= joint.body == i;
                    b = g1.bodies[i].parent;
                }
                if !on_chain {
                    assert_eq!(jac.column(6 + j).norm(), 0.0);
                }
            }
        }
    }
}

fn mjcf(body: &str) -> String {
    format!("<mujoco><worldbody>{body}</worldbody></mujoco>")
}

fn close(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    (a - b).norm() < 1e-9
}

#[test]
fn robot_mjcf_degree_default_and_euler() {
    // no <compiler>: MuJoCo's default angle unit is degree
    let m = RobotModel::from_mjcf_str(
        &mjcf(
            r#"<body name="a" euler="0 0 90"><joint name="j" range="-90 45"/><geom size="0.1"/>
                 <body name="b" pos="1 0 0" axisangle="1 0 0 90"><joint name="s" type="slide" axis="0 2 0" range="-1 1"/></body>
               </body>"#,
        ),
        "t",
    )
    .unwrap();
    assert!(!m.floating);
    assert_eq!(m.nq(), 2);
    let j = &m.joints[0];
    assert!((j.range.0 + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!((j.range.1 - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    assert!(close(&j.axis, &Vector3::z()));
    assert_eq!(m.joints[1].range, (-1.0, 1.0)); // slide: not an angle
    assert!(close(&m.joints[1].axis, &Vector3::y()));
    assert!(close(&(m.bodies[0].quat * Vector3::x()), &Vector3::y()));
    assert!(close(&(m.bodies[1].quat * Vector3::y()), &Vector3::z()));
    assert_eq!(m.joints[0].effort_limit, f64::INFINITY);

    // radian + intrinsic xyz euler (MuJoCo default eulerseq): R = Rx(a)·Ry(b)·Rz(c)
    let (a, b, c) = (0.3, -0.7, 1.1);
    let m = RobotModel::from_mjcf_str(
        &format!(
            r#"<mujoco><compiler angle="radian"/><worldbody><body euler="{a} {b} {c}"/></worldbody></mujoco>"#
        ),
        "t",
    )
    .unwrap();
    let expect = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c);
    assert!(m.bodies[0].quat.angle_to(&expect) < 1e-12);
    // extrinsic XYZ: R = Rz(c)·Ry(b)·Rx(a)
    let m = RobotModel::from_mjcf_str(
        &format!(
            r#"<mujoco><compiler angle="radian" eulerseq="XYZ"/><worldbody><body euler="{a} {b} {c}"/></worldbody></mujoco>"#
        ),
        "t",
    )
    .unwrap();
    let expect = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a);
    assert!(m.bodies[0].quat.angle_to(&expect) < 1e-12);
    // xyaxes and zaxis
    let m = RobotModel::from_mjcf_str(
        &mjcf(r#"<body xyaxes="0 1 0 -1 0 0"><body zaxis="1 0 0"/></body>"#),
        "t",
    )
    .unwrap();
    assert!(close(&(m.bodies[0].quat * Vector3::x()), &Vector3::y()));
    assert!(close(&(m.bodies[0].quat * Vector3::z()), &Vector3::z()));
    assert!(close(&(m.bodies[1].quat * Vector3::z()), &Vector3::x()));
}

#[test]
fn robot_mjcf_geoms_and_visual_skip() {
    let m = RobotModel::from_mjcf_str(
        &mjcf(
            r#"<body name="a"><freejoint/><inertial pos="0 0 0" mass="2.5" diaginertia="1 1 1"/>
                 <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.05"/>
                 <geom type="cylinder" pos="1 0 0" quat="0.7071068 0 0.7071068 0" size="0.1 0.2"/>
                 <geom type="sphere" pos="0 1 0" size="0.02" contype="0" conaffinity="0"/>
                 <geom type="box" size="1 1 1"/><geom type="mesh" mesh="m"/><geom mesh="m"/>
                 <geom pos="0 0 2" size="0.01"/>
               </body>"#,
        ),
        "t",
    )
    .unwrap();
    assert!(m.floating);
    assert_eq!(m.nq(), 0);
    assert_eq!(m.bodies[0].mass, 2.5);
    let c = &m.bodies[0].colliders;
    assert_eq!(c.len(), 3, "{c:?}");
    assert_eq!(
        c[0],
        Collider::Capsule {
            a: Vector3::zeros(),
            b: Vector3::new(0.0, 0.0, -0.3),
            radius: 0.05
        }
    );
    match &c[1] {
        Collider::Capsule { a, b, radius } => {
            assert_eq!(*radius, 0.1);
            // local z turned onto +x
            assert!((a - Vector3::new(0.8, 0.0, 0.0)).norm() < 1e-6, "{a}");
            assert!((b - Vector3::new(1.2, 0.0, 0.0)).norm() < 1e-6, "{b}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        c[2],
        Collider::Sphere {
            center: Vector3::new(0.0, 0.0, 2.0),
            radius: 0.01
        }
    );
}

#[test]
fn robot_mjcf_default_classes_and_childclass() {
    let text = r#"<mujoco>
      <compiler angle="radian"/>
      <default>
        <joint axis="0 1 0" range="-1 1" actuatorfrcrange="-10 10"/>
        <geom type="capsule" size="0.03 0.1"/>
        <default class="leg">
          <joint range="-2 2"/>
          <default class="foot"><geom type="sphere" size="0.07" contype="0" conaffinity="0"/></default>
        </default>
        <default class="arm"><joint axis="1 0 0" limited="false"/></default>
      </default>
      <worldbody>
        <body name="root">
          <geom/>
          <body name="thigh" childclass="leg">
            <joint name="hip"/>
            <geom class="foot"/>
            <body name="shin"><joint name="knee" class="arm"/><geom class="foot" contype="1"/></body>
          </body>
          <body name="upper"><joint name="shoulder" axis="0 0 1"/></body>
        </body>
      </worldbody></mujoco>"#;
    let m = RobotModel::from_mjcf_str(text, "t").unwrap();
    let names: Vec<&str> = m.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["root", "thigh", "shin", "upper"]);
    assert_eq!(m.bodies[2].parent, Some(1));
    assert_eq!(m.bodies[3].parent, Some(0));
    let j = |n: &str| &m.joints[m.joint_index(n).unwrap()];
    assert_eq!(j("hip").range, (-2.0, 2.0));
    assert!(close(&j("hip").axis, &Vector3::y()));
    assert_eq!(j("hip").effort_limit, 10.0);
    assert_eq!(j("knee").range, (f64::NEG_INFINITY, f64::INFINITY));
    assert!(close(&j("knee").axis, &Vector3::x()));
    assert_eq!(j("shoulder").range, (-1.0, 1.0));
    assert!(close(&j("shoulder").axis, &Vector3::z()));
    // main class geom: capsule 0.03 x half-length 0.1 along z
    assert_eq!(
        m.bodies[0].colliders,
        [Collider::Capsule {
            a: Vector3::new(0.0, 0.0, -0.1),
            b: Vector3::new(0.0, 0.0, 0.1),
            radius: 0.03
        }]
    );
    // foot class is visual only unless overridden
    assert!(m.bodies[1].colliders.is_empty());
    assert_eq!(
        m.bodies[2].colliders,
        [Collider::Sphere {
            center: Vector3::zeros(),
            radius: 0.07
        }]
    );
}

#[test]
fn robot_mjcf_errors_name_element_and_attribute() {
    let err = RobotModel::from_mjcf_str(
        &mjcf(r#"<body><joint name="elbow" range="-1 x"/></body>"#),
        "arm.xml",
    )
    .unwrap_err();
    match &err {
        RobotError::BadAttribute {
            file,
            element,
            attribute,
            found,
            ..
        } => {
            assert_eq!(file, "arm.xml");
            assert!(
                element.contains("joint") && element.contains("elbow"),
                "{element}"
            );
            assert_eq!(attribute, "range");
            assert_eq!(found, "-1 x");
        }
        other => panic!("{other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("arm.xml") && msg.contains("range") && msg.contains("elbow"),
        "{msg}"
    );

    let err = RobotModel::from_mjcf_str(&mjcf(r#"<body pos="0 0"/>"#), "t").unwrap_err();
    assert!(
        matches!(&err, RobotError::BadAttribute { attribute, .. } if attribute == "pos"),
        "{err}"
    );
    let err = RobotModel::from_mjcf_str(
        &mjcf(r#"<body><geom type="sphere" size="abc"/></body>"#),
        "t",
    )
    .unwrap_err();
    assert!(
        matches!(&err, RobotError::BadAttribute { attribute, .. } if attribute == "size"),
        "{err}"
    );

    let err = RobotModel::from_mjcf_str(
        &mjcf(r#"<body><joint name="neck" type="ball"/></body>"#),
        "t",
    )
    .unwrap_err();
    assert!(matches!(err, RobotError::Unsupported { .. }), "{err}");
    assert!(
        err.to_string().contains("ball joints not supported"),
        "{err}"
    );

    let err = RobotModel::from_mjcf_str(&mjcf(r#"<body><body><freejoint/></body></body>"#), "t")
        .unwrap_err();
    assert!(matches!(err, RobotError::Unsupported { .. }), "{err}");
    let err = RobotModel::from_mjcf_str("<mujoco><worldbody><body></worldbody></mujoco>", "t")
        .unwrap_err();
    assert!(matches!(err, RobotError::Xml { .. }), "{err}");
    let err = RobotModel::from_mjcf_str(&mjcf(""), "t").unwrap_err();
    assert!(matches!(err, RobotError::Structure { .. }), "{err}");
}

#[test]
fn robot_urdf_rpy_and_structure() {
    let (r, p, y) = (0.4, -0.3, 1.2);
    let text = format!(
        r#"<robot name="arm">
          <link name="world"/>
          <link name="base"><inertial><mass value="3"/></inertial>
            <collision><origin xyz="0 0 0.5" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1" length="0.4"/></geometry></collision>
            <collision><geometry><mesh filename="x.stl"/></geometry></collision>
          </link>
          <link name="upper"><collision><origin xyz="0 0 1"/><geometry><sphere radius="0.2"/></geometry></collision></link>
          <link name="tool"/>
          <joint name="fix" type="fixed"><parent link="world"/><child link="base"/><origin xyz="1 2 3"/></joint>
          <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
            <origin xyz="0.1 0.2 0.3" rpy="{r} {p} {y}"/><axis xyz="0 0 2"/><limit lower="-1" upper="2" effort="5" velocity="7"/></joint>
          <joint name="j2" type="prismatic"><parent link="upper"/><child link="tool"/><limit lower="0" upper="0.5" effort="100" velocity="1"/></joint>
        </robot>"#
    );
    let m = RobotModel::from_urdf_str(&text, "arm.urdf").unwrap();
    assert!(!m.floating);
    let names: Vec<&str> = m.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["base", "upper", "tool"]);
    assert_eq!(m.bodies[0].pos, Vector3::new(1.0, 2.0, 3.0));
    assert_eq!(m.bodies[0].joint, None);
    assert_eq!(m.bodies[0].mass, 3.0);
    let expect = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), y)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
    assert!(m.bodies[1].quat.angle_to(&expect) < 1e-12);
    let j1 = &m.joints[0];
    assert_eq!(
        (j1.kind, j1.range, j1.effort_limit, j1.velocity_limit),
        (JointKind::Hinge, (-1.0, 2.0), 5.0, 7.0)
    );
    assert!(close(&j1.axis, &Vector3::z()));
    let j2 = &m.joints[1];
    assert_eq!(j2.kind, JointKind::Slide);
    assert!(close(&j2.axis, &Vector3::x())); // URDF default axis
    // cylinder along the collision origin's z (turned onto x)
    match &m.bodies[0].colliders[..] {
        [Collider::Capsule { a, b, radius }] => {
            assert_eq!(*radius, 0.1);
            assert!((a - Vector3::new(-0.2, 0.0, 0.5)).norm() < 1e-9, "{a}");
            assert!((b - Vector3::new(0.2, 0.0, 0.5)).norm() < 1e-9, "{b}");
        }
        other => panic!("{other:?}"),
    }
    // FK: hinge about the child frame's z at the joint origin, then the slide along x
    let poses = m.fk(&Vector3::zeros(), &UnitQuaternion::identity(), &[0.5, 0.25]);
    let base = Isometry3::translation(1.0, 2.0, 3.0);
    let upper = base
        * Isometry3::from_parts(nalgebra::Translation3::new(0.1, 0.2, 0.3), expect)
        * Isometry3::rotation(Vector3::z() * 0.5);
    assert!((poses[1].to_homogeneous() - upper.to_homogeneous()).norm() < 1e-12);
    let tool = upper * Isometry3::translation(0.25, 0.0, 0.0);
    assert!((poses[2].to_homogeneous() - tool.to_homogeneous()).norm() < 1e-12);

    // floating root, continuous joint, bad number
    let m = RobotModel::from_urdf_str(
        r#"<robot name="r"><link name="a"/><link name="b"/>
           <joint name="c" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/></joint></robot>"#,
        "r.urdf",
    )
    .unwrap();
    assert!(m.floating);
    assert_eq!(m.joints[0].range, (f64::NEG_INFINITY, f64::INFINITY));
    let err = RobotModel::from_urdf_str(
        r#"<robot name="r"><link name="a"/><link name="b"/>
           <joint name="c" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 q"/></joint></robot>"#,
        "r.urdf",
    )
    .unwrap_err();
    assert!(
        matches!(&err, RobotError::BadAttribute { attribute, .. } if attribute == "xyz"),
        "{err}"
    );
}

fn random_config(
    model: &RobotModel,
    rng: &mut ChaCha8Rng,
) -> (Vector3<f64>, UnitQuaternion<f64>, Vec<f64>) {
    let root_pos = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(0.5..1.0),
    );
    let root_quat = UnitQuaternion::from_quaternion(Quaternion::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ));
    let q = model
        .joints
        .iter()
        .map(|j| rng.random_range(j.range.0..j.range.1))
        .collect();
    (root_pos, root_quat, q)
}

#[test]
fn robot_mjcf_body_tree_round_trip() {
    let g1 = RobotModel::g1();
    let tree = g1.mjcf_body_tree();
    assert!(tree.contains(r#"<freejoint name="floating_base_joint"/>"#));
    let scene = format!(
        "<mujoco model=\"scene\"><compiler angle=\"radian\"/><worldbody>\n\
         <geom name=\"floor\" type=\"plane\" size=\"5 5 0.1\" contype=\"1\" conaffinity=\"1\"/>\n{tree}</worldbody></mujoco>\n"
    );
    let back = RobotModel::from_mjcf_str(&scene, "scene.xml").unwrap();
    assert_eq!(back.bodies.len(), g1.bodies.len());
    assert!(back.floating);
    for (a, b) in back.joints.iter().zip(&g1.joints) {
        assert_eq!(
            (&a.name, a.range, a.effort_limit),
            (&b.name, b.range, b.effort_limit)
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (rp, rq, q) = random_config(&g1, &mut rng);
    let pa = g1.fk(&rp, &rq, &q);
    let pb = back.fk(&rp, &rq, &q);
    for (a, b) in pa.iter().zip(&pb) {
        assert!((a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-12);
    }
    for (a, b) in g1.bodies.iter().zip(&back.bodies) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.colliders.len(), b.colliders.len());
    }

    if std::env::var("MESHMIMIC_MUJOCO").as_deref() != Ok("1") {
        println!("MuJoCo check skipped (set MESHMIMIC_MUJOCO=1)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.xml");
    std::fs::write(&path, &scene).unwrap();
    let qpos: Vec<f64> = [rp.x, rp.y, rp.z, rq.w, rq.i, rq.j, rq.k]
        .into_iter()
        .chain(q.iter().copied())
        .collect();
    let qpos_text = qpos
        .iter()
        .map(|v| format!("{v:.17e}"))
        .collect::<Vec<_>>()
        .join(",");
    let script = "import sys, json, mujoco\n\
        m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)\n\
        d.qpos[:] = [float(x) for x in sys.argv[2].split(',')]\n\
        mujoco.mj_kinematics(m, d)\n\
        print(json.dumps({'nq': int(m.nq), 'nbody': int(m.nbody), \
        'names': [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, m.nbody)], \
        'xpos': d.xpos[1:].tolist(), 'xquat': d.xquat[1:].tolist()}))\n";
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&path)
        .arg(&qpos_text)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["nq"], 36);
    assert_eq!(v["nbody"], 31);
    for (i, body) in g1.bodies.iter().enumerate() {
        assert_eq!(v["names"][i].as_str().unwrap(), body.name);
        let p = Vector3::from_iterator((0..3).map(|k| v["xpos"][i][k].as_f64().unwrap()));
        let w = |k: usize| v["xquat"][i][k].as_f64().unwrap();
        let quat = Quaternion::new(w(0), w(1), w(2), w(3));
        assert!(
            (pa[i].translation.vector - p).amax() < 1e-9,
            "{}",
            body.name
        );
        assert!(quat_err(&pa[i].rotation, &quat) < 1e-9, "{}", body.name);
    }
    println!("MuJoCo loaded the body tree: nq 36, FK equal");
}
