//! Writes `recording.mcap` for an existing export folder, to measure the writer on a real
//! run before `meshmimic run` writes it itself:
//!
//! `cargo run --release -p meshmimic-core --example recording_mcap -- CLIP EXPORT_DIR [OUT]`
//!
//! Reads the clip bundle (frames, cameras, ground truth) and the export folder
//! (`human.npz`, `terrain.obj`, `motion.csv`, `report.json`). Stand-ins where the export
//! folder does not carry what the pipeline has in memory: camera poses are π³'s
//! `cam_to_world` scaled by the run's α and mapped by the ground truth's `world_from_pi3`
//! (the pipeline uses its own export frame); scene points are the ground truth's (else
//! terrain samples), decimated to 5 cm; contact state is "the G1 ankle / wrist-roll body
//! is within 8 cm of z = 0" (the pipeline has the real state). Prints the summary as JSON.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use meshmimic_core::bundle::read_bundle;
use meshmimic_core::export::mcap::{
    CameraFrame, HumanTrack, Pose, Recording, RobotTrack, voxel_decimate, write_recording_mcap,
};
use meshmimic_core::export::motion::read_motion_csv;
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::npz::NpzReader;
use meshmimic_core::robot::RobotModel;
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(clip_dir), Some(export)) = (args.first(), args.get(1)) else {
        anyhow::bail!("usage: recording_mcap CLIP EXPORT_DIR [OUT]");
    };
    let export = PathBuf::from(export);
    let out = args
        .get(2)
        .map_or_else(|| export.join("recording.mcap"), PathBuf::from);
    let t0 = Instant::now();
    let clip = read_bundle(std::path::Path::new(clip_dir))?;
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(export.join("report.json")).context("report.json")?,
    )?;
    let alpha = report["scale"].as_f64().unwrap_or(1.0);
    let fps = clip.meta.fps;

    let mut npz = NpzReader::open(export.join("human.npz"))?;
    let v = npz.read_as_any::<f32>("vertices")?;
    let f = npz.read_as_any::<i32>("faces")?;
    let nv = v.shape.get(1).copied().unwrap_or(0);
    let human = HumanTrack {
        faces: f
            .data
            .chunks_exact(3)
            .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
            .collect(),
        vertices: v
            .data
            .chunks_exact(nv * 3)
            .map(|fr| fr.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
            .collect(),
    };
    let terrain = TriangleMesh::read_obj(&export.join("terrain.obj"))?;

    let robot = RobotModel::g1();
    let motion = read_motion_csv(
        &export.join("motion.csv"),
        fps,
        robot.joints.iter().map(|j| j.name.clone()).collect(),
        robot.bodies.iter().map(|b| b.name.clone()).collect(),
    )?;
    let frames = motion.root_pos.len();
    let poses: Vec<Vec<Pose>> = (0..frames)
        .map(|t| {
            let [w, x, y, z] = motion.root_quat_wxyz[t];
            let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            robot
                .fk(
                    &Vector3::from(motion.root_pos[t]),
                    &rot,
                    &motion.joint_pos[t],
                )
                .iter()
                .map(Pose::from_isometry)
                .collect()
        })
        .collect();
    let ends = [
        "left_ankle_roll_link",
        "right_ankle_roll_link",
        "left_wrist_yaw_link",
        "right_wrist_yaw_link",
    ]
    .map(|n| robot.body_index(n));
    let contacts = poses
        .iter()
        .map(|p| {
            meshmimic_core::skeleton::ContactState(
                ends.map(|i| i.is_some_and(|i| p[i].position[2] < 0.08)),
            )
        })
        .collect();

    let world_from_pi3 = clip.ground_truth.as_ref().map_or(Matrix4::identity(), |g| {
        Matrix4::from_fn(|r, c| g.world_from_pi3[r][c])
    });
    let rw: Matrix3<f64> = world_from_pi3.fixed_view::<3, 3>(0, 0).into();
    let tw: Vector3<f64> = world_from_pi3.fixed_view::<3, 1>(0, 3).into();
    let cameras = clip
        .scene
        .world_from_camera
        .iter()
        .enumerate()
        .take(frames)
        .map(|(t, m)| {
            let m = Matrix4::from_fn(|r, c| m[r][c]);
            let rc: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
            let pc: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into();
            let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&(rw * rc)));
            let p = rw * (pc * alpha) + tw;
            CameraFrame {
                pose: Pose {
                    position: [p.x, p.y, p.z],
                    quat_wxyz: [rot.w, rot.i, rot.j, rot.k],
                },
                image: clip.frames.as_ref().and_then(|fr| fr.paths.get(t).cloned()),
            }
        })
        .collect();
    let points = match &clip.ground_truth {
        Some(g) => g.scene_points.clone(),
        None => terrain
            .sample_surface(0.05)
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
    };
    let rec = Recording {
        clip: clip.meta.name.clone(),
        fps,
        frames,
        terrain,
        scene_points: voxel_decimate(&points, 0.05),
        cameras,
        human: Some(human),
        robot: Some(RobotTrack::from_model(&robot, poses)),
        contacts,
        ..Default::default()
    };
    let t_read = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let summary = write_recording_mcap(&out, &rec)?;
    let t_write = t1.elapsed().as_secs_f64();
    println!(
        "{}",
        serde_json::json!({"summary": summary, "read_s": t_read, "write_s": t_write,
            "frames": frames, "human_vertices": nv, "scene_points": rec.scene_points.len()})
    );
    Ok(())
}
