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
