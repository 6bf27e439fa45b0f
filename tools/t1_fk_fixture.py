#!/usr/bin/env python3
"""FK fixture for the robot tests: MuJoCo forward kinematics of the Booster T1 23-DoF model.

Writes core/tests/fixtures/t1_fk.json, in the layout of tools/g1_fk_fixture.py: body names
(without `world`), joint names (the hinges), and per configuration the full qpos (free joint
pos + quat wxyz, then the hinges) with every body's xpos and xquat (wxyz). Configurations: the
default pose plus 20 random ones (fixed seed: random root position, random unit root
quaternion, joints uniform within their ranges).

Usage: python3 tools/t1_fk_fixture.py [/path/to/t1_23dof.xml]
(default: $MESHMIMIC_REFERENCE/robots/booster_t1/t1_23dof.xml, else
../shared/reference/robots/booster_t1/t1_23dof.xml beside the repository)
"""

import json
import os
import sys

import mujoco
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REFERENCE = os.environ.get("MESHMIMIC_REFERENCE", os.path.join(ROOT, "..", "shared", "reference"))
MODEL = os.path.join(REFERENCE, "robots", "booster_t1", "t1_23dof.xml")
OUT = os.path.join(ROOT, "core", "tests", "fixtures", "t1_fk.json")
N_RANDOM = 20


def r(x):
    return [float("%.12g" % v) for v in x]


def main():
    src = sys.argv[1] if len(sys.argv) > 1 else MODEL
    m = mujoco.MjModel.from_xml_path(src)
    d = mujoco.MjData(m)
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE, "expected a free joint on the root"
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinges) == m.njnt - 1, "expected a free joint and hinges only"
    rng = np.random.default_rng(20250105)
    qposes = [m.qpos0.copy()]
    for _ in range(N_RANDOM):
        q = m.qpos0.copy()
        q[0:3] = rng.uniform([-2, -2, 0.3], [2, 2, 1.2])
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        for j in hinges:
            lo, hi = m.jnt_range[j]
            q[m.jnt_qposadr[j]] = rng.uniform(lo, hi)
        qposes.append(q)
    configs = []
    for q in qposes:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        configs.append(
            {
                "qpos": r(q),
                "xpos": [r(d.xpos[b]) for b in range(1, m.nbody)],
                "xquat": [r(d.xquat[b]) for b in range(1, m.nbody)],
            }
        )
    out = {
        "source": "MuJoCo %s FK of Booster's t1_23dof.xml (holosoma-retargeting 0.1.0; tools/t1_fk_fixture.py)"
        % mujoco.__version__,
        "bodies": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, m.nbody)],
        "joints": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in hinges],
        "configs": configs,
    }
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as fh:
        json.dump(out, fh, separators=(",", ":"))
    print(f"wrote {OUT}: {len(configs)} configs, {len(out['bodies'])} bodies, {len(hinges)} hinges")


if __name__ == "__main__":
    main()
