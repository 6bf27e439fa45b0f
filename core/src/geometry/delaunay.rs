//! 3D Delaunay tetrahedralisation (Bowyer–Watson) and the interaction-mesh adjacency built
//! on it.
//!
//! # Algorithm
//! Incremental insertion. Points are inserted in Morton (Z-order) order of a 10-bit-per-axis
//! quantisation of their bounding box, so consecutive points are close and the
//! point-location walk, started from the last created tetrahedron, is short. For each point a
//! visibility walk finds a tetrahedron in conflict with it, the conflict region ("cavity":
//! every tetrahedron whose circumsphere contains the point) is flooded from there, and the
//! cavity is replaced by the cone from the new point to its boundary faces.
//!
//! Instead of a big enclosing tetrahedron (whose finite vertices distort the result near the
//! convex hull), the hull is closed by *ghost* tetrahedra `[a, b, c, INF]`, one per hull face,
//! sharing a vertex "at infinity". A ghost is in conflict with a point strictly outside its
//! hull face, or on the face's plane and inside the face's circumcircle. The ghosts are
//! dropped at the end, so the finite tetrahedra tile exactly the convex hull.
//!
//! # Predicates and degeneracies
//! All decisions use the exact adaptive predicates of the `robust` crate (`orient3d`,
//! `insphere`), so no decision is ever made on a rounded sign. Exact ties (cospherical sets
//! such as cube corners or grid cells, coplanar points on a hull face) are broken by
//! *symbolic perturbation* of the lifting map (Edelsbrunner–Mücke style, as used by
//! Devillers–Teillaud): point `i` is lifted to `|p_i|² + ε^(N−i)`, i.e. a point with a larger
//! input index is lifted (infinitesimally) higher. A zero `insphere` is then resolved by the
//! sign of the first non-zero cofactor — an `orient3d` of four of the five points — taken in
//! decreasing index order. No coordinate is ever moved, so the output is a genuine Delaunay
//! tetrahedralisation of the input (empty circumspheres in the exact sense, ties broken
//! consistently), deterministic for a given input, and its tetrahedra are never flat.
//!
//! Exact duplicate points are inserted once (the lowest index); the others appear in no
//! tetrahedron, and [`interaction_adjacency`] links each to its representative and the
//! representative's neighbours. Non-finite points are skipped. If fewer than four affinely
//! independent points remain (fewer than 4 points, all collinear or coplanar), the result has
//! no tetrahedra.
//!
//! # Orientation
//! A tetrahedron `[a, b, c, d]` is *positively oriented* when
//! `(b − a) · ((c − a) × (d − a)) > 0` (positive signed volume). Note that `robust::orient3d`
//! uses the opposite sign convention.

use nalgebra::Point3;

/// Vertex index of the point at infinity (ghost tetrahedra only; never in the output).
const INF: u32 = u32::MAX;
/// "No tetrahedron" (neighbour slot not set; only reachable after an internal inconsistency).
const NONE: u32 = u32::MAX;

/// A Delaunay tetrahedralisation: tetrahedra as indices into the input point slice.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Tetrahedralization {
    /// Positively oriented tetrahedra (see the module docs for the convention).
    pub tets: Vec<[u32; 4]>,
}

impl Tetrahedralization {
    /// Unique undirected edges `(i, j)` with `i < j`, sorted.
    pub fn edges(&self) -> Vec<(u32, u32)> {
        let mut e: Vec<u64> = Vec::with_capacity(self.tets.len() * 6);
        for t in &self.tets {
            for (i, j) in PAIRS {
                let (a, b) = (t[i].min(t[j]), t[i].max(t[j]));
                e.push((u64::from(a) << 32) | u64::from(b));
            }
        }
        e.sort_unstable();
        e.dedup();
        e.into_iter()
            .map(|k| ((k >> 32) as u32, (k & 0xffff_ffff) as u32))
            .collect()
    }

    /// Whether the tetrahedralisation is empty (degenerate input).
    pub fn is_empty(&self) -> bool {
        self.tets.is_empty()
    }
}

const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Delaunay tetrahedralisation of `points` (any count). Degenerate input never panics:
/// fewer than 4 points, or all points collinear/coplanar, gives no tetrahedra.
/// Exact duplicates after the first and non-finite points are not used (see the module docs).
pub fn delaunay_3d(points: &[Point3<f64>]) -> Tetrahedralization {
    triangulate(points).0
}

/// Adjacency of the interaction mesh: for each point the sorted list of its neighbours.
///
/// - Normally the neighbours along the edges of [`delaunay_3d`].
/// - An exact duplicate of an earlier point is linked to that point and to all of its
///   neighbours (symmetrically), i.e. it behaves like the same point.
/// - If the tetrahedralisation is empty (degenerate input), a fallback graph: each point's
///   k = 6 nearest neighbours (ties by index), symmetrised.
/// - Any point still without a neighbour (only possible for a non-finite point) is linked to
///   its nearest point, so every point with at least one other point has a neighbour.
pub fn interaction_adjacency(points: &[Point3<f64>]) -> Vec<Vec<u32>> {
    let n = points.len();
    let (tri, rep) = triangulate(points);
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    if n < 2 {
        return adj;
    }
    if tri.tets.is_empty() {
        knn_fallback(points, 6, &mut adj);
    } else {
        for t in &tri.tets {
            for (i, j) in PAIRS {
                adj[t[i] as usize].push(t[j]);
                adj[t[j] as usize].push(t[i]);
            }
        }
        for l in adj.iter_mut() {
            l.sort_unstable();
            l.dedup();
        }
        // Duplicates: copy the representative's neighbourhood.
        for (d, &r) in rep.iter().enumerate() {
            if r as usize != d && r != NONE {
                let mut extra = adj[r as usize].clone();
                extra.push(r);
                for &m in &extra {
                    adj[d].push(m);
                    adj[m as usize].push(d as u32);
                }
            }
        }
    }
    // Anyone left alone (non-finite points, or a duplicate of a lonely point): nearest point.
    for i in 0..n {
        if adj[i].is_empty() {
            let j = nearest_other(points, i);
            adj[i].push(j as u32);
            adj[j].push(i as u32);
        }
    }
    for l in adj.iter_mut() {
        l.sort_unstable();
        l.dedup();
    }
    adj
}

fn dist2(a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let d = (a - b).norm_squared();
    if d.is_nan() { f64::INFINITY } else { d }
}

/// Nearest other point by distance, ties (and NaN) by index. Requires `points.len() >= 2`.
fn nearest_other(points: &[Point3<f64>], i: usize) -> usize {
    let mut best = if i == 0 { 1 } else { 0 };
    let mut bd = dist2(&points[i], &points[best]);
    for (j, p) in points.iter().enumerate() {
        if j != i && j != best {
            let d = dist2(&points[i], p);
            if d < bd {
                bd = d;
                best = j;
            }
        }
    }
    best
}

/// k nearest neighbours of every point (brute force, ties by index), symmetrised into `adj`.
fn knn_fallback(points: &[Point3<f64>], k: usize, adj: &mut [Vec<u32>]) {
    let n = points.len();
    let mut cand: Vec<(f64, u32)> = Vec::with_capacity(n);
    for i in 0..n {
        cand.clear();
        cand.extend(
            (0..n)
                .filter(|&j| j != i)
                .map(|j| (dist2(&points[i], &points[j]), j as u32)),
        );
        let kk = k.min(cand.len());
        let cmp = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        if kk < cand.len() {
            cand.select_nth_unstable_by(kk, cmp);
        }
        for &(_, j) in &cand[..kk] {
            adj[i].push(j);
            adj[j as usize].push(i as u32);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Predicates
// ---------------------------------------------------------------------------------------------

type P = [f64; 3];

#[inline]
fn c3(p: &P) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Exact orientation: > 0 when `(b − a) · ((c − a) × (d − a)) > 0`.
#[inline]
fn orient(a: &P, b: &P, c: &P, d: &P) -> f64 {
    -robust::orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// Exact in-sphere for a positively oriented `(a, b, c, d)`: > 0 when `e` is strictly inside.
///
/// Three stages: a floating-point evaluation with a conservative forward error bound; if that
/// cannot decide, an exact evaluation in fixed-point integers (whenever the 15 coordinates fit
/// a common 60-bit grid, which covers real scenes and every exact tie on them); else
/// `robust::insphere` (exact adaptive, but ~10 µs on an exact tie).
#[inline]
fn insphere(a: &P, b: &P, c: &P, d: &P, e: &P) -> f64 {
    let (det, permanent) = insphere_f64(a, b, c, d, e);
    // Forward error of the evaluation below is ≤ ~12 u · permanent (u = 2^-53); 64 u leaves a
    // wide margin, including for the rounding of `permanent` itself.
    const BOUND: f64 = 64.0 * f64::EPSILON * 0.5;
    if permanent.is_finite() && permanent > 1e-250 && det.abs() > BOUND * permanent {
        return det;
    }
    if let Some(sign) = exact::insphere_sign([a, b, c, d, e]) {
        return f64::from(sign);
    }
    // robust wants robust-positive (our negative) orientation: swap c and d.
    robust::insphere(c3(a), c3(b), c3(d), c3(c), c3(e))
}

/// Minus the lifted 4×4 determinant (translated by `e`), expanded along the lift column, and
/// its permanent (same expression with absolute values).
#[inline]
fn insphere_f64(a: &P, b: &P, c: &P, d: &P, e: &P) -> (f64, f64) {
    let t = |p: &P| [p[0] - e[0], p[1] - e[1], p[2] - e[2]];
    let (pa, pb, pc, pd) = (t(a), t(b), t(c), t(d));
    let m = |p: &[f64; 3], q: &[f64; 3]| {
        (
            p[0] * q[1] - q[0] * p[1],
            (p[0] * q[1]).abs() + (q[0] * p[1]).abs(),
        )
    };
    let (ab, ab_) = m(&pa, &pb);
    let (ac, ac_) = m(&pa, &pc);
    let (ad, ad_) = m(&pa, &pd);
    let (bc, bc_) = m(&pb, &pc);
    let (bd, bd_) = m(&pb, &pd);
    let (cd, cd_) = m(&pc, &pd);
    let (az, bz, cz, dz) = (pa[2], pb[2], pc[2], pd[2]);
    let (az_, bz_, cz_, dz_) = (az.abs(), bz.abs(), cz.abs(), dz.abs());
    let bcd = bz * cd - cz * bd + dz * bc;
    let acd = az * cd - cz * ad + dz * ac;
    let abd = az * bd - bz * ad + dz * ab;
    let abc = az * bc - bz * ac + cz * ab;
    let bcd_ = bz_ * cd_ + cz_ * bd_ + dz_ * bc_;
    let acd_ = az_ * cd_ + cz_ * ad_ + dz_ * ac_;
    let abd_ = az_ * bd_ + bz_ * ad_ + dz_ * ab_;
    let abc_ = az_ * bc_ + bz_ * ac_ + cz_ * ab_;
    let l = |p: &[f64; 3]| p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
    let (la, lb, lc, ld) = (l(&pa), l(&pb), l(&pc), l(&pd));
    // Sign chosen so that > 0 means inside for a positively oriented (a, b, c, d).
    let det = (la * bcd - lb * acd) + (lc * abd - ld * abc);
    let permanent = (ld * abc_ + lc * abd_) + (lb * acd_ + la * bcd_);
    (det, permanent)
}

/// Exact predicates on fixed-point integers.
mod exact {
    use super::P;

    /// Decomposes a finite `x` as `m · 2^q` with `m` odd (or zero).
    fn split(x: f64) -> Option<(i64, i32)> {
        if !x.is_finite() {
            return None;
        }
        if x == 0.0 {
            return Some((0, 0));
        }
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as i32;
        let frac = (bits & ((1u64 << 52) - 1)) as i64;
        let (mut m, mut q) = if exp == 0 {
            (frac, -1074)
        } else {
            (frac | (1i64 << 52), exp - 1075)
        };
        let tz = m.trailing_zeros() as i32;
        m >>= tz;
        q += tz;
        Some((if x < 0.0 { -m } else { m }, q))
    }

    /// Converts the points to integers on a common grid `2^qmin`, if all fit in 60 bits.
    fn to_fixed<const N: usize>(pts: [&P; N]) -> Option<[[i64; 3]; N]> {
        let mut parts = [[(0i64, 0i32); 3]; N];
        let (mut qmin, mut top) = (i32::MAX, i32::MIN);
        for (pp, p) in parts.iter_mut().zip(pts) {
            for k in 0..3 {
                let (m, q) = split(p[k])?;
                pp[k] = (m, q);
                if m != 0 {
                    qmin = qmin.min(q);
                    top = top.max(q + 64 - m.unsigned_abs().leading_zeros() as i32);
                }
            }
        }
        if qmin == i32::MAX {
            return Some([[0; 3]; N]);
        }
        if top - qmin > 60 {
            return None;
        }
        let mut out = [[0i64; 3]; N];
        for (o, pp) in out.iter_mut().zip(parts) {
            for k in 0..3 {
                let (m, q) = pp[k];
                o[k] = if m == 0 { 0 } else { m << (q - qmin) };
            }
        }
        Some(out)
    }

    /// 384-bit two's-complement integer (the determinant needs < 320 bits).
    #[derive(Clone, Copy)]
    struct Wide([u64; 6]);

    impl Wide {
        fn from_i128(x: i128) -> Wide {
            let ext = if x < 0 { u64::MAX } else { 0 };
            Wide([x as u64, (x >> 64) as u64, ext, ext, ext, ext])
        }
        fn add(self, o: Wide) -> Wide {
            let mut r = [0u64; 6];
            let mut carry = 0u64;
            for ((r, a), b) in r.iter_mut().zip(self.0).zip(o.0) {
                let (s1, c1) = a.overflowing_add(b);
                let (s2, c2) = s1.overflowing_add(carry);
                *r = s2;
                carry = u64::from(c1) + u64::from(c2);
            }
            Wide(r)
        }
        fn neg(self) -> Wide {
            let mut r = self.0.map(|x| !x);
            for x in r.iter_mut() {
                let (s, c) = x.overflowing_add(1);
                *x = s;
                if !c {
                    break;
                }
            }
            Wide(r)
        }
        fn is_neg(&self) -> bool {
            self.0[5] >> 63 == 1
        }
        fn sign(&self) -> i32 {
            if self.is_neg() {
                -1
            } else if self.0.iter().any(|&x| x != 0) {
                1
            } else {
                0
            }
        }
        /// `self · k` (truncated to 384 bits; callers stay far below).
        fn mul(self, k: i128) -> Wide {
            let neg = self.is_neg() != (k < 0);
            let a = if self.is_neg() { self.neg().0 } else { self.0 };
            let kk = k.unsigned_abs();
            let b = [kk as u64, (kk >> 64) as u64];
            let mut r = [0u64; 6];
            for (j, &bj) in b.iter().enumerate() {
                if bj == 0 {
                    continue;
                }
                let mut carry = 0u128;
                for i in 0..6 - j {
                    let cur = u128::from(r[i + j]) + u128::from(a[i]) * u128::from(bj) + carry;
                    r[i + j] = cur as u64;
                    carry = cur >> 64;
                }
            }
            let w = Wide(r);
            if neg { w.neg() } else { w }
        }
    }

    /// Exact sign of the in-sphere determinant (same sign convention as `insphere_f64`), or
    /// `None` when the coordinates do not fit the fixed-point grid.
    pub(super) fn insphere_sign(pts: [&P; 5]) -> Option<i32> {
        let [a, b, c, d, e] = to_fixed(pts)?;
        // |coordinate| < 2^60, so differences < 2^61, xy-minors < 2^123, lifts < 2^124,
        // 3×3 minors < 2^186, determinant < 2^312.
        let t = |p: [i64; 3]| [p[0] - e[0], p[1] - e[1], p[2] - e[2]].map(i128::from);
        let (pa, pb, pc, pd) = (t(a), t(b), t(c), t(d));
        let m = |p: &[i128; 3], q: &[i128; 3]| p[0] * q[1] - q[0] * p[1];
        let (ab, ac, ad) = (m(&pa, &pb), m(&pa, &pc), m(&pa, &pd));
        let (bc, bd, cd) = (m(&pb, &pc), m(&pb, &pd), m(&pc, &pd));
        let w = Wide::from_i128;
        let tri = |x: i128, xm: i128, y: i128, ym: i128, z: i128, zm: i128| {
            w(xm).mul(x).add(w(ym).mul(y).neg()).add(w(zm).mul(z))
        };
        let (az, bz, cz, dz) = (pa[2], pb[2], pc[2], pd[2]);
        let bcd = tri(bz, cd, cz, bd, dz, bc);
        let acd = tri(az, cd, cz, ad, dz, ac);
        let abd = tri(az, bd, bz, ad, dz, ab);
        let abc = tri(az, bc, bz, ac, cz, ab);
        let l = |p: &[i128; 3]| p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        let det = bcd
            .mul(l(&pa))
            .add(acd.mul(l(&pb)).neg())
            .add(abd.mul(l(&pc)))
            .add(abc.mul(l(&pd)).neg());
        Some(det.sign())
    }
}

/// Symbolically perturbed in-sphere test for the positively oriented tetrahedron `t` (point
/// indices) and the point `e`: true when `e` is inside the perturbed circumsphere.
///
/// Lifting perturbation `w_i = |p_i|² + ε^(N−i)`: the perturbed determinant is
/// `D + Σ_i ε^(N−i) · C_i`, where the cofactor of `e` is `−orient(a, b, c, d)` and that of a
/// tetrahedron vertex is `orient` of the tetrahedron with that vertex replaced by `e`. The
/// sign is that of `D` if non-zero, else of the first non-zero cofactor in decreasing index.
fn in_sphere_perturbed(pts: &[P], t: &[u32; 4], e: u32) -> bool {
    let [a, b, c, d] = t.map(|v| &pts[v as usize]);
    let pe = &pts[e as usize];
    let s = insphere(a, b, c, d, pe);
    if s > 0.0 {
        return true;
    }
    if s < 0.0 {
        return false;
    }
    // Five indices, sorted decreasing; slot 4 = e.
    let mut order = [(t[0], 0usize), (t[1], 1), (t[2], 2), (t[3], 3), (e, 4)];
    order.sort_unstable_by_key(|x| std::cmp::Reverse(x.0));
    for &(_, slot) in &order {
        let v = if slot == 4 {
            -orient(a, b, c, d)
        } else {
            let mut q = [a, b, c, d];
            q[slot] = pe;
            orient(q[0], q[1], q[2], q[3])
        };
        if v != 0.0 {
            return v > 0.0;
        }
    }
    // Unreachable for a non-degenerate tetrahedron (the `e` cofactor is non-zero).
    false
}

// ---------------------------------------------------------------------------------------------
// Triangulation data structure
// ---------------------------------------------------------------------------------------------

struct Mesh<'a> {
    pts: &'a [P],
    /// Vertices; ghost tetrahedra have `INF` at index 3.
    verts: Vec<[u32; 4]>,
    /// `nbr[t][i]`: the tetrahedron across the face opposite `verts[t][i]`.
    nbr: Vec<[u32; 4]>,
    alive: Vec<bool>,
    free: Vec<u32>,
    /// Per-tetrahedron stamp of the last insertion that found it in (even) / out of (odd)
    /// conflict.
    stamp: Vec<u32>,
    rng: u32,
}

impl Mesh<'_> {
    fn is_ghost(&self, t: u32) -> bool {
        self.verts[t as usize][3] == INF
    }

    /// Whether tetrahedron `t` is in conflict with point `p` (perturbed, see module docs).
    fn conflict(&self, t: u32, p: u32) -> bool {
        let v = self.verts[t as usize];
        if v[3] != INF {
            return in_sphere_perturbed(self.pts, &v, p);
        }
        let [a, b, c] = [v[0], v[1], v[2]].map(|i| &self.pts[i as usize]);
        let o = orient(a, b, c, &self.pts[p as usize]);
        if o != 0.0 {
            return o > 0.0;
        }
        // On the hull face's plane: inside the face's (perturbed) circumcircle iff inside the
        // (perturbed) circumsphere of the finite tetrahedron behind the face, which meets the
        // plane exactly in that circle.
        let inner = self.nbr[t as usize][3];
        if inner == NONE {
            return false;
        }
        let q = self.verts[inner as usize]
            .iter()
            .copied()
            .find(|&x| x != v[0] && x != v[1] && x != v[2]);
        match q {
            // orient(a, b, c, q) < 0, so (a, c, b, q) is positively oriented.
            Some(q) => in_sphere_perturbed(self.pts, &[v[0], v[2], v[1], q], p),
            None => false,
        }
    }

    fn next_rand(&mut self) -> u32 {
        // xorshift32: deterministic, cheap.
        let mut x = self.rng;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.rng = x;
        x
    }

    /// Visibility walk from `start` towards point `p`; returns a tetrahedron in conflict.
    fn locate(&mut self, start: u32, p: u32) -> u32 {
        let pp = self.pts[p as usize];
        let mut t = start;
        if self.is_ghost(t) {
            let inner = self.nbr[t as usize][3];
            if inner == NONE || self.conflict(t, p) {
                return t;
            }
            t = inner;
        }
        let limit = 4 * self.verts.len() + 64;
        let mut prev = NONE;
        'walk: for _ in 0..limit {
            let v = self.verts[t as usize];
            let off = (self.next_rand() & 3) as usize;
            for k in 0..4 {
                let i = (k + off) & 3;
                let n = self.nbr[t as usize][i];
                if n == prev || n == NONE {
                    continue;
                }
                let mut q = v.map(|x| &self.pts[x as usize]);
                q[i] = &pp;
                if orient(q[0], q[1], q[2], q[3]) < 0.0 {
                    if self.is_ghost(n) {
                        return n;
                    }
                    prev = t;
                    t = n;
                    continue 'walk;
                }
            }
            return t;
        }
        // The walk always terminates on a Delaunay triangulation; be safe anyway.
        (0..self.verts.len() as u32)
            .find(|&s| self.alive[s as usize] && self.conflict(s, p))
            .unwrap_or(t)
    }

    fn alloc(&mut self) -> u32 {
        if let Some(t) = self.free.pop() {
            self.alive[t as usize] = true;
            t
        } else {
            self.verts.push([NONE; 4]);
            self.nbr.push([NONE; 4]);
            self.alive.push(true);
            self.stamp.push(0);
            (self.verts.len() - 1) as u32
        }
    }
}

/// Reusable buffers for the insertion step.
#[derive(Default)]
struct Scratch {
    cavity: Vec<u32>,
    stack: Vec<u32>,
    /// (cavity tet, face index, outside tet)
    boundary: Vec<(u32, u8, u32)>,
    new_tets: Vec<u32>,
    /// Open-addressing table matching the new faces through the inserted point by their edge:
    /// (generation, edge key, new tet, face index); a slot is empty unless its generation is
    /// the current one.
    edge_slots: Vec<(u32, u64, u32, u8)>,
    edge_gen: u32,
    /// (new vertices, index of p, outside tet, face of the outside tet)
    pending: Vec<([u32; 4], u8, u32, u8)>,
}

fn edge_key(a: u32, b: u32) -> u64 {
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    (u64::from(a) << 32) | u64::from(b)
}

/// Inserts point `p`; returns a new tetrahedron (a good start for the next walk).
fn insert(m: &mut Mesh, s: &mut Scratch, start: u32, p: u32, round: u32) -> u32 {
    let t0 = m.locate(start, p);
    let (in_mark, out_mark) = (2 * round, 2 * round + 1);
    s.cavity.clear();
    s.stack.clear();
    s.boundary.clear();
    m.stamp[t0 as usize] = in_mark;
    s.cavity.push(t0);
    s.stack.push(t0);
    while let Some(t) = s.stack.pop() {
        for i in 0..4u8 {
            let n = m.nbr[t as usize][i as usize];
            if n == NONE {
                continue;
            }
            let st = m.stamp[n as usize];
            if st == in_mark {
                continue;
            }
            if st != out_mark && m.conflict(n, p) {
                m.stamp[n as usize] = in_mark;
                s.cavity.push(n);
                s.stack.push(n);
            } else {
                m.stamp[n as usize] = out_mark;
                s.boundary.push((t, i, n));
            }
        }
    }

    // Build the cone. Read everything from the old tetrahedra before reusing their slots.
    for &t in &s.cavity {
        m.alive[t as usize] = false;
        m.free.push(t);
    }
    s.new_tets.clear();
    s.pending.clear();
    // Three faces through p per new tet; keep the table at most half full.
    let want = (6 * s.boundary.len()).next_power_of_two().max(64);
    if s.edge_slots.len() < want {
        s.edge_slots = vec![(0, 0, 0, 0); want];
        s.edge_gen = 0;
    }
    s.edge_gen = s.edge_gen.wrapping_add(1);
    if s.edge_gen == 0 {
        s.edge_slots.fill((0, 0, 0, 0));
        s.edge_gen = 1;
    }
    let (gen_now, mask) = (s.edge_gen, s.edge_slots.len() - 1);
    let shift = 64 - s.edge_slots.len().trailing_zeros();
    for &(t, i, n) in &s.boundary {
        // New tetrahedron = cavity tetrahedron with vertex i replaced by p; positive because
        // p sees the face from the same side as vertex i. INF always stays in slot 3.
        let mut v = m.verts[t as usize];
        v[i as usize] = p;
        // Face of the outside tetrahedron `n` that pointed at `t`.
        let j = m.nbr[n as usize].iter().position(|&x| x == t).unwrap_or(4);
        s.pending.push((v, i, n, j as u8));
    }
    for k in 0..s.pending.len() {
        let (v, pi, n, j) = s.pending[k];
        let (pi, j) = (pi as usize, j as usize);
        let nt = m.alloc();
        m.stamp[nt as usize] = 0;
        m.verts[nt as usize] = v;
        m.nbr[nt as usize] = [NONE; 4];
        m.nbr[nt as usize][pi] = n;
        if j < 4 {
            m.nbr[n as usize][j] = nt;
        }
        s.new_tets.push(nt);
        // Faces containing p (opposite each other vertex), keyed by their edge without p.
        for f in 0..4 {
            if f == pi {
                continue;
            }
            let mut e = [0u32; 2];
            let mut c = 0;
            for (g, &x) in v.iter().enumerate() {
                if g != f && g != pi {
                    e[c] = x;
                    c += 1;
                }
            }
            // Each edge of the (closed) cavity boundary is met exactly twice.
            let key = edge_key(e[0], e[1]);
            let mut h = (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> shift) as usize;
            loop {
                let slot = &mut s.edge_slots[h];
                if slot.0 != gen_now {
                    *slot = (gen_now, key, nt, f as u8);
                    break;
                }
                if slot.1 == key {
                    let (ot, of) = (slot.2, slot.3);
                    m.nbr[nt as usize][f] = ot;
                    m.nbr[ot as usize][of as usize] = nt;
                    break;
                }
                h = (h + 1) & mask;
            }
        }
    }
    s.new_tets.last().copied().unwrap_or(t0)
}

/// Morton key of a point quantised to 10 bits per axis over the bounding box.
fn morton(p: &P, lo: &P, scale: &P) -> u32 {
    fn spread(mut x: u32) -> u32 {
        x &= 0x3ff;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        x = (x | (x << 2)) & 0x0924_9249;
        x
    }
    let q = |k: usize| ((p[k] - lo[k]) * scale[k]).clamp(0.0, 1023.0) as u32;
    spread(q(0)) | (spread(q(1)) << 1) | (spread(q(2)) << 2)
}

/// The tetrahedralisation and, per input point, its representative (itself for a used point,
/// the first equal point for a duplicate, `NONE` for a non-finite point).
fn triangulate(points: &[Point3<f64>]) -> (Tetrahedralization, Vec<u32>) {
    triangulate_ordered(points, false)
}

/// [`triangulate`]; `shuffle` inserts in a hashed order instead of Morton order (tests: the
/// result must not depend on the insertion order).
fn triangulate_ordered(points: &[Point3<f64>], shuffle: bool) -> (Tetrahedralization, Vec<u32>) {
    let n = points.len();
    let empty = Tetrahedralization::default();
    // Indices are u32 (INF/NONE reserved), insertion stamps are 2 per point.
    if n >= (u32::MAX / 4) as usize {
        return (empty, vec![NONE; n]);
    }
    // +0.0 normalises -0.0 so that equal coordinates compare equal bitwise.
    let pts: Vec<P> = points
        .iter()
        .map(|p| [p.x + 0.0, p.y + 0.0, p.z + 0.0])
        .collect();
    let mut rep: Vec<u32> = (0..n as u32).collect();
    let finite: Vec<u32> = (0..n as u32)
        .filter(|&i| pts[i as usize].iter().all(|c| c.is_finite()))
        .collect();
    for i in 0..n {
        if !pts[i].iter().all(|c| c.is_finite()) {
            rep[i] = NONE;
        }
    }
    if finite.len() < 4 {
        return (empty, rep);
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in &finite {
        for k in 0..3 {
            lo[k] = lo[k].min(pts[i as usize][k]);
            hi[k] = hi[k].max(pts[i as usize][k]);
        }
    }
    let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
    let sc = if ext > 0.0 && ext.is_finite() {
        1023.0 / ext
    } else {
        0.0
    };
    let scale = [sc; 3];
    // Sort by (Morton key, index) packed in a u64: spatial order. Equal points share a Morton
    // key; within each (rare) run of equal keys, re-sort by coordinates then index so that
    // equal points are adjacent, the lowest index first.
    let mut order: Vec<u64> = finite
        .iter()
        .map(|&i| (u64::from(morton(&pts[i as usize], &lo, &scale)) << 32) | u64::from(i))
        .collect();
    order.sort_unstable();
    let idx = |k: u64| (k & 0xffff_ffff) as u32;
    let mut start = 0;
    while start < order.len() {
        let key = order[start] >> 32;
        let mut end = start + 1;
        while end < order.len() && order[end] >> 32 == key {
            end += 1;
        }
        if end - start > 1 {
            order[start..end].sort_unstable_by(|&a, &b| {
                let (p, q) = (&pts[idx(a) as usize], &pts[idx(b) as usize]);
                p[0].total_cmp(&q[0])
                    .then(p[1].total_cmp(&q[1]))
                    .then(p[2].total_cmp(&q[2]))
                    .then(idx(a).cmp(&idx(b)))
            });
        }
        start = end;
    }
    // Dedup exact duplicates.
    let mut seq: Vec<u32> = Vec::with_capacity(order.len());
    for k in 0..order.len() {
        let i = idx(order[k]);
        if k > 0 {
            let j = idx(order[k - 1]);
            if pts[i as usize] == pts[j as usize] {
                rep[i as usize] = rep[j as usize];
                continue;
            }
        }
        seq.push(i);
    }
    if shuffle {
        seq.sort_unstable_by_key(|&i| i.wrapping_mul(0x9e37_79b9).rotate_left(13));
    }
    // Representative = lowest index of each group: groups are sorted by index already, so the
    // first of each group is its lowest index.

    // Initial tetrahedron: the first point, then the first that is distinct / non-collinear /
    // non-coplanar.
    // `seq` holds distinct points, so the second one is always distinct from the first.
    if seq.len() < 4 {
        return (empty, rep);
    }
    let (i0, k1) = (seq[0], 1);
    let p0 = pts[i0 as usize];
    let i1 = seq[k1];
    let p1 = pts[i1 as usize];
    let collinear = |q: &P| {
        // Exact test: all three 2D projections have zero orientation.
        let o = |x: usize, y: usize| {
            robust::orient2d(
                robust::Coord { x: p0[x], y: p0[y] },
                robust::Coord { x: p1[x], y: p1[y] },
                robust::Coord { x: q[x], y: q[y] },
            )
        };
        o(0, 1) == 0.0 && o(1, 2) == 0.0 && o(0, 2) == 0.0
    };
    let Some(k2) = (k1 + 1..seq.len()).find(|&k| !collinear(&pts[seq[k] as usize])) else {
        return (empty, rep);
    };
    let i2 = seq[k2];
    let p2 = pts[i2 as usize];
    let Some(k3) =
        (k2 + 1..seq.len()).find(|&k| orient(&p0, &p1, &p2, &pts[seq[k] as usize]) != 0.0)
    else {
        return (empty, rep);
    };
    let i3 = seq[k3];
    let mut first = [i0, i1, i2, i3];
    if orient(&p0, &p1, &p2, &pts[i3 as usize]) < 0.0 {
        first.swap(2, 3);
    }

    let mut m = Mesh {
        pts: &pts,
        verts: Vec::with_capacity(8 * seq.len()),
        nbr: Vec::with_capacity(8 * seq.len()),
        alive: Vec::with_capacity(8 * seq.len()),
        free: Vec::new(),
        stamp: Vec::with_capacity(8 * seq.len()),
        rng: 0x9e37_79b9,
    };
    // Finite tet 0 and ghost 1..=4: ghost g is across the face opposite vertex g-1 of tet 0.
    let [a, b, c, d] = first;
    m.verts.push(first);
    m.nbr.push([1, 2, 3, 4]);
    // Ghost `[f0, f1, f2, INF]` for a hull face: ordered so that orient(f0, f1, f2, x) > 0
    // for x outside the hull, i.e. INF acts as a far-away point and the ghost is positive.
    let ghosts: [[u32; 4]; 4] = [
        [b, c, d, INF], // opposite a: orient(b, c, d, a) < 0
        [a, d, c, INF], // opposite b: orient(a, d, c, b) < 0
        [a, b, d, INF], // opposite c: orient(a, b, d, c) < 0
        [a, c, b, INF], // opposite d: orient(a, c, b, d) < 0
    ];
    for g in ghosts {
        m.verts.push(g);
        m.nbr.push([NONE; 4]);
    }
    for _ in 0..5 {
        m.alive.push(true);
        m.stamp.push(0);
    }
    // Inner neighbour of each ghost is tet 0 (face opposite INF).
    for g in 1..=4usize {
        m.nbr[g][3] = 0;
    }
    // Ghost–ghost adjacency: match faces containing INF by their finite edge.
    for g in 1..=4u32 {
        for f in 0..3 {
            let v = m.verts[g as usize];
            let e: Vec<u32> = (0..3).filter(|&x| x != f).map(|x| v[x]).collect();
            for h in 1..=4u32 {
                if h != g {
                    let w = m.verts[h as usize];
                    if w[..3].contains(&e[0]) && w[..3].contains(&e[1]) {
                        m.nbr[g as usize][f] = h;
                    }
                }
            }
        }
    }

    let mut s = Scratch::default();
    let mut last = 0u32;
    let mut round = 1u32;
    for (k, &p) in seq.iter().enumerate() {
        if k == 0 || k == k1 || k == k2 || k == k3 {
            continue;
        }
        round += 1;
        last = insert(&mut m, &mut s, last, p, round);
    }

    let tets = (0..m.verts.len())
        .filter(|&t| m.alive[t] && m.verts[t][3] != INF)
        .map(|t| m.verts[t])
        .collect();
    (Tetrahedralization { tets }, rep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn robust_insphere(a: &P, b: &P, c: &P, d: &P, e: &P) -> f64 {
        robust::insphere(c3(a), c3(b), c3(d), c3(c), c3(e))
    }

    /// -1, 0 or 1 (`f64::signum` maps 0 to 1).
    fn sign(x: f64) -> f64 {
        if x > 0.0 {
            1.0
        } else if x < 0.0 {
            -1.0
        } else {
            0.0
        }
    }

    /// Positively oriented random tetrahedron plus a fifth point, from a few generators:
    /// generic, on a coarse grid (many exact ties), grid at 0.1 spacing (ties whose
    /// differences are inexact in f64), and exact-tie-plus-one-ulp near misses.
    fn cases() -> Vec<[P; 5]> {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut out = Vec::new();
        for k in 0..6000 {
            let mut p = [[0.0; 3]; 5];
            for q in p.iter_mut() {
                for x in q.iter_mut() {
                    *x = match k % 4 {
                        0 => rng.random_range(-1.0..1.0),
                        1 => f64::from(rng.random_range(-2i32..=2)),
                        _ => 0.1 * f64::from(rng.random_range(-3i32..=3)),
                    };
                }
            }
            if k % 4 == 3 {
                let i = rng.random_range(0..3);
                p[4][i] = f64::from_bits(p[4][i].to_bits() + 1);
            }
            let o = orient(&p[0], &p[1], &p[2], &p[3]);
            if o == 0.0 {
                continue;
            }
            if o < 0.0 {
                p.swap(2, 3);
            }
            out.push(p);
        }
        out
    }

    #[test]
    fn delaunay_insphere_stages_agree_with_robust() {
        let (mut ties, mut exact_used) = (0, 0);
        for [a, b, c, d, e] in cases() {
            let want = sign(robust_insphere(&a, &b, &c, &d, &e));
            assert_eq!(
                sign(insphere(&a, &b, &c, &d, &e)),
                want,
                "{a:?} {b:?} {c:?} {d:?} {e:?}"
            );
            let ex = exact::insphere_sign([&a, &b, &c, &d, &e]);
            if let Some(s) = ex {
                exact_used += 1;
                assert_eq!(f64::from(s), want, "{a:?} {b:?} {c:?} {d:?} {e:?}");
            }
            ties += usize::from(want == 0.0);
        }
        assert!(ties > 100, "the cases include exact ties ({ties})");
        assert!(exact_used > 1000);
    }

    #[test]
    fn delaunay_insphere_positive_inside() {
        let t = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        assert!(orient(&t[0], &t[1], &t[2], &t[3]) > 0.0);
        assert!(insphere(&t[0], &t[1], &t[2], &t[3], &[0.25, 0.25, 0.25]) > 0.0);
        assert!(insphere(&t[0], &t[1], &t[2], &t[3], &[2.0, 2.0, 2.0]) < 0.0);
        assert_eq!(insphere(&t[0], &t[1], &t[2], &t[3], &[1.0, 1.0, 1.0]), 0.0);
        // Exact path on its own (the filter would decide these).
        let [a, b, c, d] = t.each_ref();
        assert_eq!(
            exact::insphere_sign([a, b, c, d, &[0.25, 0.25, 0.25]]),
            Some(1)
        );
        assert_eq!(
            exact::insphere_sign([a, b, c, d, &[2.0, 2.0, 2.0]]),
            Some(-1)
        );
        // Exponent span too wide for the fixed-point grid: robust takes over.
        assert_eq!(
            exact::insphere_sign([a, b, c, d, &[1e-30, 0.0, 1e30]]),
            None
        );
    }

    fn canonical(t: &Tetrahedralization) -> Vec<[u32; 4]> {
        let mut v: Vec<[u32; 4]> = t
            .tets
            .iter()
            .map(|t| {
                let mut s = *t;
                s.sort_unstable();
                s
            })
            .collect();
        v.sort_unstable();
        v
    }

    /// With ties broken by input index (not by insertion order), the tetrahedralisation of a
    /// degenerate set is unique: another insertion order changes nothing.
    #[test]
    fn delaunay_result_is_independent_of_insertion_order() {
        let mut lattice = Vec::new();
        for k in 0..4 {
            for j in 0..4 {
                for i in 0..4 {
                    lattice.push(Point3::new(f64::from(i), f64::from(j), f64::from(k)));
                }
            }
        }
        let mut terrain: Vec<Point3<f64>> = (0..12 * 12)
            .map(|v| Point3::new(f64::from(v % 12) * 0.1, f64::from(v / 12) * 0.1, 0.0))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..15 {
            terrain.push(Point3::new(
                rng.random_range(0.0..1.1),
                rng.random_range(0.0..1.1),
                rng.random_range(0.1..1.5),
            ));
        }
        for pts in [lattice, terrain] {
            let fwd = triangulate_ordered(&pts, false).0;
            let rev = triangulate_ordered(&pts, true).0;
            assert!(!fwd.tets.is_empty());
            assert_eq!(canonical(&fwd), canonical(&rev));
        }
    }

    #[test]
    fn delaunay_perturbed_insphere_is_invariant_under_even_permutations() {
        // Cube corners: every fifth corner is an exact tie.
        let pts: Vec<P> = (0..8)
            .map(|i| [f64::from(i & 1), f64::from((i >> 1) & 1), f64::from(i >> 2)])
            .collect();
        for e in 0..8u32 {
            for t in [[0u32, 1, 2, 4], [1, 3, 2, 7], [0, 3, 5, 6]] {
                let mut t = t;
                let [a, b, c, d] = t.map(|i| &pts[i as usize]);
                if t.contains(&e) || orient(a, b, c, d) == 0.0 {
                    continue;
                }
                if orient(a, b, c, d) < 0.0 {
                    t.swap(2, 3);
                }
                let r = in_sphere_perturbed(&pts, &t, e);
                for perm in [
                    [1, 2, 0, 3],
                    [2, 0, 1, 3],
                    [1, 0, 3, 2],
                    [3, 2, 1, 0],
                    [0, 2, 3, 1],
                ] {
                    let u = perm.map(|k| t[k]);
                    assert_eq!(in_sphere_perturbed(&pts, &u, e), r, "{t:?} {u:?} {e}");
                }
            }
        }
    }
}
