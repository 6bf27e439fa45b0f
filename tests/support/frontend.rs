//! Shared by the import and studio tests: a synthetic clip's frames and front-end arrays
//! written in the tools' own output layouts — π³'s `local_points`/`camera_poses`/`conf`
//! with the batch dimension, SAM2's palette PNGs at video resolution, SAM 3D Body's
//! per-person npz with its own camera (another focal length, the principal point at the
//! image centre) and a decoy person 2 m to the side.

#![allow(dead_code, reason = "each test uses part of it")]

use std::path::Path;

use meshmimic_core::bundle::Clip;
use meshmimic_core::import::sam3d::{MHR70, derive_joints};
use meshmimic_core::npz::{Compression, NpzWriter};
use meshmimic_core::skeleton::joint;

/// SAM 3D Body's camera in this test: 20 % longer focal length than the clip's, principal
/// point at the image centre.
pub const SAM_FOCAL_FACTOR: f64 = 1.2;
/// The person's SAM2 object id; a distractor is object 1.
pub const PERSON_ID: u8 = 2;
/// Frames where SAM 3D Body misses the person.
pub const MISSED: [usize; 3] = [10, 11, 12];

pub fn npy_bytes_i32(shape: &[usize], data: &[i32]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!(
        "{{'descr': '<i4', 'fortran_order': False, 'shape': ({},), }}",
        dims.join(", ")
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for v in data {
        out.extend(v.to_le_bytes());
    }
    out
}

pub fn write_palette_png(path: &Path, ids: &[u8], w: usize, h: usize) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    let mut palette = vec![0u8; 768];
    for i in 0..256 {
        palette[i * 3] = (i * 53 % 256) as u8;
        palette[i * 3 + 1] = (i * 97 % 256) as u8;
    }
    enc.set_palette(palette);
    enc.write_header().unwrap().write_image_data(ids).unwrap();
}

/// K at image resolution from the bundle's depth-resolution K (DESIGN.md: rows scaled).
pub fn image_k(clip: &Clip) -> [[f64; 3]; 3] {
    let k = clip.scene.intrinsics;
    let sx = clip.meta.image_size[0] as f64 / clip.meta.depth_size[0] as f64;
    let sy = clip.meta.image_size[1] as f64 / clip.meta.depth_size[1] as f64;
    [
        [k[0][0] * sx, 0.0, k[0][2] * sx],
        [0.0, k[1][1] * sy, k[1][2] * sy],
        [0.0, 0.0, 1.0],
    ]
}

/// π³'s output for the clip: camera-frame points from depth and K (invalid pixels at z = 0),
/// poses, confidence, world points; batch dimension 1.
pub fn write_pi3(clip: &Clip, path: &Path) {
    let [w, h] = clip.meta.depth_size;
    let t = clip.meta.frames;
    let k = clip.scene.intrinsics;
    let mut local = Vec::with_capacity(t * h * w * 3);
    let mut world = Vec::with_capacity(t * h * w * 3);
    for f in 0..t {
        let m = clip.scene.world_from_camera[f];
        for v in 0..h {
            for u in 0..w {
                let z = f64::from(clip.scene.depth[(f * h + v) * w + u]);
                let z = if z.is_finite() && z > 0.0 { z } else { 0.0 };
                let x = (u as f64 - k[0][2]) / k[0][0] * z;
                let y = (v as f64 - k[1][2]) / k[1][1] * z;
                local.extend([x as f32, y as f32, z as f32]);
                for row in &m[..3] {
                    let p = row[0] * x + row[1] * y + row[2] * z + row[3];
                    world.push(p as f32);
                }
            }
        }
    }
    let poses: Vec<f32> = clip
        .scene
        .world_from_camera
        .iter()
        .flat_map(|m| m.iter().flatten().map(|&x| x as f32))
        .collect();
    let conf = clip
        .scene
        .conf
        .clone()
        .unwrap_or_else(|| vec![1.0; t * h * w]);
    let mut z = NpzWriter::create(path).unwrap();
    z.write("points", &[1, t, h, w, 3], &world, Compression::Stored)
        .unwrap();
    z.write(
        "local_points",
        &[1, t, h, w, 3],
        &local,
        Compression::Stored,
    )
    .unwrap();
    z.write("conf", &[1, t, h, w, 1], &conf, Compression::Stored)
        .unwrap();
    z.write("camera_poses", &[1, t, 4, 4], &poses, Compression::Stored)
        .unwrap();
    z.finish().unwrap();
}

/// SAM2's masks at image resolution: the person (object 2, upsampled from the bundle's
/// depth-resolution mask) and a distractor rectangle (object 1) in the top-left corner.
pub fn write_masks(clip: &Clip, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let [dw, dh] = clip.meta.depth_size;
    let [iw, ih] = clip.meta.image_size;
    for f in 0..clip.meta.frames {
        let ids: Vec<u8> = (0..iw * ih)
            .map(|i| {
                let (u, v) = (i % iw, i / iw);
                let (x, y) = (u * dw / iw, v * dh / ih);
                if clip.masks.person[(f * dh + y) * dw + x] == 1 {
                    PERSON_ID
                } else if u < iw / 8 && v < ih / 8 {
                    1
                } else {
                    0
                }
            })
            .collect();
        write_palette_png(&dir.join(format!("{f:05}.png")), &ids, iw, ih);
    }
}

/// MHR70 keypoints (camera frame) from the bundle's 22 joints and its mesh that make the
/// importer's derivation give back the same hips, knees, ankles, shoulders, elbows, wrists,
/// neck and head; heel and toe tips 2 cm inside the sole's back and front ends.
pub fn mhr70_from_joints(j: &[[f64; 3]], verts: &[[f64; 3]], parts: &[u8]) -> Vec<[f64; 3]> {
    let mut kp = vec![j[joint::PELVIS]; MHR70];
    let at = |i: usize| nalgebra::Vector3::from(j[i]);
    for (k, ji) in [
        (9, joint::L_HIP),
        (10, joint::R_HIP),
        (11, joint::L_KNEE),
        (12, joint::R_KNEE),
        (13, joint::L_ANKLE),
        (14, joint::R_ANKLE),
        (5, joint::L_SHOULDER),
        (6, joint::R_SHOULDER),
        (7, joint::L_ELBOW),
        (8, joint::R_ELBOW),
        (62, joint::L_WRIST),
        (41, joint::R_WRIST),
        (69, joint::NECK),
    ] {
        kp[k] = j[ji];
    }
    let head = at(joint::HEAD);
    let side = (at(joint::L_SHOULDER) - at(joint::R_SHOULDER)).normalize() * 0.07;
    kp[3] = (head + side).into();
    kp[4] = (head - side).into();
    kp[0] = head.into();
    let up = (at(joint::NECK) - at(joint::PELVIS)).normalize();
    let across = (at(joint::L_HIP) - at(joint::R_HIP)).normalize() * 0.03;
    for (ankle, foot, toes, heel, label) in [
        (joint::L_ANKLE, joint::L_FOOT, [15, 16], 17, 1u8),
        (joint::R_ANKLE, joint::R_FOOT, [18, 19], 20, 2u8),
    ] {
        let ahead = at(foot) - at(ankle);
        let ahead = (ahead - up * ahead.dot(&up)).normalize();
        let sole: Vec<nalgebra::Vector3<f64>> = verts
            .iter()
            .zip(parts)
            .filter(|&(_, &p)| p == label)
            .map(|(v, _)| nalgebra::Vector3::from(*v))
            .collect();
        let by = |a: &&nalgebra::Vector3<f64>, b: &&nalgebra::Vector3<f64>| {
            a.dot(&ahead).total_cmp(&b.dot(&ahead))
        };
        let back = *sole.iter().min_by(by).unwrap();
        let front = *sole.iter().max_by(by).unwrap();
        kp[heel] = (back + up * 0.02 + ahead * 0.02).into();
        let toe = front + up * 0.02 - ahead * 0.02;
        kp[toes[0]] = (toe - across).into();
        kp[toes[1]] = (toe + across).into();
    }
    for (wrist, elbow, range) in [
        (joint::L_WRIST, joint::L_ELBOW, 42..62),
        (joint::R_WRIST, joint::R_ELBOW, 21..41),
    ] {
        let dir = (at(wrist) - at(elbow)).normalize();
        for (n, k) in range.enumerate() {
            kp[k] = (at(wrist) + dir * (0.02 + 0.004 * n as f64)).into();
        }
    }
    kp
}

/// SAM 3D Body's output folder: per frame the person (file 01) as SAM 3D Body would see it
/// with its own camera, a decoy (file 00) 2 m to the side, and faces.npy; the person is
/// missed in [`MISSED`].
pub fn write_sam3d(clip: &Clip, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let [iw, ih] = clip.meta.image_size;
    let ki = image_k(clip);
    let f_sam = ki[0][0] * SAM_FOCAL_FACTOR;
    let c_sam = [iw as f64 / 2.0, ih as f64 / 2.0];
    let v = clip.human.num_vertices;
    let nj = clip.meta.joint_names.len();
    let faces: Vec<i32> = clip
        .human
        .faces
        .iter()
        .flatten()
        .map(|&i| i as i32)
        .collect();
    std::fs::write(
        dir.join("faces.npy"),
        npy_bytes_i32(&[clip.human.faces.len(), 3], &faces),
    )
    .unwrap();
    for f in 0..clip.meta.frames {
        let verts: Vec<[f64; 3]> = clip.human.vertices[f * v * 3..(f + 1) * v * 3]
            .chunks_exact(3)
            .map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])])
            .collect();
        let joints: Vec<[f64; 3]> = clip.human.joints[f * nj * 3..(f + 1) * nj * 3]
            .chunks_exact(3)
            .map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])])
            .collect();
        // The importer's pelvis (derived from the keypoints): its pixel under the clip's
        // camera; SAM's camera places it at depth ×1.2.
        let kp = mhr70_from_joints(&joints, &verts, clip.human.vertex_part.as_ref().unwrap());
        let pel = derive_joints(&kp)[joint::PELVIS];
        let u0 = ki[0][0] * pel[0] / pel[2] + ki[0][2];
        let v0 = ki[1][1] * pel[1] / pel[2] + ki[1][2];
        let z = pel[2] * SAM_FOCAL_FACTOR;
        let cam_t = [z * (u0 - c_sam[0]) / f_sam, z * (v0 - c_sam[1]) / f_sam, z];
        for (person, offset) in [(1usize, 0.0), (0, 2.0)] {
            if person == 1 && MISSED.contains(&f) {
                continue;
            }
            let t = [cam_t[0] + offset, cam_t[1], cam_t[2]];
            let rel = |p: [f64; 3]| [p[0] - pel[0], p[1] - pel[1], p[2] - pel[2]];
            let project = |p: [f64; 3]| {
                let c = [p[0] + t[0], p[1] + t[1], p[2] + t[2]];
                [
                    f_sam * c[0] / c[2] + c_sam[0],
                    f_sam * c[1] / c[2] + c_sam[1],
                ]
            };
            let pv: Vec<f32> = verts
                .iter()
                .flat_map(|p| rel(*p))
                .map(|x| x as f32)
                .collect();
            let k3: Vec<f32> = kp.iter().flat_map(|p| rel(*p)).map(|x| x as f32).collect();
            let k2: Vec<f32> = kp
                .iter()
                .flat_map(|p| project(rel(*p)))
                .map(|x| x as f32)
                .collect();
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for p in &verts {
                let uv = project(rel(*p));
                for a in 0..2 {
                    lo[a] = lo[a].min(uv[a]);
                    hi[a] = hi[a].max(uv[a]);
                }
            }
            let bbox = [lo[0] as f32, lo[1] as f32, hi[0] as f32, hi[1] as f32];
            let mut z = NpzWriter::create(dir.join(format!("{f:06}_{person:02}.npz"))).unwrap();
            z.write("bbox", &[4], &bbox, Compression::Stored).unwrap();
            z.write("focal_length", &[], &[f_sam as f32], Compression::Stored)
                .unwrap();
            z.write("pred_keypoints_3d", &[MHR70, 3], &k3, Compression::Stored)
                .unwrap();
            z.write("pred_keypoints_2d", &[MHR70, 2], &k2, Compression::Stored)
                .unwrap();
            z.write("pred_vertices", &[v, 3], &pv, Compression::Stored)
                .unwrap();
            let t32 = t.map(|x| x as f32);
            z.write("pred_cam_t", &[3], &t32, Compression::Stored)
                .unwrap();
            z.write(
                "pred_joint_coords",
                &[127, 3],
                &vec![0.0f32; 127 * 3],
                Compression::Stored,
            )
            .unwrap();
            z.finish().unwrap();
        }
    }
}

/// The whole front-end folder as `meshmimic-frontend` lays it out: `pi3.npz`, `masks/`,
/// `sam3d/` (and the clip's own `frames/` are the video).
pub fn write_front_end(clip: &Clip, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    write_pi3(clip, &dir.join("pi3.npz"));
    write_masks(clip, &dir.join("masks"));
    write_sam3d(clip, &dir.join("sam3d"));
}
