//! `meshmimic import`: a clip bundle from a video and the front-end tools' own outputs.

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::import::{ImportOptions, PersonChoice, SmplxTopology, import_clip};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ImportArgs {
    /// The video file (decoded with ffmpeg), or a folder of frame images.
    #[arg(long)]
    video: PathBuf,
    /// Frames per second of the clip (default: the video's own rate; 30 for a folder).
    #[arg(long)]
    fps: Option<f64>,
    /// π³'s output: an npz of `local_points`, `camera_poses`, `conf` (and `points`) as
    /// `Pi3.forward` returns them.
    #[arg(long)]
    pi3: PathBuf,
    /// SAM2's mask folder (vos_inference layout: NNNNN.png with object ids, or NNN/NNNNN.png
    /// per object). Without it, the person's mask is its mesh silhouette.
    #[arg(long)]
    masks: Option<PathBuf>,
    /// SAM 3D Body's output folder: FRAME_PERSON.npz per detection, and faces.npy.
    #[arg(long)]
    sam3d: PathBuf,
    /// The MHR mesh faces, when the SAM 3D Body folder has no faces.npy (.npy or .ply).
    #[arg(long)]
    faces: Option<PathBuf>,
    /// Which person: `auto`, or the SAM2 object id (without masks: the detection index in
    /// the first frame).
    #[arg(long, default_value = "auto")]
    person: PersonChoice,
    /// SMPL-X topology (10 475 vertices) instead of the MHR mesh, through MHR's
    /// `mhr2smplx_mapping.npz`.
    #[arg(long)]
    smplx_mapping: Option<PathBuf>,
    /// SMPL-X's own faces for that topology (.npy, or SMPL-X's model .npz with `f`); without
    /// them MHR's triangles are clustered onto the SMPL-X vertices.
    #[arg(long, requires = "smplx_mapping")]
    smplx_faces: Option<PathBuf>,
    /// The clip's name (default: the output folder's name).
    #[arg(long)]
    name: Option<String>,
    /// The bundle folder to write (must not exist, or be empty).
    #[arg(long)]
    out: PathBuf,
    /// Print the import report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &ImportArgs) -> anyhow::Result<()> {
    let opts = ImportOptions {
        video: a.video.clone(),
        fps: a.fps,
        pi3: a.pi3.clone(),
        masks: a.masks.clone(),
        sam3d: a.sam3d.clone(),
        faces: a.faces.clone(),
        person: a.person,
        smplx: a.smplx_mapping.as_ref().map(|mapping| SmplxTopology {
            mapping: mapping.clone(),
            faces: a.smplx_faces.clone(),
        }),
        name: a.name.clone(),
    };
    let bar = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template("{spinner} import: {msg} ({elapsed})") {
        bar.set_style(style);
    }
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    let report = import_clip(&opts, &a.out, &mut |stage, _| {
        bar.set_message(stage.to_string())
    });
    bar.finish_and_clear();
    let report = report?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "imported {} frames at {} fps: depth {}×{}, images {}×{}, {} vertices, person {}; \
             focal π³ {:.0} px, SAM 3D Body {:.0} px, keypoints within {:.3} px: {}",
            report.frames,
            report.fps,
            report.depth_size[0],
            report.depth_size[1],
            report.image_size[0],
            report.image_size[1],
            report.vertices,
            report
                .person_object
                .map_or("(mesh silhouette)".to_string(), |id| format!("object {id}")),
            report.focal_pi3_px,
            report.focal_sam3d_px,
            report.keypoint_rms_px,
            a.out.display()
        );
    }
    Ok(())
}
