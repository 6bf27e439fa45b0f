//! Frames from a video file or a folder of images.
//!
//! Videos are decoded by the `ffmpeg` binary (Debian's `ffmpeg` package), found on `PATH` at
//! run time (or `$MESHMIMIC_FFMPEG`): every codec a user's camera or phone writes, no C
//! library linked into the build (the `ffmpeg-next` crate binds a specific libav version and
//! needs its headers to build; a missing binary is one clear error at import time instead).

use std::path::{Path, PathBuf};
use std::process::Command;

use super::ImportError;
use crate::bundle::FRAME_EXTENSIONS;

/// The ffmpeg binary to run.
pub fn ffmpeg() -> PathBuf {
    std::env::var_os("MESHMIMIC_FFMPEG").map_or_else(|| PathBuf::from("ffmpeg"), PathBuf::from)
}

/// ffprobe beside [`ffmpeg`].
fn ffprobe() -> PathBuf {
    let ff = ffmpeg();
    match ff.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join("ffprobe"),
        _ => PathBuf::from("ffprobe"),
    }
}

fn run(tool: &Path, args: &[&std::ffi::OsStr], what: &str) -> Result<String, ImportError> {
    let out = Command::new(tool).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            ImportError::Tool {
                tool: tool.display().to_string(),
                message: format!(
                    "not found: {what} needs ffmpeg (Debian: `apt install ffmpeg`; or set \
                     MESHMIMIC_FFMPEG to the binary), or give --video a folder of images"
                ),
            }
        } else {
            ImportError::Tool {
                tool: tool.display().to_string(),
                message: format!("cannot start: {e}"),
            }
        }
    })?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        return Err(ImportError::Tool {
            tool: tool.display().to_string(),
            message: format!("{what} failed ({}): {last}", out.status),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The video's frame rate (frames per second) as ffprobe reports its average rate.
pub fn video_fps(video: &Path) -> Result<f64, ImportError> {
    let out = run(
        &ffprobe(),
        &[
            "-v".as_ref(),
            "error".as_ref(),
            "-select_streams".as_ref(),
            "v:0".as_ref(),
            "-show_entries".as_ref(),
            "stream=avg_frame_rate,r_frame_rate".as_ref(),
            "-of".as_ref(),
            "default=noprint_wrappers=1".as_ref(),
            video.as_os_str(),
        ],
        &format!("reading the frame rate of {}", video.display()),
    )?;
    let rate = |key: &str| {
        out.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|r| match r.trim().split_once('/') {
                Some((a, b)) => Some(a.parse::<f64>().ok()? / b.parse::<f64>().ok()?),
                None => r.trim().parse().ok(),
            })
            .filter(|r| r.is_finite() && *r > 0.0)
    };
    rate("avg_frame_rate=")
        .or_else(|| rate("r_frame_rate="))
        .ok_or_else(|| ImportError::Invalid {
            path: video.to_path_buf(),
            message: format!(
                "no video stream with a frame rate (ffprobe said: {})",
                out.trim()
            ),
        })
}

/// Decodes `video` into `out/000000.png …` at `fps` (the video's own rate when `None`);
/// returns the frame files and the rate used.
pub fn decode_video(
    video: &Path,
    fps: Option<f64>,
    out: &Path,
) -> Result<(Vec<PathBuf>, f64), ImportError> {
    if !video.is_file() {
        return Err(ImportError::Missing {
            what: "video".into(),
            path: video.to_path_buf(),
        });
    }
    let rate = match fps {
        Some(f) => f,
        None => video_fps(video)?,
    };
    std::fs::create_dir_all(out).map_err(|source| ImportError::Io {
        op: "create",
        path: out.to_path_buf(),
        source,
    })?;
    let pattern = out.join("%06d.png");
    let mut args: Vec<std::ffi::OsString> = ["-v", "error", "-nostdin", "-i"]
        .iter()
        .map(Into::into)
        .collect();
    args.push(video.as_os_str().to_owned());
    match fps {
        Some(f) => args.extend(["-vf".into(), format!("fps={f}").into()]),
        // One image per frame as stored, no duplicates or drops.
        None => args.extend(["-fps_mode".into(), "passthrough".into()]),
    }
    args.extend(
        ["-start_number", "0", "-pix_fmt", "rgb24"]
            .iter()
            .map(Into::into),
    );
    args.push(pattern.into_os_string());
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    run(&ffmpeg(), &args, &format!("decoding {}", video.display()))?;
    let frames = image_files(out)?;
    if frames.is_empty() {
        return Err(ImportError::Invalid {
            path: video.to_path_buf(),
            message: "ffmpeg decoded no frame from this video".into(),
        });
    }
    Ok((frames, rate))
}

/// The image files of a folder (png, jpg, jpeg), in natural order of their names (numbers
/// compared as numbers: `2.png` before `10.png`).
pub fn image_files(dir: &Path) -> Result<Vec<PathBuf>, ImportError> {
    let mut files: Vec<PathBuf> = super::list_dir(dir)?
        .into_iter()
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .is_some_and(|x| FRAME_EXTENSIONS.iter().any(|f| x.eq_ignore_ascii_case(f)))
        })
        .collect();
    files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
    Ok(files)
}

/// Compares names with runs of digits compared as numbers.
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let key = |s: &str| {
        let mut parts: Vec<(String, u128)> = Vec::new();
        let mut text = String::new();
        let mut num = String::new();
        for c in s.chars() {
            if c.is_ascii_digit() {
                num.push(c);
            } else {
                if !num.is_empty() {
                    parts.push((std::mem::take(&mut text), num.parse().unwrap_or(u128::MAX)));
                    num.clear();
                }
                text.push(c);
            }
        }
        parts.push((text, num.parse().unwrap_or(0)));
        parts
    };
    key(a).cmp(&key(b))
}

/// Size of an image file.
pub fn image_size(path: &Path) -> Result<[usize; 2], ImportError> {
    let (w, h) = image::image_dimensions(path).map_err(|e| ImportError::Invalid {
        path: path.to_path_buf(),
        message: format!("cannot read the image: {e}"),
    })?;
    Ok([w as usize, h as usize])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_compares_numbers_as_numbers() {
        let mut v = vec!["img10.png", "img2.png", "img1.png", "a.png"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["a.png", "img1.png", "img2.png", "img10.png"]);
    }
}
