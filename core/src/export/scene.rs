//! `scene.xml`: the robot and the terrain as convex geoms, an MJCF that MuJoCo loads as is
//! (DESIGN.md's export folder). The robot's collision geoms (`contype=2 conaffinity=1`)
//! collide with the terrain (`contype=1 conaffinity=1`) and not with each other.

use crate::robot::RobotModel;
use crate::scene::export::{ConvexPiece, mjcf_terrain};

/// The whole scene: `compiler`/`option`, a light, the terrain pieces, the robot at its
/// default pose (a replay sets `qpos`).
pub fn scene_xml(robot: &RobotModel, pieces: &[ConvexPiece], comment: &str) -> String {
    let terrain = mjcf_terrain(pieces);
    let comment = comment.replace("--", "- -");
    format!(
        r#"<mujoco model="meshmimic_scene">
  <!-- {comment} -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <asset>
{}  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
{}{}  </worldbody>
</mujoco>
"#,
        terrain.assets,
        terrain.bodies,
        indent(&robot.mjcf_body_tree(), "    ")
    )
}

fn indent(text: &str, pad: &str) -> String {
    text.lines()
        .map(|l| {
            if l.trim().is_empty() {
                "\n".to_string()
            } else {
                format!("{pad}{l}\n")
            }
        })
        .collect()
}
