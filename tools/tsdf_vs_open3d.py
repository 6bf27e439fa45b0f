#!/usr/bin/env python3
"""Our depth frames → TSDF beside Open3D's VoxelBlockGrid integration of the same frames.

    pip install open3d-cpu==0.19.0     # or open3d==0.19.0
    python3 tools/tsdf_vs_open3d.py CLIP [--meshmimic BIN] [--runs 3] [--json]

Both sides take the clip's `scene.npz` (π³ depth, K, camera→world) and make a TSDF at the
voxel size our scene stage picks (read from `meshmimic scene --json`):

* **ours**: `meshmimic scene CLIP` — its `points_ms` (back-projection of every frame,
  voxel downsample, normals) plus `tsdf_points_ms` (the TSDF of the oriented points);
* **Open3D**: `o3d.t.geometry.VoxelBlockGrid` (tsdf + weight, 16³ blocks, CPU) with
  `compute_unique_block_coordinates` + `integrate` per frame, the depth in π³ units
  (depth_scale 1), truncation 8 voxels (Open3D's default), frames' invalid depth as 0;
  once on every pixel (the whole view frustum) and once on the pixels whose point falls in
  the box our TSDF covers (the same region; the masking is not timed).

Prints medians of `--runs` runs of each and the ratio; `--json` prints them as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def ours(meshmimic: str, clip: Path) -> tuple[float, float, dict]:
    """(ms from depth frames to TSDF, voxel size, the scene report)."""
    with tempfile.TemporaryDirectory() as out:
        p = subprocess.run(
            [meshmimic, "scene", str(clip), "--out", out, "--json"],
            capture_output=True, text=True, check=False,
        )
    if p.returncode != 0:
        sys.exit(f"meshmimic scene failed: {p.stderr.strip()}")
    r = json.loads(p.stdout)
    t = r["timings_ms"]
    return t["points_ms"] + t["tsdf_points_ms"], r["voxel"], r


def open3d_integrate(clip: Path, voxel: float, box=None) -> tuple[float, int]:
    """(ms to integrate every frame, blocks allocated). With `box` (lo, hi, world corners),
    only depth pixels whose point falls inside it are integrated: the region our TSDF
    covers (Open3D otherwise fills the whole view frustum out to the farthest depth)."""
    import open3d as o3d
    import open3d.core as o3c

    z = np.load(clip / "scene.npz")
    depth = np.asarray(z["depth"], dtype=np.float32)
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    k = np.asarray(z["intrinsics"], dtype=np.float64)
    poses = np.asarray(z["cam_to_world"], dtype=np.float64)
    depth_max = float(np.percentile(depth[depth > 0], 99.5)) * 1.05
    device = o3c.Device("CPU:0")
    intrinsic = o3c.Tensor(k, o3c.float64)
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"),
        attr_dtypes=(o3c.float32, o3c.float32),
        attr_channels=((1), (1)),
        voxel_size=voxel,
        block_resolution=16,
        block_count=100_000,
        device=device,
    )
    if box is not None:
        lo, hi = (np.asarray(b, dtype=np.float64) for b in box)
        h, w = depth.shape[1:]
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
        for t in range(depth.shape[0]):
            p = rays * depth[t][..., None]
            wp = p @ poses[t][:3, :3].T + poses[t][:3, 3]
            inside = np.all((wp >= lo) & (wp <= hi), axis=-1)
            depth[t] = np.where(inside, depth[t], 0.0)
    t0 = time.perf_counter()
    for t in range(depth.shape[0]):
        d = o3d.t.geometry.Image(o3c.Tensor(depth[t])).to(device)
        extrinsic = o3c.Tensor(np.linalg.inv(poses[t]), o3c.float64)
        coords = vbg.compute_unique_block_coordinates(d, intrinsic, extrinsic, 1.0, depth_max)
        vbg.integrate(coords, d, intrinsic, extrinsic, 1.0, depth_max)
    ms = (time.perf_counter() - t0) * 1000.0
    return ms, int(vbg.hashmap().size())


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("clip", type=Path)
    ap.add_argument("--meshmimic", default=os.environ.get("MESHMIMIC_BIN", "meshmimic"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        import open3d  # noqa: F401
    except ImportError:
        sys.exit("open3d is not installed: pip install open3d-cpu==0.19.0")
    our_ms, voxels, report = [], None, None
    for _ in range(a.runs):
        ms, voxels, report = ours(a.meshmimic, a.clip)
        our_ms.append(ms)
    o3d_ms, blocks = [], 0
    for _ in range(a.runs):
        ms, blocks = open3d_integrate(a.clip, voxels)
        o3d_ms.append(ms)
    # The same, restricted to the box our TSDF covers.
    lo = np.asarray(report["tsdf_points_origin"])
    hi = lo + np.asarray(report["tsdf_points_dims"]) * report["tsdf_points_voxel"]
    box_ms, box_blocks = [], 0
    for _ in range(a.runs):
        ms, box_blocks = open3d_integrate(a.clip, voxels, (lo, hi))
        box_ms.append(ms)
    frames = int(np.load(a.clip / "scene.npz")["depth"].shape[0])
    result = {
        "clip": str(a.clip),
        "frames": frames,
        "voxel": voxels,
        "ours_ms": statistics.median(our_ms),
        "ours_runs_ms": our_ms,
        "open3d_ms": statistics.median(o3d_ms),
        "open3d_runs_ms": o3d_ms,
        "open3d_blocks": blocks,
        "open3d_in_our_box_ms": statistics.median(box_ms),
        "open3d_in_our_box_runs_ms": box_ms,
        "open3d_in_our_box_blocks": box_blocks,
        "ours_tsdf_dims": report["tsdf_points_dims"],
        "speedup": statistics.median(o3d_ms) / statistics.median(our_ms),
        "speedup_in_our_box": statistics.median(box_ms) / statistics.median(our_ms),
        "threads": os.cpu_count(),
    }
    if a.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{frames} frames, voxel {voxels:.4f}: ours {result['ours_ms']:.0f} ms "
            f"(back-projection + downsample + normals + TSDF), Open3D VoxelBlockGrid "
            f"{result['open3d_ms']:.0f} ms ({blocks} blocks): {result['speedup']:.1f}×; "
            f"Open3D in the box our TSDF covers {result['open3d_in_our_box_ms']:.0f} ms "
            f"({box_blocks} blocks): {result['speedup_in_our_box']:.1f}× (medians of {a.runs})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
