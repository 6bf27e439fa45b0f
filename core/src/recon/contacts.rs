//! Depth-edge–guided contact prediction (paper §3.2).
//!
//! Per frame:
//!
//! 1. **Contact band** ([`contact_band`]): the silhouette boundary `E_human` of the person
//!    mask (3×3 morphological gradient, dilate − erode), minus the depth-edge map
//!    ([`depth_edge_map`]) dilated by `edge_dilate_px` (the exclusion region
//!    `Ẽ_depth`), dilated by `band_dilate_px`; then the user's [`BandEdits`] of that frame.
//!    Where the person stands on (or leans on) a surface there is no depth jump between the
//!    body and the surface next to it, so the band survives there; where the silhouette
//!    meets a far background it is removed.
//! 2. **Candidates** ([`contact_candidates`]): the band pixels that are background
//!    (mask 0) with valid depth, back-projected to π³ world, subsampled deterministically.
//! 3. **Pairs** ([`pair_contacts`]): each candidate, scaled by α into the metric world,
//!    paired with the nearest contact-capable human vertex within `pair_radius_m`; a part
//!    (feet, hands) is *in contact* in a frame when it has at least `min_pairs_per_part`
//!    pairs. The user's [`PartOverrides`] force a part on or off over frame ranges.
//!
//! Frames and units (DESIGN.md): depth and `cam_to_world` are in π³ units; a scene point
//! `x` sits at `α·x` in the metric world, where a human vertex is
//! `v_w = R_t (v_c + δ_t) + α p_t` ([`metric_world_vertices`]). Pixel `(u, v)` has its
//! centre at integer coordinates; `x_c = ((u − cx)/fx·d, (v − cy)/fy·d, d)`.

use crate::bundle::{Clip, ClipMeta, HumanArrays, MaskArrays, SceneArrays};
use crate::geometry::PointIndex;
use crate::skeleton::ContactState;
use crate::skeleton::VertexPart;
use nalgebra::{Matrix4, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Settings of the contact prediction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ContactSettings {
    /// Final dilation of the contact band (square kernel of radius this), pixels at depth
    /// resolution; absorbs projection noise. Range 0–3.
    pub band_dilate_px: usize,
    /// Dilation of the depth-edge map into the exclusion region `Ẽ_depth`, pixels. Must
    /// exceed the width of the floaters next to depth edges (π³: ≈ 1–2 px). Range 1–6.
    pub edge_dilate_px: usize,
    /// A pixel is a depth edge when the second difference of inverse depth across it (in u
    /// or in v), relative to its own inverse depth, exceeds this (unitless). A plane gives
    /// 0, a surface crease ≈ the change of inverse-depth slope, 1 % depth noise σ ≈ 0.024.
    /// Range 0.04–0.2.
    pub edge_relative_jump: f64,
    /// Largest distance between a scaled candidate point and its paired vertex, metres.
    /// Range 0.03–0.2.
    pub pair_radius_m: f64,
    /// Pairs a part (foot or hand) needs in a frame to be in contact. Range 1–20.
    pub min_pairs_per_part: usize,
    /// At most this many candidates per frame, chosen evenly along the band's raster
    /// order (deterministic); 0 = no limit. Range 100–2000.
    pub max_candidates_per_frame: usize,
    /// Use every `stride`-th pixel in u and in v when collecting candidates (1 = all).
    /// Range 1–4.
    pub stride: usize,
    /// A foot or hand moving faster than this (its vertices' centroid over ±2 frames,
    /// metric world) is not in contact, however near the terrain: a walking foot swings
    /// within `pair_radius_m` of the ground, and proximity alone had each foot of a real
    /// walk in contact on 175 of 195 frames. 0 turns the gate off. m/s; range 0–3.
    pub max_contact_speed_m_s: f64,
}

impl Default for ContactSettings {
    fn default() -> Self {
        Self {
            band_dilate_px: 1,
            edge_dilate_px: 3,
            edge_relative_jump: 0.07,
            pair_radius_m: 0.10,
            min_pairs_per_part: 3,
            max_candidates_per_frame: 400,
            stride: 1,
            max_contact_speed_m_s: 1.0,
        }
    }
}

// ---------------------------------------------------------------------------------------
// User edits.

/// One brush stroke on the contact band: a disc of pixels added to (`add`) or erased from
/// the band.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BandStroke {
    /// Disc centre, pixels at depth resolution (u right, v down, centres at integers).
    pub u: f32,
    pub v: f32,
    /// Disc radius, pixels; the pixels whose centre lies within `max(radius_px, 0.5)` of
    /// the centre are painted.
    pub radius_px: f32,
    /// `true`: add the pixels to the band; `false`: erase them.
    pub add: bool,
}

/// The strokes of one frame, in the order they were painted (later ones win).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStrokes {
    pub frame: usize,
    pub strokes: Vec<BandStroke>,
}

/// The user's edits of the contact band: per frame, a list of strokes applied in order.
///
/// The studio appends with [`BandEdits::push`] and undoes with [`BandEdits::undo`] (the
/// last stroke of a frame); its own undo stack only needs to remember the frame. Entries
/// are kept sorted by frame; a hand-written file with unsorted or repeated frames still
/// works (all entries of a frame apply, in file order).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BandEdits {
    pub frames: Vec<FrameStrokes>,
}

impl BandEdits {
    /// Appends a stroke to `frame`.
    pub fn push(&mut self, frame: usize, stroke: BandStroke) {
        if let Some(e) = self.frames.iter_mut().rev().find(|e| e.frame == frame) {
            e.strokes.push(stroke);
            return;
        }
        let at = self.frames.partition_point(|e| e.frame < frame);
        self.frames.insert(
            at,
            FrameStrokes {
                frame,
                strokes: vec![stroke],
            },
        );
    }

    /// Removes and returns the last stroke of `frame` (`None` when it has none). A frame
    /// left without strokes disappears from the list.
    pub fn undo(&mut self, frame: usize) -> Option<BandStroke> {
        let i = self
            .frames
            .iter()
            .rposition(|e| e.frame == frame && !e.strokes.is_empty())?;
        let s = self.frames[i].strokes.pop();
        self.frames.retain(|e| !e.strokes.is_empty());
        s
    }

    /// Removes every stroke of `frame`.
    pub fn clear(&mut self, frame: usize) {
        self.frames.retain(|e| e.frame != frame);
    }

    /// The strokes of `frame`, in painting order.
    pub fn strokes(&self, frame: usize) -> impl Iterator<Item = &BandStroke> {
        self.frames
            .iter()
            .filter(move |e| e.frame == frame)
            .flat_map(|e| e.strokes.iter())
    }

    /// No strokes at all.
    pub fn is_empty(&self) -> bool {
        self.frames.iter().all(|e| e.strokes.is_empty())
    }
}

/// A body part whose contact state the optimiser uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ContactPart {
    LeftFoot,
    RightFoot,
    LeftHand,
    RightHand,
}

impl ContactPart {
    /// In the order of [`ContactPairs::state`].
    pub const ALL: [ContactPart; 4] = [
        Self::LeftFoot,
        Self::RightFoot,
        Self::LeftHand,
        Self::RightHand,
    ];

    /// Index into [`ContactPairs::state`].
    pub fn index(self) -> usize {
        match self {
            Self::LeftFoot => 0,
            Self::RightFoot => 1,
            Self::LeftHand => 2,
            Self::RightHand => 3,
        }
    }

    /// The `vertex_part` label of this part.
    pub fn vertex_part(self) -> VertexPart {
        match self {
            Self::LeftFoot => VertexPart::LeftFoot,
            Self::RightFoot => VertexPart::RightFoot,
            Self::LeftHand => VertexPart::LeftHand,
            Self::RightHand => VertexPart::RightHand,
        }
    }

    /// The part of a `vertex_part` label (`None` for 0, 5 = other, and unknown labels).
    pub fn from_label(label: u8) -> Option<Self> {
        match VertexPart::from_u8(label)? {
            VertexPart::LeftFoot => Some(Self::LeftFoot),
            VertexPart::RightFoot => Some(Self::RightFoot),
            VertexPart::LeftHand => Some(Self::LeftHand),
            VertexPart::RightHand => Some(Self::RightHand),
            VertexPart::None | VertexPart::OtherContact => None,
        }
    }
}

/// One override: `part` forced on or off over `frames` (start inclusive, end exclusive).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartOverride {
    pub part: ContactPart,
    pub frames: Range<usize>,
    pub on: bool,
}

/// The user's contact overrides; later entries win where they overlap.
///
/// * off: the part's pairs are removed in those frames and its state is false;
/// * on: the state is true; when the part has no pairs in a frame, pairs are made for it
///   from that frame's candidates (see [`pair_contacts`]). A frame without candidates
///   keeps no pairs but its state stays true: the optimiser's foot snapping reads the
///   state, the contact loss reads the pairs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PartOverrides {
    pub entries: Vec<PartOverride>,
}

impl PartOverrides {
    /// Appends an override (it wins over the earlier ones).
    pub fn push(&mut self, part: ContactPart, frames: Range<usize>, on: bool) {
        self.entries.push(PartOverride { part, frames, on });
    }

    /// Removes and returns the latest override.
    pub fn undo(&mut self) -> Option<PartOverride> {
        self.entries.pop()
    }

    /// The forced state of `part` at `frame`, if any override covers it.
    pub fn forced(&self, part: ContactPart, frame: usize) -> Option<bool> {
        self.entries
            .iter()
            .rev()
            .find(|e| e.part == part && e.frames.contains(&frame))
            .map(|e| e.on)
    }
}

// ---------------------------------------------------------------------------------------
// Outputs.

/// A scene contact candidate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// The back-projected point, π³ world (unscaled).
    pub point: Vector3<f64>,
    /// Its pixel `(u, v)` at depth resolution.
    pub pixel: (u16, u16),
}

/// A contact pair: a human vertex and the scene point it should touch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// Index into the human's vertices.
    pub vertex: u32,
    /// The scene point, π³ world, unscaled (the contact loss compares `α·point`).
    pub point: Vector3<f64>,
}

/// Contact pairs and per-part contact state, per frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactPairs {
    /// Per frame, the pairs.
    pub pairs: Vec<Vec<Pair>>,
    /// Per frame: left foot, right foot, left hand, right hand in contact.
    pub state: Vec<ContactState>,
}

impl ContactPairs {
    /// Number of pairs over all frames.
    pub fn total(&self) -> usize {
        self.pairs.iter().map(Vec::len).sum()
    }
}

// ---------------------------------------------------------------------------------------
// Band.

/// Square dilation of radius `r` (separable); pixels outside the image are ignored.
fn dilate(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    if r == 0 || w == 0 || h == 0 {
        return mask.to_vec();
    }
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        for x in 0..w {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            tmp[y * w + x] = row[a..=b].iter().any(|&m| m);
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (a..=b).any(|yy| tmp[yy * w + x]);
        }
    }
    out
}

/// `E_human`: the 3×3 morphological gradient (dilate − erode) of a person mask (non-zero =
/// person), `w·h` row-major. Pixels outside the image are ignored, so a person cut by the
/// image border has no boundary along it.
pub fn silhouette_boundary(mask: &[u8], w: usize, h: usize) -> Vec<bool> {
    let n = w * h;
    let Some(mask) = mask.get(..n) else {
        return vec![false; n];
    };
    let inside: Vec<bool> = mask.iter().map(|&m| m != 0).collect();
    let outside: Vec<bool> = inside.iter().map(|&m| !m).collect();
    let dil = dilate(&inside, w, h, 1);
    // erode(inside) = !dilate(!inside)
    let dil_out = dilate(&outside, w, h, 1);
    dil.iter().zip(&dil_out).map(|(&d, &o)| d && o).collect()
}

/// `E_depth`: the depth-edge map of one depth frame (`w·h` row-major, any units).
///
/// Inverse depth is affine in the pixel coordinates on a plane, so its second difference
/// across a pixel, relative to the pixel's own inverse depth, is ~0 on any surface — ground
/// at a grazing angle included — small at a crease and large across a jump. The test runs
/// in u and in v; each of its three samples is the mean inverse depth of three pixels
/// across the direction of the test (e.g. rows `y−1..=y+1` for the u test), which brings
/// the noise of 1 % depth noise from σ ≈ 0.024 to ≈ 0.014 without blurring the jump
/// itself: unaveraged, 1 % noise flags ~1 % of the pixels of a plain floor, and dilated by
/// a few pixels those speckles would erase much of the band.
///
/// A pixel is an edge when the relative second difference exceeds `relative_jump` in
/// either direction, when its depth is invalid (≤ 0 or non-finite: sky, holes), or when
/// a sample of the test has no valid pixel. Along the image border only the direction
/// that fits is tested.
pub fn depth_edge_map(depth: &[f32], w: usize, h: usize, relative_jump: f64) -> Vec<bool> {
    let n = w * h;
    let Some(depth) = depth.get(..n) else {
        return vec![true; n];
    };
    let inv: Vec<Option<f64>> = depth
        .iter()
        .map(|&d| (d.is_finite() && d > 0.0).then(|| 1.0 / f64::from(d)))
        .collect();
    let mean = |vals: &mut dyn Iterator<Item = Option<f64>>| {
        let (s, c) = vals
            .flatten()
            .fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
        (c > 0).then(|| s / c as f64)
    };
    // Sample at column x for the u test (mean over rows y−1..=y+1 in the image), and at
    // row y for the v test (mean over columns x−1..=x+1).
    let col = |x: usize, y: usize| {
        mean(&mut (y.saturating_sub(1)..=(y + 1).min(h - 1)).map(|yy| inv[yy * w + x]))
    };
    let row = |x: usize, y: usize| {
        mean(&mut (x.saturating_sub(1)..=(x + 1).min(w - 1)).map(|xx| inv[y * w + xx]))
    };
    let jump = |a: Option<f64>, c: Option<f64>, b: Option<f64>| match (a, c, b) {
        (Some(a), Some(c), Some(b)) => (a - 2.0 * c + b).abs() / c > relative_jump,
        _ => true,
    };
    let mut out = vec![false; n];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            out[i] = inv[i].is_none()
                || (x > 0 && x + 1 < w && jump(col(x - 1, y), col(x, y), col(x + 1, y)))
                || (y > 0 && y + 1 < h && jump(row(x, y - 1), row(x, y), row(x, y + 1)));
        }
    }
    out
}

/// Applies a frame's strokes to a band, in order.
fn apply_strokes<'a>(
    band: &mut [bool],
    w: usize,
    h: usize,
    strokes: impl Iterator<Item = &'a BandStroke>,
) {
    for s in strokes {
        let r = f64::from(s.radius_px).max(0.5);
        let (cu, cv) = (f64::from(s.u), f64::from(s.v));
        if !(r.is_finite() && cu.is_finite() && cv.is_finite()) {
            continue;
        }
        let x0 = (cu - r).ceil().max(0.0);
        let x1 = (cu + r).floor().min(w as f64 - 1.0);
        let y0 = (cv - r).ceil().max(0.0);
        let y1 = (cv + r).floor().min(h as f64 - 1.0);
        if x1 < x0 || y1 < y0 {
            continue;
        }
        for y in (y0 as usize)..=(y1 as usize) {
            for x in (x0 as usize)..=(x1 as usize) {
                let (du, dv) = (x as f64 - cu, y as f64 - cv);
                if du * du + dv * dv <= r * r {
                    band[y * w + x] = s.add;
                }
            }
        }
    }
}

/// The contact band of one frame, `H·W` row-major (all false for a frame the arrays do
/// not hold).
///
/// `(E_human ∧ ¬dilate(E_depth, edge_dilate_px))` dilated by `band_dilate_px`, then the
/// frame's [`BandEdits`] strokes (painted pixels added, erased pixels removed).
pub fn contact_band(
    meta: &ClipMeta,
    scene: &SceneArrays,
    masks: &MaskArrays,
    frame: usize,
    settings: &ContactSettings,
    edits: &BandEdits,
) -> Vec<bool> {
    let (w, h) = (meta.depth_w(), meta.depth_h());
    let n = w * h;
    let range = frame * n..(frame + 1) * n;
    let (Some(depth), Some(mask)) = (scene.depth.get(range.clone()), masks.person.get(range))
    else {
        return vec![false; n];
    };
    let mut band = vec![false; n];
    // Only the person's neighbourhood can be in the band: the silhouette boundary lies
    // within one pixel of the person, the edges that exclude it within `edge_dilate_px`
    // of that, the band within `band_dilate_px`, and a pixel's edge test reads its 3×3
    // neighbours. So the maps are made on a crop of the frame around the person, with a
    // margin that keeps every pixel that matters two pixels clear of a cut the image does
    // not have: the same band, bit for bit, as over the whole frame (a test), at a
    // fraction of the pixels (the whole frame was most of the contact stage).
    if let Some([x0, y0, x1, y1]) = person_bounds(mask, w, h) {
        let margin = 1 + settings.edge_dilate_px + settings.band_dilate_px + 3;
        let (cx0, cy0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
        let (cx1, cy1) = ((x1 + margin).min(w - 1), (y1 + margin).min(h - 1));
        let (cw, ch) = (cx1 - cx0 + 1, cy1 - cy0 + 1);
        let window = [cx0, cy0, cx1, cy1];
        let crop_band = frame_band(
            &crop(depth, w, window),
            &crop(mask, w, window),
            cw,
            ch,
            settings,
        );
        for (r, y) in (cy0..=cy1).enumerate() {
            band[y * w + cx0..=y * w + cx1].copy_from_slice(&crop_band[r * cw..(r + 1) * cw]);
        }
    }
    apply_strokes(&mut band, w, h, edits.strokes(frame));
    band
}

/// The band of a whole (or cropped) frame before strokes:
/// `(E_human ∧ ¬dilate(E_depth)) ⊕ band_dilate_px`.
fn frame_band(
    depth: &[f32],
    mask: &[u8],
    w: usize,
    h: usize,
    settings: &ContactSettings,
) -> Vec<bool> {
    let boundary = silhouette_boundary(mask, w, h);
    let edges = depth_edge_map(depth, w, h, settings.edge_relative_jump);
    let excluded = dilate(&edges, w, h, settings.edge_dilate_px);
    let core: Vec<bool> = boundary
        .iter()
        .zip(&excluded)
        .map(|(&b, &e)| b && !e)
        .collect();
    dilate(&core, w, h, settings.band_dilate_px)
}

/// The pixels of a row-major image (`w` wide) within the inclusive window
/// `[x0, y0, x1, y1]`, row-major.
fn crop<T: Copy>(image: &[T], w: usize, [x0, y0, x1, y1]: [usize; 4]) -> Vec<T> {
    (y0..=y1)
        .flat_map(|y| image[y * w + x0..=y * w + x1].iter().copied())
        .collect()
}

/// The inclusive pixel bounds `[x0, y0, x1, y1]` of a mask's non-zero pixels (`None`
/// when it has none).
fn person_bounds(mask: &[u8], w: usize, h: usize) -> Option<[usize; 4]> {
    let mut b: Option<[usize; 4]> = None;
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let (Some(first), Some(last)) = (
            row.iter().position(|&m| m != 0),
            row.iter().rposition(|&m| m != 0),
        ) else {
            continue;
        };
        b = Some(match b {
            None => [first, y, last, y],
            Some([x0, y0, x1, _]) => [x0.min(first), y0, x1.max(last), y],
        });
    }
    b
}

// ---------------------------------------------------------------------------------------
// Candidates.

fn mat4(m: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| m[r][c])
}

/// Evenly spaced indices: `max` of `0..n` (all when `n ≤ max` or `max == 0`).
fn subsample<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    let n = items.len();
    if max == 0 || n <= max {
        return items.to_vec();
    }
    (0..max).map(|i| items[i * n / max]).collect()
}

/// The candidates of frame `frame` (one frame of [`contact_candidates`]).
pub fn frame_candidates(
    clip: &Clip,
    frame: usize,
    settings: &ContactSettings,
    edits: &BandEdits,
) -> Vec<Candidate> {
    let (meta, scene) = (&clip.meta, &clip.scene);
    let (w, h) = (meta.depth_w(), meta.depth_h());
    let n = w * h;
    let band = contact_band(meta, scene, &clip.masks, frame, settings, edits);
    let range = frame * n..(frame + 1) * n;
    let (Some(depth), Some(mask), Some(pose)) = (
        scene.depth.get(range.clone()),
        clip.masks.person.get(range),
        scene.world_from_camera.get(frame),
    ) else {
        return Vec::new();
    };
    let k = scene.intrinsics;
    let (fx, fy, cx, cy) = (k[0][0], k[1][1], k[0][2], k[1][2]);
    if !(fx.is_finite() && fy.is_finite() && fx != 0.0 && fy != 0.0) {
        return Vec::new();
    }
    let m = mat4(pose);
    let stride = settings.stride.max(1);
    let mut pixels = Vec::new();
    for y in (0..h.min(usize::from(u16::MAX) + 1)).step_by(stride) {
        for x in (0..w.min(usize::from(u16::MAX) + 1)).step_by(stride) {
            let i = y * w + x;
            let d = depth[i];
            if band[i] && mask[i] == 0 && d.is_finite() && d > 0.0 {
                pixels.push((x, y));
            }
        }
    }
    subsample(&pixels, settings.max_candidates_per_frame)
        .into_iter()
        .map(|(x, y)| {
            let d = f64::from(depth[y * w + x]);
            let pc = Vector3::new((x as f64 - cx) / fx * d, (y as f64 - cy) / fy * d, d);
            Candidate {
                point: (m * pc.push(1.0)).xyz(),
                pixel: (x as u16, y as u16),
            }
        })
        .collect()
}

/// Scene contact candidates of every frame: the band pixels that are background with
/// valid depth, back-projected to π³ world, at most `max_candidates_per_frame` per frame.
/// Frames run in parallel; the result does not depend on the thread count.
pub fn contact_candidates(
    clip: &Clip,
    settings: &ContactSettings,
    edits: &BandEdits,
) -> Vec<Vec<Candidate>> {
    (0..clip.meta.frames)
        .into_par_iter()
        .map(|t| frame_candidates(clip, t, settings, edits))
        .collect()
}

// ---------------------------------------------------------------------------------------
// Pairs.

/// A frame's human vertices in the π³-aligned metric world,
/// `v_w = R_t (v_c + δ_t) + α p_t` (empty for a frame the arrays do not hold).
pub fn metric_world_vertices(
    human: &HumanArrays,
    world_from_camera: &[[f64; 4]; 4],
    frame: usize,
    delta: &Vector3<f64>,
    alpha: f64,
) -> Vec<Vector3<f64>> {
    let nv = human.num_vertices;
    let Some(v) = human.vertices.get(frame * nv * 3..(frame + 1) * nv * 3) else {
        return Vec::new();
    };
    let m = mat4(world_from_camera);
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let p = m.fixed_view::<3, 1>(0, 3).into_owned() * alpha;
    v.chunks_exact(3)
        .map(|c| {
            let vc = Vector3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
            r * (vc + delta) + p
        })
        .collect()
}

/// One frame's pairs and state.
fn frame_pairs(
    frame: usize,
    candidates: &[Candidate],
    vertices: &[Vector3<f64>],
    alpha: f64,
    vertex_part: &[u8],
    settings: &ContactSettings,
    overrides: &PartOverrides,
) -> (Vec<Pair>, ContactState) {
    let part_of = |v: u32| {
        vertex_part
            .get(v as usize)
            .copied()
            .and_then(ContactPart::from_label)
    };
    // Contact-capable vertices of this frame.
    let capable: Vec<usize> = (0..vertices.len().min(vertex_part.len()))
        .filter(|&i| vertex_part[i] != 0)
        .collect();
    let capable_points: Vec<Vector3<f64>> = capable.iter().map(|&i| vertices[i]).collect();
    let scaled: Vec<Vector3<f64>> = candidates.iter().map(|c| c.point * alpha).collect();
    let mut pairs = Vec::new();
    if !capable.is_empty() {
        let index = PointIndex::new(&capable_points);
        for (c, q) in candidates.iter().zip(&scaled) {
            if let Some(nb) = index.nearest(q)
                && nb.distance <= settings.pair_radius_m
            {
                pairs.push(Pair {
                    vertex: capable[nb.index] as u32,
                    point: c.point,
                });
            }
        }
    }
    let mut counts = [0usize; 4];
    for p in &pairs {
        if let Some(part) = part_of(p.vertex) {
            counts[part.index()] += 1;
        }
    }
    let mut state = counts.map(|c| c >= settings.min_pairs_per_part.max(1));

    for part in ContactPart::ALL {
        let Some(on) = overrides.forced(part, frame) else {
            continue;
        };
        let k = part.index();
        state[k] = on;
        if !on {
            pairs.retain(|p| part_of(p.vertex) != Some(part));
        } else if counts[k] == 0 && !candidates.is_empty() {
            pairs.extend(forced_pairs(
                part,
                candidates,
                &scaled,
                vertices,
                vertex_part,
                settings,
            ));
        }
    }
    (pairs, ContactState(state))
}

/// Pairs for a part forced on that has none: the candidates within `pair_radius_m` of the
/// part's closest approach to them (`min distance + pair_radius_m`), each with its nearest
/// vertex of the part — the pairs the automatic rule would give once the part is moved
/// onto the scene.
fn forced_pairs(
    part: ContactPart,
    candidates: &[Candidate],
    scaled: &[Vector3<f64>],
    vertices: &[Vector3<f64>],
    vertex_part: &[u8],
    settings: &ContactSettings,
) -> Vec<Pair> {
    let label = part.vertex_part() as u8;
    let own: Vec<usize> = (0..vertices.len().min(vertex_part.len()))
        .filter(|&i| vertex_part[i] == label)
        .collect();
    if own.is_empty() {
        return Vec::new();
    }
    let pts: Vec<Vector3<f64>> = own.iter().map(|&i| vertices[i]).collect();
    let index = PointIndex::new(&pts);
    let nearest: Vec<Option<(usize, f64)>> = scaled
        .iter()
        .map(|q| index.nearest(q).map(|nb| (own[nb.index], nb.distance)))
        .collect();
    let closest = nearest
        .iter()
        .flatten()
        .map(|&(_, d)| d)
        .fold(f64::INFINITY, f64::min);
    if !closest.is_finite() {
        return Vec::new();
    }
    let limit = closest + settings.pair_radius_m;
    candidates
        .iter()
        .zip(&nearest)
        .filter_map(|(c, nb)| {
            let (v, d) = (*nb)?;
            (d <= limit).then_some(Pair {
                vertex: v as u32,
                point: c.point,
            })
        })
        .collect()
}

/// Pairs every frame's candidates with the current human estimate.
///
/// * `candidates`: per frame, from [`contact_candidates`] (π³ world);
/// * `vertices_world(t)`: frame `t`'s human vertices in the π³-aligned metric world (the
///   current estimate, e.g. [`metric_world_vertices`]); called once per frame, possibly
///   from several threads;
/// * `alpha`: the metric scale of the π³ units (candidates are compared at `α·point`);
/// * `vertex_part`: per vertex, 0 none, 1–4 feet and hands, 5 other contact-capable.
///
/// Each candidate is paired with its nearest contact-capable vertex (label ≠ 0) when that
/// lies within `pair_radius_m`. A foot or hand is in contact with at least
/// `min_pairs_per_part` pairs. Then the [`PartOverrides`] apply (later entries win): off
/// removes the part's pairs and clears its state; on sets the state and, where the part
/// has no pairs, pairs the candidates within `pair_radius_m` of the part's closest approach
/// with their nearest vertex of the part (no pairs when the frame has no candidates; the
/// state stays true). A part faster than `max_contact_speed_m_s` (at `fps` frames a
/// second) loses its automatic contact and pairs; a part forced on keeps them.
pub fn pair_contacts(
    candidates: &[Vec<Candidate>],
    vertices_world: &(dyn Fn(usize) -> Vec<Vector3<f64>> + Sync),
    alpha: f64,
    vertex_part: &[u8],
    settings: &ContactSettings,
    overrides: &PartOverrides,
    fps: f64,
) -> ContactPairs {
    let (frames, centroids): (Vec<_>, Vec<_>) = candidates
        .par_iter()
        .enumerate()
        .map(|(t, cands)| {
            let verts = vertices_world(t);
            let c = part_centroids(&verts, vertex_part);
            (
                frame_pairs(t, cands, &verts, alpha, vertex_part, settings, overrides),
                c,
            )
        })
        .unzip();
    let (mut pairs, mut state): (Vec<_>, Vec<_>) = frames.into_iter().unzip();
    let n = state.len();
    if settings.max_contact_speed_m_s > 0.0 && fps > 0.0 {
        for t in 0..n {
            let (a, b) = (t.saturating_sub(2), (t + 2).min(n - 1));
            if b <= a {
                continue;
            }
            for part in ContactPart::ALL {
                let k = part.index();
                if !state[t][k] || overrides.forced(part, t) == Some(true) {
                    continue;
                }
                let (Some(ca), Some(cb)) = (centroids[a][k], centroids[b][k]) else {
                    continue;
                };
                let speed = (cb - ca).norm() * fps / (b - a) as f64;
                if speed > settings.max_contact_speed_m_s {
                    state[t][k] = false;
                    let label = part.vertex_part() as u8;
                    pairs[t].retain(|p: &Pair| vertex_part.get(p.vertex as usize) != Some(&label));
                }
            }
        }
    }
    ContactPairs { pairs, state }
}

/// The centroid of each contact part's vertices (left foot, right foot, left hand, right
/// hand); `None` for a part without vertices.
fn part_centroids(vertices: &[Vector3<f64>], vertex_part: &[u8]) -> [Option<Vector3<f64>>; 4] {
    let mut sum = [Vector3::zeros(); 4];
    let mut count = [0usize; 4];
    for (v, &label) in vertices.iter().zip(vertex_part) {
        if let Some(part) = ContactPart::from_label(label) {
            sum[part.index()] += v;
            count[part.index()] += 1;
        }
    }
    std::array::from_fn(|k| (count[k] > 0).then(|| sum[k] / count[k] as f64))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::bundle::{FORMAT_V1, GroundTruth};

    // A 64×40 toy frame: camera at the origin looking along +z, a floor y = 2 (camera
    // down = +y), K with fx = fy = 60 and the principal point above the image, so the
    // floor is seen at depth 120/(v + 10.5). A person: a flat rectangle facing the
    // camera, columns 20..=43, rows 4..=20, at the depth of the floor in row 20 (the
    // feet touch the floor there).
    const W: usize = 64;
    const H: usize = 40;
    const CY: f64 = -10.5;
    const CX: f64 = 31.5;
    const F: f64 = 60.0;

    fn floor_depth(v: usize) -> f64 {
        2.0 * F / (v as f64 - CY)
    }

    fn person_depth() -> f64 {
        floor_depth(20)
    }

    fn in_person(u: usize, v: usize) -> bool {
        (20..=43).contains(&u) && (4..=20).contains(&v)
    }

    fn toy_frame() -> (Vec<f32>, Vec<u8>) {
        let mut depth = vec![0f32; W * H];
        let mut mask = vec![0u8; W * H];
        for v in 0..H {
            for u in 0..W {
                let i = v * W + u;
                if in_person(u, v) {
                    depth[i] = person_depth() as f32;
                    mask[i] = 1;
                } else {
                    depth[i] = floor_depth(v) as f32;
                }
            }
        }
        (depth, mask)
    }

    fn toy_clip(frames: usize, world_from_camera: [[f64; 4]; 4]) -> Clip {
        let (d, m) = toy_frame();
        let meta = ClipMeta {
            format: FORMAT_V1.to_string(),
            name: "toy".into(),
            fps: 30.0,
            frames,
            depth_size: [W, H],
            image_size: [W, H],
            joint_names: Vec::new(),
            keypoint_joints: Vec::new(),
            frames_dir: None,
            video: None,
        };
        Clip {
            meta,
            scene: SceneArrays {
                depth: d.repeat(frames),
                conf: None,
                world_from_camera: vec![world_from_camera; frames],
                intrinsics: [[F, 0.0, CX], [0.0, F, CY], [0.0, 0.0, 1.0]],
            },
            masks: MaskArrays {
                person: m.repeat(frames),
            },
            human: HumanArrays {
                num_vertices: 0,
                vertices: Vec::new(),
                faces: Vec::new(),
                joints: Vec::new(),
                keypoints_2d: Vec::new(),
                transl: Vec::new(),
                vertex_part: None,
                smplx_params: Vec::new(),
            },
            ground_truth: None,
            frames: None,
        }
    }

    fn identity() -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        m
    }

    fn band_of(clip: &Clip, edits: &BandEdits) -> Vec<bool> {
        contact_band(
            &clip.meta,
            &clip.scene,
            &clip.masks,
            0,
            &ContactSettings::default(),
            edits,
        )
    }

    #[test]
    fn depth_edges_on_toy_frame() {
        let (d, _) = toy_frame();
        let e = depth_edge_map(&d, W, H, 0.07);
        // Open floor and the person's inside: no edge.
        assert!(!e[30 * W + 10]);
        assert!(!e[12 * W + 30]);
        // The person's side against the far floor, and its top.
        assert!(e[10 * W + 20] && e[10 * W + 19]);
        assert!(e[4 * W + 30] && e[3 * W + 30]);
        // Feet on the floor: no jump across the bottom of the silhouette.
        for u in 21..=42 {
            assert!(!e[20 * W + u] && !e[21 * W + u], "edge at ({u}, 20/21)");
        }
        // 1 % depth noise on the floor gives (almost) no edges; the jumps stay.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut noisy = d.clone();
        for x in &mut noisy {
            // xorshift, then a sum of 4 uniforms: ≈ N(0, 1/3) per unit.
            let mut g = 0.0;
            for _ in 0..4 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                g += (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            }
            *x *= (1.0 + 0.01 * g * 3f64.sqrt()) as f32;
        }
        let en = depth_edge_map(&noisy, W, H, 0.07);
        let floor_edges = (0..W * H)
            .filter(|&i| i / W >= 24 && (i % W) > 0 && (i % W) < W - 1 && en[i])
            .count();
        assert!(floor_edges <= 2, "{floor_edges} noise edges on the floor");
        assert!(en[10 * W + 20] && en[10 * W + 19] && en[3 * W + 30]);
        // Invalid depth is an edge.
        let mut d2 = d.clone();
        d2[30 * W + 10] = 0.0;
        assert!(depth_edge_map(&d2, W, H, 0.07)[30 * W + 10]);
    }

    #[test]
    fn band_follows_the_silhouette_and_keeps_only_the_contact() {
        let clip = toy_clip(1, identity());
        let band = band_of(&clip, &BandEdits::default());
        // Every band pixel is within band_dilate + 1 px of the silhouette boundary.
        for v in 0..H {
            for u in 0..W {
                if !band[v * W + u] {
                    continue;
                }
                let near = (v.saturating_sub(2)..=(v + 2).min(H - 1)).any(|vv| {
                    (u.saturating_sub(2)..=(u + 2).min(W - 1))
                        .any(|uu| in_person(uu, vv) != in_person(u, v))
                });
                assert!(near, "band pixel ({u}, {v}) far from the silhouette");
            }
        }
        // Below the feet (no depth jump): band, on both sides of the boundary.
        for u in 25..=38 {
            assert!(band[20 * W + u] && band[21 * W + u], "no band at ({u}, 21)");
        }
        // The torso's sides and the head (against the far floor): excluded.
        for v in 4..=14 {
            assert!(!band[v * W + 19] && !band[v * W + 20] && !band[v * W + 44]);
        }
        assert!(!band[3 * W + 30] && !band[4 * W + 30]);
        // Far from the person: nothing.
        assert!(!band[35 * W + 5]);
    }

    /// The band made on a crop around the person equals the band made over the whole
    /// frame, bit for bit: a person in the middle, touching each border, absent, and two
    /// people, on noisy depth with holes (edges everywhere), with wide dilations.
    #[test]
    fn band_of_the_crop_equals_the_band_of_the_whole_frame() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut banded = 0;
        let rects: [&[[usize; 4]]; 7] = [
            &[[20, 4, 43, 20]],
            &[[0, 10, 12, 30]],
            &[[50, 0, 63, 15]],
            &[[5, 30, 30, 39]],
            &[[0, 0, 63, 39]],
            &[],
            &[[3, 3, 8, 9], [40, 25, 60, 36]],
        ];
        for (case, rects) in rects.iter().enumerate() {
            for settings in [
                ContactSettings::default(),
                ContactSettings {
                    edge_dilate_px: 4,
                    band_dilate_px: 3,
                    ..ContactSettings::default()
                },
            ] {
                let mut clip = toy_clip(1, identity());
                for v in 0..H {
                    for u in 0..W {
                        let i = v * W + u;
                        // A person stands on the floor at their rectangle's bottom row.
                        let person = rects
                            .iter()
                            .find(|r| (r[0]..=r[2]).contains(&u) && (r[1]..=r[3]).contains(&v));
                        clip.masks.person[i] = u8::from(person.is_some());
                        let d = person.map_or(floor_depth(v), |r| floor_depth(r[3]));
                        clip.scene.depth[i] = if rng.random_range(0.0..1.0) < 0.01 {
                            0.0
                        } else {
                            (d * (1.0 + 0.002 * rng.random_range(-1.0..1.0))) as f32
                        };
                    }
                }
                let got = contact_band(
                    &clip.meta,
                    &clip.scene,
                    &clip.masks,
                    0,
                    &settings,
                    &BandEdits::default(),
                );
                let want = frame_band(&clip.scene.depth, &clip.masks.person, W, H, &settings);
                let differ: Vec<(usize, usize)> = (0..W * H)
                    .filter(|&i| got[i] != want[i])
                    .map(|i| (i % W, i / W))
                    .collect();
                assert!(
                    differ.is_empty(),
                    "case {case}, {settings:?}: pixels {differ:?}"
                );
                if rects.is_empty() {
                    assert!(!got.iter().any(|&b| b));
                } else {
                    banded += usize::from(got.iter().any(|&b| b));
                }
            }
        }
        // Not a comparison of empty bands: most cases have one.
        assert!(banded >= 8, "{banded} of 12 cases have a band");
    }

    #[test]
    fn band_edits_add_erase_and_undo() {
        let clip = toy_clip(1, identity());
        let plain = band_of(&clip, &BandEdits::default());
        let mut edits = BandEdits::default();
        // Paint on the open floor, erase below the feet.
        edits.push(
            0,
            BandStroke {
                u: 5.0,
                v: 35.0,
                radius_px: 1.5,
                add: true,
            },
        );
        edits.push(
            0,
            BandStroke {
                u: 30.0,
                v: 21.0,
                radius_px: 2.0,
                add: false,
            },
        );
        // Another frame's stroke does not apply to frame 0.
        edits.push(
            3,
            BandStroke {
                u: 50.0,
                v: 35.0,
                radius_px: 3.0,
                add: true,
            },
        );
        let edited = band_of(&clip, &edits);
        assert!(edited[35 * W + 5] && edited[34 * W + 5] && edited[35 * W + 6]);
        assert!(!edited[33 * W + 5], "outside the 1.5 px disc");
        assert!(!edited[21 * W + 30] && !edited[21 * W + 32] && !edited[20 * W + 30]);
        assert!(edited[21 * W + 33], "outside the erase disc");
        assert!(!edited[35 * W + 50]);
        // Only the painted pixels changed.
        let changed = plain.iter().zip(&edited).filter(|(a, b)| a != b).count();
        assert!((5..=25).contains(&changed), "{changed} pixels changed");
        // Later strokes win: add back what was erased.
        edits.push(
            0,
            BandStroke {
                u: 30.0,
                v: 21.0,
                radius_px: 0.0,
                add: true,
            },
        );
        assert!(band_of(&clip, &edits)[21 * W + 30]);
        // Undo restores the previous band, stroke by stroke.
        assert!(edits.undo(0).is_some());
        assert_eq!(band_of(&clip, &edits), edited);
        assert!(edits.undo(0).is_some());
        assert!(edits.undo(0).is_some());
        assert_eq!(band_of(&clip, &edits), plain);
        assert_eq!(edits.undo(0), None);
        assert_eq!(edits.strokes(3).count(), 1);
        // Serde round trip.
        let json = serde_json::to_string(&edits).unwrap();
        assert_eq!(serde_json::from_str::<BandEdits>(&json).unwrap(), edits);
        edits.clear(3);
        assert!(edits.is_empty());
    }

    #[test]
    fn candidates_are_background_band_pixels_back_projected() {
        // A rotation of 90° about y and a translation.
        let m = [
            [0.0, 0.0, 1.0, 1.0],
            [0.0, 1.0, 0.0, 2.0],
            [-1.0, 0.0, 0.0, 3.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let clip = toy_clip(2, m);
        let settings = ContactSettings::default();
        let cands = contact_candidates(&clip, &settings, &BandEdits::default());
        assert_eq!(cands.len(), 2);
        assert!(!cands[0].is_empty());
        assert_eq!(cands[0], cands[1]);
        let band = band_of(&clip, &BandEdits::default());
        for c in &cands[0] {
            let (u, v) = (usize::from(c.pixel.0), usize::from(c.pixel.1));
            assert!(band[v * W + u] && !in_person(u, v));
            // On the floor: camera y = 2, i.e. world y = 2 + 2.
            assert!((c.point.y - 4.0).abs() < 1e-5, "{c:?}");
        }
        // Pixel (33, 21) by hand: d = 120 / 31.5, x_c = (33 − 31.5)/60·d, y_c = 2, z_c = d.
        let c = cands[0]
            .iter()
            .find(|c| c.pixel == (33, 21))
            .expect("pixel (33, 21) is a candidate");
        let d = 120.0 / 31.5;
        let (xc, yc, zc) = (1.5 / 60.0 * d, 31.5 / 60.0 * d, d);
        let want = Vector3::new(zc + 1.0, yc + 2.0, -xc + 3.0);
        assert!((c.point - want).norm() < 1e-5, "{:?} vs {want:?}", c.point);
        // Subsampling keeps at most the limit, evenly, and deterministically.
        let few = ContactSettings {
            max_candidates_per_frame: 7,
            ..settings.clone()
        };
        let a = contact_candidates(&clip, &few, &BandEdits::default());
        assert_eq!(a[0].len(), 7);
        assert_eq!(a, contact_candidates(&clip, &few, &BandEdits::default()));
        assert!(a[0].iter().all(|c| cands[0].contains(c)));
        assert_eq!(a[0][0], cands[0][0]);
        // Stride: every other pixel in u and v.
        let strided = ContactSettings {
            stride: 2,
            ..settings.clone()
        };
        let s = contact_candidates(&clip, &strided, &BandEdits::default());
        assert!(!s[0].is_empty() && s[0].len() < cands[0].len());
        assert!(
            s[0].iter()
                .all(|c| c.pixel.0 % 2 == 0 && c.pixel.1 % 2 == 0)
        );
        // Painting on the open floor adds candidates there; painting on the person adds
        // none (not background).
        let mut edits = BandEdits::default();
        edits.push(
            1,
            BandStroke {
                u: 5.0,
                v: 35.0,
                radius_px: 1.0,
                add: true,
            },
        );
        edits.push(
            1,
            BandStroke {
                u: 30.0,
                v: 10.0,
                radius_px: 2.0,
                add: true,
            },
        );
        let e = contact_candidates(&clip, &settings, &edits);
        assert_eq!(e[0], cands[0]);
        assert_eq!(e[1].len(), cands[1].len() + 5);
        assert!(e[1].iter().any(|c| c.pixel == (5, 35)));
    }

    fn cand(p: [f64; 3]) -> Candidate {
        Candidate {
            point: Vector3::new(p[0], p[1], p[2]),
            pixel: (0, 0),
        }
    }

    #[test]
    fn pairing_picks_the_nearest_capable_vertex_within_the_radius() {
        // Vertex 0 left foot, 1 unlabelled (nearest, ignored), 2 right foot, 3 other
        // contact-capable.
        let verts = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.01, 0.0, 0.0),
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
        ];
        let parts = [1u8, 0, 2, 5];
        let alpha = 2.0;
        let cands = vec![vec![
            cand([0.005, 0.0, 0.0]), // → 0.01 from v0 (v1 is closer but unlabelled)
            cand([0.025, 0.0, 0.0]), // → 0.05: on v2
            cand([0.0, 0.51, 0.0]),  // → (0, 1.02, 0): v3, 2 cm
            cand([0.5, 0.0, 0.0]),   // → 1 m from everything: none
            cand([0.0, 0.0, 0.045]), // → 9 cm from v0: v0 (radius 10 cm)
            cand([0.0, 0.0, 0.055]), // → 11 cm: none
        ]];
        let settings = ContactSettings {
            min_pairs_per_part: 2,
            ..ContactSettings::default()
        };
        let out = pair_contacts(
            &cands,
            &|_| verts.clone(),
            alpha,
            &parts,
            &settings,
            &PartOverrides::default(),
            30.0,
        );
        let got: Vec<(u32, Vector3<f64>)> =
            out.pairs[0].iter().map(|p| (p.vertex, p.point)).collect();
        assert_eq!(
            got,
            vec![
                (0, cands[0][0].point),
                (2, cands[0][1].point),
                (3, cands[0][2].point),
                (0, cands[0][4].point),
            ]
        );
        // Left foot has 2 pairs (≥ 2), right foot 1; "other" has no state.
        assert_eq!(out.state, vec![[true, false, false, false]]);
        assert_eq!(out.total(), 4);
    }

    #[test]
    fn overrides_switch_parts_on_and_off() {
        // Left foot vertices near candidates; right hand vertices 0.5 m away.
        let verts = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.02, 0.0, 0.0),
            Vector3::new(0.5, 0.5, 0.0),
            Vector3::new(0.52, 0.5, 0.0),
        ];
        let parts = [1u8, 1, 4, 4];
        let frame_cands = vec![
            cand([0.0, 0.0, 0.01]),
            cand([0.02, 0.0, 0.01]),
            cand([0.01, 0.0, 0.01]),
            cand([0.5, 0.3, 0.0]),  // 0.2 from vertex 2: the closest approach
            cand([0.52, 0.3, 0.0]), // 0.2 from vertex 3
            cand([0.9, 0.9, 0.9]),  // far from both
        ];
        let cands = vec![
            frame_cands.clone(),
            frame_cands.clone(),
            frame_cands,
            vec![],
        ];
        let settings = ContactSettings::default();
        let run = |o: &PartOverrides| {
            pair_contacts(&cands, &|_| verts.clone(), 1.0, &parts, &settings, o, 30.0)
        };
        let base = run(&PartOverrides::default());
        assert_eq!(base.state[0], [true, false, false, false]);
        assert_eq!(base.pairs[0].len(), 3);
        assert!(base.pairs[3].is_empty());

        let mut o = PartOverrides::default();
        o.push(ContactPart::LeftFoot, 1..3, false);
        o.push(ContactPart::RightHand, 0..4, true);
        o.push(ContactPart::RightHand, 2..3, false); // later wins
        let out = run(&o);
        // Frame 0: left foot as detected, right hand forced on with pairs made from its
        // vertices' nearest candidates (the two at the closest approach, within 10 cm of
        // it; not the far one).
        assert_eq!(out.state[0], [true, false, false, true]);
        let hand: Vec<&Pair> = out.pairs[0].iter().filter(|p| p.vertex >= 2).collect();
        assert_eq!(hand.len(), 2);
        assert!(
            hand.iter()
                .any(|p| p.vertex == 2 && p.point == cands[0][3].point)
        );
        assert!(
            hand.iter()
                .any(|p| p.vertex == 3 && p.point == cands[0][4].point)
        );
        assert_eq!(out.pairs[0].len(), 5);
        // Frame 1: left foot off (no pairs), right hand on.
        assert_eq!(out.state[1], [false, false, false, true]);
        assert!(out.pairs[1].iter().all(|p| p.vertex >= 2));
        assert_eq!(out.pairs[1].len(), 2);
        // Frame 2: both off.
        assert_eq!(out.state[2], [false, false, false, false]);
        assert!(out.pairs[2].is_empty());
        // Frame 3: no candidates: state on, no pairs.
        assert_eq!(out.state[3], [false, false, false, true]);
        assert!(out.pairs[3].is_empty());
        // Serde and undo.
        let json = serde_json::to_string(&o).unwrap();
        assert_eq!(serde_json::from_str::<PartOverrides>(&json).unwrap(), o);
        assert_eq!(o.forced(ContactPart::RightHand, 2), Some(false));
        o.undo();
        assert_eq!(o.forced(ContactPart::RightHand, 2), Some(true));
        assert_eq!(o.forced(ContactPart::LeftHand, 2), None);
        assert_eq!(o.forced(ContactPart::RightHand, 4), None);
    }

    #[test]
    fn settings_round_trip_and_fill_defaults() {
        let s: ContactSettings = serde_json::from_str(r#"{"pair_radius_m": 0.2}"#).unwrap();
        assert_eq!(s.pair_radius_m, 0.2);
        assert_eq!(s.edge_dilate_px, 3);
        let json = serde_json::to_string(&ContactSettings::default()).unwrap();
        assert_eq!(
            serde_json::from_str::<ContactSettings>(&json).unwrap(),
            ContactSettings::default()
        );
    }

    #[test]
    fn bad_frames_give_empty_results() {
        let clip = toy_clip(1, identity());
        let b = contact_band(
            &clip.meta,
            &clip.scene,
            &clip.masks,
            5,
            &ContactSettings::default(),
            &BandEdits::default(),
        );
        assert!(b.iter().all(|&x| !x));
        assert!(
            metric_world_vertices(&clip.human, &identity(), 3, &Vector3::zeros(), 1.0).is_empty()
        );
    }

    /// The export-frame true vertices mapped to the π³-aligned metric world.
    #[allow(clippy::unwrap_used)]
    fn true_metric_vertices(
        gt: &GroundTruth,
        export: &[nalgebra::Point3<f64>],
    ) -> Vec<Vector3<f64>> {
        let w = mat4(&gt.world_from_pi3);
        let inv = w.try_inverse().unwrap();
        export
            .iter()
            .map(|p| (inv * p.to_homogeneous()).xyz())
            .collect()
    }

    /// Agreement, precision and recall of detected vs planned contacts, per part.
    fn scores(state: &[ContactState], planned: &[ContactState]) -> [(f64, f64, f64); 4] {
        let mut out = [(0.0, 0.0, 0.0); 4];
        for (k, o) in out.iter_mut().enumerate() {
            let (mut tp, mut fp, mut fnn, mut agree) = (0usize, 0usize, 0usize, 0usize);
            for (s, p) in state.iter().zip(planned) {
                match (s[k], p[k]) {
                    (true, true) => tp += 1,
                    (true, false) => fp += 1,
                    (false, true) => fnn += 1,
                    _ => {}
                }
                agree += usize::from(s[k] == p[k]);
            }
            let ratio = |a: usize, b: usize| {
                if b == 0 {
                    f64::NAN
                } else {
                    a as f64 / b as f64
                }
            };
            *o = (
                ratio(agree, state.len()),
                ratio(tp, tp + fp),
                ratio(tp, tp + fnn),
            );
        }
        out
    }

    fn synthetic_agreement(kind: crate::synth::SceneKind) -> [(f64, f64, f64); 4] {
        use crate::synth::{SynthOptions, generate};
        let s = generate(
            kind,
            &SynthOptions {
                frames: false,
                ..SynthOptions::small(0)
            },
        );
        let gt = s.clip.ground_truth.clone().unwrap();
        let settings = ContactSettings::default();
        let cands = contact_candidates(&s.clip, &settings, &BandEdits::default());
        let parts = s.clip.human.vertex_part.clone().unwrap();
        let verts: Vec<Vec<Vector3<f64>>> = s
            .motion
            .vertices
            .iter()
            .map(|v| true_metric_vertices(&gt, v))
            .collect();
        let out = pair_contacts(
            &cands,
            &|t| verts[t].clone(),
            gt.scale,
            &parts,
            &settings,
            &PartOverrides::default(),
            30.0,
        );
        let again = pair_contacts(
            &cands,
            &|t| verts[t].clone(),
            gt.scale,
            &parts,
            &settings,
            &PartOverrides::default(),
            30.0,
        );
        assert_eq!(out, again, "pairing is deterministic");
        let sc = scores(&out.state, &s.motion.contacts);
        let mean_c = cands.iter().map(Vec::len).sum::<usize>() as f64 / cands.len() as f64;
        println!(
            "{kind}: {} frames, {mean_c:.0} candidates/frame, {} pairs",
            cands.len(),
            out.total()
        );
        for (name, (a, p, r)) in ["left foot", "right foot", "left hand", "right hand"]
            .iter()
            .zip(sc)
        {
            println!("  {name:10}: agreement {a:.3}, precision {p:.3}, recall {r:.3}");
        }
        sc
    }

    #[test]
    fn jb1_true_placement_matches_planned_foot_contacts() {
        let sc = synthetic_agreement(crate::synth::SceneKind::Jb1);
        for (k, (a, _, _)) in sc.iter().take(2).enumerate() {
            assert!(*a >= 0.8, "foot {k}: agreement {a}");
        }
    }
}
