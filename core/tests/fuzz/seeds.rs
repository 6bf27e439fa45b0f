//! Seed inputs of the fuzz run (`tests/fuzz.rs`): valid files made by the project's own
//! writers (or written here in the layout a reader expects), plus, when
//! `../shared/reference` (beside the workspace) exists, a few real third-party files.

use std::path::{Path, PathBuf};

use meshmimic_core::bundle::{
    Clip, ClipMeta, FORMAT_V1, GroundTruth, HumanArrays, MaskArrays, NamedArray, SceneArrays,
    write_bundle,
};
use meshmimic_core::export::motion::{RobotMotion, write_motion_csv};
use meshmimic_core::mesh::TriangleMesh;
use meshmimic_core::npz::{Compression, NpzWriter};
use meshmimic_core::project::{ClipStatus, Project, ProjectClip};
use meshmimic_core::recon::contacts::ContactPart;
use meshmimic_core::robot::RobotModel;
use meshmimic_core::run::{ReconEdits, RunSettings, TsdfSource};
use meshmimic_core::scene::primitives::{PrimitiveEdit, PrimitiveId};
use meshmimic_core::skeleton::BODY_JOINT_NAMES;
use nalgebra::Point3;

/// The built-in G1 description, as the app embeds it.
pub const G1_MJCF: &str = include_str!("../../../assets/robots/g1_29dof.xml");

/// One file of a seed: its name (relative, `/`-separated) and bytes.
#[derive(Clone, Debug)]
pub struct SeedFile {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// A seed: one or more files read together (a bundle, a motion with its box OBJs).
#[derive(Clone, Debug)]
pub struct Seed {
    pub label: String,
    pub files: Vec<SeedFile>,
    /// Files that exist but are not fetched (a bundle's later frames).
    pub listed: Vec<String>,
    /// Relative chance of being picked for a case.
    pub weight: u32,
}

impl Seed {
    pub fn one(label: impl Into<String>, name: impl Into<String>, bytes: Vec<u8>) -> Seed {
        Seed {
            label: label.into(),
            files: vec![SeedFile {
                name: name.into(),
                bytes,
            }],
            listed: Vec::new(),
            weight: 3,
        }
    }

    fn reference(mut self) -> Seed {
        self.weight = 1;
        self
    }
}

/// `../shared/reference` beside the workspace (or `MESHMIMIC_REFERENCE`), when present.
pub fn reference_dir() -> Option<PathBuf> {
    let base = match std::env::var_os("MESHMIMIC_REFERENCE") {
        Some(r) => PathBuf::from(r),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference"),
    };
    base.is_dir().then_some(base)
}

/// Real files under the reference folder (those present; none when it is absent).
fn reference_files(rel: &[&str]) -> Vec<(String, Vec<u8>)> {
    let Some(base) = reference_dir() else {
        return Vec::new();
    };
    rel.iter()
        .filter_map(|r| {
            let p = base.join(r);
            let bytes = std::fs::read(&p).ok()?;
            let name = p.file_name()?.to_string_lossy().into_owned();
            Some((name, bytes))
        })
        .collect()
}

fn reference_seeds(rel: &[&str]) -> Vec<Seed> {
    reference_files(rel)
        .into_iter()
        .map(|(name, bytes)| Seed::one(format!("reference {name}"), name, bytes).reference())
        .collect()
}

fn npz_bytes(write: impl FnOnce(&mut NpzWriter)) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.npz");
    let mut w = NpzWriter::create(&path).unwrap();
    write(&mut w);
    w.finish().unwrap();
    std::fs::read(&path).unwrap()
}

/// A `.npy` (format 1.0) of little-endian f32 values.
pub fn npy_f32(shape: &[usize], data: &[f32]) -> Vec<u8> {
    let shape_txt = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

// ------------------------------------------------------------------------------ bundle

const T: usize = 4;
const W: usize = 8;
const H: usize = 6;
const V: usize = 10;
const IW: usize = 16;
const IH: usize = 12;

fn rot_y(a: f64, p: [f64; 3]) -> [[f64; 4]; 4] {
    let (s, c) = a.sin_cos();
    [
        [c, 0.0, s, p[0]],
        [0.0, 1.0, 0.0, p[1]],
        [-s, 0.0, c, p[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// A small valid clip with every optional part (as `bundle/tests.rs` builds it).
fn sample_clip() -> Clip {
    let (j, k, hw) = (22, 22, H * W);
    let meta = ClipMeta {
        format: FORMAT_V1.into(),
        name: "tiny".into(),
        fps: 29.97,
        frames: T,
        depth_size: [W, H],
        image_size: [IW, IH],
        joint_names: BODY_JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        keypoint_joints: (0..k).collect(),
        frames_dir: Some("frames".into()),
        video: None,
    };
    let depth = (0..T * hw)
        .map(|i| match i % 17 {
            0 => f32::NAN,
            1 => -1.0,
            2 => 0.0,
            _ => 1.0 + i as f32 * 0.01,
        })
        .collect();
    Clip {
        meta,
        scene: SceneArrays {
            depth,
            conf: Some((0..T * hw).map(|i| (i as f32 * 0.37).sin() * 3.0).collect()),
            world_from_camera: (0..T)
                .map(|t| rot_y(0.1 * t as f64, [0.1 * t as f64, -0.2, 0.3]))
                .collect(),
            intrinsics: [[5.0, 0.0, 3.5], [0.0, 5.5, 2.5], [0.0, 0.0, 1.0]],
        },
        masks: MaskArrays {
            person: (0..T * hw).map(|i| u8::from(i % 5 == 0)).collect(),
        },
        human: HumanArrays {
            num_vertices: V,
            vertices: (0..T * V * 3).map(|i| (i as f32 * 0.013).cos()).collect(),
            faces: vec![[0, 1, 2], [2, 3, 4], [5, 6, 9], [7, 8, 9]],
            joints: (0..T * j * 3).map(|i| (i as f32 * 0.021).sin()).collect(),
            keypoints_2d: (0..T * k * 3).map(|i| (i % 13) as f32 * 1.25).collect(),
            transl: (0..T).map(|t| [0.0, 0.1 * t as f32, 2.0]).collect(),
            vertex_part: Some((0..V).map(|i| (i % 6) as u8).collect()),
            smplx_params: vec![
                NamedArray {
                    name: "betas".into(),
                    shape: vec![10],
                    data: (0..10).map(|i| i as f32 * 0.1).collect(),
                },
                NamedArray {
                    name: "body_pose".into(),
                    shape: vec![T, 21, 3],
                    data: (0..T * 63).map(|i| i as f32 * 1e-3).collect(),
                },
            ],
        },
        ground_truth: Some(GroundTruth {
            joints_world: (0..T * j * 3).map(|i| i as f32 * 0.5).collect(),
            scene_points: (0..7).map(|i| [i as f32, 0.0, -(i as f32)]).collect(),
            scale: 1.75,
            world_from_pi3: rot_y(-0.7, [1.0, 2.0, 0.0]),
        }),
        frames: None,
    }
}

/// The bundle's files as the web studio holds them: everything read whole except the
/// frames after the first, which are only listed.
fn bundle_seed(label: &str, clip: &Clip, frames: bool) -> Seed {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("clip");
    let rgb: Vec<Vec<u8>> = (0..T)
        .map(|t| {
            (0..IW * IH * 3)
                .map(|i| ((i * 7 + t * 31) % 256) as u8)
                .collect()
        })
        .collect();
    write_bundle(&dir, clip, frames.then_some(&rgb[..])).unwrap();
    let mut files = Vec::new();
    let mut listed = Vec::new();
    let mut walk = vec![(dir.clone(), String::new())];
    while let Some((d, prefix)) = walk.pop() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            let name = format!("{prefix}{}", p.file_name().unwrap().to_string_lossy());
            if p.is_dir() {
                walk.push((p, format!("{name}/")));
            } else if name.starts_with("frames/") && !name.ends_with("000000.png") {
                listed.push(name);
            } else {
                files.push(SeedFile {
                    name,
                    bytes: std::fs::read(&p).unwrap(),
                });
            }
        }
    }
    Seed {
        label: label.into(),
        files,
        listed,
        weight: 3,
    }
}

pub fn bundle() -> Vec<Seed> {
    let full = sample_clip();
    let mut minimal = sample_clip();
    minimal.scene.conf = None;
    minimal.human.vertex_part = None;
    minimal.human.smplx_params.clear();
    minimal.ground_truth = None;
    minimal.meta.frames_dir = None;
    vec![
        bundle_seed("bundle with every part", &full, true),
        bundle_seed("bundle without optional parts", &minimal, false),
    ]
}

// ------------------------------------------------------------------------------ npz

pub fn npz() -> Vec<Seed> {
    let every_dtype = npz_bytes(|w| {
        let s = Compression::Stored;
        let d = Compression::Deflate(6);
        w.write("f32", &[2, 3], &[1.5f32, -2.0, f32::NAN, 4.0, 0.0, -0.0], s)
            .unwrap();
        w.write("f64", &[3], &[std::f64::consts::PI, 1e-300, -7.0], d)
            .unwrap();
        w.write("u8", &[2, 2, 2], &(0..8).collect::<Vec<u8>>(), s)
            .unwrap();
        w.write("i32", &[4], &[i32::MIN, -1, 0, i32::MAX], d)
            .unwrap();
        w.write("u32", &[2, 1], &[0u32, u32::MAX], s).unwrap();
        w.write_scalar("scalar", 2.5f64).unwrap();
        w.write::<f32>("empty", &[0, 3], &[], d).unwrap();
        w.write_strings("names", &[3], &["pelvis", "", "épaule→ü"], s)
            .unwrap();
    });
    let mut seeds = vec![Seed::one("npz of every dtype", "every.npz", every_dtype)];
    for s in bundle().into_iter().take(1) {
        for f in s.files {
            if f.name.ends_with(".npz") {
                seeds.push(Seed::one(format!("bundle {}", f.name), f.name, f.bytes));
            }
        }
    }
    for s in asap() {
        if s.weight > 1 {
            seeds.push(s);
        }
    }
    seeds.extend(reference_seeds(&[
        "motions/asap_video_smpl/g1_23dof/video_CR7_level1_filter_amass.npz",
        "motions/asap_video_smpl/smpl/video_side_jump_level1_filter_amass.npz",
    ]));
    seeds
}

// ------------------------------------------------------------------------------ project

pub fn project() -> Vec<Seed> {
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
    let mut a = ProjectClip::new("jb1", "clips/jb1");
    a.status = ClipStatus::Approved;
    a.notes = "box edge fixed; \"quoted\" ✓".into();
    a.edits = edits;
    a.settings = settings;
    let mut b = ProjectClip::new("cb1", PathBuf::from("/data/cb1"));
    b.status = ClipStatus::InReview;
    let p = Project {
        version: 1,
        clips: vec![a, b, ProjectClip::new("new", "clips/new")],
        robot: None,
    };
    let path = Path::new("fuzz/project.json");
    let mut seeds = vec![Seed::one(
        "project written by Project::to_json",
        "project.json",
        p.to_json(path).unwrap().into_bytes(),
    )];
    // The README's example, when the README has one.
    if let Ok(readme) =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md"))
        && let Some(at) = readme.find("## Projects")
    {
        let section = &readme[at..];
        if let Some(start) = section.find("```json\n").map(|s| s + 8)
            && let Some(len) = section[start..].find("```")
        {
            seeds.push(Seed::one(
                "README project example",
                "readme.json",
                section.as_bytes()[start..start + len].to_vec(),
            ));
        }
    }
    seeds
}

// ------------------------------------------------------------------------------ robots

const SMALL_MJCF: &str = r#"<mujoco model="fuzz_bot">
  <compiler angle="radian" eulerseq="zyx" autolimits="true"/>
  <default>
    <joint damping="1" range="-1 1"/>
    <geom contype="1" conaffinity="1"/>
    <default class="leg">
      <joint axis="0 1 0" actuatorfrcrange="-50 50"/>
      <geom type="capsule" size="0.03"/>
      <default class="visual">
        <geom contype="0" conaffinity="0"/>
      </default>
    </default>
  </default>
  <worldbody>
    <geom type="plane" size="5 5 0.1"/>
    <body name="base" pos="0 0 1" quat="1 0 0 0">
      <freejoint/>
      <inertial pos="0 0 0" mass="5.5" diaginertia="0.1 0.1 0.1"/>
      <geom type="sphere" size="0.1" pos="0 0 0.05"/>
      <geom type="box" size="0.1 0.1 0.1"/>
      <body name="thigh" pos="0 0.1 -0.1" euler="0.1 0.2 0.3" childclass="leg">
        <joint name="hip" limited="true"/>
        <geom fromto="0 0 0 0 0 -0.3"/>
        <geom class="visual" type="mesh" mesh="thigh"/>
        <body name="shin" pos="0 0 -0.3" axisangle="1 0 0 0.5">
          <joint name="knee" range="-2 0"/>
          <geom size="0.025 0.15" pos="0 0 -0.15" zaxis="0 0.1 1"/>
          <body name="foot" pos="0 0 -0.3" xyaxes="1 0 0 0 1 0.1">
            <joint name="ankle" type="slide" axis="0 0 1" range="-0.01 0.01"/>
            <geom type="cylinder" size="0.02 0.05"/>
          </body>
        </body>
      </body>
      <body name="arm" pos="0 -0.2 0.1">
        <joint name="shoulder" axis="1 0 0" limited="false"/>
        <geom type="capsule" fromto="0 0 0 0 -0.3 0" size="0.02"/>
      </body>
    </body>
    <body name="other" pos="2 0 0"/>
  </worldbody>
</mujoco>
"#;

pub fn mjcf() -> Vec<Seed> {
    let mut seeds = vec![
        Seed::one(
            "built-in G1 MJCF",
            "g1_29dof.xml",
            G1_MJCF.as_bytes().to_vec(),
        ),
        Seed::one(
            "small MJCF (defaults, orientations, joint kinds)",
            "small.xml",
            SMALL_MJCF.as_bytes().to_vec(),
        ),
    ];
    seeds.extend(reference_seeds(&[
        "unitree_g1/g1_29dof_rev_1_0.xml",
        "unitree_g1/g1_mocap_29dof.xml",
        "robots/booster_t1/t1_23dof.xml",
    ]));
    seeds
}

const SMALL_URDF: &str = r#"<?xml version="1.0"?>
<robot name="fuzz_arm">
  <link name="world"/>
  <link name="base">
    <inertial><mass value="2.0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
    <collision><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial><mass value="1.0"/></inertial>
    <collision><origin xyz="0 0 0.2" rpy="0.1 0.2 0.3"/><geometry><cylinder radius="0.04" length="0.4"/></geometry></collision>
  </link>
  <link name="lower">
    <collision><geometry><capsule radius="0.03" length="0.3"/></geometry></collision>
    <visual><geometry><mesh filename="lower.stl"/></geometry></visual>
  </link>
  <link name="slider"/>
  <link name="tool"/>
  <joint name="fix" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 1"/></joint>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 1.57"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="80" velocity="3.2"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="lower"/><origin xyz="0 0 0.4"/><axis xyz="1 0 0"/>
    <limit effort="40" velocity="6"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="lower"/><child link="slider"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.1" effort="10" velocity="0.5"/>
  </joint>
  <joint name="tool_fix" type="fixed"><parent link="slider"/><child link="tool"/></joint>
</robot>
"#;

pub fn urdf() -> Vec<Seed> {
    let floating = SMALL_URDF
        .replace("<link name=\"world\"/>", "")
        .replace(
            "<joint name=\"fix\" type=\"fixed\"><parent link=\"world\"/><child link=\"base\"/><origin xyz=\"0 0 1\"/></joint>",
            "",
        );
    let mut seeds = vec![
        Seed::one(
            "small URDF on a world link",
            "small.urdf",
            SMALL_URDF.as_bytes().to_vec(),
        ),
        Seed::one(
            "small floating URDF",
            "floating.urdf",
            floating.into_bytes(),
        ),
    ];
    seeds.extend(reference_seeds(&[
        "unitree_g1/g1_29dof_rev_1_0.urdf",
        "robots/booster_t1/t1_23dof.urdf",
        "motions/holosoma_climb/mocap_climb_seq_0/multi_boxes.urdf",
        "motions/holosoma_g1_box/objects_largebox.urdf",
    ]));
    seeds
}

// ------------------------------------------------------------------------------ OBJ

pub fn box_obj(lo: [f64; 3], hi: [f64; 3], name: &str) -> String {
    let mut s = format!("# {name}\no {name}\n");
    for i in 0..8 {
        let x = if i & 4 == 0 { lo[0] } else { hi[0] };
        let y = if i & 2 == 0 { lo[1] } else { hi[1] };
        let z = if i & 1 == 0 { lo[2] } else { hi[2] };
        s.push_str(&format!("v {x:.8} {y:.8} {z:.8}\n"));
    }
    for f in [
        [1, 2, 4, 3],
        [5, 7, 8, 6],
        [1, 5, 6, 2],
        [3, 4, 8, 7],
        [1, 3, 7, 5],
        [2, 6, 8, 4],
    ] {
        s.push_str(&format!("f {} {} {} {}\n", f[0], f[1], f[2], f[3]));
    }
    s
}

pub fn obj() -> Vec<Seed> {
    let mesh = TriangleMesh {
        vertices: vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 2.0, 0.0),
            Point3::new(0.0, 2.0, 0.5),
            Point3::new(0.5, 1.0, 1.5),
        ],
        faces: vec![[0, 1, 2], [0, 2, 3], [0, 1, 4], [1, 2, 4], [2, 3, 4]],
    };
    let written = mesh.to_obj("terrain written by TriangleMesh::to_obj\nsecond line");
    let rich = "# polygons, texture and normal indices, negative indices\nmtllib a.mtl\n\
                v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1e-3\nvt 0 0\nvt 1 0\n\
                vn 0 0 1\ng top\nusemtl m\ns off\nf 1/1/1 2/2/1 3//1 4\nf -1 -2 -3\n\
                f 5 1 2 3 4\nl 1 2\n";
    let mut seeds = vec![
        Seed::one("OBJ written by to_obj", "terrain.obj", written.into_bytes()),
        Seed::one(
            "OBJ with polygons and v/vt/vn",
            "rich.obj",
            rich.as_bytes().to_vec(),
        ),
        Seed::one(
            "box OBJ",
            "box.obj",
            box_obj([0.0, 0.0, 0.0], [1.0, 0.5, 0.3], "box").into_bytes(),
        ),
    ];
    seeds.extend(reference_seeds(&[
        "motions/holosoma_climb/mocap_climb_seq_0/box_models/box1.obj",
        "motions/holosoma_climb/mocap_climb_seq_0/multi_boxes.obj",
    ]));
    seeds
}

/// STL seeds: a binary tetrahedron (its header starting with `solid`, as some exporters
/// write), the same as ASCII text, and one real binary mesh from the reference robots.
pub fn stl() -> Vec<Seed> {
    let tris: [[[f32; 3]; 3]; 4] = [
        [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ];
    let mut binary = vec![0u8; 80];
    binary[..11].copy_from_slice(b"solid tetra");
    binary.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    let mut ascii = String::from("solid tetra\n");
    for t in &tris {
        binary.extend_from_slice(&[0u8; 12]);
        ascii.push_str(" facet normal 0 0 0\n  outer loop\n");
        for c in t {
            for x in c {
                binary.extend_from_slice(&x.to_le_bytes());
            }
            ascii.push_str(&format!("   vertex {} {} {}\n", c[0], c[1], c[2]));
        }
        binary.extend_from_slice(&[0u8; 2]);
        ascii.push_str("  endloop\n endfacet\n");
    }
    ascii.push_str("endsolid tetra\n");
    let mut seeds = vec![
        Seed::one("binary STL tetrahedron", "tetra.stl", binary),
        Seed::one(
            "ASCII STL tetrahedron",
            "tetra_ascii.stl",
            ascii.into_bytes(),
        ),
    ];
    seeds.extend(reference_seeds(&[
        "robots/booster_t1/meshes/Hip_Roll_Left.STL",
    ]));
    seeds
}

// ------------------------------------------------------------------------------ BVH

/// A BVH of the rig `tree` ((name, parent index) in depth-first order; the leaves get an
/// End Site), every joint with `channels` (the root always with six), `frames` frames.
fn bvh_text(tree: &[(&str, Option<usize>)], channels: &str, frames: usize, ft: f64) -> String {
    fn write(
        out: &mut String,
        tree: &[(&str, Option<usize>)],
        i: usize,
        depth: usize,
        channels: &str,
        count: &mut usize,
    ) {
        let pad = "  ".repeat(depth);
        let kind = if depth == 0 { "ROOT" } else { "JOINT" };
        let off = if depth == 0 {
            "0 90 0".to_string()
        } else {
            format!(
                "{} {} {}",
                (i % 3) as f64 - 1.0,
                -8.5 - i as f64 * 0.25,
                0.5
            )
        };
        let ch = if depth == 0 {
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        } else {
            channels
        };
        *count += ch
            .split_whitespace()
            .next()
            .unwrap()
            .parse::<usize>()
            .unwrap();
        out.push_str(&format!(
            "{pad}{kind} {}\n{pad}{{\n{pad}  OFFSET {off}\n{pad}  CHANNELS {ch}\n",
            tree[i].0
        ));
        let kids: Vec<usize> = (0..tree.len()).filter(|&k| tree[k].1 == Some(i)).collect();
        if kids.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 -3 0\n{pad}  }}\n"
            ));
        }
        for k in kids {
            write(out, tree, k, depth + 1, channels, count);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut out = String::from("HIERARCHY\n");
    let mut count = 0;
    write(&mut out, tree, 0, 0, channels, &mut count);
    out.push_str(&format!("MOTION\nFrames: {frames}\nFrame Time: {ft}\n"));
    for f in 0..frames {
        let row: Vec<String> = (0..count)
            .map(|c| format!("{:.4}", ((f * 7 + c * 3) % 23) as f64 * 0.7 - 5.0))
            .collect();
        out.push_str(&row.join(" "));
        out.push('\n');
    }
    out
}

const BANDAI_RIG: [(&str, Option<usize>); 23] = [
    ("joint_Root", None),
    ("Hips", Some(0)),
    ("Spine", Some(1)),
    ("Chest", Some(2)),
    ("Neck", Some(3)),
    ("Head", Some(4)),
    ("Shoulder_L", Some(3)),
    ("UpperArm_L", Some(6)),
    ("LowerArm_L", Some(7)),
    ("Hand_L", Some(8)),
    ("Shoulder_R", Some(3)),
    ("UpperArm_R", Some(10)),
    ("LowerArm_R", Some(11)),
    ("Hand_R", Some(12)),
    ("UpperLeg_L", Some(1)),
    ("LowerLeg_L", Some(14)),
    ("Foot_L", Some(15)),
    ("Toes_L", Some(16)),
    ("UpperLeg_R", Some(1)),
    ("LowerLeg_R", Some(18)),
    ("Foot_R", Some(19)),
    ("Toes_R", Some(20)),
    ("Extra", Some(0)),
];

const CMU_RIG: [(&str, Option<usize>); 26] = [
    ("CC_Base_Hip", None),
    ("CC_Base_Pelvis", Some(0)),
    ("CC_Base_L_Thigh", Some(1)),
    ("CC_Base_L_Calf", Some(2)),
    ("CC_Base_L_Foot", Some(3)),
    ("CC_Base_L_ToeBase", Some(4)),
    ("CC_Base_R_Thigh", Some(1)),
    ("CC_Base_R_Calf", Some(6)),
    ("CC_Base_R_Foot", Some(7)),
    ("CC_Base_R_ToeBase", Some(8)),
    ("CC_Base_Waist", Some(0)),
    ("CC_Base_Spine01", Some(10)),
    ("CC_Base_Spine02", Some(11)),
    ("CC_Base_NeckTwist01", Some(12)),
    ("CC_Base_Head", Some(13)),
    ("CC_Base_L_Clavicle", Some(12)),
    ("CC_Base_L_Upperarm", Some(15)),
    ("CC_Base_L_Forearm", Some(16)),
    ("CC_Base_L_Hand", Some(17)),
    ("CC_Base_L_Mid1", Some(18)),
    ("CC_Base_R_Clavicle", Some(12)),
    ("CC_Base_R_Upperarm", Some(20)),
    ("CC_Base_R_Forearm", Some(21)),
    ("CC_Base_R_Hand", Some(22)),
    ("CC_Base_R_Mid1", Some(23)),
    ("CC_Base_Tail", Some(0)),
];

pub fn bvh() -> Vec<Seed> {
    let bandai = bvh_text(
        &BANDAI_RIG,
        "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        3,
        0.0333333,
    );
    let cmu = bvh_text(&CMU_RIG, "3 Zrotation Xrotation Yrotation", 3, 0.0166667);
    let two = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition \
               Zposition Zrotation Xrotation Yrotation\n  JOINT Knee\n  {\n    OFFSET 0 -10 0\n    \
               CHANNELS 3 Zrotation Yrotation Xrotation\n    End Site\n    {\n      OFFSET 0 -5 0\n    \
               }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n1 2 3 0 0 0 0 0 0\n1 2 3 90 0 0 90 0 90\n";
    let mut seeds = vec![
        Seed::one(
            "BVH of the Bandai Namco rig",
            "bandai.bvh",
            bandai.into_bytes(),
        ),
        Seed::one("BVH of the CMU iClone rig", "cmu.bvh", cmu.into_bytes()),
        Seed::one(
            "BVH of an unknown two-joint rig",
            "two.bvh",
            two.as_bytes().to_vec(),
        ),
    ];
    seeds.extend(reference_seeds(&[
        "motions/bandai_namco_1/dataset-1_run_normal_001.bvh",
        "motions/cmu_iclone/003_02.bvh",
    ]));
    seeds
}

// ------------------------------------------------------------------------------ G1 CSV

fn g1_rows(frames: usize) -> String {
    let mut s = String::new();
    for f in 0..frames {
        let mut v = vec![
            format!("{}", 0.01 * f as f64),
            "0".into(),
            "0.793".into(),
            "0".into(),
            "0".into(),
            format!("{}", 0.05 * f as f64),
            "1".into(),
        ];
        v.extend((0..29).map(|j| format!("{:.6}", ((j + f) as f64 * 0.37).sin() * 0.3)));
        s.push_str(&v.join(","));
        s.push('\n');
    }
    s
}

pub fn g1csv() -> Vec<Seed> {
    let sibling = npz_bytes(|w| {
        w.write_scalar("fps", 60.0f64).unwrap();
        w.write(
            "joint_pos",
            &[3, 29],
            &[0.1f32; 87],
            Compression::Deflate(6),
        )
        .unwrap();
    });
    let mut with_npz = Seed::one(
        "G1 CSV with a sibling npz (fps)",
        "clip.csv",
        g1_rows(3).into_bytes(),
    );
    with_npz.files.push(SeedFile {
        name: "clip.npz".into(),
        bytes: sibling,
    });
    let mut seeds = vec![
        with_npz,
        Seed::one("G1 CSV alone", "alone.csv", g1_rows(4).into_bytes()),
    ];
    seeds.extend(reference_seeds(&[
        "motions/g1_moves/B_HandsUp/B_HandsUp.csv",
    ]));
    seeds
}

// ------------------------------------------------------------------------------ ASAP npz

pub fn asap() -> Vec<Seed> {
    let t = 4;
    let joints: Vec<f32> = (0..t * 24 * 3).map(|i| (i as f32 * 0.11).sin()).collect();
    let f32_file = npz_bytes(|w| {
        w.write("smpl_joints", &[t, 24, 3], &joints, Compression::Stored)
            .unwrap();
        w.write_scalar("fps", 30.0f64).unwrap();
        w.write(
            "dof",
            &[t, 23],
            &vec![0.0f32; t * 23],
            Compression::Deflate(6),
        )
        .unwrap();
        w.write_strings(
            "dof_names",
            &[2],
            &["left_hip_pitch_joint", "x"],
            Compression::Stored,
        )
        .unwrap();
    });
    let f64_file = npz_bytes(|w| {
        let j64: Vec<f64> = joints.iter().map(|&v| f64::from(v)).collect();
        w.write("smpl_joints", &[t, 24, 3], &j64, Compression::Deflate(6))
            .unwrap();
        w.write("fps", &[1], &[60i32], Compression::Stored).unwrap();
    });
    let amass = npz_bytes(|w| {
        w.write(
            "poses",
            &[t, 72],
            &vec![0.1f32; t * 72],
            Compression::Deflate(6),
        )
        .unwrap();
        w.write("trans", &[t, 3], &vec![0.0f32; t * 3], Compression::Stored)
            .unwrap();
        w.write("betas", &[16], &[0.0f32; 16], Compression::Stored)
            .unwrap();
        w.write_strings("gender", &[], &["neutral"], Compression::Stored)
            .unwrap();
        w.write_scalar("mocap_framerate", 30.0f64).unwrap();
    });
    let mut seeds = vec![
        Seed::one("ASAP npz, f32 joints", "asap.npz", f32_file),
        Seed::one("ASAP npz, f64 joints, i32 fps", "asap64.npz", f64_file),
        Seed::one("AMASS-layout npz", "amass.npz", amass),
    ];
    seeds.extend(reference_seeds(&[
        "motions/asap_video_smpl/g1_23dof/video_CR7_level1_filter_amass.npz",
        "motions/asap_video_smpl/smpl/video_side_jump_level1_filter_amass.npz",
    ]));
    seeds
}

// ------------------------------------------------------------------------------ holosoma

pub fn holosoma() -> Vec<Seed> {
    let t = 4;
    let data: Vec<f32> = (0..t * 53 * 3)
        .map(|i| (i as f32 * 0.05).cos() + (i % 3) as f32)
        .collect();
    let npy = npy_f32(&[t, 53, 3], &data);
    let mut seed = Seed::one("holosoma npy with two boxes", "seq.npy", npy.clone());
    seed.files.push(SeedFile {
        name: "box_models/box1.obj".into(),
        bytes: box_obj([-1.0, -1.0, 0.0], [0.5, -0.4, 0.95], "box1").into_bytes(),
    });
    seed.files.push(SeedFile {
        name: "box_models/box2.obj".into(),
        bytes: box_obj([-10.0, -10.0, -0.1], [10.0, 10.0, 0.0], "box2").into_bytes(),
    });
    let mut seeds = vec![
        seed,
        Seed::one("holosoma npy alone", "alone.npy", npy.clone()),
    ];
    let boxes = reference_files(&[
        "motions/holosoma_climb/mocap_climb_seq_0/box_models/box1.obj",
        "motions/holosoma_climb/mocap_climb_seq_0/box_models/box2.obj",
    ]);
    if !boxes.is_empty() {
        let mut s = Seed::one("holosoma npy with the reference boxes", "ref.npy", npy);
        for (name, bytes) in boxes {
            s.files.push(SeedFile {
                name: format!("box_models/{name}"),
                bytes,
            });
        }
        seeds.push(s.reference());
    }
    seeds
}

// ------------------------------------------------------------------------------ motion.csv

/// The G1's joint and body names (MJCF order).
pub fn g1_names() -> (Vec<String>, Vec<String>) {
    let g1 = RobotModel::g1();
    (
        g1.joints.iter().map(|j| j.name.clone()).collect(),
        g1.bodies.iter().map(|b| b.name.clone()).collect(),
    )
}

pub fn motion_csv() -> Vec<Seed> {
    let (joint_names, body_names) = g1_names();
    let t = 3;
    let m = RobotMotion {
        fps: 30.0,
        joint_names,
        body_names,
        root_pos: (0..t).map(|f| [0.1 * f as f64, 0.0, 0.79]).collect(),
        root_quat_wxyz: (0..t)
            .map(|f| {
                let a = 0.1 * f as f64;
                [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()]
            })
            .collect(),
        joint_pos: (0..t)
            .map(|f| {
                (0..29)
                    .map(|j| ((f + j) as f64 * 0.3).sin() * 0.5)
                    .collect()
            })
            .collect(),
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("motion.csv");
    write_motion_csv(&path, &m).unwrap();
    let mut seeds = vec![Seed::one(
        "motion.csv written by write_motion_csv",
        "motion.csv",
        std::fs::read(&path).unwrap(),
    )];
    seeds.extend(reference_seeds(&[
        "motions/g1_moves/B_HandsUp/B_HandsUp.csv",
    ]));
    seeds
}
