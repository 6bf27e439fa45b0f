//! The recording both recording tests (`mcap.rs`, `rrd.rs`) write.
#![allow(clippy::unwrap_used, reason = "tests")]

use std::path::Path;

use meshmimic_core::export::mcap::{
    CameraFrame, HumanTrack, Intrinsics, LinkGeom, LinkShape, Pose, Recording, RetargetEnergy,
    RobotTrack,
};
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::recon::solver::{Losses, Snapshot};
use nalgebra::Point3;

/// Frames in the fixture.
pub const T: usize = 5;
/// Its frame rate.
pub const FPS: f64 = 30.0;

pub fn quat_z(angle: f64) -> [f64; 4] {
    [(angle / 2.0).cos(), 0.0, 0.0, (angle / 2.0).sin()]
}

/// A small recording of every kind of data, with its two frame images (a PNG at frame 0, a
/// JPEG at frame 1, the rest without) written into `dir`: a human quad sliding along x,
/// a three-body robot with a sphere, a capsule and a box, a two-triangle floor, contact
/// bands (left foot 0-1 and 3-4, right foot 2-4, left hand 2, right hand never), and the
/// solvers' per-iteration losses (4 alignment and 9 consistency iterations) and per-frame
/// retarget energies that only `recording.rrd` holds.
pub fn recording(dir: &Path) -> Recording {
    let png = dir.join("000000.png");
    image::RgbImage::from_fn(4, 3, |x, y| image::Rgb([x as u8 * 60, y as u8 * 80, 7]))
        .save(&png)
        .unwrap();
    // Not decoded by the writer: embedded as is.
    let jpg = dir.join("000001.JPG");
    std::fs::write(&jpg, [0xff, 0xd8, 0xff, 0xe0, 1, 2, 3, 0xff, 0xd9]).unwrap();
    let cameras = (0..T)
        .map(|t| CameraFrame {
            pose: Pose {
                position: [0.1 * t as f64, -3.0, 1.5],
                quat_wxyz: quat_z(0.1 * t as f64),
            },
            image: match t {
                0 => Some(png.clone()),
                1 => Some(jpg.clone()),
                _ => None,
            },
        })
        .collect();
    let human = HumanTrack {
        faces: vec![[0, 1, 2], [1, 3, 2]],
        vertices: (0..T)
            .map(|t| {
                let dx = 0.05 * t as f32;
                vec![
                    [dx, 0.0, 0.0],
                    [dx + 0.1, 0.0, 0.0],
                    [dx, 0.0, 1.7],
                    [dx + 0.1, 0.0, 1.7],
                ]
            })
            .collect(),
    };
    let robot = RobotTrack {
        body_names: vec!["pelvis".into(), "thigh".into(), "shin".into()],
        parents: vec![None, Some(0), Some(1)],
        poses: (0..T)
            .map(|t| {
                let x = 0.02 * t as f64;
                vec![
                    Pose {
                        position: [x, 0.0, 0.8],
                        quat_wxyz: quat_z(0.05 * t as f64),
                    },
                    Pose {
                        position: [x, 0.1, 0.6],
                        quat_wxyz: [1.0, 0.0, 0.0, 0.0],
                    },
                    Pose {
                        position: [x, 0.1, 0.3],
                        quat_wxyz: [1.0, 0.0, 0.0, 0.0],
                    },
                ]
            })
            .collect(),
        geoms: vec![
            LinkGeom {
                body: 0,
                pose: Pose::IDENTITY,
                shape: LinkShape::Sphere { radius: 0.1 },
            },
            LinkGeom {
                body: 1,
                pose: Pose {
                    position: [0.0, 0.0, -0.1],
                    quat_wxyz: [1.0, 0.0, 0.0, 0.0],
                },
                shape: LinkShape::Capsule {
                    radius: 0.05,
                    length: 0.2,
                },
            },
            LinkGeom {
                body: 2,
                pose: Pose::IDENTITY,
                shape: LinkShape::Box {
                    size: [0.1, 0.2, 0.05],
                },
            },
        ],
    };
    Recording {
        clip: "synthetic".into(),
        fps: FPS,
        frames: T,
        terrain: TriangleMesh {
            vertices: vec![
                Point3::new(-1.0, -1.0, 0.0),
                Point3::new(1.0, -1.0, 0.0),
                Point3::new(1.0, 1.0, 0.0),
                Point3::new(-1.0, 1.0, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
        },
        scene_points: (0..7)
            .map(|i| [i as f32 * 0.25, -(i as f32) * 0.5, 0.125])
            .collect(),
        cameras,
        human: Some(human),
        robot: Some(robot),
        // Left foot: frames 0-1 and 3-4; right foot 2-4; left hand 2; right hand never.
        contacts: [
            [true, false, false, false],
            [true, false, false, false],
            [false, true, true, false],
            [true, true, false, false],
            [true, true, false, false],
        ]
        .map(meshmimic_core::skeleton::ContactState)
        .to_vec(),
        intrinsics: Some(Intrinsics {
            focal: [5.0, 5.0],
            principal: [2.0, 1.5],
            resolution: [4, 3],
        }),
        alignment: snapshots(4, 10.0),
        consistency: snapshots(9, 5.0),
        retarget: (0..T)
            .map(|t| RetargetEnergy {
                laplacian: 0.01 * t as f64,
                slack: 0.0,
                iterations: 3 + t,
            })
            .collect(),
    }
}

/// `n` solver iterations whose losses fall as `scale / i`.
pub fn snapshots(n: usize, scale: f64) -> Vec<Snapshot> {
    (1..=n)
        .map(|i| {
            let v = scale / i as f64;
            Snapshot {
                iteration: i,
                losses: Losses {
                    j2d: v,
                    depth: 2.0 * v,
                    contact: 0.1 * v,
                    penetration: 0.0,
                    smooth: 0.5 * v,
                    foot_snap: 0.2 * v,
                    still: 0.0,
                    total: 3.8 * v,
                },
                alpha: 1.0 + 0.01 * i as f64,
                accepted: true,
                converged: i == n,
                damping: 1e-3,
            }
        })
        .collect()
}
