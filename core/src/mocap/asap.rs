//! ASAP `.npz` motions with `smpl_joints (T, 24, 3)`: SMPL-24 world joint positions
//! (metres, z up), whose first 22 are the SMPL-X body joints in the same order and whose
//! last two (22, 23) are the hands; the frame rate is the `fps` scalar.
//!
//! AMASS-layout files (`poses`, `trans`, `betas`, no joints) need the SMPL body model to
//! get joint positions; it is not included, so they give a specific error.

use super::bvh::stem;
use super::{Joints, MocapClip, MocapError, MotionFormat};
use nalgebra::Point3;
use std::path::Path;

/// The frame rate when a file has no `fps` (ASAP's own rate).
pub const DEFAULT_FPS: f64 = 30.0;

fn array_err(path: &Path, key: &str, expected: &str, found: String) -> MocapError {
    MocapError::Array {
        path: path.to_path_buf(),
        key: key.into(),
        expected: expected.into(),
        found,
    }
}

fn shape_text(shape: &[u64]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    format!("({})", parts.join(", "))
}

/// Reads `smpl_joints` and `fps`.
pub fn read(path: &Path) -> Result<MocapClip, MocapError> {
    guarded(path, || read_npz(path))
}

/// Runs npyz on untrusted bytes: a panic in it (its shape product overflows, which
/// panics in a debug build) is an error naming the file, not a crash.
pub(super) fn guarded(
    path: &Path,
    f: impl FnOnce() -> Result<MocapClip, MocapError>,
) -> Result<MocapClip, MocapError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|_| {
        Err(MocapError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "malformed .npy header (the npy parser failed on it)",
            ),
        })
    })
}

/// Fails unless the bytes that `shape` of `item`-byte elements needs fit in the `avail`
/// bytes the file or zip entry holds: a header claiming 10^12 elements is an error here,
/// before anything is read or allocated.
pub(super) fn check_claim(
    path: &Path,
    key: &str,
    expected: &str,
    shape: &[u64],
    dtype: &str,
    item: u64,
    avail: u64,
) -> Result<(), MocapError> {
    let need = shape.iter().try_fold(item, |a, &d| a.checked_mul(d));
    match need {
        Some(n) if n <= avail => Ok(()),
        _ => Err(array_err(
            path,
            key,
            expected,
            format!(
                "shape {} of {dtype}, which needs {} bytes; only {avail} bytes are present",
                shape_text(shape),
                need.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string())
            ),
        )),
    }
}

/// Fails when the `.npy` header of `data` (`avail` bytes in all) declares a length
/// past its end: npyz allocates the declared length before reading the header, so a
/// header claiming 4 GiB must be an error first.
pub(super) fn check_npy_preamble(
    path: &Path,
    key: &str,
    expected: &str,
    mut data: impl std::io::Read,
    avail: u64,
) -> Result<(), MocapError> {
    use std::io::Read as _;
    let io = |source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut head = Vec::with_capacity(12);
    (&mut data).take(12).read_to_end(&mut head).map_err(io)?;
    // Not a preamble at all: npyz says what is wrong.
    let Ok((pre, text_len)) = crate::npz::npy_preamble(&head) else {
        return Ok(());
    };
    let end = pre as u64 + text_len;
    if end > avail {
        return Err(array_err(
            path,
            key,
            expected,
            format!(".npy header claiming {end} bytes in {avail} bytes of data"),
        ));
    }
    // The header text, checked as the npz reader checks it (npyz's parser backtracks
    // exponentially in deep nesting): at most MAX_NPY_HEADER bytes are read.
    if text_len > crate::npz::MAX_NPY_HEADER as u64 {
        return Err(array_err(
            path,
            key,
            expected,
            format!(
                ".npy header of {text_len} bytes, expected at most {} (NumPy's limit)",
                crate::npz::MAX_NPY_HEADER
            ),
        ));
    }
    data.take(text_len).read_to_end(&mut head).map_err(io)?;
    match crate::npz::npy_header_problem(&head[pre..]) {
        Some(problem) => Err(array_err(path, key, expected, problem)),
        None => Ok(()),
    }
}

/// [`check_npy_preamble`] of the entry `key` of `npz`, when there is one.
fn check_npy_entry(
    npz: &mut npyz::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
    path: &Path,
    key: &str,
    expected: &str,
) -> Result<(), MocapError> {
    let name = npyz::npz::file_name_from_array_name(key);
    match npz.zip_archive().by_name(&name) {
        Ok(mut entry) => {
            let avail = entry.size();
            check_npy_preamble(path, key, expected, &mut entry, avail)
        }
        // Absent or unreadable: `by_name` below says so.
        Err(_) => Ok(()),
    }
}

fn read_npz(path: &Path) -> Result<MocapClip, MocapError> {
    let io = |source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut npz = npyz::npz::NpzArchive::open(path).map_err(io)?;
    let keys: Vec<String> = npz.array_names().map(String::from).collect();
    const JOINTS: &str = "smpl_joints";
    const EXPECTED: &str = "shape (T, 24, 3) float (SMPL-24 world joint positions)";
    check_npy_entry(&mut npz, path, JOINTS, EXPECTED)?;
    let Some(npy) = npz.by_name(JOINTS).map_err(io)? else {
        let amass = ["poses", "trans", "betas"]
            .iter()
            .all(|k| keys.iter().any(|x| x == k));
        let hint = if amass {
            ": an AMASS-layout file (SMPL pose parameters, no joint positions); its joints \
             need the SMPL body model, which is not included (use the matching ASAP g1_23dof \
             file, which carries smpl_joints)"
        } else {
            ""
        };
        return Err(array_err(
            path,
            JOINTS,
            "the key `smpl_joints` (T, 24, 3)",
            format!("no such key (keys: {}){hint}", keys.join(", ")),
        ));
    };
    let shape = npy.shape().to_vec();
    if shape.len() != 3 || shape[1] != 24 || shape[2] != 3 {
        return Err(array_err(
            path,
            JOINTS,
            EXPECTED,
            format!("shape {}", shape_text(&shape)),
        ));
    }
    let flat = read_floats(npy, path, JOINTS, EXPECTED)?;
    // Checked: T · 72 may overflow (wrapping, it could equal the values read).
    if usize::try_from(shape[0])
        .ok()
        .and_then(|t| t.checked_mul(24 * 3))
        != Some(flat.len())
    {
        return Err(array_err(
            path,
            JOINTS,
            EXPECTED,
            format!("{} values for shape {}", flat.len(), shape_text(&shape)),
        ));
    }
    let t = flat.len() / (24 * 3);
    let at = |f: usize, j: usize| {
        let k = (f * 24 + j) * 3;
        Point3::new(flat[k], flat[k + 1], flat[k + 2])
    };
    let joints: Vec<Joints> = (0..t).map(|f| std::array::from_fn(|j| at(f, j))).collect();
    let hand_tips = Some((0..t).map(|f| [at(f, 22), at(f, 23)]).collect());

    let mut notes = vec![
        "ASAP smpl_joints: SMPL-24 world joints; the first 22 are the SMPL-X body joints \
         (same order, SMPL's joint positions rather than SMPL-X's)"
            .to_string(),
        "hand tips are SMPL joints 22/23 (left/right hand, about 8 cm beyond the wrist)".into(),
        "not rescaled: on the reference files the body measures about 1.45-1.49 m (thigh \
         0.35 m, shin 0.34 m), smaller than SMPL's neutral body, probably the SMPL shape \
         ASAP fitted to the G1"
            .into(),
    ];
    check_npy_entry(&mut npz, path, "fps", "a positive scalar")?;
    let fps = match npz.by_name("fps").map_err(io)? {
        Some(npy) => {
            let v = read_floats(npy, path, "fps", "a positive scalar")?;
            match v.as_slice() {
                [f] if f.is_finite() && *f > 0.0 => *f,
                _ => {
                    return Err(array_err(
                        path,
                        "fps",
                        "one positive number",
                        format!("{v:?}"),
                    ));
                }
            }
        }
        None => {
            notes.push(format!("no `fps` in the file: {DEFAULT_FPS} assumed"));
            DEFAULT_FPS
        }
    };
    Ok(MocapClip {
        name: stem(path),
        source: path.to_path_buf(),
        format: MotionFormat::Asap,
        fps,
        joints,
        hand_tips,
        solids: Vec::new(),
        notes,
    })
}

/// The values of a float or integer array (a zip entry) as f64.
fn read_floats(
    npy: npyz::NpyFile<zip::read::ZipFile<'_>>,
    path: &Path,
    key: &str,
    expected: &str,
) -> Result<Vec<f64>, MocapError> {
    let io = |source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dtype = match npy.dtype() {
        npyz::DType::Plain(t) => t.to_string(),
        other => format!("{other:?}"),
    };
    let item = match dtype.as_str() {
        "<f4" | "<i4" => 4,
        "<f8" | "<i8" => 8,
        _ => 0,
    };
    let npy = if item > 0 {
        // The entry's size, to check the header's claim against before reading.
        let header = npy.header().clone();
        let entry = npy.into_inner();
        check_claim(
            path,
            key,
            expected,
            header.shape(),
            &dtype,
            item,
            entry.size(),
        )?;
        npyz::NpyFile::with_header(header, entry)
    } else {
        npy
    };
    Ok(match dtype.as_str() {
        "<f4" => npy
            .into_vec::<f32>()
            .map_err(io)?
            .into_iter()
            .map(f64::from)
            .collect(),
        "<f8" => npy.into_vec::<f64>().map_err(io)?,
        "<i8" => npy
            .into_vec::<i64>()
            .map_err(io)?
            .into_iter()
            .map(|v| v as f64)
            .collect(),
        "<i4" => npy
            .into_vec::<i32>()
            .map_err(io)?
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => {
            return Err(array_err(
                path,
                key,
                &format!("{expected}, dtype <f4, <f8, <i4 or <i8"),
                format!("dtype {dtype}"),
            ));
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::testing::{check_clip, reference_dir, sorted_files};

    #[test]
    fn reads_every_asap_g1_23dof_file() {
        let Some(dir) = reference_dir("asap_video_smpl/g1_23dof") else {
            return;
        };
        let files = sorted_files(&dir, "npz");
        let expected = [
            ("CR7_level1", 119),
            ("Kobe_level1", 125),
            ("jump_forward_level3", 128),
            ("single_foot_jump_level1", 158),
            ("squat_level1", 158),
            ("walk_level1", 152),
        ];
        assert_eq!(files.len(), expected.len(), "{files:?}");
        for (file, (stem, frames)) in files.iter().zip(expected) {
            assert!(file.to_string_lossy().contains(stem), "{file:?}");
            let clip = match read(file) {
                Ok(c) => c,
                Err(e) => panic!("{e}"),
            };
            assert_eq!(clip.len(), frames, "{file:?}");
            assert_eq!(clip.fps, 30.0);
            check_clip(&clip);
        }
    }

    #[test]
    fn amass_file_says_the_smpl_model_is_needed() {
        let Some(dir) = reference_dir("asap_video_smpl/smpl") else {
            return;
        };
        let files = sorted_files(&dir, "npz");
        assert!(files.len() >= 44, "{}", files.len());
        for file in &files {
            match read(file) {
                Err(MocapError::Array { key, found, .. }) => {
                    assert_eq!(key, "smpl_joints");
                    assert!(
                        found.contains("poses") && found.contains("betas"),
                        "{found}"
                    );
                    assert!(found.contains("SMPL body model"), "{found}");
                }
                other => panic!("{file:?}: expected Array, got {other:?}"),
            }
        }
    }

    /// Found in review for tests/fuzz.rs (its npy-shape mutations cover both): `T · 24 · 3`
    /// wrapped for T = 2^61 (so no data "matched" the shape and building 2^61 frames
    /// panicked), and a 10^12-frame claim was only an I/O error at the end of the data;
    /// both are now Array errors saying what was claimed.
    #[test]
    fn huge_or_wrapping_shapes_are_array_errors() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("bad.npz");
        for (shape, values, need) in [
            ("(1000000000000, 24, 3)", 144, "288000000000000 bytes"),
            ("(2305843009213693952, 24, 3)", 0, "more than 2^64 bytes"),
        ] {
            let mut zip = zip::ZipWriter::new(std::fs::File::create(&path)?);
            zip.start_file("smpl_joints.npy", zip::write::FileOptions::default())?;
            std::io::Write::write_all(&mut zip, &crate::mocap::npy_claiming(shape, values))?;
            zip.finish()?;
            match read(&path) {
                Err(MocapError::Array {
                    key,
                    expected,
                    found,
                    ..
                }) => {
                    assert_eq!(key, "smpl_joints");
                    assert!(expected.contains("(T, 24, 3)"), "{expected}");
                    let want = format!("shape {shape} of <f4, which needs {need}; only ");
                    assert!(found.starts_with(&want), "{found}");
                }
                other => panic!("expected Array, got {other:?}"),
            }
        }
        Ok(())
    }

    /// Found by tests/fuzz.rs: a `.npy` entry whose version byte says 2 reads its header
    /// length from 4 bytes (here 662 372 470, from the header text), and npyz allocated
    /// that much before reading; now checked against the entry's size first.
    #[test]
    fn a_header_length_past_the_entry_is_an_array_error() -> Result<(), Box<dyn std::error::Error>>
    {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("bad.npz");
        let mut npy = crate::mocap::npy_claiming("(2, 24, 3)", 144);
        npy[6] = 2;
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&path)?);
        zip.start_file("smpl_joints.npy", zip::write::FileOptions::default())?;
        std::io::Write::write_all(&mut zip, &npy)?;
        zip.finish()?;
        match read(&path) {
            Err(MocapError::Array { key, found, .. }) => {
                assert_eq!(key, "smpl_joints");
                let want = format!(
                    ".npy header claiming 662372482 bytes in {} bytes",
                    npy.len()
                );
                assert!(found.starts_with(&want), "{found}");
            }
            other => panic!("expected Array, got {other:?}"),
        }
        Ok(())
    }

    /// Found by tests/fuzz.rs (a hang in the npz reader, the same npyz parser here):
    /// deeply nested header text is refused before npyz's backtracking parser sees it.
    #[test]
    fn a_deeply_nested_header_is_an_array_error_not_a_hang()
    -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("deep.npz");
        let shape = format!("(2, 24, 3), 'x': {}", "{".repeat(40));
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&path)?);
        zip.start_file("smpl_joints.npy", zip::write::FileOptions::default())?;
        std::io::Write::write_all(&mut zip, &crate::mocap::npy_claiming(&shape, 144))?;
        zip.finish()?;
        match read(&path) {
            Err(MocapError::Array { key, found, .. }) => {
                assert_eq!(key, "smpl_joints");
                assert!(found.contains("nests brackets 41 deep"), "{found}");
            }
            other => panic!("expected Array, got {other:?}"),
        }
        Ok(())
    }
}
