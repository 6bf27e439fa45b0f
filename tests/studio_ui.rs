//! Studio UI tests (egui_kittest + wgpu on Mesa's software renderer): image snapshots of
//! every panel on generated clips, and the real app driven through its accessibility tree —
//! scrub, paint a contact, drag a weight, undo, approve, export — checked against the
//! project file and the export folder it writes.
//!
//! `UPDATE_SNAPSHOTS=1` rewrites `tests/snapshots/`; `MESHMIMIC_SCREENSHOTS=DIR` also
//! writes the README's screenshots there.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use meshmimic_app::export::EXPORT_FILES;
use meshmimic_app::studio::project::{ClipStatus, Project, ProjectClip};
use meshmimic_app::studio::{StudioApp, Tab, Tool};
use meshmimic_core::scene::primitives::PrimitiveEdit;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

#[path = "support/cli.rs"]
mod cli;
#[path = "support/frontend.rs"]
mod frontend;

/// A generated clip at 160×120 depth, 320×240 frames (seed 1).
fn synth(scene: &str, dir: &Path) {
    cli::synth_scene(scene, dir, 1, "160x120", "320x240", true);
}

/// A project over freshly generated clips, saved in `dir`.
fn project(dir: &Path, scenes: &[&str]) -> PathBuf {
    let mut p = Project {
        version: 1,
        clips: Vec::new(),
        robot: None,
    };
    for s in scenes {
        synth(s, &dir.join(s));
        p.clips.push(ProjectClip {
            name: (*s).into(),
            source: PathBuf::from(s),
            ..Default::default()
        });
    }
    let path = dir.join("project.mmproj.json");
    p.save(&path).unwrap();
    path
}

fn harness(path: &Path, size: egui::Vec2) -> Harness<'static, StudioApp> {
    let project = Project::load(path).unwrap();
    let path = path.to_path_buf();
    let mut h = Harness::builder()
        .with_size(size)
        .wgpu()
        .build_eframe(move |cc| {
            let mut app = StudioApp::new(cc, project, Some(path));
            app.hooks.deterministic = true;
            app
        });
    // The synthetic cursor is drawn with glyphs the default fonts lack (↔ over a slider).
    h.set_render_cursor(false);
    h.run_steps(2);
    h
}

/// Lets the solver finish, then settles the UI.
fn solve(h: &mut Harness<'_, StudioApp>) {
    h.state_mut().pump(Some(Duration::from_secs(300)));
    assert!(h.state().live.error.is_none(), "{:?}", h.state().live.error);
    assert!(
        h.state().live.done_ms.is_some(),
        "the solver did not finish"
    );
    h.state_mut().wait_for_frame();
    // Frame the camera on the final solution (not on whichever snapshot came first).
    h.state_mut().reframe();
    h.run_steps(3);
}

fn save_png(img: &image::RgbaImage, name: &str) {
    if let Ok(dir) = std::env::var("MESHMIMIC_SCREENSHOTS") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        img.save(dir.join(name)).unwrap();
    }
}

fn crop(img: &image::RgbaImage, r: egui::Rect, ppp: f32) -> image::RgbaImage {
    let x = (r.left() * ppp).max(0.0) as u32;
    let y = (r.top() * ppp).max(0.0) as u32;
    let w = ((r.width() * ppp) as u32).min(img.width().saturating_sub(x));
    let h = ((r.height() * ppp) as u32).min(img.height().saturating_sub(y));
    image::imageops::crop_imm(img, x, y, w, h).to_image()
}

/// The built-in demo project (the eight scenes), written small into `dir`.
fn demo(dir: &Path) -> PathBuf {
    let options = meshmimic_core::synth::SynthOptions {
        seed: 0,
        depth_size: [160, 120],
        image_size: [320, 240],
        frames: true,
    };
    meshmimic_app::demo::ensure_demo_project_with(dir, &options, &mut |_| {}).unwrap()
}

#[test]
fn snapshots_of_every_panel() {
    let tmp = tempfile::tempdir().unwrap();
    let path = demo(tmp.path());
    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    assert_eq!(h.state().doc.project.clips.len(), 8);
    // The climb onto a box: the robot ends up on it.
    let cb1 = h
        .state()
        .doc
        .project
        .clips
        .iter()
        .position(|c| c.name == "cb1")
        .unwrap();
    h.state_mut().open_clip(cb1);
    h.run_steps(2);
    // Mid-optimisation (a screenshot, not a snapshot: the iteration it catches varies).
    let t0 = std::time::Instant::now();
    while h.state().live.consistency.len() < 4 && t0.elapsed() < Duration::from_secs(120) {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.state_mut().wait_for_frame();
    h.step();
    save_png(&h.render().unwrap(), "studio_solving.png");
    solve(&mut h);
    // Mid-clip, on the box.
    let frames = h.state().clip().unwrap().meta.frames;
    h.state_mut().playhead = frames / 2;
    h.state_mut().wait_for_frame();
    h.run_steps(3);
    h.snapshot("studio_weights");
    let img = h.render().unwrap();
    save_png(&img, "studio.png");
    let vr = h.state().hooks.video_rect.unwrap();
    save_png(&crop(&img, vr, 1.0), "video_overlays.png");
    // The robot alone, close up (a screenshot, not a snapshot).
    let camera = h.state().camera;
    h.state_mut().layers.human = false;
    h.state_mut().focus_playhead(2.2);
    h.run_steps(3);
    let pr = h.state().hooks.viewport_rect.unwrap();
    save_png(&crop(&h.render().unwrap(), pr, 1.0), "robot_on_box.png");
    h.state_mut().layers.human = true;
    h.state_mut().camera = camera;
    h.run_steps(3);

    for (tab, name) in [
        (Tab::Losses, "studio_losses"),
        (Tab::Clip, "studio_clip"),
        (Tab::Terrain, "studio_terrain"),
    ] {
        h.state_mut().tab = tab;
        if tab == Tab::Terrain {
            // Select the box top: its vertex handles show in 3D.
            h.state_mut().select_highest_polygon();
        }
        h.run_steps(3);
        h.snapshot(name);
        let img = h.render().unwrap();
        match tab {
            Tab::Losses => save_png(&img, "loss_curves.png"),
            Tab::Terrain => save_png(&img, "polygon_editing.png"),
            _ => {}
        }
    }
    // The quality strips and contact lanes (timeline).
    let img = h.render().unwrap();
    if let Some(r) = h.state().hooks.timeline_rect {
        save_png(&crop(&img, r, 1.0), "quality_strips.png");
    }
    // Help sheet.
    h.state_mut().show_help = true;
    h.run_steps(2);
    h.snapshot("studio_help");
}

#[test]
fn ui_scrub_paint_weight_undo_approve_export() {
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["jb1", "walk1"]);
    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    solve(&mut h);

    // The quality strips say what red means: each strip's name carries its bound.
    for label in [
        "foot skate (red at 10.0 mm)",
        "human pen. (red at 2.0 cm)",
        "robot pen. (red at 1.0 cm)",
        "robot feet (red at 15.0 cm)",
        "binds (red at 3 joints)",
    ] {
        let _ = h.get_by_label(label);
    }
    // The frame panel says what holds the robot on this frame.
    let _ = h.get_by_label("held by");

    // Scrub: three frames forward with →, ten with Shift+→, back to the start with Home.
    for _ in 0..3 {
        h.key_press(egui::Key::ArrowRight);
        h.run_steps(1);
    }
    assert_eq!(h.state().playhead, 3);
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::ArrowRight);
    h.run_steps(1);
    assert_eq!(h.state().playhead, 13);
    h.key_press(egui::Key::Home);
    h.run_steps(1);
    assert_eq!(h.state().playhead, 0);
    // Fast presses, two between frames, are two steps (none dropped).
    h.key_press(egui::Key::ArrowRight);
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(1);
    assert_eq!(h.state().playhead, 2);
    h.key_press(egui::Key::Home);
    h.run_steps(1);
    h.state_mut().playhead = 20;
    h.run_steps(2);

    // Paint a contact: the brush tool (B), one drag across the video frame.
    h.key_press(egui::Key::B);
    h.run_steps(1);
    assert_eq!(h.state().tool, Tool::Paint);
    let r = h.state().hooks.video_rect.unwrap();
    let a = r.lerp_inside(egui::vec2(0.40, 0.80));
    let b = r.lerp_inside(egui::vec2(0.60, 0.85));
    h.drag_at(a);
    h.run_steps(1);
    for k in 1..=5 {
        h.hover_at(a + (b - a) * (k as f32 / 5.0));
        h.run_steps(1);
    }
    h.drop_at(b);
    h.run_steps(2);
    let img = h.render().unwrap();
    save_png(&crop(&img, r, 1.0), "contact_painting.png");
    let strokes: usize = h.state().doc.project.clips[0]
        .edits
        .band
        .strokes(20)
        .count();
    assert!(strokes >= 3, "the drag painted {strokes} strokes");
    // One continuous stroke: each disc overlaps the next (centres within a radius).
    let discs: Vec<_> = h.state().doc.project.clips[0]
        .edits
        .band
        .strokes(20)
        .copied()
        .collect();
    for w in discs.windows(2) {
        let d = ((w[1].u - w[0].u).powi(2) + (w[1].v - w[0].v).powi(2)).sqrt();
        assert!(
            d <= w[0].radius_px,
            "a gap of {d} px between discs of radius {}",
            w[0].radius_px
        );
    }

    // Drag a weight: the contact weight's slider, with the pointer (one undo step).
    h.state_mut().tab = Tab::Weights;
    h.run_steps(2);
    let before = h.state().doc.project.clips[0].settings.recon.lambda_contact;
    let generation_before_drag = h.state().live.generation;
    let knob = h
        .get_by_role_and_label(egui::accesskit::Role::Slider, "lambda_contact")
        .rect();
    // From three quarters along the rail (the slider jumps there), then 24 px further.
    let start = knob.lerp_inside(egui::vec2(0.75, 0.5));
    h.drag_at(start);
    h.run_steps(1);
    for k in 1..=4 {
        h.hover_at(start + egui::vec2(6.0 * k as f32, 0.0));
        h.run_steps(1);
    }
    h.drop_at(start + egui::vec2(24.0, 0.0));
    h.run_steps(2);
    let after = h.state().doc.project.clips[0].settings.recon.lambda_contact;
    assert!(after > before + 1.0, "λc {before} → {after}");
    // The drag restarted the solver (a newer generation of the live pipeline).
    assert!(h.state().live.generation > generation_before_drag);
    // Focus away so arrow keys scrub again.
    h.state_mut().hooks.clear_focus = true;
    h.run_steps(1);

    // Undo: the weight first, then the whole painted drag in one step.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(1);
    assert_eq!(
        h.state().doc.project.clips[0].settings.recon.lambda_contact,
        before
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(1);
    assert_eq!(
        h.state().doc.project.clips[0]
            .edits
            .band
            .strokes(20)
            .count(),
        0
    );
    // Redo brings the strokes back.
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    h.run_steps(1);
    assert_eq!(
        h.state().doc.project.clips[0]
            .edits
            .band
            .strokes(20)
            .count(),
        strokes
    );

    // Approve through the Clip tab's button, then save.
    h.state_mut().tab = Tab::Clip;
    h.run_steps(2);
    h.get_by_label("Approve").click();
    h.run_steps(2);
    assert_eq!(h.state().doc.project.clips[0].status, ClipStatus::Approved);
    h.get_by_label("Save").click();
    h.run_steps(2);
    let saved = Project::load(&path).unwrap();
    assert_eq!(saved.clips[0].status, ClipStatus::Approved);
    assert_eq!(saved.clips[0].edits.band.strokes(20).count(), strokes);
    assert_eq!(saved.clips[1].status, ClipStatus::New);

    // Export approved: only jb1's folder, with the contract's files, written from the run
    // on screen (after the edits, the undo and the redo) without running it again.
    solve(&mut h);
    let out = tmp.path().join("export");
    // The button asks where to: the dialog's folder field, then Export.
    h.get_by_label("Export approved").click();
    h.run_steps(2);
    assert!(!h.state().exporting(), "it exported without asking");
    h.get_by_label("export folder").focus();
    h.run_steps(1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("export folder")
        .type_text(out.to_str().unwrap());
    h.run_steps(1);
    let _ = h.get_by_label("jb1: the solution on screen, written as it is");
    save_png(&h.render().unwrap(), "export_dialog.png");
    h.get_by_label("Export").click();
    h.run_steps(1);
    assert_eq!(h.state().export_dir, out);
    let r = h.state_mut().wait_export().expect("an export ran");
    assert_eq!(r, Ok(1));
    assert_eq!(h.state().exports_as_shown, 1, "{}", h.state().status);
    for f in EXPORT_FILES {
        assert!(out.join("jb1").join(f).is_file(), "missing {f}");
    }
    assert!(!out.join("walk1").exists());

    // A headless run with the saved project reproduces the studio's export bit for bit:
    // the run on screen went through edits, undo and redo, and is still a fresh run's.
    let d2 = tmp.path().join("headless");
    let run = Command::new(env!("CARGO_BIN_EXE_meshmimic"))
        .args([
            "run",
            tmp.path().join("jb1").to_str().unwrap(),
            "--project",
            path.to_str().unwrap(),
            "--out",
            d2.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for f in EXPORT_FILES.iter().filter(|f| **f != "report.json") {
        let a = std::fs::read(out.join("jb1").join(f)).unwrap();
        let b = std::fs::read(d2.join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the studio and the headless run"
        );
    }

    // The UI figures were measured.
    let m = &h.state().metrics;
    assert!(m.first_frame_ms.is_some());
    assert!(!m.frame_ms.is_empty());
}

/// A vertex drag in 3D (Select tool, on a handle of the selected polygon) moves that
/// vertex, one undo step, and leaves the camera where it was; a drag off the handles
/// orbits the camera.
#[test]
fn ui_vertex_drag_moves_the_vertex_not_the_camera() {
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["cb1"]);
    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    solve(&mut h);
    h.state_mut().select_highest_polygon();
    h.run_steps(3);
    let handles = h.state().polygon_handles();
    assert!(handles.len() >= 3, "{handles:?}");
    let cam = |h: &Harness<'_, StudioApp>| {
        let c = &h.state().camera;
        (c.yaw, c.pitch, c.distance, c.target)
    };
    let before = cam(&h);
    let edits = h.state().doc.project.clips[0].edits.terrain.len();
    // A quick drag: by the frame egui calls it a drag the pointer is already 12 px away.
    let a = handles[0];
    h.drag_at(a);
    h.hover_at(a + egui::vec2(12.0, 0.0));
    h.run_steps(1);
    for k in 1..=4 {
        h.hover_at(a + egui::vec2(12.0 + 6.0 * k as f32, 4.0 * k as f32));
        h.run_steps(1);
    }
    h.drop_at(a + egui::vec2(36.0, 16.0));
    h.run_steps(2);
    let after = h.state().doc.project.clips[0].edits.terrain.clone();
    assert!(after.len() > edits, "no terrain edit");
    assert!(
        after[edits..]
            .iter()
            .all(|e| matches!(e, PrimitiveEdit::MoveVertex { index: 0, .. })),
        "{after:?}"
    );
    assert_eq!(cam(&h), before, "the camera moved");
    // A drag away from the handles orbits.
    let rect = h.state().hooks.viewport_rect.unwrap();
    let free = rect.lerp_inside(egui::vec2(0.1, 0.9));
    h.drag_at(free);
    h.run_steps(1);
    h.hover_at(free + egui::vec2(40.0, 0.0));
    h.run_steps(1);
    h.drop_at(free + egui::vec2(60.0, 0.0));
    h.run_steps(1);
    assert_ne!(cam(&h), before, "a free drag should orbit");
}

/// "Import video…": the dialog checks a front-end folder's files, imports it on a thread,
/// and the clip joins the project, opened and solving.
#[test]
fn ui_import_video_adds_the_clip_to_the_project() {
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["walk1"]);
    // A front-end folder in the tools' layouts, made from a generated clip.
    let src = tmp.path().join("source");
    synth("jb1", &src);
    let clip = meshmimic_core::bundle::read_bundle(&src).unwrap();
    let front = tmp.path().join("front");
    frontend::write_front_end(&clip, &front);
    std::fs::rename(src.join("frames"), front.join("frames")).unwrap();

    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    h.get_by_label("Import video…").click();
    h.run_steps(2);
    assert!(h.state().import.open);
    {
        let d = &mut h.state_mut().import;
        d.folder = front.display().to_string();
        d.fill_from_folder();
        d.name = "climb_from_video".into();
        d.fps = "30".into();
    }
    h.run_steps(3);
    let checks = h.state().import.checks(&h.state().clips_dir());
    assert!(checks.iter().all(|c| c.ok), "{checks:?}");
    let img = h.render().unwrap();
    save_png(&img, "import_dialog.png");
    // A missing input is marked and blocks the import.
    let pi3 = h.state().import.pi3.clone();
    h.state_mut().import.pi3 = "/nonexistent/pi3.npz".into();
    let bad = h.state().import.checks(&h.state().clips_dir());
    assert!(
        bad.iter()
            .any(|c| c.what == "π³" && !c.ok && c.text.contains("missing"))
    );
    h.state_mut().import.pi3 = pi3;
    h.run_steps(2);

    h.get_by_label("Import").click();
    h.run_steps(1);
    let t0 = std::time::Instant::now();
    while h.state().doc.project.clips.len() < 2 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the import did not finish: {:?}",
            h.state().import.error
        );
        assert!(
            h.state().import.error.is_none(),
            "{:?}",
            h.state().import.error
        );
        std::thread::sleep(Duration::from_millis(50));
        h.run_steps(1);
    }
    let st = h.state();
    assert_eq!(st.doc.project.clips[1].name, "climb_from_video");
    assert_eq!(st.current, 1, "the imported clip is opened");
    assert!(!st.import.open, "the dialog closes");
    assert!(
        st.status.contains("imported climb_from_video"),
        "{}",
        st.status
    );
    let dir = tmp.path().join("clips/climb_from_video");
    assert!(dir.join("clip.toml").is_file() && dir.join("human.npz").is_file());
    // The project refers to it (relative to the project folder) once saved.
    h.get_by_label("Save").click();
    h.run_steps(1);
    let saved = Project::load(&path).unwrap();
    assert_eq!(
        saved.clips[1].source,
        PathBuf::from("clips/climb_from_video")
    );
    solve(&mut h);
}

/// The UI figures the studio issue asks for, printed as JSON (run with
/// `cargo test --release -p meshmimic --test studio_ui measure -- --ignored --nocapture`):
/// start to first frame, CPU time per UI frame while the solver runs, and the time from a
/// weight change to the first 3D frame that shows its result.
#[test]
#[ignore = "a measurement, not a check: run by hand"]
fn measure_ui_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["cb1"]);
    let t0 = std::time::Instant::now();
    let mut h = harness(&path, egui::vec2(1600.0, 960.0));
    let start_to_first_frame_ms = t0.elapsed().as_secs_f64() * 1e3;
    let app_first_frame_ms = h.state().metrics.first_frame_ms;
    // UI frames while the solver runs.
    let mut solving = Vec::new();
    while h.state().live.done_ms.is_none() && t0.elapsed() < Duration::from_secs(300) {
        h.step();
        if let Some(ms) = h.state().metrics.frame_ms.last() {
            solving.push(*ms);
        }
        std::thread::sleep(Duration::from_millis(16));
    }
    let solve_ms = h.state().live.done_ms;
    // A weight change → the first updated 3D frame.
    let mut edits = Vec::new();
    for k in 0..5 {
        let mut c = h.state().doc.project.clips[0].clone();
        c.settings.recon.lambda_contact = 2.0 + k as f64;
        h.state_mut().change_clip("weight", c, true);
        let n = h.state().metrics.edit_to_update_ms.len();
        let t = std::time::Instant::now();
        while h.state().metrics.edit_to_update_ms.len() == n
            && t.elapsed() < Duration::from_secs(60)
        {
            h.step();
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Some(v) = h.state().metrics.edit_to_update_ms.last() {
            edits.push(*v);
        }
    }
    let med = |v: &[f64]| meshmimic_app::studio::median(v);
    println!(
        "{}",
        serde_json::json!({
            "start_to_first_frame_ms": start_to_first_frame_ms,
            "app_first_frame_ms": app_first_frame_ms,
            "ui_frame_ms_while_solving_median": med(&solving),
            "ui_frame_ms_while_solving_max": solving.iter().cloned().fold(0.0, f64::max),
            "ui_frames_while_solving": solving.len(),
            "solve_ms": solve_ms,
            "weight_change_to_3d_update_ms_median": med(&edits),
            "weight_change_to_3d_update_ms": edits,
        })
    );
}

/// The studio draws the robot as it looks: pointed at the official Unitree G1 MJCF (in
/// `../shared/reference`, skipped without it), the 3D view shows its visual meshes, found
/// relative to the model file, and the retarget runs on the colliders fitted to its
/// collision meshes with a proposed profile.
#[test]
fn the_studio_draws_the_official_g1_from_its_meshes() {
    let Some(reference) = meshmimic_app::bench::reference_dir() else {
        eprintln!("skipped: no ../shared/reference");
        return;
    };
    let model = reference.join("unitree_g1/g1_29dof_rev_1_0.xml");
    if !model.is_file() {
        eprintln!("skipped: no {}", model.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["cb1"]);
    let mut p = Project::load(&path).unwrap();
    p.robot = Some(meshmimic_core::project::ProjectRobot {
        model: model.clone(),
        profile: None,
    });
    p.save(&path).unwrap();
    let t0 = std::time::Instant::now();
    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    // The window is up while the model and its 35 meshes are read on a thread; the solve
    // starts once they are there.
    let window_s = t0.elapsed().as_secs_f64();
    let loading = h.state().robot_loading();
    while h.state().robot_loading() && t0.elapsed() < Duration::from_secs(120) {
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!h.state().robot_loading());
    eprintln!(
        "window up in {window_s:.2} s (robot still loading: {loading}), the robot in by {:.2} s",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        h.state()
            .doc
            .robot
            .model_source
            .ends_with("g1_29dof_rev_1_0.xml"),
        "{}",
        h.state().status
    );
    // Its visual meshes, one per link that has one, simplified for drawing.
    let meshes = h.state().doc.robot_meshes.clone();
    assert!(meshes.len() >= 30, "{} visual meshes", meshes.len());
    let triangles: usize = meshes.iter().map(|m| m.triangles.len()).sum();
    assert!(
        (5_000..400_000).contains(&triangles),
        "{triangles} triangles"
    );
    solve(&mut h);
    assert_eq!(
        h.state()
            .live
            .robot_problem
            .as_ref()
            .unwrap()
            .robot
            .joints
            .len(),
        29
    );
    let frames = h.state().clip().unwrap().meta.frames;
    h.state_mut().playhead = frames / 2;
    h.state_mut().layers.human = false;
    h.state_mut().focus_playhead(1.8);
    h.run_steps(3);
    let pr = h.state().hooks.viewport_rect.unwrap();
    // The pixels that change when the robot layer is switched on: its meshes' greys and
    // blacks, not the capsules' blue.
    h.state_mut().layers.robot = false;
    h.run_steps(3);
    let without = crop(&h.render().unwrap(), pr, 1.0);
    h.state_mut().layers.robot = true;
    h.run_steps(3);
    let img = crop(&h.render().unwrap(), pr, 1.0);
    let (mut changed, mut grey) = (0, 0);
    for (a, b) in img.pixels().zip(without.pixels()) {
        if a != b {
            changed += 1;
            let [r, g, bl, _] = a.0.map(i32::from);
            if (r - g).abs() < 16 && (g - bl).abs() < 16 {
                grey += 1;
            }
        }
    }
    assert!(changed > 2_000, "the robot covers {changed} pixels");
    assert!(
        grey * 10 > changed * 8,
        "{grey} of {changed} robot pixels grey"
    );
    save_png(&img, "robot_meshes.png");
}

/// The curation goals (issue 20) on a realistic clip, driven through the real app:
/// `MESHMIMIC_MEASURE_CLIP=DIR cargo test --release --workspace --test studio_ui
/// measure_curation -- --ignored --nocapture` (DIR: a clip bundle, e.g. `meshmimic synth
/// --motion …holosoma… --frames 300 --depth-size 512x384 --image-size 1024x768`). Prints
/// one JSON document of figures.
#[test]
#[ignore = "a measurement, not a check: run by hand"]
fn measure_curation_goals() {
    let Some(clip_dir) = std::env::var_os("MESHMIMIC_MEASURE_CLIP").map(PathBuf::from) else {
        eprintln!("skipped: set MESHMIMIC_MEASURE_CLIP to a clip folder");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let p = Project {
        version: 1,
        clips: vec![ProjectClip {
            name: "clip".into(),
            source: clip_dir.canonicalize().unwrap(),
            ..Default::default()
        }],
        robot: None,
    };
    let path = tmp.path().join("project.mmproj.json");
    p.save(&path).unwrap();
    let ms = |t: std::time::Instant| t.elapsed().as_secs_f64() * 1e3;
    let t0 = std::time::Instant::now();
    let mut h = harness(&path, egui::vec2(1600.0, 960.0));
    let window_ms = ms(t0);
    // Steps the UI until `done` holds (or 120 s), collecting the app's frame times. Frames
    // are paced at 60 Hz, as a window's vsync paces them: the harness has no display, and
    // unpaced it would render (in software, on these same cores) several times as often
    // as a window does.
    fn until(
        h: &mut Harness<'_, StudioApp>,
        frames: &mut Vec<f64>,
        mut done: impl FnMut(&StudioApp) -> bool,
    ) -> f64 {
        const FRAME: Duration = Duration::from_micros(16_667);
        let t = std::time::Instant::now();
        while !done(h.state()) && t.elapsed() < Duration::from_secs(120) {
            let frame = std::time::Instant::now();
            h.step();
            if let Some(ms) = h.state().metrics.frame_ms.last() {
                frames.push(*ms);
            }
            std::thread::sleep(
                FRAME
                    .saturating_sub(frame.elapsed())
                    .max(Duration::from_millis(1)),
            );
        }
        t.elapsed().as_secs_f64() * 1e3
    }
    let mut frames = Vec::new();
    until(&mut h, &mut frames, |s| s.clip().is_some());
    let loaded_ms = ms(t0);
    until(&mut h, &mut frames, |s| {
        !s.live.preview.is_empty() || s.live.scene.is_some()
    });
    let first_3d_ms = ms(t0);
    until(&mut h, &mut frames, |s| s.live.done_ms.is_some());
    let solve_ms = ms(t0);
    let peak_solve_kb = peak_rss_kb();
    let fingerprint = |s: &StudioApp| {
        let r = s.live.result.clone().unwrap();
        (
            r.state.clone(),
            r.retarget
                .frames
                .iter()
                .map(|f| f.config.q.clone())
                .collect::<Vec<_>>(),
        )
    };
    let base = fingerprint(h.state());
    let first_timings = h.state().live.result.as_ref().map(|r| r.timings.clone());
    h.state_mut().select_highest_polygon();
    h.run_steps(2);
    let mut edits = serde_json::Map::new();
    type EditFn = Box<dyn Fn(&StudioApp, &mut ProjectClip)>;
    let kinds: Vec<(&str, EditFn)> = vec![
        (
            "consistency weight (lambda_penetration x 2)",
            Box::new(|_, c| c.settings.recon.lambda_penetration *= 2.0),
        ),
        (
            "retarget weight (laplacian_weight x 2)",
            Box::new(|_, c| c.settings.retarget.laplacian_weight *= 2.0),
        ),
        (
            "contact edit (left foot off, frames 140-160)",
            Box::new(|_, c| {
                c.edits.parts.push(
                    meshmimic_core::recon::contacts::ContactPart::LeftFoot,
                    140..160,
                    false,
                )
            }),
        ),
        (
            "vertex move (highest polygon, 5 cm)",
            Box::new(|s, c| {
                let id = s.selected_polygon.expect("a polygon");
                let scene = s.live.scene.as_ref().expect("a scene");
                let poly = scene.raw_primitives.get(id).expect("the polygon");
                let v = poly.outline.points[0];
                c.edits.terrain.push(PrimitiveEdit::MoveVertex {
                    id,
                    index: 0,
                    to: [v[0] + 0.05, v[1]],
                });
            }),
        ),
        (
            "scene setting (tsdf truncation 4 to 5 voxels)",
            Box::new(|_, c| c.settings.scene.tsdf.truncation_voxels = 5.0),
        ),
    ];
    for (name, edit) in &kinds {
        let mut c = h.state().doc.project.clips[0].clone();
        edit(h.state(), &mut c);
        let n = h.state().metrics.edit_to_update_ms.len();
        let mut f = Vec::new();
        h.state_mut().change_clip(name, c, true);
        let converged = until(&mut h, &mut f, |s| s.live.done_ms.is_some());
        let _ = until(&mut h, &mut f, |s| s.metrics.edit_to_update_ms.len() > n);
        let first = h.state().metrics.edit_to_update_ms.get(n).copied();
        frames.extend(&f);
        edits.insert(
            (*name).into(),
            serde_json::json!({"first_3d_update_ms": first, "converged_ms": converged,
                "ui_frame_ms_max": f.iter().cloned().fold(0.0, f64::max)}),
        );
    }
    // Undo every edit: the first result, bit for bit.
    let mut undo_ms = Vec::new();
    for _ in &kinds {
        let t = std::time::Instant::now();
        h.state_mut().undo();
        until(&mut h, &mut frames, |s| s.live.done_ms.is_some());
        undo_ms.push(ms(t));
    }
    let undo_identical = fingerprint(h.state()) == base;
    // Redo then undo the last (cached?) step.
    let t = std::time::Instant::now();
    h.state_mut().redo();
    until(&mut h, &mut frames, |s| s.live.done_ms.is_some());
    let redo_ms = ms(t);
    // Export of the approved clip.
    let mut c = h.state().doc.project.clips[0].clone();
    c.approve().unwrap();
    h.state_mut().change_clip("approve", c, true);
    // The solver re-derives the stages of the results shown from the cache: let it.
    let idle_ms = until(&mut h, &mut frames, |s| !s.solver_busy());
    reset_peak_rss();
    let rss_before_export_kb = rss_kb("VmRSS:");
    h.state_mut().export_dir = tmp.path().join("export");
    let t = std::time::Instant::now();
    h.state_mut().export_approved();
    let r = h.state_mut().wait_export();
    let export_ms = ms(t);
    let peak_export_kb = peak_rss_kb();
    let med = |v: &[f64]| meshmimic_app::studio::median(v);
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "clip": clip_dir,
            "frames": h.state().clip().map(|c| c.meta.frames),
            "window_up_ms": window_ms,
            "app_first_frame_ms": h.state().metrics.first_frame_ms,
            "clip_loaded_ms": loaded_ms,
            "first_run_timings": first_timings,
            "first_3d_content_ms": first_3d_ms,
            "first_solve_ms": solve_ms,
            "ui_frame_ms_median": med(&frames),
            "ui_frame_ms_max": frames.iter().cloned().fold(0.0, f64::max),
            "ui_frames": frames.len(),
            "edits": edits,
            "undo_ms": undo_ms,
            "undo_identical": undo_identical,
            "redo_ms": redo_ms,
            "export": format!("{r:?}"),
            "export_as_shown": h.state().exports_as_shown,
            "export_ms": export_ms,
            "solver_idle_after_undo_ms": idle_ms,
            "peak_rss_solve_mb": peak_solve_kb / 1024,
            "peak_rss_export_mb": peak_export_kb / 1024,
            "rss_before_export_mb": rss_before_export_kb / 1024,
        }))
        .unwrap()
    );
}

/// The process's peak resident memory (kB; Linux).
fn peak_rss_kb() -> u64 {
    rss_kb("VmHWM:")
}

/// A memory figure of /proc/self/status (kB; Linux).
fn rss_kb(key: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

/// Resets the peak (Linux: `5` to clear_refs).
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The demo's first start: the window is up at once with the progress of writing the
/// demo clips, and the studio opens on them when they are written.
#[test]
fn demo_first_start_shows_progress_at_once_then_the_studio() {
    use meshmimic_app::studio::launch::Launcher;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("demo");
    let options = meshmimic_core::synth::SynthOptions {
        seed: 0,
        depth_size: [160, 120],
        image_size: [320, 240],
        frames: true,
    };
    let t0 = std::time::Instant::now();
    let d = dir.clone();
    let mut h = Harness::builder()
        .with_size(egui::vec2(1200.0, 800.0))
        .wgpu()
        .build_eframe(move |cc| Launcher::new(cc, d, options, None));
    h.run_steps(1);
    let first_ms = t0.elapsed().as_secs_f64() * 1e3;
    let _ = h.get_by_label_contains("First start: writing the demo project");
    save_png(&h.render().unwrap(), "demo_first_start.png");
    assert!(
        h.state().studio().is_none(),
        "the studio before the demo exists"
    );
    eprintln!("demo first start: window with progress after {first_ms:.0} ms");
    let t = std::time::Instant::now();
    while h.state().studio().is_none() && t.elapsed() < Duration::from_secs(600) {
        assert!(h.state().error().is_none(), "{:?}", h.state().error());
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    let app = h.state().studio().expect("the studio opened");
    assert_eq!(app.doc.project.clips.len(), 8);
    assert!(meshmimic_app::demo::demo_ready(&dir));
}

/// Undo gives back the result that was on screen, at once and bit for bit (from the
/// results kept per inputs), and redo the later one; the solver meanwhile re-derives its
/// stages quietly, and the next edit starts from them.
#[test]
fn ui_undo_and_redo_give_back_the_results_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["jb1"]);
    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    solve(&mut h);
    let bits = |h: &Harness<'_, StudioApp>| {
        let r = h.state().live.result.clone().expect("a result on screen");
        let q: Vec<u64> = r
            .retarget
            .frames
            .iter()
            .flat_map(|f| f.config.q.iter().map(|x| x.to_bits()))
            .collect();
        (r.state.clone(), q)
    };
    let first = bits(&h);
    let strips_first = h.state().live.strips.clone().unwrap().human_penetration;
    let mut c = h.state().doc.project.clips[0].clone();
    c.settings.recon.lambda_penetration *= 4.0;
    h.state_mut().change_clip("weight", c, true);
    assert!(h.state().live.done_ms.is_none(), "a new solve starts");
    solve(&mut h);
    let second = bits(&h);
    assert_ne!(first, second, "the weight changed nothing");

    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(1);
    assert!(
        h.state().live.done_ms.is_some(),
        "undo did not show a result at once"
    );
    assert!(bits(&h) == first, "undo gave another result");
    assert_eq!(
        h.state().live.strips.clone().unwrap().human_penetration,
        strips_first
    );
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    h.run_steps(1);
    assert!(h.state().live.done_ms.is_some());
    assert!(bits(&h) == second, "redo gave another result");
    // The solver catches up with what is shown; an edit after it is solved as usual.
    let t = std::time::Instant::now();
    while h.state().solver_busy() && t.elapsed() < Duration::from_secs(120) {
        h.state_mut().pump(Some(Duration::from_millis(50)));
        h.step();
    }
    assert!(!h.state().solver_busy());
    let mut c = h.state().doc.project.clips[0].clone();
    c.settings.retarget.smooth_weight *= 3.0;
    h.state_mut().change_clip("retarget weight", c, true);
    assert!(h.state().live.done_ms.is_none());
    solve(&mut h);
    assert_ne!(bits(&h).1, second.1, "the retarget weight changed nothing");
    assert!(
        bits(&h).0 == second.0,
        "a retarget weight moved the reconstruction"
    );
}

/// The terrain list names each polygon by kind, height and area, and highlights (and
/// scrolls to) the one selected in 3D; a click in the list selects that polygon.
#[test]
fn ui_terrain_list_highlights_the_selected_polygon() {
    use egui_kittest::kittest::{NodeT, by};
    let tmp = tempfile::tempdir().unwrap();
    let path = project(tmp.path(), &["cb1"]);
    let mut h = harness(&path, egui::vec2(1400.0, 860.0));
    solve(&mut h);
    h.state_mut().select_highest_polygon();
    let id = h.state().selected_polygon.expect("a box top");
    h.state_mut().tab = Tab::Terrain;
    h.run_steps(3);
    let prefix = |id: u32| format!("#{id} ");
    let entries: Vec<(String, Option<bool>)> = h
        .query_all(by().predicate(|n| n.label().is_some_and(|l| l.starts_with('#'))))
        .map(|n| {
            let a = n.accesskit_node();
            // egui marks a selectable label as selected or toggled.
            let on = a
                .is_selected()
                .or_else(|| a.toggled().map(|t| t == egui::accesskit::Toggled::True));
            (a.label().unwrap_or_default(), on)
        })
        .collect();
    assert!(entries.len() >= 2, "{entries:?}");
    let mine: Vec<_> = entries
        .iter()
        .filter(|(l, _)| l.starts_with(&prefix(id.0)))
        .collect();
    assert_eq!(mine.len(), 1, "{entries:?}");
    assert_eq!(mine[0].1, Some(true), "{entries:?}");
    assert!(mine[0].0.contains(" m²"), "{}", mine[0].0);
    assert!(
        entries
            .iter()
            .filter(|(l, _)| !l.starts_with(&prefix(id.0)))
            .all(|(_, s)| *s != Some(true)),
        "{entries:?}"
    );
    // A click on another entry selects its polygon.
    let other = entries
        .iter()
        .find(|(l, _)| !l.starts_with(&prefix(id.0)))
        .unwrap()
        .0
        .clone();
    h.get_by_label(&other).click();
    h.run_steps(2);
    let picked = h.state().selected_polygon.unwrap();
    assert!(other.starts_with(&prefix(picked.0)), "{other} → {picked:?}");
}
