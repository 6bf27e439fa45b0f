//! One documented settings struct for MeshRetarget, shared by the CLI settings file
//! (`[retarget]`), the studio's sliders and `report.json`.
//!
//! Per frame t the retargeter minimises the interaction-mesh Laplacian deformation energy
//! `E(q) = w_lap Σ_i ‖(L V_r(q))_i − (L V_h)_i‖² + w_smooth ‖q − q_{t−1}‖² + w_rest ‖q‖²
//!        + w_hand Σ_hands in contact (φ_hand − margin)² + w_skate Σ_near-ground soles ‖Δxy‖²
//!        + w_sole Σ_stance feet (n_terrain · (p_sole side − p_other side))²`
//! (the last three are ours, beyond the paper: hands onto the surface the human touches, no
//! sliding of a foot resting outside the human's stance, a stance foot level across its width),
//! plus the step damping w_damp,
//! by SQP (Gauss–Newton model, box trust region, merit test) under hard linearised constraints:
//! terrain non-penetration of every collision sphere, joint position limits, joint velocity
//! limits `|q − q_{t−1}| ≤ v_max / fps`, and stance-foot anchoring. Then the paper's
//! TSDF correction of the global translation.

use crate::recon::settings::{FieldInfo, settings};
use serde::{Deserialize, Serialize};

settings! {
    /// Weights, thresholds and iteration limits of MeshRetarget (see the module docs).
    pub struct RetargetSettings {
        /// w_lap: weight of the Laplacian deformation energy (m² per vertex).
        laplacian_weight: "1" = 1.0, [0.01, 100.0], true;
        /// w_smooth: pull of the joints towards the previous frame's (per rad²).
        smooth_weight: "1/rad²" = 0.002, [0.0, 1.0], false;
        /// w_hand: where the human's hand is in contact, pull of the robot's hand onto the terrain surface (per m²).
        hand_contact_weight: "1/m²" = 10.0, [0.0, 1000.0], true;
        /// w_skate: outside the human's stance, pull against sliding of robot sole points that were within 2 cm of the terrain (per m²).
        skate_weight: "1/m²" = 5.0, [0.0, 1000.0], true;
        /// w_sole: where the human's foot is in stance, pull of the robot's sole level across its width on the terrain (the height of one side above the other along the terrain's normal; per m²).
        sole_weight: "1/m²" = 10.0, [0.0, 1000.0], true;
        /// w_rest: pull of every joint towards the model's zero pose (per rad²); settles the joints the keypoints do not determine (wrist rolls, waist yaw).
        rest_weight: "1/rad²" = 1e-4, [0.0, 0.01], false;
        /// w_damp: Levenberg damping of every step (per unit² of the step).
        damping: "1" = 1e-4, [0.0, 0.01], false;
        /// Trust region: the largest change of any variable in one SQP iteration (m or rad).
        trust_region: "m|rad" = 0.25, [0.01, 1.0], false;
        /// SQP iterations on the first frame (from the default pose).
        first_frame_iterations: "" = 60.0, [1.0, 200.0], false;
        /// SQP iterations on each later frame (warm-started from the previous frame).
        max_iterations: "" = 8.0, [1.0, 50.0], false;
        /// A frame has converged when no variable moves by more than this in an iteration.
        step_tolerance: "m|rad" = 1e-3, [1e-6, 1e-2], true;
        /// A frame has also converged when an iteration lowers the objective by less than this fraction.
        objective_tolerance: "1" = 1e-3, [1e-6, 0.1], true;
        /// Smallest allowed signed distance of a collision sphere to the terrain (m).
        collision_margin_m: "m" = 0.002, [0.0, 0.05], false;
        /// Spheres closer than this to the terrain get a non-penetration constraint (m).
        collision_active_m: "m" = 0.06, [0.02, 0.5], false;
        /// Stance anchoring: a stance foot's sole points stay within this of the previous frame's (m).
        stance_tolerance_m: "m" = 0.002, [0.0, 0.05], false;
        /// A human foot counts as in stance when within this of the terrain and its reconstruction contact is on (m).
        stance_height_m: "m" = 0.06, [0.0, 0.2], false;
        /// Fraction of the published joint velocity limits the motion may use.
        velocity_limit_scale: "1" = 1.0, [0.1, 1.0], false;
        /// Penalty per metre of violated soft constraint (stance, collision) when the hard problem is infeasible.
        slack_penalty: "1/m" = 1e3, [1.0, 1e6], true;
        /// Global terrain samples: voxel spacing over the region of the clip (m).
        global_spacing_m: "m" = 0.8, [0.1, 3.0], false;
        /// Local terrain samples near the human each frame: voxel spacing (m).
        near_spacing_m: "m" = 0.15, [0.03, 0.5], false;
        /// Local terrain samples are taken within this distance of a foot or hand keypoint (m).
        near_radius_m: "m" = 0.3, [0.0, 1.5], false;
        /// τ_safety of the translation correction: the smallest allowed distance after it (m; < 0 tolerates a little).
        tau_safety_m: "m" = -0.003, [-0.05, 0.02], false;
        /// Vertices within this of the terrain also set the correction direction (m).
        correction_near_m: "m" = 0.005, [0.0, 0.05], false;
    }
}
