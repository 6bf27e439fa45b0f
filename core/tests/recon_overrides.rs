//! A wrong contact override changes the reconstruction the way it must.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use meshmimic_core::geometry::SignedDistance;
use meshmimic_core::recon::contacts::{ContactPart, PartOverride, PartOverrides};
use meshmimic_core::recon::pipeline::{
    ExportSdf, ReconEdits, RunSettings, export_human, reconstruct,
};
use meshmimic_core::skeleton::VertexPart;
use meshmimic_core::synth::{self, SceneKind, SynthOptions};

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
    let settings = RunSettings::default();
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
    let run = |edits: &ReconEdits| {
        let rec = reconstruct(clip, &settings, edits, &mut |_, _| {});
        let (_, verts) = export_human(clip, &rec.state, &rec.frame);
        let sdf = ExportSdf {
            tsdf: &rec.scene.tsdf_mesh,
            frame: rec.frame.clone(),
        };
        // Mean height of the left foot's lowest sole vertex over its swing frames.
        let height = swing_frames
            .iter()
            .map(|&t| {
                (0..nv)
                    .filter(|&i| parts[i] == VertexPart::LeftFoot as u8)
                    .map(|i| sdf.signed_distance(&verts[t * nv + i].coords))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / swing_frames.len() as f64;
        let left_pairs: usize = rec
            .contacts
            .pairs
            .iter()
            .flatten()
            .filter(|p| parts[p.vertex as usize] == 1)
            .count();
        let left_frames = rec.contacts.state.iter().filter(|st| st[0]).count();
        (height, left_pairs, left_frames)
    };
    let (h_ok, pairs_ok, frames_ok) = run(&ReconEdits::default());
    let (h_on, _, frames_on) = run(&wrong_on);
    let (_, pairs_off, frames_off) = run(&wrong_off);
    println!(
        "left foot over its swings: as predicted {h_ok:.4} m ({pairs_ok} pairs, {frames_ok} frames in contact); \
         forced on {h_on:.4} m ({frames_on} frames); forced off: {pairs_off} pairs, {frames_off} frames"
    );
    assert!(
        h_on < h_ok - 0.003,
        "forcing contact must pull the swinging foot down: {h_ok} → {h_on}"
    );
    assert!(frames_on > frames_ok);
    assert!(pairs_ok > 0);
    assert_eq!((pairs_off, frames_off), (0, 0));
}
