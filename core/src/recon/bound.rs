//! The hard penetration bound after consistency.
//!
//! The consistency's penetration term is a penalty: it trades depth against the other
//! terms, and it tests a farthest-point subset of the body. Where the terrain is a few
//! centimetres wrong or the captured pose itself is inside a box (the holosoma captures
//! are up to 15 cm inside their own boxes), the trade leaves the person 4–9 cm inside the
//! terrain. This pass makes the bound hard, on **every** vertex: it finds the smallest
//! smooth change of the per-frame translations that puts no vertex deeper than
//! `penetration_bound_m`, and says, per frame, where that could not be done and why.
//!
//! Each pass linearises the signed distance of the vertices that are (nearly) too deep,
//! `d_i + g_iᵀ u_t ≥ −b`, with `u_t` frame t's change of position (π³-aligned metric
//! world), and solves the QP
//!
//! ```text
//! min ½ Σ_t |u_t|² + ½ w_v Σ_t |u_{t+1} − u_t|² + ρ Σ_t s_t
//! s.t. d_i + g_iᵀ u_t + s_t ≥ −(b − margin),  s_t ≥ 0,  |u_t|∞ ≤ step
//! ```
//!
//! with clarabel. The velocity term spreads a correction over its neighbours, so it adds
//! no jump (no foot skate) where it starts and ends; the per-frame slack `s_t` (an exact L1
//! penalty) keeps the QP feasible where no translation clears a frame, and names that
//! frame. A few passes re-linearise the curved field; the result is checked on every
//! vertex with the field itself, not its linearisation.

use super::solver::{Problem, State, world_vertices};
use crate::bundle::Clip;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How the bound aims below the bound itself: the linearisation's and the field's
/// interpolation error (m).
const MARGIN_M: f64 = 0.003;
/// Vertices up to this far above the bound get a row, so that a correction does not push
/// them in (m).
const BAND_M: f64 = 0.02;
/// Rows kept per frame: the deepest, at least [`ROW_SPACING_M`] apart.
const ROWS_PER_FRAME: usize = 24;
const ROW_SPACING_M: f64 = 0.02;
/// Frames this close to a frame over the bound take part in its QP (the velocity term's
/// reach).
const REACH_FRAMES: usize = 30;
/// Weight of the correction's frame-to-frame change against its size.
const VELOCITY_WEIGHT: f64 = 100.0;
/// Penalty of a frame's slack (per metre): far above any correction's cost.
const SLACK_PENALTY: f64 = 1e3;
/// Largest change of one coordinate in one pass (m).
const STEP_M: f64 = 0.25;
/// Re-linearisations.
const MAX_PASSES: usize = 5;
/// A gradient shorter than this (the field is flat: beyond its truncation) shows no way out.
const FLAT_GRADIENT: f64 = 0.2;

/// A frame the bound could not be met on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnmetFrame {
    pub frame: usize,
    /// Its deepest vertex after the pass (m).
    pub depth_m: f64,
    /// Why, in words.
    pub reason: String,
}

/// What the bound did (`report.json`: `quality.human_bound`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundReport {
    /// The bound (m); 0: the pass was off.
    pub bound_m: f64,
    /// The deepest vertex over the clip before and after the pass (m).
    pub before_max_m: f64,
    pub after_max_m: f64,
    /// Frames deeper than the bound before and after.
    pub frames_over_before: usize,
    pub frames_over_after: usize,
    /// How far each frame's body was moved (m).
    pub per_frame_correction_m: Vec<f64>,
    pub max_correction_m: f64,
    /// QP passes run (0: nothing was over the bound).
    pub passes: usize,
    /// The frames still deeper than the bound, each with its reason.
    pub unmet: Vec<UnmetFrame>,
}

/// One frame's deepest vertex and its rows `(d, g)`: distance (m) and the field's gradient
/// (π³ world axes) of the vertices within the band, thinned.
#[derive(Default)]
struct FrameRows {
    deepest: f64,
    rows: Vec<(f64, Vector3<f64>)>,
}

fn frame_rows(problem: &Problem, clip: &Clip, t: usize, s: &State, bound: f64) -> FrameRows {
    let tsdf = problem.tsdf();
    let a = s.alpha;
    let mut near: Vec<(f64, Vector3<f64>)> = Vec::new();
    let mut deepest = 0.0f64;
    for x in world_vertices(clip, t, s) {
        let y = x.coords / a;
        let d = a * tsdf.distance(&y);
        if !d.is_finite() {
            continue;
        }
        deepest = deepest.max(-d);
        if d < -bound + BAND_M {
            near.push((d, x.coords));
        }
    }
    near.sort_by(|p, q| p.0.total_cmp(&q.0));
    let mut kept: Vec<Vector3<f64>> = Vec::new();
    let mut rows = Vec::new();
    for (_, x) in near {
        if rows.len() >= ROWS_PER_FRAME {
            break;
        }
        if kept.iter().any(|k| (k - x).norm() < ROW_SPACING_M) {
            continue;
        }
        let (d1, g) = tsdf.distance_and_gradient(&(x / a));
        kept.push(x);
        rows.push((a * d1, g));
    }
    FrameRows { deepest, rows }
}

/// The per-frame deepest vertex of state `s` (m, 0 when none is inside).
pub fn deepest_per_frame(problem: &Problem, clip: &Clip, s: &State) -> Vec<f64> {
    (0..problem.frames())
        .into_par_iter()
        .map(|t| frame_rows(problem, clip, t, s, f64::INFINITY).deepest)
        .collect()
}

/// Moves the frames of `state` (after consistency) so that no body vertex is deeper than
/// `bound` into the problem's terrain, as little and as smoothly as it can, no frame by
/// more than `max_move` along any axis; `bound ≤ 0` leaves it as it is. Returns the new
/// state and what was done.
pub fn enforce_penetration_bound(
    problem: &Problem,
    clip: &Clip,
    state: &State,
    bound: f64,
    max_move: f64,
) -> (State, BoundReport) {
    let n = problem.frames();
    let mut s = state.clone();
    let mut report = BoundReport {
        bound_m: bound.max(0.0),
        per_frame_correction_m: vec![0.0; n],
        ..BoundReport::default()
    };
    if bound <= 0.0 || n == 0 {
        let before = deepest_per_frame(problem, clip, &s);
        report.before_max_m = before.iter().copied().fold(0.0, f64::max);
        report.after_max_m = report.before_max_m;
        return (s, report);
    }
    let mut slack_frames: Vec<bool> = vec![false; n];
    let mut last: Vec<FrameRows> = Vec::new();
    // Frames whose body moved in the last pass (all, before the first): only their rows
    // change.
    let mut stale = vec![true; n];
    let mut rows: Vec<FrameRows> = Vec::new();
    for pass in 0..=MAX_PASSES {
        let fresh: Vec<Option<FrameRows>> = (0..n)
            .into_par_iter()
            .map(|t| stale[t].then(|| frame_rows(problem, clip, t, &s, bound)))
            .collect();
        if rows.is_empty() {
            rows = fresh.into_iter().map(Option::unwrap_or_default).collect();
        } else {
            for (r, f) in rows.iter_mut().zip(fresh) {
                if let Some(f) = f {
                    *r = f;
                }
            }
        }
        let over: Vec<bool> = rows.iter().map(|r| r.deepest > bound).collect();
        if pass == 0 {
            report.before_max_m = rows.iter().map(|r| r.deepest).fold(0.0, f64::max);
            report.frames_over_before = over.iter().filter(|o| **o).count();
        }
        let done = !over.iter().any(|o| *o);
        if done || pass == MAX_PASSES {
            last = std::mem::take(&mut rows);
            break;
        }
        // The frames near one over the bound take part; the others keep their place.
        let mut active = vec![false; n];
        for (t, _) in over.iter().enumerate().filter(|(_, o)| **o) {
            for a in active
                .iter_mut()
                .take((t + REACH_FRAMES + 1).min(n))
                .skip(t.saturating_sub(REACH_FRAMES))
            {
                *a = true;
            }
        }
        let moved: Vec<Vector3<f64>> = (0..n)
            .map(|t| problem.frame_rotation(t) * (s.delta[t] - state.delta[t]))
            .collect();
        let Some((u, slack)) = solve_pass(&rows, &active, &moved, bound, max_move) else {
            last = std::mem::take(&mut rows);
            break;
        };
        report.passes += 1;
        for t in 0..n {
            stale[t] = u[t].norm() > 1e-6;
            if stale[t] {
                s.delta[t] += problem.frame_rotation(t).transpose() * u[t];
            }
            slack_frames[t] = slack[t] > 1e-4;
        }
    }
    for t in 0..n {
        let moved = problem.frame_rotation(t) * (s.delta[t] - state.delta[t]);
        report.per_frame_correction_m[t] = moved.norm();
    }
    report.max_correction_m = report
        .per_frame_correction_m
        .iter()
        .copied()
        .fold(0.0, f64::max);
    report.after_max_m = last.iter().map(|r| r.deepest).fold(0.0, f64::max);
    report.frames_over_after = last.iter().filter(|r| r.deepest > bound).count();
    report.unmet = last
        .iter()
        .enumerate()
        .filter(|(_, r)| r.deepest > bound)
        .map(|(t, r)| UnmetFrame {
            frame: t,
            depth_m: r.deepest,
            reason: unmet_reason(
                r,
                slack_frames[t],
                report.per_frame_correction_m[t],
                max_move,
                problem.tsdf().truncation() * s.alpha,
            ),
        })
        .collect();
    (s, report)
}

/// Why a frame stayed over the bound, from its rows.
fn unmet_reason(
    rows: &FrameRows,
    slack: bool,
    moved: f64,
    max_move: f64,
    truncation_m: f64,
) -> String {
    let flat = rows
        .rows
        .iter()
        .filter(|(_, g)| g.norm() < FLAT_GRADIENT)
        .count();
    if flat > 0 {
        return format!(
            "{flat} vertices are deeper than the field's truncation ({:.1} cm): it shows no \
             way out there",
            100.0 * truncation_m
        );
    }
    if slack && moved >= max_move - 1e-3 {
        return format!(
            "clearing it needs a move of more than {:.0} cm (penetration_bound_move_m): the \
             terrain or the pose is wrong here",
            100.0 * max_move
        );
    }
    if slack {
        // The rows' directions out of the terrain: a translation clears them all only if
        // some direction has a positive part along every one.
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for (_, g) in &rows.rows {
            let g = g.normalize();
            lo = lo.inf(&g);
            hi = hi.sup(&g);
        }
        let axis = ["x", "y", "z"]
            .iter()
            .zip(lo.iter().zip(hi.iter()))
            .filter(|(_, (l, h))| **l < -0.5 && **h > 0.5)
            .map(|(a, _)| *a)
            .collect::<Vec<_>>()
            .join(", ");
        return format!(
            "no translation of the whole body clears it: its deepest vertices are inside \
             surfaces that face each other (opposite along {axis}); the pose itself is \
             inside the terrain"
        );
    }
    format!(
        "the correction did not converge in {MAX_PASSES} passes (the field curves under \
         the body)"
    )
}

/// One QP pass: the change `u_t` of every frame (zero outside `active`) and each frame's
/// slack; `None` when the QP could not be solved.
fn solve_pass(
    rows: &[FrameRows],
    active: &[bool],
    moved: &[Vector3<f64>],
    bound: f64,
    max_move: f64,
) -> Option<(Vec<Vector3<f64>>, Vec<f64>)> {
    let n = rows.len();
    // Variables: u of each active frame (3 each), then one slack per active frame.
    let ids: Vec<usize> = (0..n).filter(|t| active[*t]).collect();
    let m = ids.len();
    if m == 0 {
        return Some((vec![Vector3::zeros(); n], vec![0.0; n]));
    }
    let nx = 4 * m;
    // P (upper triangle, CSC): I + w_v Lᵀ L per axis, L the frame-to-frame differences.
    // Each neighbour a frame has (in 0..n) adds w_v to its diagonal: an active one through
    // the coupling below, an inactive one as a fixed frame (u = 0) it must not jump from.
    // Slacks have no quadratic cost.
    let mut colptr = Vec::with_capacity(nx + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for (k, &t) in ids.iter().enumerate() {
        let neighbours = usize::from(t > 0) + usize::from(t + 1 < n);
        let diag = 1.0 + VELOCITY_WEIGHT * neighbours as f64;
        let after_previous = k > 0 && ids[k - 1] + 1 == t;
        for axis in 0..3 {
            // Column 3k + axis: the coupling to the frame before (same axis), then itself.
            if after_previous {
                rowval.push(3 * (k - 1) + axis);
                nzval.push(-VELOCITY_WEIGHT);
            }
            rowval.push(3 * k + axis);
            nzval.push(diag);
            colptr.push(rowval.len());
        }
    }
    for _ in 0..m {
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(nx, nx, colptr, rowval, nzval);
    let mut q = vec![0.0; nx];
    for v in q.iter_mut().skip(3 * m) {
        *v = SLACK_PENALTY;
    }
    // Rows A x ≤ b: −gᵀu − s ≤ d + b − margin; −s ≤ 0; ±u ≤ step.
    let target = bound - MARGIN_M;
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nx];
    let mut b = Vec::new();
    for (k, &t) in ids.iter().enumerate() {
        for (d, g) in &rows[t].rows {
            let r = b.len();
            for axis in 0..3 {
                if g[axis] != 0.0 {
                    cols[3 * k + axis].push((r, -g[axis]));
                }
            }
            cols[3 * m + k].push((r, -1.0));
            b.push(d + target);
        }
    }
    for k in 0..m {
        cols[3 * m + k].push((b.len(), -1.0));
        b.push(0.0);
    }
    // The pass's step, and the whole move so far plus it, within their limits.
    for (c, col) in cols.iter_mut().enumerate().take(3 * m) {
        let already = moved[ids[c / 3]][c % 3];
        let hi = STEP_M.min(max_move - already).max(0.0);
        let lo = STEP_M.min(max_move + already).max(0.0);
        col.push((b.len(), 1.0));
        b.push(hi);
        col.push((b.len(), -1.0));
        b.push(lo);
    }
    let rows_total = b.len();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for col in &cols {
        for (r, v) in col {
            rowval.push(*r);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows_total, nx, colptr, rowval, nzval);
    let cones = [SupportedConeT::NonnegativeConeT(rows_total)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    let usable = matches!(
        solver.solution.status,
        SolverStatus::Solved
            | SolverStatus::AlmostSolved
            | SolverStatus::InsufficientProgress
            | SolverStatus::MaxIterations
    ) && solver.solution.x.iter().all(|v| v.is_finite());
    if !usable {
        return None;
    }
    let x = &solver.solution.x;
    let mut u = vec![Vector3::zeros(); n];
    let mut slack = vec![0.0; n];
    for (k, &t) in ids.iter().enumerate() {
        u[t] = Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]);
        slack[t] = x[3 * m + k];
    }
    Some((u, slack))
}
