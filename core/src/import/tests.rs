//! Tests of the importers on the real SAM 3D Body outputs and π³ room in `../shared/reference`
//! (skipped with a line when absent) and on arrays of the documented layouts.

use std::path::{Path, PathBuf};

use nalgebra::Point3;

use super::*;
use crate::npz::{Compression, NpzWriter};
use crate::skeleton::{BODY_JOINT_NAMES, VertexPart};

fn reference(folder: &str) -> Option<PathBuf> {
    let base = match std::env::var_os("MESHMIMIC_REFERENCE") {
        Some(r) => PathBuf::from(r),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference"),
    };
    let dir = base.join(folder);
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: {} is absent", dir.display());
        None
    }
}

/// The four real outputs (1920×890 image) and the MHR mesh faces.
fn real_people() -> Option<(Vec<Sam3dPerson>, Vec<[u32; 3]>, PathBuf)> {
    let dir = reference("sam3d_body")?;
    let people = (0..4)
        .map(|i| sam3d::read_person(&dir.join(format!("img_subj0{i}.npz"))).unwrap())
        .collect();
    let faces = sam3d::read_faces(&dir.join("mhr_lod1_topology.ply")).unwrap();
    Some((people, faces, dir))
}

const CENTRE: [f64; 2] = [960.0, 445.0];

#[test]
fn real_keypoints_reproject_within_a_hundredth_of_a_pixel() {
    let Some((people, _, _)) = real_people() else {
        return;
    };
    for p in &people {
        assert_eq!(p.vertices.len(), sam3d::MHR_VERTICES);
        assert_eq!(p.focal, None, "these files carry no focal_length");
        let (f, rms) = sam3d::fit_focal(p, CENTRE);
        assert!(
            (f - 2535.27).abs() < 0.05,
            "{}: fitted focal {f}",
            p.path.display()
        );
        assert!(rms < 0.01, "{}: RMS {rms} px", p.path.display());
        // The focal length the README states reprojects them too; a wrong one does not.
        assert!(sam3d::reprojection_rms(p, 2535.27, CENTRE) < 0.01);
        assert!(sam3d::reprojection_rms(p, 2535.27 * 1.01, CENTRE) > 1.0);
    }
}

#[test]
fn derived_joints_lie_inside_the_real_meshes() {
    let Some((people, faces, _)) = real_people() else {
        return;
    };
    assert_eq!(faces.len(), 36_874);
    for p in &people {
        let pts: Vec<Point3<f64>> = p
            .vertices
            .iter()
            .map(|v| Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
            .collect();
        let joints = sam3d::derive_joints(&p.keypoints_3d);
        assert_eq!(joints.len(), sam3d::joint_names().len());
        for (j, name) in BODY_JOINT_NAMES.iter().enumerate() {
            let w = winding_number(&Point3::from(joints[j]), &pts, &faces);
            assert!(
                w > 0.5,
                "{}: joint {name} is outside the mesh (winding number {w:.2})",
                p.path.display()
            );
        }
        // A point beside the body is outside: the test can fail.
        let beside = Point3::from(joints[0]) + nalgebra::Vector3::new(1.0, 0.0, 0.0);
        assert!(winding_number(&beside, &pts, &faces).abs() < 0.5);
        // Adult proportions, whatever the pose: leg (hip–knee–ankle) 0.7–1.1 m, upper arm
        // 0.2–0.4 m.
        let d = |a: usize, b: usize| {
            (nalgebra::Vector3::from(joints[a]) - nalgebra::Vector3::from(joints[b])).norm()
        };
        let leg = d(1, 4) + d(4, 7);
        assert!((0.7..1.1).contains(&leg), "leg {leg:.2} m");
        assert!(
            (0.2..0.4).contains(&d(16, 18)),
            "upper arm {:.2} m",
            d(16, 18)
        );
    }
}

#[test]
fn contact_parts_are_soles_and_hands_of_the_right_side() {
    let Some((people, faces, _)) = real_people() else {
        return;
    };
    for p in &people {
        let parts = sam3d::vertex_parts(&p.vertices, &faces, &p.keypoints_3d);
        let count = |part: VertexPart| parts.iter().filter(|&&l| l == part as u8).count();
        for part in [
            VertexPart::LeftFoot,
            VertexPart::RightFoot,
            VertexPart::LeftHand,
            VertexPart::RightHand,
        ] {
            assert!(
                count(part) > 50,
                "{}: {part:?} has {} vertices",
                p.path.display(),
                count(part)
            );
        }
        // Sole vertices lie near the heel/toe keypoints' side of the body, below the ankle,
        // and on the correct side: nearer the same side's ankle than the other's.
        for (part, own, other) in [
            (VertexPart::LeftFoot, 13, 14),
            (VertexPart::RightFoot, 14, 13),
        ] {
            for (i, &l) in parts.iter().enumerate() {
                if l != part as u8 {
                    continue;
                }
                let v = nalgebra::Vector3::new(
                    f64::from(p.vertices[i][0]),
                    f64::from(p.vertices[i][1]),
                    f64::from(p.vertices[i][2]),
                );
                let d_own = (v - nalgebra::Vector3::from(p.keypoints_3d[own])).norm();
                let d_other = (v - nalgebra::Vector3::from(p.keypoints_3d[other])).norm();
                assert!(d_own < d_other && d_own < 0.3, "{part:?} vertex {i}");
            }
        }
    }
}

#[test]
fn smplx_topology_through_the_real_mapping_has_10475_vertices() {
    let Some((people, faces, dir)) = real_people() else {
        return;
    };
    let mapping = sam3d::read_mapping(&dir.join("mhr2smplx_mapping.npz"), faces.len()).unwrap();
    let v = mapping.apply(&people[0].vertices, &faces);
    assert_eq!(v.len(), sam3d::SMPLX_VERTICES);
    // Each mapped vertex lies on its MHR triangle: within the mesh's extent, near a vertex.
    let lo = people[0].vertices.iter().fold([f32::INFINITY; 3], |a, p| {
        std::array::from_fn(|k| a[k].min(p[k]))
    });
    let hi = people[0]
        .vertices
        .iter()
        .fold([f32::NEG_INFINITY; 3], |a, p| {
            std::array::from_fn(|k| a[k].max(p[k]))
        });
    for p in &v {
        for k in 0..3 {
            assert!(p[k] >= lo[k] - 1e-4 && p[k] <= hi[k] + 1e-4);
        }
    }
    // A mapping naming a triangle past the mesh is refused.
    let e = sam3d::read_mapping(&dir.join("mhr2smplx_mapping.npz"), 100).unwrap_err();
    assert!(e.to_string().contains("triangle_ids"), "{e}");
}

/// One frame's detections for the tracking tests: (box, 2D keypoints).
type Dets = Vec<([f64; 4], Vec<[f64; 2]>)>;

/// Detections from boxes (keypoints: the box's four corners).
fn seen(boxes: &[Vec<[f64; 4]>]) -> Vec<Dets> {
    boxes
        .iter()
        .map(|f| {
            f.iter()
                .map(|b| {
                    (
                        *b,
                        vec![[b[0], b[1]], [b[2], b[1]], [b[0], b[3]], [b[2], b[3]]],
                    )
                })
                .collect()
        })
        .collect()
}

fn track_boxes(
    dets: &[Dets],
    targets: &[Option<[f64; 4]>],
    first: Option<usize>,
) -> Vec<Option<usize>> {
    let frames: Vec<Vec<sam3d::Seen<'_>>> = dets
        .iter()
        .map(|f| {
            f.iter()
                .map(|(b, k)| sam3d::Seen {
                    bbox: *b,
                    keypoints: k,
                })
                .collect()
        })
        .collect();
    sam3d::track(&frames, targets, first)
}

#[test]
fn tracking_follows_the_target_box_and_reports_absence() {
    let a = [0.0, 0.0, 10.0, 10.0];
    let b = [50.0, 0.0, 60.0, 10.0];
    let boxes = vec![vec![b, a], vec![a, b], vec![b], vec![]];
    // Following person "a" by its mask box, then by the previous choice.
    let targets = vec![Some(a), None, None, None];
    assert_eq!(
        track_boxes(&seen(&boxes), &targets, None),
        vec![Some(1), Some(0), None, None]
    );
    // Without targets: the largest detection first.
    let big = [0.0, 0.0, 30.0, 30.0];
    let boxes = vec![vec![a, big], vec![[1.0, 1.0, 31.0, 31.0], a]];
    assert_eq!(
        track_boxes(&seen(&boxes), &[None, None], None),
        vec![Some(1), Some(0)]
    );
    assert_eq!(
        track_boxes(&seen(&boxes), &[None, None], Some(0)),
        vec![Some(0), Some(1)]
    );
}

#[test]
fn tracking_keeps_the_person_when_two_cross_by_their_keypoints() {
    // Two people in one box (they cross): the same boxes, but person 1's keypoints stay
    // where the tracked person's were; listed first, person 0's keypoints are elsewhere.
    let b = [0.0, 0.0, 100.0, 200.0];
    let here = vec![[10.0, 10.0], [20.0, 150.0]];
    let there = vec![[80.0, 20.0], [90.0, 180.0]];
    let dets = vec![
        vec![(b, here.clone())],
        vec![(b, there.clone()), (b, here.clone())],
        vec![(b, here), (b, there)],
    ];
    assert_eq!(
        track_boxes(&dets, &[None, None, None], None),
        vec![Some(0), Some(1), Some(0)]
    );
}

/// Writes a π³ output npz with a batch dimension of 1, from camera-frame points.
fn write_pi3(path: &Path, local: &[f32], poses: &[f32], n: usize, h: usize, w: usize) {
    let mut z = NpzWriter::create(path).unwrap();
    z.write("local_points", &[1, n, h, w, 3], local, Compression::Stored)
        .unwrap();
    z.write("camera_poses", &[1, n, 4, 4], poses, Compression::Stored)
        .unwrap();
    let conf = vec![2.0f32; n * h * w];
    z.write("conf", &[1, n, h, w, 1], &conf, Compression::Stored)
        .unwrap();
    z.finish().unwrap();
}

/// The π³ room's 8 frames (434×350): per-frame K, metric depth (0 = invalid), poses.
struct Room {
    k: Vec<f64>,
    depth: Vec<f32>,
    poses: Vec<f32>,
}

impl Room {
    const N: usize = 8;
    const H: usize = 350;
    const W: usize = 434;

    fn read(dir: &Path) -> Room {
        let mut r = crate::npz::NpzReader::open(dir.join("condition.npz")).unwrap();
        let dims = |a: usize, b: usize, c: usize| {
            [
                crate::npz::Dim::Is(a),
                crate::npz::Dim::Is(b),
                crate::npz::Dim::Is(c),
            ]
        };
        Room {
            k: r.read_f64("intrinsics", &dims(Self::N, 3, 3)).unwrap().data,
            depth: r
                .read_f32("depths", &dims(Self::N, Self::H, Self::W))
                .unwrap()
                .data,
            poses: r.read_f32("poses", &dims(Self::N, 4, 4)).unwrap().data,
        }
    }

    /// As π³'s output npz: camera-frame points from depth and K; invalid pixels at depth
    /// `holes` (π³ has no invalid pixels), or 0 when `None`.
    fn write_as_pi3(&self, out: &Path, holes: Option<f32>) {
        let (n, h, w) = (Self::N, Self::H, Self::W);
        let mut local = Vec::with_capacity(n * h * w * 3);
        for t in 0..n {
            let kk = &self.k[t * 9..t * 9 + 9];
            for v in 0..h {
                for u in 0..w {
                    let z = match (self.depth[(t * h + v) * w + u], holes) {
                        (z, Some(far)) if z.is_nan() || z <= 0.0 => far,
                        (z, _) => z,
                    };
                    let x = (u as f64 - kk[2]) / kk[0] * f64::from(z);
                    let y = (v as f64 - kk[5]) / kk[4] * f64::from(z);
                    local.extend([x as f32, y as f32, z]);
                }
            }
        }
        write_pi3(out, &local, &self.poses, n, h, w);
    }
}

#[test]
fn pi3_intrinsics_are_recovered_from_the_rays_of_the_real_room() {
    let Some(dir) = reference("pi3_room") else {
        return;
    };
    // The room's metric depth, K and poses, turned into π³'s output layout.
    let room = Room::read(&dir);
    let (k, depth, poses) = (&room.k, &room.depth, &room.poses);
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("pi3.npz");
    room.write_as_pi3(&path, None);
    let out = pi3::read_pi3(&path).unwrap();
    assert_eq!(out.size, [434, 350]);
    assert_eq!(out.frames, 8);
    for (a, b) in [
        (out.intrinsics[0][0], k[0]),
        (out.intrinsics[1][1], k[4]),
        (out.intrinsics[0][2], k[2]),
        (out.intrinsics[1][2], k[5]),
    ] {
        assert!((a - b).abs() < 0.05, "recovered {a}, true {b}");
    }
    assert_eq!(
        out.depth[(350 / 2) * 434 + 200],
        depth[(350 / 2) * 434 + 200]
    );
    assert!((out.cam_to_world[3][0][3] - f64::from(poses[3 * 16 + 3])).abs() < 1e-9);
}

#[test]
fn pi3_input_size_matches_its_loader() {
    // Sizes computed with π³'s own load_images_as_tensor arithmetic.
    assert_eq!(pi3::pi3_input_size(1920, 1080), [672, 378]);
    assert_eq!(pi3::pi3_input_size(1280, 720), [672, 378]);
    assert_eq!(pi3::pi3_input_size(1080, 1920), [378, 672]);
    assert_eq!(pi3::pi3_input_size(640, 480), [574, 434]);
}

#[test]
fn pi3_shapes_that_disagree_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("pi3.npz");
    let mut z = NpzWriter::create(&path).unwrap();
    z.write(
        "local_points",
        &[2, 4, 5, 3],
        &vec![1.0f32; 120],
        Compression::Stored,
    )
    .unwrap();
    z.write(
        "camera_poses",
        &[3, 4, 4],
        &[0.0f32; 48],
        Compression::Stored,
    )
    .unwrap();
    z.finish().unwrap();
    let e = pi3::read_pi3(&path).unwrap_err().to_string();
    assert!(
        e.contains("camera_poses") && e.contains("(2, 4, 4)") && e.contains("[3, 4, 4]"),
        "{e}"
    );
}

/// A palette PNG with these ids.
fn write_palette_png(path: &Path, ids: &[u8], w: usize, h: usize) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    let mut palette = vec![0u8; 768];
    for i in 0..256 {
        palette[i * 3] = (i * 37 % 256) as u8;
    }
    enc.set_palette(palette);
    let mut wr = enc.write_header().unwrap();
    wr.write_image_data(ids).unwrap();
}

#[test]
fn sam2_palette_masks_give_object_ids_in_both_layouts() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (8, 6);
    // Object 1 on the left half, object 2 in the bottom-right corner.
    let frame = |t: usize| -> Vec<u8> {
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if x < 4 && y >= t {
                    1
                } else if x >= 6 && y >= 4 {
                    2
                } else {
                    0
                }
            })
            .collect()
    };
    let flat = tmp.path().join("flat");
    std::fs::create_dir_all(&flat).unwrap();
    for t in 0..3 {
        write_palette_png(&flat.join(format!("{t:05}.png")), &frame(t), w, h);
    }
    let per_obj = tmp.path().join("per_obj");
    for (id, name) in [(1u8, "001"), (2, "002")] {
        let d = per_obj.join(name);
        std::fs::create_dir_all(&d).unwrap();
        for t in 0..3 {
            let bin: Vec<u8> = frame(t).iter().map(|&v| u8::from(v == id)).collect();
            write_palette_png(&d.join(format!("{t:05}.png")), &bin, w, h);
        }
    }
    let a = sam2::read_masks(&flat, 3, [w, h]).unwrap();
    let b = sam2::read_masks(&per_obj, 3, [w, h]).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.objects.keys().copied().collect::<Vec<_>>(), vec![1, 2]);
    assert_eq!(a.labels[..w * h], frame(0)[..]);
    let (bbox, count) = a.objects[&1][2].unwrap();
    assert_eq!(bbox, [0.0, 2.0, 4.0, 6.0]);
    assert_eq!(count, 16);
    // Resampled to half resolution: nearest pixel centres.
    let half = sam2::read_masks(&flat, 3, [4, 3]).unwrap();
    assert_eq!(&half.labels[..4], &[1, 1, 0, 0]);
    assert_eq!(&half.labels[8..12], &[1, 1, 0, 2]);
    // A frame missing is named.
    std::fs::remove_file(flat.join("00001.png")).unwrap();
    let e = sam2::read_masks(&flat, 3, [w, h]).unwrap_err().to_string();
    assert!(e.contains("frame 1 missing"), "{e}");
}

/// Black RGB PNG frames of a size.
fn blank_frames(dir: &Path, n: usize, [w, h]: [u32; 2]) {
    std::fs::create_dir_all(dir).unwrap();
    let img = image::RgbImage::new(w, h);
    for i in 0..n {
        img.save(dir.join(format!("{i:05}.png"))).unwrap();
    }
}

#[test]
fn real_outputs_import_as_a_clip_with_the_mhr_mesh_and_smplx_topology() {
    let (Some((_, faces, sam_dir)), Some(room)) = (real_people(), reference("pi3_room")) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // The 1920×890 image SAM 3D Body saw, the room's cameras, one real person per frame.
    blank_frames(&tmp.path().join("frames"), 8, [1920, 890]);
    Room::read(&room).write_as_pi3(&tmp.path().join("pi3.npz"), Some(12.0));
    let sam = tmp.path().join("sam3d");
    std::fs::create_dir_all(&sam).unwrap();
    for t in 0..8 {
        std::fs::copy(
            sam_dir.join("img_subj00.npz"),
            sam.join(format!("{t:06}_00.npz")),
        )
        .unwrap();
    }
    let opts = ImportOptions {
        video: tmp.path().join("frames"),
        fps: Some(30.0),
        pi3: tmp.path().join("pi3.npz"),
        masks: None,
        sam3d: sam.clone(),
        faces: Some(sam_dir.join("mhr_lod1_topology.ply")),
        ..Default::default()
    };
    let out = tmp.path().join("clip");
    let report = import_clip(&opts, &out, &mut |_, _| {}).unwrap();
    assert_eq!(report.frames, 8);
    assert_eq!(report.vertices, sam3d::MHR_VERTICES);
    assert!(report.keypoint_rms_px < 0.01, "{report:?}");
    assert!((report.focal_sam3d_px - 2535.27).abs() < 0.05);
    assert!(report.frames_without_person.is_empty());
    let clip = crate::bundle::read_bundle(&out).unwrap();
    assert_eq!(clip.meta.depth_size, [434, 350]);
    assert_eq!(clip.meta.image_size, [1920, 890]);
    assert_eq!(clip.human.faces.len(), faces.len());
    // Without masks, the mask is the mesh's silhouette: inside the person's box (scaled to
    // depth resolution) and not empty.
    let [dw, dh] = clip.meta.depth_size;
    let on: Vec<usize> = (0..dw * dh)
        .filter(|&i| clip.masks.person[i] == 1)
        .collect();
    assert!(on.len() > 100, "{} mask pixels", on.len());
    // The bundle's joints are the derived joints in the camera frame: the pelvis is inside
    // the bundle's own mesh in every frame.
    let nv = clip.human.num_vertices;
    let nj = clip.meta.joint_names.len();
    let pts: Vec<Point3<f64>> = clip.human.vertices[..nv * 3]
        .chunks_exact(3)
        .map(|c| Point3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])))
        .collect();
    let pelvis = &clip.human.joints[..3];
    let p = Point3::new(
        f64::from(pelvis[0]),
        f64::from(pelvis[1]),
        f64::from(pelvis[2]),
    );
    assert!(winding_number(&p, &pts, &clip.human.faces) > 0.5);
    assert_eq!(nj, sam3d::joint_names().len());
    let parts = clip.human.vertex_part.as_ref().unwrap();
    assert!(parts.contains(&1) && parts.contains(&4));

    // SMPL-X topology through the real mapping (faces from a stand-in: the SMPL-X model
    // with its faces is licence-gated and not here).
    let smplx_faces: Vec<i32> = (0..(sam3d::SMPLX_VERTICES - 2) as i32)
        .flat_map(|i| [i, i + 1, i + 2])
        .collect();
    let faces_path = tmp.path().join("smplx_faces.npz");
    let mut z = NpzWriter::create(&faces_path).unwrap();
    z.write(
        "f",
        &[sam3d::SMPLX_VERTICES - 2, 3],
        &smplx_faces,
        Compression::Stored,
    )
    .unwrap();
    z.finish().unwrap();
    let opts = ImportOptions {
        smplx: Some(SmplxTopology {
            mapping: sam_dir.join("mhr2smplx_mapping.npz"),
            faces: Some(faces_path),
        }),
        ..opts
    };
    let out2 = tmp.path().join("clip_smplx");
    let report = import_clip(&opts, &out2, &mut |_, _| {}).unwrap();
    assert_eq!(report.vertices, sam3d::SMPLX_VERTICES);
    let clip2 = crate::bundle::read_bundle(&out2).unwrap();
    assert_eq!(clip2.human.num_vertices, 10_475);
    // Same joints either way: they come from the keypoints, not the topology.
    assert_eq!(clip2.human.joints, clip.human.joints);

    // Without SMPL-X's faces: MHR's clustered onto the SMPL-X vertices.
    let opts = ImportOptions {
        smplx: Some(SmplxTopology {
            mapping: sam_dir.join("mhr2smplx_mapping.npz"),
            faces: None,
        }),
        ..opts
    };
    let out3 = tmp.path().join("clip_smplx_derived");
    let report = import_clip(&opts, &out3, &mut |_, _| {}).unwrap();
    assert!(
        report.warnings.iter().any(|w| w.contains("clustered")),
        "{:?}",
        report.warnings
    );
    let clip3 = crate::bundle::read_bundle(&out3).unwrap();
    assert_eq!(clip3.human.num_vertices, 10_475);
    assert!(
        clip3.human.faces.len() > 15_000,
        "{} faces",
        clip3.human.faces.len()
    );
}

#[test]
fn smplx_faces_derived_from_mhr_make_a_closed_body() {
    let Some((people, faces, dir)) = real_people() else {
        return;
    };
    let mapping = sam3d::read_mapping(&dir.join("mhr2smplx_mapping.npz"), faces.len()).unwrap();
    let p = &people[0];
    let derived = mapping.derived_faces(&p.vertices, &faces);
    let verts = mapping.apply(&p.vertices, &faces);
    let pts: Vec<Point3<f64>> = verts
        .iter()
        .map(|v| Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
        .collect();
    let used: std::collections::HashSet<u32> = derived.iter().flatten().copied().collect();
    println!(
        "derived {} faces over {} of {} SMPL-X vertices",
        derived.len(),
        used.len(),
        verts.len()
    );
    // Measured: 15 869 faces over 7 822 vertices; the others lie where SMPL-X is denser than
    // MHR (face, hands): they keep their places but join no triangle.
    assert!(used.len() as f64 > 0.7 * verts.len() as f64);
    // The body's joints are inside the derived mesh as they are inside MHR's; outside is out.
    let joints = sam3d::derive_joints(&p.keypoints_3d);
    for j in [0, 4, 5, 12, 16, 18] {
        let w = winding_number(&Point3::from(joints[j]), &pts, &derived);
        assert!(w > 0.9, "joint {j}: winding number {w:.3}");
    }
    let beside = Point3::from(joints[0]) + nalgebra::Vector3::new(1.0, 0.0, 0.0);
    assert!(winding_number(&beside, &pts, &derived).abs() < 0.1);
}

/// Generalised winding number of `p` with respect to a closed triangle mesh (1 inside, 0
/// outside), by the solid-angle sum of Van Oosterom and Strackee.
fn winding_number(p: &Point3<f64>, points: &[Point3<f64>], faces: &[[u32; 3]]) -> f64 {
    let mut total = 0.0;
    for f in faces {
        let [a, b, c] = f.map(|i| points[i as usize] - p);
        let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
        let num = a.dot(&b.cross(&c));
        let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
        total += 2.0 * num.atan2(den);
    }
    total / (4.0 * std::f64::consts::PI)
}
