//! Bundle errors: each names the file (its path last in the message), the key, what was
//! expected and what was found, and the frame where one frame is bad.

use std::io;
use std::path::Path;

use crate::npz::NpzError;

/// Why a clip bundle could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// A required file or folder is absent.
    #[error("{file}: not found: {}", .path.display())]
    MissingFile { file: Box<str>, path: Box<Path> },

    /// An operating-system error reading or writing a file.
    #[error("{file}: cannot {op}: {source}: {}", .path.display())]
    Io {
        file: Box<str>,
        op: &'static str,
        #[source]
        source: io::Error,
        path: Box<Path>,
    },

    /// `clip.toml` is not valid TOML.
    #[error(
        "clip.toml: TOML syntax error at line {line}, column {column}: {message}: {}",
        .path.display()
    )]
    Toml {
        line: usize,
        column: usize,
        message: Box<str>,
        path: Box<Path>,
    },

    /// A required `clip.toml` key is absent.
    #[error("clip.toml: missing key \"{key}\" ({expected}): {}", .path.display())]
    MissingTomlKey {
        key: Box<str>,
        expected: Box<str>,
        path: Box<Path>,
    },

    /// A `clip.toml` value has the wrong type.
    #[error("clip.toml: key \"{key}\": expected {expected}, found {found}: {}", .path.display())]
    BadTomlValue {
        key: Box<str>,
        expected: Box<str>,
        found: Box<str>,
        path: Box<Path>,
    },

    /// `format` is not [`FORMAT_V1`](super::FORMAT_V1).
    #[error(
        "clip.toml: key \"format\": unknown bundle format, expected \"{}\", found \"{found}\": {}",
        super::FORMAT_V1,
        .path.display()
    )]
    UnknownFormat { found: Box<str>, path: Box<Path> },

    /// The file is not a zip archive at all.
    #[error("{file}: not an npz (zip) file: {message}: {}", .path.display())]
    NotAnNpz {
        file: Box<str>,
        message: Box<str>,
        path: Box<Path>,
    },

    /// The archive or one of its entries is damaged (truncated, bad CRC, bad `.npy` header).
    #[error("{file}: corrupt or truncated npz{}: {message}: {}", key_part(.key), .path.display())]
    CorruptNpz {
        file: Box<str>,
        key: Option<Box<str>>,
        message: Box<str>,
        path: Box<Path>,
    },

    /// A required array is absent.
    #[error(
        "{file}: missing key \"{key}\" (keys present: {}): {}",
        list_or_none(.found),
        .path.display()
    )]
    MissingKey {
        file: Box<str>,
        key: Box<str>,
        found: Vec<String>,
        path: Box<Path>,
    },

    /// An array is stored with a dtype the format does not allow.
    #[error("{file}: key \"{key}\": expected dtype {expected}, found {found}: {}", .path.display())]
    WrongDtype {
        file: Box<str>,
        key: Box<str>,
        expected: Box<str>,
        found: Box<str>,
        path: Box<Path>,
    },

    /// An array has the wrong number of dimensions.
    #[error(
        "{file}: key \"{key}\": expected {expected_rank} dimensions {expected}{}, found {} dimensions {found:?}: {}",
        note_part(.note),
        .found.len(),
        .path.display()
    )]
    WrongRank {
        file: Box<str>,
        key: Box<str>,
        expected_rank: usize,
        /// Expected shape with free dimensions by name, e.g. `[240, V, 3]`.
        expected: Box<str>,
        found: Vec<usize>,
        /// Where the known dimensions come from.
        note: Box<str>,
        path: Box<Path>,
    },

    /// A dimension does not match (frame count, V, J, H×W, … across files).
    #[error(
        "{file}: key \"{key}\": expected shape {expected:?}{}, found {found:?}: {}",
        note_part(.note),
        .path.display()
    )]
    WrongShape {
        file: Box<str>,
        key: Box<str>,
        expected: Vec<usize>,
        found: Vec<usize>,
        note: Box<str>,
        path: Box<Path>,
    },

    /// A NaN or infinity where only finite values are allowed.
    #[error(
        "{file}: key \"{key}\": expected finite values, found non-finite value {value} at {} (flat index {flat_index}): {}",
        position(*.frame, .element),
        .path.display()
    )]
    NonFinite {
        file: Box<str>,
        key: Box<str>,
        value: f64,
        /// The frame (first index) for per-frame arrays.
        frame: Option<usize>,
        /// The index within the frame (or within the array when `frame` is `None`).
        element: Vec<usize>,
        flat_index: usize,
        path: Box<Path>,
    },

    /// A value out of its allowed range or an inconsistent value.
    #[error("{file}: key \"{key}\"{}: {message}: {}", frame_part(*.frame), .path.display())]
    InvalidValue {
        file: Box<str>,
        key: Box<str>,
        frame: Option<usize>,
        message: Box<str>,
        path: Box<Path>,
    },

    /// `joint_names` does not start with the 22 SMPL-X body joints in order.
    #[error(
        "clip.toml: key \"joint_names\": index {index} must be \"{expected}\", found {} (the 22 SMPL-X body joints come first, in order): {}",
        found_name(.found),
        .path.display()
    )]
    JointNames {
        index: usize,
        expected: Box<str>,
        /// `None` when the list is shorter than 22.
        found: Option<Box<str>>,
        path: Box<Path>,
    },

    /// `frames_dir` lacks the image of one frame.
    #[error(
        "{dir}/: frame {frame} has no image (expected {expected}): {}",
        .path.display()
    )]
    MissingFrame {
        /// `frames_dir` as written in `clip.toml`.
        dir: Box<str>,
        frame: usize,
        /// The accepted file names, e.g. `000003.png or 000003.jpg`.
        expected: Box<str>,
        /// The folder.
        path: Box<Path>,
    },

    /// A frame image is unusable (wrong size, cannot be encoded or decoded).
    #[error("{file}: frame {frame}: {message}: {}", .path.display())]
    BadFrame {
        file: Box<str>,
        frame: usize,
        message: Box<str>,
        path: Box<Path>,
    },
}

fn key_part(key: &Option<Box<str>>) -> String {
    match key {
        Some(k) => format!(", key \"{k}\""),
        None => String::new(),
    }
}

fn note_part(note: &str) -> String {
    if note.is_empty() {
        String::new()
    } else {
        format!(" ({note})")
    }
}

fn list_or_none(found: &[String]) -> String {
    if found.is_empty() {
        "none".into()
    } else {
        found.join(", ")
    }
}

fn frame_part(frame: Option<usize>) -> String {
    match frame {
        Some(f) => format!(" at frame {f}"),
        None => String::new(),
    }
}

fn found_name(found: &Option<Box<str>>) -> String {
    match found {
        Some(s) => format!("\"{s}\""),
        None => "nothing: the list is too short".into(),
    }
}

fn position(frame: Option<usize>, element: &[usize]) -> String {
    match frame {
        Some(f) => format!("frame {f}, element {element:?}"),
        None => format!("element {element:?}"),
    }
}

impl BundleError {
    /// Converts an npz-layer error for `file` (e.g. `"human.npz"`); `note` explains where the
    /// known dimensions of the expected shape come from.
    pub(crate) fn from_npz(e: NpzError, file: &str, note: &str) -> BundleError {
        let file: Box<str> = file.into();
        let note: Box<str> = note.into();
        match e {
            NpzError::Io { op, path, source } => BundleError::Io {
                file,
                op,
                source,
                path: path.into(),
            },
            NpzError::NotAnNpz { path, message } => BundleError::NotAnNpz {
                file,
                message: message.into(),
                path: path.into(),
            },
            NpzError::Corrupt { path, key, message } => BundleError::CorruptNpz {
                file,
                key: key.map(Into::into),
                message: message.into(),
                path: path.into(),
            },
            NpzError::MissingKey { path, key, found } => BundleError::MissingKey {
                file,
                key: key.into(),
                found,
                path: path.into(),
            },
            NpzError::WrongDtype {
                path,
                key,
                expected,
                found,
            } => BundleError::WrongDtype {
                file,
                key: key.into(),
                expected: expected.into(),
                found: found.into(),
                path: path.into(),
            },
            NpzError::WrongRank {
                path,
                key,
                expected_rank,
                expected,
                found,
            } => BundleError::WrongRank {
                file,
                key: key.into(),
                expected_rank,
                expected: expected.into(),
                found,
                note,
                path: path.into(),
            },
            NpzError::WrongShape {
                path,
                key,
                expected,
                found,
            } => BundleError::WrongShape {
                file,
                key: key.into(),
                expected,
                found,
                note,
                path: path.into(),
            },
            NpzError::InvalidArray { path, key, message } => BundleError::InvalidValue {
                file,
                key: key.into(),
                frame: None,
                message: message.into(),
                path: path.into(),
            },
        }
    }
}
