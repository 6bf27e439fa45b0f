//! MeshRetarget (paper §3.3): the reconstructed human → a humanoid, by minimising the
//! Laplacian deformation energy of an interaction mesh (keypoints + terrain samples, global
//! and dense near the human) per frame with SQP under hard constraints (terrain collision,
//! joint position and velocity limits, stance-foot anchoring), then the TSDF-style
//! correction of the global translation.
//!
//! - [`settings`]: the one documented settings struct.
//! - [`profile`]: the keypoint correspondence table of a robot (data files in `assets/robots/`).
//! - [`terrain`]: the exact signed distance of the exported convex terrain.
//! - [`mesh`]: the interaction mesh and its Laplacian coordinates.
//! - [`solver`]: the steppable per-frame SQP.
//! - [`qp`]: the small dense QP solver of its steps (clarabel is the fallback).
//! - [`quality`]: the robot's figures for `report.json`.

pub mod feet;
pub mod mesh;
pub mod profile;
pub mod propose;
pub mod qp;
pub mod quality;
pub mod settings;
pub mod solver;
pub mod terrain;

pub use profile::{ProfileError, RetargetProfile};
pub use quality::{
    RobotQuality, RobotTracking, robot_quality, robot_quality_tracked, tracking_figures,
};
pub use settings::RetargetSettings;
pub use solver::{
    FrameResult, HumanMotion, RetargetProblem, RetargetSnapshot, Retargeter, RobotConfig,
};
pub use terrain::TerrainSdf;

use crate::mesh::TriangleMesh;
use crate::robot::RobotModel;
use crate::scene::export::ConvexPiece;
use crate::skeleton::ContactState;
use nalgebra::Vector3;
use std::sync::Arc;
use web_time::Instant;

/// A finished retarget.
pub struct Retarget {
    pub problem: Arc<RetargetProblem>,
    pub frames: Vec<FrameResult>,
    /// The last snapshot of every frame.
    pub snapshots: Vec<RetargetSnapshot>,
    pub setup_ms: f64,
    pub solve_ms: f64,
    /// Step QPs solved, and how many of them the dense solver failed (clarabel solved).
    pub qp_solves: usize,
    pub qp_fallbacks: usize,
}

impl Retarget {
    pub fn configs(&self) -> Vec<RobotConfig> {
        self.frames.iter().map(|f| f.config.clone()).collect()
    }
}

/// Retargets a human motion (export frame) onto `robot` over the terrain `pieces`.
/// `progress(fraction)` is called once per frame.
#[allow(
    clippy::too_many_arguments,
    reason = "the stage's inputs, each distinct"
)]
pub fn retarget(
    robot: RobotModel,
    profile: RetargetProfile,
    settings: RetargetSettings,
    pieces: &[ConvexPiece],
    terrain_mesh: &TriangleMesh,
    human_joints: &[Vec<Vector3<f64>>],
    contacts: &[ContactState],
    fps: f64,
    progress: &mut dyn FnMut(f64),
) -> Retarget {
    let t0 = Instant::now();
    let terrain = TerrainSdf::new(pieces);
    let human = HumanMotion {
        fps,
        joints: human_joints,
        contacts,
    };
    let problem = Arc::new(RetargetProblem::new(
        robot,
        profile,
        settings,
        terrain,
        terrain_mesh,
        &human,
    ));
    let setup_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let mut solver = Retargeter::new(problem.clone());
    let n = problem.frames().max(1);
    let mut snapshots = Vec::new();
    while !solver.is_finished() {
        let s = solver.step();
        if s.frame_done {
            snapshots.push(s);
            progress(solver.frame() as f64 / n as f64);
        }
    }
    Retarget {
        problem,
        qp_solves: solver.qp_solves,
        qp_fallbacks: solver.qp_fallbacks,
        frames: solver.frames,
        snapshots,
        setup_ms,
        solve_ms: t1.elapsed().as_secs_f64() * 1e3,
    }
}
