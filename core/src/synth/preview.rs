//! Contact sheets: a clip's RGB frames, depth and person mask side by side, for looking at.

use crate::bundle::Clip;
use image::{Rgb, RgbImage, imageops};

/// A perceptually ordered colour map (dark blue → green → yellow) for depth, `t` in 0..1.
fn colormap(t: f32) -> [u8; 3] {
    let stops: [[f32; 3]; 5] = [
        [0.27, 0.00, 0.33],
        [0.23, 0.32, 0.55],
        [0.13, 0.57, 0.55],
        [0.37, 0.79, 0.38],
        [0.99, 0.91, 0.14],
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f32;
    let c: Vec<u8> = (0..3)
        .map(|k| ((stops[i][k] + (stops[i + 1][k] - stops[i][k]) * f) * 255.0) as u8)
        .collect();
    [c[0], c[1], c[2]]
}

/// A sheet of `rows` frames evenly spread over the clip: RGB (when given), depth
/// (colour-mapped, invalid black) and the person mask over a dimmed depth, each scaled to
/// the depth resolution.
pub fn contact_sheet(clip: &Clip, rgb: &[Vec<u8>], rows: usize) -> RgbImage {
    let [dw, dh] = clip.meta.depth_size;
    let [iw, ih] = clip.meta.image_size;
    let n = clip.meta.frames;
    let cols = if rgb.is_empty() { 2 } else { 3 };
    let gap = 4u32;
    let (dw32, dh32) = (dw as u32, dh as u32);
    let mut sheet = RgbImage::from_pixel(
        cols * dw32 + (cols + 1) * gap,
        rows as u32 * dh32 + (rows as u32 + 1) * gap,
        Rgb([24, 24, 28]),
    );
    let valid: Vec<f32> = clip
        .scene
        .depth
        .iter()
        .copied()
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    let (lo, hi) = valid
        .iter()
        .fold((f32::INFINITY, 0f32), |(a, b), &d| (a.min(d), b.max(d)));
    let hi = hi.min(lo * 6.0).max(lo + 1e-6);
    for r in 0..rows {
        let f = if rows > 1 {
            r * (n - 1) / (rows - 1)
        } else {
            0
        };
        let y0 = gap + r as u32 * (dh32 + gap);
        let mut col = 0u32;
        let mut place = |img: &RgbImage, sheet: &mut RgbImage| {
            let x0 = gap + col * (dw32 + gap);
            imageops::overlay(sheet, img, i64::from(x0), i64::from(y0));
            col += 1;
        };
        if !rgb.is_empty()
            && let Some(frame) = RgbImage::from_raw(iw as u32, ih as u32, rgb[f].clone())
        {
            let small = imageops::resize(&frame, dw32, dh32, imageops::FilterType::Triangle);
            place(&small, &mut sheet);
        }
        let depth = &clip.scene.depth[f * dw * dh..(f + 1) * dw * dh];
        let mask = &clip.masks.person[f * dw * dh..(f + 1) * dw * dh];
        let mut dimg = RgbImage::new(dw32, dh32);
        let mut mimg = RgbImage::new(dw32, dh32);
        for (i, (&d, &m)) in depth.iter().zip(mask).enumerate() {
            let (x, y) = ((i % dw) as u32, (i / dw) as u32);
            let c = if d.is_finite() && d > 0.0 {
                colormap((d - lo) / (hi - lo))
            } else {
                [0, 0, 0]
            };
            dimg.put_pixel(x, y, Rgb(c));
            let g = c.map(|v| v / 3);
            mimg.put_pixel(x, y, Rgb(if m == 1 { [255, 90, 60] } else { g }));
        }
        place(&dimg, &mut sheet);
        place(&mimg, &mut sheet);
    }
    sheet
}
