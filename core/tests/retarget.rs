//! MeshRetarget on the synthetic scenes' true motions and terrain: the hard constraints
//! hold (penetration, limits, stance), the hands reach the boxes, and the analytic
//! gradient of the objective equals finite differences.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use meshmimic_core::retarget::terrain::{pieces_mesh, synth_pieces};
use meshmimic_core::retarget::{
    RetargetProfile, RetargetSettings, Retargeter, RobotConfig, retarget, robot_quality,
};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::skeleton::BODY_JOINT_NAMES as JOINT_NAMES;
use meshmimic_core::synth::body::BodyModel;
use meshmimic_core::synth::{SceneKind, scene_motion};
use nalgebra::{UnitQuaternion, Vector3};
use std::sync::Arc;

fn joint_names() -> Vec<String> {
    JOINT_NAMES.iter().map(|s| s.to_string()).collect()
}

struct Case {
    retarget: meshmimic_core::retarget::Retarget,
}

fn run_scene(kind: SceneKind) -> Case {
    let body = BodyModel::new();
    let m = scene_motion(kind, &body);
    let pieces = synth_pieces(&m.terrain);
    let mesh = pieces_mesh(&pieces);
    let joints: Vec<Vec<Vector3<f64>>> = m
        .poses
        .iter()
        .map(|p| p.position.iter().map(|x| x.coords).collect())
        .collect();
    let robot = RobotModel::g1();
    let profile = RetargetProfile::g1(&robot, &joint_names()).unwrap();
    let r = retarget(
        robot,
        profile,
        RetargetSettings::default(),
        &pieces,
        &mesh,
        &joints,
        &m.contacts,
        30.0,
        &mut |_| {},
    );
    Case { retarget: r }
}

#[test]
fn constraints_hold_on_every_scene_and_hands_reach_the_boxes() {
    let mut table = Vec::new();
    for kind in SceneKind::ALL {
        let c = run_scene(kind);
        let q = robot_quality(&c.retarget.problem, &c.retarget.configs());
        let fps = c.retarget.frames.len() as f64 / (c.retarget.solve_ms / 1e3);
        table.push(format!(
            "{:6} frames {:3} fps {:6.0} pen {:.4} skate {:.4} viol {}/{} hand {:?}/{:?} kp {:.3} slack {:.4}",
            kind.name(),
            c.retarget.frames.len(),
            fps,
            q.common.penetration_max_m,
            q.common.foot_skate_m,
            q.joint_limit_violations,
            q.velocity_limit_violations,
            q.hand_contact_frames,
            q.hand_contact_distance_mean_m,
            q.keypoint_error_mean_m,
            c.retarget.frames.iter().map(|f| f.slack).sum::<f64>(),
        ));
        assert!(
            q.common.penetration_max_m <= 0.01,
            "{}: {table:#?}",
            kind.name()
        );
        assert!(
            q.common.foot_skate_m <= 0.005,
            "{}: {table:#?}",
            kind.name()
        );
        assert_eq!(q.joint_limit_violations, 0, "{}", kind.name());
        assert_eq!(q.velocity_limit_violations, 0, "{}", kind.name());
        for h in 0..2 {
            if q.hand_contact_frames[h] > 0 {
                assert!(
                    q.hand_contact_distance_mean_m[h] <= 0.03,
                    "{}: hand {h}: {table:#?}",
                    kind.name()
                );
            }
        }
    }
    println!("{}", table.join("\n"));
}

#[test]
fn objective_gradient_matches_finite_differences() {
    let body = BodyModel::new();
    let m = scene_motion(SceneKind::Jb1, &body);
    let pieces = synth_pieces(&m.terrain);
    let mesh = pieces_mesh(&pieces);
    let joints: Vec<Vec<Vector3<f64>>> = m
        .poses
        .iter()
        .map(|p| p.position.iter().map(|x| x.coords).collect())
        .collect();
    let robot = RobotModel::g1();
    let profile = RetargetProfile::g1(&robot, &joint_names()).unwrap();
    let terrain = meshmimic_core::retarget::TerrainSdf::new(&pieces);
    let human = meshmimic_core::retarget::HumanMotion {
        fps: 30.0,
        joints: &joints,
        contacts: &m.contacts,
    };
    let problem = Arc::new(meshmimic_core::retarget::RetargetProblem::new(
        robot,
        profile,
        RetargetSettings::default(),
        terrain,
        &mesh,
        &human,
    ));
    let mut solver = Retargeter::new(problem.clone());
    // Solve frame 0 and a few iterations of frame 1, so smoothness is active too.
    while solver.frame() < 1 {
        solver.step();
    }
    solver.step();
    let mut c = solver.current().clone();
    for (i, q) in c.q.iter_mut().enumerate() {
        *q += 0.05 * ((i as f64) * 0.7).sin();
    }
    let (_, g) = solver.objective_and_gradient(&c);
    let perturbed = |k: usize, h: f64| -> RobotConfig {
        let mut p = c.clone();
        match k {
            0..3 => p.root_pos[k] += h,
            3..6 => {
                let mut w = Vector3::zeros();
                w[k - 3] = h;
                p.root_rot = UnitQuaternion::from_scaled_axis(w) * p.root_rot;
            }
            _ => p.q[k - 6] += h,
        }
        p
    };
    let h = 1e-6;
    for k in 0..g.len() {
        let (fp, _) = solver.objective_and_gradient(&perturbed(k, h));
        let (fm, _) = solver.objective_and_gradient(&perturbed(k, -h));
        let fd = (fp - fm) / (2.0 * h);
        let scale = g.amax().max(1e-8);
        assert!(
            (fd - g[k]).abs() <= 1e-5 * scale + 1e-9,
            "variable {k}: analytic {} vs finite difference {fd}",
            g[k]
        );
    }
}
