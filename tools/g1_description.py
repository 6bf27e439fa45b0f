#!/usr/bin/env python3
"""Emit MeshMimic's own MJCF description of the Unitree G1 29-DoF (rev 1.0).

Reads the published kinematic and inertial numbers (body offsets/orientations,
joint axes/ranges/torque limits, masses and inertias) from Unitree's official
model through MuJoCo and writes `assets/robots/g1_29dof.xml` with OUR collision
geometry: primitive capsules and spheres sized to each link (no meshes).

Usage:
    python3 tools/g1_description.py [/path/to/g1_29dof_rev_1_0.xml] [out.xml]

Defaults: /work/shared/reference/unitree_g1/g1_29dof_rev_1_0.xml and
assets/robots/g1_29dof.xml (relative to the workspace root). Needs `pip install mujoco`.
"""

import os
import sys

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OFFICIAL = "/work/shared/reference/unitree_g1/g1_29dof_rev_1_0.xml"
OUT = os.path.join(ROOT, "assets", "robots", "g1_29dof.xml")
PROFILE = os.path.join(ROOT, "assets", "robots", "g1.toml")

# Height of the sole above the ground with the pelvis at 0.793 m and all joints at 0.
# The official foot mesh's lowest vertex is 0.7-1.1 mm above z = 0; we put our sole at 0.9 mm.
SOLE_HEIGHT = 0.0009
SOLE_RADIUS = 0.016

# Our collision primitives, in the body frame, for the LEFT side and the centre line.
# ("capsule", a, b, radius) or ("sphere", centre, radius). Right-side bodies mirror y.
# Sizes follow the official meshes' extents per link (see the module docstring).
COLLIDERS = {
    "pelvis": [("capsule", (0.0, -0.045, -0.085), (0.0, 0.045, -0.085), 0.06)],
    "left_hip_pitch_link": [("capsule", (0.0, 0.035, -0.025), (0.0, 0.07, -0.025), 0.04)],
    "left_hip_roll_link": [("capsule", (0.025, 0.0, -0.08), (0.025, 0.0, 0.0), 0.045)],
    # thigh: from the hip yaw motor to just above the knee joint
    "left_hip_yaw_link": [("capsule", (-0.005, 0.0, -0.04), (-0.07, 0.0, -0.17), 0.05)],
    # shin: knee to just above the ankle
    "left_knee_link": [("capsule", (0.01, 0.0, -0.02), (0.0, 0.0, -0.255), 0.045)],
    "left_ankle_pitch_link": [("sphere", (-0.006, 0.0, -0.006), 0.018)],
    # foot: two sole capsules (inner/outer edge, heel to toe) + the ankle block; the
    # sole z is filled in below from the FK so that the bottom lies at SOLE_HEIGHT.
    "left_ankle_roll_link": [
        ("sole", (-0.046, 0.022), (0.126, 0.022), SOLE_RADIUS),
        ("sole", (-0.046, -0.022), (0.126, -0.022), SOLE_RADIUS),
        ("sphere", (0.01, 0.0, -0.004), 0.025),
    ],
    "waist_yaw_link": [("sphere", (0.0, 0.0, 0.027), 0.04)],
    "waist_roll_link": [("sphere", (0.0, 0.0, 0.0), 0.015)],
    "torso_link": [
        ("capsule", (0.0, 0.0, 0.05), (0.0, 0.0, 0.14), 0.07),  # abdomen
        ("capsule", (0.005, -0.04, 0.22), (0.005, 0.04, 0.22), 0.075),  # chest
        ("sphere", (0.01, 0.0, 0.40), 0.08),  # head
    ],
    "left_shoulder_pitch_link": [("sphere", (0.0, 0.04, -0.005), 0.04)],
    "left_shoulder_roll_link": [("capsule", (0.0, 0.005, -0.01), (0.0, 0.005, -0.07), 0.035)],
    # upper arm
    "left_shoulder_yaw_link": [("capsule", (0.005, 0.0, 0.0), (0.01, 0.0, -0.085), 0.035)],
    # forearm
    "left_elbow_link": [("capsule", (0.0, 0.0, -0.005), (0.075, 0.0, -0.01), 0.03)],
    "left_wrist_roll_link": [("capsule", (0.01, 0.0, 0.0), (0.045, 0.0, 0.0), 0.028)],
    "left_wrist_pitch_link": [("capsule", (-0.005, 0.0, 0.0), (0.05, 0.0, 0.0), 0.027)],
    # wrist + hand (the rubber hand spans x 0.04..0.17 in this frame)
    "left_wrist_yaw_link": [
        ("sphere", (0.012, 0.0, 0.0), 0.03),
        ("capsule", (0.075, -0.008, 0.008), (0.14, -0.008, 0.008), 0.035),
    ],
}


def f(x):
    return "%.9g" % x


def vec(v):
    return " ".join(f(x) for x in v)


def mirrored(name):
    """Left-side collider list for a right-side body, with y negated."""
    src = COLLIDERS.get(name)
    if src is not None:
        return src
    left = COLLIDERS["left_" + name[len("right_") :]]
    out = []
    for c in left:
        if c[0] == "sphere":
            out.append(("sphere", (c[1][0], -c[1][1], c[1][2]), c[2]))
        elif c[0] == "sole":
            out.append(("sole", (c[1][0], -c[1][1]), (c[2][0], -c[2][1]), c[3]))
        else:
            out.append(("capsule", (c[1][0], -c[1][1], c[1][2]), (c[2][0], -c[2][1], c[2][2]), c[3]))
    return out


def main():
    src = sys.argv[1] if len(sys.argv) > 1 else OFFICIAL
    out = sys.argv[2] if len(sys.argv) > 2 else OUT
    m = mujoco.MjModel.from_xml_path(src)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    name = lambda t, i: mujoco.mj_id2name(m, t, i)
    B, J = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT

    children = {i: [] for i in range(m.nbody)}
    for b in range(1, m.nbody):
        children[int(m.body_parentid[b])].append(b)

    lines = []
    emit = lines.append
    emit('<mujoco model="g1_29dof">')
    emit("  <!--")
    emit("    MeshMimic Studio's own MJCF description of the Unitree G1 humanoid, 29 DoF (rev 1.0).")
    emit("    Kinematic tree (body names/order, body offsets and orientations), joint axes, ranges and")
    emit("    actuator torque ranges, and inertial numbers (mass, centre of mass, principal inertia)")
    emit("    are the published numbers of Unitree's official G1 29-DoF rev 1.0 model")
    emit("    (unitreerobotics/unitree_rl_gym, resources/robots/g1_description/g1_29dof_rev_1_0.xml,")
    emit("    BSD-3-Clause, Copyright Unitree Robotics).")
    emit("    The collision geometry (capsules and spheres, no meshes) is ours, sized to each link.")
    emit("    Generated by tools/g1_description.py; do not edit by hand.")
    emit("  -->")
    emit('  <compiler angle="radian"/>')
    emit("  <default>")
    emit('    <geom contype="1" conaffinity="1" rgba="0.7 0.7 0.7 1"/>')
    emit("  </default>")
    emit("  <worldbody>")

    def body(b, depth):
        ind = "  " * depth
        n = name(B, b)
        attrs = f'name="{n}" pos="{vec(m.body_pos[b])}"'
        q = m.body_quat[b]
        if not np.allclose(q, [1, 0, 0, 0], atol=0, rtol=0):
            attrs += f' quat="{vec(q)}"'
        emit(f"{ind}<body {attrs}>")
        emit(
            f'{ind}  <inertial pos="{vec(m.body_ipos[b])}" quat="{vec(m.body_iquat[b])}" '
            f'mass="{f(m.body_mass[b])}" diaginertia="{vec(m.body_inertia[b])}"/>'
        )
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            jn = name(J, j)
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                emit(f'{ind}  <freejoint name="{jn}"/>')
                continue
            assert m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE, jn
            s = f'{ind}  <joint name="{jn}" type="hinge" pos="{vec(m.jnt_pos[j])}" axis="{vec(m.jnt_axis[j])}"'
            if m.jnt_limited[j]:
                s += f' limited="true" range="{vec(m.jnt_range[j])}"'
            if m.jnt_actfrclimited[j]:
                s += f' actuatorfrcrange="{vec(m.jnt_actfrcrange[j])}"'
            emit(s + "/>")
        for c in mirrored(n):
            if c[0] == "sphere":
                emit(f'{ind}  <geom type="sphere" pos="{vec(c[1])}" size="{f(c[2])}"/>')
            elif c[0] == "capsule":
                emit(f'{ind}  <geom type="capsule" fromto="{vec(c[1] + c[2])}" size="{f(c[3])}"/>')
            else:
                # sole capsule: bottom at SOLE_HEIGHT in the default pose (this frame is level there)
                z = SOLE_HEIGHT + c[3] - d.xpos[b][2]
                a, e = (c[1][0], c[1][1], z), (c[2][0], c[2][1], z)
                emit(f'{ind}  <geom type="capsule" fromto="{vec(a + e)}" size="{f(c[3])}"/>')
        for s_ in range(m.nsite):
            if m.site_bodyid[s_] == b:
                emit(f'{ind}  <site name="{name(mujoco.mjtObj.mjOBJ_SITE, s_)}" size="0.01" pos="{vec(m.site_pos[s_])}"/>')
        for c in children[b]:
            body(c, depth + 1)
        emit(f"{ind}</body>")

    for c in children[0]:
        body(c, 2)
    emit("  </worldbody>")
    emit("  <actuator>")
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            jn = name(J, j)
            emit(f'    <motor name="{jn}" joint="{jn}"/>')
    emit("  </actuator>")
    emit("</mujoco>")
    text = "\n".join(lines) + "\n"
    with open(out, "w") as fh:
        fh.write(text)

    # Checks: loads, same sizes, sole height.
    ours = mujoco.MjModel.from_xml_path(out)
    assert ours.nq == 36 and ours.nbody == 31, (ours.nq, ours.nbody)
    od = mujoco.MjData(ours)
    mujoco.mj_forward(ours, od)
    def bottom(g):
        r = ours.geom_size[g][0]
        z = od.geom_xpos[g][2]
        if ours.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z -= abs(od.geom_xmat[g].reshape(3, 3)[2, 2]) * ours.geom_size[g][1]
        return z - r

    zmin = min(bottom(g) for g in range(ours.ngeom))
    print(f"wrote {out}: nq={ours.nq} nbody={ours.nbody} ngeom={ours.ngeom} lowest geom bottom z={zmin:.5f}")

    write_profile(os.path.splitext(src)[0] + ".urdf", [name(J, j) for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE])


def write_profile(urdf, joints):
    """assets/robots/g1.toml: per-joint velocity limits from the official URDF's <limit velocity>."""
    vel = {}
    for j in ET.parse(urdf).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("velocity") is not None:
            vel[j.get("name")] = float(lim.get("velocity"))
    lines = [
        "# MeshMimic robot profile: Unitree G1 29-DoF (rev 1.0).",
        "# Velocity limits [rad/s] are the published <limit velocity> values of Unitree's official",
        "# g1_29dof_rev_1_0.urdf (BSD-3-Clause). Generated by tools/g1_description.py.",
        "",
        "[velocity_limits]",
    ]
    for jn in joints:
        lines.append(f"{jn} = {vel[jn]:.1f}")
    with open(PROFILE, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print(f"wrote {PROFILE}")


if __name__ == "__main__":
    main()
