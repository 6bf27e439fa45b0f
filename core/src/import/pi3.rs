//! π³ outputs as its own code returns them (`pi3/models/pi3.py` `Pi3.forward`): `local_points`
//! (camera-frame points, depth = `local_points[..., 2]`), `camera_poses` (camera-to-world,
//! OpenCV axes), `conf` (raw logits) and `points` (world), each with or without the batch
//! dimension of 1, saved with `np.savez`. π³ predicts no intrinsics: they are recovered from
//! the rays, per frame, by least squares `u = f_x · x/z + c_x`, `v = f_y · y/z + c_y` over the
//! pixel grid (the fit `recover_intrinsic_from_rays_d` of π³'s own utilities makes), and the
//! clip takes their median.
//!
//! π³ resizes every frame to the first frame's target size (`load_images_as_tensor`: about
//! 255 000 pixels, each side a multiple of 14, no crop), so an original-image pixel `u` is
//! the π³ pixel `(u + 0.5) · W_π³ / W − 0.5`; [`pi3_input_size`] is that size.

use std::path::Path;

use super::ImportError;
use crate::npz::{ArrayData, NpzReader};

/// π³'s arrays for a clip, at the model's resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Pi3Output {
    /// Frames `N`.
    pub frames: usize,
    /// `[W, H]` of the model's output.
    pub size: [usize; 2],
    /// Depth along camera z, [N,H,W]; non-positive or non-finite = invalid.
    pub depth: Vec<f32>,
    /// Raw confidence logits [N,H,W], when the file has `conf`.
    pub conf: Option<Vec<f32>>,
    /// Camera-to-world per frame.
    pub cam_to_world: Vec<[[f64; 4]; 4]>,
    /// K at the model's resolution (median over frames of the per-frame ray fits).
    pub intrinsics: [[f64; 3]; 3],
    /// Per frame (f_x, f_y, c_x, c_y) of the ray fit.
    pub per_frame: Vec<[f64; 4]>,
}

/// The size π³'s `load_images_as_tensor` resizes a `W×H` image to (PIXEL_LIMIT 255 000,
/// sides multiples of 14).
pub fn pi3_input_size(w: usize, h: usize) -> [usize; 2] {
    const LIMIT: f64 = 255_000.0;
    let (wf, hf) = (w as f64, h as f64);
    let scale = if w * h > 0 {
        (LIMIT / (wf * hf)).sqrt()
    } else {
        1.0
    };
    let (tw, th) = (wf * scale, hf * scale);
    let (mut k, mut m) = ((tw / 14.0).round() as i64, (th / 14.0).round() as i64);
    while ((k * 14) * (m * 14)) as f64 > LIMIT {
        if k as f64 / m as f64 > tw / th {
            k -= 1;
        } else {
            m -= 1;
        }
    }
    [k.max(1) as usize * 14, m.max(1) as usize * 14]
}

/// Strips a leading batch dimension of 1 when the rank is one more than `rank`.
fn unbatched(shape: &[usize], rank: usize) -> Option<Vec<usize>> {
    match shape.len() {
        r if r == rank => Some(shape.to_vec()),
        r if r == rank + 1 && shape[0] == 1 => Some(shape[1..].to_vec()),
        _ => None,
    }
}

/// A float array's values as f32 (float64 narrowed); another dtype is an error naming `key`.
fn floats32(path: &Path, key: &str, data: ArrayData) -> Result<Vec<f32>, ImportError> {
    match data {
        ArrayData::F32(v) => Ok(v),
        ArrayData::F64(v) => Ok(v.into_iter().map(|x| x as f32).collect()),
        _ => Err(not_float(path, key)),
    }
}

/// A float array's values as f64 (float32 widened exactly).
fn floats64(path: &Path, key: &str, data: ArrayData) -> Result<Vec<f64>, ImportError> {
    match data {
        ArrayData::F32(v) => Ok(v.into_iter().map(f64::from).collect()),
        ArrayData::F64(v) => Ok(v),
        _ => Err(not_float(path, key)),
    }
}

fn not_float(path: &Path, key: &str) -> ImportError {
    ImportError::Invalid {
        path: path.to_path_buf(),
        message: format!("key \"{key}\": expected float32 or float64"),
    }
}

fn shape_error(path: &Path, key: &str, expected: &str, found: &[usize]) -> ImportError {
    ImportError::Invalid {
        path: path.to_path_buf(),
        message: format!(
            "key \"{key}\": expected shape {expected} (or with a leading batch dimension of 1), \
             found {found:?}"
        ),
    }
}

/// Reads a π³ output npz.
pub fn read_pi3(path: &Path) -> Result<Pi3Output, ImportError> {
    let mut r = NpzReader::open(path)?;
    let lp = r.read("local_points")?;
    let lp_shape = unbatched(&lp.shape, 4)
        .filter(|s| s[3] == 3)
        .ok_or_else(|| shape_error(path, "local_points", "(N, H, W, 3)", &lp.shape))?;
    let (n, h, w) = (lp_shape[0], lp_shape[1], lp_shape[2]);
    let local = floats32(path, "local_points", lp.data)?;
    if n == 0 || h < 2 || w < 2 {
        return Err(shape_error(
            path,
            "local_points",
            "(N ≥ 1, H ≥ 2, W ≥ 2, 3)",
            &lp.shape,
        ));
    }
    let poses = r.read("camera_poses")?;
    if unbatched(&poses.shape, 3).is_none_or(|s| s != [n, 4, 4]) {
        return Err(shape_error(
            path,
            "camera_poses",
            &format!("({n}, 4, 4)"),
            &poses.shape,
        ));
    }
    let poses = floats64(path, "camera_poses", poses.data)?;
    let cam_to_world: Vec<[[f64; 4]; 4]> = poses
        .chunks_exact(16)
        .map(|m| std::array::from_fn(|i| std::array::from_fn(|j| m[i * 4 + j])))
        .collect();
    if let Some((t, _)) = cam_to_world
        .iter()
        .enumerate()
        .find(|(_, m)| m.iter().flatten().any(|x| !x.is_finite()))
    {
        return Err(ImportError::Invalid {
            path: path.to_path_buf(),
            message: format!("key \"camera_poses\": frame {t} has a NaN or an infinity"),
        });
    }
    let conf = if r.contains("conf") {
        let c = r.read("conf")?;
        let ok = unbatched(&c.shape, 4).is_some_and(|s| s == [n, h, w, 1])
            || unbatched(&c.shape, 3).is_some_and(|s| s == [n, h, w]);
        if !ok {
            return Err(shape_error(
                path,
                "conf",
                &format!("({n}, {h}, {w}, 1)"),
                &c.shape,
            ));
        }
        Some(floats32(path, "conf", c.data)?)
    } else {
        None
    };
    let depth: Vec<f32> = local.chunks_exact(3).map(|p| p[2]).collect();
    let per_frame: Vec<[f64; 4]> = (0..n)
        .map(|t| fit_intrinsics(&local[t * h * w * 3..(t + 1) * h * w * 3], w, h))
        .collect();
    if let Some(t) = per_frame
        .iter()
        .position(|k| k.iter().any(|x| !x.is_finite()))
    {
        return Err(ImportError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "key \"local_points\": frame {t} has too few valid points to recover the \
                 intrinsics from its rays"
            ),
        });
    }
    if let Some((t, k)) = per_frame
        .iter()
        .enumerate()
        .find(|(_, k)| !(k[0] > 0.0 && k[1] > 0.0))
    {
        return Err(ImportError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "key \"local_points\": frame {t}'s rays fit no pinhole camera (f_x = {:.3}, f_y = \
                 {:.3} px): expected π³'s camera-frame points (x right, y down, z forward)",
                k[0], k[1]
            ),
        });
    }
    let median = |i: usize| {
        let mut v: Vec<f64> = per_frame.iter().map(|k| k[i]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (fx, fy, cx, cy) = (median(0), median(1), median(2), median(3));
    Ok(Pi3Output {
        frames: n,
        size: [w, h],
        depth,
        conf,
        cam_to_world,
        intrinsics: [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
        per_frame,
    })
}

/// (f_x, f_y, c_x, c_y) of one frame's camera-frame points [H,W,3] by 1D least squares per
/// axis (pixel centres at integer coordinates).
pub fn fit_intrinsics(points: &[f32], w: usize, h: usize) -> [f64; 4] {
    // Sums for u = f·x + c: n, Σx, Σu, Σx², Σxu; likewise for v.
    let mut su = [0.0f64; 5];
    let mut sv = [0.0f64; 5];
    for v in 0..h {
        for u in 0..w {
            let p = &points[(v * w + u) * 3..(v * w + u) * 3 + 3];
            let z = f64::from(p[2]);
            if !(z.is_finite() && z > 1e-9 && p[0].is_finite() && p[1].is_finite()) {
                continue;
            }
            let (x, y) = (f64::from(p[0]) / z, f64::from(p[1]) / z);
            for (s, a, b) in [(&mut su, x, u as f64), (&mut sv, y, v as f64)] {
                s[0] += 1.0;
                s[1] += a;
                s[2] += b;
                s[3] += a * a;
                s[4] += a * b;
            }
        }
    }
    let solve = |s: [f64; 5]| {
        let var = s[0] * s[3] - s[1] * s[1];
        if s[0] < 3.0 || var <= 0.0 {
            return (f64::NAN, f64::NAN);
        }
        let f = (s[0] * s[4] - s[1] * s[2]) / var;
        let c = (s[2] - f * s[1]) / s[0];
        (f, c)
    };
    let (fx, cx) = solve(su);
    let (fy, cy) = solve(sv);
    [fx, fy, cx, cy]
}
