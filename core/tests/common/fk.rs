//! MuJoCo FK fixtures (tools/g1_fk_fixture.py, tools/t1_fk_fixture.py): body and joint names,
//! and per configuration the qpos with every body's xpos / xquat; comparison with our FK.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use meshmimic_core::robot::RobotModel;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

pub struct Config {
    pub root_pos: Vector3<f64>,
    pub root_quat: UnitQuaternion<f64>,
    /// hinge values in fixture joint order
    pub q: Vec<f64>,
    pub xpos: Vec<Vector3<f64>>,
    pub xquat: Vec<Quaternion<f64>>,
}

pub struct Fixture {
    pub bodies: Vec<String>,
    pub joints: Vec<String>,
    pub configs: Vec<Config>,
}

/// Parses a fixture's JSON text.
pub fn fixture(text: &str) -> Fixture {
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    let names = |k: &str| -> Vec<String> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap().to_owned())
            .collect()
    };
    let nums = |x: &serde_json::Value| -> Vec<f64> {
        x.as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_f64().unwrap())
            .collect()
    };
    let configs = v["configs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let qpos = nums(&c["qpos"]);
            Config {
                root_pos: Vector3::new(qpos[0], qpos[1], qpos[2]),
                root_quat: UnitQuaternion::from_quaternion(Quaternion::new(
                    qpos[3], qpos[4], qpos[5], qpos[6],
                )),
                q: qpos[7..].to_vec(),
                xpos: c["xpos"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| Vector3::from_iterator(nums(p)))
                    .collect(),
                xquat: c["xquat"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| {
                        let q = nums(p);
                        Quaternion::new(q[0], q[1], q[2], q[3])
                    })
                    .collect(),
            }
        })
        .collect();
    Fixture {
        bodies: names("bodies"),
        joints: names("joints"),
        configs,
    }
}

/// Joint values in `model` order from fixture order (by name; joints the model lacks are dropped).
pub fn model_q(model: &RobotModel, fx: &Fixture, q: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; model.nq()];
    for (name, &v) in fx.joints.iter().zip(q) {
        if let Some(j) = model.joint_index(name) {
            out[j] = v;
        }
    }
    out
}

pub fn quat_err(a: &UnitQuaternion<f64>, b: &Quaternion<f64>) -> f64 {
    let a = a.quaternion().coords;
    let b = b.coords;
    (a - b).amax().min((a + b).amax())
}

/// Max position / quaternion error over the fixture bodies that exist in `model`, asserted
/// within `tol`; returns the number of body poses compared.
pub fn compare_with_fixture(model: &RobotModel, fx: &Fixture, what: &str, tol: f64) -> usize {
    let mut compared = 0;
    let (mut ep, mut eq) = (0.0f64, 0.0f64);
    for c in &fx.configs {
        let q = model_q(model, fx, &c.q);
        let poses = model.fk(&c.root_pos, &c.root_quat, &q);
        for (k, name) in fx.bodies.iter().enumerate() {
            let Some(i) = model.body_index(name) else {
                continue;
            };
            ep = ep.max((poses[i].translation.vector - c.xpos[k]).amax());
            eq = eq.max(quat_err(&poses[i].rotation, &c.xquat[k]));
            compared += 1;
        }
    }
    println!("{what}: {compared} body poses, max |dp| = {ep:.2e} m, max |dq| = {eq:.2e}");
    assert!(ep <= tol, "{what}: position error {ep}");
    assert!(eq <= tol, "{what}: quaternion error {eq}");
    compared
}
