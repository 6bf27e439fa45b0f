//! A minimal Python pickle writer: just what `motion_gmr.pkl` needs (a dict of floats,
//! strings, lists of strings and real `numpy.ndarray`s of float64).
//!
//! The stream is protocol 3: protocol-2 opcodes plus `BINBYTES` for the raw array bytes
//! (protocol 2 has no bytes opcode; NumPy itself goes through `_codecs.encode` there). Any
//! Python 3 unpickler reads it. Arrays are emitted the way `pickle.dumps(a, protocol=3)`
//! does, without memo opcodes:
//!
//! ```text
//! numpy.core.multiarray._reconstruct(numpy.ndarray, (0,), b'b')
//!   BUILD (1, shape, numpy.dtype('f8', False, True) BUILD (3, '<', None, None, None, -1, -1, 0),
//!          False, <raw little-endian bytes>)
//! ```
//!
//! `numpy.core.multiarray` is the NumPy 1.x module path; NumPy 2 maps it to
//! `numpy._core.multiarray` when unpickling, so both read the file.

/// Why a value cannot be pickled by this writer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PickleError {
    #[error("{what} of {len} bytes is too large for a 4-byte pickle length")]
    TooLarge { what: &'static str, len: usize },
    #[error("array shape {shape:?} does not hold {len} values")]
    ShapeMismatch { shape: Vec<usize>, len: usize },
}

/// Appends pickle opcodes to a byte buffer. Call [`proto`](Self::proto) first and
/// [`stop`](Self::stop) last.
#[derive(Debug, Default)]
pub struct PickleWriter {
    buf: Vec<u8>,
}

fn len_u32(what: &'static str, len: usize) -> Result<u32, PickleError> {
    u32::try_from(len).map_err(|_| PickleError::TooLarge { what, len })
}

impl PickleWriter {
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes written so far.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// `PROTO 3`.
    pub fn proto(&mut self) {
        self.buf.extend_from_slice(&[0x80, 3]);
    }

    /// `STOP`.
    pub fn stop(&mut self) {
        self.buf.push(b'.');
    }

    pub fn mark(&mut self) {
        self.buf.push(b'(');
    }

    pub fn empty_dict(&mut self) {
        self.buf.push(b'}');
    }

    /// Adds the key/value pairs pushed since the last mark to the dict below it.
    pub fn setitems(&mut self) {
        self.buf.push(b'u');
    }

    pub fn empty_list(&mut self) {
        self.buf.push(b']');
    }

    /// Appends the items pushed since the last mark to the list below it.
    pub fn appends(&mut self) {
        self.buf.push(b'e');
    }

    /// Builds a tuple of the items pushed since the last mark.
    pub fn tuple(&mut self) {
        self.buf.push(b't');
    }

    /// Builds a tuple of the top 1..=3 items (`TUPLE1`..`TUPLE3`).
    pub fn tuple_n(&mut self, n: u8) {
        debug_assert!((1..=3).contains(&n));
        self.buf.push(0x84 + n.clamp(1, 3));
    }

    pub fn none(&mut self) {
        self.buf.push(b'N');
    }

    pub fn boolean(&mut self, b: bool) {
        self.buf.push(if b { 0x88 } else { 0x89 });
    }

    /// An int in the smallest of `BININT1`, `BININT2`, `BININT` (4-byte signed).
    pub fn int(&mut self, v: i32) {
        if let Ok(b) = u8::try_from(v) {
            self.buf.extend_from_slice(&[b'K', b]);
        } else if let Ok(s) = u16::try_from(v) {
            self.buf.push(b'M');
            self.buf.extend_from_slice(&s.to_le_bytes());
        } else {
            self.buf.push(b'J');
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// `BINFLOAT` (8-byte big-endian double).
    pub fn float(&mut self, v: f64) {
        self.buf.push(b'G');
        self.buf.extend_from_slice(&v.to_be_bytes());
    }

    /// `BINUNICODE` (UTF-8, 4-byte length).
    pub fn unicode(&mut self, s: &str) -> Result<(), PickleError> {
        let n = len_u32("string", s.len())?;
        self.buf.push(b'X');
        self.buf.extend_from_slice(&n.to_le_bytes());
        self.buf.extend_from_slice(s.as_bytes());
        Ok(())
    }

    /// `BINBYTES` (4-byte length; protocol 3).
    pub fn bytes(&mut self, b: &[u8]) -> Result<(), PickleError> {
        let n = len_u32("bytes", b.len())?;
        self.buf.push(b'B');
        self.buf.extend_from_slice(&n.to_le_bytes());
        self.buf.extend_from_slice(b);
        Ok(())
    }

    /// `GLOBAL module name`.
    pub fn global(&mut self, module: &str, name: &str) {
        self.buf.push(b'c');
        self.buf.extend_from_slice(module.as_bytes());
        self.buf.push(b'\n');
        self.buf.extend_from_slice(name.as_bytes());
        self.buf.push(b'\n');
    }

    /// `REDUCE`: calls the callable below the top with the top (a tuple).
    pub fn reduce(&mut self) {
        self.buf.push(b'R');
    }

    /// `BUILD`: sets the state (top) of the object below it.
    pub fn build(&mut self) {
        self.buf.push(b'b');
    }

    /// A list of strings.
    pub fn str_list<S: AsRef<str>>(&mut self, items: &[S]) -> Result<(), PickleError> {
        self.empty_list();
        if !items.is_empty() {
            self.mark();
            for s in items {
                self.unicode(s.as_ref())?;
            }
            self.appends();
        }
        Ok(())
    }

    /// A C-order `numpy.ndarray` of dtype float64 (`<f8`).
    pub fn ndarray_f64(&mut self, shape: &[usize], data: &[f64]) -> Result<(), PickleError> {
        let count = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        if count != Some(data.len()) {
            return Err(PickleError::ShapeMismatch {
                shape: shape.to_vec(),
                len: data.len(),
            });
        }
        let dims: Vec<i32> = shape
            .iter()
            .map(|&d| {
                i32::try_from(d).map_err(|_| PickleError::TooLarge {
                    what: "array dimension",
                    len: d,
                })
            })
            .collect::<Result<_, _>>()?;
        let mut raw = Vec::with_capacity(data.len() * 8);
        for v in data {
            raw.extend_from_slice(&v.to_le_bytes());
        }
        len_u32("array data", raw.len())?;

        self.global("numpy.core.multiarray", "_reconstruct");
        self.global("numpy", "ndarray");
        self.int(0);
        self.tuple_n(1);
        self.bytes(b"b")?;
        self.tuple_n(3);
        self.reduce();
        // State: (version 1, shape, dtype, is_fortran False, raw bytes).
        self.mark();
        self.int(1);
        self.mark();
        for d in dims {
            self.int(d);
        }
        self.tuple();
        self.global("numpy", "dtype");
        self.unicode("f8")?;
        self.boolean(false);
        self.boolean(true);
        self.tuple_n(3);
        self.reduce();
        // dtype state: (3, '<', None, None, None, -1, -1, 0).
        self.mark();
        self.int(3);
        self.unicode("<")?;
        self.none();
        self.none();
        self.none();
        self.int(-1);
        self.int(-1);
        self.int(0);
        self.tuple();
        self.build();
        self.boolean(false);
        self.bytes(&raw)?;
        self.tuple();
        self.build();
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// `pickle.dumps(np.array([1.0]), protocol=3)` from NumPy 2.4 with its memo opcodes
    /// (`BINPUT`/`BINGET`) removed, `numpy._core` written as `numpy.core`, the two
    /// `SHORT_BINBYTES` as `BINBYTES` and the shape tuple as `MARK … TUPLE`; checked to load
    /// with `pickle.loads` under NumPy 2.4 and 1.26.
    const NUMPY_ONE: &[u8] = b"\x80\x03cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\n\
K\x00\x85B\x01\x00\x00\x00b\x87R(K\x01(K\x01tcnumpy\ndtype\nX\x02\x00\x00\x00f8\x89\x88\x87R\
(K\x03X\x01\x00\x00\x00<NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb\x89\
B\x08\x00\x00\x00\x00\x00\x00\x00\x00\x00\xf0?tb.";

    #[test]
    fn motion_pickle_ndarray_matches_numpy_stream() {
        let mut w = PickleWriter::new();
        w.proto();
        w.ndarray_f64(&[1], &[1.0]).unwrap();
        w.stop();
        assert_eq!(w.into_bytes(), NUMPY_ONE);
    }

    #[test]
    fn motion_pickle_scalars_and_containers() {
        let mut w = PickleWriter::new();
        w.int(3);
        w.int(300);
        w.int(-1);
        w.int(70000);
        w.float(1.5);
        w.unicode("é").unwrap();
        w.str_list::<&str>(&[]).unwrap();
        w.str_list(&["a"]).unwrap();
        let b = w.into_bytes();
        let mut want = vec![b'K', 3, b'M', 44, 1, b'J', 255, 255, 255, 255];
        want.extend_from_slice(&[b'J', 0x70, 0x11, 1, 0]);
        want.push(b'G');
        want.extend_from_slice(&1.5f64.to_be_bytes());
        want.extend_from_slice(&[b'X', 2, 0, 0, 0, 0xc3, 0xa9]);
        want.push(b']');
        want.extend_from_slice(&[b']', b'(', b'X', 1, 0, 0, 0, b'a', b'e']);
        assert_eq!(b, want);
    }

    #[test]
    fn motion_pickle_ndarray_rejects_wrong_shape() {
        let mut w = PickleWriter::new();
        let e = w.ndarray_f64(&[2, 3], &[0.0; 5]).unwrap_err();
        assert_eq!(
            e,
            PickleError::ShapeMismatch {
                shape: vec![2, 3],
                len: 5
            }
        );
        // Empty arrays are fine.
        w.ndarray_f64(&[0, 3], &[]).unwrap();
    }
}
