//! Mutation fuzzing of every reader on stable Rust (no nightly, so no cargo-fuzz): valid
//! seed files made by the project's own writers (see `fuzz/seeds.rs`; plus a few real files
//! from `../shared/reference` when it exists) are damaged by bit flips, interesting bytes,
//! truncation, deleted / inserted / duplicated runs, splices from other seeds, huge
//! little-endian integers over 2/4/8-byte windows and zip header fields, huge / negative /
//! NaN / inf number tokens in text, deep nesting, and for `.npy` data (inside an npz too,
//! re-zipped with valid CRCs) a rewritten `'shape': (...)`, `descr` or header length.
//!
//! Every case is driven by `arbitrary::Unstructured` over bytes from a `ChaCha8Rng` seeded
//! by the reader's name and the case number, so a case replays alone:
//! `MESHMIMIC_FUZZ_REPLAY=bvh:1234 cargo test -p meshmimic-core --release --test fuzz -- --nocapture`
//! prints its mutations and what the reader said (with the default panic hook).
//!
//! Per case: the reader runs under `catch_unwind` (a quiet panic hook counts panics), its
//! time is measured (> 1 s fails), and its peak allocation is measured with the `cap`
//! global allocator: a case whose peak exceeds 64 × its input size + 64 MiB fails as an
//! allocation driven by an unchecked header. The allocator's limit is set to four times
//! that, so a header that claims 10^12 elements aborts loudly ("memory allocation of …
//! failed") instead of swapping; `MESHMIMIC_FUZZ_TRACE=1` prints each case before it runs
//! to name the one that aborted. A watchdog aborts a case that runs for 60 s (a hang).
//!
//! Modes: the default test (CI) runs a short number of cases per reader; the ignored one
//! runs 100 000 per reader:
//! `cargo test -p meshmimic-core --release --test fuzz -- --ignored --nocapture`.
//! `MESHMIMIC_FUZZ_CASES=N` sets the cases per reader, `MESHMIMIC_FUZZ_START=K` the first
//! case number (to split a run), `MESHMIMIC_FUZZ_ONLY=bvh,npz` the readers.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

#[path = "fuzz/seeds.rs"]
mod seeds;

use std::alloc::System;
use std::io::{Read, Write};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use arbitrary::Unstructured;
use cap::Cap;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use meshmimic_core::bundle::{BundleFiles, read_bundle_from_files};
use meshmimic_core::export::motion::read_motion_csv;
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::mocap::{self, bvh};
use meshmimic_core::npz::NpzReader;
use meshmimic_core::project::Project;
use meshmimic_core::robot::RobotModel;
use seeds::{Seed, SeedFile};

#[global_allocator]
static ALLOC: Cap<System> = Cap::new(System, usize::MAX);

/// Cases per reader of the short (CI) run.
const SHORT_CASES: u64 = 3000;
/// Cases per reader of the long (`--ignored`) run.
const LONG_CASES: u64 = 100_000;
/// A case slower than this fails.
const SLOW: Duration = Duration::from_secs(1);
/// A case running this long is a hang: the process is aborted with its name.
const HANG: Duration = Duration::from_secs(60);
const MIB: usize = 1 << 20;

/// The largest peak allocation a case may have.
fn alloc_budget(input_len: usize) -> usize {
    input_len.saturating_mul(64).saturating_add(64 * MIB)
}

// ----------------------------------------------------------------------------- mutation

/// Choices drawn from the case's bytes (an exhausted stream gives the lowest choice).
struct Draw<'a>(Unstructured<'a>);

impl Draw<'_> {
    /// 0..n (0 when n == 0).
    fn below(&mut self, n: usize) -> usize {
        if n <= 1 {
            return 0;
        }
        self.0.int_in_range(0..=n - 1).unwrap_or(0)
    }

    fn range(&mut self, lo: usize, hi: usize) -> usize {
        if hi <= lo {
            return lo;
        }
        self.0.int_in_range(lo..=hi).unwrap_or(lo)
    }

    fn chance(&mut self, num: u32, den: u32) -> bool {
        self.0.ratio(num, den).unwrap_or(false)
    }

    fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.below(items.len())]
    }

    fn byte(&mut self) -> u8 {
        self.0.arbitrary::<u8>().unwrap_or(0)
    }

    fn u64(&mut self) -> u64 {
        self.0.arbitrary::<u64>().unwrap_or(0)
    }

    /// A position in `0..len`, half the time in the first 512 bytes (where headers are).
    fn pos(&mut self, len: usize) -> usize {
        if len == 0 {
            return 0;
        }
        if self.chance(1, 2) {
            self.below(len.min(512))
        } else {
            self.below(len)
        }
    }
}

const INTERESTING_BYTES: [u8; 24] = [
    0x00, 0x01, 0x7f, 0x80, 0xff, b'0', b'9', b'-', b'.', b'e', b'\n', b'\r', b' ', b'"', b'\'',
    b'<', b'>', b'/', b'{', b'}', b'[', b']', b',', b'=',
];

/// Big integers written over 2/4/8-byte windows (truncated to the window).
const HUGE_INTS: [u64; 14] = [
    u16::MAX as u64,
    u32::MAX as u64,
    0x7fff_ffff,
    0x8000_0000,
    1 << 32,
    1_000_000_000_000,
    1_000_000_000,
    u64::MAX,
    i64::MAX as u64,
    1 << 62,
    0,
    1,
    0xffff_fffe,
    65535 * 2,
];

/// Number tokens that replace one in a text file.
const HUGE_NUMBERS: [&str; 26] = [
    "1e12",
    "999999999999",
    "1000000000000",
    "-1",
    "-999999999999",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "infinity",
    "1e308",
    "1e309",
    "-1e309",
    "0",
    "-0",
    "18446744073709551616",
    "18446744073709551615",
    "4294967295",
    "4294967296",
    "2147483648",
    "9223372036854775807",
    "-9223372036854775808",
    "1e-320",
    "0x10",
    "1.5",
    "99999999999999999999999999999999999999",
];

const DESCRS: [&str; 16] = [
    "<f4",
    "<f8",
    "<i4",
    "<i8",
    "<u4",
    "|u1",
    "<U5",
    "<U1000000000000",
    "<U0",
    "|O",
    ">f4",
    "<c16",
    "|V8",
    "<f2",
    "|b1",
    "<U18446744073709551615",
];

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Format {
    Text,
    Npz,
    Npy,
    Binary,
}

fn format_of(name: &str) -> Format {
    let ext = name.rsplit('.').next().unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "npz" => Format::Npz,
        "npy" => Format::Npy,
        "png" => Format::Binary,
        _ => Format::Text,
    }
}

/// One npy entry of an npz seed.
#[derive(Clone, Debug)]
struct ZipEntry {
    name: String,
    data: Vec<u8>,
    deflated: bool,
}

fn unzip(bytes: &[u8]) -> Option<Vec<ZipEntry>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).ok()?;
    let mut out = Vec::new();
    for i in 0..zip.len() {
        let mut e = zip.by_index(i).ok()?;
        let mut data = Vec::new();
        e.read_to_end(&mut data).ok()?;
        out.push(ZipEntry {
            name: e.name().to_string(),
            deflated: e.compression() != zip::CompressionMethod::Stored,
            data,
        });
    }
    Some(out)
}

fn rezip(entries: &[ZipEntry]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for e in entries {
        let method = if e.deflated {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        let opts = zip::write::FileOptions::default().compression_method(method);
        // A duplicate name is refused by the writer: keep what was written.
        if w.start_file(e.name.clone(), opts).is_ok() {
            w.write_all(&e.data).unwrap();
        }
    }
    w.finish().unwrap().into_inner()
}

fn find_all(hay: &[u8], needle: &[u8]) -> Vec<usize> {
    if needle.is_empty() || hay.len() < needle.len() {
        return Vec::new();
    }
    hay.windows(needle.len())
        .enumerate()
        .filter(|(_, w)| *w == needle)
        .map(|(i, _)| i)
        .collect()
}

fn write_le(data: &mut [u8], at: usize, width: usize, v: u64) {
    for (k, b) in v.to_le_bytes().iter().take(width).enumerate() {
        if let Some(slot) = data.get_mut(at + k) {
            *slot = *b;
        }
    }
}

fn read_le(data: &[u8], at: usize, width: usize) -> u64 {
    let mut v = 0u64;
    for k in (0..width).rev() {
        v = (v << 8) | u64::from(data.get(at + k).copied().unwrap_or(0));
    }
    v
}

/// The inverse of an odd `a` modulo 2^64 (Newton's iteration).
fn inverse_mod_2_64(a: u64) -> u64 {
    let mut x = a;
    for _ in 0..6 {
        x = x.wrapping_mul(2u64.wrapping_sub(a.wrapping_mul(x)));
    }
    x
}

/// Rewrites the `.npy` header of `npy` (shape, descr, fortran order, length or version).
fn mutate_npy_header(d: &mut Draw, npy: &mut Vec<u8>, log: &mut Vec<String>) {
    if npy.len() < 10 || &npy[..6] != b"\x93NUMPY" {
        log.push("npy header: no magic (unchanged)".into());
        return;
    }
    let v2 = npy[6] >= 2;
    let pre = if v2 { 12 } else { 10 };
    let hlen = if v2 {
        read_le(npy, 8, 4) as usize
    } else {
        read_le(npy, 8, 2) as usize
    };
    let end = (pre + hlen).min(npy.len());
    let dict = String::from_utf8_lossy(&npy[pre..end]).into_owned();
    let choice = d.below(10);
    let new_dict = match choice {
        0..=4 => {
            let Some(s) = dict.find("'shape': (") else {
                log.push("npy header: no shape (unchanged)".into());
                return;
            };
            let open = s + "'shape': (".len();
            let Some(close) = dict[open..].find(')').map(|c| c + open) else {
                return;
            };
            let dims: Vec<u64> = dict[open..close]
                .split(',')
                .filter_map(|t| t.trim().parse().ok())
                .collect();
            let total: u64 = dims.iter().product();
            let rest: u64 = dims.iter().skip(1).product::<u64>().max(1);
            let tz = rest.trailing_zeros();
            let new = match d.below(9) {
                0 => {
                    let mut v = dims.clone();
                    let i = d.below(v.len().max(1));
                    let huge = d.pick(&HUGE_INTS);
                    if v.is_empty() {
                        v.push(huge);
                    } else {
                        v[i] = huge;
                    }
                    v.iter().map(|x| x.to_string()).collect::<Vec<_>>()
                }
                1 => {
                    let mut v: Vec<String> = dims.iter().map(|x| x.to_string()).collect();
                    let i = d.below(v.len().max(1));
                    let tok = d.pick(&["1000000000000", "-1", "-5", "1e12", "None", "3.5", ""]);
                    if v.is_empty() {
                        v.push(tok.into());
                    } else {
                        v[i] = tok.into();
                    }
                    v
                }
                2 => {
                    // A first dimension whose product with the others wraps (mod 2^64) to
                    // a few elements fewer than present (odd products), or to exactly the
                    // elements present (even ones).
                    let t = if tz == 0 && d.chance(1, 2) {
                        let fewer = total.wrapping_sub(d.range(1, 3) as u64);
                        fewer.wrapping_mul(inverse_mod_2_64(rest))
                    } else {
                        // `rest` ≥ 1 (the product of no dimensions is 1).
                        (1u64 << (64 - tz.max(1))).wrapping_add(total / rest)
                    };
                    let mut v = vec![t.to_string()];
                    v.extend(dims.iter().skip(1).map(|x| x.to_string()));
                    v
                }
                3 => vec!["4294967296".into(), "4294967296".into(), "3".into()],
                4 => Vec::new(),
                5 => (1..=40).map(|i| i.to_string()).collect(),
                6 => {
                    let mut v: Vec<String> = dims.iter().map(|x| x.to_string()).collect();
                    v.push(d.pick(&["1", "0", "2", "1000000000000"]).into());
                    v
                }
                7 => dims
                    .iter()
                    .map(|x| (x + d.below(3) as u64).saturating_sub(1).to_string())
                    .collect(),
                _ => vec![(d.u64() >> d.below(64)).to_string()],
            };
            let mut tuple = new.join(", ");
            if new.len() == 1 {
                tuple.push(',');
            }
            log.push(format!("npy shape ({}) -> ({tuple})", &dict[open..close]));
            format!("{}{tuple}{}", &dict[..open], &dict[close..])
        }
        5 | 6 => {
            let Some(s) = dict.find("'descr': '") else {
                return;
            };
            let open = s + "'descr': '".len();
            let Some(close) = dict[open..].find('\'').map(|c| c + open) else {
                return;
            };
            let new = d.pick(&DESCRS);
            log.push(format!("npy descr {} -> {new}", &dict[open..close]));
            format!("{}{new}{}", &dict[..open], &dict[close..])
        }
        7 => {
            log.push("npy fortran_order toggled".into());
            if dict.contains("False") {
                dict.replacen("False", "True", 1)
            } else {
                dict.replacen("True", "False", 1)
            }
        }
        8 => {
            let width = if v2 { 4 } else { 2 };
            let v = d.pick(&[
                0,
                1,
                hlen as u64 + 1,
                (hlen as u64).saturating_sub(1),
                u16::MAX as u64,
                u32::MAX as u64,
                hlen as u64 + 64,
            ]);
            log.push(format!("npy header length {hlen} -> {v}"));
            write_le(npy, 8, width, v);
            return;
        }
        _ => {
            let v = d.pick(&[0u8, 2, 3, 4, 255]);
            log.push(format!("npy version {} -> {v}", npy[6]));
            npy[6] = v;
            return;
        }
    };
    let mut new_dict = new_dict.trim_end().to_string();
    if d.chance(3, 4) {
        while (pre + new_dict.len() + 1) % 64 != 0 {
            new_dict.push(' ');
        }
    }
    new_dict.push('\n');
    let mut out = npy[..pre].to_vec();
    if v2 {
        write_le(&mut out, 8, 4, new_dict.len() as u64);
    } else {
        write_le(&mut out, 8, 2, new_dict.len().min(u16::MAX as usize) as u64);
    }
    out.extend_from_slice(new_dict.as_bytes());
    out.extend_from_slice(&npy[end..]);
    *npy = out;
}

/// The start of a number token at or after `from` (wrapping around once), with its end.
fn number_token(data: &[u8], from: usize) -> Option<(usize, usize)> {
    let is_start = |i: usize| {
        let c = data[i];
        let next_digit = data.get(i + 1).is_some_and(u8::is_ascii_digit);
        let prev_ok = i == 0 || !(data[i - 1].is_ascii_alphanumeric() || data[i - 1] == b'_');
        prev_ok && (c.is_ascii_digit() || ((c == b'-' || c == b'.' || c == b'+') && next_digit))
    };
    let n = data.len();
    (0..n)
        .map(|k| (from + k) % n)
        .find(|&i| is_start(i))
        .map(|s| {
            let mut e = s + 1;
            while e < n && (data[e].is_ascii_digit() || b".eE+-".contains(&data[e])) {
                e += 1;
            }
            (s, e)
        })
}

/// Openers and closers of a nested construct of the file's format, with where to insert.
fn nesting(name: &str, data: &[u8], d: &mut Draw) -> Option<(usize, &'static str, &'static str)> {
    let ext = name.rsplit('.').next().unwrap_or("").to_ascii_lowercase();
    let at = |d: &mut Draw, marks: Vec<usize>, off: usize| {
        (!marks.is_empty()).then(|| d.pick(&marks) + off)
    };
    match ext.as_str() {
        "xml" => at(d, find_all(data, b"<body"), 0).map(|p| (p, "<body>", "</body>")),
        "urdf" => at(d, find_all(data, b"<link"), 0).map(|p| (p, "<link>", "</link>")),
        "bvh" => at(d, find_all(data, b"JOINT"), 0)
            .map(|p| (p, "JOINT n { OFFSET 0 0 0 CHANNELS 0 ", "} ")),
        "json" => at(d, find_all(data, b": "), 2).map(|p| (p, "[", "]")),
        "toml" => at(d, find_all(data, b"= "), 2).map(|p| (p, "[", "]")),
        _ => None,
    }
}

/// Applies one byte- or token-level mutation to `data`.
fn mutate_bytes(
    d: &mut Draw,
    data: &mut Vec<u8>,
    name: &str,
    donors: &[&[u8]],
    log: &mut Vec<String>,
) {
    let len = data.len();
    let fmt = format_of(name);
    // Weights: text formats get number tokens and nesting, zips their header fields.
    let kinds: &[u8] = match fmt {
        Format::Text => &[0, 0, 1, 1, 2, 3, 4, 5, 6, 7, 8, 8, 8, 9],
        Format::Npz => &[0, 0, 1, 2, 2, 3, 4, 5, 6, 7, 10, 10, 10],
        Format::Npy => &[0, 0, 1, 2, 2, 3, 4, 5, 6, 7, 8, 11, 11, 11],
        Format::Binary => &[0, 0, 1, 2, 2, 3, 4, 5, 6, 7],
    };
    let max_len = len.saturating_mul(4).saturating_add(MIB);
    match d.pick(kinds) {
        0 if len > 0 => {
            let (i, b) = (d.pos(len), d.below(8));
            data[i] ^= 1 << b;
            log.push(format!("bit flip @{i} bit {b}"));
        }
        1 if len > 0 => {
            let (i, v) = (d.pos(len), d.pick(&INTERESTING_BYTES));
            data[i] = v;
            log.push(format!("byte @{i} = {v:#04x}"));
        }
        2 if len > 0 => {
            let width = d.pick(&[2usize, 4, 8]);
            let i = d.pos(len);
            let v = d.pick(&HUGE_INTS);
            write_le(data, i, width, v);
            log.push(format!("{width}-byte LE @{i} = {v}"));
        }
        3 => {
            let n = d.below(len);
            data.truncate(n);
            log.push(format!("truncate to {n} of {len}"));
        }
        4 if len > 0 => {
            let i = d.pos(len);
            let n = if d.chance(1, 10) {
                len - i
            } else {
                d.range(1, 256.min(len - i))
            };
            data.drain(i..i + n);
            log.push(format!("delete {n} @{i}"));
        }
        5 => {
            let i = d.pos(len + 1).min(len);
            let ins: Vec<u8> = if d.chance(1, 2) {
                (0..d.range(1, 32)).map(|_| d.byte()).collect()
            } else {
                vec![d.pick(&INTERESTING_BYTES); d.range(1, 4096)]
            };
            log.push(format!("insert {} bytes @{i}", ins.len()));
            data.splice(i..i, ins);
        }
        6 if len > 0 => {
            let a = d.below(len);
            let n = d.range(1, 256.min(len - a));
            let reps = if d.chance(1, 10) {
                d.range(1, 1000)
            } else {
                d.range(1, 16)
            };
            let reps = reps.min((max_len.saturating_sub(len) / n).max(1));
            let chunk: Vec<u8> = data[a..a + n].repeat(reps);
            let at = d.below(len + 1);
            log.push(format!("duplicate {n} bytes @{a} ×{reps} at {at}"));
            data.splice(at..at, chunk);
        }
        7 => {
            let donor = donors[d.below(donors.len())];
            if donor.is_empty() {
                return;
            }
            let a = d.below(donor.len());
            let n = d.range(1, 4096.min(donor.len() - a));
            let at = d.below(len + 1);
            if d.chance(1, 2) || at + n > len {
                log.push(format!("splice in {n} donor bytes @{a} at {at}"));
                data.splice(at..at, donor[a..a + n].iter().copied());
            } else {
                log.push(format!("overwrite {n} bytes at {at} with donor bytes @{a}"));
                data[at..at + n].copy_from_slice(&donor[a..a + n]);
            }
        }
        8 if len > 0 => {
            if let Some((s, e)) = number_token(data, d.below(len)) {
                let new: String = if d.chance(3, 4) {
                    d.pick(&HUGE_NUMBERS).to_string()
                } else {
                    "9".repeat(d.range(10, 40))
                };
                log.push(format!(
                    "number {} @{s} -> {new}",
                    String::from_utf8_lossy(&data[s..e])
                ));
                data.splice(s..e, new.bytes());
            }
        }
        9 => {
            if let Some((at, open, close)) = nesting(name, data, d) {
                let k = if d.chance(1, 2) {
                    d.range(1, 64)
                } else {
                    d.range(100, 5000)
                };
                let mut ins = open.repeat(k);
                ins.push_str(&close.repeat(k));
                log.push(format!("nest {open:?} ×{k} at {at}"));
                data.splice(at..at, ins.bytes());
            }
        }
        10 => {
            // A zip header field: local header, central directory entry or end record.
            let mut fields: Vec<(usize, usize)> = Vec::new();
            for at in find_all(data, b"PK\x03\x04") {
                for (o, w) in [(6, 2), (8, 2), (14, 4), (18, 4), (22, 4), (26, 2), (28, 2)] {
                    fields.push((at + o, w));
                }
            }
            for at in find_all(data, b"PK\x01\x02") {
                for (o, w) in [
                    (10, 2),
                    (16, 4),
                    (20, 4),
                    (24, 4),
                    (28, 2),
                    (30, 2),
                    (32, 2),
                    (34, 2),
                    (42, 4),
                ] {
                    fields.push((at + o, w));
                }
            }
            for at in find_all(data, b"PK\x05\x06") {
                for (o, w) in [(4, 2), (6, 2), (8, 2), (10, 2), (12, 4), (16, 4), (20, 2)] {
                    fields.push((at + o, w));
                }
            }
            if fields.is_empty() {
                return;
            }
            let (at, w) = d.pick(&fields);
            let old = read_le(data, at, w);
            let max = if w == 2 {
                u16::MAX as u64
            } else {
                u32::MAX as u64
            };
            let v = d.pick(&[
                max,
                max - 1,
                0,
                1,
                old + 1,
                old.saturating_sub(1),
                old.saturating_mul(2),
                0x7fff_ffff,
                1_000_000_000,
            ]);
            write_le(data, at, w, v);
            log.push(format!("zip field @{at} ({w} bytes) {old} -> {v}"));
        }
        11 => mutate_npy_header(d, data, log),
        _ => {
            if len > 0 {
                let i = d.below(len);
                data[i] = data[i].wrapping_add(1);
                log.push(format!("increment @{i}"));
            }
        }
    }
}

/// Mutates one file: for an npz, half the time one of its entries is mutated and the
/// archive re-zipped (valid CRCs, so the damage reaches the `.npy` parser); then 1 to 4
/// byte- or token-level mutations.
fn mutate_file(
    d: &mut Draw,
    file: &mut SeedFile,
    entries: Option<&Vec<ZipEntry>>,
    donors: &[&[u8]],
    log: &mut Vec<String>,
) {
    let mut byte_level = true;
    if let Some(entries) = entries
        && d.chance(1, 2)
    {
        let mut entries = entries.clone();
        let i = d.below(entries.len());
        match d.below(10) {
            0 => {
                log.push(format!("npz: drop entry {}", entries[i].name));
                entries.remove(i);
            }
            1 => {
                let mut e = entries[i].clone();
                e.name = d
                    .pick(&[
                        "x.npy",
                        "a/b.npy",
                        "noext",
                        "smpl_joints",
                        ".npy",
                        "fps.npz",
                    ])
                    .into();
                log.push(format!("npz: copy entry {} as {}", entries[i].name, e.name));
                entries.push(e);
            }
            2..=6 => {
                log.push(format!("npz entry {}:", entries[i].name));
                mutate_npy_header(d, &mut entries[i].data, log);
            }
            _ => {
                log.push(format!("npz entry {}:", entries[i].name));
                let name = format!("{}.npy", entries[i].name);
                for _ in 0..d.range(1, 2) {
                    mutate_bytes(d, &mut entries[i].data, &name, donors, log);
                }
            }
        }
        if i < entries.len() && d.chance(1, 4) {
            entries[i].deflated = !entries[i].deflated;
            log.push("npz: compression toggled".into());
        }
        file.bytes = rezip(&entries);
        byte_level = d.chance(1, 5);
    }
    if byte_level {
        let n = if d.chance(1, 3) { d.range(2, 4) } else { 1 };
        for _ in 0..n {
            mutate_bytes(d, &mut file.bytes, &file.name, donors, log);
        }
    }
}

// ----------------------------------------------------------------------------- targets

/// A case's input: the seed's files (one of them mutated), and where they are on disk for
/// readers that take a path.
struct Input<'a> {
    files: Vec<SeedFile>,
    listed: &'a [String],
    /// The first file on disk (path-taking readers).
    main: PathBuf,
}

type Reader = Box<dyn Fn(&Input) -> Result<(), String>>;

struct Target {
    name: &'static str,
    seeds: Vec<Seed>,
    /// Readers that take a path: the seeds are written under this folder, one per seed.
    disk: Option<tempfile::TempDir>,
    /// For `read_motion`: the main file's extension may change.
    rename: bool,
    run: Reader,
}

/// A scratch folder for path-taking readers, in memory (tmpfs) when there is one: each
/// case writes its file and restores it.
fn scratch() -> tempfile::TempDir {
    let shm = Path::new("/dev/shm");
    if shm.is_dir()
        && let Ok(d) = tempfile::tempdir_in(shm)
    {
        return d;
    }
    tempfile::tempdir().unwrap()
}

fn text(bytes: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(bytes)
}

fn targets() -> Vec<Target> {
    let mem = |name, seeds, run: Reader| Target {
        name,
        seeds,
        disk: None,
        rename: false,
        run,
    };
    let disk = |name, seeds, run: Reader| Target {
        name,
        seeds,
        disk: Some(scratch()),
        rename: false,
        run,
    };
    let maps = bvh::builtin_maps().unwrap();
    let (joint_names, body_names) = seeds::g1_names();
    let mut motion_seeds = seeds::bvh();
    motion_seeds.extend(seeds::holosoma());
    motion_seeds.extend(seeds::asap());
    motion_seeds.extend(seeds::g1csv());
    let mut read_motion = disk(
        "read_motion",
        motion_seeds,
        Box::new(|i| {
            mocap::read_motion(&i.main, None)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    );
    read_motion.rename = true;
    vec![
        mem(
            "bundle",
            seeds::bundle(),
            Box::new(|i| {
                let mut files = BundleFiles::default();
                for f in &i.files {
                    files.contents.insert(f.name.clone(), f.bytes.clone());
                }
                files.listed.extend(i.listed.iter().cloned());
                read_bundle_from_files(Path::new("fuzz/clip"), files)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        mem(
            "npz",
            seeds::npz(),
            Box::new(|i| {
                let mut r = NpzReader::from_bytes("fuzz.npz", i.files[0].bytes.clone())
                    .map_err(|e| e.to_string())?;
                r.read_all().map(|_| ()).map_err(|e| e.to_string())
            }),
        ),
        mem(
            "project",
            seeds::project(),
            Box::new(|i| {
                Project::from_json(&text(&i.files[0].bytes), Path::new("fuzz/project.json"))
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        mem(
            "mjcf",
            seeds::mjcf(),
            Box::new(|i| {
                RobotModel::from_mjcf_str(&text(&i.files[0].bytes), "fuzz.xml")
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        mem(
            "urdf",
            seeds::urdf(),
            Box::new(|i| {
                RobotModel::from_urdf_str(&text(&i.files[0].bytes), "fuzz.urdf")
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        mem(
            "obj",
            seeds::obj(),
            Box::new(|i| {
                TriangleMesh::parse_obj(&text(&i.files[0].bytes), Path::new("fuzz.obj"))
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        mem(
            "stl",
            seeds::stl(),
            Box::new(|i| {
                TriangleMesh::parse_stl(&i.files[0].bytes, Path::new("fuzz.stl"))
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        mem(
            "bvh",
            seeds::bvh(),
            Box::new(move |i| {
                let path = Path::new("fuzz.bvh");
                let b = bvh::parse(&text(&i.files[0].bytes), path).map_err(|e| e.to_string())?;
                let map = bvh::choose_map(&b, &maps, path).map_err(|e| e.to_string())?;
                bvh::to_clip(&b, map, path)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        disk(
            "g1csv",
            seeds::g1csv(),
            Box::new(|i| {
                mocap::g1csv::read(&i.main, None)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        disk(
            "asap",
            seeds::asap(),
            Box::new(|i| {
                mocap::asap::read(&i.main)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        disk(
            "holosoma",
            seeds::holosoma(),
            Box::new(|i| {
                mocap::holosoma::read(&i.main)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        disk(
            "motion_csv",
            seeds::motion_csv(),
            Box::new(move |i| {
                read_motion_csv(&i.main, 30.0, joint_names.clone(), body_names.clone())
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            }),
        ),
        read_motion,
    ]
}

// ----------------------------------------------------------------------------- harness

/// Panics seen by the hook (caught by the harness or inside a reader).
static PANICS: AtomicUsize = AtomicUsize::new(0);
static LAST_PANIC: Mutex<String> = Mutex::new(String::new());
/// The running case (for the watchdog): its name and start (ms since `epoch()`, 0 = idle).
static CASE_NAME: Mutex<String> = Mutex::new(String::new());
static CASE_START_MS: AtomicU64 = AtomicU64::new(0);
/// One fuzz test at a time: the allocation figures are process-wide.
static SERIAL: Mutex<()> = Mutex::new(());

fn epoch() -> Instant {
    static E: OnceLock<Instant> = OnceLock::new();
    *E.get_or_init(Instant::now)
}

fn env_u64(key: &str) -> Option<u64> {
    std::env::var(key).ok().and_then(|v| v.trim().parse().ok())
}

/// The case's random bytes: a ChaCha8 stream seeded by the reader's name and the case.
fn case_bytes(target: &str, case: u64) -> Vec<u8> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in target.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(h ^ case.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let mut buf = vec![0u8; 1024];
    rng.fill_bytes(&mut buf);
    buf
}

/// Builds case `case` of `t`: (seed index, mutated file index, files, mutation log).
fn make_case(
    t: &Target,
    entries: &[Vec<Option<Vec<ZipEntry>>>],
    donors: &[&[u8]],
    case: u64,
) -> (usize, usize, Vec<SeedFile>, Vec<String>) {
    let bytes = case_bytes(t.name, case);
    let mut d = Draw(Unstructured::new(&bytes));
    let total: u32 = t.seeds.iter().map(|s| s.weight).sum();
    let mut w = d.below(total as usize) as u32;
    let mut si = 0;
    for (k, s) in t.seeds.iter().enumerate() {
        if w < s.weight {
            si = k;
            break;
        }
        w -= s.weight;
    }
    let seed = &t.seeds[si];
    let mut files = seed.files.clone();
    let fi = d.below(files.len());
    let mut log = vec![format!("seed \"{}\", file {}", seed.label, files[fi].name)];
    mutate_file(
        &mut d,
        &mut files[fi],
        entries[si][fi].as_ref(),
        donors,
        &mut log,
    );
    if t.rename && fi == 0 && d.chance(1, 8) {
        let ext = d.pick(&["bvh", "npy", "npz", "csv", "BVH", "txt"]);
        let stem = files[0]
            .name
            .rsplit_once('.')
            .map_or(&files[0].name[..], |s| s.0);
        let new = format!("{stem}.{ext}");
        log.push(format!("renamed {} -> {new}", files[0].name));
        files[0].name = new;
    }
    (si, fi, files, log)
}

#[derive(Default)]
struct Stats {
    cases: u64,
    accepted: u64,
    rejected: u64,
    panics: u64,
    /// Panics a reader caught itself (a third-party parser under its guard).
    guarded: u64,
    slow: u64,
    over_alloc: u64,
    slowest: (Duration, u64),
    largest: (usize, u64),
    wall: Duration,
}

struct Failure {
    target: &'static str,
    case: u64,
    what: String,
    log: Vec<String>,
}

struct Outcome {
    result: Result<Result<(), String>, String>,
    guarded: bool,
    time: Duration,
    peak: usize,
}

/// Runs one case, measuring its time and peak allocation, with the allocator capped.
fn run_case(t: &Target, input: &Input, budget: usize, pad: &mut Vec<u8>) -> Outcome {
    // Grow the pad (reserved, never touched) until the current allocation equals the
    // process's high-water mark, so that the mark moves exactly by this case's own peak
    // (cap's mark cannot be reset). The pad keeps growing by each case's peak: it is
    // address space only, grown by realloc (mremap), never one huge request.
    let a0 = ALLOC.allocated();
    let need = ALLOC.max_allocated().saturating_sub(a0);
    if need > 0 {
        pad.reserve_exact(pad.capacity() + need);
    }
    let base = ALLOC.allocated();
    ALLOC
        .set_limit(base.saturating_add(budget.saturating_mul(4)))
        .unwrap();
    let panics0 = PANICS.load(Ordering::Relaxed);
    let start = Instant::now();
    CASE_START_MS.store((start - epoch()).as_millis() as u64 + 1, Ordering::Relaxed);
    let r = catch_unwind(AssertUnwindSafe(|| (t.run)(input)));
    let time = start.elapsed();
    CASE_START_MS.store(0, Ordering::Relaxed);
    ALLOC.set_limit(usize::MAX).unwrap();
    let peak = ALLOC.max_allocated().saturating_sub(base);
    let guarded = r.is_ok() && PANICS.load(Ordering::Relaxed) != panics0;
    let result = r.map_err(|_| LAST_PANIC.lock().map(|s| s.clone()).unwrap_or_default());
    Outcome {
        result,
        guarded,
        time,
        peak,
    }
}

/// Writes a case's files under the seed's folder; returns what to restore afterwards.
fn put_on_disk(dir: &Path, files: &[SeedFile], fi: usize) -> PathBuf {
    let f = &files[fi];
    let p = dir.join(&f.name);
    std::fs::write(&p, &f.bytes).unwrap();
    p
}

fn restore_disk(dir: &Path, seed: &Seed, written: &Path, fi: usize) {
    let orig = &seed.files[fi];
    let p = dir.join(&orig.name);
    if written != p {
        let _ = std::fs::remove_file(written);
    }
    std::fs::write(&p, &orig.bytes).unwrap();
}

fn seed_dir(t: &Target, si: usize) -> Option<PathBuf> {
    t.disk.as_ref().map(|d| d.path().join(si.to_string()))
}

fn human(bytes: usize) -> String {
    if bytes >= MIB {
        format!("{:.1} MiB", bytes as f64 / MIB as f64)
    } else {
        format!("{:.0} KiB", bytes as f64 / 1024.0)
    }
}

/// Fuzzes every selected reader for `cases` cases each; returns the failures.
fn fuzz(cases: u64) -> Vec<Failure> {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    epoch();
    let start_case = env_u64("MESHMIMIC_FUZZ_START").unwrap_or(0);
    let only: Option<Vec<String>> = std::env::var("MESHMIMIC_FUZZ_ONLY")
        .ok()
        .map(|s| s.split(',').map(|x| x.trim().to_string()).collect());
    let trace = std::env::var_os("MESHMIMIC_FUZZ_TRACE").is_some();
    let replay: Option<Vec<(String, u64)>> = std::env::var("MESHMIMIC_FUZZ_REPLAY").ok().map(|s| {
        s.split(',')
            .filter_map(|c| {
                let (t, n) = c.trim().split_once(':')?;
                Some((t.to_string(), n.parse().ok()?))
            })
            .collect()
    });
    let mut targets = targets();
    if let Some(only) = &only {
        targets.retain(|t| only.iter().any(|o| o == t.name));
    }
    if let Some(r) = &replay {
        targets.retain(|t| r.iter().any(|(n, _)| n == t.name));
    }
    match seeds::reference_dir() {
        Some(d) => println!("fuzz: extra seeds from {}", d.display()),
        None => println!("fuzz: no ../shared/reference: built-in seeds only"),
    }

    // The watchdog: a case running for HANG is a hang.
    let stop = Arc::new(AtomicBool::new(false));
    let watchdog = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                let s = CASE_START_MS.load(Ordering::Relaxed);
                let now = epoch().elapsed().as_millis() as u64;
                if s != 0 && now.saturating_sub(s) > HANG.as_millis() as u64 {
                    let name = CASE_NAME.lock().map(|n| n.clone()).unwrap_or_default();
                    eprintln!(
                        "fuzz: {name} has run for {} s: a hang; aborting",
                        HANG.as_secs()
                    );
                    std::process::abort();
                }
            }
        })
    };

    let quiet = replay.is_none();
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        PANICS.fetch_add(1, Ordering::Relaxed);
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(non-string panic)".into());
        if let Ok(mut l) = LAST_PANIC.lock() {
            *l = format!("{msg}{at}");
        }
        if !quiet {
            eprintln!("panic: {msg}{at}");
        }
    }));

    let mut failures = Vec::new();
    let mut table = Vec::new();
    let mut pad: Vec<u8> = Vec::new();
    for t in &targets {
        // Seeds on disk for path readers, the npz entries, the splice donors.
        if let Some(root) = &t.disk {
            for (si, s) in t.seeds.iter().enumerate() {
                let dir = root.path().join(si.to_string());
                for f in &s.files {
                    let p = dir.join(&f.name);
                    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
                    std::fs::write(&p, &f.bytes).unwrap();
                }
            }
        }
        let entries: Vec<Vec<Option<Vec<ZipEntry>>>> = t
            .seeds
            .iter()
            .map(|s| {
                s.files
                    .iter()
                    .map(|f| {
                        (format_of(&f.name) == Format::Npz)
                            .then(|| unzip(&f.bytes))
                            .flatten()
                            .filter(|e| !e.is_empty())
                    })
                    .collect()
            })
            .collect();
        let donors: Vec<&[u8]> = t
            .seeds
            .iter()
            .flat_map(|s| s.files.iter().map(|f| &f.bytes[..]))
            .collect();
        // The seeds themselves, unmutated.
        let mut seeds_ok = 0;
        for (si, s) in t.seeds.iter().enumerate() {
            let main = seed_dir(t, si)
                .map(|d| d.join(&s.files[0].name))
                .unwrap_or_default();
            let input = Input {
                files: s.files.clone(),
                listed: &s.listed,
                main,
            };
            match (t.run)(&input) {
                Ok(()) => seeds_ok += 1,
                Err(e) => println!("fuzz: {}: seed \"{}\" is rejected: {e}", t.name, s.label),
            }
        }
        assert!(seeds_ok > 0, "{}: no seed is accepted", t.name);

        let cases_here: Vec<u64> = match &replay {
            Some(r) => r
                .iter()
                .filter(|(n, _)| n == t.name)
                .map(|(_, c)| *c)
                .collect(),
            None => (start_case..start_case + cases).collect(),
        };
        let mut st = Stats::default();
        let began = Instant::now();
        for case in cases_here {
            let (si, fi, files, log) = make_case(t, &entries, &donors, case);
            let seed = &t.seeds[si];
            if trace || replay.is_some() {
                eprintln!("fuzz: {} case {case}: {}", t.name, log.join("; "));
            }
            if let Ok(mut n) = CASE_NAME.lock() {
                n.clear();
                n.push_str(&format!("{} case {case} ({})", t.name, log.join("; ")));
            }
            let written = seed_dir(t, si).map(|d| (put_on_disk(&d, &files, fi), d));
            let main = match &written {
                Some((_, d)) => d.join(&files[0].name),
                None => PathBuf::new(),
            };
            let input_len: usize = files.iter().map(|f| f.bytes.len()).sum();
            let budget = alloc_budget(input_len);
            let input = Input {
                files,
                listed: &seed.listed,
                main,
            };
            let out = run_case(t, &input, budget, &mut pad);
            if let Some((p, d)) = &written {
                restore_disk(d, seed, p, fi);
            }
            st.cases += 1;
            let fail = |what: String| Failure {
                target: t.name,
                case,
                what,
                log: log.clone(),
            };
            match &out.result {
                Ok(Ok(())) => st.accepted += 1,
                Ok(Err(_)) => st.rejected += 1,
                Err(p) => {
                    st.panics += 1;
                    failures.push(fail(format!("panic: {p}")));
                }
            }
            if replay.is_some() {
                println!(
                    "fuzz: {} case {case}: {:?} in {:.1} ms, peak {}",
                    t.name,
                    out.result,
                    out.time.as_secs_f64() * 1e3,
                    human(out.peak)
                );
            }
            if out.guarded {
                st.guarded += 1;
            }
            if out.time > SLOW {
                st.slow += 1;
                failures.push(fail(format!("slow: {:.2} s", out.time.as_secs_f64())));
            }
            if out.peak > budget {
                st.over_alloc += 1;
                failures.push(fail(format!(
                    "allocation driven by an unchecked header: peak {} for {} bytes of input (budget {})",
                    human(out.peak),
                    input_len,
                    human(budget)
                )));
            }
            if out.time > st.slowest.0 {
                st.slowest = (out.time, case);
            }
            if out.peak > st.largest.0 {
                st.largest = (out.peak, case);
            }
        }
        st.wall = began.elapsed();
        table.push((t.name, t.seeds.len(), seeds_ok, st));
    }
    stop.store(true, Ordering::Relaxed);
    watchdog.join().unwrap();
    std::panic::set_hook(default_hook);

    println!(
        "\n{:<12} {:>5} {:>8} {:>8} {:>8} {:>6} {:>7} {:>5} {:>6} {:>14} {:>16} {:>8}",
        "reader",
        "seeds",
        "cases",
        "accepted",
        "rejected",
        "panics",
        "guarded",
        ">1s",
        ">alloc",
        "slowest (case)",
        "largest (case)",
        "wall"
    );
    for (name, n_seeds, seeds_ok, st) in &table {
        println!(
            "{:<12} {:>5} {:>8} {:>8} {:>8} {:>6} {:>7} {:>5} {:>6} {:>14} {:>16} {:>7.1}s",
            name,
            format!("{seeds_ok}/{n_seeds}"),
            st.cases,
            st.accepted,
            st.rejected,
            st.panics,
            st.guarded,
            st.slow,
            st.over_alloc,
            format!(
                "{:.1} ms ({})",
                st.slowest.0.as_secs_f64() * 1e3,
                st.slowest.1
            ),
            format!("{} ({})", human(st.largest.0), st.largest.1),
            st.wall.as_secs_f64()
        );
    }
    let total: u64 = table.iter().map(|r| r.3.cases).sum();
    let (p, s, a): (u64, u64, u64) = table.iter().fold((0, 0, 0), |acc, r| {
        (acc.0 + r.3.panics, acc.1 + r.3.slow, acc.2 + r.3.over_alloc)
    });
    println!(
        "total: {total} cases, {p} panics, {s} cases over {} s, {a} over-allocations\n",
        SLOW.as_secs()
    );
    for f in failures.iter().take(40) {
        println!(
            "FAIL {} case {}: {}\n    replay: MESHMIMIC_FUZZ_REPLAY={}:{}\n    mutations: {}",
            f.target,
            f.case,
            f.what,
            f.target,
            f.case,
            f.log.join("; ")
        );
    }
    failures
}

fn check(failures: &[Failure]) {
    assert!(
        failures.is_empty(),
        "{} fuzz failures (listed above)",
        failures.len()
    );
}

/// The CI run: a short number of cases per reader.
#[test]
fn fuzz_readers_short() {
    let cases = env_u64("MESHMIMIC_FUZZ_CASES").unwrap_or(SHORT_CASES);
    check(&fuzz(cases));
}

/// The long run: ≥ 100 000 cases per reader.
/// `cargo test -p meshmimic-core --release --test fuzz -- --ignored --nocapture`
#[test]
#[ignore]
fn fuzz_readers_long() {
    let cases = env_u64("MESHMIMIC_FUZZ_CASES").unwrap_or(LONG_CASES);
    check(&fuzz(cases));
}

/// The harness itself: mutations are deterministic per (reader, case), and the number
/// tokens and npy shape rewrites do what they say.
#[test]
fn mutations_replay_and_rewrite_headers() {
    assert_eq!(case_bytes("bvh", 7), case_bytes("bvh", 7));
    assert_ne!(case_bytes("bvh", 7), case_bytes("bvh", 8));
    assert_ne!(case_bytes("bvh", 7), case_bytes("obj", 7));
    assert_eq!(number_token(b"abc 12.5e3 x", 0), Some((4, 10)));
    assert_eq!(number_token(b"box1 7", 0), Some((5, 6)));
    assert_eq!(inverse_mod_2_64(159).wrapping_mul(159), 1);
    let npy = seeds::npy_f32(&[2, 53, 3], &[0.0; 318]);
    let mut found_wrap = false;
    for case in 0..400 {
        let bytes = case_bytes("header", case);
        let mut d = Draw(Unstructured::new(&bytes));
        let mut m = npy.clone();
        let mut log = Vec::new();
        mutate_npy_header(&mut d, &mut m, &mut log);
        let hlen = read_le(&m, 8, 2) as usize;
        if log[0].starts_with("npy shape") {
            // The header length field matches the rewritten header; the data is kept.
            assert_eq!(m[10 + hlen - 1], b'\n', "{log:?}");
            assert_eq!(m.len() - 10 - hlen, 318 * 4, "{log:?}");
        }
        for fewer in 315..=317u64 {
            let t = inverse_mod_2_64(159).wrapping_mul(fewer);
            found_wrap |= log[0].contains(&format!("({t}, 53, 3)"));
        }
    }
    assert!(
        found_wrap,
        "no shape whose element count wraps to the data present"
    );
}
