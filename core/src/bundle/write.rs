//! Writing a clip bundle. The clip is validated first with the reader's own checks
//! ([`validate_clip`]), so a written bundle always reads back.
//!
//! Compression: masks (0/1 bytes), faces, vertex parts and cam_to_world are deflated;
//! the big float arrays (depth, conf, vertices, joints) are stored. Float data from π³ and
//! SAM-3D-Body compresses poorly (their low mantissa bits are noise) while deflate costs far
//! more time than the bytes it saves. Measured (`bundle_write_speed`, dev profile, T = 300,
//! 320×240 depth + conf, V = 8000): all stored, write 1.05 s / read 1.2 s, 214 MB; floats at
//! deflate level 1, write 1.8 s / read 2.0 s, 189 MB (−12 %). Masks deflate 23 MB → 0.5 MB.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::read::find_frames;
use super::validate::{CLIP_TOML, GROUND_TRUTH, HUMAN, MASKS, SCENE};
use super::{BundleError, Clip, FRAME_EXTENSIONS, validate_clip};
use crate::npz::{Compression, NpzError, NpzWriter};

/// Compression for float arrays (see the module doc).
const FLOATS: Compression = Compression::Stored;
/// Compression for labels, indices, masks: they shrink many times over, fast.
const LABELS: Compression = Compression::Deflate(1);

fn io_err(file: &str, op: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> BundleError {
    let file = file.to_string();
    let path = path.to_path_buf();
    move |source| BundleError::Io {
        file: file.into(),
        op,
        source,
        path: path.into(),
    }
}

/// Writes `clip` as a bundle in `dir` (created if needed; files of the bundle already there
/// are replaced, a stale `ground_truth.npz` is removed when the clip has none).
///
/// Frames: with `rgb_frames` (RGB8, row-major, `meta.image_size`, one per frame) they are
/// written as `frames_dir/000000.png` …, and `meta.frames_dir` must be set. Without them,
/// when `meta.frames_dir` is set, the clip's own frame files (`clip.frames`) are copied
/// there, or, when it has none, the frames must already be in place. `meta.video`, when
/// set, must already exist in `dir`.
pub fn write_bundle(
    dir: &Path,
    clip: &Clip,
    rgb_frames: Option<&[Vec<u8>]>,
) -> Result<(), BundleError> {
    validate_clip(clip, dir)?;
    let meta = &clip.meta;
    if let Some(frames) = rgb_frames {
        let Some(fd) = &meta.frames_dir else {
            return Err(BundleError::InvalidValue {
                file: CLIP_TOML.into(),
                key: "frames_dir".into(),
                frame: None,
                message: "RGB frames were given to write but frames_dir is not set".into(),
                path: dir.join(CLIP_TOML).into(),
            });
        };
        check_rgb(dir, fd, meta.image_size, meta.frames, frames)?;
    }
    if let Some(video) = &meta.video {
        let path = dir.join(video);
        if !path.is_file() {
            return Err(BundleError::MissingFile {
                file: video.clone().into(),
                path: path.into(),
            });
        }
    }
    std::fs::create_dir_all(dir).map_err(io_err("clip bundle folder", "create", dir))?;

    write_scene(dir, clip)?;
    write_masks(dir, clip)?;
    write_human(dir, clip)?;
    write_ground_truth(dir, clip)?;

    if let Some(fd) = &meta.frames_dir {
        let folder = dir.join(fd);
        std::fs::create_dir_all(&folder).map_err(io_err(&format!("{fd}/"), "create", &folder))?;
        if let Some(frames) = rgb_frames {
            write_pngs(&folder, fd, meta.image_size, frames)?;
        } else if let Some(files) = &clip.frames {
            copy_frames(&folder, fd, &files.paths)?;
        }
        // What the reader will check (every frame present, first frame's size).
        find_frames(dir, meta)?;
    }
    // Last: a bundle whose write failed part-way has no (new) clip.toml.
    write_toml(dir, clip)
}

fn check_rgb(
    dir: &Path,
    fd: &str,
    [w, h]: [usize; 2],
    t: usize,
    frames: &[Vec<u8>],
) -> Result<(), BundleError> {
    if frames.len() != t {
        return Err(BundleError::WrongShape {
            file: format!("{fd}/").into(),
            key: "frames".into(),
            expected: vec![t],
            found: vec![frames.len()],
            note: format!("one RGB frame per clip frame, T from clip.toml frames = {t}").into(),
            path: dir.join(fd).into(),
        });
    }
    let need = w * h * 3;
    if let Some(i) = frames.iter().position(|f| f.len() != need) {
        return Err(BundleError::BadFrame {
            file: format!("{fd}/{i:06}.png").into(),
            frame: i,
            message: format!(
                "RGB8 frame holds {} bytes, expected {w}×{h}×3 = {need} (clip.toml image_size)",
                frames[i].len()
            )
            .into(),
            path: dir.join(fd).join(format!("{i:06}.png")).into(),
        });
    }
    Ok(())
}

fn write_toml(dir: &Path, clip: &Clip) -> Result<(), BundleError> {
    let path = dir.join(CLIP_TOML);
    let text = toml::to_string(&clip.meta).map_err(|e| BundleError::InvalidValue {
        file: CLIP_TOML.into(),
        key: "(all)".into(),
        frame: None,
        message: format!("cannot serialize: {e}").into(),
        path: path.clone().into(),
    })?;
    let partial = dir.join("clip.toml.partial");
    std::fs::write(&partial, text).map_err(io_err(CLIP_TOML, "write", &path))?;
    std::fs::rename(&partial, &path).map_err(io_err(CLIP_TOML, "rename", &path))
}

/// Writes one npz: `body` adds the arrays.
fn write_npz(
    dir: &Path,
    file: &str,
    body: impl FnOnce(&mut NpzWriter) -> Result<(), NpzError>,
) -> Result<(), BundleError> {
    let map = |e| BundleError::from_npz(e, file, "");
    let mut w = NpzWriter::create(dir.join(file)).map_err(map)?;
    body(&mut w).map_err(map)?;
    w.finish().map_err(map)
}

fn write_scene(dir: &Path, clip: &Clip) -> Result<(), BundleError> {
    let m = &clip.meta;
    let s = &clip.scene;
    let thw = [m.frames, m.depth_h(), m.depth_w()];
    write_npz(dir, SCENE, |w| {
        w.write("depth", &thw, &s.depth, FLOATS)?;
        if let Some(conf) = &s.conf {
            w.write("conf", &thw, conf, FLOATS)?;
        }
        w.write(
            "cam_to_world",
            &[m.frames, 4, 4],
            s.world_from_camera.as_flattened().as_flattened(),
            LABELS,
        )?;
        w.write("intrinsics", &[3, 3], s.intrinsics.as_flattened(), FLOATS)
    })
}

fn write_masks(dir: &Path, clip: &Clip) -> Result<(), BundleError> {
    let m = &clip.meta;
    write_npz(dir, MASKS, |w| {
        w.write(
            "person",
            &[m.frames, m.depth_h(), m.depth_w()],
            &clip.masks.person,
            LABELS,
        )
    })
}

fn write_human(dir: &Path, clip: &Clip) -> Result<(), BundleError> {
    let m = &clip.meta;
    let hu = &clip.human;
    let (t, v) = (m.frames, hu.num_vertices);
    let faces = hu.faces.as_flattened();
    write_npz(dir, HUMAN, |w| {
        w.write("vertices", &[t, v, 3], &hu.vertices, FLOATS)?;
        let f = [hu.faces.len(), 3];
        if faces.iter().all(|&i| i <= i32::MAX as u32) {
            let as_i32: Vec<i32> = faces.iter().map(|&i| i as i32).collect();
            w.write("faces", &f, &as_i32, LABELS)?;
        } else {
            w.write("faces", &f, faces, LABELS)?;
        }
        w.write("joints", &[t, m.joint_names.len(), 3], &hu.joints, FLOATS)?;
        w.write(
            "keypoints_2d",
            &[t, m.keypoint_joints.len(), 3],
            &hu.keypoints_2d,
            FLOATS,
        )?;
        w.write("transl", &[t, 3], hu.transl.as_flattened(), FLOATS)?;
        if let Some(parts) = &hu.vertex_part {
            w.write("vertex_part", &[v], parts, LABELS)?;
        }
        for p in &hu.smplx_params {
            w.write(&p.name, &p.shape, &p.data, FLOATS)?;
        }
        Ok(())
    })
}

fn write_ground_truth(dir: &Path, clip: &Clip) -> Result<(), BundleError> {
    let path = dir.join(GROUND_TRUTH);
    let Some(gt) = &clip.ground_truth else {
        return match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(io_err(GROUND_TRUTH, "remove stale", &path)(e))
            }
            _ => Ok(()),
        };
    };
    let m = &clip.meta;
    write_npz(dir, GROUND_TRUTH, |w| {
        w.write(
            "joints_world",
            &[m.frames, m.joint_names.len(), 3],
            &gt.joints_world,
            FLOATS,
        )?;
        w.write(
            "scene_points",
            &[gt.scene_points.len(), 3],
            gt.scene_points.as_flattened(),
            FLOATS,
        )?;
        w.write_scalar("scale", gt.scale)?;
        w.write(
            "world_from_pi3",
            &[4, 4],
            gt.world_from_pi3.as_flattened(),
            FLOATS,
        )
    })
}

/// Removes `NNNNNN.<other ext>` so that the reader finds the file just written.
fn remove_siblings(folder: &Path, fd: &str, i: usize, keep: &str) -> Result<(), BundleError> {
    for ext in FRAME_EXTENSIONS.iter().filter(|e| **e != keep) {
        let p = folder.join(format!("{i:06}.{ext}"));
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(io_err(&format!("{fd}/{i:06}.{ext}"), "remove stale", &p)(e));
            }
            _ => {}
        }
    }
    Ok(())
}

fn write_pngs(
    folder: &Path,
    fd: &str,
    [w, h]: [usize; 2],
    frames: &[Vec<u8>],
) -> Result<(), BundleError> {
    use image::ImageEncoder;
    let (w32, h32) = match (u32::try_from(w), u32::try_from(h)) {
        (Ok(a), Ok(b)) => (a, b),
        _ => {
            return Err(BundleError::BadFrame {
                file: format!("{fd}/000000.png").into(),
                frame: 0,
                message: format!("image_size [{w}, {h}] too large for PNG").into(),
                path: folder.to_path_buf().into(),
            });
        }
    };
    frames.par_iter().enumerate().try_for_each(|(i, rgb)| {
        let name = format!("{i:06}.png");
        let label = format!("{fd}/{name}");
        let path = folder.join(&name);
        remove_siblings(folder, fd, i, "png")?;
        let file = File::create(&path).map_err(io_err(&label, "create", &path))?;
        let enc = image::codecs::png::PngEncoder::new(BufWriter::new(file));
        enc.write_image(rgb, w32, h32, image::ExtendedColorType::Rgb8)
            .map_err(|e| BundleError::BadFrame {
                file: label.into(),
                frame: i,
                message: format!("cannot write PNG: {e}").into(),
                path: path.into(),
            })
    })
}

/// Copies the frame files into `folder`, in two phases (copy to `.partial` names, then
/// rename), so that re-saving a trimmed clip in place never overwrites a source it still needs.
fn copy_frames(folder: &Path, fd: &str, sources: &[PathBuf]) -> Result<(), BundleError> {
    let plan: Vec<(PathBuf, PathBuf, String, bool)> = sources
        .iter()
        .enumerate()
        .map(|(i, src)| {
            let ext = src
                .extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase)
                .filter(|e| FRAME_EXTENSIONS.contains(&e.as_str()))
                .ok_or_else(|| BundleError::BadFrame {
                    file: format!("{fd}/{i:06}").into(),
                    frame: i,
                    message: format!(
                        "source frame file has an unsupported extension (expected {})",
                        FRAME_EXTENSIONS.join(", ")
                    )
                    .into(),
                    path: src.clone().into(),
                })?;
            let dst = folder.join(format!("{i:06}.{ext}"));
            let same = match (std::fs::canonicalize(src), std::fs::canonicalize(&dst)) {
                (Ok(a), Ok(b)) => a == b,
                _ => false,
            };
            Ok((src.clone(), dst, ext, same))
        })
        .collect::<Result<_, BundleError>>()?;
    let partial = |dst: &Path| {
        let mut p = dst.as_os_str().to_owned();
        p.push(".partial");
        PathBuf::from(p)
    };
    plan.par_iter()
        .enumerate()
        .filter(|(_, (_, _, _, same))| !same)
        .try_for_each(|(i, (src, dst, ext, _))| {
            std::fs::copy(src, partial(dst)).map(|_| ()).map_err(io_err(
                &format!("{fd}/{i:06}.{ext}"),
                "copy",
                src,
            ))
        })?;
    for (i, (_, dst, ext, same)) in plan.iter().enumerate() {
        remove_siblings(folder, fd, i, ext)?;
        if !same {
            std::fs::rename(partial(dst), dst).map_err(io_err(
                &format!("{fd}/{i:06}.{ext}"),
                "rename",
                dst,
            ))?;
        }
    }
    Ok(())
}
