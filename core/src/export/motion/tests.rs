use super::*;
use crate::npz::{ArrayData, Dim, NpzReader};

fn names(prefix: &str, n: usize) -> Vec<String> {
    (0..n).map(|i| format!("{prefix}_{i}")).collect()
}

/// Unit quaternion (w x y z) of a rotation by `angle` about the unit `axis`.
fn axis_quat(axis: [f64; 3], angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dist<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Distance between quaternions up to sign.
fn qdist(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let neg = [-b[0], -b[1], -b[2], -b[3]];
    dist(a, b).min(dist(a, &neg))
}

const AXIS: [f64; 3] = [0.36, -0.48, 0.8];
const V: [f64; 3] = [0.7, -0.3, 0.05];
const P0: [f64; 3] = [0.1, 0.2, 0.78];

/// An analytic motion at `fps`, T frames: root translating at `V`, rotating at `omega`
/// rad/s about `AXIS` (world), joint j a ramp 0.1·j + (0.5 + j)·t.
fn analytic(fps: f64, t_n: usize, nq: usize, omega: f64, bodies: Vec<String>) -> RobotMotion {
    let axis = unit(AXIS);
    let q0 = axis_quat(unit([0.0, 0.0, 1.0]), 0.4);
    let mut m = RobotMotion {
        fps,
        joint_names: names("joint", nq),
        body_names: bodies,
        root_pos: vec![],
        root_quat_wxyz: vec![],
        joint_pos: vec![],
    };
    for i in 0..t_n {
        let t = i as f64 / fps;
        m.root_pos
            .push([P0[0] + V[0] * t, P0[1] + V[1] * t, P0[2] + V[2] * t]);
        m.root_quat_wxyz
            .push(qmul(&axis_quat(axis, omega * t), &q0));
        m.joint_pos.push(
            (0..nq)
                .map(|j| 0.1 * j as f64 + (0.5 + j as f64) * t)
                .collect(),
        );
    }
    m
}

/// Body offset from the root (root frame) of the rigid second body in [`two_body_fk`].
const R0: [f64; 3] = [0.3, -0.2, 0.4];

/// FK of a root body and one body rigidly offset by `R0` in the root frame.
fn two_body_fk(p: &[f64; 3], q: &[f64; 4], _j: &[f64]) -> Vec<([f64; 3], [f64; 4])> {
    let r = qrotate(q, &R0);
    vec![(*p, *q), ([p[0] + r[0], p[1] + r[1], p[2] + r[2]], *q)]
}

/// A chain-like FK: body b sits at the root plus the root-frame offset (0.1·b, 0, −0.05·b),
/// turned about z by the sum of the first b joint angles.
fn chain_fk(p: &[f64; 3], q: &[f64; 4], j: &[f64], b_n: usize) -> Vec<([f64; 3], [f64; 4])> {
    (0..b_n)
        .map(|b| {
            let turn: f64 = j.iter().take(b).sum();
            let qb = qmul(q, &axis_quat([0.0, 0.0, 1.0], turn));
            let r = qrotate(q, &[0.1 * b as f64, 0.0, -0.05 * b as f64]);
            ([p[0] + r[0], p[1] + r[1], p[2] + r[2]], qb)
        })
        .collect()
}

#[test]
fn motion_csv_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.csv");
    let mut m = analytic(30.0, 17, 29, 1.3, names("body", 30));
    m.root_pos[3] = [-0.0, 1e-300, 123456789.12345679];
    m.joint_pos[5][0] = std::f64::consts::PI;
    m.joint_pos[5][1] = -1e-17;
    m.joint_pos[5][2] = 0.1 + 0.2;
    m.joint_pos[6][28] = f64::MAX;
    write_motion_csv(&path, &m).unwrap();
    assert!(!dir.path().join("motion.csv.partial").exists());
    let back = read_motion_csv(&path, 30.0, m.joint_names.clone(), m.body_names.clone()).unwrap();
    let bits = |m: &RobotMotion| -> Vec<u64> {
        let mut v = vec![];
        for t in 0..m.frames() {
            v.extend(m.root_pos[t].iter().map(|x| x.to_bits()));
            v.extend(m.root_quat_wxyz[t].iter().map(|x| x.to_bits()));
            v.extend(m.joint_pos[t].iter().map(|x| x.to_bits()));
        }
        v
    };
    assert_eq!(back.frames(), 17);
    assert_eq!(bits(&back), bits(&m));
    assert_eq!(back, m);
}

#[test]
fn motion_csv_columns_put_quaternion_xyzw() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.csv");
    // Distinct w, x, y, z.
    let q = qnormalize([0.9, 0.1, -0.2, 0.3]);
    let m = RobotMotion {
        fps: 30.0,
        joint_names: names("j", 2),
        body_names: names("b", 1),
        root_pos: vec![[1.0, 2.0, 3.0]; 2],
        root_quat_wxyz: vec![q; 2],
        joint_pos: vec![vec![0.25, -0.5]; 2],
    };
    write_motion_csv(&path, &m).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    for r in &rows {
        assert_eq!(r.len(), 9);
        assert_eq!(&r[0..3], &[1.0, 2.0, 3.0]);
        assert_eq!(&r[3..7], &[q[1], q[2], q[3], q[0]], "x y z w");
        assert_eq!(&r[7..], &[0.25, -0.5]);
    }
    // No header: the first line is numbers.
    assert!(text.starts_with("1.0,2.0,3.0,"), "{text}");
}

#[test]
fn motion_csv_errors_name_file_row_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.csv");
    let j = names("j", 2);
    let good = "0,0,1,0,0,0,1,0.1,0.2";
    std::fs::write(&path, format!("{good}\n0,0,1,0,0,0,1,0.1\n")).unwrap();
    let e = read_motion_csv(&path, 30.0, j.clone(), vec![]).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(
            e,
            MotionIoError::Columns {
                row: 2,
                expected: 9,
                found: 8,
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("row 2") && msg.contains("expected 9") && msg.contains("found 8"),
        "{msg}"
    );
    assert!(msg.ends_with(&path.display().to_string()), "{msg}");

    std::fs::write(&path, format!("{good}\r\n\n0,0,1,0,0,x,1,0.1,0.2\n")).unwrap();
    let e = read_motion_csv(&path, 30.0, j.clone(), vec![]).unwrap_err();
    assert!(
        matches!(
            e,
            MotionIoError::Number {
                row: 3,
                column: 6,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("row 3, column 6"), "{e}");

    std::fs::write(&path, "0,0,1,0,0,0,1,0.1,NaN\n").unwrap();
    let e = read_motion_csv(&path, 30.0, j.clone(), vec![]).unwrap_err();
    assert!(
        matches!(
            e,
            MotionIoError::Number {
                row: 1,
                column: 9,
                ..
            }
        ),
        "{e}"
    );

    std::fs::write(&path, "0,0,1,0,0,0,2,0.1,0.2\n").unwrap();
    let e = read_motion_csv(&path, 30.0, j.clone(), vec![]).unwrap_err();
    assert!(
        matches!(
            e,
            MotionIoError::Motion {
                source: MotionError::NotUnit { frame: 0, .. },
                ..
            }
        ),
        "{e}"
    );

    std::fs::write(&path, "\n").unwrap();
    let e = read_motion_csv(&path, 30.0, j.clone(), vec![]).unwrap_err();
    assert!(matches!(e, MotionIoError::Empty { .. }), "{e}");

    let e = read_motion_csv(&dir.path().join("none.csv"), 30.0, j, vec![]).unwrap_err();
    assert!(matches!(e, MotionIoError::Io { op: "read", .. }), "{e}");
}

#[test]
fn motion_writers_reject_inconsistent_motions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.csv");
    let mut m = analytic(30.0, 4, 3, 1.0, names("b", 2));
    m.joint_pos[2].pop();
    let e = write_motion_csv(&path, &m).unwrap_err();
    assert!(
        e.to_string()
            .contains("frame 2: joint_pos has 2 values, expected 3"),
        "{e}"
    );
    assert!(!path.exists());
    let m = analytic(30.0, 4, 3, 1.0, names("b", 3));
    let e = write_motion_npz(&dir.path().join("m.npz"), &m, &two_body_fk).unwrap_err();
    assert!(
        matches!(
            e,
            MotionIoError::Motion {
                source: MotionError::FkBodyCount {
                    expected: 3,
                    found: 2,
                    ..
                },
                ..
            }
        ),
        "{e}"
    );
    assert!(!dir.path().join("m.npz").exists());
}

#[test]
fn motion_resample_30_to_50_is_exact_on_ramps_and_constant_rotation() {
    let omega = 5.0; // 10 rad over 2 s: the quaternion passes w < 0.
    for t_n in [61usize, 62, 2, 1] {
        let mut m = analytic(30.0, t_n, 4, omega, vec![]);
        // Same rotations, alternate signs: slerp must take the shortest arc.
        for (i, q) in m.root_quat_wxyz.iter_mut().enumerate() {
            if i % 2 == 1 {
                *q = [-q[0], -q[1], -q[2], -q[3]];
            }
        }
        let r = resample(&m, 50.0).unwrap();
        let want = ((t_n - 1) as f64 * 50.0 / 30.0).floor() as usize + 1;
        assert_eq!(r.frames(), want, "T = {t_n}");
        assert_eq!(r.fps, 50.0);
        let exact = analytic(50.0, want, 4, omega, vec![]);
        for k in 0..want {
            assert!(dist(&r.root_pos[k], &exact.root_pos[k]) < 1e-12, "k {k}");
            let e = qdist(&r.root_quat_wxyz[k], &exact.root_quat_wxyz[k]);
            assert!(e < 1e-12, "T {t_n} k {k}: {e}");
            for j in 0..4 {
                assert!((r.joint_pos[k][j] - exact.joint_pos[k][j]).abs() < 1e-12);
            }
        }
    }
    // The end is included when it lies on the grid: 31 frames at 30 fps = 1 s → 51 frames.
    let m = analytic(30.0, 31, 1, 1.0, vec![]);
    let r = resample(&m, 50.0).unwrap();
    assert_eq!(r.frames(), 51);
    assert_eq!(r.root_pos[50], m.root_pos[30]);
    assert_eq!(r.root_quat_wxyz[50], m.root_quat_wxyz[30]);
    // Grid hits reproduce input frames exactly (k = 5 ↔ i = 3).
    assert_eq!(r.joint_pos[5], m.joint_pos[3]);
    assert!(resample(&m, 0.0).is_err());
}

#[test]
fn motion_velocities_of_an_analytic_motion() {
    let omega = 1.0;
    let m = analytic(30.0, 61, 3, omega, names("body", 2));
    let a = motion_arrays(&m, &two_body_fk, 50.0).unwrap();
    assert_eq!(a.frames(), 101);
    let w = {
        let ax = unit(AXIS);
        [ax[0] * omega, ax[1] * omega, ax[2] * omega]
    };
    // Central differences on the rotating offset r(t): truncation error h²/6 · |r'''| with
    // |r'''| = ω³ |r| (h = 1/50 s): about 3.6e-5 m/s here, so 1e-4 is a safe bound while a
    // wrong formula (e.g. missing ω × r, ≈ 0.54 m/s) fails by far.
    let h: f64 = 1.0 / 50.0;
    let r_len = dist(&R0, &[0.0; 3]);
    let bound = h * h / 6.0 * omega.powi(3) * r_len * 1.01;
    assert!(bound < 1e-4);
    let mut max_offset_err: f64 = 0.0;
    for t in 1..a.frames() - 1 {
        let root_v = &a.body_lin_vel_w[t][0];
        assert!(dist(root_v, &V) < 1e-9, "t {t}: {root_v:?}");
        for b in 0..2 {
            let e = dist(&a.body_ang_vel_w[t][b], &w);
            assert!(
                e < 1e-9,
                "t {t} body {b}: {:?} vs {w:?}",
                a.body_ang_vel_w[t][b]
            );
        }
        let r = qrotate(&a.body_quat_w[t][0], &R0);
        let wxr = cross(w, r);
        let want = [V[0] + wxr[0], V[1] + wxr[1], V[2] + wxr[2]];
        let e = dist(&a.body_lin_vel_w[t][1], &want);
        max_offset_err = max_offset_err.max(e);
        assert!(e <= bound, "t {t}: {e} > {bound}");
        for j in 0..3 {
            assert!((a.joint_vel[t][j] - (0.5 + j as f64)).abs() < 1e-9);
        }
    }
    assert!(max_offset_err > 0.0);
    // One-sided at the ends: still exact for the linear translation and constant rotation.
    for t in [0, a.frames() - 1] {
        assert!(dist(&a.body_lin_vel_w[t][0], &V) < 1e-9);
        assert!(dist(&a.body_ang_vel_w[t][0], &w) < 1e-9);
    }
    // One frame: zero velocities.
    let one = analytic(30.0, 1, 3, omega, names("body", 2));
    let a = motion_arrays(&one, &two_body_fk, 50.0).unwrap();
    assert_eq!(a.frames(), 1);
    assert_eq!(a.body_lin_vel_w[0][1], [0.0; 3]);
    assert_eq!(a.joint_vel[0], vec![0.0; 3]);
}

fn g1_like(t_n: usize) -> RobotMotion {
    analytic(30.0, t_n, 29, 0.8, names("link", 30))
}

fn g1_fk(p: &[f64; 3], q: &[f64; 4], j: &[f64]) -> Vec<([f64; 3], [f64; 4])> {
    chain_fk(p, q, j, 30)
}

#[test]
fn motion_npz_reads_back_with_keys_shapes_and_names() {
    let dir = tempfile::tempdir().unwrap();
    let npz = dir.path().join("motion.npz");
    let csv = dir.path().join("motion.csv");
    let m = g1_like(46); // 1.5 s
    write_motion_npz(&npz, &m, &g1_fk).unwrap();
    write_motion_csv(&csv, &m).unwrap();
    let k_n = 76;
    let mut r = NpzReader::open(&npz).unwrap();
    let keys = [
        "fps",
        "joint_names",
        "body_names",
        "joint_pos",
        "joint_vel",
        "body_pos_w",
        "body_quat_w",
        "body_lin_vel_w",
        "body_ang_vel_w",
        "root_pos",
        "root_quat_w",
        "quat_order",
    ];
    assert_eq!(r.keys(), &keys.map(String::from)[..]);
    let shapes: [(&str, Vec<usize>); 10] = [
        ("fps", vec![]),
        ("joint_pos", vec![k_n, 29]),
        ("joint_vel", vec![k_n, 29]),
        ("body_pos_w", vec![k_n, 30, 3]),
        ("body_quat_w", vec![k_n, 30, 4]),
        ("body_lin_vel_w", vec![k_n, 30, 3]),
        ("body_ang_vel_w", vec![k_n, 30, 3]),
        ("root_pos", vec![k_n, 3]),
        ("root_quat_w", vec![k_n, 4]),
        ("quat_order", vec![1]),
    ];
    for (k, shape) in shapes {
        let a = r.read(k).unwrap();
        assert_eq!(a.shape, shape, "{k}");
        if k != "quat_order" {
            assert!(matches!(a.data, ArrayData::F64(_)), "{k} is f64");
        }
    }
    assert_eq!(r.read_f64("fps", &[]).unwrap().data, vec![50.0]);
    assert_eq!(
        r.read_strings("quat_order", &[Dim::Is(1)]).unwrap().data,
        vec!["wxyz"]
    );
    assert_eq!(
        r.read_strings("joint_names", &[Dim::Is(29)]).unwrap().data,
        m.joint_names
    );
    assert_eq!(
        r.read_strings("body_names", &[Dim::Is(30)]).unwrap().data,
        m.body_names
    );

    let quat = r
        .read_f64("body_quat_w", &[Dim::Is(k_n), Dim::Is(30), Dim::Is(4)])
        .unwrap()
        .data;
    for q in quat.chunks(4) {
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-12, "{n}");
    }
    // Body 0 of chain_fk is the root: at the common times (csv frame 3i ↔ npz frame 5i) its
    // wxyz quaternion is the csv's x y z w columns reordered.
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    let pos = r
        .read_f64("body_pos_w", &[Dim::Is(k_n), Dim::Is(30), Dim::Is(3)])
        .unwrap()
        .data;
    let jp = r
        .read_f64("joint_pos", &[Dim::Is(k_n), Dim::Is(29)])
        .unwrap()
        .data;
    let mut common = 0;
    for (i, row) in rows.iter().enumerate().step_by(3) {
        let k = i / 3 * 5;
        let q = &quat[k * 120..k * 120 + 4];
        let want = [row[6], row[3], row[4], row[5]];
        for c in 0..4 {
            assert!(
                (q[c] - want[c]).abs() < 1e-12,
                "csv row {i}: {q:?} vs {want:?}"
            );
        }
        for c in 0..3 {
            assert!((pos[k * 90 + c] - row[c]).abs() < 1e-12);
        }
        assert_eq!(&jp[k * 29..k * 29 + 29], &row[7..]);
        common += 1;
    }
    assert_eq!(common, 16);
}

/// `MESHMIMIC_NPZ_PY=1 cargo test -p meshmimic-core motion_python` (python3 with numpy;
/// `MESHMIMIC_PY` picks another interpreter, e.g. a NumPy 1.x venv). Skipped otherwise.
#[test]
fn motion_python_reads_npz_and_pickle() {
    if std::env::var_os("MESHMIMIC_NPZ_PY").is_none() {
        return;
    }
    let py = std::env::var("MESHMIMIC_PY").unwrap_or_else(|_| "python3".into());
    let dir = tempfile::tempdir().unwrap();
    let m = g1_like(46);
    write_motion_csv(&dir.path().join("motion.csv"), &m).unwrap();
    write_motion_npz(&dir.path().join("motion.npz"), &m, &g1_fk).unwrap();
    write_motion_gmr_pkl(&dir.path().join("motion_gmr.pkl"), &m, &g1_fk).unwrap();
    let script = r#"
import sys, os, pickle, warnings
warnings.simplefilter("error")
import numpy as np
d = sys.argv[1]
csv = np.loadtxt(os.path.join(d, "motion.csv"), delimiter=",")
assert csv.shape == (46, 36), csv.shape
z = np.load(os.path.join(d, "motion.npz"), allow_pickle=False)
assert float(z["fps"]) == 50.0
jn = [str(s) for s in z["joint_names"]]
bn = [str(s) for s in z["body_names"]]
assert jn == ["joint_%d" % i for i in range(29)], jn
assert bn == ["link_%d" % i for i in range(30)], bn
for k, s in [("joint_pos", (76, 29)), ("joint_vel", (76, 29)), ("body_pos_w", (76, 30, 3)),
             ("body_quat_w", (76, 30, 4)), ("body_lin_vel_w", (76, 30, 3)),
             ("body_ang_vel_w", (76, 30, 3)), ("root_pos", (76, 3)), ("root_quat_w", (76, 4))]:
    assert z[k].shape == s and z[k].dtype == np.float64, (k, z[k].shape, z[k].dtype)
assert list(z["quat_order"]) == ["wxyz"]
assert np.allclose(np.linalg.norm(z["body_quat_w"], axis=-1), 1.0, atol=1e-12)
assert np.allclose(z["body_quat_w"][::5, 0], csv[::3][:, [6, 3, 4, 5]], atol=1e-12)
with open(os.path.join(d, "motion_gmr.pkl"), "rb") as f:
    g = pickle.load(f)
assert isinstance(g, dict) and sorted(g) == sorted(
    ["fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"]), sorted(g)
assert isinstance(g["fps"], float) and g["fps"] == 30.0
for k, s in [("root_pos", (46, 3)), ("root_rot", (46, 4)), ("dof_pos", (46, 29)),
             ("local_body_pos", (46, 30, 3))]:
    a = g[k]
    assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == s, (k, type(a), a.dtype, a.shape)
    assert a.flags["C_CONTIGUOUS"] and a.flags["WRITEABLE"], k
assert np.array_equal(g["root_rot"], csv[:, 3:7]), "root_rot is the csv's x y z w"
assert np.array_equal(g["root_pos"], csv[:, 0:3])
assert np.array_equal(g["dof_pos"], csv[:, 7:])
assert isinstance(g["link_body_list"], list) and all(isinstance(s, str) for s in g["link_body_list"])
assert g["link_body_list"] == bn
# local_body_pos: body b of the test FK sits at (0.1 b, 0, -0.05 b) in the root frame.
want = np.stack([0.1 * np.arange(30), np.zeros(30), -0.05 * np.arange(30)], axis=-1)
assert np.allclose(g["local_body_pos"], want[None], atol=1e-12)
g["root_pos"][0, 0] += 1.0  # a real, writeable array
print("ok numpy", np.__version__)
"#;
    let out = std::process::Command::new(&py)
        .arg("-c")
        .arg(script)
        .arg(dir.path())
        .output()
        .unwrap();
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{log}");
    eprintln!("{log}");
}

/// End-to-end smoke test of `tools/check_export.py` on a tiny scene: a free capsule body
/// `pelvis` over a box. `MESHMIMIC_MUJOCO_PY=1` (python3 with numpy and mujoco); skipped
/// otherwise.
#[test]
fn motion_check_export_script_smoke() {
    if std::env::var_os("MESHMIMIC_MUJOCO_PY").is_none() {
        return;
    }
    let py = std::env::var("MESHMIMIC_PY").unwrap_or_else(|_| "python3".into());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/check_export.py");
    let scene = r#"<mujoco model="smoke">
  <worldbody>
    <geom name="ground" type="box" size="3 3 0.05" pos="0 0 -0.05"/>
    <body name="pelvis" pos="0 0 1">
      <freejoint name="root"/>
      <geom name="pelvis_capsule" type="capsule" size="0.05 0.2"/>
    </body>
  </worldbody>
</mujoco>
"#;
    let root_fk = |p: &[f64; 3], q: &[f64; 4], _j: &[f64]| vec![(*p, *q)];
    let export = |dir: &Path, z0: f64, npz_fk: BodyFk| {
        std::fs::write(dir.join("scene.xml"), scene).unwrap();
        std::fs::write(dir.join("report.json"), r#"{"fps": 30.0}"#).unwrap();
        let mut m = analytic(30.0, 31, 0, 0.7, vec!["pelvis".into()]);
        // Keep the capsule upright-ish and low: rotate about z only.
        for (i, q) in m.root_quat_wxyz.iter_mut().enumerate() {
            *q = axis_quat([0.0, 0.0, 1.0], 0.05 * i as f64);
        }
        for p in &mut m.root_pos {
            p[2] = z0;
        }
        write_motion_csv(&dir.join("motion.csv"), &m).unwrap();
        write_motion_npz(&dir.join("motion.npz"), &m, npz_fk).unwrap();
        write_motion_gmr_pkl(&dir.join("motion_gmr.pkl"), &m, &root_fk).unwrap();
    };
    let run = |dir: &Path| {
        let out = std::process::Command::new(&py)
            .arg(&script)
            .arg(dir)
            .output()
            .unwrap();
        let log = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), log)
    };
    // Capsule bottom at 0.255 − 0.25 = 5 mm above the box: passes.
    let ok = tempfile::tempdir().unwrap();
    export(ok.path(), 0.255, &root_fk);
    let (pass, log) = run(ok.path());
    assert!(pass, "{log}");
    assert!(log.contains("\"ok\": true"), "{log}");
    // 3 cm into the box: fails on penetration.
    let deep = tempfile::tempdir().unwrap();
    export(deep.path(), 0.22, &root_fk);
    let (pass, log) = run(deep.path());
    assert!(!pass && log.contains("penetration"), "{log}");
    // Body positions in the npz 1 mm off MuJoCo's: fails on body_pos_w.
    let off = |p: &[f64; 3], q: &[f64; 4], _j: &[f64]| vec![([p[0] + 1e-3, p[1], p[2]], *q)];
    let wrong = tempfile::tempdir().unwrap();
    export(wrong.path(), 0.3, &off);
    let (pass, log) = run(wrong.path());
    assert!(!pass && log.contains("body_pos_w"), "{log}");
    eprintln!("{log}");
}

/// `motion.csv`, `motion.npz` and `motion_gmr.pkl` refuse a motion with a NaN, naming the
/// frame and the joint, and create no file (nor a `.partial`).
#[test]
fn motion_writers_refuse_non_finite_values_before_creating_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = analytic(30.0, 5, 3, 1.0, names("b", 2));
    m.joint_pos[2][1] = f64::NAN;
    let csv = dir.path().join("motion.csv");
    let npz = dir.path().join("motion.npz");
    let pkl = dir.path().join("motion_gmr.pkl");
    let errors = [
        write_motion_csv(&csv, &m).unwrap_err(),
        write_motion_npz(&npz, &m, &two_body_fk).unwrap_err(),
        write_motion_gmr_pkl(&pkl, &m, &two_body_fk).unwrap_err(),
    ];
    for (e, path) in errors.iter().zip([&csv, &npz, &pkl]) {
        assert!(
            matches!(
                e,
                MotionIoError::Motion {
                    source: MotionError::NotFinite {
                        frame: 2,
                        what: "joint_pos",
                        ..
                    },
                    ..
                }
            ),
            "{e}"
        );
        let msg = e.to_string();
        for n in [
            "frame 2",
            "joint_pos",
            "joint \"joint_1\" (index 1)",
            "expected a finite number, found NaN",
            &*path.display().to_string(),
        ] {
            assert!(msg.contains(n), "message lacks {n:?}: {msg}");
        }
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "files left behind: {left:?}");

    // The root: frame 4, z.
    let mut m = analytic(30.0, 5, 3, 1.0, names("b", 2));
    m.root_pos[4][2] = f64::INFINITY;
    let e = write_motion_csv(&csv, &m).unwrap_err().to_string();
    assert!(
        e.contains("frame 4: root_pos, z: expected a finite number, found inf"),
        "{e}"
    );
    assert!(!csv.exists());
}

/// A NaN body pose from the FK names the frame and the body; derived values that
/// overflow (velocities of a finite but huge motion) are caught before `motion.npz` is
/// created.
#[test]
fn motion_writers_refuse_non_finite_fk_and_derived_values() {
    let dir = tempfile::tempdir().unwrap();
    let m = analytic(30.0, 5, 3, 1.0, names("b", 2));
    // Frame 2 (t = 2/30 s) has joint 0 = 0.5 · t.
    let nan_fk = |p: &[f64; 3], q: &[f64; 4], j: &[f64]| {
        let mut v = two_body_fk(p, q, j);
        if (j[0] - 0.5 * 2.0 / 30.0).abs() < 1e-12 {
            v[1].0[1] = f64::NAN;
        }
        v
    };
    let pkl = dir.path().join("motion_gmr.pkl");
    let e = write_motion_gmr_pkl(&pkl, &m, &nan_fk)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(
            "frame 2: a body position from the FK, body \"b_1\" (index 1) y: expected a finite number, found NaN"
        ),
        "{e}"
    );
    assert!(!pkl.exists());

    let mut m = analytic(30.0, 4, 3, 1.0, names("b", 2));
    m.root_pos[1][0] = 1.7e308;
    m.root_pos[2][0] = -1.7e308;
    m.check().unwrap();
    let npz = dir.path().join("motion.npz");
    let e = write_motion_npz(&npz, &m, &two_body_fk).unwrap_err();
    assert!(
        matches!(
            e,
            MotionIoError::Motion {
                source: MotionError::NotFinite {
                    what: "body_lin_vel_w",
                    ..
                },
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("body \"b_0\" (index 0) x: expected a finite number, found inf"),
        "{e}"
    );
    assert!(!npz.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}
