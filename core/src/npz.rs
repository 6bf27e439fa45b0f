//! Typed npz access: a small layer over `npyz` (header parsing) and `zip` (the archive).
//!
//! Reading: [`NpzReader::open`] an archive, list its [`keys`](NpzReader::keys), then read
//! one array by key with a dtype check (by NumPy type string: `<f4`, `<f8`, `|u1`, `<i4`,
//! `<u4`, `<U…`) and a shape check ([`Dim`]: known or free dimensions). Arrays come back
//! flat, in C order (Fortran-order files are transposed on load).
//!
//! Writing: [`NpzWriter`] writes `.npy` entries (format 1.0, little-endian, C order) of
//! f32/f64/u8/i32/u32 arrays of any shape, 0-d scalars and `<U` unicode string arrays, which
//! `numpy.load` reads. The archive is written to `PATH.partial` and renamed to `PATH` by
//! [`NpzWriter::finish`], so a failed write never leaves a half-written file under `PATH`.
//!
//! Every error names the file (path last in the message) and, where there is one, the key.
//! Corrupt input gives an error, never a panic: the third-party zip and header parsers run
//! under `catch_unwind` as a last line of defence, sizes are checked before allocating.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, Write};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use zip::write::FileOptions;
use zip::{CompressionMethod, ZipArchive, ZipWriter};

/// Element types this module reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dtype {
    F32,
    F64,
    U8,
    I32,
    U32,
    /// `<i8`: index arrays as NumPy writes them by default (e.g. MHR's mapping's
    /// `triangle_ids`).
    I64,
    /// NumPy unicode string `<U{n}`: `n` UTF-32 code units per element, NUL-padded.
    Unicode(usize),
}

impl Dtype {
    /// The NumPy type string (`descr`), e.g. `<f4`.
    pub fn descr(self) -> String {
        match self {
            Dtype::F32 => "<f4".into(),
            Dtype::F64 => "<f8".into(),
            Dtype::U8 => "|u1".into(),
            Dtype::I32 => "<i4".into(),
            Dtype::U32 => "<u4".into(),
            Dtype::I64 => "<i8".into(),
            Dtype::Unicode(n) => format!("<U{n}"),
        }
    }

    /// Bytes per element, `None` if it overflows.
    pub fn item_size(self) -> Option<usize> {
        match self {
            Dtype::F32 | Dtype::I32 | Dtype::U32 => Some(4),
            Dtype::F64 | Dtype::I64 => Some(8),
            Dtype::U8 => Some(1),
            Dtype::Unicode(n) => n.checked_mul(4),
        }
    }

    /// Parses a NumPy type string; `None` for types this module does not handle
    /// (including big-endian multi-byte types).
    pub fn from_descr(descr: &str) -> Option<Dtype> {
        Some(match descr {
            "<f4" => Dtype::F32,
            "<f8" => Dtype::F64,
            "|u1" | "<u1" | ">u1" | "=u1" => Dtype::U8,
            "<i4" => Dtype::I32,
            "<u4" => Dtype::U32,
            "<i8" => Dtype::I64,
            _ => {
                let n = descr
                    .strip_prefix("<U")
                    .or_else(|| descr.strip_prefix("|U"))?;
                Dtype::Unicode(n.parse().ok()?)
            }
        })
    }
}

/// Numeric element types (sealed): `f32`, `f64`, `u8`, `i32`, `u32`, `i64`.
pub trait Element: Copy + Send + Sync + sealed::Sealed + 'static {
    /// The stored dtype.
    const DTYPE: Dtype;
    /// Bytes per element.
    const SIZE: usize;
    #[doc(hidden)]
    fn put_le(self, out: &mut Vec<u8>);
    #[doc(hidden)]
    fn get_le(bytes: &[u8]) -> Self;
    #[doc(hidden)]
    fn into_data(v: Vec<Self>) -> ArrayData;
    #[doc(hidden)]
    fn from_data(d: ArrayData) -> Option<Vec<Self>>;
}

mod sealed {
    pub trait Sealed {}
}

macro_rules! element {
    ($t:ty, $dt:ident, $n:literal) => {
        impl sealed::Sealed for $t {}
        impl Element for $t {
            const DTYPE: Dtype = Dtype::$dt;
            const SIZE: usize = $n;
            #[inline]
            fn put_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            #[inline]
            fn get_le(bytes: &[u8]) -> Self {
                let mut a = [0u8; $n];
                a.copy_from_slice(&bytes[..$n]);
                <$t>::from_le_bytes(a)
            }
            fn into_data(v: Vec<Self>) -> ArrayData {
                ArrayData::$dt(v)
            }
            fn from_data(d: ArrayData) -> Option<Vec<Self>> {
                match d {
                    ArrayData::$dt(v) => Some(v),
                    _ => None,
                }
            }
        }
    };
}
element!(f32, F32, 4);
element!(f64, F64, 8);
element!(u8, U8, 1);
element!(i32, I32, 4);
element!(u32, U32, 4);
element!(i64, I64, 8);

/// The data of an array of any supported dtype, flat, C order.
#[derive(Clone, Debug, PartialEq)]
pub enum ArrayData {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl ArrayData {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            ArrayData::F32(v) => v.len(),
            ArrayData::F64(v) => v.len(),
            ArrayData::U8(v) => v.len(),
            ArrayData::I32(v) => v.len(),
            ArrayData::U32(v) => v.len(),
            ArrayData::I64(v) => v.len(),
            ArrayData::Str(v) => v.len(),
        }
    }

    /// `true` when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// An array of any supported dtype with its shape.
#[derive(Clone, Debug, PartialEq)]
pub struct NpzArray {
    pub shape: Vec<usize>,
    pub data: ArrayData,
}

/// A typed array: shape and flat C-order data.
#[derive(Clone, Debug, PartialEq)]
pub struct Array<T> {
    pub shape: Vec<usize>,
    pub data: Vec<T>,
}

/// One expected dimension of a shape check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    /// Any length; the name is used in messages (e.g. `"V"`).
    Any(&'static str),
    /// Exactly this length.
    Is(usize),
}

/// Renders an expected shape with the free dimensions by name, e.g. `[240, V, 3]`.
pub fn shape_pattern(dims: &[Dim]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| match d {
            Dim::Any(name) => (*name).to_string(),
            Dim::Is(n) => n.to_string(),
        })
        .collect();
    format!("[{}]", parts.join(", "))
}

/// Errors of npz reading and writing; each names the path and, where there is one, the key.
#[derive(Debug, thiserror::Error)]
pub enum NpzError {
    #[error("cannot {op}: {source}: {}", .path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("not an npz (zip) file: {message}: {}", .path.display())]
    NotAnNpz { path: PathBuf, message: String },
    #[error("corrupt or truncated npz{}: {message}: {}", key_part(.key), .path.display())]
    Corrupt {
        path: PathBuf,
        key: Option<String>,
        message: String,
    },
    #[error("missing key \"{key}\" (keys present: {}): {}", .found.join(", "), .path.display())]
    MissingKey {
        path: PathBuf,
        key: String,
        found: Vec<String>,
    },
    #[error("key \"{key}\": expected dtype {expected}, found {found}: {}", .path.display())]
    WrongDtype {
        path: PathBuf,
        key: String,
        expected: String,
        found: String,
    },
    #[error(
        "key \"{key}\": expected {expected_rank} dimensions {expected}, found {} dimensions {found:?}: {}",
        .found.len(),
        .path.display()
    )]
    WrongRank {
        path: PathBuf,
        key: String,
        expected_rank: usize,
        /// The expected shape with free dimensions by name, e.g. `[240, V, 3]`.
        expected: String,
        found: Vec<usize>,
    },
    #[error("key \"{key}\": expected shape {expected:?}, found {found:?}: {}", .path.display())]
    WrongShape {
        path: PathBuf,
        key: String,
        /// The expected shape, free dimensions filled in from `found`.
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("key \"{key}\": cannot write: {message}: {}", .path.display())]
    InvalidArray {
        path: PathBuf,
        key: String,
        message: String,
    },
}

fn key_part(key: &Option<String>) -> String {
    match key {
        Some(k) => format!(", key \"{k}\""),
        None => String::new(),
    }
}

/// NumPy's own limit on a `.npy` header's length (`np.load`'s `max_header_size`).
pub(crate) const MAX_NPY_HEADER: usize = 10_000;

/// The deepest bracket nesting accepted in a `.npy` header: npyz's header parser (a PEG
/// without memoisation) backtracks exponentially in it (2× per `[`, 3× per `{`); a
/// plain array's header nests 2 deep (`{… 'shape': (…)}`).
pub(crate) const MAX_NPY_HEADER_NESTING: usize = 6;

/// The `.npy` preamble at the start of `bytes` (magic, version, header length): the
/// preamble's own length (10 for version 1, 12 for 2 and 3) and the header length it
/// declares, or why it is none. Also for the mocap readers, which check the declared
/// length against the data before npyz allocates it.
pub(crate) fn npy_preamble(bytes: &[u8]) -> Result<(usize, u64), String> {
    match bytes {
        [0x93, b'N', b'U', b'M', b'P', b'Y', 1, _, a, b, ..] => {
            Ok((10, u64::from(u16::from_le_bytes([*a, *b]))))
        }
        [0x93, b'N', b'U', b'M', b'P', b'Y', 2 | 3, _, a, b, c, d, ..] => {
            Ok((12, u64::from(u32::from_le_bytes([*a, *b, *c, *d]))))
        }
        [0x93, b'N', b'U', b'M', b'P', b'Y', v, _, _, _, ..] => {
            Err(format!("unsupported .npy format version {v}"))
        }
        _ => Err("not an .npy entry (no \\x93NUMPY magic)".into()),
    }
}

/// Why the header text `text` (the dict after the length field) is refused before it
/// is parsed, if it is: longer than [`MAX_NPY_HEADER`] or nested deeper than
/// [`MAX_NPY_HEADER_NESTING`] (brackets counted inside strings too).
pub(crate) fn npy_header_problem(text: &[u8]) -> Option<String> {
    if text.len() > MAX_NPY_HEADER {
        return Some(format!(
            ".npy header of {} bytes, expected at most {MAX_NPY_HEADER} (NumPy's limit)",
            text.len()
        ));
    }
    let (mut depth, mut deepest) = (0usize, 0usize);
    for &c in text {
        match c {
            b'(' | b'[' | b'{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    (deepest > MAX_NPY_HEADER_NESTING).then(|| {
        format!(
            ".npy header nests brackets {deepest} deep, expected at most {MAX_NPY_HEADER_NESTING}"
        )
    })
}

/// Runs third-party parsing of untrusted bytes, turning a panic into an error message.
fn guarded<T>(f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "parser panicked".to_string());
            Err(format!("malformed data ({msg})"))
        }
    }
}

/// A header-parsed, not yet decoded entry.
struct RawArray {
    descr: String,
    dtype: Option<Dtype>,
    shape: Vec<usize>,
    fortran: bool,
    bytes: EntryBytes,
    data_start: usize,
}

/// An entry's bytes: as read, or (a stored entry) in 4-byte words, so that a
/// little-endian 4-byte array becomes its `Vec` in place, without a second copy of a
/// clip's 236 MB depth maps.
enum EntryBytes {
    Plain(Vec<u8>),
    Words { words: Vec<u32>, len: usize },
}

impl EntryBytes {
    fn as_slice(&self) -> &[u8] {
        match self {
            Self::Plain(b) => b,
            Self::Words { words, len } => &bytemuck::cast_slice(words)[..*len],
        }
    }

    fn len(&self) -> usize {
        self.as_slice().len()
    }

    /// The elements `[start / 4, start / 4 + n)` as `T`, in the words' own allocation,
    /// when the body is word-aligned 4-byte little-endian elements.
    fn into_words<T>(self, start: usize, n: usize, from: fn(u32) -> T) -> Result<Vec<T>, Self> {
        match self {
            Self::Words { words, len }
                if cfg!(target_endian = "little")
                    && start.is_multiple_of(4)
                    && start + 4 * n <= len =>
            {
                // In-place collect: the same allocation, shifted down by the header.
                Ok(words
                    .into_iter()
                    .skip(start / 4)
                    .take(n)
                    .map(from)
                    .collect())
            }
            other => Err(other),
        }
    }
}

/// What an archive is read from: a file, or bytes in memory ([`NpzReader::from_bytes`]).
trait ReadSeek: Read + io::Seek + Send {}
impl<T: Read + io::Seek + Send> ReadSeek for T {}

/// Where a reader's arrays are: a zip archive, or one `.npy` file ([`NpzReader::open_npy`]).
enum Source {
    Zip(ZipArchive<Box<dyn ReadSeek>>),
    Npy(Vec<u8>),
}

/// An open npz archive (or one `.npy` file read through the same checks).
pub struct NpzReader {
    path: PathBuf,
    source: Source,
    keys: Vec<String>,
    /// Bytes in the archive (a stored entry cannot hold more).
    archive_len: u64,
}

impl std::fmt::Debug for NpzReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NpzReader")
            .field("path", &self.path)
            .field("keys", &self.keys)
            .finish()
    }
}

impl NpzReader {
    /// Opens an npz file and reads its directory.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, NpzError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |op, source| NpzError::Io {
            op,
            path: path.clone(),
            source,
        };
        let mut file = File::open(&path).map_err(|e| io_err("open", e))?;
        let mut magic = [0u8; 4];
        let mut got = 0;
        while got < 4 {
            match file.read(&mut magic[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io_err("read", e)),
            }
        }
        if got < 4 || &magic[..2] != b"PK" {
            return Err(NpzError::NotAnNpz {
                path,
                message: if got == 0 {
                    "the file is empty".into()
                } else {
                    "no zip signature at the start of the file".into()
                },
            });
        }
        Self::from_reader(path, Box::new(BufReader::new(file)))
    }

    /// Reads an npz archive held in memory (fetched over HTTP, say); `path` names it in
    /// errors. The same checks as [`NpzReader::open`].
    pub fn from_bytes(path: impl AsRef<Path>, bytes: Vec<u8>) -> Result<Self, NpzError> {
        let path = path.as_ref().to_path_buf();
        if bytes.len() < 4 || &bytes[..2] != b"PK" {
            return Err(NpzError::NotAnNpz {
                path,
                message: if bytes.is_empty() {
                    "the file is empty".into()
                } else {
                    "no zip signature at the start of the file".into()
                },
            });
        }
        Self::from_reader(path, Box::new(io::Cursor::new(bytes)))
    }

    fn from_reader(path: PathBuf, mut reader: Box<dyn ReadSeek>) -> Result<Self, NpzError> {
        let archive_len = reader
            .seek(io::SeekFrom::End(0))
            .and_then(|n| reader.seek(io::SeekFrom::Start(0)).map(|_| n))
            .map_err(|source| NpzError::Io {
                op: "seek",
                path: path.clone(),
                source,
            })?;
        let opened = guarded(|| {
            let mut zip = ZipArchive::new(reader).map_err(|e| e.to_string())?;
            let mut keys = Vec::with_capacity(zip.len());
            for i in 0..zip.len() {
                let entry = zip.by_index_raw(i).map_err(|e| e.to_string())?;
                if let Some(k) = npyz::npz::array_name_from_file_name(entry.name()) {
                    let k = k.to_string();
                    // Which of two same-named entries a reader takes is undefined.
                    if keys.contains(&k) {
                        return Err(format!(
                            "key \"{k}\": expected one entry named \"{}\", found a second one (entry {i})",
                            entry.name()
                        ));
                    }
                    keys.push(k);
                }
            }
            Ok((zip, keys))
        });
        match opened {
            Ok((zip, keys)) => Ok(NpzReader {
                path,
                source: Source::Zip(zip),
                keys,
                archive_len,
            }),
            Err(message) => Err(NpzError::Corrupt {
                path,
                key: None,
                message,
            }),
        }
    }

    /// Reads a single `.npy` file as a reader holding one array named `key`, with the same
    /// header, dtype and shape checks as an archive's entries (front-end tools save lone
    /// arrays this way, e.g. a mesh's faces).
    pub fn open_npy(path: impl AsRef<Path>, key: &str) -> Result<Self, NpzError> {
        let path = path.as_ref().to_path_buf();
        let bytes = std::fs::read(&path).map_err(|source| NpzError::Io {
            op: "read",
            path: path.clone(),
            source,
        })?;
        Ok(NpzReader {
            path,
            archive_len: bytes.len() as u64,
            source: Source::Npy(bytes),
            keys: vec![key.to_string()],
        })
    }

    /// The file this archive was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Array names, in archive order.
    pub fn keys(&self) -> &[String] {
        &self.keys
    }

    /// Whether the archive holds an array named `key`.
    pub fn contains(&self, key: &str) -> bool {
        self.keys.iter().any(|k| k == key)
    }

    fn corrupt(&self, key: &str, message: impl Into<String>) -> NpzError {
        NpzError::Corrupt {
            path: self.path.clone(),
            key: Some(key.to_string()),
            message: message.into(),
        }
    }

    /// Reads the entry's bytes and parses its `.npy` header.
    fn read_raw(&mut self, key: &str) -> Result<RawArray, NpzError> {
        if !self.contains(key) {
            return Err(NpzError::MissingKey {
                path: self.path.clone(),
                key: key.to_string(),
                found: self.keys.clone(),
            });
        }
        let name = npyz::npz::file_name_from_array_name(key);
        let archive_len = self.archive_len;
        let zip = match &mut self.source {
            Source::Zip(zip) => zip,
            Source::Npy(bytes) => {
                let bytes = EntryBytes::Plain(bytes.clone());
                return self.parse_npy(key, bytes);
            }
        };
        let bytes = guarded(|| {
            let mut entry = zip.by_name(&name).map_err(|e| e.to_string())?;
            let declared = entry.size();
            // Cap the up-front allocation by what the stored bytes can inflate to (deflate
            // expands at most 1032×) and by 16 MiB: a corrupt size field must not allocate
            // gigabytes (it is checked against the bytes read below).
            // A stored entry is at most the archive's size: all of it at once, straight
            // into words (zeroed lazily by the allocator; a 236 MB depth array grown by
            // doubling was copied four times over), then one read past the end, so that
            // the CRC check at end of stream runs and an over-long stream is noticed.
            let stored = entry.compression() == zip::CompressionMethod::Stored;
            if stored
                && declared <= entry.compressed_size().min(archive_len)
                && let Ok(len) = usize::try_from(declared)
            {
                let mut words = vec![0u32; len.div_ceil(4)];
                let buf = &mut bytemuck::cast_slice_mut::<u32, u8>(&mut words)[..len];
                entry.read_exact(buf).map_err(|e| e.to_string())?;
                let mut more = [0u8; 1];
                if entry.read(&mut more).map_err(|e| e.to_string())? != 0 {
                    return Err(format!(
                        "entry holds more than the {declared} bytes its zip header says"
                    ));
                }
                return Ok(EntryBytes::Words { words, len });
            }
            let cap = if stored {
                declared.min(entry.compressed_size()).min(archive_len)
            } else {
                declared
                    .min(entry.compressed_size().saturating_mul(1032))
                    .min(1 << 24)
            };
            let cap = usize::try_from(cap).unwrap_or(0);
            let mut bytes = Vec::with_capacity(cap);
            // One byte past the declared size, so that the CRC check at end of stream runs
            // and an over-long stream is noticed.
            (&mut entry)
                .take(declared.saturating_add(1))
                .read_to_end(&mut bytes)
                .map_err(|e| e.to_string())?;
            if bytes.len() as u64 != declared {
                return Err(format!(
                    "entry holds {} bytes, its zip header says {declared}",
                    bytes.len()
                ));
            }
            Ok(EntryBytes::Plain(bytes))
        })
        .map_err(|m| self.corrupt(key, m))?;
        self.parse_npy(key, bytes)
    }

    fn parse_npy(&self, key: &str, entry: EntryBytes) -> Result<RawArray, NpzError> {
        let bytes = entry.as_slice();
        let (pre, header_len) = match npy_preamble(bytes) {
            Ok((pre, len)) => (pre, usize::try_from(len).unwrap_or(usize::MAX)),
            Err(m) => return Err(self.corrupt(key, m)),
        };
        let data_start = pre + header_len;
        if header_len > bytes.len() - pre {
            return Err(self.corrupt(
                key,
                format!(
                    ".npy header of {header_len} bytes runs past the end of the entry ({} bytes)",
                    bytes.len()
                ),
            ));
        }
        if let Some(problem) = npy_header_problem(&bytes[pre..data_start]) {
            return Err(self.corrupt(key, problem));
        }
        let header = guarded(|| {
            npyz::NpyHeader::from_reader(&bytes[..data_start])
                .map_err(|e| format!("bad .npy header: {e}"))
        })
        .map_err(|m| self.corrupt(key, m))?;
        let (descr, dtype) = match header.dtype() {
            npyz::DType::Plain(ts) => {
                let d = ts.to_string();
                let dt = Dtype::from_descr(&d);
                (d, dt)
            }
            other => (other.descr(), None),
        };
        let mut shape = Vec::with_capacity(header.shape().len());
        for &d in header.shape() {
            shape.push(
                usize::try_from(d)
                    .map_err(|_| self.corrupt(key, format!("dimension {d} too large")))?,
            );
        }
        let fortran = header.order() == npyz::Order::Fortran;
        Ok(RawArray {
            descr,
            dtype,
            shape,
            fortran,
            bytes: entry,
            data_start,
        })
    }

    fn check_shape(&self, key: &str, shape: &[usize], dims: &[Dim]) -> Result<(), NpzError> {
        if shape.len() != dims.len() {
            return Err(NpzError::WrongRank {
                path: self.path.clone(),
                key: key.to_string(),
                expected_rank: dims.len(),
                expected: shape_pattern(dims),
                found: shape.to_vec(),
            });
        }
        let ok = shape.iter().zip(dims).all(|(s, d)| match d {
            Dim::Any(_) => true,
            Dim::Is(n) => s == n,
        });
        if !ok {
            let expected = shape
                .iter()
                .zip(dims)
                .map(|(s, d)| match d {
                    Dim::Any(_) => *s,
                    Dim::Is(n) => *n,
                })
                .collect();
            return Err(NpzError::WrongShape {
                path: self.path.clone(),
                key: key.to_string(),
                expected,
                found: shape.to_vec(),
            });
        }
        Ok(())
    }

    /// Reads `key`, accepting the dtypes for which `accept` is true (`expected` describes
    /// them for the message), checking the shape against `dims` when given.
    fn read_accepting(
        &mut self,
        key: &str,
        expected: &str,
        accept: impl Fn(Dtype) -> bool,
        dims: Option<&[Dim]>,
    ) -> Result<NpzArray, NpzError> {
        let raw = self.read_raw(key)?;
        let dtype = match raw.dtype {
            Some(d) if accept(d) => d,
            _ => {
                return Err(NpzError::WrongDtype {
                    path: self.path.clone(),
                    key: key.to_string(),
                    expected: expected.to_string(),
                    found: raw.descr,
                });
            }
        };
        if let Some(dims) = dims {
            self.check_shape(key, &raw.shape, dims)?;
        }
        self.decode(key, raw, dtype)
    }

    fn decode(&self, key: &str, raw: RawArray, dtype: Dtype) -> Result<NpzArray, NpzError> {
        let n = raw
            .shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or_else(|| self.corrupt(key, format!("shape {:?} too large", raw.shape)))?;
        let item = dtype
            .item_size()
            .ok_or_else(|| self.corrupt(key, format!("dtype {} too large", raw.descr)))?;
        let need = n
            .checked_mul(item)
            .ok_or_else(|| self.corrupt(key, format!("shape {:?} too large", raw.shape)))?;
        if item == 0 && n > 0 {
            return Err(self.corrupt(
                key,
                format!("zero-width dtype {} with {n} elements", raw.descr),
            ));
        }
        let have = raw.bytes.len() - raw.data_start;
        if have < need {
            return Err(self.corrupt(
                key,
                format!(
                    "data has {have} bytes, shape {:?} of {} needs {need}",
                    raw.shape, raw.descr
                ),
            ));
        }
        let mut raw = raw;
        let in_order = !(raw.fortran && raw.shape.len() > 1);
        if in_order && matches!(dtype, Dtype::F32 | Dtype::I32 | Dtype::U32) {
            let bytes = std::mem::replace(&mut raw.bytes, EntryBytes::Plain(Vec::new()));
            let start = raw.data_start;
            let data = match dtype {
                Dtype::F32 => bytes
                    .into_words(start, n, f32::from_bits)
                    .map(ArrayData::F32),
                Dtype::I32 => bytes.into_words(start, n, |w| w as i32).map(ArrayData::I32),
                _ => bytes.into_words(start, n, |w| w).map(ArrayData::U32),
            };
            match data {
                Ok(data) => {
                    return Ok(NpzArray {
                        shape: raw.shape,
                        data,
                    });
                }
                Err(bytes) => raw.bytes = bytes,
            }
        }
        let body = &raw.bytes.as_slice()[raw.data_start..raw.data_start + need];
        let transposed;
        let body = if raw.fortran && raw.shape.len() > 1 {
            transposed = fortran_to_c(body, &raw.shape, item);
            &transposed[..]
        } else {
            body
        };
        let data = match dtype {
            Dtype::F32 => ArrayData::F32(decode_le(body)),
            Dtype::F64 => ArrayData::F64(decode_le(body)),
            Dtype::U8 => ArrayData::U8(body.to_vec()),
            Dtype::I32 => ArrayData::I32(decode_le(body)),
            Dtype::U32 => ArrayData::U32(decode_le(body)),
            Dtype::I64 => ArrayData::I64(decode_le(body)),
            Dtype::Unicode(chars) => {
                let mut out = Vec::with_capacity(n);
                if item > 0 {
                    for (i, el) in body.chunks_exact(item).enumerate() {
                        let mut s = String::with_capacity(chars);
                        for cu in el.chunks_exact(4) {
                            let c = u32::from_le_bytes([cu[0], cu[1], cu[2], cu[3]]);
                            let ch = char::from_u32(c).ok_or_else(|| {
                                self.corrupt(
                                    key,
                                    format!("element {i}: {c:#x} is not a unicode code point"),
                                )
                            })?;
                            s.push(ch);
                        }
                        // NumPy strips trailing NULs.
                        let trimmed = s.trim_end_matches('\0').len();
                        s.truncate(trimmed);
                        out.push(s);
                    }
                } else {
                    out.resize(n, String::new());
                }
                ArrayData::Str(out)
            }
        };
        Ok(NpzArray {
            shape: raw.shape,
            data,
        })
    }

    /// Reads `key` in whatever supported dtype it is stored, without a shape check.
    pub fn read(&mut self, key: &str) -> Result<NpzArray, NpzError> {
        self.read_accepting(
            key,
            "a supported dtype (<f4 <f8 |u1 <i4 <u4 <U)",
            |_| true,
            None,
        )
    }

    /// Reads every array, in archive order.
    pub fn read_all(&mut self) -> Result<Vec<(String, NpzArray)>, NpzError> {
        let keys = self.keys.clone();
        keys.into_iter()
            .map(|k| {
                let a = self.read(&k)?;
                Ok((k, a))
            })
            .collect()
    }

    /// Reads `key` stored exactly as `T`'s dtype, with the shape `dims`.
    pub fn read_as<T: Element>(&mut self, key: &str, dims: &[Dim]) -> Result<Array<T>, NpzError> {
        let a = self.read_accepting(key, &T::DTYPE.descr(), |d| d == T::DTYPE, Some(dims))?;
        let shape = a.shape;
        let data =
            T::from_data(a.data).ok_or_else(|| self.corrupt(key, "dtype changed on decode"))?;
        Ok(Array { shape, data })
    }

    /// `key` stored exactly as `T`'s dtype, any shape.
    pub fn read_as_any<T: Element>(&mut self, key: &str) -> Result<Array<T>, NpzError> {
        let a = self.read_accepting(key, &T::DTYPE.descr(), |d| d == T::DTYPE, None)?;
        let shape = a.shape;
        let data =
            T::from_data(a.data).ok_or_else(|| self.corrupt(key, "dtype changed on decode"))?;
        Ok(Array { shape, data })
    }

    /// `key` (stored exactly as `T`'s dtype, shape `dims`) with only the frames (indices
    /// along the first axis) in `keep`, ascending: the entry is read as a stream and the
    /// other frames are never held in memory (the evaluation needs every 5th depth map of a
    /// clip, 47 of its 236 MB). The result has the shape `[keep.len(), dims[1..]]`. The same
    /// checks and errors as [`Self::read_as`], the entry's CRC included.
    pub fn read_frames<T: Element>(
        &mut self,
        key: &str,
        dims: &[Dim],
        keep: &[usize],
    ) -> Result<Array<T>, NpzError> {
        // Everything but a zip entry in C order is read whole, then picked.
        let picked = |this: &mut Self| -> Result<Array<T>, NpzError> {
            let a = this.read_as::<T>(key, dims)?;
            let frame: usize = a.shape.iter().skip(1).product();
            let mut shape = a.shape.clone();
            if let Some(first) = shape.first_mut() {
                *first = keep.len();
            }
            let mut data = Vec::with_capacity(keep.len() * frame);
            for &t in keep {
                let part = a.data.get(t * frame..(t + 1) * frame).ok_or_else(|| {
                    this.corrupt(key, format!("frame {t} asked for, {} stored", a.shape[0]))
                })?;
                data.extend_from_slice(part);
            }
            Ok(Array { shape, data })
        };
        if !self.contains(key) || !matches!(self.source, Source::Zip(_)) {
            return picked(self);
        }
        let name = npyz::npz::file_name_from_array_name(key);
        let header = {
            let Source::Zip(zip) = &mut self.source else {
                return picked(self);
            };
            guarded(|| {
                let mut entry = zip.by_name(&name).map_err(|e| e.to_string())?;
                let mut head = vec![0u8; 12];
                let mut got = 0;
                while got < head.len() {
                    match entry.read(&mut head[got..]).map_err(|e| e.to_string())? {
                        0 => break,
                        n => got += n,
                    }
                }
                head.truncate(got);
                let (pre, len) = npy_preamble(&head)?;
                let len = usize::try_from(len)
                    .unwrap_or(usize::MAX)
                    .min(MAX_NPY_HEADER + 1);
                head.resize(pre + len, 0);
                let at = got.min(head.len());
                entry
                    .read_exact(&mut head[at..])
                    .map_err(|e| format!("the .npy header is cut short: {e}"))?;
                Ok(head)
            })
            .map_err(|m| self.corrupt(key, m))?
        };
        let raw = self.parse_npy(key, EntryBytes::Plain(header))?;
        if raw.dtype != Some(T::DTYPE) {
            return Err(NpzError::WrongDtype {
                path: self.path.clone(),
                key: key.to_string(),
                expected: T::DTYPE.descr(),
                found: raw.descr,
            });
        }
        self.check_shape(key, &raw.shape, dims)?;
        if raw.fortran && raw.shape.len() > 1 {
            return picked(self);
        }
        let frames = raw.shape.first().copied().unwrap_or(0);
        if let Some(&t) = keep.iter().find(|&&t| t >= frames) {
            return Err(self.corrupt(key, format!("frame {t} asked for, {frames} stored")));
        }
        if keep.windows(2).any(|w| w[0] >= w[1]) {
            return Err(self.corrupt(key, "frames to keep are not ascending"));
        }
        let frame_elems: usize = raw.shape.iter().skip(1).product();
        let frame_bytes = frame_elems * T::SIZE;
        let data_start = raw.data_start;
        let Source::Zip(zip) = &mut self.source else {
            return picked(self);
        };
        let data = guarded(|| {
            let mut entry = zip.by_name(&name).map_err(|e| e.to_string())?;
            let short = |e: io::Error| format!("data cut short: {e}");
            io::copy(&mut (&mut entry).take(data_start as u64), &mut io::sink()).map_err(short)?;
            let mut out: Vec<T> = Vec::with_capacity(keep.len() * frame_elems);
            let mut buf = vec![0u8; frame_bytes];
            let mut next = keep.iter().peekable();
            for t in 0..frames {
                if next.peek() == Some(&&t) {
                    next.next();
                    entry.read_exact(&mut buf).map_err(short)?;
                    out.extend(buf.chunks_exact(T::SIZE).map(T::get_le));
                } else {
                    let skipped =
                        io::copy(&mut (&mut entry).take(frame_bytes as u64), &mut io::sink())
                            .map_err(short)?;
                    if skipped != frame_bytes as u64 {
                        return Err(format!("data cut short in frame {t}"));
                    }
                }
            }
            // To the end, so that the CRC check at end of stream runs.
            io::copy(&mut entry, &mut io::sink()).map_err(|e| e.to_string())?;
            Ok(out)
        })
        .map_err(|m| self.corrupt(key, m))?;
        let mut shape = raw.shape;
        shape[0] = keep.len();
        Ok(Array { shape, data })
    }

    /// `<f4` only.
    pub fn read_f32(&mut self, key: &str, dims: &[Dim]) -> Result<Array<f32>, NpzError> {
        self.read_as(key, dims)
    }

    /// `<u1` only.
    pub fn read_u8(&mut self, key: &str, dims: &[Dim]) -> Result<Array<u8>, NpzError> {
        self.read_as(key, dims)
    }

    /// `<i4` only.
    pub fn read_i32(&mut self, key: &str, dims: &[Dim]) -> Result<Array<i32>, NpzError> {
        self.read_as(key, dims)
    }

    /// `<f8`, or `<f4` widened to f64 (exactly).
    pub fn read_f64(&mut self, key: &str, dims: &[Dim]) -> Result<Array<f64>, NpzError> {
        let a = self.read_accepting(
            key,
            "<f8 or <f4",
            |d| matches!(d, Dtype::F32 | Dtype::F64),
            Some(dims),
        )?;
        let data = match a.data {
            ArrayData::F64(v) => v,
            ArrayData::F32(v) => v.into_iter().map(f64::from).collect(),
            _ => return Err(self.corrupt(key, "dtype changed on decode")),
        };
        Ok(Array {
            shape: a.shape,
            data,
        })
    }

    /// `<i4` or `<u4`, widened to i64 (index arrays).
    pub fn read_index(&mut self, key: &str, dims: &[Dim]) -> Result<Array<i64>, NpzError> {
        let a = self.read_accepting(
            key,
            "<i4 or <u4",
            |d| matches!(d, Dtype::I32 | Dtype::U32),
            Some(dims),
        )?;
        let data = match a.data {
            ArrayData::I32(v) => v.into_iter().map(i64::from).collect(),
            ArrayData::U32(v) => v.into_iter().map(i64::from).collect(),
            _ => return Err(self.corrupt(key, "dtype changed on decode")),
        };
        Ok(Array {
            shape: a.shape,
            data,
        })
    }

    /// `<i4`, `<u4` or `<i8`, as i64: index arrays from other tools (NumPy's default
    /// integer is `<i8`).
    pub fn read_indices(&mut self, key: &str, dims: &[Dim]) -> Result<Array<i64>, NpzError> {
        let a = self.read_accepting(
            key,
            "<i4, <u4 or <i8",
            |d| matches!(d, Dtype::I32 | Dtype::U32 | Dtype::I64),
            Some(dims),
        )?;
        let data = match a.data {
            ArrayData::I32(v) => v.into_iter().map(i64::from).collect(),
            ArrayData::U32(v) => v.into_iter().map(i64::from).collect(),
            ArrayData::I64(v) => v,
            _ => return Err(self.corrupt(key, "dtype changed on decode")),
        };
        Ok(Array {
            shape: a.shape,
            data,
        })
    }

    /// A `<U…` unicode string array.
    pub fn read_strings(&mut self, key: &str, dims: &[Dim]) -> Result<Array<String>, NpzError> {
        let a = self.read_accepting(
            key,
            "<U (unicode string)",
            |d| matches!(d, Dtype::Unicode(_)),
            Some(dims),
        )?;
        match a.data {
            ArrayData::Str(data) => Ok(Array {
                shape: a.shape,
                data,
            }),
            _ => Err(self.corrupt(key, "dtype changed on decode")),
        }
    }
}

fn decode_le<T: Element>(body: &[u8]) -> Vec<T> {
    // Large arrays (a clip's depth maps) on every core.
    if body.len() >= 1 << 22 {
        use rayon::prelude::*;
        return body.par_chunks_exact(T::SIZE).map(T::get_le).collect();
    }
    body.chunks_exact(T::SIZE).map(T::get_le).collect()
}

/// Reorders Fortran-order element bytes into C order.
fn fortran_to_c(body: &[u8], shape: &[usize], item: usize) -> Vec<u8> {
    let n: usize = shape.iter().product();
    let mut out = vec![0u8; body.len()];
    if n == 0 || item == 0 {
        return out;
    }
    let rank = shape.len();
    let mut fstride = vec![1usize; rank];
    for k in 1..rank {
        fstride[k] = fstride[k - 1] * shape[k - 1];
    }
    let mut idx = vec![0usize; rank];
    for c in 0..n {
        let f: usize = idx.iter().zip(&fstride).map(|(i, s)| i * s).sum();
        out[c * item..(c + 1) * item].copy_from_slice(&body[f * item..(f + 1) * item]);
        for k in (0..rank).rev() {
            idx[k] += 1;
            if idx[k] < shape[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    out
}

/// Per-entry compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// No compression (fastest to write and read).
    Stored,
    /// Deflate at this level (1 = fastest … 9 = smallest).
    Deflate(u8),
}

/// Writes an npz archive to `PATH.partial`, renamed to `PATH` on [`finish`](Self::finish).
pub struct NpzWriter {
    path: PathBuf,
    partial: PathBuf,
    zip: Option<ZipWriter<BufWriter<File>>>,
    keys: Vec<String>,
    buf: Vec<u8>,
    /// Set when an entry was cut short ([`NpzWriter::write_pieces`]): the archive cannot
    /// be finished.
    poisoned: Option<String>,
}

impl std::fmt::Debug for NpzWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NpzWriter")
            .field("path", &self.path)
            .field("keys", &self.keys)
            .finish()
    }
}

/// Bytes converted per write call.
const WRITE_CHUNK: usize = 1 << 16;

impl NpzWriter {
    /// Starts a new archive (replacing `path` on success).
    pub fn create(path: impl AsRef<Path>) -> Result<Self, NpzError> {
        let path = path.as_ref().to_path_buf();
        let mut partial = path.clone().into_os_string();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let file = File::create(&partial).map_err(|source| NpzError::Io {
            op: "create",
            path: path.clone(),
            source,
        })?;
        Ok(NpzWriter {
            path,
            partial,
            zip: Some(ZipWriter::new(BufWriter::with_capacity(1 << 20, file))),
            keys: Vec::new(),
            buf: Vec::with_capacity(WRITE_CHUNK * 8),
            poisoned: None,
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn invalid(&self, key: &str, message: impl Into<String>) -> NpzError {
        NpzError::InvalidArray {
            path: self.path.clone(),
            key: key.to_string(),
            message: message.into(),
        }
    }

    fn io(&self, op: &'static str, source: io::Error) -> NpzError {
        NpzError::Io {
            op,
            path: self.path.clone(),
            source,
        }
    }

    /// Starts entry `key.npy` and writes its `.npy` header.
    fn begin(
        &mut self,
        key: &str,
        dtype: Dtype,
        shape: &[usize],
        len: usize,
        compression: Compression,
    ) -> Result<(), NpzError> {
        if key.is_empty() {
            return Err(self.invalid(key, "empty key"));
        }
        if self.keys.iter().any(|k| k == key) {
            return Err(self.invalid(key, "key written twice"));
        }
        let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        if n != Some(len) {
            return Err(self.invalid(
                key,
                format!("shape {shape:?} does not match the data length {len}"),
            ));
        }
        let header = npy_header(dtype, shape);
        let nbytes = dtype
            .item_size()
            .and_then(|s| s.checked_mul(len))
            .and_then(|b| b.checked_add(header.len()))
            .ok_or_else(|| self.invalid(key, "array too large"))?;
        // A fixed timestamp: the same arrays always give the same bytes (reproducible bundles).
        let mut opts = FileOptions::default()
            .large_file(nbytes as u64 >= u64::from(u32::MAX))
            .last_modified_time(zip::DateTime::default());
        opts = match compression {
            Compression::Stored => opts.compression_method(CompressionMethod::Stored),
            Compression::Deflate(level) => opts
                .compression_method(CompressionMethod::Deflated)
                .compression_level(Some(i32::from(level.clamp(1, 9)))),
        };
        let name = npyz::npz::file_name_from_array_name(key);
        let path = self.path.clone();
        let zip = self.zip.as_mut().ok_or_else(|| NpzError::InvalidArray {
            path,
            key: key.to_string(),
            message: "writer already finished".into(),
        })?;
        zip.start_file(name, opts).map_err(|e| NpzError::Io {
            op: "write",
            path: self.path.clone(),
            source: zip_io(e),
        })?;
        zip.write_all(&header).map_err(|e| NpzError::Io {
            op: "write",
            path: self.path.clone(),
            source: e,
        })?;
        self.keys.push(key.to_string());
        Ok(())
    }

    fn flush_buf(&mut self) -> Result<(), NpzError> {
        let r = match self.zip.as_mut() {
            Some(zip) => zip.write_all(&self.buf),
            None => Ok(()),
        };
        self.buf.clear();
        r.map_err(|e| self.io("write", e))
    }

    /// Writes a numeric array of any shape (`[]` for a scalar).
    pub fn write<T: Element>(
        &mut self,
        key: &str,
        shape: &[usize],
        data: &[T],
        compression: Compression,
    ) -> Result<(), NpzError> {
        self.begin(key, T::DTYPE, shape, data.len(), compression)?;
        self.put_elements(data)
    }

    /// Appends elements to the current entry, little-endian, [`WRITE_CHUNK`] at a time.
    fn put_elements<T: Element>(&mut self, data: &[T]) -> Result<(), NpzError> {
        for chunk in data.chunks(WRITE_CHUNK) {
            self.buf.clear();
            for &x in chunk {
                x.put_le(&mut self.buf);
            }
            self.flush_buf()?;
        }
        Ok(())
    }

    /// Writes a numeric array whose data arrive in pieces (a long clip's vertices, one
    /// batch of frames at a time, without ever holding the whole array): `pieces` yields
    /// the elements in C order; an `Err` piece stops the write with that error, and pieces
    /// that do not add up to `shape` are an error. After an error the archive is unusable
    /// (drop it: the final path is never created).
    pub fn write_pieces<T, I>(
        &mut self,
        key: &str,
        shape: &[usize],
        pieces: I,
        compression: Compression,
    ) -> Result<(), NpzError>
    where
        T: Element,
        I: IntoIterator<Item = Result<Vec<T>, NpzError>>,
    {
        let len = shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or_else(|| self.invalid(key, format!("shape {shape:?} is too large")))?;
        self.begin(key, T::DTYPE, shape, len, compression)?;
        let mut written = 0usize;
        for piece in pieces {
            let piece = match piece {
                Ok(p) => p,
                Err(e) => {
                    self.poisoned = Some(key.to_string());
                    return Err(e);
                }
            };
            written = written.saturating_add(piece.len());
            if written > len {
                break;
            }
            if let Err(e) = self.put_elements(&piece) {
                self.poisoned = Some(key.to_string());
                return Err(e);
            }
        }
        if written != len {
            // The entry is cut short: the archive may not be finished.
            self.poisoned = Some(key.to_string());
            return Err(self.invalid(
                key,
                format!(
                    "shape {shape:?} holds {len} elements, the pieces gave {}",
                    if written > len {
                        format!("more than {len}")
                    } else {
                        written.to_string()
                    }
                ),
            ));
        }
        Ok(())
    }

    /// Writes a 0-d scalar.
    pub fn write_scalar<T: Element>(&mut self, key: &str, value: T) -> Result<(), NpzError> {
        self.write(key, &[], &[value], Compression::Stored)
    }

    /// Writes a `<U…` unicode string array (width = the longest string, at least 1).
    pub fn write_strings<S: AsRef<str>>(
        &mut self,
        key: &str,
        shape: &[usize],
        data: &[S],
        compression: Compression,
    ) -> Result<(), NpzError> {
        let width = data
            .iter()
            .map(|s| s.as_ref().chars().count())
            .max()
            .unwrap_or(0)
            .max(1);
        self.begin(key, Dtype::Unicode(width), shape, data.len(), compression)?;
        for s in data {
            let mut count = 0;
            for c in s.as_ref().chars() {
                self.buf.extend_from_slice(&u32::from(c).to_le_bytes());
                count += 1;
            }
            self.buf.resize(self.buf.len() + 4 * (width - count), 0);
            if self.buf.len() >= WRITE_CHUNK * 4 {
                self.flush_buf()?;
            }
        }
        self.flush_buf()
    }

    /// Writes an [`NpzArray`] in its own dtype.
    pub fn write_array(
        &mut self,
        key: &str,
        array: &NpzArray,
        compression: Compression,
    ) -> Result<(), NpzError> {
        let s = &array.shape;
        match &array.data {
            ArrayData::F32(v) => self.write(key, s, v, compression),
            ArrayData::F64(v) => self.write(key, s, v, compression),
            ArrayData::U8(v) => self.write(key, s, v, compression),
            ArrayData::I32(v) => self.write(key, s, v, compression),
            ArrayData::U32(v) => self.write(key, s, v, compression),
            ArrayData::I64(v) => self.write(key, s, v, compression),
            ArrayData::Str(v) => self.write_strings(key, s, v, compression),
        }
    }

    /// Completes the archive and moves it to its final path.
    pub fn finish(mut self) -> Result<(), NpzError> {
        if let Some(key) = self.poisoned.clone() {
            return Err(self.invalid(
                &key,
                "this entry's write failed: the archive is not finished",
            ));
        }
        let Some(mut zip) = self.zip.take() else {
            return Ok(());
        };
        // The file is closed (end of this block) before it is renamed.
        {
            let file = zip.finish().map_err(|e| self.io("write", zip_io(e)))?;
            let file = file
                .into_inner()
                .map_err(|e| self.io("write", e.into_error()))?;
            file.sync_all().map_err(|e| self.io("write", e))?;
        }
        std::fs::rename(&self.partial, &self.path).map_err(|e| self.io("rename", e))?;
        Ok(())
    }
}

impl Drop for NpzWriter {
    fn drop(&mut self) {
        if let Some(zip) = self.zip.take() {
            // Not finished: drop the zip writer first (closing the file), then remove it.
            drop(zip);
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}

fn zip_io(e: zip::result::ZipError) -> io::Error {
    match e {
        zip::result::ZipError::Io(e) => e,
        other => io::Error::other(other.to_string()),
    }
}

/// A `.npy` 1.0 header (2.0 if it would not fit), padded to a multiple of 64 bytes.
fn npy_header(dtype: Dtype, shape: &[usize]) -> Vec<u8> {
    let shape_txt = match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    };
    let mut dict = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape_txt}, }}",
        dtype.descr()
    );
    let (version, pre) = if dict.len() + 11 <= usize::from(u16::MAX) {
        (1u8, 10)
    } else {
        (2u8, 12)
    };
    let total = (pre + dict.len() + 1).div_ceil(64) * 64;
    while pre + dict.len() + 1 < total {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"\x93NUMPY");
    out.push(version);
    out.push(0);
    if version == 1 {
        out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&(dict.len() as u32).to_le_bytes());
    }
    out.extend_from_slice(dict.as_bytes());
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn sample() -> Vec<(String, NpzArray)> {
        let a = |shape: Vec<usize>, data| NpzArray { shape, data };
        vec![
            (
                "f32".into(),
                a(
                    vec![2, 3],
                    ArrayData::F32(vec![1.5, -2.0, f32::NAN, f32::INFINITY, 0.0, -0.0]),
                ),
            ),
            (
                "f64".into(),
                a(
                    vec![3],
                    ArrayData::F64(vec![std::f64::consts::PI, 1e-300, -7.0]),
                ),
            ),
            (
                "u8".into(),
                a(vec![2, 2, 2], ArrayData::U8((0..8).collect())),
            ),
            (
                "i32".into(),
                a(vec![4], ArrayData::I32(vec![i32::MIN, -1, 0, i32::MAX])),
            ),
            (
                "u32".into(),
                a(vec![2, 1], ArrayData::U32(vec![0, u32::MAX])),
            ),
            ("scalar".into(), a(vec![], ArrayData::F64(vec![2.5]))),
            ("empty".into(), a(vec![0, 3], ArrayData::F32(vec![]))),
            (
                "names".into(),
                a(
                    vec![3],
                    ArrayData::Str(vec!["pelvis".into(), "".into(), "épaule→ü".into()]),
                ),
            ),
            ("no_names".into(), a(vec![0], ArrayData::Str(vec![]))),
        ]
    }

    /// Frames read as a stream equal the whole array's frames, stored or deflated; frames
    /// out of range or not ascending are errors naming the key, as is a wrong shape; a
    /// corrupted byte in a frame that is skipped still fails the entry's CRC.
    #[test]
    fn frames_read_as_a_stream_are_the_whole_arrays_frames() {
        let dir = tempfile::tempdir().unwrap();
        let (t, h, w) = (7, 3, 5);
        let data: Vec<f32> = (0..t * h * w).map(|i| (i as f32 * 0.37).sin()).collect();
        let mask: Vec<u8> = (0..t * h * w).map(|i| (i % 3) as u8).collect();
        let dims = [Dim::Is(t), Dim::Is(h), Dim::Is(w)];
        for (name, c) in [
            ("stored.npz", Compression::Stored),
            ("deflated.npz", Compression::Deflate(6)),
        ] {
            let path = dir.path().join(name);
            let mut wr = NpzWriter::create(&path).unwrap();
            wr.write("depth", &[t, h, w], &data, c).unwrap();
            wr.write("person", &[t, h, w], &mask, c).unwrap();
            wr.finish().unwrap();
            let mut r = NpzReader::open(&path).unwrap();
            for keep in [vec![], vec![0], vec![0, 5], vec![1, 2, 6], (0..t).collect()] {
                let a = r.read_frames::<f32>("depth", &dims, &keep).unwrap();
                let b = r.read_frames::<u8>("person", &dims, &keep).unwrap();
                assert_eq!(a.shape, vec![keep.len(), h, w]);
                let want: Vec<f32> = keep
                    .iter()
                    .flat_map(|&k| data[k * h * w..(k + 1) * h * w].iter().copied())
                    .collect();
                let want_m: Vec<u8> = keep
                    .iter()
                    .flat_map(|&k| mask[k * h * w..(k + 1) * h * w].iter().copied())
                    .collect();
                assert_eq!(a.data, want, "{name} {keep:?}");
                assert_eq!(b.data, want_m, "{name} {keep:?}");
            }
            let e = r
                .read_frames::<f32>("depth", &dims, &[7])
                .unwrap_err()
                .to_string();
            assert!(e.contains("depth") && e.contains("frame 7"), "{e}");
            let e = r
                .read_frames::<f32>("depth", &dims, &[3, 1])
                .unwrap_err()
                .to_string();
            assert!(e.contains("ascending"), "{e}");
            let bad = [Dim::Is(t), Dim::Is(h + 1), Dim::Is(w)];
            let e = r.read_frames::<f32>("depth", &bad, &[0]).unwrap_err();
            assert!(matches!(e, NpzError::WrongShape { .. }), "{e}");
            let e = r.read_frames::<u8>("depth", &dims, &[0]).unwrap_err();
            assert!(matches!(e, NpzError::WrongDtype { .. }), "{e}");
        }
        // A flipped byte in the last frame of a stored entry: frame 0 alone still reads the
        // whole entry, and the CRC says it is corrupt.
        let path = dir.path().join("stored.npz");
        let mut bytes = std::fs::read(&path).unwrap();
        let needle: Vec<u8> = data[t * h * w - 1].to_le_bytes().to_vec();
        let at = bytes
            .windows(4)
            .position(|x| x == needle.as_slice())
            .unwrap();
        bytes[at] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let mut r = NpzReader::open(&path).unwrap();
        let e = r
            .read_frames::<f32>("depth", &dims, &[0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth"), "{e}");
    }

    /// An array written in pieces gives the same bytes as written whole; pieces that fall
    /// short, run over or fail leave no archive, and the archive cannot be finished.
    #[test]
    fn npz_written_in_pieces_is_byte_identical_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let data: Vec<f32> = (0..(3 * 70_001)).map(|i| (i as f32).sin()).collect();
        let whole = dir.path().join("whole.npz");
        let mut w = NpzWriter::create(&whole).unwrap();
        w.write("v", &[3, 70_001], &data, Compression::Deflate(1))
            .unwrap();
        w.finish().unwrap();
        let pieces = dir.path().join("pieces.npz");
        let mut w = NpzWriter::create(&pieces).unwrap();
        let cuts = [0, 5, 70_000, 140_003, data.len()];
        w.write_pieces(
            "v",
            &[3, 70_001],
            cuts.windows(2).map(|c| Ok(data[c[0]..c[1]].to_vec())),
            Compression::Deflate(1),
        )
        .unwrap();
        w.finish().unwrap();
        assert_eq!(
            std::fs::read(&whole).unwrap(),
            std::fs::read(&pieces).unwrap()
        );

        let bad = dir.path().join("bad.npz");
        for (case, pieces, want) in [
            ("short", vec![Ok(vec![1.0f32; 5])], "the pieces gave 5"),
            (
                "long",
                vec![Ok(vec![1.0; 4]), Ok(vec![1.0; 4])],
                "more than 6",
            ),
            (
                "failed",
                vec![
                    Ok(vec![1.0; 2]),
                    Err(NpzError::InvalidArray {
                        path: bad.clone(),
                        key: "v".into(),
                        message: "frame 1 is not finite".into(),
                    }),
                ],
                "frame 1 is not finite",
            ),
        ] {
            let mut w = NpzWriter::create(&bad).unwrap();
            let e = w
                .write_pieces("v", &[2, 3], pieces, Compression::Stored)
                .unwrap_err()
                .to_string();
            assert!(e.contains(want) && e.contains("bad.npz"), "{case}: {e}");
            let e = w.finish().unwrap_err().to_string();
            assert!(e.contains("not finished"), "{case}: {e}");
            assert!(!bad.exists(), "{case}");
            assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "{case}");
        }
    }

    fn write_sample(path: &Path) {
        let mut w = NpzWriter::create(path).unwrap();
        for (i, (k, a)) in sample().iter().enumerate() {
            let c = if i % 2 == 0 {
                Compression::Stored
            } else {
                Compression::Deflate(6)
            };
            w.write_array(k, a, c).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn npz_every_dtype_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("all.npz");
        write_sample(&path);
        assert!(!dir.path().join("all.npz.partial").exists());
        let mut r = NpzReader::open(&path).unwrap();
        let keys: Vec<String> = sample().into_iter().map(|(k, _)| k).collect();
        assert_eq!(r.keys(), &keys[..]);
        let back = r.read_all().unwrap();
        for ((k1, a1), (k2, a2)) in sample().iter().zip(&back) {
            assert_eq!(k1, k2);
            assert_eq!(a1.shape, a2.shape, "{k1}");
            match (&a1.data, &a2.data) {
                (ArrayData::F32(x), ArrayData::F32(y)) => {
                    let xb: Vec<u32> = x.iter().map(|v| v.to_bits()).collect();
                    let yb: Vec<u32> = y.iter().map(|v| v.to_bits()).collect();
                    assert_eq!(xb, yb, "{k1}");
                }
                _ => assert_eq!(a1.data, a2.data, "{k1}"),
            }
        }
        // Typed readers.
        let f = r.read_f32("f32", &[Dim::Is(2), Dim::Any("N")]).unwrap();
        assert_eq!(f.shape, vec![2, 3]);
        let w = r.read_f64("f32", &[Dim::Any("A"), Dim::Is(3)]).unwrap();
        assert_eq!(w.data[0], 1.5);
        let s = r.read_f64("scalar", &[]).unwrap();
        assert_eq!(s.data, vec![2.5]);
        let idx = r.read_index("u32", &[Dim::Any("N"), Dim::Is(1)]).unwrap();
        assert_eq!(idx.data, vec![0, i64::from(u32::MAX)]);
        let names = r.read_strings("names", &[Dim::Is(3)]).unwrap();
        assert_eq!(names.data[2], "épaule→ü");
    }

    #[test]
    fn npz_checks_dtype_rank_shape_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("all.npz");
        write_sample(&path);
        let mut r = NpzReader::open(&path).unwrap();
        let e = r.read_f32("f64", &[Dim::Is(3)]).unwrap_err();
        assert!(matches!(e, NpzError::WrongDtype { .. }), "{e}");
        let m = e.to_string();
        assert!(
            m.contains("\"f64\"") && m.contains("<f4") && m.contains("<f8"),
            "{m}"
        );
        assert!(m.ends_with(&path.display().to_string()), "{m}");
        let e = r.read_f32("f32", &[Dim::Any("N")]).unwrap_err();
        assert!(matches!(e, NpzError::WrongRank { .. }), "{e}");
        let e = r.read_f32("f32", &[Dim::Any("A"), Dim::Is(4)]).unwrap_err();
        assert!(
            e.to_string()
                .contains("expected shape [2, 4], found [2, 3]"),
            "{e}"
        );
        let e = r.read_f32("nope", &[]).unwrap_err();
        assert!(matches!(e, NpzError::MissingKey { .. }), "{e}");
        assert!(e.to_string().contains("\"nope\""), "{e}");
    }

    #[test]
    fn npz_writer_rejects_bad_input_and_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.npz");
        let mut w = NpzWriter::create(&path).unwrap();
        let e = w.write("x", &[2, 2], &[1.0f32, 2.0, 3.0], Compression::Stored);
        assert!(matches!(e, Err(NpzError::InvalidArray { .. })));
        w.write("y", &[1], &[1u8], Compression::Stored).unwrap();
        assert!(w.write("y", &[1], &[1u8], Compression::Stored).is_err());
        drop(w);
        assert!(!path.exists());
        assert!(!dir.path().join("bad.npz.partial").exists());
    }

    #[test]
    fn npz_reads_fortran_order() {
        // A 2×3 f32 array [[0,1,2],[3,4,5]] stored in Fortran order: 0 3 1 4 2 5.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.npz");
        let mut npy = npy_header(Dtype::F32, &[2, 3]);
        let txt = String::from_utf8(npy[10..].to_vec()).unwrap();
        let txt = txt.replace("'fortran_order': False", "'fortran_order': True ");
        npy.truncate(10);
        npy.extend_from_slice(txt.as_bytes());
        for v in [0f32, 3.0, 1.0, 4.0, 2.0, 5.0] {
            npy.extend_from_slice(&v.to_le_bytes());
        }
        let mut zip = ZipWriter::new(File::create(&path).unwrap());
        zip.start_file("a.npy", FileOptions::default()).unwrap();
        zip.write_all(&npy).unwrap();
        zip.finish().unwrap();
        let mut r = NpzReader::open(&path).unwrap();
        let a = r.read_f32("a", &[Dim::Is(2), Dim::Is(3)]).unwrap();
        assert_eq!(a.data, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn npz_not_a_zip_and_truncated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.npz");
        std::fs::write(&path, b"hello world, not a zip").unwrap();
        assert!(matches!(
            NpzReader::open(&path),
            Err(NpzError::NotAnNpz { .. })
        ));
        std::fs::write(&path, b"").unwrap();
        assert!(matches!(
            NpzReader::open(&path),
            Err(NpzError::NotAnNpz { .. })
        ));
        write_sample(&path);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = NpzReader::open(&path).unwrap_err();
        assert!(matches!(e, NpzError::Corrupt { .. }), "{e}");
    }

    #[test]
    fn npz_damaged_npy_headers_with_valid_crc_never_panic() {
        use rand::{Rng, SeedableRng};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.npz");
        let mut good = npy_header(Dtype::F32, &[4, 10, 3]);
        for i in 0..120 {
            good.extend_from_slice(&(i as f32).to_le_bytes());
        }
        let mut good_u = npy_header(Dtype::Unicode(3), &[2]);
        good_u.extend_from_slice(&[b'a', 0, 0, 0].repeat(6));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for round in 0..400 {
            let mut bad = if round % 2 == 0 {
                good.clone()
            } else {
                good_u.clone()
            };
            for _ in 0..rng.random_range(1..=4) {
                let i = rng.random_range(0..bad.len().min(80));
                bad[i] = match rng.random_range(0..4) {
                    0 => rng.random(),
                    1 => b"0123456789"[rng.random_range(0..10)],
                    2 => b"(),' <>UfiO"[rng.random_range(0..11)],
                    _ => bad[i] ^ 0x20,
                };
            }
            if round % 7 == 0 {
                bad.truncate(rng.random_range(0..bad.len()));
            }
            let mut zip = ZipWriter::new(File::create(&path).unwrap());
            zip.start_file("a.npy", FileOptions::default()).unwrap();
            zip.write_all(&bad).unwrap();
            zip.finish().unwrap();
            let mut r = NpzReader::open(&path).unwrap();
            let _ = r.read("a");
            let _ = r.read_f32("a", &[Dim::Any("T"), Dim::Any("V"), Dim::Is(3)]);
            let _ = r.read_strings("a", &[Dim::Any("N")]);
        }
    }

    /// Manual check against NumPy: `MESHMIMIC_NPZ_PY=1 cargo test -p meshmimic-core npz_numpy`
    /// (needs python3 with numpy; skipped otherwise).
    #[test]
    fn npz_numpy_interop() {
        if std::env::var_os("MESHMIMIC_NPZ_PY").is_none() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("all.npz");
        write_sample(&path);
        let script = r#"
import sys, numpy as np
d = np.load(sys.argv[1])
assert d['f32'].dtype == np.float32 and d['f32'].shape == (2, 3)
assert d['f32'][0, 0] == 1.5 and np.isnan(d['f32'][0, 2]) and np.isinf(d['f32'][1, 0])
assert d['f64'].dtype == np.float64 and d['f64'][0] == np.pi
assert d['u8'].dtype == np.uint8 and d['u8'].shape == (2, 2, 2) and d['u8'][1, 1, 1] == 7
assert d['i32'].dtype == np.int32 and d['i32'][0] == -2**31
assert d['u32'].dtype == np.uint32 and d['u32'][1, 0] == 2**32 - 1
assert d['scalar'].shape == () and float(d['scalar']) == 2.5
assert d['empty'].shape == (0, 3)
assert list(d['names']) == ['pelvis', '', 'épaule→ü'], d['names']
assert d['no_names'].shape == (0,)
np.savez(sys.argv[2], a=np.arange(6, dtype=np.float32).reshape(2, 3),
         s=np.array(['left_hip', 'x']), k=np.float64(3.25),
         f=np.asfortranarray(np.arange(6, dtype=np.int32).reshape(2, 3)))
np.savez_compressed(sys.argv[3], m=(np.arange(24) % 2).astype(np.uint8).reshape(2, 3, 4))
"#;
        let out = dir.path().join("np.npz");
        let outc = dir.path().join("npc.npz");
        let st = std::process::Command::new("python3")
            .arg("-c")
            .arg(script)
            .arg(&path)
            .arg(&out)
            .arg(&outc)
            .status()
            .unwrap();
        assert!(st.success());
        let mut r = NpzReader::open(&out).unwrap();
        let a = r.read_f32("a", &[Dim::Is(2), Dim::Is(3)]).unwrap();
        assert_eq!(a.data, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let s = r.read_strings("s", &[Dim::Is(2)]).unwrap();
        assert_eq!(s.data, vec!["left_hip".to_string(), "x".to_string()]);
        assert_eq!(r.read_f64("k", &[]).unwrap().data, vec![3.25]);
        assert_eq!(
            r.read_i32("f", &[Dim::Is(2), Dim::Is(3)]).unwrap().data,
            vec![0, 1, 2, 3, 4, 5]
        );
        let mut r = NpzReader::open(&outc).unwrap();
        let m = r
            .read_u8("m", &[Dim::Is(2), Dim::Is(3), Dim::Is(4)])
            .unwrap();
        assert_eq!(m.data[1], 1);
    }

    /// Found by tests/fuzz.rs: an entry whose zip header declares 4 GiB made the reader
    /// reserve 256 MiB up front for a 100-byte file; the reservation is now bounded by the
    /// bytes stored (and 16 MiB), and the claim is a Corrupt error naming the key.
    #[test]
    fn npz_huge_declared_entry_size_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.npz");
        let mut npy = npy_header(Dtype::F32, &[2]);
        npy.extend_from_slice(&[0u8; 8]);
        let mut zip = ZipWriter::new(File::create(&path).unwrap());
        let stored = FileOptions::default().compression_method(CompressionMethod::Stored);
        zip.start_file("a.npy", stored).unwrap();
        zip.write_all(&npy).unwrap();
        zip.finish().unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let cd = bytes.windows(4).position(|w| w == b"PK\x01\x02").unwrap();
        bytes[cd + 24..cd + 28].copy_from_slice(&0xffff_fffeu32.to_le_bytes());
        let mut r = NpzReader::from_bytes(&path, bytes).unwrap();
        let e = r.read("a").unwrap_err();
        assert!(matches!(e, NpzError::Corrupt { .. }), "{e}");
        let want = format!(
            "entry holds {} bytes, its zip header says 4294967294",
            npy.len()
        );
        assert!(e.to_string().contains(&want), "{e}");
    }

    /// Found by tests/fuzz.rs (a hang): 1199 `[` inserted into a header made npyz's
    /// header parser backtrack exponentially (2× per level); deep nesting and headers
    /// over NumPy's 10 000 bytes are now Corrupt errors before it runs.
    #[test]
    fn npz_deeply_nested_or_huge_header_is_an_error_not_a_hang() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("n.npz");
        let npy = |extra: &str| {
            let dict =
                format!("{{'descr': '<f4', 'fortran_order': False, 'shape': (1,), {extra}}}\n");
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
            b.extend_from_slice(dict.as_bytes());
            b.extend_from_slice(&1f32.to_le_bytes());
            b
        };
        let deep = format!("'x': {}", "[".repeat(40));
        let long = format!("'x': '{}'", " ".repeat(MAX_NPY_HEADER));
        for (extra, want) in [
            (deep.as_str(), "nests brackets 41 deep, expected at most 6"),
            (long.as_str(), "expected at most 10000 (NumPy's limit)"),
        ] {
            let mut zip = ZipWriter::new(File::create(&path).unwrap());
            zip.start_file("a.npy", FileOptions::default()).unwrap();
            zip.write_all(&npy(extra)).unwrap();
            zip.finish().unwrap();
            let e = NpzReader::open(&path).unwrap().read("a").unwrap_err();
            assert!(matches!(e, NpzError::Corrupt { .. }), "{e}");
            assert!(e.to_string().contains(want), "{e}");
        }
    }
}
