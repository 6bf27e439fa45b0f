//! The scene stage on a real π³ RGB-D room (`../shared/reference/pi3_room`, 8 frames, no
//! person): the floor and the main walls come out as polygons and the up axis is right.
//! Skipped (with a note) when the reference data is not beside the project.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::bundle::{ClipMeta, FORMAT_V1, MaskArrays, SceneArrays};
use meshmimic_core::npz::{Dim, NpzReader};
use meshmimic_core::scene::SurfaceKind;
use meshmimic_core::scene::fit::{ExportFrame, FitOptions, camera_up, fit_primitives};
use meshmimic_core::scene::points::{PointOptions, background_points};
use meshmimic_core::scene::preview::{overlay_on_frame, side_by_side, top_down};
use meshmimic_core::skeleton::BODY_JOINT_NAMES;
use nalgebra::{Matrix3, Matrix4, Point3, Vector3};
use std::path::PathBuf;

fn room_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/pi3_room");
    d.join("condition.npz").exists().then_some(d)
}

/// A bundle's scene part made from the room (test helper): one K (frame 0's), no person.
fn room_scene(dir: &std::path::Path) -> (ClipMeta, SceneArrays, MaskArrays) {
    let mut r = NpzReader::open(dir.join("condition.npz")).unwrap();
    let depth = r
        .read_f32("depths", &[Dim::Any("T"), Dim::Any("H"), Dim::Any("W")])
        .unwrap();
    let (t, h, w) = (depth.shape[0], depth.shape[1], depth.shape[2]);
    let poses = r
        .read_f64("poses", &[Dim::Is(t), Dim::Is(4), Dim::Is(4)])
        .unwrap();
    let k = r
        .read_f64("intrinsics", &[Dim::Is(t), Dim::Is(3), Dim::Is(3)])
        .unwrap();
    let world_from_camera = (0..t)
        .map(|i| {
            let mut m = [[0.0; 4]; 4];
            for (a, row) in m.iter_mut().enumerate() {
                for (b, x) in row.iter_mut().enumerate() {
                    *x = poses.data[i * 16 + a * 4 + b];
                }
            }
            m
        })
        .collect();
    let mut intrinsics = [[0.0; 3]; 3];
    for (a, row) in intrinsics.iter_mut().enumerate() {
        for (b, x) in row.iter_mut().enumerate() {
            *x = k.data[a * 3 + b];
        }
    }
    let meta = ClipMeta {
        format: FORMAT_V1.into(),
        name: "pi3_room".into(),
        fps: 30.0,
        frames: t,
        depth_size: [w, h],
        image_size: [w, h],
        joint_names: BODY_JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        keypoint_joints: vec![],
        frames_dir: None,
        video: None,
    };
    let scene = SceneArrays {
        depth: depth.data,
        conf: None,
        world_from_camera,
        intrinsics,
    };
    (
        meta,
        scene,
        MaskArrays {
            person: vec![0; t * w * h],
        },
    )
}

#[test]
fn room_floor_walls_and_up_axis() {
    let Some(dir) = room_dir() else {
        eprintln!("skipped: ../shared/reference/pi3_room is not beside the project");
        return;
    };
    let (meta, scene, masks) = room_scene(&dir);
    let cloud = background_points(&meta, &scene, &masks, &PointOptions::default());
    let fit = fit_primitives(&cloud, camera_up(&scene), &FitOptions::default());
    let angle = fit
        .up
        .dot(&Vector3::z())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    let floor: Vec<_> = fit
        .primitives
        .polygons
        .iter()
        .filter(|p| p.kind == SurfaceKind::Ground)
        .collect();
    let walls: Vec<_> = fit
        .primitives
        .polygons
        .iter()
        .filter(|p| p.kind == SurfaceKind::Wall && p.area() >= 1.0)
        .collect();
    println!(
        "pi3_room: {} points (voxel {:.3} m), {} regions, {} polygons; up error {angle:.2}°; floor areas {:?} m²; walls ≥ 1 m²: {:?}",
        cloud.points.len(),
        cloud.voxel,
        fit.regions.len(),
        fit.primitives.polygons.len(),
        floor
            .iter()
            .map(|p| (p.area() * 100.0).round() / 100.0)
            .collect::<Vec<_>>(),
        walls
            .iter()
            .map(|p| (p.area() * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    // The picture: polygons over frame 0, and a top-down map.
    if let Ok(rgb) = image::open(dir.join("rgb/0.png")) {
        let mut frame = rgb.to_rgb8();
        let m = Matrix4::from_fn(|r, c| scene.world_from_camera[0][r][c]);
        let k = Matrix3::from_fn(|r, c| scene.intrinsics[r][c]);
        overlay_on_frame(&mut frame, &fit.primitives, &m, &k, None);
        let ef = ExportFrame::new(
            fit.up,
            fit.ground_offset,
            Vector3::x(),
            Point3::origin(),
            1.0,
        );
        let map = top_down(&fit.primitives, &ef, frame.height());
        let out = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/pi3_room_polygons.png");
        side_by_side(&frame, &map).save(&out).unwrap();
        println!("picture: {}", out.display());
    }
    assert!(angle < 3.0, "up axis off by {angle}°");
    let floor_area: f64 = floor.iter().map(|p| p.area()).sum();
    assert!(
        floor_area > 2.5,
        "floor polygons cover only {floor_area} m²"
    );
    assert!(walls.len() >= 2, "{} main walls", walls.len());
    // Walls are vertical and the floor sits below the cameras.
    for wall in &walls {
        assert!(wall.normal().z.abs() < 0.26);
    }
    let cam_z = scene.world_from_camera[0][2][3];
    assert!(floor.iter().all(|f| f.origin.z < cam_z - 0.5));
}
