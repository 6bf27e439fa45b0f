//! The robot reference files trainers consume (DESIGN.md, "Export folder"):
//!
//! - `motion.csv` ([`write_motion_csv`], [`read_motion_csv`]): BeyondMimic / Unitree
//!   LAFAN1 layout, no header, one row per frame at the clip's fps: root position x y z (m),
//!   root quaternion **x y z w**, then the joint angles (rad) in MJCF order. Numbers are
//!   written in Rust's shortest round-trip form, so reading gives back the identical f64.
//! - `motion.npz` ([`write_motion_npz`], [`motion_arrays`]): resampled to 50 fps
//!   ([`resample`]), with names: `fps`, `joint_names`, `body_names`, `joint_pos`,
//!   `joint_vel`, `body_pos_w`, `body_quat_w` (**wxyz**), `body_lin_vel_w`,
//!   `body_ang_vel_w`, `root_pos`, `root_quat_w` (wxyz), `quat_order` (`["wxyz"]`), all f64.
//! - `motion_gmr.pkl` ([`write_motion_gmr_pkl`]): the GMR pickle at the clip's fps, a dict
//!   `fps`, `root_pos` (T,3), `root_rot` (T,4) **xyzw**, `dof_pos` (T,nq), `local_body_pos`
//!   (T,B,3, body positions in the root frame), `link_body_list` (body names), arrays as
//!   real `numpy.ndarray` float64.
//!
//! Body poses come from a forward-kinematics callback ([`BodyFk`]) so this module does not
//! depend on a robot model. Files are written to `PATH.partial` and renamed to `PATH`, so a
//! failed write never leaves a half-written file under `PATH`.

use std::io;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::pickle::{PickleError, PickleWriter};
use crate::npz::{Compression, NpzError, NpzWriter};

/// The rate of `motion.npz`.
pub const NPZ_FPS: f64 = 50.0;

/// A robot motion at the clip's rate, in the export frame (z up, metres).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotMotion {
    pub fps: f64,
    /// MJCF order (G1: 29 names: left leg 6, right leg 6, waist 3, left arm 7, right arm 7).
    pub joint_names: Vec<String>,
    /// MJCF body order without `world` (G1: 30).
    pub body_names: Vec<String>,
    /// T root positions (m).
    pub root_pos: Vec<[f64; 3]>,
    /// T root orientations, unit quaternions w x y z.
    pub root_quat_wxyz: Vec<[f64; 4]>,
    /// T × nq joint angles (rad), MJCF order.
    pub joint_pos: Vec<Vec<f64>>,
}

/// Forward kinematics: (root_pos, root_quat_wxyz, joint_pos) → world (pos, quat_wxyz) of
/// every body, in `body_names` order.
pub type BodyFk<'a> =
    &'a (dyn Fn(&[f64; 3], &[f64; 4], &[f64]) -> Vec<([f64; 3], [f64; 4])> + Sync);

/// What is wrong with a motion (or with what the FK callback returned for it).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MotionError {
    #[error("fps must be finite and > 0, got {0}")]
    BadFps(f64),
    #[error("the motion has no frames")]
    NoFrames,
    #[error("{what} has {found} frames, root_pos has {expected}")]
    FrameCount {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error(
        "frame {frame}: joint_pos has {found} values, expected {expected} (one per joint name)"
    )]
    JointCount {
        frame: usize,
        expected: usize,
        found: usize,
    },
    /// A NaN or infinity: `what` is the array (`root_pos`, `joint_pos`, `joint_vel`, …),
    /// `column` the joint, body or coordinate within the frame.
    #[error("frame {frame}: {what}, {column}: expected a finite number, found {value}")]
    NotFinite {
        frame: usize,
        what: &'static str,
        column: String,
        value: f64,
    },
    #[error("frame {frame}: {what} is not a unit quaternion (norm {norm})")]
    NotUnit {
        frame: usize,
        what: &'static str,
        norm: f64,
    },
    #[error(
        "frame {frame}: the body FK returned {found} bodies, expected {expected} (one per body name)"
    )]
    FkBodyCount {
        frame: usize,
        expected: usize,
        found: usize,
    },
}

/// Errors of reading and writing the motion files; each names the file (path last).
#[derive(Debug, thiserror::Error)]
pub enum MotionIoError {
    #[error("cannot {op}: {source}: {}", .path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error(
        "row {row}: expected {expected} columns (3 root position, 4 root quaternion x y z w, \
         {joints} joint angles), found {found}: {}",
        .path.display()
    )]
    Columns {
        path: PathBuf,
        /// 1-based line number.
        row: usize,
        expected: usize,
        joints: usize,
        found: usize,
    },
    #[error("row {row}, column {column}: {text:?} is not a finite number: {}", .path.display())]
    Number {
        path: PathBuf,
        /// 1-based line number.
        row: usize,
        /// 1-based column.
        column: usize,
        text: String,
    },
    #[error("no rows (a motion needs at least one frame): {}", .path.display())]
    Empty { path: PathBuf },
    #[error("{source}: {}", .path.display())]
    Motion {
        path: PathBuf,
        #[source]
        source: MotionError,
    },
    #[error(transparent)]
    Npz(#[from] NpzError),
    #[error("cannot pickle: {source}: {}", .path.display())]
    Pickle {
        path: PathBuf,
        #[source]
        source: PickleError,
    },
}

/// Tolerance on |‖q‖ − 1| for stored quaternions (loose enough for f32-precision input).
const UNIT_TOL: f64 = 1e-3;

impl RobotMotion {
    /// Number of frames T.
    pub fn frames(&self) -> usize {
        self.root_pos.len()
    }

    /// Checks rates, frame counts, joint counts, finiteness and unit root quaternions.
    pub fn check(&self) -> Result<(), MotionError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(MotionError::BadFps(self.fps));
        }
        let t_n = self.frames();
        if t_n == 0 {
            return Err(MotionError::NoFrames);
        }
        for (what, found) in [
            ("root_quat_wxyz", self.root_quat_wxyz.len()),
            ("joint_pos", self.joint_pos.len()),
        ] {
            if found != t_n {
                return Err(MotionError::FrameCount {
                    what,
                    expected: t_n,
                    found,
                });
            }
        }
        let nq = self.joint_names.len();
        for t in 0..t_n {
            if self.joint_pos[t].len() != nq {
                return Err(MotionError::JointCount {
                    frame: t,
                    expected: nq,
                    found: self.joint_pos[t].len(),
                });
            }
            finite_row(t, "root_pos", &self.root_pos[t], |i| XYZ[i].into())?;
            finite_row(t, "root_quat_wxyz", &self.root_quat_wxyz[t], |i| {
                WXYZ[i].into()
            })?;
            finite_row(t, "joint_pos", &self.joint_pos[t], |i| {
                joint_column(&self.joint_names, i)
            })?;
            let norm = qnorm(&self.root_quat_wxyz[t]);
            if (norm - 1.0).abs() > UNIT_TOL {
                return Err(MotionError::NotUnit {
                    frame: t,
                    what: "root_quat_wxyz",
                    norm,
                });
            }
        }
        Ok(())
    }
}

const XYZ: [&str; 3] = ["x", "y", "z"];
const WXYZ: [&str; 4] = ["w", "x", "y", "z"];

/// `joint "name" (index i)`, or `joint i` past the names.
fn joint_column(names: &[String], i: usize) -> String {
    match names.get(i) {
        Some(n) => format!("joint \"{n}\" (index {i})"),
        None => format!("joint {i}"),
    }
}

/// `body "name" (index b) z`.
fn body_column(names: &[String], b: usize, coord: &str) -> String {
    match names.get(b) {
        Some(n) => format!("body \"{n}\" (index {b}) {coord}"),
        None => format!("body {b} {coord}"),
    }
}

/// The first non-finite value of one frame's row, named by `column(i)`.
fn finite_row(
    frame: usize,
    what: &'static str,
    row: &[f64],
    column: impl Fn(usize) -> String,
) -> Result<(), MotionError> {
    match row.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(MotionError::NotFinite {
            frame,
            what,
            column: column(i),
            value: row[i],
        }),
    }
}

/// The first non-finite value of per-frame, per-body vectors.
fn finite_bodies<const N: usize>(
    what: &'static str,
    frames: &[Vec<[f64; N]>],
    names: &[String],
    coords: &[&str; N],
) -> Result<(), MotionError> {
    for (t, bodies) in frames.iter().enumerate() {
        for (b, v) in bodies.iter().enumerate() {
            finite_row(t, what, v, |i| body_column(names, b, coords[i]))?;
        }
    }
    Ok(())
}

impl MotionArrays {
    /// Every array of `motion.npz` finite (the derived velocities included).
    pub fn check_finite(&self) -> Result<(), MotionError> {
        if !self.fps.is_finite() {
            return Err(MotionError::BadFps(self.fps));
        }
        for t in 0..self.frames() {
            finite_row(t, "root_pos", &self.root_pos[t], |i| XYZ[i].into())?;
            finite_row(t, "root_quat_w", &self.root_quat_w[t], |i| WXYZ[i].into())?;
            for (what, rows) in [
                ("joint_pos", &self.joint_pos),
                ("joint_vel", &self.joint_vel),
            ] {
                if let Some(row) = rows.get(t) {
                    finite_row(t, what, row, |i| joint_column(&self.joint_names, i))?;
                }
            }
        }
        let names = &self.body_names;
        finite_bodies("body_pos_w", &self.body_pos_w, names, &XYZ)?;
        finite_bodies("body_quat_w", &self.body_quat_w, names, &WXYZ)?;
        finite_bodies("body_lin_vel_w", &self.body_lin_vel_w, names, &XYZ)?;
        finite_bodies("body_ang_vel_w", &self.body_ang_vel_w, names, &XYZ)
    }
}

// ---------------------------------------------------------------------------------------
// Quaternion helpers (w x y z).

fn qnorm(q: &[f64; 4]) -> f64 {
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt()
}

fn qnormalize(q: [f64; 4]) -> [f64; 4] {
    let n = qnorm(&q);
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

fn qmul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn qconj(q: &[f64; 4]) -> [f64; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

/// Rotates `v` by the unit quaternion `q`.
fn qrotate(q: &[f64; 4], v: &[f64; 3]) -> [f64; 3] {
    let p = qmul(&qmul(q, &[0.0, v[0], v[1], v[2]]), &qconj(q));
    [p[1], p[2], p[3]]
}

/// Rotation vector (axis × angle, angle in [0, π]) of a unit quaternion, shortest arc.
fn axis_angle(q: &[f64; 4]) -> [f64; 3] {
    let q = if q[0] < 0.0 {
        [-q[0], -q[1], -q[2], -q[3]]
    } else {
        *q
    };
    let s = (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    // angle / s = 2 atan2(s, w) / s, → 2 / w as s → 0.
    let f = if s < 1e-12 {
        2.0 / q[0]
    } else {
        2.0 * s.atan2(q[0]) / s
    };
    [q[1] * f, q[2] * f, q[3] * f]
}

/// Spherical interpolation along the shortest arc; `a = 0` gives `q0`, `a = 1` gives `q1`
/// exactly (as stored, not sign-flipped).
fn slerp(q0: &[f64; 4], q1: &[f64; 4], a: f64) -> [f64; 4] {
    if a <= 0.0 {
        return *q0;
    }
    if a >= 1.0 {
        return *q1;
    }
    let dot: f64 = (0..4).map(|i| q0[i] * q1[i]).sum();
    let q1 = if dot < 0.0 {
        [-q1[0], -q1[1], -q1[2], -q1[3]]
    } else {
        *q1
    };
    // Angle between the two 4-vectors, well conditioned for small and large angles.
    let d = (0..4).map(|i| (q1[i] - q0[i]).powi(2)).sum::<f64>().sqrt();
    let s = (0..4).map(|i| (q1[i] + q0[i]).powi(2)).sum::<f64>().sqrt();
    let theta = 2.0 * d.atan2(s);
    let (w0, w1) = if theta < 1e-9 {
        (1.0 - a, a)
    } else {
        let st = theta.sin();
        (((1.0 - a) * theta).sin() / st, (a * theta).sin() / st)
    };
    qnormalize([
        w0 * q0[0] + w1 * q1[0],
        w0 * q0[1] + w1 * q1[1],
        w0 * q0[2] + w1 * q1[2],
        w0 * q0[3] + w1 * q1[3],
    ])
}

fn lerp(x0: f64, x1: f64, a: f64) -> f64 {
    // Exact at both ends.
    (1.0 - a) * x0 + a * x1
}

// ---------------------------------------------------------------------------------------
// Files.

fn io_err(op: &'static str, path: &Path) -> impl FnOnce(io::Error) -> MotionIoError + use<> {
    let path = path.to_path_buf();
    move |source| MotionIoError::Io { op, path, source }
}

/// Writes `bytes` to `PATH.partial`, then renames it to `PATH`.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), MotionIoError> {
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let r = (|| {
        let mut f = std::fs::File::create(&partial).map_err(io_err("create", &partial))?;
        io::Write::write_all(&mut f, bytes).map_err(io_err("write", &partial))?;
        f.sync_all().map_err(io_err("write", &partial))?;
        Ok(())
    })();
    if let Err(e) = r {
        let _ = std::fs::remove_file(&partial);
        return Err(e);
    }
    std::fs::rename(&partial, path).map_err(io_err("rename", path))
}

fn checked(path: &Path, m: &RobotMotion) -> Result<(), MotionIoError> {
    m.check().map_err(|source| MotionIoError::Motion {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `motion.csv`: no header; per frame root x y z, root quaternion x y z w, joints.
pub fn write_motion_csv(path: &Path, m: &RobotMotion) -> Result<(), MotionIoError> {
    use std::fmt::Write as _;
    checked(path, m)?;
    let mut out = String::with_capacity(m.frames() * (7 + m.joint_names.len()) * 20);
    for t in 0..m.frames() {
        let p = &m.root_pos[t];
        let q = &m.root_quat_wxyz[t];
        let xyzw = [q[1], q[2], q[3], q[0]];
        let cols = p.iter().chain(xyzw.iter()).chain(m.joint_pos[t].iter());
        for (i, v) in cols.enumerate() {
            if i > 0 {
                out.push(',');
            }
            // `{:?}` is the shortest representation that parses back to the same f64.
            let _ = write!(out, "{v:?}");
        }
        out.push('\n');
    }
    write_file(path, out.as_bytes())
}

/// Reads `motion.csv` written by [`write_motion_csv`] (or BeyondMimic's tools). The file
/// carries no rate or names: they are passed in. Blank lines are skipped; rows are
/// numbered by line (1-based) in errors.
pub fn read_motion_csv(
    path: &Path,
    fps: f64,
    joint_names: Vec<String>,
    body_names: Vec<String>,
) -> Result<RobotMotion, MotionIoError> {
    let text = std::fs::read_to_string(path).map_err(io_err("read", path))?;
    let nq = joint_names.len();
    let expected = 7 + nq;
    let mut m = RobotMotion {
        fps,
        joint_names,
        body_names,
        root_pos: Vec::new(),
        root_quat_wxyz: Vec::new(),
        joint_pos: Vec::new(),
    };
    let mut row = Vec::with_capacity(expected);
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let found = line.split(',').count();
        if found != expected {
            return Err(MotionIoError::Columns {
                path: path.to_path_buf(),
                row: i + 1,
                expected,
                joints: nq,
                found,
            });
        }
        row.clear();
        for (c, field) in line.split(',').enumerate() {
            let field = field.trim();
            match field.parse::<f64>() {
                Ok(v) if v.is_finite() => row.push(v),
                _ => {
                    return Err(MotionIoError::Number {
                        path: path.to_path_buf(),
                        row: i + 1,
                        column: c + 1,
                        text: field.to_string(),
                    });
                }
            }
        }
        m.root_pos.push([row[0], row[1], row[2]]);
        m.root_quat_wxyz.push([row[6], row[3], row[4], row[5]]);
        m.joint_pos.push(row[7..].to_vec());
    }
    if m.frames() == 0 {
        return Err(MotionIoError::Empty {
            path: path.to_path_buf(),
        });
    }
    checked(path, &m)?;
    Ok(m)
}

// ---------------------------------------------------------------------------------------
// Resampling and the npz arrays.

/// Resamples to `out_fps` at times `k / out_fps`, k = 0, 1, …, up to the clip's duration
/// (T − 1) / fps inclusive when it falls on the new grid (within 1e-9 s): T' =
/// ⌊(T − 1)·out_fps/fps⌋ + 1 frames. Root positions and joints are interpolated linearly,
/// the root quaternion by slerp along the shortest arc. Times that fall on an input frame
/// reproduce it exactly.
pub fn resample(m: &RobotMotion, out_fps: f64) -> Result<RobotMotion, MotionError> {
    m.check()?;
    if !(out_fps.is_finite() && out_fps > 0.0) {
        return Err(MotionError::BadFps(out_fps));
    }
    let t_n = m.frames();
    let last = (t_n - 1) as f64;
    let k_max = (last * out_fps / m.fps + 1e-9 * out_fps).floor();
    // k_max is finite and ≥ 0 (checked rates, T ≥ 1).
    let k_n = k_max as usize + 1;
    let mut out = RobotMotion {
        fps: out_fps,
        joint_names: m.joint_names.clone(),
        body_names: m.body_names.clone(),
        root_pos: Vec::with_capacity(k_n),
        root_quat_wxyz: Vec::with_capacity(k_n),
        joint_pos: Vec::with_capacity(k_n),
    };
    for k in 0..k_n {
        // Input frame coordinate; k·fps first so integer rates give exact grid hits.
        let u = (k as f64 * m.fps / out_fps).min(last);
        let (i, a) = if t_n == 1 {
            (0, 0.0)
        } else {
            let i = (u.floor() as usize).min(t_n - 2);
            (i, u - i as f64)
        };
        let j = (i + 1).min(t_n - 1);
        let (p0, p1) = (&m.root_pos[i], &m.root_pos[j]);
        out.root_pos.push([
            lerp(p0[0], p1[0], a),
            lerp(p0[1], p1[1], a),
            lerp(p0[2], p1[2], a),
        ]);
        out.root_quat_wxyz
            .push(slerp(&m.root_quat_wxyz[i], &m.root_quat_wxyz[j], a));
        out.joint_pos.push(
            m.joint_pos[i]
                .iter()
                .zip(&m.joint_pos[j])
                .map(|(&x0, &x1)| lerp(x0, x1, a))
                .collect(),
        );
    }
    Ok(out)
}

/// What `motion.npz` holds, f64, at `fps`. Per-frame vectors: T frames, then joints or
/// bodies (in `joint_names` / `body_names` order).
#[derive(Clone, Debug, PartialEq)]
pub struct MotionArrays {
    pub fps: f64,
    pub joint_names: Vec<String>,
    pub body_names: Vec<String>,
    /// T × 3.
    pub root_pos: Vec<[f64; 3]>,
    /// T × 4, w x y z.
    pub root_quat_w: Vec<[f64; 4]>,
    /// T × nq.
    pub joint_pos: Vec<Vec<f64>>,
    /// T × nq (rad/s).
    pub joint_vel: Vec<Vec<f64>>,
    /// T × B × 3, world body origins.
    pub body_pos_w: Vec<Vec<[f64; 3]>>,
    /// T × B × 4, world body orientations w x y z (unit).
    pub body_quat_w: Vec<Vec<[f64; 4]>>,
    /// T × B × 3, world linear velocity of the body origins.
    pub body_lin_vel_w: Vec<Vec<[f64; 3]>>,
    /// T × B × 3, world angular velocity.
    pub body_ang_vel_w: Vec<Vec<[f64; 3]>>,
}

impl MotionArrays {
    /// Number of frames T.
    pub fn frames(&self) -> usize {
        self.root_pos.len()
    }
}

/// Body poses from `fk` at every frame (in parallel), checked and with unit quaternions.
#[allow(clippy::type_complexity)]
fn body_poses(
    fk: BodyFk,
    m: &RobotMotion,
) -> Result<(Vec<Vec<[f64; 3]>>, Vec<Vec<[f64; 4]>>), MotionError> {
    let b_n = m.body_names.len();
    let poses: Vec<Vec<([f64; 3], [f64; 4])>> = (0..m.frames())
        .into_par_iter()
        .map(|t| fk(&m.root_pos[t], &m.root_quat_wxyz[t], &m.joint_pos[t]))
        .collect();
    let mut pos = Vec::with_capacity(poses.len());
    let mut quat = Vec::with_capacity(poses.len());
    for (t, frame) in poses.into_iter().enumerate() {
        if frame.len() != b_n {
            return Err(MotionError::FkBodyCount {
                frame: t,
                expected: b_n,
                found: frame.len(),
            });
        }
        let mut fp = Vec::with_capacity(b_n);
        let mut fq = Vec::with_capacity(b_n);
        for (b, (p, q)) in frame.into_iter().enumerate() {
            let names = &m.body_names;
            finite_row(t, "a body position from the FK", &p, |i| {
                body_column(names, b, XYZ[i])
            })?;
            finite_row(t, "a body quaternion from the FK", &q, |i| {
                body_column(names, b, WXYZ[i])
            })?;
            let norm = qnorm(&q);
            if (norm - 1.0).abs() > UNIT_TOL {
                return Err(MotionError::NotUnit {
                    frame: t,
                    what: "a body quaternion from the FK",
                    norm,
                });
            }
            fp.push(p);
            fq.push(if norm == 1.0 { q } else { qnormalize(q) });
        }
        pos.push(fp);
        quat.push(fq);
    }
    Ok((pos, quat))
}

/// The (later, earlier, time step) pair for the time derivative at frame `t` of `n`:
/// central differences inside, one-sided at the ends (like `np.gradient`); one frame gives
/// a zero derivative.
fn stencil(t: usize, n: usize, dt: f64) -> (usize, usize, f64) {
    if n < 2 {
        (t, t, dt)
    } else if t == 0 {
        (1, 0, dt)
    } else if t == n - 1 {
        (n - 1, n - 2, dt)
    } else {
        (t + 1, t - 1, 2.0 * dt)
    }
}

/// The arrays of `motion.npz` at `out_fps`: the motion resampled ([`resample`]), body
/// poses from `fk` at the resampled frames, velocities by central differences in time
/// (one-sided at the ends); angular velocity ω = axis_angle(q_{t+1} ⊗ q_{t−1}⁻¹) / (2 dt)
/// in the world frame.
pub fn motion_arrays(
    m: &RobotMotion,
    fk: BodyFk,
    out_fps: f64,
) -> Result<MotionArrays, MotionError> {
    let r = resample(m, out_fps)?;
    let (body_pos_w, body_quat_w) = body_poses(fk, &r)?;
    let t_n = r.frames();
    let b_n = r.body_names.len();
    let dt = 1.0 / out_fps;
    let mut joint_vel = Vec::with_capacity(t_n);
    let mut body_lin_vel_w = Vec::with_capacity(t_n);
    let mut body_ang_vel_w = Vec::with_capacity(t_n);
    for t in 0..t_n {
        let (hi, lo, h) = stencil(t, t_n, dt);
        joint_vel.push(
            r.joint_pos[hi]
                .iter()
                .zip(&r.joint_pos[lo])
                .map(|(a, b)| (a - b) / h)
                .collect::<Vec<f64>>(),
        );
        let mut lin = Vec::with_capacity(b_n);
        let mut ang = Vec::with_capacity(b_n);
        for b in 0..b_n {
            let (p1, p0) = (&body_pos_w[hi][b], &body_pos_w[lo][b]);
            lin.push([
                (p1[0] - p0[0]) / h,
                (p1[1] - p0[1]) / h,
                (p1[2] - p0[2]) / h,
            ]);
            let dq = qmul(&body_quat_w[hi][b], &qconj(&body_quat_w[lo][b]));
            let w = axis_angle(&dq);
            ang.push([w[0] / h, w[1] / h, w[2] / h]);
        }
        body_lin_vel_w.push(lin);
        body_ang_vel_w.push(ang);
    }
    Ok(MotionArrays {
        fps: out_fps,
        joint_names: r.joint_names,
        body_names: r.body_names,
        root_pos: r.root_pos,
        root_quat_w: r.root_quat_wxyz,
        joint_pos: r.joint_pos,
        joint_vel,
        body_pos_w,
        body_quat_w,
        body_lin_vel_w,
        body_ang_vel_w,
    })
}

fn flat<const N: usize>(v: &[Vec<[f64; N]>]) -> Vec<f64> {
    v.iter().flatten().flatten().copied().collect()
}

/// Writes `motion.npz` at 50 fps ([`NPZ_FPS`]): see the module documentation for the keys.
pub fn write_motion_npz(path: &Path, m: &RobotMotion, fk: BodyFk) -> Result<(), MotionIoError> {
    let a = motion_arrays(m, fk, NPZ_FPS)
        .and_then(|a| a.check_finite().map(|()| a))
        .map_err(|source| MotionIoError::Motion {
            path: path.to_path_buf(),
            source,
        })?;
    let t_n = a.frames();
    let nq = a.joint_names.len();
    let b_n = a.body_names.len();
    let c = Compression::Deflate(6);
    let mut w = NpzWriter::create(path)?;
    w.write_scalar("fps", a.fps)?;
    w.write_strings("joint_names", &[nq], &a.joint_names, c)?;
    w.write_strings("body_names", &[b_n], &a.body_names, c)?;
    let rows = |v: &[Vec<f64>]| v.iter().flatten().copied().collect::<Vec<f64>>();
    w.write("joint_pos", &[t_n, nq], &rows(&a.joint_pos), c)?;
    w.write("joint_vel", &[t_n, nq], &rows(&a.joint_vel), c)?;
    w.write("body_pos_w", &[t_n, b_n, 3], &flat(&a.body_pos_w), c)?;
    w.write("body_quat_w", &[t_n, b_n, 4], &flat(&a.body_quat_w), c)?;
    w.write(
        "body_lin_vel_w",
        &[t_n, b_n, 3],
        &flat(&a.body_lin_vel_w),
        c,
    )?;
    w.write(
        "body_ang_vel_w",
        &[t_n, b_n, 3],
        &flat(&a.body_ang_vel_w),
        c,
    )?;
    let root_pos: Vec<f64> = a.root_pos.iter().flatten().copied().collect();
    let root_quat: Vec<f64> = a.root_quat_w.iter().flatten().copied().collect();
    w.write("root_pos", &[t_n, 3], &root_pos, c)?;
    w.write("root_quat_w", &[t_n, 4], &root_quat, c)?;
    w.write_strings("quat_order", &[1], &["wxyz"], Compression::Stored)?;
    w.finish()?;
    Ok(())
}

/// Writes `motion_gmr.pkl` at the clip's fps: a pickled dict `fps` (float), `root_pos`
/// (T,3), `root_rot` (T,4) **xyzw**, `dof_pos` (T,nq), `local_body_pos` (T,B,3): body
/// positions from `fk` in the root frame (R_rootᵀ (p_body − root_pos)), and
/// `link_body_list` (list of body names); arrays are `numpy.ndarray` float64.
pub fn write_motion_gmr_pkl(path: &Path, m: &RobotMotion, fk: BodyFk) -> Result<(), MotionIoError> {
    let motion_err = |source| MotionIoError::Motion {
        path: path.to_path_buf(),
        source,
    };
    m.check().map_err(motion_err)?;
    let (body_pos, _) = body_poses(fk, m).map_err(motion_err)?;
    let t_n = m.frames();
    let nq = m.joint_names.len();
    let b_n = m.body_names.len();
    let root_pos: Vec<f64> = m.root_pos.iter().flatten().copied().collect();
    let root_rot: Vec<f64> = m
        .root_quat_wxyz
        .iter()
        .flat_map(|q| [q[1], q[2], q[3], q[0]])
        .collect();
    let dof_pos: Vec<f64> = m.joint_pos.iter().flatten().copied().collect();
    let mut local = Vec::with_capacity(t_n * b_n * 3);
    for (t, ((p, q), bodies)) in m
        .root_pos
        .iter()
        .zip(&m.root_quat_wxyz)
        .zip(&body_pos)
        .enumerate()
    {
        let inv = qconj(&qnormalize(*q));
        for (b, bp) in bodies.iter().enumerate() {
            let v = qrotate(&inv, &[bp[0] - p[0], bp[1] - p[1], bp[2] - p[2]]);
            finite_row(t, "local_body_pos", &v, |i| {
                body_column(&m.body_names, b, XYZ[i])
            })
            .map_err(motion_err)?;
            local.extend(v);
        }
    }

    let pickle_err = |source| MotionIoError::Pickle {
        path: path.to_path_buf(),
        source,
    };
    let mut w = PickleWriter::new();
    w.proto();
    w.empty_dict();
    w.mark();
    (|| {
        w.unicode("fps")?;
        w.float(m.fps);
        w.unicode("root_pos")?;
        w.ndarray_f64(&[t_n, 3], &root_pos)?;
        w.unicode("root_rot")?;
        w.ndarray_f64(&[t_n, 4], &root_rot)?;
        w.unicode("dof_pos")?;
        w.ndarray_f64(&[t_n, nq], &dof_pos)?;
        w.unicode("local_body_pos")?;
        w.ndarray_f64(&[t_n, b_n, 3], &local)?;
        w.unicode("link_body_list")?;
        w.str_list(&m.body_names)
    })()
    .map_err(pickle_err)?;
    w.setitems();
    w.stop();
    write_file(path, &w.into_bytes())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests;
