//! Synthetic clips with ground truth: the demo, the test fixture and the benchmark.
//!
//! [`generate`] builds one of the paper's eight scenes ([`SceneKind`]) as a clip bundle that
//! looks like the vision front-end's output, together with its truth:
//!
//! 1. a procedural motion ([`motion`]) of a closed skinned body ([`body`], ≈ 8 000
//!    vertices, 22 SMPL-X joints) whose feet and hands rest on the terrain ([`terrain`]);
//! 2. the export frame of the truth: z up, ground z = 0, x along the person's mean facing
//!    direction, origin on the ground under the first frame's pelvis;
//! 3. a hand-held camera following the person; depth, person mask and shaded RGB frames
//!    rendered by ray casting the terrain (analytically) and the body (parry3d BVH);
//! 4. the front-end's errors, each with the magnitude below, drawn from a seeded ChaCha8
//!    stream so a (scene, seed) pair always gives the same bundle.
//!
//! | error | model | magnitude |
//! |---|---|---|
//! | unknown scene scale | π³ units = metres / α* | α* log-uniform in [0.4, 2.5] |
//! | world frame | π³ world = the first camera (OpenCV axes), not gravity aligned | — |
//! | depth noise | depth × (1 + ε), ε ~ N(0, σ²) per pixel | σ = 1 % |
//! | floaters | at depth edges (relative jump > 5 %) a pixel takes, with p = 0.5, a depth between the two sides, and low confidence | ≈ 1 px wide bands |
//! | human depth ambiguity | the human moves along the camera ray through its pelvis: v + e(t)·transl, e(t) = b + a₁ sin(2πf₁t+φ₁) + a₂ sin(2πf₂t+φ₂) | b ~ U(±5 %), a₁ = 6 %, f₁ = 0.23 Hz, a₂ = 3 %, f₂ = 0.61 Hz |
//! | human jitter | a per-frame rigid translation N(0, σ² I) | σ = 1.2 cm |
//! | keypoints | true joints projected, + N(0, σ² I) pixels, confidence U(0.75, 1) | σ = 2 px at 640 px width; 3 % outliers with σ = 25 px, confidence U(0.2, 0.5) |
//!
//! The body pose and shape are exact (SAM-3D-Body's pose errors are not modelled: the
//! pipeline keeps them fixed anyway), and the person mask is exact.

pub mod body;
pub mod captured;
pub mod frontend;
pub mod motion;
pub mod preview;
pub mod retarget_inputs;
pub mod scenes;
pub mod terrain;

pub use retarget_inputs::{SynthInputs, synth_pieces};

pub use frontend::{CameraStyle, ErrorModel, FrontEnd, NoiseLevel};
pub use scenes::{SceneKind, UnknownScene};

use crate::bundle::{Clip, ClipMeta, FORMAT_V1, GroundTruth, HumanArrays, MaskArrays, SceneArrays};
use crate::geometry::voxel_downsample;
use crate::skeleton::ContactState;
use crate::skeleton::{BODY_JOINT_NAMES, NUM_BODY_JOINTS, joint};
use body::{BodyModel, Pose};
use motion::animate;
use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3};
use parry3d::query::Ray;
use parry3d::shape::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use terrain::{Terrain, TerrainHit};

/// Frames per second of every synthetic clip.
pub const FPS: f64 = 30.0;

/// Range of the LiDAR-like ground-truth scan (`scene_points`), metres along the ray.
pub const LIDAR_RANGE_M: f64 = crate::eval::SCAN_RANGE_M;

/// Sizes of what is rendered.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthOptions {
    pub seed: u64,
    /// `[W, H]` of depth and masks.
    pub depth_size: [usize; 2],
    /// `[W, H]` of the RGB frames and the keypoints.
    pub image_size: [usize; 2],
    /// Write RGB frames (they are most of the rendering time at large sizes).
    pub frames: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            depth_size: [320, 240],
            image_size: [640, 480],
            frames: true,
        }
    }
}

impl SynthOptions {
    /// Small sizes for tests: 160×120 depth and frames.
    pub fn small(seed: u64) -> Self {
        Self {
            seed,
            depth_size: [160, 120],
            image_size: [160, 120],
            frames: true,
        }
    }
}

/// The motion of a scene in the export frame, before any rendering.
#[derive(Clone, Debug)]
pub struct SceneMotion {
    /// The scene's name (a built-in scene's, or the capture's file stem).
    pub name: String,
    pub terrain: Terrain,
    pub poses: Vec<Pose>,
    /// Posed body vertices per frame, export frame.
    pub vertices: Vec<Vec<Point3<f64>>>,
    /// Planned contacts per frame: left foot, right foot, left hand, right hand.
    pub contacts: Vec<ContactState>,
}

/// A generated clip: the bundle, its RGB frames, and the truth behind it.
pub struct SynthClip {
    pub clip: Clip,
    /// RGB8 frames at `image_size` (empty when `frames` was off).
    pub rgb: Vec<Vec<u8>>,
    pub motion: SceneMotion,
    /// True camera poses, metric, export frame.
    pub world_from_camera: Vec<Matrix4<f64>>,
    pub body: BodyModel,
}

/// Builds the scene's motion in the export frame.
pub fn scene_motion(kind: SceneKind, body: &BodyModel) -> SceneMotion {
    let (terrain, script) = scenes::build(kind);
    let anim = animate(&script, &terrain, body.rest_joints, FPS);
    let (poses, terrain) = captured::to_export_frame(&anim.poses, &terrain);
    let vertices = poses.par_iter().map(|p| body.skin(p)).collect();
    SceneMotion {
        name: kind.name().to_string(),
        terrain,
        poses,
        vertices,
        contacts: anim.contacts,
    }
}

pub(crate) fn rng_for(seed: u64, name: &str, stream: &str) -> ChaCha8Rng {
    // FNV-1a of the scene and stream names, mixed with the seed.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes().chain([0u8]).chain(stream.bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    ChaCha8Rng::seed_from_u64(h ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

fn gaussian_smooth(x: &[Vector3<f64>], sigma: f64) -> Vec<Vector3<f64>> {
    let r = (3.0 * sigma).ceil() as isize;
    (0..x.len() as isize)
        .map(|i| {
            let (mut s, mut ws) = (Vector3::zeros(), 0.0);
            for k in -r..=r {
                let j = (i + k).clamp(0, x.len() as isize - 1) as usize;
                let w = (-0.5 * (k as f64 / sigma).powi(2)).exp();
                s += x[j] * w;
                ws += w;
            }
            s / ws
        })
        .collect()
}

/// Hand-held camera path following the pelvis from the person's right side, at a
/// distance `distance[0] + U(0, distance[1])` and a height `height[0] + U(0, height[1])`.
fn camera_path(
    motion: &SceneMotion,
    rng: &mut ChaCha8Rng,
    distance: [f64; 2],
    height: [f64; 2],
) -> Vec<Matrix4<f64>> {
    let pelvis: Vec<Vector3<f64>> = motion
        .poses
        .iter()
        .map(|p| p.position[joint::PELVIS].coords)
        .collect();
    let follow = gaussian_smooth(&pelvis, 0.6 * FPS);
    let mut phases = [0.0; 12];
    for p in &mut phases {
        *p = rng.random::<f64>() * std::f64::consts::TAU;
    }
    let distance = distance[0] + rng.random::<f64>() * distance[1];
    let height = height[0] + rng.random::<f64>() * height[1];
    follow
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let t = i as f64 / FPS;
            let wob = |k: usize, freq: f64| (std::f64::consts::TAU * freq * t + phases[k]).sin();
            let shake = Vector3::new(
                0.02 * wob(0, 0.7) + 0.01 * wob(1, 1.9),
                0.02 * wob(2, 0.5) + 0.01 * wob(3, 2.3),
                0.015 * wob(4, 0.9) + 0.008 * wob(5, 2.7),
            );
            let pos = Vector3::new(f.x - 0.6, f.y - distance, height) + shake;
            let look = Vector3::new(f.x + 0.25, f.y, 0.85)
                + Vector3::new(0.05 * wob(6, 0.4), 0.0, 0.04 * wob(7, 0.6));
            let z = (look - pos).normalize();
            let x = z.cross(&Vector3::z()).normalize();
            let y = z.cross(&x);
            let roll =
                Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(z), 0.012 * wob(8, 0.8));
            let r = roll.matrix() * Matrix3::from_columns(&[x, y, z]);
            let mut m = Matrix4::identity();
            m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            m.fixed_view_mut::<3, 1>(0, 3).copy_from(&pos);
            m
        })
        .collect()
}

/// A camera on a tripod on the person's right, far enough back that the whole path
/// stays in its 60° field of view, looking at the path's middle.
fn static_camera(motion: &SceneMotion, rng: &mut ChaCha8Rng) -> Vec<Matrix4<f64>> {
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for p in &motion.poses {
        lo = lo.inf(&p.position[joint::PELVIS].coords);
        hi = hi.sup(&p.position[joint::PELVIS].coords);
    }
    let mid = (lo + hi) / 2.0;
    let half_x = (hi.x - lo.x) / 2.0 + 1.0;
    let distance =
        (half_x / 30f64.to_radians().tan()).max(3.0 + rng.random::<f64>()) + (hi.y - lo.y) / 2.0;
    let height = 1.0 + rng.random::<f64>();
    let pos = Vector3::new(mid.x - 0.4, mid.y - distance.min(12.0), height);
    let look = Vector3::new(mid.x, mid.y, 0.85);
    let z = (look - pos).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::from_columns(&[x, y, z]));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&pos);
    vec![m; motion.poses.len()]
}

/// Pinhole intrinsics for a 60° horizontal field of view at `[w, h]`.
pub fn intrinsics_for(size: [usize; 2]) -> Matrix3<f64> {
    let w = size[0] as f64;
    let h = size[1] as f64;
    let f = (w / 2.0) / (30f64.to_radians()).tan();
    Matrix3::new(
        f,
        0.0,
        (w - 1.0) / 2.0,
        0.0,
        f,
        (h - 1.0) / 2.0,
        0.0,
        0.0,
        1.0,
    )
}

/// What a camera ray saw.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Surface {
    Sky,
    Terrain(TerrainHit),
    /// Body part index.
    Body(u8),
}

#[derive(Clone, Copy, Debug)]
struct Hit {
    depth: f64,
    normal: Vector3<f64>,
    point: Point3<f64>,
    surface: Surface,
}

/// Ray casts one view of the terrain and (optionally) the body.
/// The posed body for ray casting: its BVH mesh, the part of each vertex, the faces.
type BodyMesh<'a> = (TriMesh, &'a [u8], &'a [[u32; 3]]);

struct Renderer<'a> {
    terrain: &'a Terrain,
    mesh: Option<BodyMesh<'a>>,
    /// Pixel rectangle where the body can appear (u0, v0, u1, v1), at the render size.
    body_rect: Option<[f64; 4]>,
}

impl Renderer<'_> {
    fn cast(&self, world_from_camera: &Matrix4<f64>, k: &Matrix3<f64>, u: f64, v: f64) -> Hit {
        let r = world_from_camera.fixed_view::<3, 3>(0, 0);
        let o = Point3::from(world_from_camera.fixed_view::<3, 1>(0, 3).into_owned());
        let dc = Vector3::new(
            (u - k[(0, 2)]) / k[(0, 0)],
            (v - k[(1, 2)]) / k[(1, 1)],
            1.0,
        );
        let d = r * dc;
        let mut best = Hit {
            depth: f64::INFINITY,
            normal: Vector3::z(),
            point: o,
            surface: Surface::Sky,
        };
        if let Some((t, n, what)) = self.terrain.ray(&o, &d) {
            best = Hit {
                depth: t,
                normal: n,
                point: o + d * t,
                surface: Surface::Terrain(what),
            };
        }
        if let (Some((mesh, part_of_vertex, faces)), Some(rect)) = (&self.mesh, self.body_rect)
            && u >= rect[0]
            && u <= rect[2]
            && v >= rect[1]
            && v <= rect[3]
        {
            let ray = Ray::new(
                parry3d::math::Vector::new(o.x as f32, o.y as f32, o.z as f32),
                parry3d::math::Vector::new(d.x as f32, d.y as f32, d.z as f32),
            );
            // The composite-shape query reports which triangle was hit (→ body part).
            let hit = parry3d::shape::CompositeShapeRef(mesh).cast_local_ray_and_get_normal(
                &ray,
                best.depth.min(1e4) as f32,
                true,
            );
            if let Some((triangle, hit)) = hit {
                let t = f64::from(hit.time_of_impact);
                if t < best.depth {
                    let part = faces
                        .get(triangle as usize)
                        .map_or(0, |f| part_of_vertex[f[0] as usize]);
                    let n = Vector3::new(
                        f64::from(hit.normal.x),
                        f64::from(hit.normal.y),
                        f64::from(hit.normal.z),
                    );
                    best = Hit {
                        depth: t,
                        normal: n,
                        point: o + d * t,
                        surface: Surface::Body(part),
                    };
                }
            }
        }
        best
    }
}

/// Pixel rectangle covering the projection of the body's bounding box, or the whole
/// frame when a corner is behind the camera.
fn body_rect(
    vertices: &[Point3<f64>],
    world_from_camera: &Matrix4<f64>,
    k: &Matrix3<f64>,
) -> [f64; 4] {
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for v in vertices {
        lo = lo.inf(&v.coords);
        hi = hi.sup(&v.coords);
    }
    let r = world_from_camera.fixed_view::<3, 3>(0, 0).transpose();
    let c = world_from_camera.fixed_view::<3, 1>(0, 3).into_owned();
    let mut rect = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..8 {
        let p = Vector3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let q = r * (p - c);
        if q.z < 0.05 {
            return [
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::INFINITY,
            ];
        }
        let u = k[(0, 0)] * q.x / q.z + k[(0, 2)];
        let v = k[(1, 1)] * q.y / q.z + k[(1, 2)];
        rect = [
            rect[0].min(u),
            rect[1].min(v),
            rect[2].max(u),
            rect[3].max(v),
        ];
    }
    [rect[0] - 2.0, rect[1] - 2.0, rect[2] + 2.0, rect[3] + 2.0]
}

const PART_COLOURS: [[f32; 3]; 17] = [
    [0.20, 0.35, 0.70], // torso: shirt
    [0.85, 0.65, 0.52], // neck
    [0.85, 0.65, 0.52], // head
    [0.20, 0.35, 0.70], // left upper arm
    [0.85, 0.65, 0.52], // left forearm
    [0.80, 0.60, 0.48], // left hand
    [0.18, 0.18, 0.22], // left thigh
    [0.18, 0.18, 0.22], // left shin
    [0.90, 0.90, 0.90], // left foot
    [0.20, 0.35, 0.70], // right upper arm
    [0.85, 0.65, 0.52], // right forearm
    [0.80, 0.60, 0.48], // right hand
    [0.18, 0.18, 0.22], // right thigh
    [0.18, 0.18, 0.22], // right shin
    [0.90, 0.90, 0.90], // right foot
    [0.5, 0.5, 0.5],
    [0.5, 0.5, 0.5],
];

fn shade(hit: &Hit, view_dir: &Vector3<f64>) -> [u8; 3] {
    let albedo: [f32; 3] = match hit.surface {
        Surface::Sky => {
            let up = (-view_dir.normalize().z).clamp(-1.0, 1.0) as f32;
            let t = (0.5 - 0.5 * up).clamp(0.0, 1.0);
            return [
                (150.0 + 60.0 * t) as u8,
                (185.0 + 40.0 * t) as u8,
                (230.0 + 20.0 * t) as u8,
            ];
        }
        Surface::Terrain(TerrainHit::Ground) => {
            let cx = (hit.point.x / 0.5).floor() as i64;
            let cy = (hit.point.y / 0.5).floor() as i64;
            if (cx + cy) % 2 == 0 {
                [0.55, 0.55, 0.5]
            } else {
                [0.45, 0.46, 0.42]
            }
        }
        Surface::Terrain(TerrainHit::Box(i)) => {
            if i % 2 == 0 {
                [0.72, 0.52, 0.30]
            } else {
                [0.55, 0.62, 0.40]
            }
        }
        Surface::Body(p) => PART_COLOURS[(p as usize).min(PART_COLOURS.len() - 1)],
    };
    let light = Vector3::new(0.35, -0.55, 0.76).normalize();
    let mut n = hit.normal;
    if n.dot(view_dir) > 0.0 {
        n = -n;
    }
    let l = 0.35 + 0.65 * n.dot(&light).max(0.0) as f32;
    let fog = (1.0 - (hit.depth as f32 / 40.0)).clamp(0.6, 1.0);
    albedo.map(|a| ((a * l * fog + 0.75 * (1.0 - fog)).clamp(0.0, 1.0) * 255.0) as u8)
}

/// Generates one of the built-in scenes (the error model of the table above).
pub fn generate(kind: SceneKind, options: &SynthOptions) -> SynthClip {
    let body = BodyModel::new();
    let motion = scene_motion(kind, &body);
    generate_scene(motion, body, options, &FrontEnd::builtin())
}

/// Renders a staged motion (a built-in scene or a capture, [`captured`]) as the front end
/// would see it, with the given camera and error model.
pub fn generate_scene(
    motion: SceneMotion,
    body: BodyModel,
    options: &SynthOptions,
    front: &FrontEnd,
) -> SynthClip {
    let name = motion.name.clone();
    let n = motion.poses.len();
    let mut rng_cam = rng_for(options.seed, &name, "camera");
    let cams = match front.camera {
        CameraStyle::Builtin => camera_path(&motion, &mut rng_cam, [3.4, 0.6], [1.35, 0.25]),
        CameraStyle::Handheld => camera_path(&motion, &mut rng_cam, [2.5, 3.5], [1.0, 1.0]),
        CameraStyle::Static => static_camera(&motion, &mut rng_cam),
    };
    let k_depth = intrinsics_for(options.depth_size);
    let sx = options.image_size[0] as f64 / options.depth_size[0] as f64;
    let sy = options.image_size[1] as f64 / options.depth_size[1] as f64;
    let mut k_image = k_depth;
    k_image[(0, 0)] *= sx;
    k_image[(0, 2)] *= sx;
    k_image[(1, 1)] *= sy;
    k_image[(1, 2)] *= sy;
    let [dw, dh] = options.depth_size;
    let [iw, ih] = options.image_size;
    let model = &front.errors;

    // Render every frame (clean metric depth, mask, RGB) in parallel.
    let rendered: Vec<(Vec<f32>, Vec<u8>, Vec<u8>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let verts: Vec<parry3d::math::Vector> = motion.vertices[i]
                .iter()
                .map(|v| parry3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32))
                .collect();
            let mesh = TriMesh::new(verts, body.faces.clone()).ok();
            let cam = &cams[i];
            let mut r = Renderer {
                terrain: &motion.terrain,
                mesh: mesh.map(|m| (m, body.part_of_vertex.as_slice(), body.faces.as_slice())),
                body_rect: Some(body_rect(&motion.vertices[i], cam, &k_depth)),
            };
            let mut depth = vec![0f32; dw * dh];
            let mut mask = vec![0u8; dw * dh];
            for v in 0..dh {
                for u in 0..dw {
                    let hit = r.cast(cam, &k_depth, u as f64, v as f64);
                    let idx = v * dw + u;
                    if hit.surface != Surface::Sky {
                        depth[idx] = hit.depth as f32;
                    }
                    mask[idx] = u8::from(matches!(hit.surface, Surface::Body(_)));
                }
            }
            let mut rgb = Vec::new();
            if options.frames {
                r.body_rect = Some(body_rect(&motion.vertices[i], cam, &k_image));
                rgb = vec![0u8; iw * ih * 3];
                let rot = cam.fixed_view::<3, 3>(0, 0).into_owned();
                for v in 0..ih {
                    for u in 0..iw {
                        let hit = r.cast(cam, &k_image, u as f64, v as f64);
                        let dir = rot
                            * Vector3::new(
                                (u as f64 - k_image[(0, 2)]) / k_image[(0, 0)],
                                (v as f64 - k_image[(1, 2)]) / k_image[(1, 1)],
                                1.0,
                            );
                        let c = shade(&hit, &dir);
                        rgb[(v * iw + u) * 3..(v * iw + u) * 3 + 3].copy_from_slice(&c);
                    }
                }
            }
            (depth, mask, rgb)
        })
        .collect();

    // Scale and π³ world.
    let mut rng = rng_for(options.seed, &name, "frontend");
    let [a_lo, a_hi] = model.alpha_range;
    let alpha = (rng.random::<f64>() * (a_hi.ln() - a_lo.ln()) + a_lo.ln()).exp();
    let world_from_cam0 = cams[0];
    let cam0_from_world = world_from_cam0
        .try_inverse()
        .unwrap_or_else(Matrix4::identity);
    let pi3_from_cam: Vec<[[f64; 4]; 4]> = cams
        .iter()
        .map(|c| {
            let mut m = cam0_from_world * c;
            for r in 0..3 {
                m[(r, 3)] /= alpha;
            }
            to_rows4(&m)
        })
        .collect();

    let clean_depth: Vec<&[f32]> = rendered.iter().map(|(d, _, _)| d.as_slice()).collect();
    let (depth, conf) = frontend::corrupt_depth(
        &clean_depth,
        [dw, dh],
        alpha,
        model,
        &mut rng,
        options.seed,
        &name,
    );
    let masks: Vec<&[u8]> = rendered.iter().map(|(_, m, _)| m.as_slice()).collect();
    let person = frontend::corrupt_masks(&masks, [dw, dh], model, options.seed, &name);
    let observed = frontend::observe_human(
        &motion,
        &body,
        &cams,
        &k_image,
        [iw, ih],
        (&clean_depth, &k_depth, [dw, dh]),
        model,
        &mut rng,
        options.seed,
        &name,
    );

    // Ground truth: joints in the export frame and LiDAR-like samples of the terrain that
    // the cameras saw.
    let joints_world: Vec<f32> = motion
        .poses
        .iter()
        .flat_map(|p| {
            p.position
                .iter()
                .flat_map(|q| [q.x as f32, q.y as f32, q.z as f32])
        })
        .collect();
    let lidar = Renderer {
        terrain: &motion.terrain,
        mesh: None,
        body_rect: None,
    };
    let mut samples = Vec::new();
    for cam in cams.iter().step_by(10) {
        for v in (0..dh).step_by(3) {
            for u in (0..dw).step_by(3) {
                let hit = lidar.cast(cam, &k_depth, u as f64, v as f64);
                if hit.surface != Surface::Sky && hit.depth < LIDAR_RANGE_M {
                    samples.push(hit.point.coords);
                }
            }
        }
    }
    let scene_points = voxel_downsample(&samples, 0.02)
        .into_iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();

    let meta = ClipMeta {
        format: FORMAT_V1.to_string(),
        name: name.clone(),
        fps: FPS,
        frames: n,
        depth_size: options.depth_size,
        image_size: options.image_size,
        joint_names: BODY_JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        keypoint_joints: (0..NUM_BODY_JOINTS).collect(),
        frames_dir: options.frames.then(|| "frames".to_string()),
        video: None,
    };
    let mut k_rows = [[0.0; 3]; 3];
    for (r, row) in k_rows.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = k_depth[(r, c)];
        }
    }
    let nv = body.num_vertices();
    let clip = Clip {
        meta,
        scene: SceneArrays {
            depth,
            conf: Some(conf),
            world_from_camera: pi3_from_cam,
            intrinsics: k_rows,
        },
        masks: MaskArrays { person },
        human: HumanArrays {
            num_vertices: nv,
            vertices: observed.vertices,
            faces: body.faces.clone(),
            joints: observed.joints,
            keypoints_2d: observed.keypoints,
            transl: observed.transl,
            vertex_part: Some(body.vertex_part.clone()),
            smplx_params: Vec::new(),
        },
        ground_truth: Some(GroundTruth {
            joints_world,
            scene_points,
            scale: alpha,
            world_from_pi3: to_rows4(&world_from_cam0),
        }),
        frames: None,
    };
    let rgb = rendered
        .into_iter()
        .map(|(_, _, c)| c)
        .filter(|c| !c.is_empty())
        .collect();
    SynthClip {
        clip,
        rgb,
        motion,
        world_from_camera: cams,
        body,
    }
}

/// A zero-mean Gaussian sampler (Box–Muller) with standard deviation `sigma`.
struct Gauss(f64);

impl Gauss {
    fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        let u1 = rng.random::<f64>().max(1e-300);
        let u2 = rng.random::<f64>();
        self.0 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn to_rows4(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = m[(r, c)];
        }
    }
    out
}

/// Contact and penetration figures of a scene's true motion (used by tests and the
/// closing report): for each limb in planned contact, the gap between its labelled
/// vertices (soles / palms) and the terrain.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MotionCheck {
    /// Max over planned foot-contact frames of the lowest sole vertex's |distance|, m.
    pub foot_gap_max_m: f64,
    /// Max over planned hand-contact frames of the lowest palm vertex's |distance|, m.
    pub hand_gap_max_m: f64,
    /// Max penetration of any vertex, excluding the labelled vertices in contact, m.
    pub penetration_max_m: f64,
    /// Frame and body part (index into the body's part list) of that deepest vertex.
    pub penetration_at: (usize, u8),
    /// Frames with at least one planned hand contact.
    pub hand_contact_frames: usize,
}

/// Measures how well a motion's contacts rest on its terrain.
pub fn check_motion(motion: &SceneMotion, body: &BodyModel) -> MotionCheck {
    use crate::skeleton::VertexPart;
    let mut out = MotionCheck::default();
    for (f, verts) in motion.vertices.iter().enumerate() {
        let flags = motion.contacts[f];
        let mut lowest = [f64::INFINITY; 4];
        for (k, (v, &part)) in verts.iter().zip(&body.vertex_part).enumerate() {
            let d = motion.terrain.distance(v);
            let slot = match VertexPart::from_u8(part) {
                Some(VertexPart::LeftFoot) => Some(0),
                Some(VertexPart::RightFoot) => Some(1),
                Some(VertexPart::LeftHand) => Some(2),
                Some(VertexPart::RightHand) => Some(3),
                _ => None,
            };
            if let Some(s) = slot {
                lowest[s] = lowest[s].min(d);
                if flags[s] {
                    continue;
                }
            }
            if -d > out.penetration_max_m {
                out.penetration_max_m = -d;
                out.penetration_at = (f, body.part_of_vertex[k]);
            }
        }
        for s in 0..4 {
            if flags[s] {
                let gap = lowest[s].abs();
                if s < 2 {
                    out.foot_gap_max_m = out.foot_gap_max_m.max(gap);
                } else {
                    out.hand_gap_max_m = out.hand_gap_max_m.max(gap);
                }
            }
        }
        if flags[2] || flags[3] {
            out.hand_contact_frames += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contacts_rest_on_the_terrain_in_every_scene() {
        let body = BodyModel::new();
        for kind in SceneKind::ALL {
            let m = scene_motion(kind, &body);
            let c = check_motion(&m, &body);
            println!("{kind}: {} frames, {c:?}", m.poses.len());
            assert!(c.foot_gap_max_m < 0.01, "{kind}: feet {c:?}");
            if matches!(
                kind,
                SceneKind::Cb1 | SceneKind::Cb2 | SceneKind::Sv1 | SceneKind::Sv2 | SceneKind::Jcd1
            ) {
                assert!(c.hand_contact_frames > 5, "{kind}: no hand contact");
                assert!(c.hand_gap_max_m < 0.01, "{kind}: hands {c:?}");
            }
            // Measured: 0 in walk1 jb1 jb2 cb1 jcd1, 0.2 mm in cb2, 9.5 mm in sv1 sv2
            // (the forearm on the box top during the vault).
            assert!(c.penetration_max_m < 0.01, "{kind}: penetration {c:?}");
        }
    }
}
