//! MeshRetarget on the synthetic scenes' true motions and terrain: the hard constraints
//! hold (penetration, limits, stance), the hands reach the boxes, and the analytic
//! gradient of the objective equals finite differences.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use meshmimic_core::retarget::{
    HumanMotion, RetargetProblem, RetargetProfile, RetargetSettings, Retargeter, RobotConfig,
    TerrainSdf, robot_quality_tracked,
};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::synth::{SceneKind, SynthInputs};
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
        let q = robot_quality_tracked(&r.problem, &r.configs(), &inputs.joints);
        let feet = q.tracking.clone().unwrap();
        let fps = r.frames.len() as f64 / (r.solve_ms / 1e3);
        table.push(format!(
            "{:6} frames {:3} fps {:6.0} pen {:.4} skate {:.4} viol {}/{} hand {:?}/{:?} kp {:.3} slack {:.4} qp {}/{} clarabel; stance feet from the person's {:.3?} mean {:.3?} max; frames at a limit {} ({})",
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
            r.qp_fallbacks,
            r.qp_solves,
            feet.feet_stance_horizontal_mean_m,
            feet.feet_stance_horizontal_max_m,
            q.joint_limit_frames,
            {
                let mut per: Vec<(usize, &str)> = q
                    .joint_limit_frames_per_joint
                    .iter()
                    .zip(&robot.joints)
                    .map(|(n, j)| (*n, j.name.as_str()))
                    .filter(|(n, _)| *n > 0)
                    .collect();
                per.sort_by_key(|p| std::cmp::Reverse(p.0));
                per.iter()
                    .take(3)
                    .map(|(n, j)| format!("{j} {n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            },
        ));
        // The robot stands where the person stood (the targets' support correction): the
        // scaling about the pelvis alone put the feet 8–40 cm off on real motion.
        for f in 0..2 {
            assert!(
                feet.feet_stance_horizontal_mean_m[f] <= 0.05,
                "{}: foot {f}: {table:#?}",
                kind.name()
            );
        }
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
    // Frame 1 has a foot in stance, so the flat-sole term is in the objective too.
    assert!(problem.stance[1].iter().any(|s| *s));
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

mod dense_qp {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };
    use meshmimic_core::retarget::qp::{DenseQp, QpError, QpSettings};
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn csc(d: &DMatrix<f64>) -> CscMatrix<f64> {
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..d.ncols() {
            for r in 0..d.nrows() {
                if d[(r, c)] != 0.0 {
                    rowval.push(r);
                    nzval.push(d[(r, c)]);
                }
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(d.nrows(), d.ncols(), colptr, rowval, nzval)
    }

    /// The same QP by clarabel at tight tolerances (the reference).
    fn clarabel(qp: &DenseQp) -> DVector<f64> {
        let n = qp.n();
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for r in 0..qp.a.nrows() {
            let a: Vec<f64> = qp.a.row(r).iter().copied().collect();
            if qp.row_hi[r].is_finite() {
                rows.push((a.clone(), qp.row_hi[r]));
            }
            if qp.row_lo[r].is_finite() {
                rows.push((a.iter().map(|v| -v).collect(), -qp.row_lo[r]));
            }
        }
        for i in 0..n {
            let mut e = vec![0.0; n];
            if qp.ub[i].is_finite() {
                e[i] = 1.0;
                rows.push((e.clone(), qp.ub[i]));
            }
            if qp.lb[i].is_finite() {
                e[i] = -1.0;
                rows.push((e, -qp.lb[i]));
            }
        }
        let m = rows.len();
        let dense_a = DMatrix::from_fn(m, n, |r, c| rows[r].0[c]);
        let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let mut p_upper = qp.p.clone();
        for j in 0..n {
            for i in j + 1..n {
                p_upper[(i, j)] = 0.0;
            }
        }
        let pm = csc(&p_upper);
        let am = csc(&dense_a);
        let q: Vec<f64> = qp.q.iter().copied().collect();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-11)
            .tol_gap_rel(1e-11)
            .tol_feas(1e-11)
            .tol_ktratio(1e-10)
            .build()
            .unwrap();
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let mut s = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).unwrap();
        s.solve();
        assert!(
            matches!(
                s.solution.status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            ),
            "{:?}",
            s.solution.status
        );
        DVector::from_vec(s.solution.x.clone())
    }

    /// A random strictly convex QP with a known feasible point; some rows two-sided, some
    /// one-sided; some bounds infinite, some fixed (lb = ub); some rows repeated (linearly
    /// dependent, like the stance rows).
    fn random_qp(rng: &mut ChaCha8Rng) -> DenseQp {
        let n = rng.random_range(2..40);
        let m = rng.random_range(0..60);
        let b = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
        let p = b.transpose() * &b + DMatrix::identity(n, n) * 1e-3;
        let q = DVector::from_fn(n, |_, _| rng.random_range(-10.0..10.0));
        let x0 = DVector::from_fn(n, |_, _| rng.random_range(-0.3..0.3));
        let mut a = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
        if m > 2 {
            let r0 = a.row(0).clone_owned();
            a.row_mut(1).copy_from(&r0);
        }
        let ax = &a * &x0;
        let (mut row_lo, mut row_hi) = (Vec::new(), Vec::new());
        for r in 0..m {
            let w = rng.random_range(0.0..0.2);
            match rng.random_range(0..4) {
                0 => {
                    row_lo.push(f64::NEG_INFINITY);
                    row_hi.push(ax[r] + w);
                }
                1 => {
                    row_lo.push(ax[r] - w);
                    row_hi.push(f64::INFINITY);
                }
                _ => {
                    row_lo.push(ax[r] - w);
                    row_hi.push(ax[r] + w);
                }
            }
        }
        let (mut lb, mut ub) = (Vec::new(), Vec::new());
        for i in 0..n {
            let w = rng.random_range(0.0..0.3);
            match rng.random_range(0..6) {
                0 => {
                    lb.push(f64::NEG_INFINITY);
                    ub.push(f64::INFINITY);
                }
                1 => {
                    lb.push(x0[i]);
                    ub.push(x0[i]);
                }
                _ => {
                    lb.push(x0[i] - w);
                    ub.push(x0[i] + w);
                }
            }
        }
        DenseQp {
            p,
            q,
            a,
            row_lo,
            row_hi,
            lb,
            ub,
        }
    }

    #[test]
    fn agrees_with_clarabel_on_random_qps_and_satisfies_kkt() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut max_iterations = 0;
        let settings = QpSettings::default();
        for case in 0..300 {
            let qp = random_qp(&mut rng);
            let sol = qp
                .solve(&settings)
                .unwrap_or_else(|e| panic!("case {case}: {e}"));
            let reference = clarabel(&qp);
            let scale = 1.0 + reference.amax();
            let err = (&sol.x - &reference).amax();
            assert!(
                err <= 1e-6 * scale,
                "case {case}: |x − x_clarabel| = {err}; objective {} vs {}, violation {} vs {}",
                qp.objective(&sol.x),
                qp.objective(&reference),
                qp.violation(&sol.x),
                qp.violation(&reference)
            );
            assert!(
                qp.violation(&sol.x) <= 1e-8,
                "case {case}: violation {}",
                qp.violation(&sol.x)
            );
            assert!(
                qp.objective(&sol.x)
                    <= qp.objective(&reference) + 1e-7 * (1.0 + qp.objective(&reference).abs())
            );
            // KKT: stationarity, and each multiplier only on an active side.
            let stat = &qp.p * &sol.x + &qp.q + qp.a.tr_mul(&sol.row_dual) + &sol.bound_dual;
            assert!(
                stat.amax() <= 1e-6 * (1.0 + qp.q.amax()),
                "case {case}: stationarity {}",
                stat.amax()
            );
            let ax = &qp.a * &sol.x;
            for r in 0..qp.a.nrows() {
                // Complementarity: a multiplier only where its side is (nearly) active.
                let y = sol.row_dual[r];
                let gap = if y == 0.0 {
                    0.0
                } else if y > 0.0 {
                    y * (qp.row_hi[r] - ax[r])
                } else {
                    -y * (ax[r] - qp.row_lo[r])
                };
                assert!(
                    gap.abs() <= 1e-7,
                    "case {case} row {r}: y {y}, y·slack {gap}"
                );
            }
            max_iterations = max_iterations.max(sol.iterations);
        }
        assert!(max_iterations <= 40, "{max_iterations}");
    }

    #[test]
    fn unconstrained_and_box_only_problems_have_closed_form_answers() {
        // min ½‖x‖² − 1ᵀx: x = 1; with x ≤ 0.5 componentwise: x = 0.5.
        let n = 5;
        let mut qp = DenseQp {
            p: DMatrix::identity(n, n),
            q: DVector::from_element(n, -1.0),
            a: DMatrix::zeros(0, n),
            row_lo: vec![],
            row_hi: vec![],
            lb: vec![f64::NEG_INFINITY; n],
            ub: vec![f64::INFINITY; n],
        };
        let x = qp.solve(&QpSettings::default()).unwrap().x;
        assert!((x - DVector::from_element(n, 1.0)).amax() < 1e-9);
        qp.ub = vec![0.5; n];
        let s = qp.solve(&QpSettings::default()).unwrap();
        assert!((s.x - DVector::from_element(n, 0.5)).amax() < 1e-7);
        // The bound's multiplier is the gradient it holds back: 1 − 0.5.
        assert!((s.bound_dual - DVector::from_element(n, 0.5)).amax() < 1e-6);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let good = DenseQp {
            p: DMatrix::identity(2, 2),
            q: DVector::zeros(2),
            a: DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            row_lo: vec![0.0],
            row_hi: vec![1.0],
            lb: vec![-1.0; 2],
            ub: vec![1.0; 2],
        };
        let s = QpSettings::default();
        assert!(good.solve(&s).is_ok());
        let mut bad = good.clone();
        bad.q = DVector::zeros(3);
        assert!(matches!(bad.solve(&s), Err(QpError::Dimensions(_))));
        let mut bad = good.clone();
        bad.row_hi = vec![];
        assert!(matches!(bad.solve(&s), Err(QpError::Dimensions(_))));
        let mut bad = good.clone();
        bad.p[(0, 1)] = f64::NAN;
        assert_eq!(bad.solve(&s), Err(QpError::NotFinite));
        let mut bad = good.clone();
        bad.lb[1] = 2.0;
        assert!(matches!(bad.solve(&s), Err(QpError::Inconsistent { .. })));
        // Infeasible rows (x0 + x1 ∈ [0, 1] with both x ≤ −1): no convergence, an error.
        let mut bad = good.clone();
        bad.lb = vec![-2.0; 2];
        bad.ub = vec![-1.0; 2];
        assert!(bad.solve(&s).is_err());
        // A concave direction nothing bounds: not positive definite.
        let mut bad = good;
        bad.p = DMatrix::zeros(2, 2);
        bad.q = DVector::from_vec(vec![1.0, 0.0]);
        bad.a = DMatrix::zeros(0, 2);
        bad.row_lo = vec![];
        bad.row_hi = vec![];
        bad.lb = vec![f64::NEG_INFINITY; 2];
        bad.ub = vec![f64::INFINITY; 2];
        assert!(bad.solve(&s).is_err());
    }
}

/// The ball-of-foot targets are turned to the robot's foot (`retarget::feet`): on the
/// person's stance frames the turned ankle→ball target lies at the robot's own slope, and
/// the robot's stance soles lie level across their width (the level-sole term). Before
/// both, the walk's targets pointed 21° down.
#[test]
fn ball_targets_take_the_robots_slope_and_stance_soles_lie_level() {
    for kind in [SceneKind::Walk1, SceneKind::Jb1] {
        let inputs = SynthInputs::new(kind);
        let robot = RobotModel::g1();
        let profile = RetargetProfile::g1(&robot, &inputs.joint_names).unwrap();
        let r = inputs.retarget(&robot, &profile, RetargetSettings::default());
        let p = &r.problem;
        let configs = r.configs();
        for side in 0..2 {
            let name = ["left", "right"][side];
            let kp = |j: &str| {
                p.profile
                    .keypoints
                    .iter()
                    .position(|k| k.human_name == format!("{name}_{j}"))
                    .unwrap()
            };
            let (ankle, ball) = (kp("ankle"), kp("foot"));
            let cal = p.foot_calibration[side].clone().unwrap();
            // The person's own flat-foot slope: SMPL-X's ankle is far above its ball.
            assert!(cal.person_slope_deg > 10.0, "{cal:?}");
            assert!(cal.robot_slope_deg.abs() < 1.0, "{cal:?}");
            let slope = |v: Vector3<f64>| (-v.z).atan2(v.xy().norm()).to_degrees();
            let mut target_slopes: Vec<f64> = (0..p.frames())
                .filter(|&t| p.stance[t][side])
                .map(|t| slope(p.targets[t][ball] - p.targets[t][ankle]))
                .collect();
            target_slopes.sort_by(f64::total_cmp);
            let median = target_slopes[target_slopes.len() / 2];
            assert!(
                (median - cal.robot_slope_deg).abs() < 0.5,
                "{}: stance targets' median slope {median:.2}° vs the robot's {:.2}°",
                kind.name(),
                cal.robot_slope_deg
            );
            // The robot's stance sole, where it rests on the ground (its centre within the
            // stance band), across its width: the tilt from level of the line between its
            // two sides (the G1's sole is the x–y plane of its ankle-roll link).
            let body = p.profile.feet[side][0].body;
            let sole = &p.profile.feet[side];
            let mut tilts: Vec<f64> = (0..p.frames())
                .filter(|&t| p.stance[t][side])
                .filter_map(|t| {
                    let c = &configs[t];
                    let poses = robot.fk(&c.root_pos, &c.root_rot, &c.q);
                    let centre = sole
                        .iter()
                        .map(|pt| poses[pt.body] * nalgebra::Point3::from(pt.offset))
                        .map(|w| w.coords)
                        .sum::<Vector3<f64>>()
                        / sole.len() as f64;
                    (p.terrain.distance(&centre) < meshmimic_core::quality::STANCE_BAND_M).then(
                        || {
                            (poses[body].rotation * Vector3::y())
                                .z
                                .abs()
                                .asin()
                                .to_degrees()
                        },
                    )
                })
                .collect();
            tilts.sort_by(f64::total_cmp);
            let (median, p90) = (tilts[tilts.len() / 2], tilts[tilts.len() * 9 / 10]);
            println!(
                "{} {name}: person slope {:.1}°, stance sole tilt across median {median:.2}°, p90 {p90:.2}°",
                kind.name(),
                cal.person_slope_deg,
            );
            // Without the term (w_sole = 0) the walk's left sole: p90 3.6°.
            assert!(
                p90 < 0.5,
                "{} {name}: stance sole tilt across p90 {p90:.2}°",
                kind.name()
            );
        }
    }
}

/// `quality.robot.per_frame_binding` names, per frame, the joints at a limit (as the
/// joint-limit count finds them), those at their velocity limit and the anchored stance
/// feet (stance on this frame and the one before).
#[test]
fn binding_names_each_frames_limits_and_anchors() {
    let inputs = SynthInputs::new(SceneKind::Walk1);
    let robot = RobotModel::g1();
    let profile = RetargetProfile::g1(&robot, &inputs.joint_names).unwrap();
    let r = inputs.retarget(&robot, &profile, RetargetSettings::default());
    let configs = r.configs();
    let q = robot_quality_tracked(&r.problem, &configs, &inputs.joints);
    assert_eq!(q.per_frame_binding.len(), configs.len());
    let mut limit_frames = 0;
    for (t, (c, binds)) in configs.iter().zip(&q.per_frame_binding).enumerate() {
        let limits: Vec<String> = robot
            .joints
            .iter()
            .zip(&c.q)
            .filter(|(j, v)| **v <= j.range.0 + 1e-3 || **v >= j.range.1 - 1e-3)
            .map(|(j, _)| format!("limit:{}", j.name))
            .collect();
        let named: Vec<&String> = binds.iter().filter(|b| b.starts_with("limit:")).collect();
        assert_eq!(named.len(), limits.len(), "frame {t}: {binds:?}");
        assert!(limits.iter().all(|l| binds.contains(l)), "frame {t}");
        limit_frames += usize::from(!limits.is_empty());
        for (f, foot) in ["left_foot", "right_foot"].iter().enumerate() {
            let anchored = t > 0 && r.problem.stance[t][f] && r.problem.stance[t - 1][f];
            assert_eq!(
                binds.contains(&format!("anchor:{foot}")),
                anchored,
                "frame {t}"
            );
        }
    }
    assert_eq!(limit_frames, q.joint_limit_frames);
    assert!(
        limit_frames > 0
            && q.per_frame_binding
                .iter()
                .any(|b| b.iter().any(|w| w.starts_with("anchor:")))
    );
}
