//! The scene stage on the synthetic scenes: planes found, box heights recovered.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::eval::terrain_chamfer_vs_truth;
use meshmimic_core::scene::SurfaceKind;
use meshmimic_core::scene::fit::{ExportFrame, FitOptions, camera_up, fit_primitives};
use meshmimic_core::scene::points::{PointOptions, background_points};
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use nalgebra::{Matrix4, Point3, Vector3};

#[test]
fn synthetic_scenes_recover_ground_and_boxes() {
    for kind in SceneKind::ALL {
        let opts = SynthOptions {
            frames: false,
            ..SynthOptions::small(1)
        };
        let t0 = std::time::Instant::now();
        let s = synth::generate(kind, &opts);
        let gen_time = t0.elapsed();
        let clip = &s.clip;
        let t1 = std::time::Instant::now();
        let cloud = background_points(
            &clip.meta,
            &clip.scene,
            &clip.masks,
            &PointOptions::default(),
        );
        let fit = fit_primitives(&cloud, camera_up(&clip.scene), &FitOptions::default());
        let fit_time = t1.elapsed();
        let gt = clip.ground_truth.as_ref().unwrap();
        let w = Matrix4::from_fn(|r, c| gt.world_from_pi3[r][c]);
        let up_true = (w.fixed_view::<3, 3>(0, 0).transpose() * Vector3::z()).normalize();
        let angle = fit.up.dot(&up_true).clamp(-1.0, 1.0).acos().to_degrees();
        let frame = ExportFrame::new(
            fit.up,
            fit.ground_offset,
            Vector3::x(),
            Point3::origin(),
            gt.scale,
        );
        let set = frame.primitives(&fit.primitives);
        let mut tops: Vec<f64> = set
            .polygons
            .iter()
            .filter(|p| p.kind == SurfaceKind::Top)
            .map(|p| p.origin.z)
            .collect();
        tops.sort_by(f64::total_cmp);
        // Chamfer of the primitive mesh vs the true scan, the scale fixed to the truth and
        // the mesh placed with the true rigid π³→export transform (then ICP, per protocol).
        let cd = terrain_chamfer_vs_truth(clip, gt, &fit.primitives.to_mesh(), gt.scale).unwrap();
        println!(
            "{kind}: Chamfer {:.4} m (acc {:.4}, comp {:.4})",
            cd.chamfer_m, cd.accuracy_m, cd.completeness_m
        );
        assert!(cd.chamfer_m < 0.04, "{kind}: Chamfer {}", cd.chamfer_m);
        println!(
            "{kind}: {} points, voxel {:.4}, {} regions, {} polygons, {} solids, up error {angle:.2}°, tops {:?} (truth {:?}), gen {:?}, fit {:?}",
            cloud.points.len(),
            cloud.voxel,
            fit.regions.len(),
            set.polygons.len(),
            set.solids.len(),
            tops,
            kind.box_heights_m(),
            gen_time,
            fit_time
        );
        assert!(angle < 2.0, "{kind}: up off by {angle}°");
        assert!(fit.ground.is_some(), "{kind}: no ground");
        for h in kind.box_heights_m() {
            let best = tops
                .iter()
                .map(|t| (t - h).abs())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 0.03, "{kind}: box top {h} m recovered at {tops:?}");
        }
    }
}

/// The scene stage in small pieces (the browser's studio: three frames of back-projection
/// or five TSDF bricks a step) is the whole stage, bit for bit: points, normals, the fit, the export frame and
/// both TSDFs.
#[test]
fn the_scene_stage_in_pieces_is_the_whole_stage() {
    use meshmimic_core::scene::stage::{
        SceneSettings, SceneStageSteps, StepSize, StepWork, run_scene_stage,
    };
    let s = synth::generate(
        SceneKind::Cb1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::small(2)
        },
    );
    let clip = &s.clip;
    let settings = SceneSettings::default();
    let whole = run_scene_stage(clip, &settings);
    let cloud = background_points(&clip.meta, &clip.scene, &clip.masks, &settings.points);
    assert_eq!(whole.cloud.points, cloud.points);
    assert_eq!(whole.cloud.normals, cloud.normals);
    let mut steps = SceneStageSteps::new();
    let size = StepSize {
        frames: 3,
        bricks: 5,
    };
    let mut fractions = vec![steps.fraction(clip)];
    let mut work = vec![steps.next_work(clip)];
    let pieces = loop {
        if let Some(stage) = steps.step(clip, &settings, size) {
            break stage;
        }
        fractions.push(steps.fraction(clip));
        work.push(steps.next_work(clip));
    };
    // One step per three frames, the downsampling, the fit, the points' TSDF, then one
    // per five bricks of the primitives' TSDF.
    let frame_steps = clip.meta.frames.div_ceil(3);
    let count = |w: StepWork| work.iter().filter(|&&x| x == w).count();
    assert_eq!(count(StepWork::Frames), frame_steps, "{work:?}");
    assert_eq!(count(StepWork::Whole), 3, "{work:?}");
    let brick_steps = count(StepWork::Bricks);
    assert!(brick_steps > 1, "{work:?}");
    assert_eq!(
        fractions.len(),
        frame_steps + 3 + brick_steps,
        "{fractions:?}"
    );
    assert!(fractions.windows(2).all(|w| w[0] <= w[1]), "{fractions:?}");
    assert!(*fractions.last().unwrap() < 1.0);
    assert!(!whole.cloud.points.is_empty());
    assert_eq!(pieces.cloud.points, whole.cloud.points);
    assert_eq!(pieces.cloud.normals, whole.cloud.normals);
    assert_eq!(pieces.cloud.source, whole.cloud.source);
    assert_eq!(format!("{:?}", pieces.fit), format!("{:?}", whole.fit));
    assert_eq!(pieces.frame, whole.frame);
    for (a, b) in [
        (&pieces.tsdf_points, &whole.tsdf_points),
        (&pieces.tsdf_mesh, &whole.tsdf_mesh),
    ] {
        assert_eq!((a.dims(), a.origin()), (b.dims(), b.origin()));
        let [ni, nj, nk] = a.dims();
        for (i, j, k) in
            (0..ni).flat_map(|i| (0..nj).flat_map(move |j| (0..nk).map(move |k| (i, j, k))))
        {
            assert_eq!(a.value(i, j, k), b.value(i, j, k));
            assert_eq!(a.weight(i, j, k), b.weight(i, j, k));
        }
        let mut da = vec![0.0; whole.cloud.points.len()];
        let mut db = da.clone();
        a.distances(&whole.cloud.points, &mut da);
        b.distances(&whole.cloud.points, &mut db);
        assert_eq!(da, db);
    }
}
