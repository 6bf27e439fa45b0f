//! The run as one object: stepped in pieces of any size it gives the same bits as stepped
//! to the end; an edit restarts exactly the stage `first_affected` names and the result is
//! then the same as a fresh run's with the new inputs (no path dependence); a profile that
//! does not fit is an error that names what is missing.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

use super::*;
use crate::recon::contacts::{BandStroke, ContactPart};
use crate::synth::{SceneKind, SynthOptions, generate};
use std::sync::Arc;

/// A short clip with contacts and a box (frames 0..40 of jb1).
fn clip() -> Arc<Clip> {
    let full = generate(
        SceneKind::Jb1,
        &SynthOptions {
            frames: false,
            ..SynthOptions::small(0)
        },
    )
    .clip;
    Arc::new(full.trimmed([0, 40]).unwrap())
}

fn run(clip: &Arc<Clip>, settings: &RunSettings, edits: &ReconEdits) -> Run {
    Run::new(
        clip.clone(),
        settings.clone(),
        edits.clone(),
        Arc::new(RobotSpec::g1()),
    )
}

fn finish(r: &mut Run) -> Arc<RunResult> {
    r.finish(&mut |_, _| {}, &mut |_| {}).unwrap()
}

/// Every number of a result, as bits: equal fingerprints are bit-identical results.
fn fingerprint(r: &RunResult) -> Vec<u64> {
    let mut out = vec![r.state.alpha.to_bits()];
    for d in &r.state.delta {
        out.extend(d.iter().map(|x| x.to_bits()));
    }
    out.extend(r.frame.translation.iter().map(|x| x.to_bits()));
    for (t, ps) in r.contacts.pairs.iter().enumerate() {
        out.push(t as u64);
        for p in ps {
            out.push(u64::from(p.vertex));
            out.extend(p.point.iter().map(|x| x.to_bits()));
        }
    }
    for s in &r.contacts.state {
        out.push(s.iter().fold(0, |a, b| a * 2 + u64::from(b)));
    }
    for f in &r.retarget.frames {
        out.extend(f.config.root_pos.iter().map(|x| x.to_bits()));
        out.extend(f.config.root_rot.coords.iter().map(|x| x.to_bits()));
        out.extend(f.config.q.iter().map(|x| x.to_bits()));
    }
    out
}

#[test]
fn small_steps_give_the_same_bits_as_one_run() {
    let c = clip();
    let settings = RunSettings::default();
    let edits = ReconEdits::default();
    let mut one = run(&c, &settings, &edits);
    let mut whole_steps = 0;
    while !one.is_done() {
        one.step();
        whole_steps += 1;
    }
    let whole = one.result().unwrap().clone();
    // The browser's way: a frame or a brick at a time, sized by the clock.
    let mut pieces = run(&c, &settings, &edits).with_small_steps();
    let (mut steps, mut building) = (0, 0);
    while !pieces.is_done() {
        assert!(!pieces.has_failed());
        for u in pieces.step() {
            // The alignment's problem, a frame or a few a step.
            if let Update::Stage {
                stage: StageId::Alignment,
                fraction,
            } = u
                && fraction == 0.0
            {
                building += 1;
            }
        }
        steps += 1;
    }
    assert!(
        steps > whole_steps,
        "{steps} small steps, {whole_steps} whole"
    );
    assert!(building > 1, "the problem was built in {building} steps");
    let pieces = pieces.result().unwrap().clone();
    assert_eq!(fingerprint(&whole), fingerprint(&pieces));
    assert_eq!(whole.alignment, pieces.alignment);
    assert_eq!(whole.consistency, pieces.consistency);
}

/// A run for a viewer streams the back-projected points frame chunk by frame chunk, and
/// ends with the same bits as a run without previews.
#[test]
fn previews_stream_points_and_keep_the_bits() {
    let c = clip();
    let settings = RunSettings::default();
    let edits = ReconEdits::default();
    let mut plain = run(&c, &settings, &edits);
    finish(&mut plain);
    let mut viewed = run(&c, &settings, &edits).with_previews();
    let (mut previews, mut points, mut before_scene) = (0, 0, true);
    while !viewed.is_done() {
        assert!(!viewed.has_failed());
        for u in viewed.step() {
            match u {
                Update::ScenePreview(p) => {
                    assert!(before_scene, "a preview after the scene");
                    assert!(p.iter().all(|v| v.iter().all(|x| x.is_finite())));
                    previews += 1;
                    points += p.len();
                }
                Update::Scene(_) => before_scene = false,
                _ => {}
            }
        }
    }
    assert!(previews >= 2, "{previews} previews");
    assert!(points >= 1000, "{points} preview points");
    let cloud = viewed.scene().unwrap().stage.cloud.points.len();
    assert!(
        points < 4 * cloud.max(5000),
        "{points} points for a cloud of {cloud}"
    );
    assert_eq!(
        fingerprint(plain.result().unwrap()),
        fingerprint(viewed.result().unwrap())
    );
}

/// After the first run, an edit of each kind restarts the stage `first_affected` names,
/// and the result equals a fresh run's with the edited inputs, bit for bit.
#[test]
fn an_edit_restarts_its_stage_and_gives_a_fresh_runs_bits() {
    let c = clip();
    let base_settings = RunSettings::default();
    let base_edits = ReconEdits::default();
    let mut live = run(&c, &base_settings, &base_edits);
    finish(&mut live);
    let aligned = live.aligned().cloned().unwrap();

    let mut retarget = base_settings.clone();
    retarget.retarget.smooth_weight *= 3.0;
    let mut consistency = base_settings.clone();
    consistency.recon.lambda_penetration *= 2.0;
    let mut alignment = base_settings.clone();
    alignment.recon.lambda_j2d *= 0.5;
    let mut parts = base_edits.clone();
    parts.parts.push(ContactPart::LeftFoot, 5..15, false);
    let mut band = base_edits.clone();
    band.band.push(
        12,
        BandStroke {
            u: 80.0,
            v: 70.0,
            radius_px: 8.0,
            add: true,
        },
    );
    // A terrain edit: the first fitted polygon raised 2 cm (π³ units, about).
    let first = live.scene().unwrap().raw_primitives.polygons[0].id;
    let mut terrain = base_edits.clone();
    terrain
        .terrain
        .push(crate::scene::primitives::PrimitiveEdit::Translate {
            id: first,
            offset: nalgebra::Vector3::new(0.0, 0.0, 0.02),
        });
    let mut scene = base_settings.clone();
    scene.scene.tsdf.voxel_scale *= 1.5;
    let cases: Vec<(&str, RunSettings, ReconEdits, StageId)> = vec![
        ("scene setting", scene, base_edits.clone(), StageId::Scene),
        (
            "terrain edit",
            base_settings.clone(),
            terrain,
            StageId::Terrain,
        ),
        (
            "retarget weight",
            retarget,
            base_edits.clone(),
            StageId::Retarget,
        ),
        (
            "consistency weight",
            consistency,
            base_edits.clone(),
            StageId::Consistency,
        ),
        (
            "alignment weight",
            alignment,
            base_edits.clone(),
            StageId::Alignment,
        ),
        (
            "contact part",
            base_settings.clone(),
            parts,
            StageId::Contacts,
        ),
        (
            "band stroke",
            base_settings.clone(),
            band,
            StageId::Contacts,
        ),
    ];
    let state = (base_settings.clone(), base_edits.clone());
    for (what, settings, edits, stage) in cases {
        let from = live.update(settings.clone(), edits.clone());
        assert_eq!(from, Some(stage), "{what}");
        assert_eq!(live.stage(), stage, "{what}");
        if stage > StageId::Alignment && stage != StageId::Retarget {
            assert!(live.aligned().is_some(), "{what}");
        }
        if stage > StageId::Alignment {
            // Upstream results are kept, not recomputed.
            assert_eq!(live.aligned(), Some(&aligned), "{what}");
        }
        let edited = finish(&mut live);
        let fresh = finish(&mut run(&c, &settings, &edits));
        assert_eq!(fingerprint(&edited), fingerprint(&fresh), "{what}");
        // Back to where it was: the first result again (undo).
        live.update(state.0.clone(), state.1.clone());
        let back = finish(&mut live);
        let first = finish(&mut run(&c, &base_settings, &base_edits));
        assert_eq!(fingerprint(&back), fingerprint(&first), "{what}: undo");
    }
    // Notes-only changes (nothing the run reads) restart nothing.
    assert_eq!(live.update(base_settings, base_edits), None);
    assert!(live.is_done());
}

/// The alignment reads none of the consistency-only fields: changing them all leaves
/// the aligned state identical, which is what lets an edit of them keep the alignment.
#[test]
fn alignment_ignores_the_consistency_fields() {
    let c = clip();
    let a = RunSettings::default();
    let mut b = a.clone();
    for name in CONSISTENCY_ONLY_FIELDS {
        let info = ReconSettings::FIELDS
            .iter()
            .find(|f| f.name == *name)
            .unwrap_or_else(|| panic!("{name} is not a ReconSettings field"));
        assert!(b.recon.set(name, 0.5 * (info.default + info.max)), "{name}");
    }
    assert_ne!(a.recon, b.recon);
    let aligned = |s: &RunSettings| {
        let mut r = run(&c, s, &ReconEdits::default());
        while r.stage() <= StageId::Alignment {
            assert!(!r.has_failed());
            r.step();
        }
        r.aligned().cloned().unwrap()
    };
    let (sa, sb) = (aligned(&a), aligned(&b));
    assert_eq!(sa.alpha.to_bits(), sb.alpha.to_bits());
    assert_eq!(sa.delta, sb.delta);
}

/// A clip whose joints the robot's profile cannot match stops at the retarget stage with
/// the profile's own message (which joint is missing) instead of cycling silently.
#[test]
fn a_profile_that_does_not_fit_the_clip_is_reported() {
    let mut clip = (*clip()).clone();
    let i = clip
        .meta
        .joint_names
        .iter()
        .position(|n| n == "left_ankle")
        .unwrap();
    clip.meta.joint_names[i] = "l_ankle".to_string();
    let c = Arc::new(clip);
    let mut r = run(&c, &RunSettings::default(), &ReconEdits::default());
    let mut failed = None;
    for _ in 0..10_000 {
        if let Some(why) = r.step().into_iter().find_map(|u| match u {
            Update::Failed(why) => Some(why),
            _ => None,
        }) {
            failed = Some(why);
            break;
        }
    }
    let why = failed.expect("the run should fail at the retarget stage");
    assert!(why.starts_with("retarget: "), "{why}");
    assert!(why.contains("left_ankle"), "{why}");
    assert!(r.has_failed());
    assert_eq!(r.stage(), StageId::Retarget);
    let e = run(&c, &RunSettings::default(), &ReconEdits::default())
        .finish(&mut |_, _| {}, &mut |_| {})
        .err()
        .unwrap();
    assert!(matches!(e, RunError::Profile(_)), "{e}");
}

#[test]
fn progress_runs_from_zero_to_one_in_stage_order() {
    let c = clip();
    let mut seen: Vec<(String, f64)> = Vec::new();
    run(&c, &RunSettings::default(), &ReconEdits::default())
        .finish(&mut |s, f| seen.push((s.to_string(), f)), &mut |_| {})
        .unwrap();
    assert!(
        seen.windows(2).all(|w| w[0].1 <= w[1].1 + 1e-12),
        "{seen:?}"
    );
    assert!(seen.last().unwrap().1 > 0.99, "{seen:?}");
    let order = ["scene", "alignment", "contacts", "consistency", "retarget"];
    let mut last = 0;
    for (s, _) in &seen {
        let k = order.iter().position(|o| o == s).unwrap_or(last);
        assert!(k >= last, "{s} after {}", order[last]);
        last = k;
    }
}
