#!/usr/bin/env python3
"""The studio's curation goals (issue 20) on one clip, as medians of N runs of the UI test
that drives the real app (`measure_curation_goals` in tests/studio_ui.rs, kittest on
Mesa's software Vulkan). Prints a Markdown table and writes every run's figures as JSON.

    python3 tools/studio_goals.py CLIP_DIR [--runs 3] [--json OUT.json]

CLIP_DIR: a clip bundle, e.g. the realistic 300-frame climb of the README:
    meshmimic synth --motion .../mocap_climb_seq_0_joint_positions_f900-3700.npy \\
        --frames 300 --depth-size 512x384 --image-size 1024x768 --out /tmp/real300
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile


def one_run(clip):
    env = dict(os.environ)
    env["MESHMIMIC_MEASURE_CLIP"] = clip
    env.setdefault("XDG_RUNTIME_DIR", tempfile.mkdtemp())
    out = subprocess.run(
        ["cargo", "test", "--workspace", "--release", "--test", "studio_ui",
         "measure_curation_goals", "--", "--ignored", "--nocapture"],
        env=env, capture_output=True, text=True, check=True,
    ).stdout
    start = out.index("{\n")
    end = out.index("\n}", start) + 2
    return json.loads(out[start:end])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clip")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json")
    a = ap.parse_args()
    runs = []
    for k in range(a.runs):
        print(f"run {k + 1} of {a.runs}…", file=sys.stderr)
        runs.append(one_run(a.clip))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(runs, f, indent=1)

    def med(get):
        vals = [v for v in (get(r) for r in runs) if v is not None]
        return statistics.median(vals) if vals else None

    def ms(v):
        return "–" if v is None else (f"{v / 1e3:.2f} s" if v >= 1000 else f"{v:.0f} ms")

    rows = [
        ("window up", "≤ 1 s", ms(med(lambda r: r["window_up_ms"]))),
        ("clip read (loader thread)", "", ms(med(lambda r: r["clip_loaded_ms"]))),
        ("first 3D content (points as back-projected)", "≤ 1 s",
         ms(med(lambda r: r["first_3d_content_ms"]))),
        ("first complete solve", "≤ 5 s", ms(med(lambda r: r["first_solve_ms"]))),
    ]
    for name in runs[0]["edits"]:
        goal = "≤ 5 s" if name.startswith("scene") else "≤ 2 s"
        rows.append((f"{name}: first 3D update / converged", f"≤ 200 ms / {goal}",
                     ms(med(lambda r: r["edits"][name]["first_3d_update_ms"])) + " / "
                     + ms(med(lambda r: r["edits"][name]["converged_ms"]))))
    rows += [
        ("UI frame while solving, median / max", "≤ 50 ms",
         ms(med(lambda r: r["ui_frame_ms_median"])) + " / "
         + ms(med(lambda r: r["ui_frame_ms_max"]))),
        ("undo (five edits back) / redo, cached", "≤ 200 ms, identical",
         ms(med(lambda r: max(r["undo_ms"]))) + " / " + ms(med(lambda r: r["redo_ms"]))
         + (", identical" if all(r["undo_identical"] for r in runs) else ", DIFFERENT")),
        ("export of the approved clip (as shown)", "≤ 3 s", ms(med(lambda r: r["export_ms"]))),
        ("peak memory: solve / export", "export ≤ solve",
         f"{med(lambda r: r['peak_rss_solve_mb']):.0f} / "
         f"{med(lambda r: r['peak_rss_export_mb']):.0f} MB"),
    ]
    print("| what | goal | measured (median of %d) |" % len(runs))
    print("|---|---|---|")
    for r in rows:
        print("| %s | %s | %s |" % r)


if __name__ == "__main__":
    main()
