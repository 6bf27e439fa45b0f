//! The export folder (DESIGN.md "◆ Export folder") of a run: [`export_clip`] runs a clip
//! ([`meshmimic_core::run::Run`]) and writes it, [`write_export`] writes a finished run
//! (the studio's export of what it shows). What `meshmimic run`, `meshmimic export` and
//! the studio's export button all call.

use anyhow::Context;
use meshmimic_core::bundle::Clip;
use meshmimic_core::eval::{ExportHuman, evaluate, read_result};
use meshmimic_core::export::mcap::{
    CameraFrame, HumanTrack, Intrinsics, Pose, Recording, RetargetEnergy, RobotTrack,
    voxel_decimate, write_recording_mcap,
};
use meshmimic_core::export::motion::{
    RobotMotion, write_motion_csv, write_motion_gmr_pkl, write_motion_npz,
};
use meshmimic_core::export::scene::write_scene_xml;
use meshmimic_core::recon::result::{
    ExportSdf, FrameVertices, export_joints, export_vertices, human_quality,
};
use meshmimic_core::recon::solver::{Snapshot, Stage};
use meshmimic_core::retarget::{RobotConfig, robot_quality_tracked};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::run::report::{
    McapSummary, ReportContacts, ReportLosses, ReportQuality, ReportRecordings, ReportRobot,
    ReportTimings, RrdSummary,
};
use meshmimic_core::run::{
    REPORT_VERSION, ReconEdits, Report, RobotSpec, RunResult, RunSettings, Update, run_clip,
};
use meshmimic_core::scene::export::{convex_pieces, terrain_mesh, write_obj, write_stl};
use rayon::prelude::*;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// The files every export folder holds (DESIGN.md), all but `report.json` bit-identical
/// for the same inputs.
pub const EXPORT_FILES: [&str; 8] = [
    "motion.csv",
    "motion.npz",
    "motion_gmr.pkl",
    "human.npz",
    "terrain.obj",
    "terrain.stl",
    "scene.xml",
    "report.json",
];

/// The recordings every export folder also holds: equal in content for the same inputs
/// but not byte for byte (`recording.rrd` stamps rows with time-based ids), so not in
/// [`EXPORT_FILES`]. `recording.rrd` only with the `rerun` feature (the default build).
pub const RECORDING_FILES: &[&str] = &[
    "recording.mcap",
    #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
    "recording.rrd",
];

/// An export folder being written: everything goes to `OUT.incomplete` (clearly marked by
/// its name), and only a finished folder is renamed to `OUT` ([`StagedExport::commit`]).
/// A process killed at any moment leaves `OUT` absent, or the previous complete export, or
/// the new complete one, never a mix; the next export of the same folder removes the
/// leftovers (`OUT.incomplete`, `OUT.old`) and starts over. An existing `OUT` is replaced
/// only when it holds nothing but export files: anything else in it is the user's, and
/// the export refuses (naming what it found) rather than delete it.
pub struct StagedExport {
    out: std::path::PathBuf,
    staging: std::path::PathBuf,
    old: std::path::PathBuf,
}

/// `OUT.incomplete`: where an export is written until it is complete.
pub fn incomplete_path(out: &Path) -> std::path::PathBuf {
    meshmimic_core::project::sibling_path(out, ".incomplete")
}

impl StagedExport {
    /// Clears the leftovers of an interrupted export of `out` and creates the staging
    /// folder; refuses an `out` that holds anything but export files.
    pub fn begin(out: &Path) -> anyhow::Result<Self> {
        let staging = incomplete_path(out);
        let old = meshmimic_core::project::sibling_path(out, ".old");
        if out.exists() {
            if !out.is_dir() {
                anyhow::bail!(
                    "export folder {}: exists and is not a folder",
                    out.display()
                );
            }
            let foreign: Vec<String> = std::fs::read_dir(out)
                .with_context(|| format!("reading {}", out.display()))?
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| !OURS.contains(&n.as_str()) && !EXPORT_FILES.contains(&n.as_str()))
                .collect();
            if !foreign.is_empty() {
                anyhow::bail!(
                    "export folder {}: holds files that are not an export's ({}): an export replaces the whole folder, so choose an empty or new folder",
                    out.display(),
                    foreign.join(", ")
                );
            }
        }
        for leftover in [&staging, &old] {
            if leftover.exists() {
                std::fs::remove_dir_all(leftover).with_context(|| {
                    format!(
                        "removing {} (left by an export that did not finish)",
                        leftover.display()
                    )
                })?;
            }
        }
        std::fs::create_dir_all(&staging)
            .with_context(|| format!("creating {}", staging.display()))?;
        Ok(Self {
            out: out.to_path_buf(),
            staging,
            old,
        })
    }

    /// Where the files are written until [`StagedExport::commit`].
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Puts the finished folder in place: the previous `OUT` (if any) is renamed to
    /// `OUT.old`, the staging folder to `OUT`, and `OUT.old` is removed.
    pub fn commit(self) -> anyhow::Result<()> {
        if self.out.exists() {
            std::fs::rename(&self.out, &self.old).with_context(|| {
                format!("moving the previous export {} aside", self.out.display())
            })?;
        }
        std::fs::rename(&self.staging, &self.out).with_context(|| {
            format!(
                "renaming {} to {}",
                self.staging.display(),
                self.out.display()
            )
        })?;
        if self.old.exists() {
            std::fs::remove_dir_all(&self.old)
                .with_context(|| format!("removing {}", self.old.display()))?;
        }
        if let Some(parent) = self.out.parent()
            && let Ok(d) = std::fs::File::open(if parent.as_os_str().is_empty() {
                Path::new(".")
            } else {
                parent
            })
        {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// The other files of ours an export folder may hold: every recording any build writes (a
/// folder exported with the rerun feature is still an export folder to a build without
/// it) and `meshmimic eval`'s `metrics.json` (stale once the export is redone).
const OURS: [&str; 3] = ["recording.mcap", "recording.rrd", "metrics.json"];

/// Watches a run as it goes (a live rerun viewer, `meshmimic run --rerun`): every solver
/// iteration as it happens, then the finished recording. The defaults do nothing.
pub trait RunObserver {
    fn iteration(&mut self, _stage: Stage, _snapshot: &Snapshot) {}
    fn finished(&mut self, _recording: &Recording) {}
}

/// Observes nothing.
pub struct NoObserver;

impl RunObserver for NoObserver {}

/// Share of [`export_clip`]'s progress the run takes; writing the files the rest.
const RUN_FRACTION: f64 = 0.95;

/// Reads a settings file (TOML: `[recon]`, `[contacts]`, `[scene]`, `[retarget]`,
/// `tsdf_source`; missing fields take defaults, unknown `[recon]` keys are an error).
pub fn load_settings(path: &Path) -> anyhow::Result<RunSettings> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("settings file {}", path.display()))
}

/// Reads an edits file: JSON when it ends in `.json`, else TOML (`band`, `parts`,
/// `terrain`, `trim`; missing fields take defaults).
pub fn load_edits(path: &Path) -> anyhow::Result<ReconEdits> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).with_context(|| format!("edits file {}", path.display()))
    } else {
        toml::from_str(&text).with_context(|| format!("edits file {}", path.display()))
    }
}

/// Runs the whole pipeline on `clip` (read from `clip_dir`, which only names it in
/// errors and metrics) with `settings` and `edits` (trim, terrain edits, contact edits)
/// onto `robot`, and writes the export folder `out` (created if needed): `human.npz`,
/// `terrain.obj`, `terrain.stl`, `motion.csv`, `motion.npz`, `motion_gmr.pkl`,
/// `scene.xml`, `report.json` and the [`RECORDING_FILES`]. Returns the report (also
/// written). `progress(stage, fraction)` goes from 0 to 1 with the stage name (`scene`,
/// `terrain`, `alignment`, `contacts`, `consistency`, `retarget`, `writing`).
///
/// Deterministic: the same inputs give bit-identical files, except the timings in
/// `report.json` (`timings_ms`, and `recordings.rrd.bytes`) and `recording.rrd` (rerun
/// stamps its rows with time-based ids, so its size varies slightly too).
pub fn export_clip(
    clip_dir: &Path,
    clip: Arc<Clip>,
    settings: &RunSettings,
    edits: &ReconEdits,
    robot: Arc<RobotSpec>,
    out: &Path,
    progress: &mut dyn FnMut(&str, f64),
) -> anyhow::Result<Report> {
    export_clip_observed(
        clip_dir,
        clip,
        settings,
        edits,
        robot,
        out,
        progress,
        &mut NoObserver,
    )
}

/// [`export_clip`] with `observer` told of every solver iteration and of the finished
/// recording. Same files.
#[allow(
    clippy::too_many_arguments,
    reason = "export_clip's inputs and the observer"
)]
pub fn export_clip_observed(
    clip_dir: &Path,
    clip: Arc<Clip>,
    settings: &RunSettings,
    edits: &ReconEdits,
    robot: Arc<RobotSpec>,
    out: &Path,
    progress: &mut dyn FnMut(&str, f64),
    observer: &mut dyn RunObserver,
) -> anyhow::Result<Report> {
    let t0 = Instant::now();
    let name = clip.meta.name.clone();
    let result = run_clip(
        clip,
        settings,
        edits,
        robot,
        &mut |stage, f| progress(stage, f * RUN_FRACTION),
        &mut |u| {
            if let Update::Recon {
                stage, snapshot, ..
            } = u
            {
                observer.iteration(*stage, snapshot);
            }
        },
    )
    .with_context(|| format!("clip {name}"))?;
    let run_ms = t0.elapsed().as_secs_f64() * 1e3;
    write_export(
        clip_dir,
        &result,
        out,
        run_ms,
        &mut |stage, f| progress(stage, RUN_FRACTION + (1.0 - RUN_FRACTION) * f),
        observer,
    )
}

/// Writes the export folder of a finished run (what [`export_clip`] does after the run;
/// the studio exports the run it shows this way, without re-running it). `run_ms` is the
/// run's wall time for `timings_ms.total` (0 when not known). `progress` goes from 0 to 1
/// (`writing`, `done`). The same files, bit for bit, as [`export_clip`] for the same run.
pub fn write_export(
    clip_dir: &Path,
    result: &RunResult,
    out: &Path,
    run_ms: f64,
    progress: &mut dyn FnMut(&str, f64),
    observer: &mut dyn RunObserver,
) -> anyhow::Result<Report> {
    let t_export = Instant::now();
    let clip: &Clip = &result.clip;
    progress("writing", 0.0);
    let staged = StagedExport::begin(out)?;
    let out = staged.path();
    // The vertices are made a frame at a time wherever they are used (human.npz, the
    // quality figures, the recordings): a long clip never holds them all in f64.
    let (state, frame) = (&result.state, &result.frame);
    let joints = export_joints(clip, state, frame);
    let vertices = |t: usize| export_vertices(clip, t, state, frame);
    write_human(out, clip, state.alpha, &joints, &vertices)?;
    let set = frame.primitives(&result.scene.stage.fit.primitives);
    let mesh = terrain_mesh(&set);
    write_obj(
        &out.join("terrain.obj"),
        &mesh,
        &format!(
            "MeshMimic terrain of {}: export frame, z up, metres",
            clip.meta.name
        ),
    )?;
    write_stl(&out.join("terrain.stl"), &mesh)?;
    let sdf = ExportSdf {
        tsdf: &result.scene.stage.tsdf_mesh,
        frame: frame.clone(),
    };
    let human_q = human_quality(clip, &joints, &vertices, &result.contacts, &sdf);
    progress("writing", 0.2);
    // The robot, as the run's retarget left it, over the convex terrain MuJoCo will see.
    let nj = clip.meta.joint_names.len();
    let human_joints: Vec<Vec<nalgebra::Vector3<f64>>> = joints
        .chunks(nj)
        .map(|c| c.iter().map(|p| p.coords).collect())
        .collect();
    let configs = result.retarget.configs();
    let robot_q = robot_quality_tracked(&result.retarget.problem, &configs, &human_joints);
    let joint_names = write_robot(out, result, &convex_pieces(&set, 0.0), &configs)?;
    progress("writing", 0.4);
    // The run for Foxglove (recording.mcap) and rerun (recording.rrd): everything above,
    // per frame, and the solvers' iterations; beside it, the score against the ground
    // truth (read back from the files written above), when the clip has one.
    let (written, metrics) = rayon::join(
        || -> anyhow::Result<_> {
            let recording = run_recording(result, &mesh, &vertices, &configs);
            let written = write_recordings(out, &recording)?;
            Ok((recording, written))
        },
        || -> anyhow::Result<_> {
            match clip.ground_truth {
                Some(_) => Ok(Some(evaluate(clip_dir, clip, &read_result(out)?)?)),
                None => Ok(None),
            }
        },
    );
    let (recording, (recordings, recording_ms)) = written?;
    observer.finished(&recording);
    drop(recording);
    progress("writing", 0.9);
    let mut report = make_report(
        result,
        ReportQuality {
            human: human_q,
            robot: robot_q,
            human_bound: Some((*result.bound).clone()),
        },
        recordings,
        recording_ms,
        joint_names,
        run_ms + t_export.elapsed().as_secs_f64() * 1e3,
    );
    let write_report = |report: &Report| -> anyhow::Result<()> {
        let path = out.join("report.json");
        std::fs::write(&path, report.to_json())
            .with_context(|| format!("writing {}", path.display()))
    };
    report.metrics = metrics?;
    write_report(&report)?;
    staged.commit()?;
    progress("done", 1.0);
    Ok(report)
}

/// `human.npz`: the joints (T·J, export frame), the vertices made a frame at a time.
fn write_human(
    out: &Path,
    clip: &Clip,
    scale: f64,
    joints: &[nalgebra::Point3<f64>],
    vertices: &FrameVertices<'_>,
) -> anyhow::Result<()> {
    let nj = clip.meta.joint_names.len();
    let f32x3 = |p: &nalgebra::Point3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    let human = ExportHuman {
        joint_names: clip.meta.joint_names.clone(),
        joints: joints.iter().map(f32x3).collect(),
        num_vertices: clip.human.num_vertices,
        faces: clip.human.faces.clone(),
        scale,
        translations: (0..clip.meta.frames)
            .map(|t| f32x3(&joints[t * nj]))
            .collect(),
    };
    human.write(&out.join("human.npz"), &|t| {
        vertices(t).iter().map(f32x3).collect()
    })?;
    Ok(())
}

/// `motion.csv`, `motion.npz`, `motion_gmr.pkl` and `scene.xml`; returns the joint names
/// in `motion.csv`'s column order.
fn write_robot(
    out: &Path,
    result: &RunResult,
    pieces: &[meshmimic_core::scene::export::ConvexPiece],
    configs: &[RobotConfig],
) -> anyhow::Result<Vec<String>> {
    let robot = &result.robot.model;
    let fps = result.clip.meta.fps;
    let motion = robot_motion(robot, configs, fps);
    let fk = |p: &[f64; 3], q: &[f64; 4], j: &[f64]| body_poses(robot, p, q, j);
    write_motion_csv(&out.join("motion.csv"), &motion)?;
    write_motion_npz(&out.join("motion.npz"), &motion, &fk)?;
    write_motion_gmr_pkl(&out.join("motion_gmr.pkl"), &motion, &fk)?;
    write_scene_xml(
        &out.join("scene.xml"),
        robot,
        pieces,
        &format!(
            "MeshMimic scene of {}: export frame, z up, metres; robot {}",
            result.clip.meta.name, robot.name
        ),
    )?;
    Ok(motion.joint_names)
}

/// `recording.mcap` and (with the rerun feature) `recording.rrd`; what they hold and the
/// time writing them took (ms, mcap and rrd).
fn write_recordings(
    out: &Path,
    recording: &Recording,
) -> anyhow::Result<(ReportRecordings, (f64, Option<f64>))> {
    let mcap = || -> anyhow::Result<(McapSummary, f64)> {
        let t = Instant::now();
        let path = out.join("recording.mcap");
        let mcap = write_recording_mcap(&path, recording)
            .with_context(|| format!("writing {}", path.display()))?;
        let summary = McapSummary {
            bytes: mcap.bytes,
            messages: mcap.messages,
            channels: mcap.channels,
        };
        Ok((summary, t.elapsed().as_secs_f64() * 1e3))
    };
    // The two files at once (each is mostly one thread's serialising and compressing).
    #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
    {
        let rrd = || -> anyhow::Result<(RrdSummary, f64)> {
            let t = Instant::now();
            let path = out.join("recording.rrd");
            let rrd = meshmimic_core::export::rrd::write_recording_rrd(&path, recording)
                .with_context(|| format!("writing {}", path.display()))?;
            let summary = RrdSummary {
                bytes: rrd.bytes,
                entities: rrd.entities,
                timelines: rrd.timelines,
            };
            Ok((summary, t.elapsed().as_secs_f64() * 1e3))
        };
        let (m, r) = rayon::join(mcap, rrd);
        let ((mcap, mcap_ms), (rrd, rrd_ms)) = (m?, r?);
        let recordings = ReportRecordings {
            mcap: Some(mcap),
            rrd: Some(rrd),
        };
        Ok((recordings, (mcap_ms, Some(rrd_ms))))
    }
    #[cfg(not(all(feature = "rerun", not(target_arch = "wasm32"))))]
    {
        let (mcap, mcap_ms) = mcap()?;
        let recordings = ReportRecordings {
            mcap: Some(mcap),
            rrd: None,
        };
        Ok((recordings, (mcap_ms, None)))
    }
}

/// `report.json`'s contents for a finished run and what its export wrote.
fn make_report(
    result: &RunResult,
    quality: ReportQuality,
    recordings: ReportRecordings,
    (recording_ms, recording_rrd_ms): (f64, Option<f64>),
    joint_names: Vec<String>,
    total_ms: f64,
) -> Report {
    let clip = &result.clip;
    let (t, ret) = (&result.timings, &result.retarget);
    let frames = ret.frames.len();
    // Left foot, right foot, left hand, right hand.
    let frames_in_contact: Vec<usize> = (0..4)
        .map(|k| result.contacts.state.iter().filter(|s| s[k]).count())
        .collect();
    Report {
        version: REPORT_VERSION,
        clip: clip.meta.name.clone(),
        fps: clip.meta.fps,
        frames: clip.meta.frames,
        trim: result.edits.trim,
        terrain_edits: result.edits.terrain.len(),
        scale: result.state.alpha,
        timings_ms: ReportTimings {
            scene: t.scene_ms,
            problem: t.problem_ms,
            alignment: t.alignment_ms,
            contacts: t.contacts_ms,
            consistency: t.consistency_ms,
            consistency_iterations: t.consistency_iterations,
            consistency_step_median: t.consistency_step_ms_median,
            retarget_setup: ret.setup_ms,
            retarget: ret.solve_ms,
            retarget_frames_per_s: frames as f64 / (ret.solve_ms / 1e3).max(1e-9),
            recording: recording_ms,
            recording_rrd: recording_rrd_ms,
            total: total_ms,
        },
        losses: ReportLosses {
            alignment: result.alignment.last().map(|s| s.losses),
            consistency: result.consistency.last().map(|s| s.losses),
            alignment_history: result.alignment.clone(),
            consistency_history: result.consistency.clone(),
        },
        contacts: ReportContacts {
            pairs: result.contacts.total(),
            frames_in_contact,
        },
        settings: result.settings.clone(),
        recordings,
        quality,
        robot: ReportRobot {
            name: result.robot.model.name.clone(),
            model_source: result.robot.model_source.clone(),
            profile_source: result.robot.profile_source.clone(),
            scale: ret.problem.scale,
            joint_names,
            frames,
            slack_total_m: ret.frames.iter().map(|f| f.slack).sum::<f64>(),
            translation_corrections: ret.frames.iter().filter(|f| f.correction_m > 0.0).count(),
            retarget_iterations: ret.frames.iter().map(|f| f.iterations).sum::<usize>(),
        },
        metrics: None,
    }
}

/// The run as `recording.mcap` and `recording.rrd` hold it: terrain, scene points, the
/// cameras and frames, the human mesh and the robot per frame, contacts, the solvers'
/// iterations and the retarget's per-frame energy; export frame.
fn run_recording(
    result: &RunResult,
    terrain: &meshmimic_core::mesh::TriangleMesh,
    vertices: &FrameVertices<'_>,
    configs: &[RobotConfig],
) -> Recording {
    let clip: &Clip = &result.clip;
    let robot = &result.robot.model;
    let retarget = &result.retarget.frames;
    let f = &result.frame;
    let points: Vec<[f32; 3]> = result
        .scene
        .stage
        .cloud
        .points
        .iter()
        .map(|p| {
            let e = f.point(&nalgebra::Point3::from(*p));
            [e.x as f32, e.y as f32, e.z as f32]
        })
        .collect();
    let images = clip.frames.as_ref().map(|fr| &fr.paths);
    let cameras = clip
        .scene
        .world_from_camera
        .iter()
        .enumerate()
        .map(|(t, m)| {
            let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
            let p = f.point(&nalgebra::Point3::new(m[0][3], m[1][3], m[2][3]));
            let rot = nalgebra::UnitQuaternion::from_matrix(&(f.rotation * r));
            CameraFrame {
                pose: Pose::from_isometry(&nalgebra::Isometry3::from_parts(p.coords.into(), rot)),
                image: images.and_then(|v| v.get(t).cloned()),
            }
        })
        .collect();
    let human = HumanTrack {
        faces: clip.human.faces.clone(),
        vertices: (0..clip.meta.frames)
            .into_par_iter()
            .map(|t| {
                vertices(t)
                    .iter()
                    .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                    .collect()
            })
            .collect(),
    };
    let poses = configs
        .iter()
        .map(|c| {
            robot
                .fk(&c.root_pos, &c.root_rot, &c.q)
                .iter()
                .map(Pose::from_isometry)
                .collect()
        })
        .collect();
    Recording {
        clip: clip.meta.name.clone(),
        fps: clip.meta.fps,
        frames: clip.meta.frames,
        terrain: terrain.clone(),
        scene_points: voxel_decimate(&points, 0.05),
        cameras,
        human: Some(human),
        robot: Some(RobotTrack::from_model(robot, poses)),
        contacts: result.contacts.state.clone(),
        intrinsics: Some(Intrinsics::from_k(
            &clip.scene.intrinsics,
            clip.meta.depth_size,
            clip.meta.image_size,
        )),
        alignment: result.alignment.clone(),
        consistency: result.consistency.clone(),
        retarget: retarget
            .iter()
            .map(|f| RetargetEnergy {
                laplacian: f.laplacian,
                slack: f.slack,
                iterations: f.iterations,
            })
            .collect(),
    }
}

/// The retargeted configurations as the export's motion (MJCF joint and body order).
pub fn robot_motion(robot: &RobotModel, configs: &[RobotConfig], fps: f64) -> RobotMotion {
    RobotMotion {
        fps,
        joint_names: robot.joints.iter().map(|j| j.name.clone()).collect(),
        body_names: robot.bodies.iter().map(|b| b.name.clone()).collect(),
        root_pos: configs.iter().map(|c| c.root_pos.into()).collect(),
        root_quat_wxyz: configs
            .iter()
            .map(|c| {
                let q = c.root_rot.quaternion();
                [q.w, q.i, q.j, q.k]
            })
            .collect(),
        joint_pos: configs.iter().map(|c| c.q.clone()).collect(),
    }
}

/// World (position, quaternion w x y z) of every body for a root pose and joints.
pub fn body_poses(
    robot: &RobotModel,
    p: &[f64; 3],
    q: &[f64; 4],
    joints: &[f64],
) -> Vec<([f64; 3], [f64; 4])> {
    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0], q[1], q[2], q[3],
    ));
    robot
        .fk(&nalgebra::Vector3::from(*p), &rot, joints)
        .iter()
        .map(|iso| {
            let t = iso.translation.vector;
            let r = iso.rotation.quaternion();
            ([t.x, t.y, t.z], [r.w, r.i, r.j, r.k])
        })
        .collect()
}
