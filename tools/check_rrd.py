#!/usr/bin/env python3
"""Check a MeshMimic `recording.rrd` with the rerun Python SDK against its report.json.

Usage: check_rrd.py FILE [--report REPORT] [--live]

Needs `rerun-sdk==0.36.3` (the Rust SDK's version). Reads FILE with
`rerun.experimental.RrdReader` and checks, against REPORT (default: report.json beside
FILE):

- one recording, application id `meshmimic`;
- the static entities (`world`, `world/terrain`, its outlines, the scene points, the
  camera path, the camera's pinhole, the human's triangles) with their archetypes;
- the per-frame entities (camera, human vertices, robot skeleton and link geometry,
  contacts per part, the retarget's energy) have one row per frame of the clip
  (`report.frames`), on the `frame` timeline with frames 0..T-1 and on `time`;
- every loss term of both solvers (`loss/<stage>/<term>`) and α (`solver/<stage>/alpha`)
  has one row per iteration of `report.losses.<stage>_history`, on the `iteration`
  timeline, with the history's iteration numbers and values;
- every entity's row count equals `report.recordings.rrd.entities`, and the timelines
  equal `report.recordings.rrd.timelines` (not with --live: FILE is what a viewer saved
  of `meshmimic run --rerun`, the same data sent as a stream, where a static entity may
  have been sent more than once).

Rerun's analytics are turned off for the run (`rerun analytics disable` in a temporary
XDG_CONFIG_HOME, before rerun is imported); no viewer or server is started.

Prints one JSON line on stdout: {"ok", "entities", "rows", "frames", "iterations",
"errors": [...]}; exits 1 when anything failed, 0 otherwise.
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

LOSS_TERMS = ["j2d", "depth", "contact", "penetration", "smooth", "foot_snap", "still", "total"]
STATIC = {
    "world": "ViewCoordinates:xyz",
    "world/terrain": "Mesh3D:triangle_indices",
    "world/terrain/outlines": "LineStrips3D:strips",
    "world/scene_points": "Points3D:positions",
    "world/camera_path": "LineStrips3D:strips",
}
PER_FRAME = {
    "world/camera": "Transform3D:translation",
    "world/human": "Mesh3D:vertex_positions",
    "world/robot/skeleton": "LineStrips3D:strips",
    "contacts/left_foot": "Scalars:scalars",
    "contacts/right_foot": "Scalars:scalars",
    "contacts/left_hand": "Scalars:scalars",
    "contacts/right_hand": "Scalars:scalars",
    "retarget/laplacian": "Scalars:scalars",
    "retarget/slack": "Scalars:scalars",
    "retarget/iterations": "Scalars:scalars",
}
# The G1's colliders are capsules and spheres (no boxes).
ROBOT_SHAPES = {
    "world/robot/capsules": "Capsules3D:lengths",
    "world/robot/spheres": "Ellipsoids3D:half_sizes",
}
SDK_TIMELINES = {"log_time", "log_tick"}


class Entity:
    def __init__(self):
        self.static_rows = 0
        self.rows = 0
        self.timelines = set()
        self.columns = set()
        self.times = {}
        # column name -> list of row values (temporal rows, in time order after sorting)
        self.values = {}


def read(path):
    from rerun.experimental import RrdReader

    reader = RrdReader(path)
    recordings = list(reader.recordings())
    entities = {}
    # `stream()` also reads a file without a footer (one a viewer saved, `rerun --save`).
    for chunk in reader.stream().to_chunks():
        name = str(chunk.entity_path).lstrip("/")
        if name.startswith("__"):
            continue
        e = entities.setdefault(name, Entity())
        batch = chunk.to_record_batch()
        cols = [c for c in batch.schema.names if c != "rerun.controls.RowId"]
        if chunk.is_static:
            e.static_rows += chunk.num_rows
        else:
            e.rows += chunk.num_rows
        timelines = [t for t in chunk.timeline_names if t not in SDK_TIMELINES]
        for t in timelines:
            e.timelines.add(t)
            e.times.setdefault(t, []).extend(times_ns(batch.column(t)))
        for c in cols:
            if c in SDK_TIMELINES or c in timelines:
                continue
            e.columns.add(c)
            if c == "Scalars:scalars" and not chunk.is_static:
                key = timelines[0] if timelines else None
                times = times_ns(batch.column(key)) if key else [None] * chunk.num_rows
                e.values.setdefault(c, []).extend(zip(times, batch.column(c).to_pylist()))
    return recordings, entities


def times_ns(column):
    """A timeline column as ints (sequence numbers, or durations in ns)."""
    import pyarrow as pa

    return column.cast(pa.int64()).to_pylist()


def as_int(v):
    # Sequence times are ints; duration times may come back as timedelta.
    if hasattr(v, "total_seconds"):
        return round(v.total_seconds() * 1e9)
    return int(v)


def close(a, b):
    return a == b or (math.isfinite(a) and math.isfinite(b)
                      and abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b)))


def disable_analytics():
    """A fresh rerun config in a temporary XDG_CONFIG_HOME with analytics off (`rerun
    analytics disable`, its notice swallowed), before rerun is imported."""
    os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="check-rrd-")
    cli = shutil.which("rerun")
    if cli is not None:
        subprocess.run([cli, "analytics", "disable"], capture_output=True, timeout=60,
                       check=False)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--report", help="report.json (default: beside FILE)")
    ap.add_argument("--live", action="store_true",
                    help="FILE was saved from a live stream: skip the recordings.rrd counts")
    args = ap.parse_args()

    disable_analytics()

    report_path = args.report or os.path.join(os.path.dirname(os.path.abspath(args.file)),
                                              "report.json")
    with open(report_path) as f:
        report = json.load(f)
    errors = []
    recordings, ents = read(args.file)

    if len(recordings) != 1:
        errors.append(f"expected 1 recording, found {recordings}")
    elif recordings[0].application_id != "meshmimic":
        errors.append(f"application id {recordings[0].application_id!r}, expected 'meshmimic'")

    frames = int(report["frames"])
    fps = float(report["fps"])

    def need(name):
        e = ents.get(name)
        if e is None:
            errors.append(f"{name}: missing")
        return e

    for name, col in STATIC.items():
        e = need(name)
        if e is None:
            continue
        if e.rows != 0 or e.static_rows < 1 or (e.static_rows != 1 and not args.live):
            errors.append(f"{name}: {e.static_rows} static and {e.rows} temporal rows, expected 1 static")
        if col not in e.columns:
            errors.append(f"{name}: no {col} column (has {sorted(e.columns)})")

    for name, col in {**PER_FRAME, **ROBOT_SHAPES}.items():
        e = need(name)
        if e is None:
            continue
        if e.rows != frames:
            errors.append(f"{name}: {e.rows} rows, the clip has {frames} frames")
        if col not in e.columns:
            errors.append(f"{name}: no {col} column (has {sorted(e.columns)})")
        if e.timelines != {"frame", "time"}:
            errors.append(f"{name}: timelines {sorted(e.timelines)}, expected frame and time")
            continue
        got = sorted(as_int(t) for t in e.times["frame"])
        if got != list(range(frames)):
            errors.append(f"{name}: frame times are not 0..{frames - 1}")
        want_ns = [round(t / fps * 1e9) for t in range(frames)]
        got_ns = sorted(as_int(t) for t in e.times["time"])
        if any(abs(a - b) > 1 for a, b in zip(got_ns, want_ns)) or len(got_ns) != frames:
            errors.append(f"{name}: time is not frame / fps")

    human = ents.get("world/human")
    if human is not None and (human.static_rows < 1 or "Mesh3D:triangle_indices" not in human.columns):
        errors.append("world/human: no static triangle indices")
    image = need("world/camera/image")
    if image is not None:
        if image.static_rows < 1 or "Pinhole:image_from_camera" not in image.columns:
            errors.append("world/camera/image: no static Pinhole")
        if image.rows and "EncodedImage:blob" not in image.columns:
            errors.append("world/camera/image: rows without an EncodedImage blob")
        if image.rows > frames:
            errors.append(f"world/camera/image: {image.rows} images for {frames} frames")

    iterations = {}
    for stage in ["alignment", "consistency"]:
        history = report["losses"][f"{stage}_history"]
        iterations[stage] = len(history)
        want_iters = [int(s["iteration"]) for s in history]
        series = [(f"loss/{stage}/{t}", lambda s, t=t: s["losses"][t]) for t in LOSS_TERMS]
        series.append((f"solver/{stage}/alpha", lambda s: s["alpha"]))
        for name, value in series:
            e = need(name)
            if e is None:
                continue
            if e.timelines != {"iteration"}:
                errors.append(f"{name}: timelines {sorted(e.timelines)}, expected iteration")
                continue
            if e.rows != len(history):
                errors.append(f"{name}: {e.rows} rows, {stage} ran {len(history)} iterations")
                continue
            rows = sorted((as_int(t), v) for t, v in e.values.get("Scalars:scalars", []))
            if [t for t, _ in rows] != want_iters:
                errors.append(f"{name}: iterations {[t for t, _ in rows][:5]}…, expected {want_iters[:5]}…")
                continue
            for (it, v), s in zip(rows, history):
                want = float(value(s))
                got = float(v[0]) if isinstance(v, list) else float(v)
                if not close(got, want):
                    errors.append(f"{name}: iteration {it}: {got} != report's {want}")
                    break

    listed = report.get("recordings", {}).get("rrd", {})
    listed_entities = listed.get("entities", {})
    counts = {n: e.static_rows + e.rows for n, e in ents.items()}
    if args.live:
        pass
    elif counts != listed_entities:
        diff = sorted(set(counts.items()) ^ set(listed_entities.items()))
        errors.append(f"rows per entity differ from report.json's recordings.rrd.entities: {diff[:8]}")
    all_timelines = sorted(set().union(*(e.timelines for e in ents.values())))
    if not args.live:
        if all_timelines != sorted(listed.get("timelines", [])):
            errors.append(f"timelines {all_timelines} != report.json's {listed.get('timelines')}")
        if os.path.getsize(args.file) != listed.get("bytes"):
            errors.append(f"size {os.path.getsize(args.file)} != report.json's {listed.get('bytes')}")

    out = {
        "ok": not errors,
        "entities": len(ents),
        "rows": sum(counts.values()),
        "frames": frames,
        "iterations": iterations,
        "errors": errors,
    }
    print(json.dumps(out, sort_keys=True))
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
