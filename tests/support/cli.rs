//! Shared by the end-to-end tests: the `meshmimic` binary of this build, run to completion.

#![allow(dead_code, reason = "each test uses part of it")]

/// Runs `meshmimic ARGS`: (success, stdout, stderr).
pub fn meshmimic(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_meshmimic"))
        .args(args)
        .output()
        .expect("run meshmimic");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Parses a command's JSON output; the message shows it when it is not JSON.
pub fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("not JSON ({e}): {s}"))
}

/// `meshmimic synth --scene SCENE --out DIR --seed SEED --depth-size D --image-size I`
/// (with frame images, or `--no-frames`): its `--json` summary.
pub fn synth_scene(
    scene: &str,
    dir: &std::path::Path,
    seed: u64,
    depth_size: &str,
    image_size: &str,
    frames: bool,
) -> serde_json::Value {
    let seed = seed.to_string();
    let mut args = vec![
        "synth",
        "--scene",
        scene,
        "--out",
        dir.to_str().expect("a UTF-8 path"),
        "--seed",
        &seed,
        "--depth-size",
        depth_size,
        "--image-size",
        image_size,
        "--json",
    ];
    if !frames {
        args.push("--no-frames");
    }
    let (ok, out, err) = meshmimic(&args);
    assert!(ok, "synth {scene} failed: {err}");
    json(&out)
}
