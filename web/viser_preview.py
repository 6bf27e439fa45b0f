#!/usr/bin/env python3
"""Browser preview of a MeshMimic export folder with viser.

Usage: viser_preview.py EXPORT_DIR [--port N] [--host 127.0.0.1] [--check]

Shows the export folder (DESIGN.md, "Export folder"): `terrain.obj`, the human of
`human.npz` (`vertices` (T,V,3), `faces`) at the slider's frame, and the robot of
`scene.xml` (the MJCF's sphere / capsule / box / cylinder geoms per body, posed per frame
from `motion.csv`: root x y z, quaternion x y z w, then the joint angles in MJCF order,
forward kinematics computed here from the MJCF body tree: body pos/quat, hinge joints
about their axis through their anchor, slide joints along it). A Playback folder has the
frame slider, Play checkbox, FPS and Prev/Next buttons. The rate is `report.json`'s
`fps` (else 30).

Binds 127.0.0.1 by default (use --host 0.0.0.0 only on a trusted network; over SSH,
forward the port instead). --port 0 picks a free port.

--check builds the scene, starts the server, fetches its page over HTTP, poses every
frame once, stops, and prints a JSON summary on stdout (frames, bodies, geoms, vertices,
and, when motion.npz is there, the largest distance between this FK's body positions and
motion.npz's `body_pos_w` at the times both files share); exit 0 when all went well.

Needs numpy, trimesh and viser.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import socket
import sys
import threading
import time
import urllib.request
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class ExportError(Exception):
    """A missing or malformed export file (the message names the file)."""


# ---------------------------------------------------------------------------------------
# Quaternions, w x y z.

def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    u = np.array([x, y, z])
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def qaxis(axis: np.ndarray, angle: float) -> np.ndarray:
    n = np.linalg.norm(axis)
    if n == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    a = axis / n
    s = math.sin(angle / 2.0)
    return np.array([math.cos(angle / 2.0), a[0] * s, a[1] * s, a[2] * s])


def qnormalize(q: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(q)
    return q / n if n > 0 else np.array([1.0, 0.0, 0.0, 0.0])


def quat_between_z(d: np.ndarray) -> np.ndarray:
    """Rotation taking +z to the direction d."""
    n = np.linalg.norm(d)
    if n == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    d = d / n
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, d)
    return qnormalize(np.array([1.0 + c, axis[0], axis[1], axis[2]]))


# ---------------------------------------------------------------------------------------
# MJCF.

@dataclass
class Geom:
    kind: str  # sphere capsule box cylinder
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray  # sphere [r]; capsule/cylinder [r, half length]; box half extents


@dataclass
class Joint:
    name: str
    kind: str  # hinge slide
    axis: np.ndarray
    anchor: np.ndarray


@dataclass
class Body:
    name: str
    parent: int | None
    pos: np.ndarray
    quat: np.ndarray
    free: bool
    joints: list[Joint] = field(default_factory=list)
    geoms: list[Geom] = field(default_factory=list)


def _nums(el: ET.Element, key: str, n: int, default: list[float] | None, where: str) -> np.ndarray:
    text = el.get(key)
    if text is None:
        if default is None:
            raise ExportError(f"{where}: missing attribute {key!r}")
        return np.array(default, dtype=float)
    try:
        v = [float(t) for t in text.split()]
    except ValueError as e:
        raise ExportError(f"{where}: attribute {key}={text!r} is not numbers") from e
    if len(v) < n:
        if default is None or len(v) == 0:
            raise ExportError(f"{where}: attribute {key}={text!r} needs {n} numbers")
        v = v + list(default[len(v):])
    return np.array(v[:n], dtype=float)


def _geom(el: ET.Element, where: str) -> Geom | None:
    kind = el.get("type", "sphere")
    if kind not in ("sphere", "capsule", "box", "cylinder"):
        return None  # meshes, planes, ellipsoids: not drawn here
    size = _nums(el, "size", 3, [0.0, 0.0, 0.0], where)
    fromto = el.get("fromto")
    if fromto is not None and kind in ("capsule", "cylinder"):
        ft = _nums(el, "fromto", 6, None, where)
        a, b = ft[:3], ft[3:]
        return Geom(kind, (a + b) / 2.0, quat_between_z(b - a),
                    np.array([size[0], np.linalg.norm(b - a) / 2.0, 0.0]))
    return Geom(kind, _nums(el, "pos", 3, [0.0, 0.0, 0.0], where),
                qnormalize(_nums(el, "quat", 4, [1.0, 0.0, 0.0, 0.0], where)), size)


def parse_mjcf(path: Path) -> tuple[list[Body], list[Joint]]:
    """The bodies under <worldbody> (depth first, MJCF order) and the 1-dof joints in
    MJCF order. Geoms directly on the world body (the terrain) are skipped."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise ExportError(f"{path}: cannot read MJCF: {e}") from e
    world = root.find("worldbody")
    if world is None:
        raise ExportError(f"{path}: no <worldbody>")
    bodies: list[Body] = []
    joints: list[Joint] = []

    def walk(el: ET.Element, parent: int | None) -> None:
        idx = len(bodies)
        name = el.get("name", f"body{idx}")
        where = f"{path}: body {name!r}"
        b = Body(name, parent, _nums(el, "pos", 3, [0.0, 0.0, 0.0], where),
                 qnormalize(_nums(el, "quat", 4, [1.0, 0.0, 0.0, 0.0], where)), False)
        bodies.append(b)
        for child in el:
            if child.tag == "freejoint" or (child.tag == "joint" and child.get("type") == "free"):
                b.free = True
            elif child.tag == "joint":
                kind = child.get("type", "hinge")
                if kind not in ("hinge", "slide"):
                    raise ExportError(f"{where}: joint type {kind!r} not supported (hinge, slide, free)")
                j = Joint(child.get("name", f"joint{len(joints)}"), kind,
                          _nums(child, "axis", 3, [0.0, 0.0, 1.0], where),
                          _nums(child, "pos", 3, [0.0, 0.0, 0.0], where))
                b.joints.append(j)
                joints.append(j)
            elif child.tag == "geom":
                g = _geom(child, where)
                if g is not None:
                    b.geoms.append(g)
            elif child.tag == "body":
                walk(child, idx)

    for el in world:
        if el.tag == "body":
            walk(el, None)
    if not bodies:
        raise ExportError(f"{path}: no <body> under <worldbody>")
    return bodies, joints


def forward_kinematics(bodies: list[Body], root_pos: np.ndarray, root_quat_wxyz: np.ndarray,
                       q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (B,3) and quaternions w x y z (B,4) of every body. A free-joint body
    takes the root pose; joints take q in MJCF order."""
    pos = np.zeros((len(bodies), 3))
    quat = np.zeros((len(bodies), 4))
    k = 0
    for i, b in enumerate(bodies):
        if b.free:
            p, r = root_pos.astype(float), qnormalize(root_quat_wxyz.astype(float))
        else:
            if b.parent is None:
                pp, pr = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
            else:
                pp, pr = pos[b.parent], quat[b.parent]
            p, r = pp + qrot(pr, b.pos), qmul(pr, b.quat)
        for j in b.joints:
            v = float(q[k])
            k += 1
            if j.kind == "hinge":
                jr = qaxis(j.axis, v)
                # x ↦ anchor + R (x − anchor), in the body frame.
                p = p + qrot(r, j.anchor - qrot(jr, j.anchor))
                r = qmul(r, jr)
            else:
                n = np.linalg.norm(j.axis)
                p = p + qrot(r, j.axis / n * v if n > 0 else np.zeros(3))
        pos[i], quat[i] = p, qnormalize(r)
    return pos, quat


def body_mesh(b: Body):
    """All of a body's drawable geoms as one trimesh in the body frame (None if none)."""
    import trimesh

    parts = []
    for g in b.geoms:
        if g.kind == "sphere":
            m = trimesh.creation.icosphere(subdivisions=2, radius=float(g.size[0]))
        elif g.kind == "capsule":
            m = trimesh.creation.capsule(height=float(2.0 * g.size[1]), radius=float(g.size[0]), count=[12, 12])
        elif g.kind == "cylinder":
            m = trimesh.creation.cylinder(radius=float(g.size[0]), height=float(2.0 * g.size[1]), sections=16)
        else:
            m = trimesh.creation.box(extents=2.0 * g.size)
        t = np.eye(4)
        w, x, y, z = g.quat
        t[:3, :3] = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        t[:3, 3] = g.pos
        m.apply_transform(t)
        parts.append(m)
    if not parts:
        return None
    return trimesh.util.concatenate(parts)


# ---------------------------------------------------------------------------------------
# The export folder.

@dataclass
class Export:
    fps: float
    terrain_v: np.ndarray
    terrain_f: np.ndarray
    human_v: np.ndarray | None  # (T,V,3)
    human_f: np.ndarray | None
    bodies: list[Body]
    joints: list[Joint]
    motion: np.ndarray  # (T, 7 + nq)
    body_pos: np.ndarray  # (T,B,3)
    body_quat: np.ndarray  # (T,B,4) wxyz

    @property
    def frames(self) -> int:
        return int(self.motion.shape[0])


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    vs, fs = [], []
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        raise ExportError(f"{path}: cannot read: {e}") from e
    for ln, line in enumerate(lines, 1):
        tok = line.split()
        if not tok:
            continue
        try:
            if tok[0] == "v":
                vs.append([float(t) for t in tok[1:4]])
            elif tok[0] == "f":
                idx = [int(t.split("/")[0]) for t in tok[1:]]
                idx = [i - 1 if i > 0 else len(vs) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    fs.append([idx[0], idx[k], idx[k + 1]])
        except ValueError as e:
            raise ExportError(f"{path}: line {ln}: {e}") from e
    v = np.array(vs, dtype=np.float32).reshape(-1, 3)
    f = np.array(fs, dtype=np.uint32).reshape(-1, 3)
    if f.size and int(f.max()) >= len(v):
        raise ExportError(f"{path}: a face index is outside the {len(v)} vertices")
    return v, f


def load_export(d: Path) -> Export:
    if not d.is_dir():
        raise ExportError(f"{d}: not a folder")
    fps = 30.0
    rep = d / "report.json"
    if rep.exists():
        try:
            fps = float(json.loads(rep.read_text()).get("fps", fps))
        except (OSError, ValueError, TypeError) as e:
            raise ExportError(f"{rep}: cannot read fps: {e}") from e
    tv, tf = read_obj(d / "terrain.obj")
    human_v = human_f = None
    hp = d / "human.npz"
    if hp.exists():
        try:
            with np.load(hp) as z:
                human_v = np.asarray(z["vertices"], dtype=np.float32)
                human_f = np.asarray(z["faces"]).astype(np.uint32)
        except (OSError, KeyError, ValueError) as e:
            raise ExportError(f"{hp}: {e}") from e
        if human_v.ndim != 3 or human_v.shape[2] != 3:
            raise ExportError(f"{hp}: vertices has shape {human_v.shape}, expected (T,V,3)")
        if human_f.ndim != 2 or human_f.shape[1] != 3:
            raise ExportError(f"{hp}: faces has shape {human_f.shape}, expected (F,3)")
    bodies, joints = parse_mjcf(d / "scene.xml")
    mp = d / "motion.csv"
    try:
        motion = np.loadtxt(mp, delimiter=",", ndmin=2)
    except (OSError, ValueError) as e:
        raise ExportError(f"{mp}: {e}") from e
    if motion.shape[1] != 7 + len(joints):
        raise ExportError(
            f"{mp}: {motion.shape[1]} columns, expected {7 + len(joints)} "
            f"(3 root position, 4 quaternion x y z w, {len(joints)} joints of scene.xml)")
    if human_v is not None and human_v.shape[0] != motion.shape[0]:
        raise ExportError(f"{hp}: {human_v.shape[0]} frames, motion.csv has {motion.shape[0]}")
    T = motion.shape[0]
    body_pos = np.zeros((T, len(bodies), 3))
    body_quat = np.zeros((T, len(bodies), 4))
    for t in range(T):
        row = motion[t]
        x, y, z, w = row[3:7]
        body_pos[t], body_quat[t] = forward_kinematics(bodies, row[:3], np.array([w, x, y, z]), row[7:])
    return Export(fps, tv, tf, human_v, human_f, bodies, joints, motion, body_pos, body_quat)


def fk_error_vs_npz(ex: Export, d: Path) -> float | None:
    """Max distance (m) between this FK and motion.npz's body_pos_w at shared times."""
    p = d / "motion.npz"
    if not p.exists():
        return None
    with np.load(p) as z:
        names = [str(n) for n in z["body_names"]]
        bpos = np.asarray(z["body_pos_w"], dtype=float)
        nfps = float(np.asarray(z["fps"]).reshape(-1)[0])
    index = {b.name: i for i, b in enumerate(ex.bodies)}
    if not all(n in index for n in names):
        return None
    cols = [index[n] for n in names]
    err = 0.0
    for k in range(bpos.shape[0]):
        t = k / nfps * ex.fps
        i = round(t)
        if abs(t - i) < 1e-6 and i < ex.frames:
            err = max(err, float(np.abs(ex.body_pos[i][cols] - bpos[k]).max()))
    return err


# ---------------------------------------------------------------------------------------
# The viser scene.

def free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class Preview:
    def __init__(self, ex: Export, host: str, port: int):
        import viser

        self.ex = ex
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_mesh_simple("/terrain", ex.terrain_v, ex.terrain_f, color=(160, 155, 145),
                           side="double")
        self.human = None
        if ex.human_v is not None and ex.human_f is not None:
            self.human = sc.add_mesh_simple("/human", ex.human_v[0], ex.human_f,
                                            color=(230, 170, 130), opacity=0.85)
        self.body_frames = []
        self.geoms = 0
        for i, b in enumerate(ex.bodies):
            fr = sc.add_frame(f"/robot/{b.name}", show_axes=False,
                              position=ex.body_pos[0, i], wxyz=ex.body_quat[0, i])
            self.body_frames.append(fr)
            m = body_mesh(b)
            if m is not None:
                self.geoms += len(b.geoms)
                sc.add_mesh_simple(f"/robot/{b.name}/geoms", np.asarray(m.vertices, dtype=np.float32),
                                   np.asarray(m.faces, dtype=np.uint32), color=(80, 140, 230))
        gui = self.server.gui
        with gui.add_folder("Playback"):
            self.slider = gui.add_slider("Frame", min=0, max=max(ex.frames - 1, 0), step=1,
                                         initial_value=0)
            self.playing = gui.add_checkbox("Play", initial_value=False)
            self.fps = gui.add_number("FPS", initial_value=float(ex.fps), min=1.0, max=240.0)
            prev_b = gui.add_button("Prev frame")
            next_b = gui.add_button("Next frame")
        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        prev_b.on_click(lambda _: self.step(-1))
        next_b.on_click(lambda _: self.step(1))
        self._stop = threading.Event()
        self._player = threading.Thread(target=self._play, daemon=True)
        self._player.start()

    def step(self, d: int) -> None:
        n = max(self.ex.frames, 1)
        self.slider.value = (int(self.slider.value) + d) % n

    def show(self, t: int) -> None:
        t = min(max(t, 0), self.ex.frames - 1)
        with self.server.atomic():
            if self.human is not None:
                self.human.vertices = self.ex.human_v[t]
            for i, fr in enumerate(self.body_frames):
                fr.position = self.ex.body_pos[t, i]
                fr.wxyz = self.ex.body_quat[t, i]

    def _play(self) -> None:
        while not self._stop.is_set():
            if self.playing.value:
                self.step(1)
            time.sleep(1.0 / max(float(self.fps.value), 1.0))

    def stop(self) -> None:
        self._stop.set()
        self.server.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description="Preview a MeshMimic export folder in the browser (viser).")
    ap.add_argument("export_dir", type=Path)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8080, help="0: a free port")
    ap.add_argument("--check", action="store_true",
                    help="build the scene, start the server, check it answers, print a JSON summary, stop")
    args = ap.parse_args()
    t0 = time.perf_counter()
    try:
        ex = load_export(args.export_dir)
    except ExportError as e:
        print(f"viser_preview: {e}", file=sys.stderr)
        return 2
    t_load = time.perf_counter() - t0
    port = free_port(args.host) if args.port == 0 else args.port
    # viser prints its banner on stdout; --check keeps stdout for the JSON summary alone.
    with contextlib.redirect_stdout(sys.stderr if args.check else sys.stdout):
        preview = Preview(ex, args.host, port)
    port = preview.server.get_port()
    url = f"http://{args.host}:{port}/"
    if not args.check:
        print(f"viser_preview: {ex.frames} frames at {ex.fps:g} fps, {len(ex.bodies)} bodies → {url}",
              file=sys.stderr)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            preview.stop()
        return 0
    status, page = None, b""
    for _ in range(50):
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                status, page = r.status, r.read()
            break
        except OSError:
            time.sleep(0.1)
    for t in range(ex.frames):
        preview.show(t)
    with contextlib.redirect_stdout(sys.stderr):
        preview.stop()
    fk_err = fk_error_vs_npz(ex, args.export_dir)
    ok = status == 200 and b"<html" in page.lower() and ex.frames > 0 and (fk_err is None or fk_err < 1e-4)
    summary = {
        "ok": ok,
        "url": url,
        "http_status": status,
        "frames": ex.frames,
        "fps": ex.fps,
        "bodies": len(ex.bodies),
        "joints": len(ex.joints),
        "geoms": preview.geoms,
        "terrain_vertices": int(len(ex.terrain_v)),
        "terrain_faces": int(len(ex.terrain_f)),
        "human_vertices": 0 if ex.human_v is None else int(ex.human_v.shape[1]),
        "human_faces": 0 if ex.human_f is None else int(len(ex.human_f)),
        "fk_max_err_vs_motion_npz_m": fk_err,
        "load_s": round(t_load, 3),
        "total_s": round(time.perf_counter() - t0, 3),
    }
    print(json.dumps(summary))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
