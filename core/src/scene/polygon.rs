//! Simple 2D polygons: validity, area, ear-clipping triangulation, outlines traced from
//! rasters (concave where the data is), Douglas–Peucker simplification, union.

use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// A simple polygon (no holes), as a closed ring of points (the last is not repeated).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Polygon2 {
    pub points: Vec<[f64; 2]>,
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
}

fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - qx).powi(2) + (p[1] - qy).powi(2)).sqrt()
}

impl Polygon2 {
    pub fn new(points: Vec<[f64; 2]>) -> Self {
        Self { points }
    }

    /// Signed area (> 0 counter-clockwise).
    pub fn signed_area(&self) -> f64 {
        let n = self.points.len();
        (0..n)
            .map(|i| {
                let (a, b) = (self.points[i], self.points[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            / 2.0
    }

    /// Area.
    pub fn area(&self) -> f64 {
        self.signed_area().abs()
    }

    /// Reverses the ring if it is clockwise.
    pub fn make_ccw(&mut self) {
        if self.signed_area() < 0.0 {
            self.points.reverse();
        }
    }

    /// Area centroid (vertex mean for degenerate rings).
    pub fn centroid(&self) -> [f64; 2] {
        let n = self.points.len();
        let a = self.signed_area();
        if n == 0 {
            return [0.0, 0.0];
        }
        if a.abs() < 1e-15 {
            let s = self
                .points
                .iter()
                .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
            return [s[0] / n as f64, s[1] / n as f64];
        }
        let (mut cx, mut cy) = (0.0, 0.0);
        for i in 0..n {
            let (p, q) = (self.points[i], self.points[(i + 1) % n]);
            let c = p[0] * q[1] - q[0] * p[1];
            cx += (p[0] + q[0]) * c;
            cy += (p[1] + q[1]) * c;
        }
        [cx / (6.0 * a), cy / (6.0 * a)]
    }

    /// At least 3 finite vertices, positive area, and no two non-adjacent edges crossing.
    pub fn is_valid(&self) -> bool {
        let n = self.points.len();
        if n < 3
            || self
                .points
                .iter()
                .any(|p| !(p[0].is_finite() && p[1].is_finite()))
            || self.area() < 1e-12
        {
            return false;
        }
        for i in 0..n {
            let (a, b) = (self.points[i], self.points[(i + 1) % n]);
            for j in (i + 2)..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                let (c, d) = (self.points[j], self.points[(j + 1) % n]);
                if segments_cross(a, b, c, d) {
                    return false;
                }
            }
        }
        true
    }

    /// Even–odd point-in-polygon test.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let n = self.points.len();
        let mut inside = false;
        let mut j = n.wrapping_sub(1);
        for i in 0..n {
            let (a, b) = (self.points[i], self.points[j]);
            if (a[1] > p[1]) != (b[1] > p[1])
                && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
            {
                inside = !inside;
            }
            j = i;
        }
        inside
    }

    /// 0 inside, else the distance to the boundary.
    pub fn distance_outside(&self, p: [f64; 2]) -> f64 {
        if self.contains(p) {
            return 0.0;
        }
        self.boundary_distance(p)
    }

    /// Distance to the boundary.
    pub fn boundary_distance(&self, p: [f64; 2]) -> f64 {
        let n = self.points.len();
        (0..n)
            .map(|i| point_segment_distance(p, self.points[i], self.points[(i + 1) % n]))
            .fold(f64::INFINITY, f64::min)
    }

    /// Ear-clipping triangulation of a simple polygon; triangles are counter-clockwise
    /// (indices into `points`).
    pub fn triangulate(&self) -> Vec<[u32; 3]> {
        let n = self.points.len();
        if n < 3 {
            return Vec::new();
        }
        let ccw = self.signed_area() >= 0.0;
        let mut idx: Vec<usize> = if ccw {
            (0..n).collect()
        } else {
            (0..n).rev().collect()
        };
        let mut out = Vec::with_capacity(n - 2);
        let mut guard = 0;
        while idx.len() > 3 && guard < 10 * n * n {
            guard += 1;
            let m = idx.len();
            let mut clipped = false;
            for k in 0..m {
                let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
                let (a, b, c) = (self.points[ia], self.points[ib], self.points[ic]);
                if cross(a, b, c) <= 1e-15 {
                    continue;
                }
                let blocked = idx.iter().any(|&j| {
                    if j == ia || j == ib || j == ic {
                        return false;
                    }
                    let p = self.points[j];
                    cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
                });
                if !blocked {
                    out.push([ia as u32, ib as u32, ic as u32]);
                    idx.remove(k);
                    clipped = true;
                    break;
                }
            }
            if !clipped {
                // Degenerate remainder (collinear runs): fan it so nothing is lost.
                break;
            }
        }
        if idx.len() >= 3 {
            for k in 1..idx.len() - 1 {
                let t = [idx[0], idx[k], idx[k + 1]];
                let (a, b, c) = (self.points[t[0]], self.points[t[1]], self.points[t[2]]);
                if cross(a, b, c).abs() > 1e-15 {
                    out.push(t.map(|i| i as u32));
                }
            }
        }
        out
    }

    /// Douglas–Peucker simplification of the closed ring with tolerance `eps`.
    pub fn simplify(&self, eps: f64) -> Polygon2 {
        let n = self.points.len();
        if n <= 4 {
            return self.clone();
        }
        // Split the ring at the two farthest-apart vertices, simplify both chains.
        let first = 0;
        let far = (0..n)
            .max_by(|&a, &b| {
                let d = |i: usize| {
                    (self.points[i][0] - self.points[first][0]).powi(2)
                        + (self.points[i][1] - self.points[first][1]).powi(2)
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap_or(n / 2);
        let chain_a: Vec<[f64; 2]> = self.points[first..=far].to_vec();
        let mut chain_b: Vec<[f64; 2]> = self.points[far..].to_vec();
        chain_b.push(self.points[first]);
        let mut out = dp(&chain_a, eps);
        out.pop();
        let mut b = dp(&chain_b, eps);
        b.pop();
        out.extend(b);
        let p = Polygon2::new(out);
        if p.is_valid() { p } else { self.clone() }
    }
}

fn dp(chain: &[[f64; 2]], eps: f64) -> Vec<[f64; 2]> {
    if chain.len() < 3 {
        return chain.to_vec();
    }
    let (a, b) = (chain[0], chain[chain.len() - 1]);
    let (mut best, mut best_d) = (0, -1.0);
    for (i, p) in chain.iter().enumerate().take(chain.len() - 1).skip(1) {
        let d = point_segment_distance(*p, a, b);
        if d > best_d {
            best = i;
            best_d = d;
        }
    }
    if best_d <= eps {
        return vec![a, b];
    }
    let mut left = dp(&chain[..=best], eps);
    left.pop();
    left.extend(dp(&chain[best..], eps));
    left
}

/// A binary raster on a regular grid in a 2D frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Raster {
    /// Position of cell (0, 0)'s lower-left corner.
    pub origin: [f64; 2],
    pub cell: f64,
    pub width: usize,
    pub height: usize,
    pub filled: Vec<bool>,
}

impl Raster {
    /// An empty raster covering `[lo, hi]` with a margin of two cells.
    pub fn covering(lo: [f64; 2], hi: [f64; 2], cell: f64) -> Self {
        let origin = [lo[0] - 2.0 * cell, lo[1] - 2.0 * cell];
        let width = (((hi[0] - lo[0]) / cell).ceil() as usize + 5).max(1);
        let height = (((hi[1] - lo[1]) / cell).ceil() as usize + 5).max(1);
        Self {
            origin,
            cell,
            width,
            height,
            filled: vec![false; width * height],
        }
    }

    fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let x = ((p[0] - self.origin[0]) / self.cell).floor();
        let y = ((p[1] - self.origin[1]) / self.cell).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height)
            .then_some((x as usize, y as usize))
    }

    /// Marks the cell under `p`.
    pub fn mark(&mut self, p: [f64; 2]) {
        if let Some((x, y)) = self.cell_of(p) {
            self.filled[y * self.width + x] = true;
        }
    }

    /// Marks every cell whose centre lies inside `poly`.
    pub fn fill_polygon(&mut self, poly: &Polygon2) {
        for y in 0..self.height {
            for x in 0..self.width {
                let c = [
                    self.origin[0] + (x as f64 + 0.5) * self.cell,
                    self.origin[1] + (y as f64 + 0.5) * self.cell,
                ];
                if poly.contains(c) {
                    self.filled[y * self.width + x] = true;
                }
            }
        }
    }

    fn get(&self, x: isize, y: isize) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.filled[y as usize * self.width + x as usize]
    }

    /// Morphological dilation (`r` cells, square) then erosion: closes gaps and pits.
    pub fn close(&mut self, r: usize) {
        let r = r as isize;
        let dilate = |src: &Raster, on: bool| -> Vec<bool> {
            let mut out = vec![!on; src.filled.len()];
            for y in 0..src.height as isize {
                for x in 0..src.width as isize {
                    let mut hit = false;
                    'n: for dy in -r..=r {
                        for dx in -r..=r {
                            if src.get(x + dx, y + dy) == on {
                                hit = true;
                                break 'n;
                            }
                        }
                    }
                    out[y as usize * src.width + x as usize] = if hit { on } else { !on };
                }
            }
            out
        };
        self.filled = dilate(self, true);
        self.filled = dilate(self, false);
    }

    /// Keeps only the largest 4-connected component; returns its cell count.
    pub fn keep_largest_component(&mut self) -> usize {
        let mut label = vec![usize::MAX; self.filled.len()];
        let mut best = (0usize, 0usize);
        let mut next = 0usize;
        for start in 0..self.filled.len() {
            if !self.filled[start] || label[start] != usize::MAX {
                continue;
            }
            let mut stack = vec![start];
            label[start] = next;
            let mut count = 0;
            while let Some(i) = stack.pop() {
                count += 1;
                let (x, y) = ((i % self.width) as isize, (i / self.width) as isize);
                for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                    if self.get(x + dx, y + dy) {
                        let j = (y + dy) as usize * self.width + (x + dx) as usize;
                        if label[j] == usize::MAX {
                            label[j] = next;
                            stack.push(j);
                        }
                    }
                }
            }
            if count > best.1 {
                best = (next, count);
            }
            next += 1;
        }
        for (f, l) in self.filled.iter_mut().zip(&label) {
            *f = *f && *l == best.0;
        }
        best.1
    }

    /// The outer boundary of the filled cells (the largest counter-clockwise loop), as a
    /// staircase polygon along cell edges, in the raster's 2D frame.
    pub fn outer_boundary(&self) -> Option<Polygon2> {
        // Directed boundary edges with the filled cell on the left, keyed by start corner.
        let mut next: HashMap<(isize, isize), Vec<(isize, isize)>> = HashMap::new();
        for y in 0..self.height as isize {
            for x in 0..self.width as isize {
                if !self.get(x, y) {
                    continue;
                }
                if !self.get(x, y - 1) {
                    next.entry((x, y)).or_default().push((x + 1, y));
                }
                if !self.get(x + 1, y) {
                    next.entry((x + 1, y)).or_default().push((x + 1, y + 1));
                }
                if !self.get(x, y + 1) {
                    next.entry((x + 1, y + 1)).or_default().push((x, y + 1));
                }
                if !self.get(x - 1, y) {
                    next.entry((x, y + 1)).or_default().push((x, y));
                }
            }
        }
        let mut best: Option<Polygon2> = None;
        let mut starts: Vec<(isize, isize)> = next.keys().copied().collect();
        starts.sort();
        for s in starts {
            while next.get(&s).is_some_and(|v| !v.is_empty()) {
                let mut ring = vec![s];
                let mut cur = s;
                let mut prev_dir = (0isize, 0isize);
                while let Some(outs) = next.get_mut(&cur) {
                    if outs.is_empty() {
                        break;
                    }
                    // At a pinch (two ways out) turn left first, keeping loops simple.
                    let k = if outs.len() > 1 {
                        outs.iter()
                            .position(|o| {
                                let d = (o.0 - cur.0, o.1 - cur.1);
                                prev_dir.0 * d.1 - prev_dir.1 * d.0 > 0
                            })
                            .unwrap_or(0)
                    } else {
                        0
                    };
                    let nxt = outs.swap_remove(k);
                    prev_dir = (nxt.0 - cur.0, nxt.1 - cur.1);
                    cur = nxt;
                    if cur == s {
                        break;
                    }
                    ring.push(cur);
                }
                let poly = Polygon2::new(
                    ring.iter()
                        .map(|(x, y)| {
                            [
                                self.origin[0] + *x as f64 * self.cell,
                                self.origin[1] + *y as f64 * self.cell,
                            ]
                        })
                        .collect(),
                );
                let a = poly.signed_area();
                if a > 0.0 && best.as_ref().is_none_or(|b| a > b.signed_area()) {
                    best = Some(poly);
                }
            }
        }
        best.map(|p| remove_collinear(&p))
    }
}

fn remove_collinear(p: &Polygon2) -> Polygon2 {
    let n = p.points.len();
    let pts: Vec<[f64; 2]> = (0..n)
        .filter(|&i| {
            let (a, b, c) = (
                p.points[(i + n - 1) % n],
                p.points[i],
                p.points[(i + 1) % n],
            );
            cross(a, b, c).abs() > 1e-12
        })
        .map(|i| p.points[i])
        .collect();
    Polygon2::new(pts)
}

/// Outline of a 2D point set: rasterised at `cell`, closed by `close_cells`, the largest
/// component's outer boundary, simplified by `simplify` (concave where the data is; holes
/// dropped).
pub fn outline_of_points(
    points: &[[f64; 2]],
    cell: f64,
    close_cells: usize,
    simplify: f64,
) -> Option<Polygon2> {
    outline_of_disks(points, &[], cell, close_cells, simplify)
}

/// As [`outline_of_points`], each point splatted as a disk of its own radius (`radii`
/// empty: one cell), so sparse regions (ground seen at a grazing angle far away) stay
/// connected while dense ones keep their detail. The raster is at most 1500 cells wide.
pub fn outline_of_disks(
    points: &[[f64; 2]],
    radii: &[f64],
    cell: f64,
    close_cells: usize,
    simplify: f64,
) -> Option<Polygon2> {
    if points.len() < 3 {
        return None;
    }
    let (lo, hi) = points.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    let cell = cell.max((hi[0] - lo[0]).max(hi[1] - lo[1]) / 1500.0);
    let mut r = Raster::covering(lo, hi, cell);
    for (i, p) in points.iter().enumerate() {
        let rad = radii.get(i).copied().unwrap_or(0.0);
        if rad <= cell {
            r.mark(*p);
            continue;
        }
        let k = (rad / cell).ceil() as i64;
        for dy in -k..=k {
            for dx in -k..=k {
                let (ox, oy) = (dx as f64 * cell, dy as f64 * cell);
                if ox * ox + oy * oy <= rad * rad {
                    r.mark([p[0] + ox, p[1] + oy]);
                }
            }
        }
    }
    r.close(close_cells);
    r.keep_largest_component();
    let p = r.outer_boundary()?.simplify(simplify);
    p.is_valid().then_some(p)
}

/// Union of two overlapping polygons (raster at 1/400 of their extent, outer boundary);
/// `None` when they do not touch.
pub fn union(a: &Polygon2, b: &Polygon2) -> Option<Polygon2> {
    let all: Vec<[f64; 2]> = a.points.iter().chain(&b.points).copied().collect();
    let (lo, hi) = all.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    let cell = ((hi[0] - lo[0]).max(hi[1] - lo[1]) / 400.0).max(1e-9);
    let mut r = Raster::covering(lo, hi, cell);
    r.fill_polygon(a);
    r.fill_polygon(b);
    let total = r.filled.iter().filter(|f| **f).count();
    if r.keep_largest_component() < total {
        return None;
    }
    let p = r.outer_boundary()?.simplify(cell * 0.75);
    p.is_valid().then_some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn l_shape() -> Polygon2 {
        Polygon2::new(vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ])
    }

    #[test]
    fn area_validity_containment() {
        let p = l_shape();
        assert!((p.signed_area() - 3.0).abs() < 1e-12);
        assert!(p.is_valid());
        assert!(p.contains([0.5, 1.5]) && !p.contains([1.5, 1.5]));
        assert!((p.distance_outside([1.5, 1.5]) - 0.5).abs() < 1e-12);
        let bow = Polygon2::new(vec![[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]);
        assert!(!bow.is_valid());
    }

    #[test]
    fn triangulation_covers_the_area() {
        for p in [
            l_shape(),
            Polygon2::new(l_shape().points.into_iter().rev().collect()),
        ] {
            let t = p.triangulate();
            assert_eq!(t.len(), p.points.len() - 2);
            let area: f64 = t
                .iter()
                .map(|f| {
                    cross(
                        p.points[f[0] as usize],
                        p.points[f[1] as usize],
                        p.points[f[2] as usize],
                    ) / 2.0
                })
                .sum();
            assert!((area - 3.0).abs() < 1e-12, "{area}");
        }
    }

    #[test]
    fn outline_of_concave_points_is_concave() {
        // Dense samples of the L shape.
        let l = l_shape();
        let mut pts = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                let p = [i as f64 * 0.01 + 0.005, j as f64 * 0.01 + 0.005];
                if l.contains(p) {
                    pts.push(p);
                }
            }
        }
        let o = outline_of_points(&pts, 0.05, 1, 0.05).unwrap();
        assert!((o.area() - 3.0).abs() < 0.15, "area {}", o.area());
        assert!(!o.contains([1.5, 1.5]), "the notch must stay out");
        assert!(o.points.len() <= 10, "{} vertices", o.points.len());
    }

    #[test]
    fn union_of_overlapping_squares() {
        let a = Polygon2::new(vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]);
        let b = Polygon2::new(vec![[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]]);
        let u = union(&a, &b).unwrap();
        assert!((u.area() - 7.0).abs() < 0.05, "{}", u.area());
        let far = Polygon2::new(vec![[5.0, 5.0], [6.0, 5.0], [6.0, 6.0]]);
        assert!(union(&a, &far).is_none());
    }
}
