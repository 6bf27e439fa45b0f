//! Builds what the 3D viewport draws at the playhead from the live solution: terrain
//! polygons (the selected one highlighted), decimated scene points, the human mesh with
//! penetrating vertices in red, contact points, the robot's collision capsules, the camera
//! path, and an optional ghost trail of past skeletons. Everything in the export frame.

use super::live::{Live, metric_to_export, pi3_to_export};
use super::viewport::Geometry;
use meshmimic_core::bundle::Clip;
use meshmimic_core::geometry::SignedDistance;
use meshmimic_core::recon::result::ExportSdf;
use meshmimic_core::recon::solver::{world_joints, world_vertices};
use meshmimic_core::robot::{BodyMesh, Collider};
use meshmimic_core::scene::primitives::{PrimitiveId, PrimitiveSet};
use meshmimic_core::skeleton::BODY_JOINT_PARENTS;
use nalgebra::Vector3;

/// What to show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Layers {
    pub terrain: bool,
    pub points: bool,
    pub human: bool,
    pub robot: bool,
    pub contacts: bool,
    pub cameras: bool,
    pub ghosts: bool,
}

impl Default for Layers {
    fn default() -> Self {
        Self {
            terrain: true,
            points: false,
            human: true,
            robot: true,
            contacts: true,
            cameras: true,
            ghosts: false,
        }
    }
}

pub const TERRAIN: [f32; 4] = [0.36, 0.38, 0.36, 1.0];
pub const SELECTED: [f32; 4] = [0.95, 0.65, 0.2, 1.0];
pub const HUMAN: [f32; 4] = [0.85, 0.68, 0.55, 1.0];
pub const PENETRATING: [f32; 4] = [0.95, 0.1, 0.1, 1.0];
pub const ROBOT: [f32; 4] = [0.35, 0.55, 0.9, 1.0];
pub const CONTACT: [f32; 4] = [1.0, 0.9, 0.1, 1.0];

fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// A visual mesh simplified for drawing every frame: vertices merged within cells of
/// `cell_m` (vertex clustering), triangles that collapse dropped. A 100 k-triangle link
/// becomes a few thousand at 4 mm and looks the same at the studio's distances.
pub fn simplified(m: &BodyMesh, cell_m: f32) -> BodyMesh {
    let mut index: std::collections::HashMap<[i32; 3], u32> = std::collections::HashMap::new();
    let mut sums: Vec<([f32; 3], f32)> = Vec::new();
    let remap: Vec<u32> = m
        .vertices
        .iter()
        .map(|v| {
            let key = v.map(|x| (x / cell_m).floor() as i32);
            let next = sums.len() as u32;
            let i = *index.entry(key).or_insert(next);
            if i == next {
                sums.push(([0.0; 3], 0.0));
            }
            let s = &mut sums[i as usize];
            for (acc, x) in s.0.iter_mut().zip(v) {
                *acc += x;
            }
            s.1 += 1.0;
            i
        })
        .collect();
    let mut triangles: Vec<[u32; 3]> = m
        .triangles
        .iter()
        .filter_map(|t| {
            let r = t.map(|i| remap.get(i as usize).copied().unwrap_or(0));
            (r[0] != r[1] && r[1] != r[2] && r[0] != r[2]).then_some(r)
        })
        .collect();
    triangles.sort_unstable();
    triangles.dedup();
    BodyMesh {
        vertices: sums.iter().map(|(s, n)| s.map(|x| x / n)).collect(),
        triangles,
        ..m.clone()
    }
}

/// A π³-world point drawn before the export frame exists: the first camera's axes
/// (OpenCV: x right, y down, z ahead) turned z-up, in π³ units.
pub fn preview_point(p: &[f32; 3]) -> [f32; 3] {
    [p[0], p[2], -p[1]]
}

/// Bounds of the preview points (their 5th to 95th percentiles per axis, drawn as
/// [`preview_point`]s), once there are enough of them.
pub fn preview_bounds(live: &Live) -> Option<([f32; 3], [f32; 3])> {
    let pts: Vec<[f32; 3]> = live
        .preview
        .iter()
        .flat_map(|p| p.iter().map(preview_point))
        .collect();
    if pts.len() < 100 {
        return None;
    }
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for k in 0..3 {
        let mut v: Vec<f32> = pts.iter().map(|p| p[k]).collect();
        v.sort_by(f32::total_cmp);
        lo[k] = v[v.len() / 20];
        hi[k] = v[v.len() * 19 / 20];
    }
    Some((lo, hi))
}

/// The geometry at frame `t`.
pub fn build(
    clip: &Clip,
    live: &Live,
    primitives: Option<&PrimitiveSet>,
    t: usize,
    layers: Layers,
    selected: Option<PrimitiveId>,
    robot_meshes: &[BodyMesh],
) -> Geometry {
    let mut g = Geometry::default();
    let (Some(scene), Some(frame)) = (&live.scene, &live.frame) else {
        // Before the scene exists: the points as they are back-projected.
        for p in live.preview.iter().flat_map(|p| p.iter()) {
            g.add_point(preview_point(p), [0.75, 0.8, 0.9, 1.0]);
        }
        return g;
    };
    if layers.terrain
        && let Some(set) = primitives
    {
        let ex = frame.primitives(set);
        for poly in &ex.polygons {
            let mesh = poly.triangulate();
            let v: Vec<[f32; 3]> = mesh.vertices.iter().map(|p| f32x3(&p.coords)).collect();
            use meshmimic_core::scene::primitives::SurfaceKind;
            let color = if Some(poly.id) == selected {
                SELECTED
            } else {
                match poly.kind {
                    SurfaceKind::Ground => TERRAIN,
                    SurfaceKind::Wall => [0.62, 0.52, 0.42, 1.0],
                    _ => [0.72, 0.6, 0.45, 1.0],
                }
            };
            g.add_mesh(&v, &mesh.faces, color);
            // Outline on top, so edges read against the fill.
            let pts: Vec<Vector3<f64>> = poly
                .outline
                .points
                .iter()
                .map(|q| poly.origin.coords + poly.u * q[0] + poly.v * q[1] + poly.normal() * 0.002)
                .collect();
            for i in 0..pts.len() {
                let c = if Some(poly.id) == selected {
                    [1.0, 1.0, 1.0, 1.0]
                } else {
                    [0.25, 0.27, 0.24, 1.0]
                };
                g.add_line(f32x3(&pts[i]), f32x3(&pts[(i + 1) % pts.len()]), c);
            }
        }
    }
    if layers.points {
        let pts = &scene.stage.cloud.points;
        let step = (pts.len() / 20_000).max(1);
        for p in pts.iter().step_by(step) {
            g.add_point(f32x3(&pi3_to_export(frame, p)), [0.75, 0.8, 0.9, 1.0]);
        }
    }
    if let Some(state) = &live.state
        && state.delta.len() == clip.meta.frames
        && t < clip.meta.frames
    {
        if layers.human {
            let sdf = ExportSdf {
                tsdf: &scene.stage.tsdf_mesh,
                frame: (**frame).clone(),
            };
            let v: Vec<Vector3<f64>> = world_vertices(clip, t, state)
                .iter()
                .map(|p| metric_to_export(frame, &p.coords))
                .collect();
            let colors: Vec<[f32; 4]> = v
                .iter()
                .map(|p| {
                    if sdf.signed_distance(p) < 0.0 {
                        PENETRATING
                    } else {
                        HUMAN
                    }
                })
                .collect();
            let v32: Vec<[f32; 3]> = v.iter().map(f32x3).collect();
            g.add_mesh_colored(&v32, &clip.human.faces, &colors);
        }
        if layers.ghosts {
            for k in (2..=12).step_by(2) {
                let Some(s) = t.checked_sub(k) else { break };
                let j: Vec<Vector3<f64>> = world_joints(clip, s, state)
                    .iter()
                    .map(|p| metric_to_export(frame, &p.coords))
                    .collect();
                let a = 0.8 - k as f32 * 0.05;
                for (i, parent) in BODY_JOINT_PARENTS.iter().enumerate() {
                    if let (Some(p), Some(ji)) = (parent, j.get(i))
                        && let Some(jp) = j.get(*p)
                    {
                        g.add_line(f32x3(ji), f32x3(jp), [0.9, 0.75, 0.6, a]);
                    }
                }
            }
        }
    }
    if layers.contacts
        && let Some(c) = &live.contacts
        && let Some(pairs) = c.pairs.get(t)
    {
        for p in pairs.iter().step_by(3) {
            g.add_marker(f32x3(&pi3_to_export(frame, &p.point)), 0.012, CONTACT);
        }
    }
    if layers.robot {
        add_robot(&mut g, live, t, robot_meshes);
    }
    if layers.cameras {
        let path: Vec<Vector3<f64>> = clip
            .scene
            .world_from_camera
            .iter()
            .map(|m| pi3_to_export(frame, &Vector3::new(m[0][3], m[1][3], m[2][3])))
            .collect();
        for w in path.windows(2) {
            g.add_line(f32x3(&w[0]), f32x3(&w[1]), [0.3, 0.9, 0.9, 1.0]);
        }
        if let Some(c) = path.get(t) {
            g.add_marker(f32x3(c), 0.04, [0.3, 0.9, 0.9, 1.0]);
        }
    }
    g
}

/// The robot at frame `t`: its visual meshes when it has them, else its colliders.
fn add_robot(g: &mut Geometry, live: &Live, t: usize, robot_meshes: &[BodyMesh]) {
    let (Some(problem), Some(Some(cfg))) = (&live.robot_problem, live.robot.get(t)) else {
        return;
    };
    let poses = problem.robot.fk(&cfg.root_pos, &cfg.root_rot, &cfg.q);
    if robot_meshes.is_empty() {
        // No visual meshes: the colliders the retargeter uses.
        for (_, c) in problem.robot.world_colliders(&poses) {
            match c {
                Collider::Sphere { center, radius } => g.add_capsule(center, center, radius, ROBOT),
                Collider::Capsule { a, b, radius } => g.add_capsule(a, b, radius, ROBOT),
            }
        }
    } else {
        // The robot as it looks: its visual meshes at the bodies' poses.
        for m in robot_meshes {
            let Some(body) = poses.get(m.body) else {
                continue;
            };
            let iso = body * m.pose;
            let v: Vec<[f32; 3]> = m
                .vertices
                .iter()
                .map(|p| {
                    let w = iso
                        * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    f32x3(&w.coords)
                })
                .collect();
            g.add_mesh(&v, &m.triangles, m.rgba.unwrap_or(ROBOT));
        }
    }
}
