//! Terrain edits and trim in the pipeline: an edited polygon changes the primitive TSDF and
//! the exported terrain by exactly the edit; a trim runs on that sub-range only.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::bundle::Clip;
use meshmimic_core::recon::result::export_human;
use meshmimic_core::run::{
    ReconEdits, RobotSpec, Run, RunError, RunResult, RunSettings, trim_clip,
};
use std::sync::Arc;

/// The whole run of an already trimmed clip.
fn reconstruct(
    clip: &Clip,
    settings: &RunSettings,
    edits: &ReconEdits,
) -> Result<Arc<RunResult>, RunError> {
    Run::new(
        Arc::new(clip.clone()),
        settings.clone(),
        edits.clone(),
        Arc::new(RobotSpec::g1()),
    )
    .finish(&mut |_, _| {}, &mut |_| {})
}
use meshmimic_core::scene::export::terrain_mesh;
use meshmimic_core::scene::primitives::{PrimitiveEdit, PrimitiveId, SurfaceKind};
use meshmimic_core::scene::stage::{apply_terrain_edits, run_scene_stage};
use meshmimic_core::synth::{self, SceneKind, SynthOptions};

fn jb1() -> meshmimic_core::synth::SynthClip {
    synth::generate(
        SceneKind::Jb1,
        &SynthOptions {
            seed: 2,
            depth_size: [160, 120],
            image_size: [160, 120],
            frames: false,
        },
    )
}

#[test]
fn raising_the_box_top_moves_the_tsdf_and_the_terrain_by_the_edit() {
    let s = jb1();
    let clip = &s.clip;
    let alpha = clip.ground_truth.as_ref().unwrap().scale;
    let settings = RunSettings::default();
    let stage = run_scene_stage(clip, &settings.scene);
    let top = stage
        .fit
        .primitives
        .polygons
        .iter()
        .find(|p| p.kind == SurfaceKind::Top)
        .expect("jb1 has a box top")
        .clone();
    let up = stage.fit.up;
    // 5 cm up, made in the metric export frame (what the studio shows) at the true scale.
    let edit = stage
        .frame
        .with_scale(alpha)
        .edit_to_world(&PrimitiveEdit::Translate {
            id: top.id,
            offset: nalgebra::Vector3::new(0.0, 0.0, 0.05),
        });
    match &edit {
        PrimitiveEdit::Translate { offset, .. } => {
            assert!((offset - up * (0.05 / alpha)).norm() < 1e-9, "{offset}");
        }
        e => panic!("{e:?}"),
    }
    let mut edited = run_scene_stage(clip, &settings.scene);
    apply_terrain_edits(
        clip,
        &settings.scene,
        &mut edited,
        std::slice::from_ref(&edit),
    )
    .unwrap();

    // TSDF at a point 1 cm above the old top's centre: now 4 cm inside the raised box.
    let p = top.centroid().coords + up * (0.01 / alpha);
    let before = alpha * stage.tsdf_mesh.distance(&p);
    let after = alpha * edited.tsdf_mesh.distance(&p);
    assert!((before - 0.01).abs() < 0.004, "before {before}");
    assert!(
        ((after - before) + 0.05).abs() < 0.004,
        "before {before} after {after}"
    );
    // The points TSDF is the data's and does not move.
    assert_eq!(
        stage.tsdf_points.distance(&p),
        edited.tsdf_points.distance(&p)
    );

    // The exported terrain (terrain.obj's mesh): the top's vertices 5 cm higher, the rest
    // where they were.
    let frame = stage.frame.with_scale(alpha);
    let height = |st: &meshmimic_core::scene::stage::SceneStage| {
        let set = frame.primitives(&st.fit.primitives);
        set.get(top.id)
            .unwrap()
            .world_outline()
            .iter()
            .map(|q| q.z)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    assert!((height(&edited) - height(&stage) - 0.05).abs() < 1e-9);
    let (m0, m1) = (
        terrain_mesh(&frame.primitives(&stage.fit.primitives)),
        terrain_mesh(&frame.primitives(&edited.fit.primitives)),
    );
    assert_ne!(m0.vertices, m1.vertices);
    // The ground did not move, so neither did the export frame.
    assert_eq!(stage.frame, edited.frame);

    // A bad edit names its index and changes nothing.
    let bad = [
        edit.clone(),
        PrimitiveEdit::Delete {
            id: PrimitiveId(9999),
        },
    ];
    let mut again = run_scene_stage(clip, &settings.scene);
    let e = apply_terrain_edits(clip, &settings.scene, &mut again, &bad).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("terrain edit 1") && msg.contains("Delete") && msg.contains("9999"),
        "{msg}"
    );
    assert_eq!(again.fit.primitives, stage.fit.primitives);
}

#[test]
fn a_trimmed_edited_run_covers_the_range_only() {
    let s = jb1();
    let clip = &s.clip;
    let alpha_true = clip.ground_truth.as_ref().unwrap().scale;
    let settings = RunSettings::default();
    let trim_only = ReconEdits {
        trim: Some([20, 100]),
        ..Default::default()
    };
    // Polygon ids refer to the primitives fitted on the trimmed clip.
    let cut = trim_clip(clip, &trim_only).unwrap();
    assert_eq!(cut.meta.frames, 80);
    let stage = run_scene_stage(&cut, &settings.scene);
    let top = stage
        .fit
        .primitives
        .polygons
        .iter()
        .find(|p| p.kind == SurfaceKind::Top)
        .unwrap()
        .clone();
    let edits = ReconEdits {
        terrain: vec![PrimitiveEdit::Translate {
            id: top.id,
            offset: stage.fit.up * (0.05 / alpha_true),
        }],
        ..trim_only
    };
    // Untrimmed input with a trim is refused, as is a trim past the end.
    let e = reconstruct(clip, &settings, &edits).err().unwrap();
    assert!(matches!(e, RunError::NotTrimmed { .. }), "{e}");
    let far = ReconEdits {
        trim: Some([10, clip.meta.frames + 5]),
        ..Default::default()
    };
    let e = trim_clip(clip, &far).err().unwrap().to_string();
    assert!(e.contains("out of range"), "{e}");
    let empty = ReconEdits {
        trim: Some([30, 30]),
        ..Default::default()
    };
    assert!(trim_clip(clip, &empty).is_err());

    let rec = reconstruct(&cut, &settings, &edits).unwrap();
    let (joints, vertices) = export_human(&cut, &rec.state, &rec.frame);
    assert_eq!(joints.len(), 80 * clip.meta.joint_names.len());
    assert_eq!(vertices.len(), 80 * clip.human.num_vertices);
    // The reconstruction used the edited terrain: its top sits 5 cm·α/α* above the fit's.
    let z = |set: &meshmimic_core::scene::primitives::PrimitiveSet| {
        rec.frame.primitives(set).get(top.id).unwrap().centroid().z
    };
    let rise = z(&rec.scene.stage.fit.primitives) - z(&stage.fit.primitives);
    assert!(
        (rise - 0.05 * rec.state.alpha / alpha_true).abs() < 1e-9,
        "rise {rise}"
    );
    // A bad terrain edit is an error naming it, not a panic.
    let bad = ReconEdits {
        terrain: vec![PrimitiveEdit::Extrude {
            id: top.id,
            depth: -1.0,
        }],
        ..Default::default()
    };
    let e = reconstruct(clip, &settings, &bad).err().unwrap();
    assert!(e.to_string().contains("terrain edit 0 (Extrude)"), "{e}");
}

#[test]
fn trimmed_keeps_exactly_the_range_and_refuses_bad_ranges() {
    let opts = SynthOptions {
        seed: 1,
        depth_size: [32, 24],
        image_size: [32, 24],
        frames: false,
    };
    let clip = synth::generate(SceneKind::Walk1, &opts).clip;
    let t = clip.meta.frames;
    let cut = clip.trimmed([10, 40]).unwrap();
    assert_eq!(cut.meta.frames, 30);
    assert_eq!(cut.scene.world_from_camera.len(), 30);
    assert_eq!(
        cut.scene.world_from_camera[0],
        clip.scene.world_from_camera[10]
    );
    assert_eq!(cut.human.transl[29], clip.human.transl[39]);
    assert_eq!(cut.scene.depth.len(), 30 * clip.meta.depth_pixels());
    assert_eq!(cut.masks.person.len(), 30 * clip.meta.depth_pixels());
    let nv3 = clip.human.num_vertices * 3;
    assert_eq!(
        cut.human.vertices[..nv3],
        clip.human.vertices[10 * nv3..11 * nv3]
    );
    assert_eq!(
        cut.human.keypoints_2d.len() * t,
        clip.human.keypoints_2d.len() * 30
    );
    let gt = cut.ground_truth.as_ref().unwrap();
    assert_eq!(gt.joints_world.len(), 30 * clip.meta.joint_names.len() * 3);
    // The trimmed clip is a valid bundle.
    meshmimic_core::bundle::validate_clip(&cut, std::path::Path::new("trimmed")).unwrap();
    // The whole range is the clip itself.
    assert_eq!(clip.trimmed([0, t]).unwrap(), clip);
    let e = clip.trimmed([5, 5]).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
    let e = clip.trimmed([0, t + 1]).unwrap_err().to_string();
    assert!(
        e.contains("out of range") && e.contains(&t.to_string()),
        "{e}"
    );
}
