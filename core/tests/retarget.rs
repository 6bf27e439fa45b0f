//! MeshRetarget on the synthetic scenes' true motions and terrain: the hard constraints
//! hold (penetration, limits, stance), the hands reach the boxes, and the analytic
//! gradient of the objective equals finite differences.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use meshmimic_core::retarget::{
    HumanMotion, RetargetProblem, RetargetProfile, RetargetSettings, Retargeter, RobotConfig,
    SynthInputs, TerrainSdf, robot_quality,
};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::synth::SceneKind;
use nalgebra::{UnitQuaternion, Vector3};
use std::sync::Arc;

#[test]
fn constraints_hold_on_every_scene_and_hands_reach_the_boxes() {
    let mut table = Vec::new();
    for kind in SceneKind::ALL {
        let inputs = SynthInputs::new(kind);
        let robot = RobotModel::g1();
        let profile = RetargetProfile::g1(&robot, &inputs.joint_names).unwrap();
        let r = inputs.retarget(&robot, &profile, RetargetSettings::default());
        let q = robot_quality(&r.problem, &r.configs());
        let fps = r.frames.len() as f64 / (r.solve_ms / 1e3);
        table.push(format!(
            "{:6} frames {:3} fps {:6.0} pen {:.4} skate {:.4} viol {}/{} hand {:?}/{:?} kp {:.3} slack {:.4}",
            kind.name(),
            r.frames.len(),
            fps,
            q.common.penetration_max_m,
            q.common.foot_skate_m,
            q.joint_limit_violations,
            q.velocity_limit_violations,
            q.hand_contact_frames,
            q.hand_contact_distance_mean_m,
            q.keypoint_error_mean_m,
            r.frames.iter().map(|f| f.slack).sum::<f64>(),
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
    let inputs = SynthInputs::new(SceneKind::Jb1);
    let robot = RobotModel::g1();
    let profile = RetargetProfile::g1(&robot, &inputs.joint_names).unwrap();
    let human = HumanMotion {
        fps: 30.0,
        joints: &inputs.joints,
        contacts: &inputs.contacts,
    };
    let problem = Arc::new(RetargetProblem::new(
        robot,
        profile,
        RetargetSettings::default(),
        TerrainSdf::new(&inputs.pieces),
        &inputs.mesh,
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
