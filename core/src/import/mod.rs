//! `meshmimic import`: a clip bundle v1 from a video and the front-end tools' own outputs —
//! π³'s arrays ([`pi3`]), SAM2's mask PNGs ([`sam2`]) and SAM 3D Body's per-person dicts
//! ([`sam3d`]) — taken as those tools write them.
//!
//! The bundle is assembled in a temporary folder beside `out` and renamed into place at the
//! end, so a failed import leaves nothing half-written. Every problem is an [`ImportError`]
//! naming the file, the key and what was expected, or a warning naming the frames affected.
//!
//! # How the parts are put together
//! * **Frames**: the video decoded at `--fps` (or its own rate) to `frames/000000.png …`, or
//!   a folder's images copied in their natural order. Image size = the frames' size.
//! * **Depth, poses, intrinsics**: π³'s `local_points[..., 2]`, `camera_poses`, `conf`, at the
//!   model's resolution (the bundle's depth size); K from the rays ([`pi3`]).
//! * **Mask**: the person's SAM2 object, resampled to the depth size (nearest pixel centre).
//!   Without masks, the person's mesh silhouette, rasterised with π³'s K.
//! * **Human**: the SAM 3D Body detection that is the person in each frame (the one whose box
//!   overlaps the person's mask box most, or that follows the previous frame's box); its mesh
//!   and the joints derived from its MHR70 keypoints ([`sam3d`]) in the camera frame. SAM 3D
//!   Body places the person with its own focal length `f_S`; π³'s camera has `f_π`. The person
//!   is moved along its pelvis's pixel ray to depth `z · f_π / f_S`, which keeps the pelvis's
//!   pixel and the body's apparent size under π³'s camera. Frames where nobody is the person
//!   are interpolated between their neighbours (a warning names them; their 2D keypoints get
//!   confidence 0).

pub mod pi3;
pub mod ply;
pub mod sam2;
pub mod sam3d;
pub mod video;

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::bundle::{
    BundleError, Clip, ClipMeta, FORMAT_V1, HumanArrays, MaskArrays, SceneArrays, frame_ranges,
    write_bundle,
};
use crate::npz::NpzError;
use crate::skeleton::NUM_BODY_JOINTS;
use sam3d::Sam3dPerson;

/// Why an import failed.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("cannot {op}: {source}: {}", .path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Npz(#[from] NpzError),
    #[error("{message}: {}", .path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("{what}: not found: {}", .path.display())]
    Missing { what: String, path: PathBuf },
    #[error("frame counts disagree: {message}")]
    FrameCount { message: String },
    #[error("{tool}: {message}")]
    Tool { tool: String, message: String },
    #[error("{}: already exists; remove it or choose another --out", .path.display())]
    Exists { path: PathBuf },
    #[error("the assembled bundle is invalid: {0}")]
    Bundle(#[from] BundleError),
}

/// Which person to take.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PersonChoice {
    /// The only SAM2 object, or the one SAM 3D Body's detections overlap best; without
    /// masks, the largest detection of the first frame.
    #[default]
    Auto,
    /// The SAM2 object id (the masks' pixel value); without masks, the detection index in
    /// the first frame with detections.
    Id(u32),
}

impl std::str::FromStr for PersonChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(PersonChoice::Auto);
        }
        s.parse()
            .map(PersonChoice::Id)
            .map_err(|_| format!("expected \"auto\" or an object id (a number), found \"{s}\""))
    }
}

/// SMPL-X topology through MHR's barycentric mapping.
#[derive(Clone, Debug, PartialEq)]
pub struct SmplxTopology {
    /// `mhr2smplx_mapping.npz` (`triangle_ids`, `baryc_coords`).
    pub mapping: PathBuf,
    /// SMPL-X faces: an `.npy` (F,3), an `.npz` with `f` (SMPL-X's model file) or a `.ply`.
    /// Without them the faces are derived from MHR's by vertex clustering
    /// ([`sam3d::SmplxMapping::derived_faces`]): no SMPL-X model file is needed.
    pub faces: Option<PathBuf>,
}

/// What to import.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportOptions {
    /// A video file, or a folder of images.
    pub video: PathBuf,
    /// Frames per second of the bundle (default: the video's own rate; 30 for a folder).
    pub fps: Option<f64>,
    /// π³'s output npz.
    pub pi3: PathBuf,
    /// SAM2's mask folder (optional).
    pub masks: Option<PathBuf>,
    /// SAM 3D Body's output folder.
    pub sam3d: PathBuf,
    /// The MHR faces (default: `faces.npy` in the SAM 3D Body folder).
    pub faces: Option<PathBuf>,
    pub person: PersonChoice,
    /// SMPL-X topology instead of the MHR mesh.
    pub smplx: Option<SmplxTopology>,
    /// The clip's name (default: the output folder's name).
    pub name: Option<String>,
}

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ImportReport {
    pub frames: usize,
    pub fps: f64,
    pub depth_size: [usize; 2],
    pub image_size: [usize; 2],
    pub vertices: usize,
    /// The SAM2 object taken as the person, when there were masks.
    pub person_object: Option<u8>,
    /// Frames where no detection was the person (interpolated).
    pub frames_without_person: Vec<usize>,
    /// π³'s focal length at image resolution (pixels, mean of f_x and f_y).
    pub focal_pi3_px: f64,
    /// SAM 3D Body's focal length (median over the person's frames), pixels.
    pub focal_sam3d_px: f64,
    /// Largest RMS between the person's projected 3D keypoints and its 2D keypoints, pixels.
    pub keypoint_rms_px: f64,
    pub warnings: Vec<String>,
}

/// Progress: (stage, fraction of it done).
pub type Progress<'a> = &'a mut dyn FnMut(&str, f64);

/// The entries of a folder (their paths, in no particular order); an error names the folder.
pub(crate) fn list_dir(dir: &Path) -> Result<Vec<PathBuf>, ImportError> {
    let io = |source| ImportError::Io {
        op: "list",
        path: dir.to_path_buf(),
        source,
    };
    std::fs::read_dir(dir)
        .map_err(io)?
        .map(|e| e.map(|e| e.path()).map_err(io))
        .collect()
}

/// Imports into `out` (which must not exist, or be an empty folder).
pub fn import_clip(
    opts: &ImportOptions,
    out: &Path,
    progress: Progress<'_>,
) -> Result<ImportReport, ImportError> {
    let occupied = out.exists() && std::fs::read_dir(out).map_or(true, |mut d| d.next().is_some());
    if occupied {
        return Err(ImportError::Exists {
            path: out.to_path_buf(),
        });
    }
    let leaf = out
        .file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "clip".into());
    let tmp = out.with_file_name(format!(".{leaf}.import-{}", std::process::id()));
    if tmp.exists() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    std::fs::create_dir_all(&tmp).map_err(|source| ImportError::Io {
        op: "create",
        path: tmp.clone(),
        source,
    })?;
    let result = assemble(opts, &tmp, &leaf, progress).and_then(|report| {
        if out.exists() {
            std::fs::remove_dir(out).map_err(|source| ImportError::Io {
                op: "replace the empty folder",
                path: out.to_path_buf(),
                source,
            })?;
        }
        std::fs::rename(&tmp, out).map_err(|source| ImportError::Io {
            op: "move the finished bundle into place",
            path: out.to_path_buf(),
            source,
        })?;
        Ok(report)
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}

/// The frames into `dir/frames`, their rate and size.
fn import_frames(
    opts: &ImportOptions,
    dir: &Path,
    warnings: &mut Vec<String>,
) -> Result<(usize, f64, [usize; 2]), ImportError> {
    let frames_dir = dir.join("frames");
    let (files, fps) = if opts.video.is_dir() {
        let files = video::image_files(&opts.video)?;
        if files.is_empty() {
            return Err(ImportError::Invalid {
                path: opts.video.clone(),
                message: "no images (.png, .jpg) in this folder".into(),
            });
        }
        std::fs::create_dir_all(&frames_dir).map_err(|source| ImportError::Io {
            op: "create",
            path: frames_dir.clone(),
            source,
        })?;
        let copied = files
            .par_iter()
            .enumerate()
            .map(|(i, src)| {
                let ext = src
                    .extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase())
                    .unwrap_or_default();
                let dst = frames_dir.join(format!("{i:06}.{ext}"));
                std::fs::copy(src, &dst).map_err(|source| ImportError::Io {
                    op: "copy a frame",
                    path: src.clone(),
                    source,
                })?;
                Ok(dst)
            })
            .collect::<Result<Vec<_>, ImportError>>()?;
        let fps = opts.fps.unwrap_or_else(|| {
            warnings.push("a folder of images has no frame rate: 30 fps assumed (--fps)".into());
            30.0
        });
        (copied, fps)
    } else {
        video::decode_video(&opts.video, opts.fps, &frames_dir)?
    };
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ImportError::Invalid {
            path: opts.video.clone(),
            message: format!("frame rate {fps}: expected a positive number"),
        });
    }
    let sizes: Vec<[usize; 2]> = files
        .par_iter()
        .map(|f| video::image_size(f))
        .collect::<Result<_, _>>()?;
    let size = sizes[0];
    if let Some(i) = sizes.iter().position(|s| *s != size) {
        return Err(ImportError::Invalid {
            path: files[i].clone(),
            message: format!(
                "frame {i} is {}×{}, frame 0 is {}×{}: every frame must have one size",
                sizes[i][0], sizes[i][1], size[0], size[1]
            ),
        });
    }
    Ok((files.len(), fps, size))
}

/// Which SAM2 object is the person.
fn choose_object(
    masks: &sam2::Sam2Masks,
    people: &[Vec<Sam3dPerson>],
    to_image: [f64; 2],
    choice: PersonChoice,
    path: &Path,
) -> Result<u8, ImportError> {
    let ids: Vec<u8> = masks.objects.keys().copied().collect();
    match choice {
        PersonChoice::Id(id) => u8::try_from(id)
            .ok()
            .filter(|id| ids.contains(id))
            .ok_or_else(|| ImportError::Invalid {
                path: path.to_path_buf(),
                message: format!(
                    "--person {id}: no mask has object id {id} (ids found: {})",
                    ids.iter().map(u8::to_string).collect::<Vec<_>>().join(", ")
                ),
            }),
        PersonChoice::Auto => {
            if ids.is_empty() {
                return Err(ImportError::Invalid {
                    path: path.to_path_buf(),
                    message: "every mask is empty: no object to take as the person".into(),
                });
            }
            if ids.len() == 1 {
                return Ok(ids[0]);
            }
            // The object SAM 3D Body's detections overlap best, summed over frames.
            let score = |id: &u8| -> f64 {
                masks.objects[id]
                    .iter()
                    .zip(people)
                    .filter_map(|(m, dets)| {
                        let (b, _) = (*m)?;
                        let b = scale_box(b, to_image);
                        dets.iter()
                            .map(|d| sam3d::box_iou(d.bbox, b))
                            .max_by(f64::total_cmp)
                    })
                    .sum()
            };
            Ok(ids
                .iter()
                .copied()
                .max_by(|a, b| score(a).total_cmp(&score(b)))
                .unwrap_or(ids[0]))
        }
    }
}

fn scale_box(b: [f64; 4], s: [f64; 2]) -> [f64; 4] {
    [b[0] * s[0], b[1] * s[1], b[2] * s[0], b[3] * s[1]]
}

/// The person's mesh rasterised into a depth-resolution mask with K (pixel centres).
fn silhouette(
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    k: &[[f64; 3]; 3],
    [w, h]: [usize; 2],
) -> Vec<u8> {
    let mut mask = vec![0u8; w * h];
    let proj: Vec<Option<[f64; 2]>> = vertices
        .iter()
        .map(|v| {
            let (x, y, z) = (f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
            (z > 1e-6).then(|| [k[0][0] * x / z + k[0][2], k[1][1] * y / z + k[1][2]])
        })
        .collect();
    for f in faces {
        let (Some(a), Some(b), Some(c)) = (
            proj[f[0] as usize],
            proj[f[1] as usize],
            proj[f[2] as usize],
        ) else {
            continue;
        };
        let x0 = a[0].min(b[0]).min(c[0]).ceil().max(0.0) as usize;
        let y0 = a[1].min(b[1]).min(c[1]).ceil().max(0.0) as usize;
        let x1 = a[0].max(b[0]).max(c[0]).floor().min(w as f64 - 1.0);
        let y1 = a[1].max(b[1]).max(c[1]).floor().min(h as f64 - 1.0);
        if x1 < 0.0 || y1 < 0.0 {
            continue;
        }
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        for y in y0..=(y1 as usize) {
            for x in x0..=(x1 as usize) {
                let (px, py) = (x as f64, y as f64);
                let e = |p: [f64; 2], q: [f64; 2]| {
                    ((q[0] - p[0]) * (py - p[1]) - (q[1] - p[1]) * (px - p[0])) / area
                };
                if e(a, b) >= 0.0 && e(b, c) >= 0.0 && e(c, a) >= 0.0 {
                    mask[y * w + x] = 1;
                }
            }
        }
    }
    mask
}

/// One frame of the person, in π³'s camera frame.
#[derive(Clone)]
struct FramePerson {
    vertices: Vec<[f32; 3]>,
    joints: Vec<[f64; 3]>,
    keypoints: Vec<[f32; 3]>,
}

/// π³'s cameras as the clip sees them.
struct Cameras {
    pi3: pi3::Pi3Output,
    /// K at image resolution (DESIGN.md: the depth K's rows scaled).
    image_k: [[f64; 3]; 3],
    /// Mean of f_x and f_y of `image_k`.
    focal: f64,
}

fn read_cameras(
    opts: &ImportOptions,
    t_count: usize,
    image_size: [usize; 2],
    warnings: &mut Vec<String>,
) -> Result<Cameras, ImportError> {
    if !opts.pi3.is_file() {
        return Err(ImportError::Missing {
            what: "π³ output (--pi3)".into(),
            path: opts.pi3.clone(),
        });
    }
    let pi3 = pi3::read_pi3(&opts.pi3)?;
    if pi3.frames != t_count {
        return Err(ImportError::FrameCount {
            message: format!(
                "the video gives {t_count} frames{}, π³'s output has {} ({})",
                opts.fps.map_or(String::new(), |f| format!(" at {f} fps")),
                pi3.frames,
                opts.pi3.display()
            ),
        });
    }
    let depth_size = pi3.size;
    let expected = pi3::pi3_input_size(image_size[0], image_size[1]);
    if expected != depth_size {
        warnings.push(format!(
            "π³ ran at {}×{}, its own image loader makes {}×{} from {}×{} frames: depth and \
             image are matched by a plain resize",
            depth_size[0], depth_size[1], expected[0], expected[1], image_size[0], image_size[1]
        ));
    }
    let spread = pi3
        .per_frame
        .iter()
        .map(|k| (k[0] / pi3.intrinsics[0][0] - 1.0).abs())
        .fold(0.0, f64::max);
    if spread > 0.05 {
        warnings.push(format!(
            "π³'s per-frame focal lengths differ by up to {:.0} % from their median: the clip \
             takes the median",
            spread * 100.0
        ));
    }
    let sx = image_size[0] as f64 / depth_size[0] as f64;
    let sy = image_size[1] as f64 / depth_size[1] as f64;
    let kd = pi3.intrinsics;
    let image_k = [
        [kd[0][0] * sx, 0.0, kd[0][2] * sx],
        [0.0, kd[1][1] * sy, kd[1][2] * sy],
        [0.0, 0.0, 1.0],
    ];
    Ok(Cameras {
        pi3,
        focal: 0.5 * (image_k[0][0] + image_k[1][1]),
        image_k,
    })
}

/// Per frame, SAM 3D Body's detections.
type Detections = Vec<Vec<Sam3dPerson>>;

/// SAM 3D Body's detections per frame and the MHR faces.
fn read_people(
    opts: &ImportOptions,
    t_count: usize,
) -> Result<(Detections, Vec<[u32; 3]>), ImportError> {
    if !opts.sam3d.is_dir() {
        return Err(ImportError::Missing {
            what: "SAM 3D Body output folder (--sam3d)".into(),
            path: opts.sam3d.clone(),
        });
    }
    let listing = sam3d::list_dir(&opts.sam3d)?;
    if let Some((&f, paths)) = listing.frames.range(t_count..).next() {
        return Err(ImportError::FrameCount {
            message: format!(
                "SAM 3D Body has output for frame {f} ({}), the clip has {t_count} frames",
                paths[0].display()
            ),
        });
    }
    let files: Vec<(usize, PathBuf)> = listing
        .frames
        .iter()
        .flat_map(|(&f, ps)| ps.iter().map(move |p| (f, p.clone())))
        .collect();
    let read: Vec<(usize, Sam3dPerson)> = files
        .par_iter()
        .map(|(f, p)| Ok((*f, sam3d::read_person(p)?)))
        .collect::<Result<_, ImportError>>()?;
    let mut people: Vec<Vec<Sam3dPerson>> = vec![Vec::new(); t_count];
    for (f, p) in read {
        people[f].push(p);
    }
    let nv = people
        .iter()
        .flatten()
        .next()
        .map_or(0, |p| p.vertices.len());
    if let Some(p) = people.iter().flatten().find(|p| p.vertices.len() != nv) {
        return Err(ImportError::Invalid {
            path: p.path.clone(),
            message: format!(
                "key \"pred_vertices\": {} vertices, other frames have {nv}",
                p.vertices.len()
            ),
        });
    }
    let faces_path = opts
        .faces
        .clone()
        .or(listing.faces)
        .ok_or_else(|| ImportError::Missing {
            what: "the MHR mesh faces (faces.npy in the SAM 3D Body folder, or --faces \
                   FILE.npy|FILE.ply)"
                .into(),
            path: opts.sam3d.join("faces.npy"),
        })?;
    let faces = sam3d::read_faces(&faces_path)?;
    check_faces(&faces, nv, &faces_path, "pred_vertices")?;
    Ok((people, faces))
}

fn check_faces(faces: &[[u32; 3]], n: usize, path: &Path, of: &str) -> Result<(), ImportError> {
    match faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        Some((i, f)) => Err(ImportError::Invalid {
            path: path.to_path_buf(),
            message: format!("face {i} {f:?} indexes past the {n} vertices of {of}"),
        }),
        None => Ok(()),
    }
}

/// Who the person is: the SAM2 object (with its mask-to-image scale) when there are masks,
/// and the detection chosen in each frame.
struct Person {
    object: Option<(u8, [f64; 2])>,
    chosen: Vec<Option<usize>>,
    present: Vec<usize>,
    absent: Vec<usize>,
}

fn follow_person(
    opts: &ImportOptions,
    masks: Option<&sam2::Sam2Masks>,
    people: &[Vec<Sam3dPerson>],
    image_size: [usize; 2],
    warnings: &mut Vec<String>,
) -> Result<Person, ImportError> {
    let t_count = people.len();
    let object = match (masks, &opts.masks) {
        (Some(m), Some(path)) => {
            let s = [
                image_size[0] as f64 / m.size[0] as f64,
                image_size[1] as f64 / m.size[1] as f64,
            ];
            Some((choose_object(m, people, s, opts.person, path)?, s))
        }
        _ => None,
    };
    let targets: Vec<Option<[f64; 4]>> = match (masks, object) {
        (Some(m), Some((id, s))) => m.objects[&id]
            .iter()
            .map(|o| o.map(|(b, _)| scale_box(b, s)))
            .collect(),
        _ => vec![None; t_count],
    };
    let first = match (object, opts.person) {
        (None, PersonChoice::Id(i)) => Some(i as usize),
        _ => None,
    };
    let seen: Vec<Vec<sam3d::Seen<'_>>> = people
        .iter()
        .map(|ps| {
            ps.iter()
                .map(|p| sam3d::Seen {
                    bbox: p.bbox,
                    keypoints: &p.keypoints_2d,
                })
                .collect()
        })
        .collect();
    let chosen = sam3d::track(&seen, &targets, first);
    let present: Vec<usize> = (0..t_count).filter(|&t| chosen[t].is_some()).collect();
    if present.is_empty() {
        return Err(ImportError::Invalid {
            path: opts.sam3d.clone(),
            message: "no frame has a SAM 3D Body detection of the person".into(),
        });
    }
    let absent: Vec<usize> = (0..t_count).filter(|&t| chosen[t].is_none()).collect();
    if !absent.is_empty() {
        warnings.push(format!(
            "no SAM 3D Body detection is the person in frames {} (left the frame or lost): \
             the body there is interpolated from the neighbouring frames",
            frame_ranges(&absent)
        ));
    }
    Ok(Person {
        object,
        chosen,
        present,
        absent,
    })
}

impl Person {
    fn at<'a>(&self, people: &'a [Vec<Sam3dPerson>], t: usize) -> Option<&'a Sam3dPerson> {
        self.chosen[t].map(|i| &people[t][i])
    }
}

/// SAM 3D Body's focal length per frame of the person (NaN elsewhere), their median, and
/// the worst keypoint reprojection RMS.
fn focal_lengths(
    person: &Person,
    people: &[Vec<Sam3dPerson>],
    centre: [f64; 2],
) -> (Vec<f64>, f64, f64) {
    let mut focal = vec![f64::NAN; people.len()];
    let mut rms_max: f64 = 0.0;
    for &t in &person.present {
        let Some(p) = person.at(people, t) else {
            continue;
        };
        let f = p.focal.unwrap_or_else(|| sam3d::fit_focal(p, centre).0);
        rms_max = rms_max.max(sam3d::reprojection_rms(p, f, centre));
        focal[t] = f;
    }
    let mut fs: Vec<f64> = person.present.iter().map(|&t| focal[t]).collect();
    fs.sort_by(f64::total_cmp);
    (focal, fs[fs.len() / 2], rms_max)
}

/// The output topology: SMPL-X through MHR's mapping, or the MHR mesh itself.
struct Topology {
    smplx: Option<sam3d::SmplxMapping>,
    mhr_faces: Vec<[u32; 3]>,
    faces: Vec<[u32; 3]>,
}

impl Topology {
    /// `reference`: an MHR mesh of the clip, for faces derived by clustering.
    fn read(
        opts: &ImportOptions,
        mhr_faces: Vec<[u32; 3]>,
        reference: &[[f32; 3]],
        warnings: &mut Vec<String>,
    ) -> Result<Self, ImportError> {
        match &opts.smplx {
            Some(s) => {
                let mapping = sam3d::read_mapping(&s.mapping, mhr_faces.len())?;
                let faces = match &s.faces {
                    Some(path) => {
                        let faces = sam3d::read_faces(path)?;
                        check_faces(&faces, mapping.triangles.len(), path, "the mapping")?;
                        faces
                    }
                    None => {
                        warnings.push(
                            "SMPL-X topology without SMPL-X's faces (--smplx-faces): the \
                             triangles are MHR's, clustered onto the SMPL-X vertices"
                                .into(),
                        );
                        mapping.derived_faces(reference, &mhr_faces)
                    }
                };
                Ok(Topology {
                    smplx: Some(mapping),
                    mhr_faces,
                    faces,
                })
            }
            None => Ok(Topology {
                smplx: None,
                faces: mhr_faces.clone(),
                mhr_faces,
            }),
        }
    }

    fn vertices(&self, mhr: &[[f32; 3]]) -> Vec<[f32; 3]> {
        match &self.smplx {
            Some(m) => m.apply(mhr, &self.mhr_faces),
            None => mhr.to_vec(),
        }
    }
}

/// One detection in π³'s camera: moved along its pelvis's pixel ray to depth `z · f_π/f_S`.
fn frame_person(
    p: &Sam3dPerson,
    focal: f64,
    centre: [f64; 2],
    cams: &Cameras,
    topology: &Topology,
) -> FramePerson {
    let ki = &cams.image_k;
    let joints: Vec<[f64; 3]> = sam3d::derive_joints(&p.keypoints_3d)
        .into_iter()
        .map(|j| p.to_camera(j))
        .collect();
    let pel = joints[0];
    let u0 = focal * pel[0] / pel[2] + centre[0];
    let v0 = focal * pel[1] / pel[2] + centre[1];
    let z = pel[2] * cams.focal / focal;
    let moved = [
        z * (u0 - ki[0][2]) / ki[0][0],
        z * (v0 - ki[1][2]) / ki[1][1],
        z,
    ];
    let d = [moved[0] - pel[0], moved[1] - pel[1], moved[2] - pel[2]];
    let shift = |q: [f64; 3]| [q[0] + d[0], q[1] + d[1], q[2] + d[2]];
    let verts: Vec<[f32; 3]> = p
        .vertices
        .iter()
        .map(|v| {
            let c = shift(p.to_camera([f64::from(v[0]), f64::from(v[1]), f64::from(v[2])]));
            [c[0] as f32, c[1] as f32, c[2] as f32]
        })
        .collect();
    FramePerson {
        vertices: topology.vertices(&verts),
        joints: joints.into_iter().map(shift).collect(),
        keypoints: sam3d::keypoint_map()
            .iter()
            .map(|&(k, _)| {
                let [u, v] = p.keypoints_2d[k];
                [u as f32, v as f32, 1.0]
            })
            .collect(),
    }
}

/// A frame without the person: linear between the nearest frames with it (held at the
/// ends); its keypoints get confidence 0.
fn interpolated(frames: &[Option<FramePerson>], present: &[usize], t: usize) -> FramePerson {
    let before = present.iter().rev().find(|&&p| p < t).copied();
    let after = present.iter().find(|&&p| p > t).copied();
    let (a, b, w) = match (before, after) {
        (Some(a), Some(b)) => (a, b, (t - a) as f64 / (b - a) as f64),
        (Some(a), None) => (a, a, 0.0),
        (None, Some(b)) => (b, b, 0.0),
        (None, None) => unreachable!("some frame has the person"),
    };
    let (Some(fa), Some(fb)) = (frames[a].as_ref(), frames[b].as_ref()) else {
        unreachable!("present frames are filled")
    };
    let lerp32 = |x: f32, y: f32| x + (y - x) * w as f32;
    FramePerson {
        vertices: fa
            .vertices
            .iter()
            .zip(&fb.vertices)
            .map(|(p, q)| std::array::from_fn(|k| lerp32(p[k], q[k])))
            .collect(),
        joints: fa
            .joints
            .iter()
            .zip(&fb.joints)
            .map(|(p, q)| std::array::from_fn(|k| p[k] + (q[k] - p[k]) * w))
            .collect(),
        keypoints: fa
            .keypoints
            .iter()
            .zip(&fb.keypoints)
            .map(|(p, q)| [lerp32(p[0], q[0]), lerp32(p[1], q[1]), 0.0])
            .collect(),
    }
}

/// The bundle's human from the followed detections.
fn build_human(
    person: &Person,
    people: &[Vec<Sam3dPerson>],
    focal: &[f64],
    centre: [f64; 2],
    cams: &Cameras,
    topology: &Topology,
) -> HumanArrays {
    let t_count = people.len();
    let detected: Vec<(usize, FramePerson)> = person
        .present
        .par_iter()
        .filter_map(|&t| {
            let p = person.at(people, t)?;
            Some((t, frame_person(p, focal[t], centre, cams, topology)))
        })
        .collect();
    let mut frames: Vec<Option<FramePerson>> = vec![None; t_count];
    for (t, fp) in detected {
        frames[t] = Some(fp);
    }
    let nv = frames
        .iter()
        .flatten()
        .next()
        .map_or(0, |f| f.vertices.len());
    let nj = NUM_BODY_JOINTS + sam3d::EXTRA_JOINTS.len();
    let nk = sam3d::keypoint_map().len();
    let mut vertices = Vec::with_capacity(t_count * nv * 3);
    let mut joints = Vec::with_capacity(t_count * nj * 3);
    let mut keypoints = Vec::with_capacity(t_count * nk * 3);
    let mut transl = Vec::with_capacity(t_count);
    for t in 0..t_count {
        let filled;
        let f = match &frames[t] {
            Some(f) => f,
            None => {
                filled = interpolated(&frames, &person.present, t);
                &filled
            }
        };
        vertices.extend(f.vertices.iter().flatten());
        joints.extend(f.joints.iter().flatten().map(|&x| x as f32));
        keypoints.extend(f.keypoints.iter().flatten());
        let p = f.joints[0];
        transl.push([p[0] as f32, p[1] as f32, p[2] as f32]);
    }
    // Contact parts from the frame where the person is largest in the image.
    let area = |t: &usize| {
        person.at(people, *t).map_or(0.0, |p| {
            let r = p.bbox;
            (r[2] - r[0]) * (r[3] - r[1])
        })
    };
    let reference = person
        .present
        .iter()
        .max_by(|a, b| area(a).total_cmp(&area(b)))
        .and_then(|&t| person.at(people, t));
    let vertex_part = reference.map(|p| {
        sam3d::vertex_parts(
            &topology.vertices(&p.vertices),
            &topology.faces,
            &p.keypoints_3d,
        )
    });
    HumanArrays {
        num_vertices: nv,
        vertices,
        faces: topology.faces.clone(),
        joints,
        keypoints_2d: keypoints,
        transl,
        vertex_part,
        smplx_params: Vec::new(),
    }
}

fn assemble(
    opts: &ImportOptions,
    dir: &Path,
    leaf: &str,
    progress: Progress<'_>,
) -> Result<ImportReport, ImportError> {
    let mut warnings = Vec::new();
    progress("frames", 0.0);
    let (t_count, fps, image_size) = import_frames(opts, dir, &mut warnings)?;
    progress("π³", 0.0);
    let cams = read_cameras(opts, t_count, image_size, &mut warnings)?;
    let depth_size = cams.pi3.size;
    progress("SAM 3D Body", 0.0);
    let (people, mhr_faces) = read_people(opts, t_count)?;
    progress("masks", 0.0);
    let masks = match &opts.masks {
        Some(m) if !m.is_dir() => {
            return Err(ImportError::Missing {
                what: "SAM2 mask folder (--masks)".into(),
                path: m.clone(),
            });
        }
        Some(m) => Some(sam2::read_masks(m, t_count, depth_size)?),
        None => {
            warnings.push(
                "no SAM2 masks (--masks): the person's mask is the SAM 3D Body mesh's silhouette"
                    .into(),
            );
            None
        }
    };
    let person = follow_person(opts, masks.as_ref(), &people, image_size, &mut warnings)?;
    let centre = [image_size[0] as f64 / 2.0, image_size[1] as f64 / 2.0];
    let (focal, f_sam, rms_max) = focal_lengths(&person, &people, centre);
    if rms_max > 2.0 {
        warnings.push(format!(
            "SAM 3D Body's 2D keypoints are up to {rms_max:.1} px (RMS) from its 3D keypoints \
             projected with its focal length and the image centre"
        ));
    }
    if (f_sam / cams.focal - 1.0).abs() > 0.1 {
        warnings.push(format!(
            "SAM 3D Body's focal length ({f_sam:.0} px) and π³'s ({:.0} px) differ by {:.0} %: \
             the person is placed at depth × {:.3} along its pelvis's pixel ray",
            cams.focal,
            (f_sam / cams.focal - 1.0).abs() * 100.0,
            cams.focal / f_sam
        ));
    }
    let reference: &[[f32; 3]] = person
        .present
        .first()
        .and_then(|&t| person.at(&people, t))
        .map_or(&[], |p| &p.vertices);
    let topology = Topology::read(opts, mhr_faces, reference, &mut warnings)?;
    progress("human", 0.0);
    let human = build_human(&person, &people, &focal, centre, &cams, &topology);

    let [dw, dh] = depth_size;
    let kd = cams.pi3.intrinsics;
    let mask = match (&masks, person.object) {
        (Some(m), Some((id, _))) => m.person(id),
        _ => {
            let nv = human.num_vertices;
            (0..t_count)
                .into_par_iter()
                .map(|t| {
                    let pts: Vec<[f32; 3]> = human.vertices[t * nv * 3..(t + 1) * nv * 3]
                        .chunks_exact(3)
                        .map(|c| [c[0], c[1], c[2]])
                        .collect();
                    silhouette(&pts, &human.faces, &kd, [dw, dh])
                })
                .collect::<Vec<_>>()
                .concat()
        }
    };
    let empty: Vec<usize> = (0..t_count)
        .filter(|&t| !mask[t * dw * dh..(t + 1) * dw * dh].contains(&1))
        .collect();
    if !empty.is_empty() {
        warnings.push(format!(
            "the person's mask is empty in frames {}",
            frame_ranges(&empty)
        ));
    }
    let vertices = human.num_vertices;
    let clip = Clip {
        meta: ClipMeta {
            format: FORMAT_V1.to_string(),
            name: opts.name.clone().unwrap_or_else(|| leaf.to_string()),
            fps,
            frames: t_count,
            depth_size,
            image_size,
            joint_names: sam3d::joint_names(),
            keypoint_joints: sam3d::keypoint_map().iter().map(|&(_, j)| j).collect(),
            frames_dir: Some("frames".into()),
            video: None,
        },
        scene: SceneArrays {
            depth: cams.pi3.depth,
            conf: cams.pi3.conf,
            world_from_camera: cams.pi3.cam_to_world,
            intrinsics: kd,
        },
        masks: MaskArrays { person: mask },
        human,
        ground_truth: None,
        frames: None,
    };
    progress("writing", 0.0);
    write_bundle(dir, &clip, None)?;
    progress("done", 1.0);
    Ok(ImportReport {
        frames: t_count,
        fps,
        depth_size,
        image_size,
        vertices,
        person_object: person.object.map(|(id, _)| id),
        frames_without_person: person.absent,
        focal_pi3_px: cams.focal,
        focal_sam3d_px: f_sam,
        keypoint_rms_px: rms_max,
        warnings,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests;
