#!/usr/bin/env python3
"""Test of web/viser_preview.py (no pytest needed): exit 0 when every check passes.

Usage: test_viser_preview.py [--keep DIR]

1. Forward kinematics of a hand-written MJCF (free root, two hinges) against poses worked
   out by hand.
2. An export folder made by the real binary: `meshmimic synth --scene jb1 --depth-size
   96x72 --image-size 96x72`, then `meshmimic run`; `viser_preview.py EXPORT --check
   --port 0` must exit 0 and its JSON summary must agree with the export's files (frames,
   bodies, joints, vertices, faces), answer HTTP 200, and its FK must match motion.npz's
   `body_pos_w` (written by the Rust FK) within 1e-6 m.
3. The same export without scene.xml: exit code 2 and a message naming scene.xml.

The binary is $MESHMIMIC_BIN if set, else built with `cargo build --release -p meshmimic`
($MESHMIMIC_CARGO_FLAGS is appended, e.g. `--no-default-features` to skip the GUI) and
taken from $CARGO_TARGET_DIR/release (default: target/release).
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PREVIEW = ROOT / "web" / "viser_preview.py"
sys.path.insert(0, str(ROOT / "web"))

import viser_preview  # noqa: E402

FAILURES = []


def check(cond: bool, what: str) -> None:
    print(("ok   " if cond else "FAIL ") + what, file=sys.stderr)
    if not cond:
        FAILURES.append(what)


def test_fk(tmp: Path) -> None:
    xml = tmp / "arm.xml"
    xml.write_text("""<mujoco><worldbody>
  <geom type="plane" size="5 5 0.1"/>
  <body name="base" pos="0 0 1"><freejoint/>
    <geom type="box" size="0.1 0.1 0.1"/>
    <body name="arm" pos="0.5 0 0">
      <joint name="shoulder" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05"/>
      <body name="hand" pos="0.5 0 0" quat="1 0 0 0">
        <joint name="wrist" type="hinge" axis="0 1 0" pos="0 0 0.1"/>
        <geom type="sphere" size="0.04"/>
      </body>
    </body>
  </body>
</worldbody></mujoco>""")
    bodies, joints = viser_preview.parse_mjcf(xml)
    check([b.name for b in bodies] == ["base", "arm", "hand"], "MJCF bodies in document order")
    check([j.name for j in joints] == ["shoulder", "wrist"], "MJCF joints in document order")
    check([len(b.geoms) for b in bodies] == [1, 1, 1], "world geoms skipped, one geom per body")
    cap = bodies[1].geoms[0]
    check(np.allclose(cap.pos, [0.25, 0, 0]) and np.isclose(cap.size[1], 0.25),
          "capsule fromto → centre and half length")
    # Root at (1, 2, 1) turned 90° about z; shoulder 90° about z, wrist 90° about y
    # through (0, 0, 0.1) in the hand frame.
    root_q = np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    pos, quat = viser_preview.forward_kinematics(
        bodies, np.array([1.0, 2.0, 1.0]), root_q, np.array([math.pi / 2, math.pi / 2]))
    check(np.allclose(pos[0], [1, 2, 1]), "free root takes the root pose")
    check(np.allclose(pos[1], [1, 2.5, 1]), "child offset rotated by the root")
    # Arm frame: yaw 180°; with the wrist at 0 the hand origin is 0.5 along the arm's x → world −x.
    p0, _ = viser_preview.forward_kinematics(
        bodies, np.array([1.0, 2.0, 1.0]), root_q, np.array([math.pi / 2, 0.0]))
    check(np.allclose(p0[2], [0.5, 2.5, 1.0]), f"hinge rotates the subtree (hand at {p0[2]})")
    # Wrist about an anchor above the origin moves the hand frame's origin:
    # p = R_y(90°)(−a) + a with a = (0,0,0.1) → (−0.1, 0, 0.1) in the arm frame → world.
    check(np.allclose(pos[2], [0.6, 2.5, 1.1]), f"hinge about its anchor (hand at {pos[2]})")
    check(np.allclose(np.linalg.norm(quat, axis=1), 1.0), "unit quaternions")


def run(cmd, **kw):
    print("$ " + " ".join(map(str, cmd)), file=sys.stderr)
    return subprocess.run(cmd, text=True, capture_output=True, **kw)


def binary() -> Path:
    b = os.environ.get("MESHMIMIC_BIN")
    if b:
        return Path(b)
    flags = os.environ.get("MESHMIMIC_CARGO_FLAGS", "").split()
    r = run(["cargo", "build", "--release", "-p", "meshmimic", *flags], cwd=ROOT)
    if r.returncode != 0:
        sys.exit(f"cargo build failed:\n{r.stderr[-4000:]}")
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release" / "meshmimic"


def test_export(tmp: Path, bin_: Path) -> None:
    clip, export = tmp / "jb1", tmp / "jb1" / "export"
    for cmd in ([bin_, "synth", "--scene", "jb1", "--out", clip, "--depth-size", "96x72",
                 "--image-size", "96x72"],
                [bin_, "run", clip, "--out", export]):
        r = run(cmd)
        if r.returncode != 0:
            sys.exit(f"{cmd[1]} failed ({r.returncode}):\n{r.stderr[-4000:]}")
    r = run([sys.executable, PREVIEW, export, "--check", "--port", "0"], timeout=300)
    check(r.returncode == 0, f"--check exits 0 (got {r.returncode}; stderr tail: {r.stderr[-800:]!r})")
    try:
        s = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        check(False, f"--check prints a JSON summary (stdout: {r.stdout[-500:]!r})")
        return
    print(json.dumps(s), file=sys.stderr)
    csv = np.loadtxt(export / "motion.csv", delimiter=",", ndmin=2)
    with np.load(export / "human.npz") as z:
        hv, hf = z["vertices"].shape, z["faces"].shape
    with np.load(export / "motion.npz") as z:
        n_bodies = len(z["body_names"])
    obj = (export / "terrain.obj").read_text().splitlines()
    check(s.get("ok") is True and s.get("http_status") == 200, "server answered HTTP 200 with a page")
    check(s.get("url", "").startswith("http://127.0.0.1:"), "binds loopback by default")
    check(s.get("frames") == csv.shape[0] == hv[0], f"frames {s.get('frames')} = motion.csv rows = human T")
    check(s.get("joints") == csv.shape[1] - 7 == 29, "29 joints = motion.csv columns − 7")
    check(s.get("bodies") == n_bodies == 30, "30 bodies = motion.npz body_names")
    check(s.get("geoms", 0) > 0, "robot geoms drawn")
    check(s.get("human_vertices") == hv[1] and s.get("human_faces") == hf[0], "human vertices / faces")
    check(s.get("terrain_vertices") == sum(1 for l in obj if l.startswith("v ")), "terrain vertices")
    err = s.get("fk_max_err_vs_motion_npz_m")
    check(err is not None and err < 1e-6, f"FK matches motion.npz body_pos_w (max {err} m)")

    broken = tmp / "broken"
    shutil.copytree(export, broken)
    (broken / "scene.xml").unlink()
    r = run([sys.executable, PREVIEW, broken, "--check", "--port", "0"], timeout=120)
    check(r.returncode == 2 and "scene.xml" in r.stderr,
          f"missing scene.xml: exit 2 naming it (got {r.returncode}: {r.stderr.strip()[-300:]!r})")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", type=Path, help="work in DIR and keep it")
    args = ap.parse_args()
    if args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
        tmp_ctx = None
        tmp = args.keep
    else:
        tmp_ctx = tempfile.TemporaryDirectory(prefix="viser_preview_test_")
        tmp = Path(tmp_ctx.name)
    try:
        test_fk(tmp)
        test_export(tmp, binary())
    finally:
        if tmp_ctx is not None:
            tmp_ctx.cleanup()
    print(json.dumps({"ok": not FAILURES, "failures": FAILURES}))
    return 0 if not FAILURES else 1


if __name__ == "__main__":
    sys.exit(main())
