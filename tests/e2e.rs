//! End-to-end tests of the `meshmimic` binary on generated clips with ground truth.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use std::path::Path;
use std::process::Command;

#[path = "support/cli.rs"]
mod cli;
use cli::{json, meshmimic};

/// `meshmimic synth --scene SCENE --out DIR --seed SEED` at `size` (depth and image, "WxH"),
/// with frame images or without: its `--json` summary (one entry, with the true `scale`).
fn synth(scene: &str, dir: &Path, seed: u64, size: &str, frames: bool) -> serde_json::Value {
    cli::synth_scene(scene, dir, seed, size, size, frames)
}

/// `tools/check_export.py OUT` (MuJoCo replays motion.csv on scene.xml, numpy and pickle
/// read the rest): its summary, which must say `ok`.
fn check_export(out: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/check_export.py");
    let o = Command::new("python3")
        .arg(&script)
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "check_export.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary = json(stdout.lines().last().unwrap());
    assert_eq!(summary["ok"], true, "{summary}");
    summary
}

/// A small clip with frame images (seed 3, 96×72).
fn synth_small(scene: &str, dir: &Path) {
    synth(scene, dir, 3, "96x72", true);
}

/// A clip without frame images (seed 4).
fn synth_no_frames(scene: &str, dir: &Path, size: &str) {
    synth(scene, dir, 4, size, false);
}

#[test]
fn synth_writes_a_bundle_that_loads_without_warnings_and_scores_zero_on_its_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("jb1");
    synth_small("jb1", &clip);
    let c = clip.to_str().unwrap();

    let (ok, out, err) = meshmimic(&["inspect", c, "--json"]);
    assert!(ok, "{err}");
    let v = json(&out);
    assert_eq!(v["warnings"].as_array().map(Vec::len), Some(0), "{v}");
    assert_eq!(v["has_ground_truth"], true);
    assert_eq!(v["has_frames"], true);
    let frames = v["frames"].as_u64().unwrap();
    assert!((150..=360).contains(&frames), "{frames} frames");

    // The exact truth scores zero joint error.
    let truth = clip.join("truth");
    let (ok, out, err) = meshmimic(&["eval", c, "--result", truth.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let m = &json(&out)["metrics"];
    assert!(m["w_mpjpe_mm"].as_f64().unwrap() < 1e-3, "{m}");
    assert!(m["wa_mpjpe_mm"].as_f64().unwrap() < 1e-3, "{m}");
    // Sampling and 2 cm voxels leave a small floor on Chamfer for a perfect terrain.
    assert!(m["chamfer_m"].as_f64().unwrap() < 0.06, "{m}");
    assert!(truth.join("metrics.json").exists());

    // The naive input is far from it (unknown scale, depth ambiguity of the human).
    let (ok, out, err) = meshmimic(&["eval", c, "--naive", "--json"]);
    assert!(ok, "{err}");
    let n = &json(&out)["metrics"];
    assert!(n["w_mpjpe_mm"].as_f64().unwrap() > 50.0, "{n}");
    assert!(n["wa_mpjpe_mm"].as_f64().unwrap() > 20.0, "{n}");
    assert!(n["chamfer_m"].as_f64().unwrap() > 0.0, "{n}");
}

#[test]
fn synth_is_deterministic_for_a_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    synth_small("walk1", &a);
    synth_small("walk1", &b);
    for f in [
        "scene.npz",
        "human.npz",
        "masks.npz",
        "ground_truth.npz",
        "clip.toml",
        "frames/000010.png",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn bad_input_fails_with_a_one_line_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope");
    let (ok, _, err) = meshmimic(&["inspect", missing.to_str().unwrap()]);
    assert!(!ok);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("nope"), "{err}");
    let (ok, _, err) = meshmimic(&[
        "synth",
        "--scene",
        "jb9",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("unknown scene") && err.contains("walk1"),
        "{err}"
    );
}

#[test]
fn scene_stage_recovers_the_box_and_writes_the_terrain_files() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("jb1");
    let d = clip.to_str().unwrap();
    synth("jb1", &clip, 2, "160x120", false);
    let out = tmp.path().join("scene");
    let (ok, stdout, err) = meshmimic(&[
        "scene",
        d,
        "--out",
        out.to_str().unwrap(),
        "--scale",
        "truth",
        "--json",
    ]);
    assert!(ok, "{err}");
    let r = json(&stdout);
    let tops = r["top_heights"].as_array().unwrap();
    assert_eq!(tops.len(), 1, "{r}");
    assert!((tops[0].as_f64().unwrap() - 0.4).abs() < 0.02, "{r}");
    assert_eq!(r["solids"], 1, "{r}");
    assert!(r["metrics"]["up_error_deg"].as_f64().unwrap() < 1.0, "{r}");
    assert!(r["metrics"]["chamfer_m"].as_f64().unwrap() < 0.05, "{r}");
    for f in [
        "terrain.obj",
        "terrain.stl",
        "terrain.xml",
        "primitives.json",
        "scene_report.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let prims = json(&std::fs::read_to_string(out.join("primitives.json")).unwrap());
    assert!(prims["primitives"]["polygons"].as_array().unwrap().len() >= 6);
    // A bad scale is refused with a reason.
    let (ok, _, err) = meshmimic(&["scene", d, "--out", out.to_str().unwrap(), "--scale=-2"]);
    assert!(!ok && err.contains("positive"), "{err}");
}

#[test]
fn run_reconstructs_a_clip_far_better_than_the_naive_input() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("cb1");
    let d = clip.to_str().unwrap();
    let truth_scale = synth("cb1", &clip, 6, "160x120", false)[0]["scale"]
        .as_f64()
        .unwrap();
    let out = tmp.path().join("export");
    let (r, n) = run_and_naive(&clip, &out);
    for f in ["human.npz", "terrain.obj", "terrain.stl", "report.json"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    assert_accuracy_goals(&r, &n, truth_scale);
    let m = &r["metrics"];
    for key in [
        "penetration_max_m",
        "penetration_frames",
        "foot_skate_m",
        "contact_distance_m",
        "jitter_m_s2",
    ] {
        assert!(
            r["quality"]["human"][key].is_number(),
            "quality.human.{key} missing: {r}"
        );
    }
    assert_physical_goals(&r);
    for key in ["scene", "alignment", "contacts", "consistency"] {
        assert!(
            r["timings_ms"][key].as_f64().unwrap() > 0.0,
            "timings_ms.{key}"
        );
    }
    // The export folder scores the same through `eval`.
    let (ok, ev, err) = meshmimic(&["eval", d, "--result", out.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    assert_eq!(json(&ev)["metrics"]["w_mpjpe_mm"], m["w_mpjpe_mm"]);

    // The robot: every export file, and the retarget's hard constraints in the report.
    for f in ["motion.csv", "motion.npz", "motion_gmr.pkl", "scene.xml"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let robot = &r["quality"]["robot"];
    assert!(
        robot["penetration_max_m"].as_f64().unwrap() <= 0.01,
        "{robot}"
    );
    assert!(robot["foot_skate_m"].as_f64().unwrap() <= 0.005, "{robot}");
    assert_eq!(robot["joint_limit_violations"], 0, "{robot}");
    assert_eq!(robot["velocity_limit_violations"], 0, "{robot}");
    let csv = std::fs::read_to_string(out.join("motion.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), r["robot"]["frames"].as_u64().unwrap() as usize);
    assert!(rows.iter().all(|l| l.split(',').count() == 36));
    // The recording for Foxglove: one message per frame on the per-frame channels; the
    // reference Python reader validates it against Foxglove's schemas.
    let frames = r["robot"]["frames"].as_u64().unwrap();
    let ch = &r["recordings"]["mcap"]["channels"];
    for topic in ["/human", "/robot", "/camera/tf", "/contacts/state"] {
        assert_eq!(ch[topic].as_u64(), Some(frames), "{topic}: {ch}");
    }
    assert_eq!(ch["/tf"].as_u64(), Some(frames * 30), "{ch}");
    assert!(out.join("recording.mcap").is_file());
    if std::env::var_os("MESHMIMIC_MCAP_PY").is_some() {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/check_mcap.py");
        let o = Command::new("python3")
            .arg(&script)
            .arg(out.join("recording.mcap"))
            .args(["--sample", "10"])
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "check_mcap.py failed:\n{stdout}");
        let summary = json(stdout.lines().last().unwrap());
        assert_eq!(summary["ok"], true, "{summary}");
        assert_eq!(
            summary["channels"]["/human"]["messages"].as_u64(),
            Some(frames)
        );
    }
    #[cfg(feature = "rerun")]
    check_rrd(&out, &r);
    // MuJoCo replays motion.csv on scene.xml: same body positions as motion.npz, no
    // contact deeper than 1 cm; numpy and pickle read motion.npz and motion_gmr.pkl.
    if std::env::var_os("MESHMIMIC_MUJOCO").is_some() {
        let summary = check_export(&out);
        assert!(summary["max_penetration_m"].as_f64().unwrap() <= 0.01);
        assert!(summary["max_body_pos_err_m"].as_f64().unwrap() <= 1e-5);
    }
}

/// `recording.rrd` as report.json lists it: one row per frame on the per-frame entities,
/// one per iteration on the loss entities, the file's size; with `MESHMIMIC_RERUN_PY=1`
/// also read back by `tools/check_rrd.py` (rerun-sdk) against the report.
#[cfg(feature = "rerun")]
fn check_rrd(out: &Path, r: &serde_json::Value) {
    let frames = r["frames"].as_u64().unwrap();
    let rrd = &r["recordings"]["rrd"];
    let e = &rrd["entities"];
    assert_eq!(e["world/human"].as_u64(), Some(frames + 1), "{rrd}");
    for entity in [
        "world/camera",
        "world/robot/skeleton",
        "world/robot/capsules",
        "contacts/left_foot",
        "retarget/laplacian",
    ] {
        assert_eq!(e[entity].as_u64(), Some(frames), "{entity}: {rrd}");
    }
    for stage in ["alignment", "consistency"] {
        let n = r["losses"][format!("{stage}_history")]
            .as_array()
            .unwrap()
            .len() as u64;
        assert!(n > 0);
        for term in ["j2d", "depth", "penetration", "total"] {
            let k = format!("loss/{stage}/{term}");
            assert_eq!(e[&k].as_u64(), Some(n), "{k}: {rrd}");
        }
    }
    assert_eq!(
        rrd["timelines"],
        serde_json::json!(["frame", "iteration", "time"])
    );
    let path = out.join("recording.rrd");
    assert_eq!(
        rrd["bytes"].as_u64(),
        Some(std::fs::metadata(&path).unwrap().len())
    );
    assert!(r["timings_ms"]["recording_rrd"].as_f64().unwrap() > 0.0);
    if std::env::var_os("MESHMIMIC_RERUN_PY").is_some() {
        let summary = check_rrd_py(&path, &[]);
        assert_eq!(summary["frames"].as_u64(), Some(frames), "{summary}");
    }
}

/// Runs tools/check_rrd.py on `path` (its report.json beside it) and returns its
/// summary, which must say ok.
#[cfg(feature = "rerun")]
fn check_rrd_py(path: &Path, extra: &[&str]) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/check_rrd.py");
    let o = Command::new("python3")
        .arg(&script)
        .arg(path)
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "check_rrd.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary = json(stdout.lines().last().unwrap());
    assert_eq!(summary["ok"], true, "{summary}");
    summary
}

/// The reconstruction's physical goals (issue 4): human–terrain penetration ≤ 2 cm,
/// mean |distance| at contact vertices ≤ 1.5 cm, stance-foot skate ≤ 5 mm/frame.
/// `run CLIP --out OUT --json` and `eval CLIP --naive --json`: the run's report and the
/// naive input's metrics.
fn run_and_naive(clip: &Path, out: &Path) -> (serde_json::Value, serde_json::Value) {
    let d = clip.to_str().unwrap();
    let (ok, stdout, err) = meshmimic(&["run", d, "--out", out.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let (ok, naive, err) = meshmimic(&["eval", d, "--naive", "--json"]);
    assert!(ok, "{err}");
    (json(&stdout), json(&naive)["metrics"].clone())
}

/// The accuracy goals: W-MPJPE and WA-MPJPE under half the naive input's, α within 3 % of
/// the truth's scale.
fn assert_accuracy_goals(report: &serde_json::Value, naive: &serde_json::Value, truth_scale: f64) {
    let m = &report["metrics"];
    for key in ["w_mpjpe_mm", "wa_mpjpe_mm"] {
        assert!(
            m[key].as_f64().unwrap() < 0.5 * naive[key].as_f64().unwrap(),
            "{key}: {m} vs naive {naive}"
        );
    }
    let alpha = report["scale"].as_f64().unwrap();
    assert!(
        (alpha / truth_scale - 1.0).abs() < 0.03,
        "α {alpha} vs truth {truth_scale}"
    );
}

fn assert_physical_goals(report: &serde_json::Value) {
    let h = &report["quality"]["human"];
    assert!(h["penetration_max_m"].as_f64().unwrap() <= 0.02, "{h}");
    assert!(h["contact_distance_m"].as_f64().unwrap() <= 0.015, "{h}");
    assert!(h["foot_skate_m"].as_f64().unwrap() <= 0.005, "{h}");
}

/// cb2, the side climb onto the 60 cm box with both hands (the scene whose penetration was
/// short of the goal while its synthetic truth sank a thigh into the box edge): better than
/// half the naive input's errors, α within 3 %, and the physical goals.
#[test]
fn side_climb_meets_the_accuracy_and_physical_goals() {
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("cb2");
    let truth_scale = synth("cb2", &clip, 6, "160x120", false)[0]["scale"]
        .as_f64()
        .unwrap();
    let (r, n) = run_and_naive(&clip, &tmp.path().join("export"));
    assert_accuracy_goals(&r, &n, truth_scale);
    assert_physical_goals(&r);
}

/// A project with one approved (trimmed) and one new clip: `export` writes exactly the
/// approved folder, and its files are byte-identical to `run CLIP --project` (two
/// separate runs of the pipeline: the export is deterministic).
#[test]
fn project_export_writes_the_approved_clip_exactly_as_run_does() {
    let tmp = tempfile::tempdir().unwrap();
    let (jb1, walk1) = (tmp.path().join("clips/jb1"), tmp.path().join("clips/walk1"));
    synth_no_frames("jb1", &jb1, "160x120");
    synth_no_frames("walk1", &walk1, "48x36");
    let p = tmp.path().join("p.mmproj.json");
    let ps = p.to_str().unwrap();
    let (ok, _, err) = meshmimic(&[
        "project",
        "new",
        ps,
        jb1.to_str().unwrap(),
        walk1.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // Refuses to overwrite without --force.
    let (ok, _, err) = meshmimic(&["project", "new", ps, jb1.to_str().unwrap()]);
    assert!(!ok && err.contains("--force"), "{err}");
    let mut v = json(&std::fs::read_to_string(&p).unwrap());
    assert_eq!(v["version"], 1);
    assert_eq!(v["clips"][0]["source"], "clips/jb1");
    assert_eq!(v["clips"][1]["status"], "new");
    v["clips"][0]["status"] = "approved".into();
    v["clips"][0]["edits"]["trim"] = serde_json::json!([10, 130]);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();

    let out = tmp.path().join("export");
    let (ok, stdout, err) = meshmimic(&["export", ps, "--out", out.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let s = json(&stdout);
    assert_eq!(s["exported"].as_array().unwrap().len(), 1, "{s}");
    assert_eq!(s["skipped"], serde_json::json!(["walk1"]), "{s}");
    let mut folders: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    folders.sort();
    assert_eq!(folders, ["jb1"]);
    let a = out.join("jb1");
    let report = json(&std::fs::read_to_string(a.join("report.json")).unwrap());
    assert_eq!(report["frames"], 120, "the trim");
    assert_eq!(
        std::fs::read_to_string(a.join("motion.csv"))
            .unwrap()
            .lines()
            .count(),
        120
    );

    let b = tmp.path().join("run");
    #[allow(unused_mut, reason = "without the rerun feature")]
    let mut args = vec![
        "run",
        jb1.to_str().unwrap(),
        "--project",
        ps,
        "--out",
        b.to_str().unwrap(),
    ];
    // No viewer listens there: a warning, and the same files.
    #[cfg(feature = "rerun")]
    args.extend(["--rerun", "rerun+http://127.0.0.1:9/proxy"]);
    let (ok, _, err) = meshmimic(&args);
    assert!(ok, "{err}");
    #[cfg(feature = "rerun")]
    assert!(err.contains("warning: --rerun"), "{err}");
    for f in meshmimic_app::export::RECORDING_FILES {
        assert!(a.join(f).is_file() && b.join(f).is_file(), "{f} missing");
    }
    for f in meshmimic_app::export::EXPORT_FILES
        .iter()
        .filter(|f| **f != "report.json")
    {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs between export and run --project"
        );
    }
    // report.json differs only in its timings (and recording.rrd's size: rerun's
    // time-based row ids compress differently from run to run).
    let mut ra = report;
    let mut rb = json(&std::fs::read_to_string(b.join("report.json")).unwrap());
    for r in [&mut ra, &mut rb] {
        r["timings_ms"] = serde_json::Value::Null;
        #[cfg(feature = "rerun")]
        {
            assert!(r["recordings"]["rrd"]["bytes"].as_u64().unwrap() > 0);
            r["recordings"]["rrd"]["bytes"] = serde_json::Value::Null;
        }
    }
    assert_eq!(ra, rb);
    // The Foxglove recording is bit-identical too (only recording.rrd carries row ids).
    assert!(
        std::fs::read(a.join("recording.mcap")).unwrap()
            == std::fs::read(b.join("recording.mcap")).unwrap(),
        "recording.mcap differs between export and run --project"
    );

    // --project with --settings is refused; a clip not in the project is named.
    let (ok, _, err) = meshmimic(&[
        "run",
        jb1.to_str().unwrap(),
        "--project",
        ps,
        "--settings",
        "x.toml",
        "--out",
        b.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.trim().lines().count() == 1 && err.contains("--project"),
        "{err}"
    );
    let other = tmp.path().join("clips/cb1");
    synth_no_frames("cb1", &other, "48x36");
    let (ok, _, err) = meshmimic(&[
        "run",
        other.to_str().unwrap(),
        "--project",
        ps,
        "--out",
        b.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("no clip") && err.contains("cb1"),
        "{err}"
    );
    // A bad project fails with a one-line reason naming the key.
    v["clips"][1]["status"] = "aproved".into();
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let (ok, _, err) = meshmimic(&["export", ps, "--out", out.to_str().unwrap()]);
    assert!(!ok, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("clips[1].status"), "{err}");
}

#[test]
fn demo_project_lists_the_eight_scenes_and_is_written_once() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demo");
    let args = [
        "project",
        "demo",
        "--dir",
        dir.to_str().unwrap(),
        "--depth-size",
        "32x24",
        "--image-size",
        "32x24",
        "--no-frames",
    ];
    let (ok, stdout, err) = meshmimic(&args);
    assert!(ok, "{err}");
    let path = std::path::PathBuf::from(stdout.trim());
    assert_eq!(path, dir.join("demo.mmproj.json"));
    let v = json(&std::fs::read_to_string(&path).unwrap());
    let names: Vec<&str> = v["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            assert_eq!(c["status"], "new");
            c["name"].as_str().unwrap()
        })
        .collect();
    assert_eq!(
        names,
        ["walk1", "jb1", "jb2", "cb1", "cb2", "sv1", "sv2", "jcd1"]
    );
    for n in &names {
        assert!(dir.join(n).join("clip.toml").is_file(), "{n}");
    }
    // A second call keeps what is there (the user's review included).
    let before = std::fs::read(&path).unwrap();
    let scene_before = std::fs::metadata(dir.join("jb1/scene.npz"))
        .unwrap()
        .modified()
        .unwrap();
    let (ok, stdout2, err) = meshmimic(&args);
    assert!(ok, "{err}");
    assert_eq!(stdout2, stdout);
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(
        std::fs::metadata(dir.join("jb1/scene.npz"))
            .unwrap()
            .modified()
            .unwrap(),
        scene_before
    );
}

/// `run --rerun URL` streams the run to a viewer on loopback: a headless receiver
/// (`rerun --bind 127.0.0.1 --port P --save FILE`, the CLI in rerun-sdk; no viewer window,
/// loopback only) gets every solver iteration and every frame, and `check_rrd.py --live`
/// checks what it saved against the export's report.json. Runs when
/// `MESHMIMIC_RERUN_PY=1` (`.ci/run` installs rerun-sdk).
#[cfg(feature = "rerun")]
#[test]
fn run_streams_the_live_run_to_a_rerun_viewer_on_loopback() {
    if std::env::var_os("MESHMIMIC_RERUN_PY").is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("jb1");
    synth_no_frames("jb1", &clip, "48x36");
    // A free loopback port (released again for the receiver to take).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let saved = tmp.path().join("live.rrd");
    let xdg = tmp.path().join("xdg");
    let rerun = |args: &[&str]| {
        let mut c = Command::new("rerun");
        c.args(args)
            .env("XDG_CONFIG_HOME", &xdg)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        c
    };
    assert!(rerun(&["analytics", "disable"]).status().unwrap().success());
    let port_s = port.to_string();
    let mut server = rerun(&[
        "--bind",
        "127.0.0.1",
        "--port",
        &port_s,
        "--save",
        saved.to_str().unwrap(),
    ])
    .spawn()
    .unwrap();
    let t0 = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the rerun receiver did not listen on 127.0.0.1:{port}"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let out = tmp.path().join("export");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let (ok, _, err) = meshmimic(&[
        "run",
        clip.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--rerun",
        &url,
    ]);
    // Stop the receiver with SIGINT (it closes its file), SIGKILL if it lingers.
    let _ = Command::new("kill")
        .args(["-INT", &server.id().to_string()])
        .status();
    let t1 = std::time::Instant::now();
    while server.try_wait().unwrap().is_none() && t1.elapsed().as_secs() < 10 {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let _ = server.kill();
    let _ = server.wait();
    assert!(ok, "{err}");
    assert!(
        err.contains(&format!("rerun: streaming jb1 to {url}")),
        "{err}"
    );
    assert!(!err.contains("warning"), "{err}");
    let report = out.join("report.json");
    let summary = check_rrd_py(&saved, &["--report", report.to_str().unwrap(), "--live"]);
    assert!(
        summary["iterations"]["consistency"].as_u64().unwrap() > 0,
        "{summary}"
    );
}

/// `web/viser_preview.py` builds its scene from a real export folder on loopback and stops
/// (its own test: hand-worked FK, the export's counts, FK equal to motion.npz's, HTTP 200,
/// a missing scene.xml named). Runs when `MESHMIMIC_VISER_PY=1` (`.ci/run` installs viser).
#[test]
fn viser_preview_builds_its_scene_from_an_export_folder() {
    if std::env::var_os("MESHMIMIC_VISER_PY").is_none() {
        eprintln!("skipped: set MESHMIMIC_VISER_PY=1 (needs viser, trimesh, numpy)");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/test_viser_preview.py");
    let o = Command::new("python3")
        .arg(&script)
        .env("MESHMIMIC_BIN", env!("CARGO_BIN_EXE_meshmimic"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "test_viser_preview.py failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `kill -9` at random moments of `meshmimic run`: the export folder is then absent, the
/// previous complete export or the new complete one (every file there, the same bytes as
/// an undisturbed run), and an interrupted export is left only as `OUT.incomplete`; the
/// next run removes the leftovers and completes. 12 trials here;
/// MESHMIMIC_EXPORT_KILL_TRIALS=100 for the long run.
#[cfg(unix)]
#[test]
fn killed_exports_leave_complete_folders_or_marked_incomplete_ones() {
    use rand::{Rng, SeedableRng};
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("walk1");
    synth_no_frames("walk1", &clip, "48x36");
    let out = tmp.path().join("out");
    let incomplete = tmp.path().join("out.incomplete");
    let old = tmp.path().join("out.old");
    let run_args = [
        "run",
        clip.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let t0 = std::time::Instant::now();
    let (ok, _, err) = meshmimic(&run_args);
    assert!(ok, "{err}");
    let full = t0.elapsed();
    let files: Vec<&str> = meshmimic_app::export::EXPORT_FILES
        .iter()
        .chain(meshmimic_app::export::RECORDING_FILES)
        .copied()
        .collect();
    let reference: Vec<(&str, Vec<u8>)> = files
        .iter()
        .filter(|f| !["report.json", "recording.rrd"].contains(f))
        .map(|f| (*f, std::fs::read(out.join(f)).unwrap()))
        .collect();
    let complete = |dir: &Path| {
        for f in &files {
            assert!(dir.join(f).is_file(), "{} lacks {f}", dir.display());
        }
        json(&std::fs::read_to_string(dir.join("report.json")).unwrap());
        for (f, bytes) in &reference {
            assert!(
                std::fs::read(dir.join(f)).unwrap() == *bytes,
                "{f} in {} differs from an undisturbed run",
                dir.display()
            );
        }
    };
    complete(&out);
    let trials: usize = std::env::var("MESHMIMIC_EXPORT_KILL_TRIALS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut absent, mut whole, mut marked) = (0, 0, 0);
    for trial in 0..trials {
        if trial % 3 == 1 && out.exists() {
            std::fs::remove_dir_all(&out).unwrap();
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_meshmimic"))
            .args(run_args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let wait = full.mul_f64(rng.random_range(0.05..1.1));
        std::thread::sleep(wait);
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        if out.exists() {
            complete(&out);
            whole += 1;
        } else {
            absent += 1;
        }
        if incomplete.exists() || old.exists() {
            marked += 1;
        }
    }
    eprintln!(
        "{trials} kills during run ({full:?} undisturbed): export folder complete {whole}, absent {absent}; an interrupted export marked .incomplete {marked}"
    );
    let (ok, _, err) = meshmimic(&run_args);
    assert!(ok, "{err}");
    complete(&out);
    assert!(!incomplete.exists() && !old.exists());
    // A folder of the user's is never replaced.
    let mine = tmp.path().join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "mine").unwrap();
    let (ok, _, err) = meshmimic(&[
        "run",
        clip.to_str().unwrap(),
        "--out",
        mine.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("notes.txt"), "{err}");
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "mine"
    );
}

/// A 10 000-frame clip (walk1 at 48×36 played forward and back, no jump at any seam) runs
/// end to end; its peak memory (VmHWM, polled) and wall time are printed and the memory
/// must stay within 4 GB. `cargo test --release -p meshmimic --test e2e long_clip --
/// --ignored --nocapture`; MESHMIMIC_LONG_FRAMES overrides the 10 000.
#[cfg(target_os = "linux")]
#[test]
#[ignore]
fn long_clip_runs_within_4_gb() {
    let tmp = tempfile::tempdir().unwrap();
    let short = tmp.path().join("walk1");
    synth_no_frames("walk1", &short, "48x36");
    let total: usize = std::env::var("MESHMIMIC_LONG_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let clip = meshmimic_core::bundle::read_bundle(&short).unwrap();
    let order = meshmimic_core::bundle::ping_pong_order(clip.meta.frames, total);
    let long = clip.reordered(&order);
    // MESHMIMIC_LONG_DIR keeps the long bundle there (for a profiler).
    let dir = std::env::var_os("MESHMIMIC_LONG_DIR")
        .map_or_else(|| tmp.path().join("long"), std::path::PathBuf::from);
    meshmimic_core::bundle::write_bundle(&dir, &long, None).unwrap();
    drop((clip, long));
    let out = tmp.path().join("out");
    let t0 = std::time::Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_meshmimic"))
        .args(["run", dir.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0u64;
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if let Ok(text) = std::fs::read_to_string(&status)
            && let Some(kb) = text
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        {
            peak_kb = peak_kb.max(kb);
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().unwrap(), &mut stdout).unwrap();
    eprintln!(
        "{total} frames: run {:.1} s, peak memory {:.2} GB; {}",
        t0.elapsed().as_secs_f64(),
        peak_kb as f64 / 1e6,
        stdout.trim()
    );
    assert!(code.success());
    assert_eq!(
        std::fs::read_to_string(out.join("motion.csv"))
            .unwrap()
            .lines()
            .count(),
        total
    );
    assert!(peak_kb < 4_000_000, "peak {peak_kb} kB");
}

/// A batch: three clips, one of them broken, two at a time. The good ones export (the
/// same bytes as one at a time), the broken one is named with its reason, the exit code
/// says the batch failed; a re-run with --skip-existing leaves the finished ones alone.
#[test]
fn batch_run_goes_on_past_a_failing_clip_and_skips_finished_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("walk_a");
    let b = tmp.path().join("jump_b");
    synth_no_frames("walk1", &a, "96x72");
    synth_no_frames("jb1", &b, "96x72");
    let broken = tmp.path().join("broken_c");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("clip.toml"), "format = \"meshmimic-clip/1\"\n").unwrap();
    let out = tmp.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let args = |extra: &[&str]| {
        let mut v = vec![
            "run".to_string(),
            s(&a),
            s(&broken),
            s(&b),
            "--out".into(),
            s(&out),
        ];
        v.extend(extra.iter().map(|x| x.to_string()));
        v
    };
    let run = |v: Vec<String>| {
        let refs: Vec<&str> = v.iter().map(String::as_str).collect();
        meshmimic(&refs)
    };
    let (ok, stdout, err) = run(args(&["--jobs", "2", "--json"]));
    assert!(!ok, "a batch with a failing clip exits non-zero");
    assert!(
        err.contains("1 of 3 clips failed") && err.contains("broken_c"),
        "{err}"
    );
    let summary = json(&stdout);
    let clips = summary["clips"].as_array().unwrap();
    let status: Vec<&str> = clips
        .iter()
        .map(|c| c["status"].as_str().unwrap())
        .collect();
    assert_eq!(status, ["exported", "failed", "exported"], "{summary}");
    assert!(
        clips[1]["error"].as_str().unwrap().contains("clip.toml"),
        "{summary}"
    );
    for name in ["walk_a", "jump_b"] {
        assert!(out.join(name).join("motion.csv").is_file(), "{name}");
    }
    assert!(!out.join("broken_c").exists());
    // One at a time gives the same bytes.
    let single = tmp.path().join("single");
    let (ok, _, err) = meshmimic(&["run", &s(&b), "--out", &s(&single)]);
    assert!(ok, "{err}");
    for f in [
        "motion.csv",
        "motion.npz",
        "human.npz",
        "terrain.obj",
        "scene.xml",
    ] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(out.join("jump_b").join(f)).unwrap(),
            "{f} differs between the batch and a single run"
        );
    }
    // Again with --skip-existing: the finished ones are left alone.
    let before = std::fs::metadata(out.join("walk_a/report.json"))
        .unwrap()
        .modified()
        .unwrap();
    let (ok, stdout, _) = run(args(&["--jobs", "2", "--json", "--skip-existing"]));
    assert!(!ok);
    let summary = json(&stdout);
    let status: Vec<&str> = summary["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["status"].as_str().unwrap())
        .collect();
    assert_eq!(status, ["skipped", "failed", "skipped"], "{summary}");
    let after = std::fs::metadata(out.join("walk_a/report.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after, "a finished export is not rewritten");
}

/// The cluster recipe (`tools/batch_cluster.py`): one `meshmimic run` per clip, idempotent,
/// gathered into one table — run here task by task as a Slurm array would, and on Ray's
/// local cluster when `ray` is installed (skipped otherwise).
#[test]
fn cluster_recipe_runs_one_task_per_clip_and_gathers_a_summary() {
    let python = |args: &[&str]| {
        Command::new("python3")
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/batch_cluster.py"))
            .args(args)
            .env("MESHMIMIC_BIN", env!("CARGO_BIN_EXE_meshmimic"))
            .output()
    };
    if Command::new("python3").arg("--version").output().is_err() {
        println!("skipped: no python3");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("walk_a");
    synth_no_frames("walk1", &a, "96x72");
    let broken = tmp.path().join("broken_b");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("clip.toml"), "format = \"meshmimic-clip/1\"\n").unwrap();
    let out = tmp.path().join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();

    // The Slurm script: an array of two tasks over the listed clips.
    let o = python(&["slurm", &s(&a), &s(&broken), "--out", &s(&out)]).unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(script.contains("#SBATCH --array=0-1"), "{script}");
    assert!(
        script.contains("--index \"$SLURM_ARRAY_TASK_ID\""),
        "{script}"
    );
    // Each array task as Slurm would start it.
    let list = out.join("clips.txt");
    for (i, ok) in [(0, true), (1, false)] {
        let o = python(&[
            "task",
            "--meshmimic",
            env!("CARGO_BIN_EXE_meshmimic"),
            "--list",
            &s(&list),
            "--out",
            &s(&out),
            "--index",
            &i.to_string(),
        ])
        .unwrap();
        assert_eq!(
            o.status.success(),
            ok,
            "task {i}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    assert!(out.join("walk_a/motion.csv").is_file());
    assert!(out.join("broken_b.error").is_file());
    // Gather: one table, the failure with its reason; non-zero exit because one failed.
    let o = python(&["gather", &s(&out)]).unwrap();
    assert!(!o.status.success());
    let table = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(table.contains("| walk_a | exported |"), "{table}");
    assert!(
        table.contains("| broken_b | failed |") && table.contains("clip.toml"),
        "{table}"
    );
    // Submitting again redoes nothing that is finished.
    let before = std::fs::metadata(out.join("walk_a/report.json"))
        .unwrap()
        .modified()
        .unwrap();
    let o = python(&["local", &s(&a), "--out", &s(&out)]).unwrap();
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("\"skipped\""),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let after = std::fs::metadata(out.join("walk_a/report.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);

    // Ray's local cluster, when ray is installed.
    let has_ray = Command::new("python3")
        .args(["-c", "import ray"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_ray {
        println!("skipped the Ray part: `ray` is not installed");
        return;
    }
    let ray_out = tmp.path().join("ray_out");
    let o = python(&[
        "ray",
        &s(&a),
        &s(&broken),
        "--out",
        &s(&ray_out),
        "--cpus-per-clip",
        "1",
    ])
    .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success(), "one clip failed: {stdout}");
    assert!(
        stdout.contains("1 exported, 1 failed"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        std::fs::read(ray_out.join("walk_a/motion.csv")).unwrap(),
        std::fs::read(out.join("walk_a/motion.csv")).unwrap(),
        "Ray's task writes what the local task wrote"
    );
}

/// A second humanoid end to end: `run --robot` with the Booster T1's own MJCF (23 DoF,
/// mesh collision geometry, no profile given: one is proposed from its names and
/// geometry). The export is the T1's: 7 + 23 columns, its joint names, its scene.xml, which
/// MuJoCo loads and replays within the export checks' bounds.
#[test]
fn a_second_robot_runs_end_to_end_from_its_own_mjcf() {
    let Some(reference) = meshmimic_app::bench::reference_dir() else {
        eprintln!("skipped: no ../shared/reference (the Booster T1 model)");
        return;
    };
    let model = reference.join("robots/booster_t1/t1_23dof.xml");
    if !model.is_file() {
        eprintln!("skipped: no {}", model.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("walk1");
    synth_no_frames("walk1", &clip, "96x72");
    let out = tmp.path().join("t1");
    let (ok, stdout, err) = meshmimic(&[
        "run",
        clip.to_str().unwrap(),
        "--robot",
        model.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("α ="), "{stdout}");
    assert!(
        err.contains("proposed from its names and geometry"),
        "{err}"
    );
    let report = meshmimic_core::run::Report::read(&out.join("report.json")).unwrap();
    assert_eq!(
        report.robot.joint_names.len(),
        23,
        "{:?}",
        report.robot.joint_names
    );
    assert!(report.robot.model_source.ends_with("t1_23dof.xml"));
    assert!(report.robot.profile_source.starts_with("proposed"));
    assert_eq!(report.quality.robot.joint_limit_violations, 0);
    let csv = std::fs::read_to_string(out.join("motion.csv")).unwrap();
    let first = csv.lines().next().unwrap();
    assert_eq!(first.split(',').count(), 7 + 23, "{first}");
    assert_eq!(csv.lines().count(), report.frames);
    // The robot stands on the terrain and its feet follow the person's.
    let r = &report.quality.robot;
    assert!(
        r.common.penetration_max_m <= 0.01,
        "{}",
        r.common.penetration_max_m
    );
    let tr = r.tracking.as_ref().unwrap();
    assert!(
        tr.feet_stance_horizontal_mean_m.iter().all(|m| *m < 0.15),
        "{:?}",
        tr.feet_stance_horizontal_mean_m
    );
    if std::env::var_os("MESHMIMIC_MUJOCO").is_some() {
        let summary = check_export(&out);
        assert_eq!(summary["joints"].as_u64(), Some(23), "{summary}");
        assert!(
            summary["max_body_pos_err_m"].as_f64().unwrap() <= 1e-5,
            "{summary}"
        );
    }
    // The proposal, written for editing, is what `run` used.
    let written = tmp.path().join("t1.retarget.toml");
    let (ok, _, err) = meshmimic(&[
        "robot",
        "profile",
        model.to_str().unwrap(),
        "--out",
        written.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&written).unwrap();
    assert!(
        text.contains("[[keypoints]]") && text.contains("[feet.left]"),
        "{text}"
    );
    let (ok, _, err) = meshmimic(&[
        "robot",
        "profile",
        model.to_str().unwrap(),
        "--out",
        written.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("--force"), "{err}");
}
