#!/usr/bin/env python3
"""End-to-end check of a MeshMimic export folder (DESIGN.md, "Export folder").

Usage: check_export.py EXPORT_DIR [--csv-fps FPS]

Needs numpy and mujoco. Checks:

1. `scene.xml` loads in MuJoCo; its first joint is a free joint at qpos[0:7] and every
   name in motion.npz's `joint_names` is a 1-dof joint at qpos address 7 + i (so the CSV's
   joint columns are MJCF order); every name in `body_names` is a body of the model.
2. `motion.csv` (root xyz, quaternion x y z w, joints): for every row, qpos = [xyz,
   w x y z (reordered from x y z w), joints], mj_forward.
3. `motion.npz`: keys, dtypes, shapes, names, fps, `quat_order` (if present) "wxyz", unit
   quaternions, joint_vel / body_lin_vel_w consistent with central differences; at the
   times common to both rates (csv frame i at i/fps and npz frame k at k/fps_npz within
   1e-9 s): MuJoCo's `xpos` of each body vs `body_pos_w` (max error <= 1e-4 m), `xquat` vs
   `body_quat_w` (up to sign, <= 1e-3 rad), csv joints vs `joint_pos` (<= 1e-6 rad).
4. Contacts from mj_forward at every csv frame: for each contact between a robot geom and
   a terrain geom (terrain: geoms on the world body or on bodies welded to it), the
   penetration -dist <= 0.01 m over all frames. Fails if no robot geom can collide with
   the terrain at all (the check would be vacuous).
5. `motion_gmr.pkl` (plain pickle.load): a dict with fps (float), root_pos (T,3),
   root_rot (T,4) x y z w, dof_pos (T,nq), local_body_pos (T,B,3) as float64 ndarrays
   equal to the csv (root, quaternion, joints) and to MuJoCo's body positions in the root
   frame (<= 1e-4 m), link_body_list a list of str equal to `body_names`.

The csv rate comes from --csv-fps, else report.json's "fps", else the pickle's "fps".
Prints readable lines on stderr and one JSON summary line on stdout; exits 1 on any
failure (listed in the summary's "failures" and on stderr), 0 otherwise.
"""

import argparse
import json
import os
import pickle
import sys

import numpy as np

POS_TOL_M = 1e-4
QUAT_TOL_RAD = 1e-3
JOINT_TOL_RAD = 1e-6
PEN_TOL_M = 0.01
TIME_TOL_S = 1e-9
VEL_TOL = 1e-6

NPZ_KEYS = [
    "fps",
    "joint_names",
    "body_names",
    "joint_pos",
    "joint_vel",
    "body_pos_w",
    "body_quat_w",
    "body_lin_vel_w",
    "body_ang_vel_w",
]
PKL_KEYS = ["fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"]


def quat_angle(a, b):
    """Rotation angle between unit quaternions (w x y z), up to sign; arrays (..., 4)."""
    s = np.where(np.sum(a * b, axis=-1) < 0, -1.0, 1.0)[..., None]
    # Well conditioned near 0 (arccos of the dot product is not).
    return 2.0 * np.arctan2(np.linalg.norm(a - s * b, axis=-1), np.linalg.norm(a + s * b, axis=-1))


def quat_to_mat(q):
    """Rotation matrix of a unit quaternion w x y z."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class Checker:
    def __init__(self, export_dir, csv_fps):
        self.dir = export_dir
        self.csv_fps_arg = csv_fps
        self.failures = []
        self.summary = {"export_dir": export_dir}

    def fail(self, msg):
        self.failures.append(msg)
        print("FAIL: " + msg, file=sys.stderr)

    def info(self, key, value, text=None):
        self.summary[key] = value
        if text is not None:
            print(text, file=sys.stderr)

    def path(self, name):
        return os.path.join(self.dir, name)

    def run(self):
        missing = [
            f
            for f in ("scene.xml", "motion.csv", "motion.npz", "motion_gmr.pkl")
            if not os.path.isfile(self.path(f))
        ]
        if missing:
            self.fail("missing file(s): " + ", ".join(missing))
            return
        csv = np.loadtxt(self.path("motion.csv"), delimiter=",", ndmin=2, dtype=np.float64)
        if csv.shape[1] < 7 or csv.shape[0] == 0:
            self.fail(f"motion.csv: expected T rows of 7 + nq columns, found shape {csv.shape}")
            return
        t_csv, nq = csv.shape[0], csv.shape[1] - 7
        self.info("csv_frames", t_csv)
        self.info("joints", nq)

        npz = self.load_npz(t_csv, nq)
        gmr = self.load_pkl()
        fps = self.csv_fps(gmr)
        if fps is None:
            self.fail("no csv rate: pass --csv-fps or provide report.json 'fps'")
            return
        self.info("csv_fps", fps)
        if npz is None:
            return
        body_names = npz["body_names"]
        joint_names = npz["joint_names"]

        import mujoco

        model = mujoco.MjModel.from_xml_path(self.path("scene.xml"))
        data = mujoco.MjData(model)
        body_ids = self.check_model(mujoco, model, joint_names, body_names, nq)
        if body_ids is None:
            return

        # Terrain: geoms on the world body or bodies welded to it; robot: the rest.
        terrain = model.body_weldid[model.geom_bodyid] == 0
        robot = ~terrain
        can = 0
        for g in np.nonzero(robot)[0]:
            for h in np.nonzero(terrain)[0]:
                if (model.geom_contype[g] & model.geom_conaffinity[h]) or (
                    model.geom_contype[h] & model.geom_conaffinity[g]
                ):
                    can += 1
                    break
        self.info("robot_geoms_colliding_with_terrain", can)
        if can == 0:
            self.fail(
                "no robot geom can collide with a terrain geom (contype/conaffinity): "
                "the penetration check would be vacuous"
            )

        xpos = np.zeros((t_csv, len(body_ids), 3))
        xquat = np.zeros((t_csv, len(body_ids), 4))
        max_pen, pen_frame, deep_frames = 0.0, -1, 0
        for i in range(t_csv):
            row = csv[i]
            data.qpos[:] = model.qpos0
            data.qpos[0:3] = row[0:3]
            data.qpos[3:7] = row[[6, 3, 4, 5]]
            data.qpos[7 : 7 + nq] = row[7:]
            mujoco.mj_forward(model, data)
            xpos[i] = data.xpos[body_ids]
            xquat[i] = data.xquat[body_ids]
            frame_pen = 0.0
            for c in range(data.ncon):
                con = data.contact[c]
                if terrain[con.geom1] != terrain[con.geom2]:
                    frame_pen = max(frame_pen, -float(con.dist))
            if frame_pen > max_pen:
                max_pen, pen_frame = frame_pen, i
            if frame_pen > PEN_TOL_M:
                deep_frames += 1
        self.info("max_penetration_m", max_pen, f"max robot-terrain penetration {max_pen:.6f} m (csv frame {pen_frame if pen_frame >= 0 else 'none'})")
        self.info("penetration_frames_over_1cm", deep_frames)
        if max_pen > PEN_TOL_M:
            self.fail(
                f"penetration {max_pen:.4f} m > {PEN_TOL_M} m at csv frame {pen_frame} "
                f"({deep_frames} frames deeper than {PEN_TOL_M} m)"
            )

        self.compare_npz(npz, csv, fps, xpos, xquat)
        if gmr is not None:
            self.check_pkl(gmr, csv, fps, body_names, xpos)

    def csv_fps(self, gmr):
        if self.csv_fps_arg is not None:
            return float(self.csv_fps_arg)
        rp = self.path("report.json")
        if os.path.isfile(rp):
            with open(rp) as f:
                rep = json.load(f)
            if isinstance(rep, dict) and isinstance(rep.get("fps"), (int, float)):
                return float(rep["fps"])
        if isinstance(gmr, dict) and isinstance(gmr.get("fps"), (int, float)):
            return float(gmr["fps"])
        return None

    def load_npz(self, t_csv, nq):
        z = np.load(self.path("motion.npz"), allow_pickle=False)
        missing = [k for k in NPZ_KEYS if k not in z.files]
        if missing:
            self.fail("motion.npz: missing keys " + ", ".join(missing))
            return None
        out = {k: z[k] for k in z.files}
        out["joint_names"] = [str(s) for s in out["joint_names"].reshape(-1)]
        out["body_names"] = [str(s) for s in out["body_names"].reshape(-1)]
        fps = float(np.asarray(out["fps"]).reshape(-1)[0])
        out["fps"] = fps
        t, b = out["body_pos_w"].shape[0], len(out["body_names"])
        self.info("npz_frames", t)
        self.info("npz_fps", fps)
        self.info("bodies", b)
        ok = True
        if len(out["joint_names"]) != nq:
            self.fail(f"motion.npz: {len(out['joint_names'])} joint_names, motion.csv has {nq} joint columns")
            ok = False
        shapes = {
            "joint_pos": (t, nq),
            "joint_vel": (t, nq),
            "body_pos_w": (t, b, 3),
            "body_quat_w": (t, b, 4),
            "body_lin_vel_w": (t, b, 3),
            "body_ang_vel_w": (t, b, 3),
            "root_pos": (t, 3),
            "root_quat_w": (t, 4),
        }
        for k, s in shapes.items():
            if k not in out:
                continue
            a = out[k]
            if a.shape != s or a.dtype.kind != "f":
                self.fail(f"motion.npz: {k} has shape {a.shape} dtype {a.dtype}, expected {s} float")
                ok = False
        if "quat_order" in out and [str(s) for s in out["quat_order"].reshape(-1)] != ["wxyz"]:
            self.fail(f"motion.npz: quat_order is {out['quat_order']}, expected ['wxyz']")
        if not ok:
            return None
        if not (fps > 0):
            self.fail(f"motion.npz: fps {fps} is not > 0")
            return None
        norm_err = float(np.max(np.abs(np.linalg.norm(out["body_quat_w"], axis=-1) - 1.0))) if t * b else 0.0
        self.info("max_quat_norm_err", norm_err)
        if norm_err > 1e-6:
            self.fail(f"motion.npz: body_quat_w not unit (max |norm - 1| = {norm_err:.3g})")
        if t >= 2:
            dt = 1.0 / fps
            for vel, pos in (("joint_vel", "joint_pos"), ("body_lin_vel_w", "body_pos_w")):
                if out[pos].size == 0:
                    continue
                err = float(np.max(np.abs(np.gradient(out[pos], dt, axis=0) - out[vel])))
                if err > VEL_TOL * max(1.0, float(np.max(np.abs(out[vel])))):
                    self.fail(f"motion.npz: {vel} differs from the central differences of {pos} by {err:.3g}")
        return out

    def check_model(self, mujoco, model, joint_names, body_names, nq):
        if model.njnt == 0 or int(model.jnt_type[0]) != int(mujoco.mjtJoint.mjJNT_FREE) or model.jnt_qposadr[0] != 0:
            self.fail("scene.xml: the first joint is not a free joint at qpos[0:7]")
            return None
        if model.nq != 7 + nq:
            self.fail(f"scene.xml: nq = {model.nq}, motion.csv implies 7 + {nq}")
            return None
        ok = True
        for i, name in enumerate(joint_names):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                self.fail(f"scene.xml: no joint named {name!r}")
                ok = False
            elif model.jnt_qposadr[j] != 7 + i or int(model.jnt_type[j]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                self.fail(
                    f"scene.xml: joint {name!r} (#{i} in joint_names) is at qpos {model.jnt_qposadr[j]}, "
                    f"expected a hinge/slide at {7 + i}: the order is not MJCF order"
                )
                ok = False
        ids = []
        for name in body_names:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if b <= 0:
                self.fail(f"scene.xml: no body named {name!r} (besides world)")
                ok = False
            ids.append(b)
        return np.array(ids, dtype=int) if ok else None

    def compare_npz(self, npz, csv, fps, xpos, xquat):
        t_csv, t_npz, fps_npz = csv.shape[0], npz["body_pos_w"].shape[0], npz["fps"]
        dur_csv, dur_npz = (t_csv - 1) / fps, (t_npz - 1) / fps_npz
        if dur_npz > dur_csv + TIME_TOL_S or dur_npz < dur_csv - 1.0 / fps_npz - TIME_TOL_S:
            self.fail(f"motion.npz covers {dur_npz:.6f} s, motion.csv {dur_csv:.6f} s")
        pairs = []
        for k in range(t_npz):
            i = int(round(k / fps_npz * fps))
            if i < t_csv and abs(i / fps - k / fps_npz) <= TIME_TOL_S:
                pairs.append((i, k))
        self.info("common_frames", len(pairs))
        if not pairs:
            self.fail("no frame times common to motion.csv and motion.npz")
            return
        ci = np.array([p[0] for p in pairs])
        nk = np.array([p[1] for p in pairs])
        pos_err = float(np.max(np.linalg.norm(xpos[ci] - npz["body_pos_w"][nk], axis=-1)))
        quat_err = float(np.max(quat_angle(xquat[ci], npz["body_quat_w"][nk])))
        nq = csv.shape[1] - 7
        joint_err = float(np.max(np.abs(csv[ci, 7:] - npz["joint_pos"][nk]))) if nq else 0.0
        self.info("max_body_pos_err_m", pos_err, f"max |MuJoCo xpos - body_pos_w| {pos_err:.3g} m over {len(pairs)} common frames")
        self.info("max_body_quat_err_rad", quat_err, f"max xquat vs body_quat_w angle {quat_err:.3g} rad")
        self.info("max_joint_pos_err_rad", joint_err, f"max |csv joints - joint_pos| {joint_err:.3g} rad")
        if pos_err > POS_TOL_M:
            self.fail(f"body_pos_w differs from MuJoCo's xpos by {pos_err:.3g} m > {POS_TOL_M} m")
        if quat_err > QUAT_TOL_RAD:
            self.fail(f"body_quat_w differs from MuJoCo's xquat by {quat_err:.3g} rad > {QUAT_TOL_RAD} rad")
        if joint_err > JOINT_TOL_RAD:
            self.fail(f"joint_pos differs from motion.csv's joints by {joint_err:.3g} rad > {JOINT_TOL_RAD}")
        if "root_quat_w" in npz:
            e = float(np.max(quat_angle(npz["root_quat_w"][nk], csv[ci][:, [6, 3, 4, 5]])))
            if e > 1e-9:
                self.fail(f"motion.npz root_quat_w (wxyz) differs from motion.csv's x y z w by {e:.3g} rad")

    def load_pkl(self):
        try:
            with open(self.path("motion_gmr.pkl"), "rb") as f:
                g = pickle.load(f)
        except Exception as e:  # noqa: BLE001 - report any unpickling failure
            self.fail(f"motion_gmr.pkl: pickle.load failed: {type(e).__name__}: {e}")
            return None
        if not isinstance(g, dict):
            self.fail(f"motion_gmr.pkl: a {type(g).__name__}, expected a dict")
            return None
        missing = [k for k in PKL_KEYS if k not in g]
        if missing:
            self.fail("motion_gmr.pkl: missing keys " + ", ".join(missing))
            return None
        return g

    def check_pkl(self, g, csv, fps, body_names, xpos):
        t, nq, b = csv.shape[0], csv.shape[1] - 7, len(body_names)
        if not isinstance(g["fps"], float) or abs(g["fps"] - fps) > 1e-9:
            self.fail(f"motion_gmr.pkl: fps {g['fps']!r}, expected the float {fps}")
        shapes = {"root_pos": (t, 3), "root_rot": (t, 4), "dof_pos": (t, nq), "local_body_pos": (t, b, 3)}
        for k, s in shapes.items():
            a = g[k]
            if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != s:
                desc = f"{type(a).__name__} {getattr(a, 'dtype', '')} {getattr(a, 'shape', '')}"
                self.fail(f"motion_gmr.pkl: {k} is {desc}, expected float64 ndarray {s}")
                return
        if not np.allclose(g["root_pos"], csv[:, 0:3], rtol=0, atol=1e-9):
            self.fail("motion_gmr.pkl: root_pos differs from motion.csv")
        if not np.allclose(g["root_rot"], csv[:, 3:7], rtol=0, atol=1e-9):
            self.fail("motion_gmr.pkl: root_rot differs from motion.csv's x y z w columns")
        if nq and not np.allclose(g["dof_pos"], csv[:, 7:], rtol=0, atol=1e-9):
            self.fail("motion_gmr.pkl: dof_pos differs from motion.csv's joints")
        names = g["link_body_list"]
        if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
            self.fail("motion_gmr.pkl: link_body_list is not a list of str")
        elif names != list(body_names):
            self.fail("motion_gmr.pkl: link_body_list differs from motion.npz's body_names")
        err = 0.0
        for i in range(t):
            r = quat_to_mat(csv[i, [6, 3, 4, 5]] / np.linalg.norm(csv[i, 3:7]))
            local = (xpos[i] - csv[i, 0:3]) @ r
            err = max(err, float(np.max(np.linalg.norm(local - g["local_body_pos"][i], axis=-1))) if b else 0.0)
        self.info("max_local_body_pos_err_m", err, f"max local_body_pos vs MuJoCo {err:.3g} m")
        if err > POS_TOL_M:
            self.fail(f"motion_gmr.pkl: local_body_pos differs from MuJoCo's by {err:.3g} m > {POS_TOL_M} m")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("export_dir")
    ap.add_argument("--csv-fps", type=float, default=None, help="rate of motion.csv (default: report.json 'fps')")
    args = ap.parse_args()
    c = Checker(args.export_dir, args.csv_fps)
    try:
        c.run()
    except Exception as e:  # noqa: BLE001 - any crash is a failed check with a message
        c.fail(f"{type(e).__name__}: {e}")
    c.summary["ok"] = not c.failures
    c.summary["failures"] = c.failures
    print(json.dumps(c.summary, default=str))
    sys.exit(1 if c.failures else 0)


if __name__ == "__main__":
    main()
