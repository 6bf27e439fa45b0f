//! The layering ARCHITECTURE.md states, checked on the source: the run is one path,
//! bundle → scene → recon → retarget → export, sequenced by `run`; a module imports only
//! the modules its row allows (the ones below it), and nothing but tests imports `synth`
//! (test data) into a stage.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Each top-level module of `meshmimic-core` and the modules its non-test code may import
/// (`crate::X`). Foundations first, then the stages in pipeline order, then what sits on
/// the run; readers of outside data and the synthetic-data generator last.
const ALLOWED: &[(&str, &[&str])] = &[
    ("npz", &[]),
    ("skeleton", &[]),
    ("stats", &[]),
    ("geometry", &[]),
    ("mesh", &[]),
    ("robot", &["mesh", "geometry"]),
    ("tsdf", &["geometry", "mesh"]),
    ("bundle", &["npz", "skeleton"]),
    ("metrics", &["geometry", "skeleton"]),
    ("quality", &["geometry", "skeleton"]),
    // The stages, each over the ones before it.
    (
        "scene",
        &[
            "bundle", "geometry", "mesh", "npz", "skeleton", "stats", "tsdf",
        ],
    ),
    (
        "recon",
        &[
            "bundle", "geometry", "mesh", "npz", "quality", "scene", "skeleton", "stats", "tsdf",
        ],
    ),
    (
        "retarget",
        &[
            "geometry", "mesh", "quality", "recon", "robot", "scene", "skeleton", "stats",
        ],
    ),
    // Writers of the export folder's files.
    (
        "export",
        &[
            "geometry", "mesh", "npz", "recon", "retarget", "robot", "scene", "skeleton",
        ],
    ),
    (
        "eval",
        &[
            "bundle", "geometry", "mesh", "metrics", "npz", "quality", "skeleton",
        ],
    ),
    // The run sequences the stages; the project file holds its inputs.
    (
        "run",
        &[
            "bundle", "geometry", "metrics", "quality", "recon", "retarget", "robot", "scene",
            "skeleton", "stats", "tsdf",
        ],
    ),
    ("project", &["recon", "retarget", "run", "scene"]),
    // Readers of outside data into a clip bundle or joint tracks.
    ("mocap", &["geometry", "npz", "robot", "skeleton"]),
    ("import", &["bundle", "geometry", "mesh", "npz", "skeleton"]),
    // Synthetic clips with ground truth: may use anything below the run.
    (
        "synth",
        &[
            "bundle", "eval", "geometry", "mesh", "mocap", "quality", "recon", "retarget", "robot",
            "scene", "skeleton", "stats", "tsdf",
        ],
    ),
];

/// The `crate::X` modules a file's non-test code names (everything before a
/// `#[cfg(test)]` line; `tests.rs` files are all test code).
fn imports(path: &Path) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    if path.file_name().is_some_and(|n| n == "tests.rs") {
        return out;
    }
    let text = std::fs::read_to_string(path).unwrap();
    for line in text.lines() {
        if line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let name: String = rest[i + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.insert(name);
            }
            rest = &rest[i + 7..];
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn every_module_imports_only_what_its_layer_allows() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut seen = BTreeSet::new();
    let mut wrong = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" {
            continue;
        }
        seen.insert(top.clone());
        let Some(ok) = allowed.get(top.as_str()) else {
            wrong.push(format!(
                "{}: module `{top}` has no row in ALLOWED",
                rel.display()
            ));
            continue;
        };
        for m in imports(f) {
            if m != top && !ok.contains(&m.as_str()) {
                wrong.push(format!("{}: `{top}` imports `crate::{m}`", rel.display()));
            }
        }
    }
    assert!(wrong.is_empty(), "layering broken:\n{}", wrong.join("\n"));
    // Every row names a module that exists (the table does not rot).
    for (m, _) in ALLOWED {
        assert!(
            seen.contains(*m),
            "ALLOWED names `{m}`, which core/src lacks"
        );
    }
}

#[test]
fn the_scanner_sees_imports_and_skips_test_code() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.rs");
    std::fs::write(
        &p,
        "use crate::scene::stage::SceneStage;\nfn f() { crate::tsdf::Tsdf::new(); } // crate::synth\n#[cfg(test)]\nmod tests { use crate::synth; }\n",
    )
    .unwrap();
    let got: Vec<String> = imports(&p).into_iter().collect();
    assert_eq!(got, ["scene", "tsdf"]);
}
