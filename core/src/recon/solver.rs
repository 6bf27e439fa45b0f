//! The alignment and consistency optimisation as a steppable Levenberg–Marquardt solver.
//!
//! Variables: one translation δ_t per frame (metres, camera frame, added to every vertex of
//! that frame: pose and shape stay fixed, so a frame's body moves rigidly) and the scene
//! scale α. A metric human vertex in the π³-aligned metric world is
//! `v_w = R_t (v_c + δ_t) + α p_t`; a scene point x (π³ units) sits at α x; the TSDF built
//! once in π³ units answers `d_α(x) = α d₁(x/α)`.
//!
//! α moves in the alignment stage only; consistency keeps the alignment's α and moves the
//! translations. The body-depth Chamfer observes α through hundreds of points a frame,
//! while the consistency terms are biased in it: the penetration term against a terrain
//! reconstructed a few centimetres wrong is lowered most cheaply by shrinking the whole
//! scene (on the real-motion benchmark's climb2, alignment α +1.0 %, after consistency
//! −52 %; +1.5 % with λp = 0), and the velocity part of the smoothness term scales as α².
//!
//! Why Gauss–Newton/LM on a banded system rather than a first-order method: every term but
//! smoothness touches one frame (and α), smoothness touches three consecutive frames, so
//! the normal matrix is block-banded (3×3 blocks, bandwidth 2) with one dense border for α.
//! Its factorisation costs O(T) — for 300 frames far less than evaluating the residuals —
//! and GN converges in a handful of steps where gradient descent needs hundreds, which is
//! what makes "change a weight, watch it converge" possible at 60 Hz.
//!
//! Everything per frame that does not depend on (δ, α) is precomputed in [`Problem`]:
//! camera-frame vertices of the penetration subset and the feet, camera-facing vertices and
//! person depth points (with k-d trees in their own frames, so correspondences are found
//! without rebuilding anything), keypoint joints. Nearest-neighbour correspondences and the
//! penetration active set are refreshed every [`ReconSettings::refresh_every`] steps.

use super::banded::{BandedSystem, SolveOptions};
use super::settings::ReconSettings;
use crate::bundle::Clip;
use crate::geometry::PointIndex;
use crate::scene::points::mat4;
use crate::skeleton::VertexPart;
use crate::stats::median;
use crate::tsdf::Tsdf;
use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Frames are evaluated in this many fixed chunks (in parallel), whatever the thread count.
const EVAL_CHUNKS: usize = 32;
use std::sync::Arc;

/// A scene contact: a human vertex (camera frame, metres) paired with a scene point (π³
/// world units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactPair {
    /// The body vertex's index (the same vertex in two frames holds still: L_st).
    pub vertex: u32,
    pub vertex_c: Vector3<f64>,
    pub point: Vector3<f64>,
}

/// Per-frame data of the problem, independent of (δ, α).
#[derive(Clone)]
struct Frame {
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
    transl: Vector3<f64>,
    /// (camera-frame joint, observed pixel, confidence).
    keypoints: Vec<(Vector3<f64>, [f64; 2], f64)>,
    facing: Vec<Vector3<f64>>,
    facing_index: PointIndex,
    person: Vec<Vector3<f64>>,
    person_index: PointIndex,
    pen: Vec<Vector3<f64>>,
    feet: [Vec<Vector3<f64>>; 2],
    contacts: Vec<ContactPair>,
    /// Unit surface normal at each contact's scene point (π³ world axes).
    contact_normals: Vec<Vector3<f64>>,
    /// The contact vertices this frame shares with the next one (L_st): their camera-frame
    /// positions in this frame and the next, and the surface's tangent projector.
    still: Vec<(Vector3<f64>, Vector3<f64>, Matrix3<f64>)>,
}

/// Everything the optimiser needs, precomputed once per clip.
pub struct Problem {
    /// Shared between problems of the same clip and inputs ([`Problem::with_tsdf`]);
    /// copied when contacts are set on a shared one.
    frames: Arc<Vec<Frame>>,
    fps: f64,
    k_image: [f64; 4],
    tsdf: Arc<Tsdf>,
}

/// The variables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub delta: Vec<Vector3<f64>>,
    pub alpha: f64,
}

/// Each term's value (unweighted, as the paper defines it) and the weighted total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Losses {
    pub j2d: f64,
    pub depth: f64,
    pub contact: f64,
    pub penetration: f64,
    pub smooth: f64,
    pub foot_snap: f64,
    /// L_st: a contact vertex's slide along the surface between consecutive frames
    /// (absent in reports written before it: 0).
    #[serde(default)]
    pub still: f64,
    pub total: f64,
}

/// What a step reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub iteration: usize,
    pub losses: Losses,
    pub alpha: f64,
    /// The step was accepted (the loss went down).
    pub accepted: bool,
    pub converged: bool,
    pub damping: f64,
}

/// Which terms a stage uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stage {
    /// L_align only (the metric-scale alignment).
    Alignment,
    /// All five terms.
    Consistency,
}

fn sample<T: Clone>(v: &[T], n: usize) -> Vec<T> {
    if v.len() <= n || n == 0 {
        return v.to_vec();
    }
    let step = v.len() as f64 / n as f64;
    (0..n)
        .map(|i| v[(i as f64 * step) as usize].clone())
        .collect()
}

/// Farthest-point sampling of `n` indices (deterministic, starting at vertex 0).
pub fn farthest_point_subset(points: &[Vector3<f64>], n: usize) -> Vec<usize> {
    if points.is_empty() {
        return Vec::new();
    }
    let n = n.min(points.len());
    let mut chosen = vec![0usize];
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| (p - points[0]).norm_squared())
        .collect();
    while chosen.len() < n {
        let (i, _) = d
            .iter()
            .enumerate()
            .fold((0, -1.0), |b, (i, &x)| if x > b.1 { (i, x) } else { b });
        chosen.push(i);
        for (k, p) in points.iter().enumerate() {
            d[k] = d[k].min((p - points[i]).norm_squared());
        }
    }
    chosen
}

/// The person's depth points whose depth, relative to their median, lies within the body's
/// own relative depth range (its vertices' depths over their median, widened by
/// [`DEPTH_BAND_MARGIN`]); all of them when fewer than 10.
///
/// A SAM2 mask's boundary is off by a pixel or so, and a person 5 m away is a few pixels
/// wide at the limbs: on the real-motion benchmark's climb0 up to 22 % of a frame's mask
/// pixels saw the background metres behind the person. Their Chamfer pairs all pulled α down (bringing
/// the far points nearer lowers their Huber loss), and on 5 of 14 clips the alignment slid
/// to α → 0 (a 1-pixel boundary shift alone took climb0 from −2.2 % to −98 %). Ratios make
/// the band independent of the unknown scale and of the body's error along the ray.
fn within_body_depth(points: Vec<Vector3<f64>>, body: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    if points.len() < 10 {
        return points;
    }
    let (Some(zb), Some(zp)) = (
        median(body.iter().map(|v| v.z).collect()),
        median(points.iter().map(|q| q.z).collect()),
    ) else {
        return points;
    };
    if zb <= 0.0 || zp <= 0.0 {
        return points;
    }
    let (lo, hi) = body.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v.z / zb), hi.max(v.z / zb))
    });
    let (lo, hi) = (lo - DEPTH_BAND_MARGIN, hi + DEPTH_BAND_MARGIN);
    points
        .into_iter()
        .filter(|q| (lo..=hi).contains(&(q.z / zp)))
        .collect()
}

/// Relative depth margin around the body's depth range for [`within_body_depth`]: 5 % of the
/// person's depth (25 cm at 5 m), well above π³'s smooth depth error.
const DEPTH_BAND_MARGIN: f64 = 0.05;

/// [`Problem::new`] a few frames at a time: the browser's studio builds it between
/// repaints (one piece took 200 ms on a small clip, against a frame budget of a few
/// ms). The same problem, bit for bit, whatever the pieces.
pub struct ProblemSteps {
    /// The penetration subset: farthest points of frame 0 plus every 4th contact vertex.
    pen_idx: Vec<usize>,
    /// A dozen vertices of each foot.
    feet_idx: [Vec<usize>; 2],
    frames: Vec<Frame>,
}

impl ProblemSteps {
    /// What every frame shares (from the first frame's body).
    pub fn new(clip: &Clip, settings: &ReconSettings) -> Self {
        let nv = clip.human.num_vertices;
        let parts = clip
            .human
            .vertex_part
            .clone()
            .unwrap_or_else(|| vec![0; nv]);
        let frame0: Vec<Vector3<f64>> = (0..nv).map(|i| body_vertex(clip, 0, i)).collect();
        let mut pen_idx = farthest_point_subset(&frame0, settings.penetration_vertices as usize);
        pen_idx.extend((0..nv).filter(|&i| parts[i] != 0).step_by(4));
        pen_idx.sort_unstable();
        pen_idx.dedup();
        let feet_idx: [Vec<usize>; 2] = [VertexPart::LeftFoot, VertexPart::RightFoot].map(|p| {
            sample(
                &(0..nv).filter(|&i| parts[i] == p as u8).collect::<Vec<_>>(),
                12,
            )
        });
        Self {
            pen_idx,
            feet_idx,
            frames: Vec::new(),
        }
    }

    /// Builds up to `frames` more frames (in parallel); `true` once every frame is built.
    pub fn step(&mut self, clip: &Clip, settings: &ReconSettings, frames: usize) -> bool {
        let start = self.frames.len();
        let end = start.saturating_add(frames.max(1)).min(clip.meta.frames);
        let more: Vec<Frame> = (start..end)
            .into_par_iter()
            .map(|t| self.frame(clip, settings, t))
            .collect();
        self.frames.extend(more);
        self.frames.len() >= clip.meta.frames
    }

    /// The problem of the frames built, over `tsdf` (π³ units).
    pub fn finish(self, clip: &Clip, tsdf: Arc<Tsdf>) -> Problem {
        let meta = &clip.meta;
        let k = clip.scene.intrinsics;
        let (sx, sy) = (
            meta.image_size[0] as f64 / meta.depth_w() as f64,
            meta.image_size[1] as f64 / meta.depth_h() as f64,
        );
        Problem {
            frames: Arc::new(self.frames),
            fps: meta.fps,
            k_image: [k[0][0] * sx, k[1][1] * sy, k[0][2] * sx, k[1][2] * sy],
            tsdf,
        }
    }

    /// Frame `t`'s data: camera, keypoints, camera-facing vertices, person depth points.
    fn frame(&self, clip: &Clip, settings: &ReconSettings, t: usize) -> Frame {
        let meta = &clip.meta;
        let nv = clip.human.num_vertices;
        let nj = meta.joint_names.len();
        let (dw, dh) = (meta.depth_w(), meta.depth_h());
        let k = clip.scene.intrinsics;
        let vert = |t: usize, i: usize| body_vertex(clip, t, i);
        let cos_facing = settings.facing_angle_deg.to_radians().cos();
        let faces = &clip.human.faces;
        let m = mat4(&clip.scene.world_from_camera[t]);
        let rot: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let pos: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
        let tr = clip.human.transl[t];
        let transl = Vector3::new(f64::from(tr[0]), f64::from(tr[1]), f64::from(tr[2]));
        let keypoints = meta
            .keypoint_joints
            .iter()
            .enumerate()
            .filter_map(|(kk, &j)| {
                let o = (t * meta.keypoint_joints.len() + kk) * 3;
                let kp = &clip.human.keypoints_2d[o..o + 3];
                let conf = f64::from(kp[2]);
                (conf >= settings.j2d_min_confidence && j < nj).then(|| {
                    let jo = (t * nj + j) * 3;
                    let jc = &clip.human.joints[jo..jo + 3];
                    (
                        Vector3::new(f64::from(jc[0]), f64::from(jc[1]), f64::from(jc[2])),
                        [f64::from(kp[0]), f64::from(kp[1])],
                        conf,
                    )
                })
            })
            .collect();
        // Camera-facing vertices: vertex normal within the angle of the view ray.
        let verts: Vec<Vector3<f64>> = (0..nv).map(|i| vert(t, i)).collect();
        let mut normals = vec![Vector3::zeros(); nv];
        for f in faces {
            let [a, b, c] = f.map(|i| i as usize);
            let n = (verts[b] - verts[a]).cross(&(verts[c] - verts[a]));
            normals[a] += n;
            normals[b] += n;
            normals[c] += n;
        }
        let facing_all: Vec<Vector3<f64>> = verts
            .iter()
            .zip(&normals)
            .filter(|(v, n)| n.norm() > 0.0 && (-v.normalize()).dot(&n.normalize()) >= cos_facing)
            .map(|(v, _)| *v)
            .collect();
        let facing = sample(&facing_all, settings.depth_vertices_per_frame as usize);
        // Person depth points (camera frame, π³ units), mask eroded by one pixel.
        let depth = &clip.scene.depth[t * dw * dh..(t + 1) * dw * dh];
        let mask = &clip.masks.person[t * dw * dh..(t + 1) * dw * dh];
        let mut person_all = Vec::new();
        for v in 1..dh.saturating_sub(1) {
            for u in 1..dw.saturating_sub(1) {
                let i = v * dw + u;
                let inner = mask[i] != 0
                    && mask[i - 1] != 0
                    && mask[i + 1] != 0
                    && mask[i - dw] != 0
                    && mask[i + dw] != 0;
                let d = f64::from(depth[i]);
                if inner && d.is_finite() && d > 0.0 {
                    person_all.push(Vector3::new(
                        (u as f64 - k[0][2]) / k[0][0] * d,
                        (v as f64 - k[1][2]) / k[1][1] * d,
                        d,
                    ));
                }
            }
        }
        let person_all = within_body_depth(person_all, &verts);
        let person = sample(&person_all, settings.depth_points_per_frame as usize);
        Frame {
            rot,
            pos,
            transl,
            keypoints,
            facing_index: PointIndex::new(&facing),
            facing,
            person_index: PointIndex::new(&person),
            person,
            pen: self.pen_idx.iter().map(|&i| verts[i]).collect(),
            feet: [
                self.feet_idx[0].iter().map(|&i| verts[i]).collect(),
                self.feet_idx[1].iter().map(|&i| verts[i]).collect(),
            ],
            contacts: Vec::new(),
            contact_normals: Vec::new(),
            still: Vec::new(),
        }
    }
}

/// Vertex `i` of the body at frame `t` (camera frame, π³ units).
fn body_vertex(clip: &Clip, t: usize, i: usize) -> Vector3<f64> {
    let o = (t * clip.human.num_vertices + i) * 3;
    let v = &clip.human.vertices[o..o + 3];
    Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
}

impl Problem {
    /// Whether two settings give the same [`Problem::new`] but for the TSDF: the fields
    /// it reads (a problem of the one is [`Problem::with_tsdf`] of the other's).
    pub fn same_inputs(a: &ReconSettings, b: &ReconSettings) -> bool {
        a.depth_points_per_frame == b.depth_points_per_frame
            && a.depth_vertices_per_frame == b.depth_vertices_per_frame
            && a.facing_angle_deg == b.facing_angle_deg
            && a.j2d_min_confidence == b.j2d_min_confidence
            && a.penetration_vertices == b.penetration_vertices
    }

    /// This problem over another terrain, without contacts: what [`Problem::new`] gives
    /// with `tsdf` (its per-frame data depends on the clip and [`Problem::same_inputs`]
    /// alone), at no cost.
    pub fn with_tsdf(&self, tsdf: Arc<Tsdf>) -> Self {
        let mut frames = self.frames.clone();
        if frames.iter().any(|f| !f.contacts.is_empty()) {
            for f in Arc::make_mut(&mut frames).iter_mut() {
                f.contacts.clear();
                f.contact_normals.clear();
            }
        }
        Self {
            frames,
            fps: self.fps,
            k_image: self.k_image,
            tsdf,
        }
    }

    /// Precomputes the per-frame data of a clip. `tsdf` is in π³ units.
    pub fn new(clip: &Clip, tsdf: Arc<Tsdf>, settings: &ReconSettings) -> Self {
        let mut steps = ProblemSteps::new(clip, settings);
        steps.step(clip, settings, usize::MAX);
        steps.finish(clip, tsdf)
    }

    /// Frame `t`'s camera rotation (camera → π³ world): a change δ of its translation
    /// moves the body by `R_t δ`.
    pub fn frame_rotation(&self, t: usize) -> Matrix3<f64> {
        self.frames[t].rot
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// The TSDF the terms query (π³ units).
    pub fn tsdf(&self) -> Arc<Tsdf> {
        self.tsdf.clone()
    }

    /// Replaces the scene contacts of every frame (camera-frame vertex, π³ world point).
    /// Each contact's surface normal is taken from the TSDF at its scene point.
    pub fn set_contacts(&mut self, contacts: Vec<Vec<ContactPair>>) {
        let tsdf = self.tsdf.clone();
        let frames = Arc::make_mut(&mut self.frames);
        for (f, c) in frames.iter_mut().zip(contacts) {
            f.contact_normals = c
                .iter()
                .map(|p| {
                    let (_, g) = tsdf.distance_and_gradient(&p.point);
                    if g.norm() > 1e-9 {
                        g.normalize()
                    } else {
                        Vector3::z()
                    }
                })
                .collect();
            f.contacts = c;
        }
        // A vertex in contact on two consecutive frames: its two positions and the
        // surface's tangent plane (at the first), for L_st.
        for t in 0..frames.len() {
            let still = match frames.get(t + 1) {
                Some(next) => {
                    let here = &frames[t];
                    here.contacts
                        .iter()
                        .zip(&here.contact_normals)
                        .filter_map(|(c, n)| {
                            let other = next.contacts.iter().find(|o| o.vertex == c.vertex)?;
                            Some((
                                c.vertex_c,
                                other.vertex_c,
                                Matrix3::identity() - n * n.transpose(),
                            ))
                        })
                        .collect()
                }
                None => Vec::new(),
            };
            frames[t].still = still;
        }
    }

    /// The initial state: δ = 0 and α from the depth of the person's points against the
    /// body (over frames, the median of the ratio of the frame's median body depth to its
    /// median point depth), so the alignment starts near.
    pub fn initial_state(&self) -> State {
        let mut ratios: Vec<f64> = self
            .frames
            .iter()
            .filter_map(|f| {
                let zb = median(f.facing.iter().map(|v| v.z).collect()).unwrap_or(0.0);
                let zp = median(f.person.iter().map(|v| v.z).collect()).unwrap_or(0.0);
                (f.facing.len() > 5 && f.person.len() > 5 && zp > 0.0).then_some(zb / zp)
            })
            .collect();
        ratios.sort_by(f64::total_cmp);
        let alpha = ratios.get(ratios.len() / 2).copied().unwrap_or(1.0);
        State {
            delta: vec![Vector3::zeros(); self.frames.len()],
            alpha,
        }
    }

    /// World (π³-aligned, metric) position of a camera-frame point of frame `t`.
    pub fn world(&self, t: usize, v_c: &Vector3<f64>, s: &State) -> Vector3<f64> {
        let f = &self.frames[t];
        f.rot * (v_c + s.delta[t]) + f.pos * s.alpha
    }

    /// The pelvis trajectory (π³-aligned metric world).
    pub fn pelvis_world(&self, s: &State) -> Vec<Vector3<f64>> {
        (0..self.frames.len())
            .map(|t| self.world(t, &self.frames[t].transl, s))
            .collect()
    }
}

/// Normalising counts of the per-frame terms (sums over all frames).
struct Norms {
    keypoints: usize,
    depth: usize,
    contacts: usize,
    pen: usize,
    frames: usize,
}

impl Losses {
    fn add(&self, o: &Losses) -> Losses {
        Losses {
            j2d: self.j2d + o.j2d,
            depth: self.depth + o.depth,
            contact: self.contact + o.contact,
            penetration: self.penetration + o.penetration,
            smooth: self.smooth + o.smooth,
            foot_snap: self.foot_snap + o.foot_snap,
            still: self.still + o.still,
            total: self.total + o.total,
        }
    }
}

/// Correspondences and active sets, refreshed every few steps.
#[derive(Default)]
struct Cache {
    /// Per frame: (facing vertex index, person point index) pairs, both directions.
    depth_pairs: Vec<Vec<(usize, usize)>>,
    /// Per frame: indices of penetration-subset vertices near or inside the terrain.
    pen_active: Vec<Vec<usize>>,
}

/// Accumulates one residual into the normal equations. `jac` lists (frame, d×3 Jacobian
/// rows as a Matrix3 with unused rows zero); `ja` the α column.
#[inline]
fn accumulate(
    sys: &mut BandedSystem,
    jac: &[(usize, Matrix3<f64>)],
    ja: Vector3<f64>,
    r: Vector3<f64>,
    w: f64,
) {
    sys.add_residual_jacobian::<3>(jac, Some(&ja), &r, w);
}

/// Jacobians of `d_α(x) = α d₁(x/α)` at a vertex of `frame`, where `y = x/α` and
/// `x = R(v + δ) + α p`: ∂/∂δ = Rᵀ∇d₁(y), ∂/∂α = d₁(y) + ∇d₁(y)·(p − y).
fn scaled_distance_jacobian(
    frame: &Frame,
    y: &Vector3<f64>,
    d1: f64,
    g: &Vector3<f64>,
) -> (Vector3<f64>, f64) {
    (frame.rot.transpose() * g, d1 + g.dot(&(frame.pos - y)))
}

/// Accumulates a scalar residual `r` of frame `t` with gradient rows `jd` (δ) and `ja` (α).
#[inline]
fn accumulate_scalar(sys: &mut BandedSystem, t: usize, jd: Vector3<f64>, ja: f64, r: f64, w: f64) {
    let mut j = Matrix3::zeros();
    j.set_row(0, &jd.transpose());
    accumulate(
        sys,
        &[(t, j)],
        Vector3::new(ja, 0.0, 0.0),
        Vector3::new(r, 0.0, 0.0),
        w,
    );
}

fn huber_weight(r: f64, delta: f64) -> f64 {
    if r <= delta { 1.0 } else { delta / r }
}

fn huber(r: f64, delta: f64) -> f64 {
    if r <= delta {
        0.5 * r * r
    } else {
        delta * (r - 0.5 * delta)
    }
}

/// The steppable solver.
pub struct Solver {
    problem: Arc<Problem>,
    pub settings: ReconSettings,
    pub stage: Stage,
    pub state: State,
    damping: f64,
    iteration: usize,
    cache: Cache,
    cycle_start: Option<f64>,
    converged: bool,
    system: BandedSystem,
}

impl Solver {
    pub fn new(problem: Arc<Problem>, settings: ReconSettings, stage: Stage, state: State) -> Self {
        let n = problem.frames();
        let mut s = Self {
            problem,
            settings,
            stage,
            state,
            damping: 1e-3,
            iteration: 0,
            cache: Cache::default(),
            cycle_start: None,
            converged: false,
            system: BandedSystem::new(n),
        };
        s.refresh();
        s
    }

    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    pub fn iteration(&self) -> usize {
        self.iteration
    }

    fn uses(&self, term: &str) -> bool {
        match self.stage {
            Stage::Alignment => matches!(term, "j2d" | "depth"),
            Stage::Consistency => true,
        }
    }

    fn refresh(&mut self) {
        let p = &self.problem;
        let s = &self.state;
        let active_m = self.settings.penetration_active_m;
        let tsdf = &p.tsdf;
        let (pairs, active): (Vec<_>, Vec<_>) = (0..p.frames())
            .into_par_iter()
            .map(|t| {
                let f = &p.frames[t];
                let mut pairs = Vec::with_capacity(f.facing.len() + f.person.len());
                for (i, v) in f.facing.iter().enumerate() {
                    // Body vertex → nearest person point (index in π³ camera units).
                    if let Some(nb) = f.person_index.nearest(&((v + s.delta[t]) / s.alpha)) {
                        pairs.push((i, nb.index));
                    }
                }
                for (j, q) in f.person.iter().enumerate() {
                    if let Some(nb) = f.facing_index.nearest(&(q * s.alpha - s.delta[t])) {
                        pairs.push((nb.index, j));
                    }
                }
                let active: Vec<usize> = f
                    .pen
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| {
                        let x = f.rot * (*v + s.delta[t]) + f.pos * s.alpha;
                        s.alpha * tsdf.distance(&(x / s.alpha)) < active_m
                    })
                    .map(|(i, _)| i)
                    .collect();
                (pairs, active)
            })
            .unzip();
        self.cache.depth_pairs = pairs;
        self.cache.pen_active = active;
    }

    /// Per-frame terms of frame `t` (everything but smoothness).
    fn frame_terms(
        &self,
        s: &State,
        t: usize,
        norm: &Norms,
        mut sys: Option<&mut BandedSystem>,
    ) -> Losses {
        let p = &self.problem;
        let st = &self.settings;
        let mut l = Losses::default();
        let [fx, fy, cx, cy] = p.k_image;
        let counts = |v: usize| v.max(1) as f64;
        let (n_kp, n_depth, n_contacts, n_pen, n) = (
            norm.keypoints,
            norm.depth,
            norm.contacts,
            norm.pen,
            norm.frames,
        );
        let zero = Vector3::zeros();
        let wa = st.lambda_align;
        let f = &p.frames[t];
        let d = s.delta[t];
        // L_J2d: reprojection, in metres at the joint's depth (Huber).
        if self.uses("j2d") && st.lambda_j2d > 0.0 {
            let w0 = wa * st.lambda_j2d / counts(n_kp);
            for (jc, uv, conf) in &f.keypoints {
                let x = jc + d;
                if x.z <= 1e-3 {
                    continue;
                }
                // The pixel error times z/f, i.e. the offset at the joint's depth from
                // the observed ray: r = (x − a z, y − b z) with (a, b) the normalised
                // keypoint — linear in δ, so GN is exact for it.
                let (a, b) = ((uv[0] - cx) / fx, (uv[1] - cy) / fy);
                let r = Vector3::new(x.x - a * x.z, x.y - b * x.z, 0.0);
                let rn = r.norm();
                l.j2d += conf * huber(rn, st.j2d_huber_m) * 2.0 / counts(n_kp);
                if let Some(sys) = sys.as_deref_mut() {
                    let j = Matrix3::new(1.0, 0.0, -a, 0.0, 1.0, -b, 0.0, 0.0, 0.0);
                    accumulate(
                        sys,
                        &[(t, j)],
                        zero,
                        r,
                        w0 * conf * huber_weight(rn, st.j2d_huber_m),
                    );
                }
            }
        }
        // L_d: symmetric Chamfer, body (v + δ) vs α q, on cached correspondences.
        if self.uses("depth") && st.lambda_depth > 0.0 {
            let w0 = wa * st.lambda_depth / counts(n_depth);
            for &(i, j) in &self.cache.depth_pairs[t] {
                let q = f.person[j];
                let r = f.facing[i] + d - q * s.alpha;
                let rn = r.norm();
                l.depth += huber(rn, st.depth_huber_m) * 2.0 / counts(n_depth);
                if let Some(sys) = sys.as_deref_mut() {
                    accumulate(
                        sys,
                        &[(t, Matrix3::identity())],
                        -q,
                        r,
                        w0 * huber_weight(rn, st.depth_huber_m),
                    );
                }
            }
        }
        if self.stage == Stage::Alignment {
            return l;
        }
        // L_c: contact vertex ↔ α·c.
        if st.lambda_contact > 0.0 {
            let w0 = st.lambda_contact / counts(n_contacts);
            let wt = st.contact_tangential_weight.clamp(0.0, 1.0).sqrt();
            for (c, n) in f.contacts.iter().zip(&f.contact_normals) {
                // r = P (x − α c), P = n nᵀ + √w_t (I − n nᵀ): w_t = 1 is the paper's
                // point-to-point term; smaller w_t lets the vertex slide along the
                // surface (candidates lie beside the limb, not under it).
                let nn = n * n.transpose();
                let proj = nn + (Matrix3::identity() - nn) * wt;
                let x = f.rot * (c.vertex_c + d) + f.pos * s.alpha;
                let r = proj * (x - c.point * s.alpha);
                l.contact += r.norm_squared() / counts(n_contacts);
                if let Some(sys) = sys.as_deref_mut() {
                    accumulate(sys, &[(t, proj * f.rot)], proj * (f.pos - c.point), r, w0);
                }
            }
        }
        // L_p: Huber(max(0, −(d + τ))) over the (active) penetration subset.
        if st.lambda_penetration > 0.0 {
            // ½: L_p is a plain mean of Huber values (no factor 2, as in the paper), so
            // its Gauss–Newton half-gradient carries half the weight.
            let w0 = 0.5 * st.lambda_penetration / counts(n_pen);
            for &i in &self.cache.pen_active[t] {
                let x = f.rot * (f.pen[i] + d) + f.pos * s.alpha;
                let y = x / s.alpha;
                let (d1, g) = p.tsdf.distance_and_gradient(&y);
                let dist = s.alpha * d1;
                let pen = -(dist + st.penetration_slack_m);
                if pen <= 0.0 {
                    continue;
                }
                l.penetration += huber(pen, st.penetration_huber_m) / counts(n_pen);
                if let Some(sys) = sys.as_deref_mut() {
                    // r = pen = −(α d₁(x/α) + τ): the negated distance Jacobians.
                    let (jd, ja) = scaled_distance_jacobian(f, &y, d1, &g);
                    accumulate_scalar(
                        sys,
                        t,
                        -jd,
                        -ja,
                        pen,
                        w0 * huber_weight(pen, st.penetration_huber_m),
                    );
                }
            }
        }
        // L_fs: feet within 0 < d ≤ τ_contact pulled onto the surface.
        if st.lambda_foot_snap > 0.0 {
            let w0 = st.lambda_foot_snap / counts(n * 2);
            for foot in &f.feet {
                if foot.is_empty() {
                    continue;
                }
                // The foot's lowest sole point stands for the foot.
                let (mut best, mut best_d) = (None, f64::INFINITY);
                for v in foot {
                    let x = f.rot * (v + d) + f.pos * s.alpha;
                    let dd = s.alpha * p.tsdf.distance(&(x / s.alpha));
                    if dd < best_d {
                        best_d = dd;
                        best = Some(*v);
                    }
                }
                let Some(v) = best else { continue };
                if !(best_d > 0.0 && best_d <= st.foot_snap_band_m) {
                    continue;
                }
                l.foot_snap += best_d * best_d / counts(n * 2);
                if let Some(sys) = sys.as_deref_mut() {
                    let y = (f.rot * (v + d) + f.pos * s.alpha) / s.alpha;
                    let (d1, g) = p.tsdf.distance_and_gradient(&y);
                    let (jd, ja) = scaled_distance_jacobian(f, &y, d1, &g);
                    accumulate_scalar(sys, t, jd, ja, s.alpha * d1, w0);
                }
            }
        }
        l
    }

    /// Evaluates the losses at `s`; with `sys`, also accumulates the normal equations.
    /// Frames are evaluated in parallel in fixed chunks, each into its own partial system.
    fn evaluate(&self, s: &State, sys: Option<&mut BandedSystem>) -> Losses {
        let p = &self.problem;
        let st = &self.settings;
        let n = p.frames();
        let norm = Norms {
            keypoints: p.frames.iter().map(|f| f.keypoints.len()).sum(),
            depth: self.cache.depth_pairs.iter().map(Vec::len).sum(),
            contacts: p.frames.iter().map(|f| f.contacts.len()).sum(),
            pen: p.frames.iter().map(|f| f.pen.len()).sum(),
            frames: n,
        };
        let want_sys = sys.is_some();
        // Fixed chunks of frames, summed in chunk order: the floating-point sums do not
        // depend on how rayon splits the work, so a run is bit-reproducible.
        let chunk = n.div_ceil(EVAL_CHUNKS).max(1);
        let parts: Vec<(Losses, Option<BandedSystem>)> = (0..n.div_ceil(chunk))
            .into_par_iter()
            .map(|c| {
                let mut acc = Losses::default();
                let mut part = want_sys.then(|| BandedSystem::new(n));
                for t in c * chunk..((c + 1) * chunk).min(n) {
                    let lt = self.frame_terms(s, t, &norm, part.as_mut());
                    acc = acc.add(&lt);
                }
                (acc, part)
            })
            .collect();
        // A chunk's per-frame terms touch only its own frames' rows (and α), so only those
        // rows are summed: the same sums as adding whole systems, without the zeros.
        let mut l = Losses::default();
        let mut partial: Option<BandedSystem> = None;
        for (c, (a, pa)) in parts.into_iter().enumerate() {
            l = l.add(&a);
            match (partial.as_mut(), pa) {
                (Some(x), Some(y)) => x.add_rows(&y, c * chunk..(c + 1) * chunk),
                (None, y) => partial = y,
                (Some(_), None) => {}
            }
        }
        let mut sys = sys;
        if let (Some(sys), Some(part)) = (sys.as_deref_mut(), partial.as_ref()) {
            sys.add_system(part);
        }
        // L_sm: velocity² and |acceleration| of the global (pelvis) trajectory, × fps.
        if self.stage == Stage::Consistency && st.lambda_smooth > 0.0 && n >= 3 {
            let fps = p.fps;
            let pw = p.pelvis_world(s);
            let wv = st.lambda_smooth / (n - 1) as f64;
            for t in 0..n - 1 {
                let r = (pw[t + 1] - pw[t]) * fps;
                l.smooth += r.norm_squared() / (n - 1) as f64;
                if let Some(sys) = sys.as_deref_mut() {
                    let (a, b) = (&p.frames[t], &p.frames[t + 1]);
                    accumulate(
                        sys,
                        &[(t, -a.rot * fps), (t + 1, b.rot * fps)],
                        (b.pos - a.pos) * fps,
                        r,
                        wv,
                    );
                }
            }
            let wacc = st.lambda_smooth / (n - 2) as f64;
            for t in 0..n - 2 {
                let r = (pw[t + 2] - pw[t + 1] * 2.0 + pw[t]) * fps * fps;
                let rn = r.norm();
                l.smooth += rn / (n - 2) as f64;
                if let Some(sys) = sys.as_deref_mut() {
                    let (a, b, c) = (&p.frames[t], &p.frames[t + 1], &p.frames[t + 2]);
                    let f2 = fps * fps;
                    // IRLS for the (non-squared) norm: w = 1 / (2 max(|r|, ε)).
                    let w = wacc / (2.0 * rn.max(1e-2));
                    accumulate(
                        sys,
                        &[
                            (t, a.rot * f2),
                            (t + 1, -b.rot * (2.0 * f2)),
                            (t + 2, c.rot * f2),
                        ],
                        (c.pos - b.pos * 2.0 + a.pos) * f2,
                        r,
                        w,
                    );
                }
            }
        }
        // L_st: a vertex in contact on frames t and t + 1 holds still along the surface
        // (Huber): r = P (x_{t+1} − x_t), x = R (v + δ) + α p. Two frames, so here (a
        // chunk's partial system keeps only its own frames' rows).
        if self.stage == Stage::Consistency && st.lambda_still > 0.0 && n >= 2 {
            let count: usize = p.frames.iter().map(|f| f.still.len()).sum();
            let w0 = st.lambda_still / count.max(1) as f64;
            for t in 0..n - 1 {
                let (a, b) = (&p.frames[t], &p.frames[t + 1]);
                for (va, vb, proj) in &a.still {
                    let xa = a.rot * (va + s.delta[t]) + a.pos * s.alpha;
                    let xb = b.rot * (vb + s.delta[t + 1]) + b.pos * s.alpha;
                    let r = proj * (xb - xa);
                    let rn = r.norm();
                    l.still += huber(rn, st.still_huber_m) * 2.0 / count.max(1) as f64;
                    if let Some(sys) = sys.as_deref_mut() {
                        accumulate(
                            sys,
                            &[(t, -proj * a.rot), (t + 1, proj * b.rot)],
                            proj * (b.pos - a.pos),
                            r,
                            w0 * huber_weight(rn, st.still_huber_m),
                        );
                    }
                }
            }
        }
        l.total = st.lambda_align * (st.lambda_j2d * l.j2d + st.lambda_depth * l.depth);
        if self.stage == Stage::Consistency {
            l.total += st.lambda_contact * l.contact
                + st.lambda_penetration * l.penetration
                + st.lambda_smooth * l.smooth
                + st.lambda_foot_snap * l.foot_snap
                + st.lambda_still * l.still;
        }
        l
    }

    /// Gradient of the total loss at the current state with the current correspondences
    /// and active sets (−2 × the Gauss–Newton right-hand side): (∂/∂δ_t, ∂/∂α).
    pub fn gradient(&self) -> (Vec<Vector3<f64>>, f64) {
        let mut sys = BandedSystem::new(self.problem.frames());
        self.evaluate(&self.state, Some(&mut sys));
        (
            sys.rhs().iter().map(|g| -2.0 * g).collect(),
            -2.0 * sys.rhs_alpha(),
        )
    }

    /// The total loss at another state with the current correspondences and active sets.
    pub fn total_at(&self, state: &State) -> f64 {
        self.evaluate(state, None).total
    }

    /// The current losses.
    pub fn losses(&self) -> Losses {
        self.evaluate(&self.state, None)
    }

    /// One Levenberg–Marquardt step (tries up to a few dampings until the loss drops).
    pub fn step(&mut self) -> Snapshot {
        let refresh = self.settings.refresh_every.max(1.0) as usize;
        let mut cycle_end = false;
        if self.iteration > 0 && self.iteration.is_multiple_of(refresh) {
            self.refresh();
            cycle_end = true;
        }
        self.iteration += 1;
        let mut sys = std::mem::replace(&mut self.system, BandedSystem::new(0));
        sys.clear();
        let current = self.evaluate(&self.state, Some(&mut sys));
        let mut accepted = false;
        let mut losses = current;
        let mut delta = vec![Vector3::zeros(); self.problem.frames()];
        for _ in 0..6 {
            let opts = SolveOptions {
                damping: self.damping,
                fix_alpha: self.stage == Stage::Consistency,
                ..SolveOptions::default()
            };
            let Some(da) = sys.solve_with(&opts, &mut delta) else {
                self.damping *= 10.0;
                continue;
            };
            let trial = State {
                delta: self
                    .state
                    .delta
                    .iter()
                    .zip(&delta)
                    .map(|(a, b)| a + b)
                    .collect(),
                alpha: (self.state.alpha + da).max(1e-6),
            };
            let l = self.evaluate(&trial, None);
            if l.total <= current.total {
                self.state = trial;
                self.damping = (self.damping / 3.0).max(1e-9);
                accepted = true;
                losses = l;
                break;
            }
            self.damping *= 4.0;
        }
        // Converged when a whole refresh cycle (correspondences and active sets renewed)
        // lowered the loss by less than the tolerance, or no step could lower it.
        if cycle_end || refresh == 1 {
            if let Some(prev) = self.cycle_start {
                let rel = (prev - losses.total) / prev.max(1e-300);
                self.converged = rel < self.settings.relative_tolerance;
            }
            self.cycle_start = Some(losses.total);
        }
        if !accepted && cycle_end {
            self.converged = true;
        }
        self.system = sys;
        Snapshot {
            iteration: self.iteration,
            losses,
            alpha: self.state.alpha,
            accepted,
            converged: self.converged,
            damping: self.damping,
        }
    }

    /// Steps until converged or `max_iterations`; returns the snapshots.
    pub fn run(&mut self) -> Vec<Snapshot> {
        self.run_observed(&mut |_| {})
    }

    /// [`Solver::run`], calling `on_step` with each snapshot as it is taken.
    pub fn run_observed(&mut self, on_step: &mut dyn FnMut(&Snapshot)) -> Vec<Snapshot> {
        let mut out = Vec::new();
        while !self.is_finished() {
            let s = self.step();
            on_step(&s);
            out.push(s);
        }
        out
    }

    /// The iteration limit of a stage (`max_iterations`, at least 1).
    pub fn max_iterations(&self) -> usize {
        self.settings.max_iterations.max(1.0) as usize
    }

    /// The one rule for when a stage stops: converged, or at its iteration limit.
    pub fn is_finished(&self) -> bool {
        self.converged || self.iteration >= self.max_iterations()
    }
}

/// Camera-frame points of frame `t` (`data`: T·per_frame·3, metres) placed in the
/// π³-aligned metric world for a state: `R_t (v + δ_t) + α p_t`.
fn placed(clip: &Clip, t: usize, s: &State, data: &[f32], per_frame: usize) -> Vec<Point3<f64>> {
    let m = mat4(&clip.scene.world_from_camera[t]);
    let rot: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let pos: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
    data[t * per_frame * 3..(t + 1) * per_frame * 3]
        .chunks_exact(3)
        .map(|v| {
            Point3::from(
                rot * (Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
                    + s.delta[t])
                    + pos * s.alpha,
            )
        })
        .collect()
}

/// Vertex positions of frame `t` in the π³-aligned metric world for a state.
pub fn world_vertices(clip: &Clip, t: usize, s: &State) -> Vec<Point3<f64>> {
    placed(clip, t, s, &clip.human.vertices, clip.human.num_vertices)
}

/// Joint positions (all J) of frame `t` in the π³-aligned metric world.
pub fn world_joints(clip: &Clip, t: usize, s: &State) -> Vec<Point3<f64>> {
    placed(clip, t, s, &clip.human.joints, clip.meta.joint_names.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Background pixels inside the mask (metres behind the person) are dropped, the
    /// person's own points — with the body's own depth spread, in other units — are kept.
    #[test]
    fn person_points_outside_the_bodys_depth_range_are_dropped() {
        // A body 5.0–5.6 m from the camera (median 5.3), seen in π³ units of 1/2 m.
        let body: Vec<Vector3<f64>> = (0..61)
            .map(|i| Vector3::new(0.0, 0.0, 5.0 + 0.01 * f64::from(i)))
            .collect();
        let person: Vec<Vector3<f64>> = (0..90)
            .map(|i| Vector3::new(0.1, 0.0, (5.02 + 0.006 * f64::from(i)) / 2.0))
            .collect();
        let background: Vec<Vector3<f64>> = (0..12)
            .map(|i| Vector3::new(0.2, 0.0, (7.0 + f64::from(i)) / 2.0))
            .collect();
        let near_camera = vec![Vector3::new(0.0, 0.0, 0.3); 3];
        let all: Vec<Vector3<f64>> = [person.clone(), background, near_camera].concat();
        assert_eq!(within_body_depth(all, &body), person);
        // Too few points to judge: all kept.
        let few = vec![Vector3::new(0.0, 0.0, 9.0); 5];
        assert_eq!(within_body_depth(few.clone(), &body), few);
    }
}
