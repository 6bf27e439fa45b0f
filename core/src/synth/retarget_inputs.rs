//! The retarget stage's inputs from a synthetic scene's ground truth (the true motion,
//! the true terrain as convex pieces): for tests and benches of the retargeter alone. The
//! stage itself never sees synthetic data.

use crate::mesh::TriangleMesh;
use crate::retarget::terrain::pieces_mesh;
use crate::retarget::{Retarget, RetargetProfile, RetargetSettings, retarget};
use crate::robot::RobotModel;
use crate::scene::export::{ConvexPiece, PieceKind};
use crate::skeleton::ContactState;
use nalgebra::{Point3, Vector3};

/// The convex pieces of a synthetic scene's true terrain (the ground as a 30 m × 30 m box
/// whose top is z = 0, each box whole): ground-truth terrain for tests and benches.
pub fn synth_pieces(terrain: &super::terrain::Terrain) -> Vec<ConvexPiece> {
    let mut out = Vec::new();
    let mut ground = Vec::new();
    for &x in &[-15.0, 15.0] {
        for &y in &[-15.0, 15.0] {
            for &z in &[-0.5, 0.0] {
                ground.push(Point3::new(x, y, z));
            }
        }
    }
    out.push(ConvexPiece {
        name: "terrain_0".into(),
        kind: PieceKind::GroundBox,
        vertices: ground,
    });
    for (i, b) in terrain.boxes.iter().enumerate() {
        out.push(ConvexPiece {
            name: format!("terrain_{}", i + 1),
            kind: PieceKind::Solid,
            vertices: b.corners().to_vec(),
        });
    }
    out
}

/// The retarget inputs of a synthetic scene's ground truth: its true motion (the 22 body
/// joints, export frame), its terrain as convex pieces and their mesh, its planned contacts
/// (for tests and benches).
pub struct SynthInputs {
    pub pieces: Vec<ConvexPiece>,
    pub mesh: TriangleMesh,
    pub joints: Vec<Vec<Vector3<f64>>>,
    pub contacts: Vec<ContactState>,
    pub joint_names: Vec<String>,
}

impl SynthInputs {
    pub fn new(kind: super::SceneKind) -> Self {
        let body = super::body::BodyModel::new();
        let m = super::scene_motion(kind, &body);
        let pieces = synth_pieces(&m.terrain);
        let mesh = pieces_mesh(&pieces);
        Self {
            joints: m
                .poses
                .iter()
                .map(|p| p.position.iter().map(|x| x.coords).collect())
                .collect(),
            contacts: m.contacts,
            joint_names: crate::skeleton::BODY_JOINT_NAMES
                .iter()
                .map(|s| s.to_string())
                .collect(),
            pieces,
            mesh,
        }
    }

    /// The whole retarget of these inputs onto `robot` at the synthetic clips' rate.
    pub fn retarget(
        &self,
        robot: &RobotModel,
        profile: &RetargetProfile,
        settings: RetargetSettings,
    ) -> Retarget {
        retarget(
            robot.clone(),
            profile.clone(),
            settings,
            &self.pieces,
            &self.mesh,
            &self.joints,
            &self.contacts,
            super::FPS,
            &mut |_| {},
        )
    }
}
