//! The fidelity benchmark (`meshmimic bench fidelity`): a fixed list of clips made from real
//! motion capture in `../shared/reference/motions` (climbs onto boxes, a crawl up a slope,
//! playground jumps, walks, kicks, dances, athletic jumps, karate), each staged on its
//! terrain with the calibrated front-end errors (`synth --motion`, fixed seeds), run
//! through the whole pipeline and scored against its ground truth: `bench.md` and
//! `bench.json` in the output folder, plus every clip bundle and export folder.

use crate::export::export_clip;
use anyhow::Context;
use meshmimic_core::bundle::{Clip, read_bundle};
use meshmimic_core::geometry::umeyama;
use meshmimic_core::mocap::{MotionFormat, read_motion_with};
use meshmimic_core::retarget::RetargetProfile;
use meshmimic_core::robot::RobotModel;
use meshmimic_core::run::{ReconEdits, Report, RobotSpec, RunSettings};
use meshmimic_core::skeleton::ContactState;
use meshmimic_core::synth::captured::{CaptureOptions, TerrainSource};
use meshmimic_core::synth::terrain::Terrain;
use meshmimic_core::synth::{CameraStyle, ErrorModel, FrontEnd, SynthOptions};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One clip of the benchmark.
#[derive(Clone, Copy, Debug)]
pub struct BenchClip {
    pub name: &'static str,
    /// Relative to the `motions` folder.
    pub path: &'static str,
    pub kind: &'static str,
    pub start_s: f64,
    pub frames: usize,
    pub seed: u64,
    /// Frame rate of a G1 CSV.
    pub source_fps: Option<f64>,
}

const fn clip(
    name: &'static str,
    path: &'static str,
    kind: &'static str,
    start_s: f64,
    seed: u64,
) -> BenchClip {
    BenchClip {
        name,
        path,
        kind,
        start_s,
        frames: 300,
        seed,
        source_fps: None,
    }
}

/// The benchmark's clips (14 from 5 sources; 300 frames at 30 fps where the capture is
/// that long — the ASAP clips are 4–5 s, the Bandai Namco walk 6.5 s).
pub const CLIPS: [BenchClip; 14] = [
    clip(
        "climb0",
        "holosoma_climb/mocap_climb_seq_0/mocap_climb_seq_0_joint_positions_f900-3700.npy",
        "multi-box climb",
        12.0,
        1,
    ),
    clip(
        "climb1",
        "holosoma_climb/mocap_climb_seq_1/mocap_climb_seq_1_joint_positions_f0-2422.npy",
        "box climb",
        7.5,
        2,
    ),
    clip(
        "climb2",
        "holosoma_climb/mocap_climb_seq_2/mocap_climb_seq_2_joint_positions_f100-3110.npy",
        "box climb",
        8.5,
        3,
    ),
    clip(
        "crawl4",
        "holosoma_climb/mocap_climb_seq_4/mocap_climb_seq_4_joint_positions_f0-2303.npy",
        "crawl up a slope",
        7.5,
        4,
    ),
    clip(
        "cmu_climb",
        "cmu_iclone/001_14.bvh",
        "playground climb",
        2.0,
        5,
    ),
    clip(
        "cmu_jumps",
        "cmu_iclone/001_01.bvh",
        "playground jumps",
        2.0,
        6,
    ),
    clip(
        "bn_walk",
        "bandai_namco_1/dataset-1_walk_normal_001.bvh",
        "walk",
        0.0,
        7,
    ),
    clip(
        "bn_kick",
        "bandai_namco_1/dataset-1_kick_normal_001.bvh",
        "kicks",
        1.0,
        8,
    ),
    clip(
        "bn_dance",
        "bandai_namco_1/dataset-1_dance-short_normal_001.bvh",
        "dance",
        10.0,
        9,
    ),
    clip(
        "asap_jump",
        "asap_video_smpl/g1_23dof/video_jump_forward_level3_filter_amass.npz",
        "forward jump",
        0.0,
        10,
    ),
    clip(
        "asap_hop",
        "asap_video_smpl/g1_23dof/video_single_foot_jump_level1_filter_amass.npz",
        "one-foot jumps",
        0.0,
        11,
    ),
    clip(
        "asap_cr7",
        "asap_video_smpl/g1_23dof/video_CR7_level1_filter_amass.npz",
        "jump celebration",
        0.0,
        12,
    ),
    BenchClip {
        source_fps: Some(60.0),
        ..clip(
            "g1_karate",
            "g1_moves/M_Move8/M_Move8.csv",
            "karate (G1 proxy)",
            1.0,
            13,
        )
    },
    BenchClip {
        source_fps: Some(30.0),
        ..clip(
            "g1_dance",
            "g1_lafan1_unitree/dance1_subject2.csv",
            "dance (G1 proxy)",
            20.0,
            14,
        )
    },
];

/// `--quick`: two clips of 100 frames (what CI runs).
pub fn quick_clips() -> Vec<BenchClip> {
    [CLIPS[0], CLIPS[9]]
        .map(|c| BenchClip { frames: 100, ..c })
        .to_vec()
}

/// The reference folder: `$MESHMIMIC_REFERENCE`, else `../shared/reference` beside the
/// source tree or the working directory.
pub fn reference_dir() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("MESHMIMIC_REFERENCE") {
        return Some(PathBuf::from(p));
    }
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference");
    let cwd = PathBuf::from("../shared/reference");
    [here, cwd].into_iter().find(|p| p.join("motions").is_dir())
}

/// One row of the table. Lengths in metres, errors in the units their names say.
#[derive(Clone, Debug, Default, Serialize)]
pub struct BenchRow {
    pub clip: String,
    pub kind: String,
    pub source: String,
    pub frames: usize,
    pub boxes: usize,
    pub w_mpjpe_mm: f64,
    pub wa_mpjpe_mm: f64,
    pub chamfer_m: Option<f64>,
    /// The Chamfer was taken on the whole exported terrain: none of it lay where the
    /// cameras saw (DESIGN.md's crop left nothing; a collapsed reconstruction does that).
    pub chamfer_uncropped: bool,
    pub alpha_error_pct: f64,
    /// Deepest human vertex into the exported terrain.
    pub human_penetration_max_m: f64,
    /// Deepest human vertex into the TRUE terrain, the human rigidly aligned to the truth.
    pub human_penetration_true_max_m: f64,
    /// Deepest robot collision sphere into the exported terrain (our colliders).
    pub robot_penetration_max_m: f64,
    /// The official G1 in MuJoCo against the exported terrain (`tools/robot_terrain.py`),
    /// when Python, MuJoCo and the official model are there.
    pub robot_penetration_mujoco_max_m: Option<f64>,
    pub human_skate_m_per_frame: f64,
    pub robot_skate_m_per_frame: f64,
    /// Frames (both feet counted) the reconstruction has a foot in stance.
    pub stance_frames: usize,
    /// Robot ankle links vs the reconstructed person's ankles, horizontal, stance frames.
    pub robot_feet_stance_mean_m: f64,
    pub robot_feet_stance_max_m: f64,
    /// The same against the true person (rigidly aligned).
    pub robot_feet_true_stance_mean_m: f64,
    pub robot_feet_true_stance_max_m: f64,
    pub robot_pelvis_mean_m: f64,
    pub robot_hands_mean_m: f64,
    /// Share of frames with a robot joint at its limit.
    pub joint_limit_frames_pct: f64,
    /// The joint at its limit on most frames, and its share of frames (%).
    pub joint_limit_most: Option<(String, f64)>,
    /// The staged truth's own figures: its deepest penetration, its worst stance gap, and
    /// its stance-foot skate by the same rule as the human's (`quality::foot_skate`: every
    /// 4th foot vertex within 2 cm of the true terrain on both frames).
    pub truth_penetration_max_m: f64,
    pub truth_foot_gap_max_m: f64,
    pub truth_skate_m_per_frame: f64,
    pub timings_ms: serde_json::Value,
    pub synth_ms: f64,
    pub wall_ms: f64,
    /// The fidelity goals this clip misses (issue "physically right on real motion").
    pub goals_missed: Vec<String>,
}

/// Runs the benchmark over `clips` into `out` (bundles in `out/clips`, exports in
/// `out/runs`), writing `bench.json` and `bench.md`.
pub fn run_fidelity(
    motions: &Path,
    clips: &[BenchClip],
    out: &Path,
    options: &SynthOptions,
    status: &mut dyn FnMut(usize, &str),
) -> anyhow::Result<Vec<BenchRow>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut rows = Vec::new();
    for (i, c) in clips.iter().enumerate() {
        status(i, &format!("{}: staging", c.name));
        let row = bench_one(motions, c, out, options, &mut |m| status(i, m))
            .with_context(|| format!("benchmark clip {} ({})", c.name, c.path))?;
        rows.push(row);
        write_tables(out, &rows)?;
    }
    Ok(rows)
}

fn bench_one(
    motions: &Path,
    c: &BenchClip,
    out: &Path,
    options: &SynthOptions,
    status: &mut dyn FnMut(&str),
) -> anyhow::Result<BenchRow> {
    let t_wall = Instant::now();
    let path = motions.join(c.path);
    let format = if c.path.ends_with(".csv") {
        Some(MotionFormat::G1Csv)
    } else {
        None
    };
    let mut motion = read_motion_with(&path, format, c.source_fps)?;
    motion.name = c.name.to_string();
    let staging = CaptureOptions {
        terrain: TerrainSource::Auto,
        start_s: c.start_s,
        frames: Some(c.frames),
        distractors: 0,
        seed: c.seed,
    };
    let front = FrontEnd {
        camera: CameraStyle::Handheld,
        errors: ErrorModel::calibrated(),
    };
    let opts = SynthOptions {
        seed: c.seed,
        ..options.clone()
    };
    let clip_dir = out.join("clips").join(c.name);
    let t0 = Instant::now();
    let (s, summary) =
        crate::synth::write_capture_clip(&motion, &staging, &front, &clip_dir, &opts, status)?;
    let synth_ms = t0.elapsed().as_secs_f64() * 1e3;
    let truth_terrain = s.motion.terrain.clone();
    let truth_joints: Vec<Vec<Vector3<f64>>> = s
        .motion
        .poses
        .iter()
        .map(|p| p.position.iter().map(|q| q.coords).collect())
        .collect();
    let truth_contacts = s.motion.contacts.clone();
    drop(s);
    let clip = std::sync::Arc::new(read_bundle(&clip_dir)?);
    let run_dir = out.join("runs").join(c.name);
    status(&format!("{}: running", c.name));
    let report = export_clip(
        &clip_dir,
        clip.clone(),
        &RunSettings::default(),
        &ReconEdits::default(),
        std::sync::Arc::new(RobotSpec::g1()),
        &run_dir,
        &mut |stage, f| status(&format!("{}: {stage} {:.0} %", c.name, 100.0 * f)),
    )?;
    let truth = Truth {
        terrain: &truth_terrain,
        joints: &truth_joints,
        contacts: &truth_contacts,
    };
    let mut row = score(&clip, &report, &run_dir, &truth)?;
    row.clip = c.name.to_string();
    row.kind = c.kind.to_string();
    row.source = c.path.to_string();
    row.boxes = summary["staging"]["boxes"].as_u64().unwrap_or(0) as usize;
    row.truth_penetration_max_m = summary["truth_penetration_max_m"]
        .as_f64()
        .unwrap_or(f64::NAN);
    row.truth_foot_gap_max_m = summary["truth_foot_gap_max_m"].as_f64().unwrap_or(f64::NAN);
    row.truth_skate_m_per_frame =
        truth_skate(&clip, &clip_dir.join("truth/human.npz"), &truth_terrain)?;
    row.synth_ms = synth_ms;
    row.robot_penetration_mujoco_max_m = mujoco_penetration(&run_dir);
    row.goals_missed = goals_missed(&row);
    row.wall_ms = t_wall.elapsed().as_secs_f64() * 1e3;
    Ok(row)
}

/// The staged truth's stance-foot skate: its body (`truth/human.npz`, export frame) against
/// the true terrain, by the rule the exported human is scored with.
fn truth_skate(clip: &Clip, human: &Path, terrain: &Terrain) -> anyhow::Result<f64> {
    let (_, vertices) = meshmimic_core::eval::ExportHuman::read_points(human)?;
    let nv = clip.human.num_vertices.max(1);
    let feet = meshmimic_core::recon::result::skate_vertices(
        clip.human.vertex_part.as_deref().unwrap_or_default(),
    );
    let frames = vertices.len() / nv;
    let tracks: Vec<Vec<Vector3<f64>>> = feet
        .iter()
        .map(|&i| (0..frames).map(|t| vertices[t * nv + i]).collect())
        .collect();
    Ok(meshmimic_core::quality::foot_skate_m(&tracks, terrain))
}

/// What the staged clip really is: terrain, joints and contacts, export frame of the truth.
struct Truth<'a> {
    terrain: &'a Terrain,
    joints: &'a [Vec<Vector3<f64>>],
    contacts: &'a [ContactState],
}

/// The figures of one finished run.
fn score(
    clip: &Clip,
    report: &Report,
    run_dir: &Path,
    truth: &Truth<'_>,
) -> anyhow::Result<BenchRow> {
    let (truth_terrain, truth_joints) = (truth.terrain, truth.joints);
    let gt = clip
        .ground_truth
        .as_ref()
        .context("the bench clip has no ground truth")?;
    let m = report.metrics.as_ref();
    let h = &report.quality.human;
    let r = &report.quality.robot;
    let tr = r.tracking.clone().unwrap_or_default();
    let frames = clip.meta.frames;
    let mean2 = |v: [f64; 2]| (v[0] + v[1]) / 2.0;
    let max2 = |v: [f64; 2]| v[0].max(v[1]);
    let mut row = BenchRow {
        frames,
        w_mpjpe_mm: m.map_or(f64::NAN, |m| m.w_mpjpe_mm),
        wa_mpjpe_mm: m.map_or(f64::NAN, |m| m.wa_mpjpe_mm),
        chamfer_m: m.and_then(|m| m.chamfer_m),
        alpha_error_pct: 100.0 * (report.scale / gt.scale - 1.0),
        human_penetration_max_m: h.penetration_max_m,
        robot_penetration_max_m: r.common.penetration_max_m,
        human_skate_m_per_frame: h.foot_skate_m,
        robot_skate_m_per_frame: r.common.foot_skate_m,
        stance_frames: tr.stance_frames.iter().sum(),
        robot_feet_stance_mean_m: mean2(tr.feet_stance_horizontal_mean_m),
        robot_feet_stance_max_m: max2(tr.feet_stance_horizontal_max_m),
        robot_pelvis_mean_m: tr.pelvis_horizontal_mean_m,
        robot_hands_mean_m: mean2(tr.hands_mean_m),
        joint_limit_frames_pct: 100.0 * r.joint_limit_frames as f64 / frames.max(1) as f64,
        joint_limit_most: r
            .joint_limit_frames_per_joint
            .iter()
            .enumerate()
            .max_by_key(|(_, n)| **n)
            .filter(|(_, n)| **n > 0)
            .and_then(|(i, n)| {
                let name = report.robot.joint_names.get(i)?.clone();
                Some((name, 100.0 * *n as f64 / frames.max(1) as f64))
            }),
        timings_ms: serde_json::to_value(&report.timings_ms).unwrap_or_default(),
        ..Default::default()
    };
    if row.chamfer_m.is_none() {
        let pred = meshmimic_core::eval::read_result(run_dir)?;
        let truth_pts: Vec<Vector3<f64>> = gt
            .scene_points
            .iter()
            .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        if let Some(points) = pred.scene_points.filter(|p| !p.is_empty()) {
            let c = meshmimic_core::metrics::chamfer(
                &points,
                &truth_pts,
                0.02,
                &meshmimic_core::metrics::ChamferAlignment::Icp(Default::default()),
            )?;
            row.chamfer_m = Some(c.chamfer_m);
            row.chamfer_uncropped = true;
        }
    }
    // The reconstruction rigidly aligned to the truth (all joints, all frames).
    let (pred_joints, vertices) =
        meshmimic_core::eval::ExportHuman::read_points(&run_dir.join("human.npz"))?;
    let truth_flat: Vec<Vector3<f64>> = truth_joints.iter().flatten().copied().collect();
    let n = pred_joints.len().min(truth_flat.len());
    let align = umeyama(&pred_joints[..n], &truth_flat[..n], false)
        .context("aligning the reconstructed human to the truth")?;
    row.human_penetration_true_max_m = vertices
        .iter()
        .map(|v| -truth_terrain.distance(&nalgebra::Point3::from(align.apply(v))))
        .fold(0.0, f64::max);
    // The robot's ankle links against the true ankles.
    let robot = RobotModel::g1();
    let profile = RetargetProfile::g1(&robot, &clip.meta.joint_names)?;
    let motion = meshmimic_core::export::motion::read_motion_csv(
        &run_dir.join("motion.csv"),
        clip.meta.fps,
        robot.joints.iter().map(|j| j.name.clone()).collect(),
        robot.bodies.iter().map(|b| b.name.clone()).collect(),
    )?;
    let kp = |name: &str| profile.keypoints.iter().find(|k| k.human_name == name);
    let (Some(la), Some(ra)) = (kp("left_ankle"), kp("right_ankle")) else {
        anyhow::bail!("the G1 profile has no ankle keypoints");
    };
    let mut errs = Vec::new();
    let n = frames.min(motion.root_pos.len());
    for (t, truth_t) in truth_joints.iter().enumerate().take(n) {
        let [x, y, z] = motion.root_pos[t];
        let [w, i, j, k] = motion.root_quat_wxyz[t];
        let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, i, j, k));
        let poses = robot.fk(&Vector3::new(x, y, z), &rot, &motion.joint_pos[t]);
        for (side, k) in [la, ra].into_iter().enumerate() {
            if !truth.contacts.get(t).is_some_and(|c| c[side]) {
                continue;
            }
            let p = (poses[k.robot.body] * nalgebra::Point3::from(k.robot.offset)).coords;
            let p = align.apply(&p);
            let truth = truth_t[k.human_joint];
            errs.push((p.xy() - truth.xy()).norm());
        }
    }
    row.robot_feet_true_stance_mean_m = if errs.is_empty() {
        0.0
    } else {
        errs.iter().sum::<f64>() / errs.len() as f64
    };
    row.robot_feet_true_stance_max_m = errs.iter().copied().fold(0.0, f64::max);
    Ok(row)
}

/// The official G1's deepest penetration into the exported terrain, from
/// `tools/robot_terrain.py` (needs python3 with mujoco and the official model); `None`
/// when it cannot run.
fn mujoco_penetration(run_dir: &Path) -> Option<f64> {
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/robot_terrain.py");
    if !tool.is_file() || std::env::var_os("MESHMIMIC_MUJOCO").is_none() {
        return None;
    }
    let out = std::process::Command::new("python3")
        .arg(&tool)
        .arg(run_dir)
        .arg("--json")
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["official"]["penetration_max_m"].as_f64()
}

/// The goals of the robustness issue, as (name, met).
fn goals_missed(r: &BenchRow) -> Vec<String> {
    let mut miss = Vec::new();
    let mut check = |name: &str, ok: bool| {
        if !ok {
            miss.push(name.to_string());
        }
    };
    check("W-MPJPE ≤ 150 mm", r.w_mpjpe_mm <= 150.0);
    check("WA-MPJPE ≤ 40 mm", r.wa_mpjpe_mm <= 40.0);
    check("Chamfer ≤ 3 cm", r.chamfer_m.is_some_and(|c| c <= 0.03));
    check("α within 3 %", r.alpha_error_pct.abs() <= 3.0);
    check(
        "human penetration ≤ 2 cm",
        r.human_penetration_max_m <= 0.02,
    );
    check(
        "robot penetration ≤ 1 cm",
        r.robot_penetration_max_m <= 0.01,
    );
    check(
        "human skate ≤ 5 mm/frame",
        r.human_skate_m_per_frame <= 0.005,
    );
    check(
        "robot skate ≤ 5 mm/frame",
        r.robot_skate_m_per_frame <= 0.005,
    );
    check(
        "robot feet ≤ 5 cm mean",
        r.stance_frames > 0 && r.robot_feet_stance_mean_m <= 0.05,
    );
    check(
        "robot feet ≤ 15 cm max",
        r.stance_frames > 0 && r.robot_feet_stance_max_m <= 0.15,
    );
    check(
        "joint limits ≤ 5 % of frames",
        r.joint_limit_frames_pct <= 5.0,
    );
    miss
}

fn cm(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1}", 100.0 * x)
    } else {
        "–".into()
    }
}

fn mm(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1}", 1000.0 * x)
    } else {
        "–".into()
    }
}

/// `bench.json` (every row, every field) and `bench.md` (the table).
pub fn write_tables(out: &Path, rows: &[BenchRow]) -> anyhow::Result<()> {
    let json = out.join("bench.json");
    std::fs::write(&json, serde_json::to_string_pretty(rows)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let mut md = String::from(
        "| clip | kind | frames | boxes | W / WA-MPJPE mm | Chamfer cm | α err % | human pen. cm (own / true terrain) | robot pen. cm (ours / MuJoCo G1) | skate mm/frame (human / robot / truth) | robot feet vs person, stance, cm (mean / max; vs truth mean) | joint-limit frames % (most: joint, %) | truth pen. / gap cm | wall s | goals missed |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.0} / {:.0} | {} | {:+.1} | {} / {} | {} / {} | {} / {} / {} | {} / {}; {} | {:.0} ({}) | {} / {} | {:.0} | {} |\n",
            r.clip,
            r.kind,
            r.frames,
            r.boxes,
            r.w_mpjpe_mm,
            r.wa_mpjpe_mm,
            r.chamfer_m.map_or("–".into(), |c| format!("{}{}", cm(c), if r.chamfer_uncropped { "*" } else { "" })),
            r.alpha_error_pct,
            cm(r.human_penetration_max_m),
            cm(r.human_penetration_true_max_m),
            cm(r.robot_penetration_max_m),
            r.robot_penetration_mujoco_max_m.map_or("–".into(), cm),
            mm(r.human_skate_m_per_frame),
            mm(r.robot_skate_m_per_frame),
            mm(r.truth_skate_m_per_frame),
            if r.stance_frames == 0 { "– (no stance)".to_string() } else { cm(r.robot_feet_stance_mean_m) },
            if r.stance_frames == 0 { "–".to_string() } else { cm(r.robot_feet_stance_max_m) },
            cm(r.robot_feet_true_stance_mean_m),
            r.joint_limit_frames_pct,
            r.joint_limit_most.as_ref().map_or("–".into(), |(n, p)| format!("{}, {p:.0}", n.trim_end_matches("_joint"))),
            cm(r.truth_penetration_max_m),
            cm(r.truth_foot_gap_max_m),
            r.wall_ms / 1e3,
            r.goals_missed.len(),
        ));
    }
    let met = rows.iter().filter(|r| r.goals_missed.is_empty()).count();
    md.push_str(&format!(
        "\n{met} of {} clips meet every goal. * Chamfer of the whole exported terrain: none of it lay where the cameras saw.\n",
        rows.len()
    ));
    let path = out.join("bench.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))
}
