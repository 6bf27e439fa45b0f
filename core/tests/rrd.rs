//! `recording.rrd` (feature `rerun`): a small synthetic recording logged into the SDK's
//! memory sink and decoded back into chunks (entities, rows, timelines, times), written
//! to a file atomically, and refused when inconsistent. `tools/check_rrd.py` (Python
//! rerun-sdk) reads a real export's file in tests/e2e.rs.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::{FPS, T, recording};
use meshmimic_core::export::mcap::McapError;
use meshmimic_core::export::recording::RecordingError;
use meshmimic_core::export::rrd::{
    FRAME, ITERATION, LOSS_TERMS, RrdError, TIME, log_recording, write_recording_rrd,
};
use rerun::log::{Chunk, LogMsg};

/// Per entity (no leading `/`, SDK-internal `__` entities left out): static rows,
/// temporal rows, timelines (the SDK's own `log_time` left out), and each timeline's
/// times in order.
#[derive(Default, Debug)]
struct Decoded {
    static_rows: usize,
    rows: usize,
    timelines: BTreeSet<String>,
    times: BTreeMap<String, Vec<i64>>,
}

fn decode(msgs: &[LogMsg]) -> BTreeMap<String, Decoded> {
    let mut out: BTreeMap<String, Decoded> = BTreeMap::new();
    for m in msgs {
        let LogMsg::ArrowMsg(_, arrow) = m else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(arrow).unwrap();
        let path = chunk.entity_path().to_string();
        let path = path.trim_start_matches('/').to_string();
        if path.starts_with("__") {
            continue;
        }
        let d = out.entry(path).or_default();
        if chunk.is_static() {
            d.static_rows += chunk.num_rows();
        } else {
            d.rows += chunk.num_rows();
        }
        for (name, col) in chunk.timelines() {
            // The SDK stamps every row with its wall-clock log time: not ours.
            let name = name.to_string();
            if name == "log_time" || name == "log_tick" {
                continue;
            }
            d.timelines.insert(name.clone());
            d.times
                .entry(name)
                .or_default()
                .extend_from_slice(col.times_raw());
        }
    }
    for d in out.values_mut() {
        for v in d.times.values_mut() {
            v.sort_unstable();
        }
    }
    out
}

#[test]
fn every_entity_decodes_with_its_rows_and_timelines() {
    let dir = tempfile::tempdir().unwrap();
    let rec = recording(dir.path());
    let (stream, storage) = rerun::RecordingStreamBuilder::new("meshmimic-test")
        .enabled(true)
        .memory()
        .unwrap();
    let summary = log_recording(&stream, &rec, true).unwrap();
    stream.flush_blocking().unwrap();
    let got = decode(&storage.take());

    let frames: Vec<i64> = (0..T as i64).collect();
    let per_frame = [
        "world/camera",
        "world/human",
        "world/robot/capsules",
        "world/robot/spheres",
        "world/robot/boxes",
        "world/robot/skeleton",
        "contacts/left_foot",
        "contacts/right_foot",
        "contacts/left_hand",
        "contacts/right_hand",
        "retarget/laplacian",
        "retarget/slack",
        "retarget/iterations",
    ];
    for e in per_frame {
        let d = got.get(e).unwrap_or_else(|| panic!("{e} missing: {got:?}"));
        assert_eq!(d.rows, T, "{e}");
        assert_eq!(
            d.timelines,
            BTreeSet::from([FRAME.to_string(), TIME.to_string()]),
            "{e}"
        );
        assert_eq!(d.times[FRAME], frames, "{e}");
        // `time` is a duration in ns: t / fps.
        let ns: Vec<i64> = (0..T)
            .map(|t| (t as f64 / FPS * 1e9).round() as i64)
            .collect();
        assert_eq!(d.times[TIME], ns, "{e}");
    }
    for e in [
        "world",
        "world/terrain",
        "world/terrain/outlines",
        "world/scene_points",
        "world/camera_path",
    ] {
        let d = got.get(e).unwrap_or_else(|| panic!("{e} missing"));
        assert_eq!((d.static_rows, d.rows), (1, 0), "{e}");
    }
    // The pinhole is static, the images are per frame that has one (frames 0 and 1).
    let img = &got["world/camera/image"];
    assert_eq!((img.static_rows, img.rows), (1, 2));
    assert_eq!(img.times[FRAME], vec![0, 1]);
    // The human's triangles are static, its vertices per frame.
    assert_eq!(got["world/human"].static_rows, 1);
    // Contact band events: left foot starts 0, ends 1, starts 3, ends 4; right foot
    // starts 2, ends 4; left hand starts and ends 2.
    assert_eq!(
        got["contacts/events"].times[FRAME],
        vec![0, 1, 2, 2, 2, 3, 4, 4]
    );
    // Every loss term per iteration, on the iteration timeline only.
    for (stage, n) in [("alignment", 4), ("consistency", 9)] {
        let iters: Vec<i64> = (1..=n).collect();
        for term in LOSS_TERMS
            .iter()
            .map(|t| format!("loss/{stage}/{t}"))
            .chain([format!("solver/{stage}/alpha")])
        {
            let d = got.get(&term).unwrap_or_else(|| panic!("{term} missing"));
            assert_eq!(d.rows, n as usize, "{term}");
            assert_eq!(
                d.timelines,
                BTreeSet::from([ITERATION.to_string()]),
                "{term}"
            );
            assert_eq!(d.times[ITERATION], iters, "{term}");
        }
    }
    // The summary counts what the stream holds.
    for (e, d) in &got {
        assert_eq!(
            summary.entities.get(e).copied(),
            Some((d.rows + d.static_rows) as u64),
            "{e}"
        );
    }
    assert_eq!(summary.entities.len(), got.len());
    assert_eq!(
        summary.timelines,
        vec![FRAME.to_string(), ITERATION.to_string(), TIME.to_string()]
    );
}

#[test]
fn the_file_is_written_atomically_as_rrd() {
    let dir = tempfile::tempdir().unwrap();
    let rec = recording(dir.path());
    let path = dir.path().join("recording.rrd");
    let summary = write_recording_rrd(&path, &rec).unwrap();
    assert!(!dir.path().join("recording.rrd.partial").exists());
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(summary.bytes, bytes.len() as u64);
    assert_eq!(summary.path, path);
    // The RRD stream header's FourCC.
    assert_eq!(&bytes[..4], b"RRF2", "not an RRD stream");
    // The embedded PNG is in there (image bytes are stored as logged, maybe compressed:
    // at least the file is larger than the image).
    assert!(
        bytes.len()
            > std::fs::metadata(dir.path().join("000000.png"))
                .unwrap()
                .len() as usize
    );
    assert_eq!(summary.entities["world/human"], T as u64 + 1);
    assert_eq!(summary.entities["loss/consistency/total"], 9);
}

#[test]
fn inconsistent_recordings_are_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("recording.rrd");

    let mut r = recording(dir.path());
    r.human.as_mut().unwrap().vertices.pop();
    let e = write_recording_rrd(&path, &r).unwrap_err();
    assert!(
        matches!(
            e,
            RrdError::Recording(McapError::Recording(RecordingError::FrameCount {
                what: "human vertices",
                expected: T,
                found: 4
            }))
        ),
        "{e}"
    );
    assert!(!path.exists());

    let mut r = recording(dir.path());
    r.retarget.truncate(2);
    let e = write_recording_rrd(&path, &r).unwrap_err().to_string();
    assert!(e.contains("retarget energies has 2 frames"), "{e}");

    let mut r = recording(dir.path());
    r.intrinsics.as_mut().unwrap().focal[1] = f64::NAN;
    let e = write_recording_rrd(&path, &r).unwrap_err().to_string();
    assert!(e.contains("intrinsics is not finite"), "{e}");

    // An image that is gone is found while writing: named, and nothing is left behind.
    let mut r = recording(dir.path());
    let gone = dir.path().join("gone.png");
    r.cameras[2].image = Some(gone.clone());
    let e = write_recording_rrd(&path, &r).unwrap_err();
    match &e {
        RrdError::Recording(McapError::Recording(RecordingError::Image {
            frame, path: p, ..
        })) => {
            assert_eq!((*frame, p), (2, &gone));
        }
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("gone.png"), "{e}");
    assert!(!path.exists());
    assert!(!dir.path().join("recording.rrd.partial").exists());
}

#[test]
fn live_streaming_names_a_bad_url_and_a_missing_viewer() {
    use meshmimic_core::export::rrd::LiveRecording;
    use std::time::Duration;
    let e = LiveRecording::connect(Some("http://127.0.0.1:9876"), "t", Duration::from_secs(1))
        .err()
        .unwrap();
    assert!(matches!(e, RrdError::BadUrl { .. }), "{e}");
    assert!(e.to_string().ends_with("http://127.0.0.1:9876"), "{e}");
    // A loopback port where nothing listens (bound, then released).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let e = LiveRecording::connect(Some(&url), "t", Duration::from_millis(300))
        .err()
        .unwrap();
    match &e {
        RrdError::NoViewer { url: u, .. } => assert_eq!(u, &url),
        other => panic!("{other}"),
    }
}
