//! A robot file's mesh geometry: the visual and collision meshes of its bodies, read from
//! the STL and OBJ files it names, and the primitive colliders fitted to its collision meshes
//! ([`RobotModel::load_with_meshes`]).
//!
//! Paths are resolved relative to the model file (MJCF: through `<compiler meshdir>`; URDF:
//! `package://NAME/REST` is looked for as `REST` and `NAME/REST` in the model's folder and up
//! to four folders above it, `file://` is a plain path). A mesh file that is absent, or in a
//! format other than STL and OBJ, is skipped with a warning naming the geom and the file; one
//! that is present but malformed is an error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use nalgebra::{Isometry3, Point3, Vector3};

use super::fit::fit_colliders;
use super::{RobotError, RobotModel, mjcf, urdf};
use crate::mesh::TriangleMesh;

/// What a mesh is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshRole {
    /// Drawn only (MJCF `contype="0" conaffinity="0"`, URDF `<visual>`).
    Visual,
    /// Collision geometry (what the fitted colliders cover).
    Collision,
}

/// One mesh geom of a body, its vertices scaled as the model says, in the geom frame.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyMesh {
    /// Index into [`RobotModel::bodies`].
    pub body: usize,
    pub role: MeshRole,
    /// `body_from_mesh`: the geom's pose in the body frame.
    pub pose: Isometry3<f64>,
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// The geom's colour (MJCF `rgba` or its material's, URDF `<material><color>`), if any.
    pub rgba: Option<[f32; 4]>,
    /// The geom, as the model file names it (for messages).
    pub label: String,
    /// The mesh file read.
    pub file: PathBuf,
}

impl BodyMesh {
    /// The vertices in the body frame.
    pub fn body_points(&self) -> Vec<Vector3<f64>> {
        self.vertices
            .iter()
            .map(|v| {
                let p = Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
                (self.pose * p).coords
            })
            .collect()
    }
}

/// A robot with its meshes ([`RobotModel::load_with_meshes`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedRobot {
    /// The model, with colliders fitted to every collision mesh added to its body (the file's
    /// own primitive colliders come first and stay).
    pub model: RobotModel,
    pub meshes: Vec<BodyMesh>,
    /// Meshes skipped, each naming the geom and the file.
    pub warnings: Vec<String>,
}

/// A mesh geom as a loader found it (file not yet read).
#[derive(Clone, Debug)]
pub(crate) struct MeshGeomRef {
    pub body: usize,
    pub role: MeshRole,
    pub pose: Isometry3<f64>,
    /// The file as written (MJCF: joined to meshdir); None for a mesh without a file.
    pub file: Option<String>,
    pub scale: Vector3<f64>,
    pub rgba: Option<[f32; 4]>,
    pub label: String,
}

/// How many folders above the model file `package://` paths are looked for in.
const PACKAGE_LEVELS: usize = 4;

/// The existing file `file` names, seen from the folder `base`; or every path tried.
fn resolve(file: &str, base: &Path) -> Result<PathBuf, Vec<PathBuf>> {
    let candidates: Vec<PathBuf> = if let Some(rest) = file.strip_prefix("package://") {
        let (package, inner) = rest.split_once('/').unwrap_or((rest, ""));
        base.ancestors()
            .take(PACKAGE_LEVELS + 1)
            .flat_map(|a| [a.join(inner), a.join(package).join(inner)])
            .collect()
    } else {
        let plain = file.strip_prefix("file://").unwrap_or(file);
        vec![base.join(plain)]
    };
    match candidates.iter().find(|p| p.is_file()) {
        Some(p) => Ok(p.clone()),
        None => Err(candidates),
    }
}

/// A mesh file by its extension; None (with the reason) for a format we do not read.
fn read_mesh(path: &Path) -> Result<Result<TriangleMesh, String>, String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("stl") => Ok(TriangleMesh::read_stl(path).map_err(|e| e.to_string())),
        Some("obj") => Ok(TriangleMesh::read_obj(path).map_err(|e| e.to_string())),
        other => Err(format!(
            "format {} not read (STL and OBJ are)",
            other.map_or("without an extension".to_owned(), |e| format!(".{e}"))
        )),
    }
}

impl RobotModel {
    /// [`RobotModel::load`] with the model's visual and collision meshes read from the files
    /// it names, and primitive colliders fitted to each collision mesh added to its body
    /// ([`super::fit::fit_colliders`]: capsules or spheres that contain every vertex).
    /// Absent mesh files are skipped with a warning (see the module documentation).
    pub fn load_with_meshes(path: &Path) -> Result<LoadedRobot, RobotError> {
        let label = path.display().to_string();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let read = || {
            std::fs::read_to_string(path).map_err(|source| RobotError::Io {
                path: label.clone(),
                source,
            })
        };
        let (mut model, refs) = match ext.as_deref() {
            Some("xml") | Some("mjcf") => mjcf::parse_with_meshes(&read()?, &label)?,
            Some("urdf") => urdf::parse_with_meshes(&read()?, &label)?,
            _ => return Err(RobotError::UnknownFormat { path: label }),
        };
        let base = path.parent().unwrap_or(Path::new("."));
        let mut cache: HashMap<PathBuf, Rc<TriangleMesh>> = HashMap::new();
        let mut meshes = Vec::new();
        let mut warnings = Vec::new();
        for r in refs {
            let Some(file) = &r.file else {
                warnings.push(format!(
                    "{}: a mesh without a file (inline vertices) is not read; skipped",
                    r.label
                ));
                continue;
            };
            let found = match resolve(file, base) {
                Ok(p) => p,
                Err(tried) => {
                    let tried: Vec<String> =
                        tried.iter().map(|p| p.display().to_string()).collect();
                    warnings.push(format!(
                        "{}: mesh file `{file}` not found (looked for {}); skipped",
                        r.label,
                        tried.join(", ")
                    ));
                    continue;
                }
            };
            let mesh = match cache.get(&found) {
                Some(m) => Rc::clone(m),
                None => match read_mesh(&found) {
                    Ok(Ok(m)) => {
                        let m = Rc::new(m);
                        cache.insert(found.clone(), Rc::clone(&m));
                        m
                    }
                    Ok(Err(message)) => {
                        return Err(RobotError::Mesh {
                            file: label,
                            geom: r.label,
                            message,
                        });
                    }
                    Err(why) => {
                        warnings.push(format!(
                            "{}: mesh file `{}`: {why}; skipped",
                            r.label,
                            found.display()
                        ));
                        continue;
                    }
                },
            };
            let s = r.scale;
            let vertices = mesh
                .vertices
                .iter()
                .map(|v| [(v.x * s.x) as f32, (v.y * s.y) as f32, (v.z * s.z) as f32])
                .collect();
            meshes.push(BodyMesh {
                body: r.body,
                role: r.role,
                pose: r.pose,
                vertices,
                triangles: mesh.faces.clone(),
                rgba: r.rgba,
                label: r.label,
                file: found,
            });
        }
        for m in meshes.iter().filter(|m| m.role == MeshRole::Collision) {
            if let Some(fit) = fit_colliders(&m.body_points()) {
                model.bodies[m.body].colliders.extend(fit.colliders);
            }
        }
        Ok(LoadedRobot {
            model,
            meshes,
            warnings,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

    fn mjcf(meshdir: &str) -> String {
        format!(
            r#"<mujoco model="m">
  <compiler angle="radian" meshdir="{meshdir}"/>
  <default>
    <default class="vis"><geom type="mesh" contype="0" conaffinity="0" group="2"/></default>
    <default class="big"><mesh scale="0.1 0.1 0.2"/></default>
  </default>
  <asset>
    <material name="red" rgba="1 0 0 1"/>
    <mesh file="cube.obj" class="big"/>
    <mesh name="gone" file="gone.stl"/>
  </asset>
  <worldbody>
    <body name="base">
      <freejoint/>
      <geom class="vis" mesh="cube" material="red"/>
      <geom name="hull" type="mesh" mesh="cube" pos="0 0 1" euler="0 0 1.5707963267948966"/>
      <geom name="missing" type="mesh" mesh="gone"/>
      <body name="arm" pos="0 0.2 0">
        <joint name="j" axis="0 1 0"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.3"/>
      </body>
    </body>
  </worldbody>
</mujoco>"#
        )
    }

    #[test]
    fn mjcf_meshes_roles_poses_colours_and_fitted_colliders() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("assets")).unwrap();
        std::fs::write(dir.path().join("assets/cube.obj"), CUBE_OBJ).unwrap();
        let file = dir.path().join("m.xml");
        std::fs::write(&file, mjcf("assets")).unwrap();
        let loaded = RobotModel::load_with_meshes(&file).unwrap();
        // the model itself is what `load` reads, plus the fitted colliders
        let plain = RobotModel::load(&file).unwrap();
        assert_eq!(plain.bodies[1], loaded.model.bodies[1]);
        assert_eq!(plain.bodies[0].colliders.len(), 0);
        assert_eq!(loaded.meshes.len(), 2, "{:?}", loaded.warnings);
        let (vis, col) = (&loaded.meshes[0], &loaded.meshes[1]);
        assert_eq!(
            (vis.role, col.role),
            (MeshRole::Visual, MeshRole::Collision)
        );
        assert_eq!(vis.rgba, Some([1.0, 0.0, 0.0, 1.0]));
        assert_eq!(col.rgba, None);
        assert_eq!(vis.vertices[6], [0.1, 0.1, 0.2]);
        assert_eq!(vis.triangles.len(), 12);
        assert!(col.label.contains("name=\"hull\"") && col.label.contains("\"base\""));
        // pos 0 0 1, quarter turn about z: the mesh's (0.1, 0, 0) corner goes to (0, 0.1, 1)
        let p = col.pose * Point3::new(0.1, 0.0, 0.0);
        assert!((p - Point3::new(0.0, 0.1, 1.0)).norm() < 1e-12, "{p}");
        // one warning, naming the geom and the file
        assert_eq!(loaded.warnings.len(), 1, "{:?}", loaded.warnings);
        let w = &loaded.warnings[0];
        assert!(
            w.contains("name=\"missing\"") && w.contains("gone.stl"),
            "{w}"
        );
        // the collision mesh's vertices are inside the fitted colliders
        let cols = &loaded.model.bodies[0].colliders;
        assert!(!cols.is_empty());
        for q in col.body_points() {
            let d = cols
                .iter()
                .map(|c| c.distance(&q))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= 1e-6, "{q}: {d}");
        }
    }

    #[test]
    fn urdf_meshes_package_paths_scale_and_absent_files() {
        let dir = tempfile::tempdir().unwrap();
        // pkg/urdf/r.urdf, pkg/meshes/cube.obj: package://pkg/meshes/cube.obj
        let pkg = dir.path().join("pkg");
        std::fs::create_dir_all(pkg.join("urdf")).unwrap();
        std::fs::create_dir_all(pkg.join("meshes")).unwrap();
        std::fs::write(pkg.join("meshes/cube.obj"), CUBE_OBJ).unwrap();
        std::fs::write(pkg.join("meshes/cube.dae"), "<COLLADA/>").unwrap();
        let text = r#"<robot name="r">
  <material name="blue"><color rgba="0 0 1 1"/></material>
  <link name="base">
    <visual><origin xyz="0 0 0.5" rpy="0 0 0"/>
      <geometry><mesh filename="package://pkg/meshes/cube.obj" scale="2 2 2"/></geometry>
      <material name="blue"/></visual>
    <collision name="c"><geometry><mesh filename="../meshes/cube.obj"/></geometry></collision>
    <collision name="absent"><geometry><mesh filename="package://pkg/meshes/nothere.stl"/></geometry></collision>
    <visual><geometry><mesh filename="../meshes/cube.dae"/></geometry></visual>
  </link>
</robot>"#;
        let file = pkg.join("urdf/r.urdf");
        std::fs::write(&file, text).unwrap();
        let loaded = RobotModel::load_with_meshes(&file).unwrap();
        assert_eq!(loaded.meshes.len(), 2, "{:?}", loaded.warnings);
        assert_eq!(loaded.meshes[0].rgba, Some([0.0, 0.0, 1.0, 1.0]));
        assert_eq!(loaded.meshes[0].vertices[6], [2.0, 2.0, 2.0]);
        assert_eq!(loaded.meshes[0].pose.translation.vector.z, 0.5);
        assert_eq!(loaded.meshes[1].role, MeshRole::Collision);
        assert_eq!(loaded.warnings.len(), 2, "{:?}", loaded.warnings);
        assert!(
            loaded.warnings[0].contains("name=\"absent\"")
                && loaded.warnings[0].contains("nothere.stl")
        );
        assert!(
            loaded.warnings[1].contains("cube.dae") && loaded.warnings[1].contains("STL and OBJ")
        );
        assert!(!loaded.model.bodies[0].colliders.is_empty());
    }

    #[test]
    fn malformed_mesh_and_unknown_asset_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("cube.obj"), "v 0 0\n").unwrap();
        let file = dir.path().join("m.xml");
        std::fs::write(&file, mjcf(".")).unwrap();
        let e = RobotModel::load_with_meshes(&file).unwrap_err().to_string();
        assert!(
            e.contains("m.xml") && e.contains("cube.obj") && e.contains("line 1"),
            "{e}"
        );
        // `load` does not read meshes: the same file loads
        assert!(RobotModel::load(&file).is_ok());
        let text = mjcf(".").replace("mesh=\"gone\"", "mesh=\"nowhere\"");
        std::fs::write(&file, text).unwrap();
        let e = RobotModel::load_with_meshes(&file).unwrap_err().to_string();
        assert!(
            e.contains("mesh \"nowhere\" is not an <asset><mesh>") && e.contains("cube, gone"),
            "{e}"
        );
    }
}
