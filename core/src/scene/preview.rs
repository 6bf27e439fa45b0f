//! Pictures of the fitted terrain: polygons projected into a camera frame over its image,
//! and a top-down map of the primitives, coloured by kind.

use super::fit::ExportFrame;
use super::primitives::{PrimitiveSet, SurfaceKind};
use image::{Rgb, RgbImage};
use nalgebra::{Matrix3, Matrix4, Point3, Vector3};

fn colour(kind: SurfaceKind, i: usize) -> [u8; 3] {
    let walls = [
        [230, 120, 60],
        [200, 80, 160],
        [240, 200, 60],
        [120, 90, 220],
        [230, 90, 90],
    ];
    match kind {
        SurfaceKind::Ground => [70, 170, 90],
        SurfaceKind::Top => [60, 140, 230],
        SurfaceKind::Wall => walls[i % walls.len()],
        SurfaceKind::Other => [160, 160, 160],
    }
}

fn contains(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

fn fill(img: &mut RgbImage, poly: &[[f64; 2]], c: [u8; 3], alpha: f32, keep: Option<&[u8]>) {
    if poly.len() < 3 {
        return;
    }
    let (w, h) = (img.width() as f64, img.height() as f64);
    let (lo, hi) = poly.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    let (x0, y0) = (lo[0].max(0.0) as u32, lo[1].max(0.0) as u32);
    let (x1, y1) = (
        hi[0].min(w - 1.0).max(0.0) as u32,
        hi[1].min(h - 1.0).max(0.0) as u32,
    );
    for y in y0..=y1 {
        for x in x0..=x1 {
            let kept = keep.is_some_and(|m| {
                m.get((y * img.width() + x) as usize)
                    .is_some_and(|v| *v != 0)
            });
            if !kept && contains(poly, [x as f64 + 0.5, y as f64 + 0.5]) {
                let px = img.get_pixel_mut(x, y);
                for (v, c) in px.0.iter_mut().zip(c) {
                    *v = (f32::from(*v) * (1.0 - alpha) + f32::from(c) * alpha) as u8;
                }
            }
        }
    }
}

fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: [u8; 3]) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).clamp(1, 20_000);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
            let (xx, yy) = (x as i64 + dx, y as i64 + dy);
            if xx >= 0 && yy >= 0 && (xx as u32) < img.width() && (yy as u32) < img.height() {
                img.put_pixel(xx as u32, yy as u32, Rgb(c));
            }
        }
    }
}

/// Clips a camera-frame polygon to z ≥ `near` (Sutherland–Hodgman).
fn clip_near(poly: &[Vector3<f64>], near: f64) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let (ia, ib) = (a.z >= near, b.z >= near);
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (near - a.z) / (b.z - a.z);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// Draws the polygons (world coordinates of `set`) into `image` as seen by a camera with
/// `world_from_camera` and intrinsics `k` (at the image's resolution), leaving the pixels
/// where `keep` is non-zero (e.g. the person mask, at the image's resolution) untouched.
pub fn overlay_on_frame(
    image: &mut RgbImage,
    set: &PrimitiveSet,
    world_from_camera: &Matrix4<f64>,
    k: &Matrix3<f64>,
    keep: Option<&[u8]>,
) {
    let Some(cam_from_world) = world_from_camera.try_inverse() else {
        return;
    };
    let mut wall = 0;
    // Draw far polygons first.
    let mut order: Vec<(f64, usize)> = set
        .polygons
        .iter()
        .enumerate()
        .map(|(i, p)| ((cam_from_world * p.centroid().to_homogeneous()).z, i))
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (_, i) in order {
        let p = &set.polygons[i];
        let cam: Vec<Vector3<f64>> = p
            .world_outline()
            .iter()
            .map(|q| (cam_from_world * q.to_homogeneous()).xyz())
            .collect();
        let clipped = clip_near(&cam, 0.05);
        let px: Vec<[f64; 2]> = clipped
            .iter()
            .map(|c| {
                [
                    k[(0, 0)] * c.x / c.z + k[(0, 2)],
                    k[(1, 1)] * c.y / c.z + k[(1, 2)],
                ]
            })
            .collect();
        if p.kind == SurfaceKind::Wall {
            wall += 1;
        }
        let c = colour(p.kind, wall);
        fill(image, &px, c, 0.45, keep);
        for e in 0..px.len() {
            line(image, px[e], px[(e + 1) % px.len()], c);
        }
    }
}

/// A top-down map (export frame x right, y up) of the primitives, `size` pixels square,
/// with a 1 m grid.
pub fn top_down(set: &PrimitiveSet, frame: &ExportFrame, size: u32) -> RgbImage {
    let export = frame.primitives(set);
    let mut img = RgbImage::from_pixel(size, size, Rgb([250, 250, 248]));
    // Frame what is not ground (boxes, walls) and the origin, 2 m around; all when
    // there is only ground.
    let mut pts: Vec<Point3<f64>> = export
        .polygons
        .iter()
        .filter(|p| p.kind != SurfaceKind::Ground)
        .flat_map(|p| p.world_outline())
        .collect();
    if pts.is_empty() {
        pts = export
            .polygons
            .iter()
            .flat_map(|p| p.world_outline())
            .collect();
    } else {
        pts.push(Point3::origin());
        let (lo, hi) = pts.iter().fold(
            (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
        );
        pts = vec![
            Point3::from(lo - Vector3::repeat(2.0)),
            Point3::from(hi + Vector3::repeat(2.0)),
        ];
    }
    if pts.is_empty() {
        return img;
    }
    let (lo, hi) = pts.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p.x), lo[1].min(p.y)],
                [hi[0].max(p.x), hi[1].max(p.y)],
            )
        },
    );
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6) * 1.1;
    let scale = f64::from(size) / span;
    let cx = 0.5 * (lo[0] + hi[0]);
    let cy = 0.5 * (lo[1] + hi[1]);
    let to_px = |x: f64, y: f64| {
        [
            f64::from(size) / 2.0 + (x - cx) * scale,
            f64::from(size) / 2.0 - (y - cy) * scale,
        ]
    };
    // 1 m grid.
    let (g0, g1) = ((cx - span).floor() as i64, (cx + span).ceil() as i64);
    for g in g0..=g1 {
        let a = to_px(g as f64, cy - span);
        let b = to_px(g as f64, cy + span);
        line(&mut img, a, b, [225, 225, 225]);
    }
    let (g0, g1) = ((cy - span).floor() as i64, (cy + span).ceil() as i64);
    for g in g0..=g1 {
        let a = to_px(cx - span, g as f64);
        let b = to_px(cx + span, g as f64);
        line(&mut img, a, b, [225, 225, 225]);
    }
    // Ground first, then by height.
    let mut order: Vec<usize> = (0..export.polygons.len()).collect();
    order.sort_by(|&a, &b| {
        let key = |i: usize| {
            let p = &export.polygons[i];
            (
                p.kind != SurfaceKind::Ground,
                (p.centroid().z * 1000.0) as i64,
            )
        };
        key(a).cmp(&key(b))
    });
    let mut wall = 0;
    for i in order {
        let p = &export.polygons[i];
        let px: Vec<[f64; 2]> = p.world_outline().iter().map(|q| to_px(q.x, q.y)).collect();
        if p.kind == SurfaceKind::Wall {
            wall += 1;
        }
        let c = colour(p.kind, wall);
        fill(
            &mut img,
            &px,
            c,
            if p.kind == SurfaceKind::Wall {
                0.8
            } else {
                0.5
            },
            None,
        );
        for e in 0..px.len() {
            line(&mut img, px[e], px[(e + 1) % px.len()], c);
        }
    }
    // Origin and x axis.
    let o = to_px(0.0, 0.0);
    let x = to_px(1.0, 0.0);
    line(&mut img, o, x, [200, 30, 30]);
    img
}

/// Side by side: the overlay and the top-down map, at the overlay's height.
pub fn side_by_side(left: &RgbImage, right: &RgbImage) -> RgbImage {
    let h = left.height().max(right.height());
    let mut out = RgbImage::from_pixel(left.width() + right.width() + 8, h, Rgb([24, 24, 28]));
    image::imageops::overlay(&mut out, left, 0, 0);
    image::imageops::overlay(&mut out, right, i64::from(left.width()) + 8, 0);
    out
}
