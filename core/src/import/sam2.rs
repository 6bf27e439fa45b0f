//! SAM2's video-predictor masks as its own `tools/vos_inference.py` saves them: one indexed
//! (palette) PNG per frame named after the frame (`00000.png` …), pixel value = object id,
//! 0 = background, at the original video resolution; or, with `--per_obj_png_file`, one
//! folder per object (`001/00000.png` …) of 0/1 PNGs. Greyscale PNGs with the ids as values
//! are read the same way.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::ImportError;

/// Per frame, an object's box (xyxy, pixels of the PNGs) and pixel count (`None`: absent).
pub type ObjectTrack = Vec<Option<([f64; 4], usize)>>;

/// A mask source: the object id its PNGs are (per-object layout) or `None` (the PNG values
/// are the ids), and its numbered PNG files.
type MaskSource = (Option<u8>, Vec<(usize, PathBuf)>);

/// Per-frame object labels resampled to the bundle's depth resolution, and per object and
/// frame its box at the masks' own resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct Sam2Masks {
    /// `[W, H]` of the PNGs.
    pub size: [usize; 2],
    /// Object id per depth pixel, [T, H_d, W_d] (0 = none).
    pub labels: Vec<u8>,
    /// Per object id: per frame its box (xyxy, pixels of the PNGs) and pixel count.
    pub objects: BTreeMap<u8, ObjectTrack>,
}

impl Sam2Masks {
    /// Object `id`'s mask at depth resolution, 1 = the object.
    pub fn person(&self, id: u8) -> Vec<u8> {
        self.labels.iter().map(|&l| u8::from(l == id)).collect()
    }
}

fn numbered_pngs(dir: &Path) -> Result<Vec<(usize, PathBuf)>, ImportError> {
    let mut out = Vec::new();
    for path in super::list_dir(dir)? {
        let is_png = path
            .extension()
            .is_some_and(|x| x.eq_ignore_ascii_case("png"));
        if !is_png {
            continue;
        }
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let n = stem.parse::<usize>().map_err(|_| ImportError::Invalid {
            path: path.clone(),
            message: "expected a mask named after its frame number (e.g. 00012.png), as SAM2's \
                      vos_inference names them"
                .into(),
        })?;
        out.push((n, path));
    }
    out.sort();
    Ok(out)
}

/// One mask PNG's values (object ids) and size.
pub fn read_label_png(path: &Path) -> Result<(Vec<u8>, [usize; 2]), ImportError> {
    let invalid = |message: String| ImportError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let file = std::fs::File::open(path).map_err(|source| ImportError::Io {
        op: "open",
        path: path.to_path_buf(),
        source,
    })?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    // Palette indices as they are stored (the object ids), not the palette's colours.
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder
        .read_info()
        .map_err(|e| invalid(format!("not a readable PNG: {e}")))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| invalid("PNG too large".into()))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| invalid(format!("not a readable PNG: {e}")))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let bytes = &buf[..info.buffer_size()];
    let ids: Vec<u8> = match (info.color_type, info.bit_depth) {
        (png::ColorType::Indexed | png::ColorType::Grayscale, png::BitDepth::Eight) => {
            bytes.to_vec()
        }
        (png::ColorType::Indexed | png::ColorType::Grayscale, png::BitDepth::Sixteen) => {
            let ids: Vec<u16> = bytes
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect();
            if let Some(&big) = ids.iter().find(|&&v| v > 255) {
                return Err(invalid(format!(
                    "object id {big}: expected ids up to 255 (SAM2 writes 8-bit palette PNGs)"
                )));
            }
            ids.into_iter().map(|v| v as u8).collect()
        }
        (png::ColorType::Indexed | png::ColorType::Grayscale, depth) => {
            // 1, 2 or 4 bits per pixel, rows padded to whole bytes.
            let bits = depth as usize;
            let row = (w * bits).div_ceil(8);
            let mut out = Vec::with_capacity(w * h);
            for y in 0..h {
                for x in 0..w {
                    let bit = x * bits;
                    let byte = bytes[y * row + bit / 8];
                    let shift = 8 - bits - bit % 8;
                    out.push((byte >> shift) & ((1u8 << bits) - 1));
                }
            }
            out
        }
        (other, _) => {
            return Err(invalid(format!(
                "colour type {other:?}: expected an indexed (palette) or greyscale PNG whose \
                 pixel values are object ids, as SAM2's vos_inference writes"
            )));
        }
    };
    Ok((ids, [w, h]))
}

/// Reads a SAM2 mask folder (either layout) for `frames` frames, resampling labels to
/// `depth_size` (nearest, pixel centres).
pub fn read_masks(
    dir: &Path,
    frames: usize,
    depth_size: [usize; 2],
) -> Result<Sam2Masks, ImportError> {
    // Per-object folders (001/, 002/ …) or PNGs in the folder itself.
    let mut object_dirs: Vec<(u8, PathBuf)> = Vec::new();
    for path in super::list_dir(dir)? {
        let id = path
            .file_name()
            .and_then(|n| n.to_string_lossy().parse::<u8>().ok());
        if let Some(id) = id
            && path.is_dir()
        {
            object_dirs.push((id, path));
        }
    }
    object_dirs.sort();
    let sources: Vec<MaskSource> = if object_dirs.is_empty() {
        vec![(None, numbered_pngs(dir)?)]
    } else {
        object_dirs
            .into_iter()
            .map(|(id, d)| Ok((Some(id), numbered_pngs(&d)?)))
            .collect::<Result<_, ImportError>>()?
    };
    for (id, files) in &sources {
        let place = match id {
            Some(id) => format!("{}/{id:03}", dir.display()),
            None => dir.display().to_string(),
        };
        let numbers: Vec<usize> = files.iter().map(|(n, _)| *n).collect();
        if numbers.len() != frames || numbers.iter().enumerate().any(|(i, &n)| n != i) {
            return Err(ImportError::FrameCount {
                message: format!(
                    "{place}: expected one mask per frame, 0 … {} ({frames} frames), found {} \
                     PNGs{}",
                    frames.saturating_sub(1),
                    numbers.len(),
                    first_gap(&numbers).map_or(String::new(), |g| format!(", frame {g} missing"))
                ),
            });
        }
    }
    let [dw, dh] = depth_size;
    let mut labels = vec![0u8; frames * dw * dh];
    let mut objects: BTreeMap<u8, ObjectTrack> = BTreeMap::new();
    let mut size: Option<[usize; 2]> = None;
    for (id, files) in &sources {
        let decoded: Vec<(Vec<u8>, [usize; 2])> = files
            .par_iter()
            .map(|(_, p)| read_label_png(p))
            .collect::<Result<_, _>>()?;
        for (t, ((ids, s), (_, path))) in decoded.into_iter().zip(files).enumerate() {
            let expect = *size.get_or_insert(s);
            if s != expect {
                return Err(ImportError::Invalid {
                    path: path.clone(),
                    message: format!(
                        "mask is {}×{}, the first mask is {}×{}: every mask must have one size",
                        s[0], s[1], expect[0], expect[1]
                    ),
                });
            }
            let [mw, mh] = s;
            // Boxes and counts at the PNG's resolution.
            let mut stats: BTreeMap<u8, ([f64; 4], usize)> = BTreeMap::new();
            for y in 0..mh {
                for x in 0..mw {
                    let v = ids[y * mw + x];
                    if v == 0 {
                        continue;
                    }
                    let obj = id.unwrap_or(v);
                    let e = stats.entry(obj).or_insert((
                        [
                            f64::INFINITY,
                            f64::INFINITY,
                            f64::NEG_INFINITY,
                            f64::NEG_INFINITY,
                        ],
                        0,
                    ));
                    let (fx, fy) = (x as f64, y as f64);
                    e.0 = [
                        e.0[0].min(fx),
                        e.0[1].min(fy),
                        e.0[2].max(fx + 1.0),
                        e.0[3].max(fy + 1.0),
                    ];
                    e.1 += 1;
                }
            }
            for (obj, st) in stats {
                objects.entry(obj).or_insert_with(|| vec![None; frames])[t] = Some(st);
            }
            let frame = &mut labels[t * dw * dh..(t + 1) * dw * dh];
            for y in 0..dh {
                let my = (((y as f64 + 0.5) * mh as f64 / dh as f64) - 0.5).round();
                let my = (my.max(0.0) as usize).min(mh - 1);
                for x in 0..dw {
                    let mx = (((x as f64 + 0.5) * mw as f64 / dw as f64) - 0.5).round();
                    let mx = (mx.max(0.0) as usize).min(mw - 1);
                    let v = ids[my * mw + mx];
                    if v != 0 {
                        frame[y * dw + x] = id.unwrap_or(v);
                    }
                }
            }
        }
    }
    Ok(Sam2Masks {
        size: size.unwrap_or([0, 0]),
        labels,
        objects,
    })
}

fn first_gap(numbers: &[usize]) -> Option<usize> {
    (0..=numbers.len()).find(|i| numbers.get(*i) != Some(i))
}
