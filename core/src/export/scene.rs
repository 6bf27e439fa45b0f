//! `scene.xml`: the robot and the terrain as convex geoms, an MJCF that MuJoCo loads as is
//! (DESIGN.md's export folder). The robot's collision geoms (`contype=2 conaffinity=1`)
//! collide with the terrain (`contype=1 conaffinity=1`) and not with each other.

use std::path::{Path, PathBuf};

use crate::robot::RobotModel;
use crate::scene::export::{ConvexPiece, ExportError, check_pieces, mjcf_terrain};

/// Attributes whose values are names or keywords, never numbers.
const NAME_ATTRIBUTES: [&str; 14] = [
    "name",
    "model",
    "mesh",
    "class",
    "childclass",
    "joint",
    "body",
    "site",
    "material",
    "texture",
    "file",
    "type",
    "target",
    "actuator",
];

/// The first numeric attribute of `xml` with a NaN or infinite number: (1-based line,
/// attribute, value, the bad token).
fn non_finite_attribute(xml: &str) -> Option<(usize, String, String, String)> {
    for (ln, line) in xml.lines().enumerate() {
        let mut rest = line;
        while let Some(eq) = rest.find("=\"") {
            let attr = rest[..eq]
                .rsplit(|c: char| c.is_whitespace() || c == '<')
                .next()
                .unwrap_or("")
                .to_string();
            let after = &rest[eq + 2..];
            let Some(end) = after.find('"') else { break };
            let value = &after[..end];
            rest = &after[end + 1..];
            if NAME_ATTRIBUTES.contains(&attr.as_str()) {
                continue;
            }
            let tokens: Vec<&str> = value.split_whitespace().collect();
            let numbers: Option<Vec<f64>> = tokens.iter().map(|t| t.parse().ok()).collect();
            if let Some(numbers) = numbers
                && let Some(k) = numbers.iter().position(|x| !x.is_finite())
            {
                return Some((ln + 1, attr, value.to_string(), tokens[k].to_string()));
            }
        }
    }
    None
}

/// Writes `scene.xml` ([`scene_xml`]) to `path`. Refuses, before the file is created, a
/// terrain piece with a non-finite vertex and any numeric attribute holding a NaN or an
/// infinity (from the robot model, say); written to `PATH.partial`, then renamed.
pub fn write_scene_xml(
    path: &Path,
    robot: &RobotModel,
    pieces: &[ConvexPiece],
    comment: &str,
) -> Result<(), ExportError> {
    check_pieces(path, pieces)?;
    let xml = scene_xml(robot, pieces, comment);
    if let Some((line, attr, value, token)) = non_finite_attribute(&xml) {
        return Err(ExportError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "line {line}, attribute {attr}=\"{value}\": expected finite numbers, found {token}"
            ),
        });
    }
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let write_err = |source| ExportError::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Err(e) = std::fs::write(&partial, xml) {
        let _ = std::fs::remove_file(&partial);
        return Err(write_err(e));
    }
    std::fs::rename(&partial, path).map_err(write_err)
}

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

#[cfg(test)]
mod tests {
    use super::non_finite_attribute;

    #[test]
    fn non_finite_numbers_in_mjcf_attributes_are_found() {
        let xml = "<mujoco model=\"nan\">\n  <body name=\"inf\" pos=\"0 0 0.79\">\n    <geom type=\"box\" size=\"0.1 NaN 0.2\"/>\n";
        assert_eq!(
            non_finite_attribute(xml),
            Some((3, "size".into(), "0.1 NaN 0.2".into(), "NaN".into()))
        );
        let xml = "<joint name=\"knee\" range=\"-inf 2.5\"/>";
        assert_eq!(
            non_finite_attribute(xml).map(|f| f.3),
            Some("-inf".to_string())
        );
        assert_eq!(
            non_finite_attribute("<geom name=\"nan\" rgba=\"1 1 1 1\"/>"),
            None
        );
    }
}
