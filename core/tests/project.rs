//! The project file: exact round trip, defaults for missing fields, version check,
//! unknown keys refused, atomic save with backup generations, autosave recovery, specific
//! errors, and savers killed with SIGKILL at random moments.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::project::{
    BACKUP_GENERATIONS, ClipStatus, LoadedFrom, Project, ProjectClip, ProjectError, autosave_path,
    backup_generation_path, backup_path,
};
use meshmimic_core::recon::contacts::ContactPart;
use meshmimic_core::run::{ReconEdits, RunSettings, TsdfSource};
use meshmimic_core::scene::primitives::{PrimitiveEdit, PrimitiveId};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

fn sample() -> Project {
    let mut edits = ReconEdits {
        trim: Some([3, 117]),
        terrain: vec![
            PrimitiveEdit::Translate {
                id: PrimitiveId(4),
                offset: nalgebra::Vector3::new(0.1, -0.0123456789012345, 1.0 / 3.0),
            },
            PrimitiveEdit::Batch(vec![PrimitiveEdit::Delete { id: PrimitiveId(7) }]),
        ],
        ..Default::default()
    };
    edits.parts.push(ContactPart::RightHand, 10..20, true);
    let mut settings = RunSettings {
        tsdf_source: TsdfSource::Points,
        ..Default::default()
    };
    settings.recon.max_iterations = 17.0;
    settings.recon.lambda_align = 0.1 + 0.2;
    let mut a = ProjectClip::new("jb1", "clips/jb1");
    a.status = ClipStatus::Approved;
    a.notes = "box edge fixed; \"quoted\" ✓".into();
    a.edits = edits;
    a.settings = settings;
    let b = ProjectClip::new("cb1", PathBuf::from("/data/cb1"));
    Project {
        version: 1,
        clips: vec![a, b],
        robot: None,
    }
}

#[test]
fn round_trip_is_exact() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    let p = sample();
    p.save(&path).unwrap();
    let q = Project::load(&path).unwrap();
    assert_eq!(p, q);
    // And saving the loaded one gives the same bytes.
    let path2 = tmp.path().join("q.mmproj.json");
    q.save(&path2).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&path2).unwrap()
    );
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"status\": \"approved\""), "{text}");
    assert!(text.contains("\"trim\""), "{text}");
}

#[test]
fn missing_fields_take_defaults() {
    let p = Project::from_json(
        r#"{ "clips": [ { "name": "walk1", "source": "walk1", "edits": { "band": { "frames": [] } } }, {} ] }"#,
        Path::new("old.mmproj.json"),
    )
    .unwrap();
    assert_eq!(p.version, 1);
    assert_eq!(p.clips.len(), 2);
    let c = &p.clips[0];
    assert_eq!(c.status, ClipStatus::New);
    assert_eq!(c.notes, "");
    assert_eq!(c.edits, ReconEdits::default());
    assert_eq!(c.settings, RunSettings::default());
    assert_eq!(p.clips[1], ProjectClip::default());
    // An old edits file (band and parts only) still loads as ReconEdits.
    let e: ReconEdits =
        serde_json::from_str(r#"{"band":{"frames":[]},"parts":{"entries":[]}}"#).unwrap();
    assert_eq!(e.trim, None);
    assert!(e.terrain.is_empty());
}

#[test]
fn unknown_version_and_bad_values_are_specific_errors() {
    let f = Path::new("x.mmproj.json");
    let e = Project::from_json(r#"{"version": 2, "clips": []}"#, f).unwrap_err();
    assert!(matches!(e, ProjectError::Version { found: 2, .. }), "{e}");
    let m = e.to_string();
    assert!(
        m.contains("x.mmproj.json") && m.contains("version 2") && m.contains("version 1"),
        "{m}"
    );

    let e = Project::from_json(
        "{\n  \"version\": 1,\n  \"clips\": [\n    {\"name\": \"a\"},\n    {\"name\": \"b\", \"status\": \"aproved\"}\n  ]\n}",
        f,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("clips[1].status")
            && e.contains("aproved")
            && e.contains("in_review")
            && e.contains("line 5"),
        "{e}"
    );
    let e = Project::from_json(r#"{"clips": [{"edits": {"trim": [1, "x"]}}]}"#, f)
        .unwrap_err()
        .to_string();
    assert!(e.contains("clips[0].edits"), "{e}");
    let e = Project::from_json(
        r#"{"clips": [{"settings": {"recon": {"no_such_weight": 1}}}]}"#,
        f,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("clips[0].settings.recon") && e.contains("no_such_weight"),
        "{e}"
    );
    let e = Project::from_json("{\"clips\": [", f).unwrap_err();
    assert!(matches!(e, ProjectError::Syntax { line: 1, .. }), "{e}");
    let e = Project::load(Path::new("/no/such/dir/p.mmproj.json"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/no/such/dir/p.mmproj.json") && e.contains("read"),
        "{e}"
    );
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn save_keeps_a_backup_and_leaves_no_temporary_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    let mut p = sample();
    p.save(&path).unwrap();
    assert_eq!(names(tmp.path()), ["p.mmproj.json"]);
    let first = std::fs::read(&path).unwrap();
    p.clips[1].approve().unwrap();
    p.save(&path).unwrap();
    assert_eq!(names(tmp.path()), ["p.mmproj.json", "p.mmproj.json.bak"]);
    assert_eq!(std::fs::read(backup_path(&path)).unwrap(), first);
    assert_eq!(Project::load(&path).unwrap(), p);
    // An autosave is removed by the next save.
    p.autosave(&path).unwrap();
    assert!(autosave_path(&path).exists());
    p.save(&path).unwrap();
    assert_eq!(names(tmp.path()), ["p.mmproj.json", "p.mmproj.json.bak"]);
}

#[test]
fn recover_picks_the_newer_autosave() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    let saved = sample();
    saved.save(&path).unwrap();
    let r = Project::recover(&path).unwrap();
    assert_eq!((r.from, &r.project), (LoadedFrom::Project, &saved));

    let mut edited = saved.clone();
    edited.clips[0].notes = "autosaved".into();
    let auto = edited.autosave(&path).unwrap();
    let now = SystemTime::now();
    let set = |p: &Path, t: SystemTime| {
        std::fs::File::options()
            .write(true)
            .open(p)
            .unwrap()
            .set_modified(t)
            .unwrap();
    };
    set(&path, now - Duration::from_secs(60));
    set(&auto, now);
    let r = Project::recover(&path).unwrap();
    assert_eq!(r.from, LoadedFrom::Autosave);
    assert_eq!(r.path, auto);
    assert_eq!(r.project, edited);
    // An older autosave is ignored.
    set(&auto, now - Duration::from_secs(120));
    let r = Project::recover(&path).unwrap();
    assert_eq!((r.from, &r.project), (LoadedFrom::Project, &saved));
    // A newer but broken autosave falls back with a warning.
    std::fs::write(&auto, "{ broken").unwrap();
    set(&auto, now);
    let r = Project::recover(&path).unwrap();
    assert_eq!(r.from, LoadedFrom::Project);
    assert!(r.warning.unwrap().contains("autosave"));
}

#[test]
fn clips_are_found_by_source_then_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    std::fs::create_dir_all(tmp.path().join("clips/jb1")).unwrap();
    let mut p = Project::new();
    p.add_clip(&path, "first", &tmp.path().join("clips/jb1"));
    p.add_clip(&path, "cb1", &tmp.path().join("elsewhere/cb1"));
    assert_eq!(p.clips[0].source, PathBuf::from("clips/jb1"));
    assert_eq!(
        p.find_clip(&path, &tmp.path().join("clips/./jb1"), "jb1")
            .unwrap(),
        0
    );
    assert_eq!(
        p.find_clip(&path, Path::new("/nowhere/cb1"), "cb1")
            .unwrap(),
        1
    );
    let e = p
        .find_clip(&path, Path::new("/nowhere/x"), "x")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no clip") && e.contains("first") && e.contains("cb1"),
        "{e}"
    );
}

#[test]
fn the_readme_example_loads() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md"))
            .unwrap();
    let section = &readme[readme.find("## Projects").unwrap()..];
    let start = section.find("```json\n").unwrap() + 8;
    let end = start + section[start..].find("```").unwrap();
    let p = Project::from_json(&section[start..end], Path::new("README.md")).unwrap();
    assert_eq!(p.clips[0].status, ClipStatus::Approved);
    assert_eq!(p.clips[0].edits.trim, Some([10, 200]));
    assert_eq!(p.clips[0].edits.terrain.len(), 1);
    assert_eq!(p.clips[0].settings.recon.lambda_smooth, 0.001);
}

#[test]
fn unknown_keys_are_refused_with_their_path() {
    let f = Path::new("x.mmproj.json");
    // The POST that once replaced a project with an empty one.
    let e = Project::from_json(r#"{"garbage": true}"#, f).unwrap_err();
    let m = e.to_string();
    assert!(
        matches!(&e, ProjectError::Value { key, .. } if key == "garbage"),
        "{m}"
    );
    assert!(
        m.contains("x.mmproj.json") && m.contains("unknown key"),
        "{m}"
    );
    let e = Project::from_json(
        "{\"version\": 1, \"clips\": [{\"name\": \"a\"}, {\"name\": \"b\",\n \"notez\": \"typo\"}]}",
        f,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("clips[1].notez") && e.contains("line 2"), "{e}");
    let e = Project::from_json(
        r#"{"version": 1, "clips": [{"edits": {"trim": [1, 5], "trimm": 3}}], "x": 1}"#,
        f,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("clips[0].edits.trimm") && e.contains("2 unknown keys") && e.contains("x"),
        "{e}"
    );
    // The strict reading (a POSTed project) also needs version and clips.
    for (text, key) in [
        (r#"{"clips": []}"#, "version"),
        (r#"{"version": 1}"#, "clips"),
    ] {
        let e = Project::from_json_strict(text, f).unwrap_err();
        assert!(
            matches!(&e, ProjectError::Value { key: k, .. } if k == key),
            "{text}: {e}"
        );
        // A file on disk without them still loads (older builds' files).
        assert!(Project::from_json(text, f).is_ok());
    }
    let text = sample().to_json(f).unwrap();
    assert_eq!(Project::from_json_strict(&text, f).unwrap(), sample());
}

#[test]
fn saves_keep_backup_generations() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    let mut p = sample();
    let mut states = Vec::new();
    for k in 0..6 {
        p.clips[0].notes = format!("state {k}");
        p.save(&path).unwrap();
        states.push(p.clone());
        // Saving the same content again keeps the history (an autosave-like loop).
        p.save(&path).unwrap();
    }
    assert_eq!(Project::load(&path).unwrap(), states[5]);
    for g in 0..BACKUP_GENERATIONS {
        let back = Project::load(&backup_generation_path(&path, g)).unwrap();
        assert_eq!(back, states[4 - g], "generation {g}");
    }
    assert!(!backup_generation_path(&path, BACKUP_GENERATIONS).exists());
    assert_eq!(
        names(tmp.path()),
        [
            "p.mmproj.json",
            "p.mmproj.json.bak",
            "p.mmproj.json.bak.1",
            "p.mmproj.json.bak.2"
        ]
    );
}

#[test]
fn a_save_removes_temporaries_left_by_killed_savers() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    sample().save(&path).unwrap();
    let old = SystemTime::now() - Duration::from_secs(600);
    let mut made = Vec::new();
    for name in [
        "p.mmproj.json.tmp123",
        "p.mmproj.json.bak.tmp45",
        "p.mmproj.json.autosave.tmp6",
        "p.mmproj.json.tmp77",
        "p.mmproj.json.tmpx",
        "q.mmproj.json.tmp9",
    ] {
        let f = tmp.path().join(name);
        std::fs::write(&f, "{").unwrap();
        made.push(f);
    }
    // All but the fourth are old (a saver killed long ago); the fourth may be another
    // process writing right now.
    for (i, f) in made.iter().enumerate() {
        if i != 3 {
            std::fs::File::options()
                .write(true)
                .open(f)
                .unwrap()
                .set_modified(old)
                .unwrap();
        }
    }
    sample().save(&path).unwrap();
    assert_eq!(
        names(tmp.path()),
        [
            "p.mmproj.json",
            "p.mmproj.json.tmp77",
            "p.mmproj.json.tmpx",
            "q.mmproj.json.tmp9"
        ]
    );
}

/// The child side of [`killed_savers_leave_a_loadable_project`]: saves and autosaves two
/// projects in turn until it is killed.
fn saver_loop(path: &Path) -> ! {
    let (a, b) = (big(0), big(1));
    loop {
        a.save(path).unwrap();
        b.autosave(path).unwrap();
        b.save(path).unwrap();
        a.autosave(path).unwrap();
    }
}

/// A project large enough (~1 MB) that writing it takes a while.
fn big(which: usize) -> Project {
    let mut p = Project::new();
    for i in 0..400 {
        let mut c = ProjectClip::new(format!("clip{i}"), format!("clips/c{i}"));
        c.notes = format!("{which}:{}", "n".repeat(1500));
        p.clips.push(c);
    }
    p
}

/// `kill -9` at random moments while a process saves and autosaves: the project file,
/// every backup and the autosave always load, each as one of the two states the saver
/// writes (or the first state), never anything between. MESHMIMIC_KILL_TRIALS overrides
/// the 200 trials.
#[cfg(unix)]
#[test]
fn killed_savers_leave_a_loadable_project() {
    use rand::{Rng, SeedableRng};
    if let Some(p) = std::env::var_os("MESHMIMIC_SAVER_CHILD") {
        saver_loop(Path::new(&p));
    }
    let trials: usize = std::env::var("MESHMIMIC_KILL_TRIALS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("p.mmproj.json");
    let first = sample();
    first.save(&path).unwrap();
    let states = [first, big(0), big(1)];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut seen = [0usize; 3];
    let mut leftovers = 0;
    for trial in 0..trials {
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "killed_savers_leave_a_loadable_project",
                "--test-threads=1",
            ])
            .env("MESHMIMIC_SAVER_CHILD", &path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_micros(rng.random_range(2_000..60_000)));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let check = |f: &Path| -> Option<usize> {
            if !f.exists() {
                return None;
            }
            let p = Project::load(f)
                .unwrap_or_else(|e| panic!("trial {trial}: {} does not load: {e}", f.display()));
            Some(
                states
                    .iter()
                    .position(|s| *s == p)
                    .unwrap_or_else(|| panic!("trial {trial}: {} is no saved state", f.display())),
            )
        };
        let now = check(&path).unwrap_or_else(|| panic!("trial {trial}: the project is gone"));
        seen[now] += 1;
        for g in 0..BACKUP_GENERATIONS {
            check(&backup_generation_path(&path, g));
        }
        check(&autosave_path(&path));
        let r = Project::recover(&path).unwrap();
        assert!(states.contains(&r.project), "trial {trial}: recover");
        leftovers += names(tmp.path())
            .iter()
            .filter(|n| n.contains(".tmp"))
            .count();
        for n in names(tmp.path()).iter().filter(|n| n.contains(".tmp")) {
            std::fs::remove_file(tmp.path().join(n)).unwrap();
        }
    }
    eprintln!(
        "{trials} kills: project file was the first state {} times, state A {}, state B {}; {leftovers} temporary files left (removed)",
        seen[0], seen[1], seen[2]
    );
    // The kills landed at different moments of the saving.
    if trials >= 50 {
        assert!(seen[1] > 0 && seen[2] > 0, "{seen:?}");
    }
}
