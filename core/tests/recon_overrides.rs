//! A wrong contact override changes the reconstruction the way it must.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::geometry::SignedDistance;
use meshmimic_core::recon::contacts::{ContactPart, PartOverride, PartOverrides};
use meshmimic_core::recon::result::{ExportSdf, export_human};
use meshmimic_core::run::{ReconEdits, RobotSpec, RunSettings, run_clip};
use meshmimic_core::skeleton::VertexPart;
use meshmimic_core::synth::{self, SceneKind, SynthOptions};
use std::sync::Arc;

/// Forcing the left foot "in contact" while it is really swinging pulls it down onto the
/// ground in exactly those frames; forcing it "off" removes its pairs.
#[test]
fn a_wrong_contact_override_pulls_the_swinging_foot_down() {
    let s = synth::generate(
        SceneKind::Walk1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::small(5)
        },
    );
    let clip = &s.clip;
    // The hard penetration bound off: it lifts any frame whose body goes deeper than 2 cm
    // back up (to 3 mm inside the bound), and the walker's stance foot is already about
    // that deep, so with it the false contact's pull shows as a 1 mm rise (0.1342 →
    // 0.1352 m; 0.1312 m without the bound). This test is about the contact term; the bound
    // has its own (`penetration_bound.rs`).
    let mut settings = RunSettings::default();
    settings.recon.penetration_bound_m = 0.0;
    let n = clip.meta.frames;
    // Swing phases of the left foot (truth), as override ranges.
    let mut swings = Vec::new();
    let mut t = 0;
    while t < n {
        if !s.motion.contacts[t][0] {
            let start = t;
            while t < n && !s.motion.contacts[t][0] {
                t += 1;
            }
            swings.push(start..t);
        }
        t += 1;
    }
    assert!(swings.len() >= 3, "walk1 has left-foot swings");
    let wrong_on = ReconEdits {
        parts: PartOverrides {
            entries: swings
                .iter()
                .map(|r| PartOverride {
                    part: ContactPart::LeftFoot,
                    frames: r.clone(),
                    on: true,
                })
                .collect(),
        },
        ..Default::default()
    };
    let wrong_off = ReconEdits {
        parts: PartOverrides {
            entries: vec![PartOverride {
                part: ContactPart::LeftFoot,
                frames: 0..n,
                on: false,
            }],
        },
        ..Default::default()
    };
    let parts = clip.human.vertex_part.as_ref().unwrap();
    let nv = clip.human.num_vertices;
    let swing_frames: Vec<usize> = swings.iter().flat_map(|r| r.clone()).collect();
    // Per run: the left foot's lowest-sole height per frame, its pairs per frame.
    let run = |edits: &ReconEdits| {
        let rec = run_clip(
            Arc::new(clip.clone()),
            &settings,
            edits,
            Arc::new(RobotSpec::g1()),
            &mut |_, _| {},
            &mut |_| {},
        )
        .unwrap();
        let (_, verts) = export_human(clip, &rec.state, &rec.frame);
        let sdf = ExportSdf {
            tsdf: &rec.scene.stage.tsdf_mesh,
            frame: rec.frame.clone(),
        };
        let height: Vec<f64> = (0..n)
            .map(|t| {
                (0..nv)
                    .filter(|&i| parts[i] == VertexPart::LeftFoot as u8)
                    .map(|i| sdf.signed_distance(&verts[t * nv + i].coords))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let pairs: Vec<usize> = rec
            .contacts
            .pairs
            .iter()
            .map(|ps| ps.iter().filter(|p| parts[p.vertex as usize] == 1).count())
            .collect();
        let frames = rec.contacts.state.iter().filter(|st| st[0]).count();
        (height, pairs, frames)
    };
    let (h_ok, pairs_ok, frames_ok) = run(&ReconEdits::default());
    let (h_on, pairs_on, frames_on) = run(&wrong_on);
    let (_, pairs_off, frames_off) = run(&wrong_off);
    // The swing frames where the wrong override created left-foot pairs.
    let forced: Vec<usize> = swing_frames
        .iter()
        .copied()
        .filter(|&t| pairs_on[t] > 0 && pairs_ok[t] == 0)
        .collect();
    assert!(
        forced.len() >= 5,
        "the override created pairs in {} swing frames",
        forced.len()
    );
    let mean = |h: &[f64]| forced.iter().map(|&t| h[t]).sum::<f64>() / forced.len() as f64;
    let (before, after) = (mean(&h_ok), mean(&h_on));
    println!(
        "left foot in the {} swing frames the override paired: {before:.4} m → {after:.4} m; \
         frames in contact {frames_ok} → {frames_on}; forced off: {} pairs, {frames_off} frames",
        forced.len(),
        pairs_off.iter().sum::<usize>()
    );
    // Pose is fixed, so only the frame's whole-body translation can answer the false contact
    // (against the keypoints, the depth and the stance foot): a small but definite drop.
    assert!(
        after < before - 0.001,
        "forcing contact must pull the swinging foot down: {before} → {after}"
    );
    assert!(frames_on > frames_ok);
    assert!(pairs_ok.iter().sum::<usize>() > 0);
    assert_eq!((pairs_off.iter().sum::<usize>(), frames_off), (0, 0));
}
