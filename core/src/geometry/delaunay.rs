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
#[inline]
fn insphere(a: &P, b: &P, c: &P, d: &P, e: &P) -> f64 {
    // robust wants robust-positive (our negative) orientation: swap c and d.
    robust::insphere(c3(a), c3(b), c3(d), c3(c), c3(e))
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
    order.sort_unstable_by(|x, y| y.0.cmp(&x.0));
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
        // The walk should always terminate on a Delaunay triangulation; be safe anyway.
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
    /// (edge key, new tet, face index) waiting for its partner.
    open_edges: Vec<(u64, u32, u8)>,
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
    s.open_edges.clear();
    s.pending.clear();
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
        // Faces containing p: opposite each other vertex.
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
            let key = edge_key(e[0], e[1]);
            if let Some(pos) = s.open_edges.iter().position(|&(kk, _, _)| kk == key) {
                let (_, ot, of) = s.open_edges.swap_remove(pos);
                m.nbr[nt as usize][f] = ot;
                m.nbr[ot as usize][of as usize] = nt;
            } else {
                s.open_edges.push((key, nt, f as u8));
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
    // Sort by (Morton key, coordinates, index): spatial order, and equal points adjacent.
    let mut order: Vec<(u32, u32)> = finite
        .iter()
        .map(|&i| (morton(&pts[i as usize], &lo, &scale), i))
        .collect();
    order.sort_unstable_by(|a, b| {
        a.0.cmp(&b.0)
            .then_with(|| {
                let (p, q) = (&pts[a.1 as usize], &pts[b.1 as usize]);
                p[0].total_cmp(&q[0])
                    .then(p[1].total_cmp(&q[1]))
                    .then(p[2].total_cmp(&q[2]))
            })
            .then(a.1.cmp(&b.1))
    });
    // Dedup exact duplicates (equal points have equal keys, so they are adjacent).
    let mut seq: Vec<u32> = Vec::with_capacity(order.len());
    for (k, &(_, i)) in order.iter().enumerate() {
        if k > 0 {
            let j = order[k - 1].1;
            if pts[i as usize] == pts[j as usize] {
                rep[i as usize] = rep[j as usize];
                continue;
            }
        }
        seq.push(i);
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
