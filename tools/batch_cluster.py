#!/usr/bin/env python3
"""Thousands of clips beyond one machine: one headless `meshmimic run` per clip on an
existing engine, idempotent per clip, the outputs gathered into one summary table.

    # Ray: one task per clip on a running cluster (or a local one when --address is absent)
    python3 tools/batch_cluster.py ray CLIP... --out DIR [--address auto] [--cpus-per-clip 2]

    # Slurm: a job array, one task per clip; then gather
    python3 tools/batch_cluster.py slurm CLIP... --out DIR > batch.sbatch && sbatch batch.sbatch
    python3 tools/batch_cluster.py gather DIR

    # the same tasks one after the other, here (what each array task runs)
    python3 tools/batch_cluster.py local CLIP... --out DIR

Every task runs `meshmimic run CLIP --out DIR/<clip folder name> --skip-existing`: a clip
whose export folder is finished is skipped, so a batch that was interrupted, or whose
failed clips were fixed, is simply submitted again. A clip that fails does not stop the
others; `gather` lists it with its error (the task writes DIR/<name>.error).
`gather` writes DIR/summary.md (a table) and DIR/summary.json from every report.json.

Only the standard library is needed, and `ray` for the ray mode.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path


def clip_name(clip: Path) -> str:
    return clip.resolve().name


def run_one(meshmimic: str, clip: str, out_dir: str, threads: int | None = None) -> dict:
    """One clip: `meshmimic run … --skip-existing` (with `threads` worker threads: the CPUs
    the engine gave the task); its outcome as a dict. Also the body of a Ray task and of a
    Slurm array task."""
    clip_p = Path(clip)
    name = clip_name(clip_p)
    out = Path(out_dir) / name
    error_file = Path(out_dir) / f"{name}.error"
    env = dict(os.environ)
    if threads:
        env["RAYON_NUM_THREADS"] = str(threads)
    proc = subprocess.run(
        [meshmimic, "run", str(clip_p), "--out", str(out), "--skip-existing"],
        capture_output=True,
        text=True,
        env=env,
    )
    if proc.returncode == 0:
        error_file.unlink(missing_ok=True)
        skipped = "skipped, a finished export" in proc.stdout
        return {"name": name, "status": "skipped" if skipped else "exported", "out": str(out)}
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    why = lines[-1] if lines else f"exit status {proc.returncode}"
    error_file.write_text(why + "\n")
    return {"name": name, "status": "failed", "error": why}


def gather(out_dir: Path) -> list[dict]:
    """Every clip folder's report.json and every .error file, as rows; writes summary.md and
    summary.json into out_dir."""
    rows = []
    for d in sorted(p for p in out_dir.iterdir() if p.is_dir() and not p.name.endswith(".incomplete")):
        report = d / "report.json"
        if not report.is_file():
            continue
        r = json.loads(report.read_text())
        q = r.get("quality", {})
        m = r.get("metrics") or {}
        rows.append({
            "name": d.name,
            "status": "exported",
            "frames": r.get("frames"),
            "scale": r.get("scale"),
            "human_penetration_max_m": q.get("human", {}).get("penetration_max_m"),
            "robot_penetration_max_m": q.get("robot", {}).get("penetration_max_m"),
            "human_foot_skate_m": q.get("human", {}).get("foot_skate_m"),
            "w_mpjpe_mm": m.get("w_mpjpe_mm"),
            "wa_mpjpe_mm": m.get("wa_mpjpe_mm"),
            "chamfer_m": m.get("chamfer_m"),
            "total_ms": (r.get("timings_ms") or {}).get("total"),
        })
    for e in sorted(out_dir.glob("*.error")):
        rows.append({"name": e.stem, "status": "failed", "error": e.read_text().strip()})

    def cell(v, digits=3):
        if v is None:
            return "–"
        return f"{v:.{digits}f}" if isinstance(v, float) else str(v)

    lines = [
        "| clip | status | frames | α | human pen. max (m) | robot pen. max (m) | skate (m) | W-MPJPE (mm) | WA-MPJPE (mm) | Chamfer (m) | time (s) | error |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t = r.get("total_ms")
        lines.append(
            f"| {r['name']} | {r['status']} | {cell(r.get('frames'))} | {cell(r.get('scale'), 4)} | "
            f"{cell(r.get('human_penetration_max_m'))} | {cell(r.get('robot_penetration_max_m'))} | "
            f"{cell(r.get('human_foot_skate_m'), 4)} | {cell(r.get('w_mpjpe_mm'), 1)} | "
            f"{cell(r.get('wa_mpjpe_mm'), 1)} | {cell(r.get('chamfer_m'))} | "
            f"{cell(t / 1000.0 if isinstance(t, (int, float)) else None, 1)} | {r.get('error', '')} |"
        )
    (out_dir / "summary.md").write_text("\n".join(lines) + "\n")
    (out_dir / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


def slurm_script(meshmimic: str, clips: list[Path], out_dir: Path, cpus: int) -> str:
    """An sbatch script: a job array with one task per clip (the clip list is written
    beside the outputs), each running this file's `task` mode."""
    out_dir.mkdir(parents=True, exist_ok=True)
    listing = out_dir / "clips.txt"
    listing.write_text("".join(f"{c.resolve()}\n" for c in clips))
    me = Path(__file__).resolve()
    return "\n".join([
        "#!/bin/bash",
        "#SBATCH --job-name=meshmimic",
        f"#SBATCH --array=0-{len(clips) - 1}",
        f"#SBATCH --cpus-per-task={cpus}",
        f"#SBATCH --output={out_dir.resolve()}/slurm-%A_%a.log",
        "set -u",
        f"export RAYON_NUM_THREADS={cpus}",
        f"exec python3 {shlex.quote(str(me))} task --meshmimic {shlex.quote(meshmimic)} "
        f"--list {shlex.quote(str(listing.resolve()))} --out {shlex.quote(str(out_dir.resolve()))} "
        '--index "$SLURM_ARRAY_TASK_ID"',
        "",
    ])


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="mode", required=True)
    for mode in ("ray", "slurm", "local"):
        p = sub.add_parser(mode)
        p.add_argument("clips", nargs="+", type=Path)
        p.add_argument("--out", type=Path, required=True)
        p.add_argument("--meshmimic", default=os.environ.get("MESHMIMIC_BIN", "meshmimic"))
        p.add_argument("--cpus-per-clip", type=int, default=2)
        if mode == "ray":
            p.add_argument("--address", default=None, help="a running cluster (e.g. auto); default: a local one")
    t = sub.add_parser("task", help="one Slurm array task")
    t.add_argument("--meshmimic", required=True)
    t.add_argument("--list", type=Path, required=True)
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--index", type=int, required=True)
    g = sub.add_parser("gather")
    g.add_argument("out", type=Path)
    a = ap.parse_args(argv)

    if a.mode == "gather":
        rows = gather(a.out)
        failed = [r for r in rows if r["status"] == "failed"]
        print(f"{len(rows) - len(failed)} exported, {len(failed)} failed → {a.out / 'summary.md'}")
        return 1 if failed else 0
    if a.mode == "task":
        clips = a.list.read_text().splitlines()
        if not 0 <= a.index < len(clips):
            print(f"task {a.index}: {a.list} has {len(clips)} clips", file=sys.stderr)
            return 2
        r = run_one(a.meshmimic, clips[a.index], str(a.out))
        print(json.dumps(r))
        return 0 if r["status"] != "failed" else 1
    names = [clip_name(c) for c in a.clips]
    dupes = {n for n in names if names.count(n) > 1}
    if dupes:
        print(f"two clips are in folders named {sorted(dupes)}: they would export to the same folder", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    if a.mode == "slurm":
        sys.stdout.write(slurm_script(a.meshmimic, a.clips, a.out, a.cpus_per_clip))
        return 0
    if a.mode == "local":
        results = [run_one(a.meshmimic, str(c), str(a.out), a.cpus_per_clip) for c in a.clips]
    else:
        import ray  # only this mode needs it

        ray.init(address=a.address, include_dashboard=False, log_to_driver=False)
        task = ray.remote(num_cpus=a.cpus_per_clip)(run_one)
        results = ray.get([
            task.remote(a.meshmimic, str(c.resolve()), str(a.out.resolve()), a.cpus_per_clip)
            for c in a.clips
        ])
        ray.shutdown()
    for r in results:
        print(json.dumps(r))
    rows = gather(a.out)
    failed = [r for r in rows if r["status"] == "failed"]
    print(f"{len(rows) - len(failed)} exported, {len(failed)} failed → {a.out / 'summary.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
