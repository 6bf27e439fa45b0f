//! `recording.mcap`: a small synthetic recording written and read back with the `mcap`
//! crate; with `MESHMIMIC_MCAP_PY=1` also checked by `tools/check_mcap.py` (Python mcap
//! reader with CRC validation + `jsonschema.validate` of every message).
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests")]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::{FPS, T, recording};

use meshmimic_core::export::mcap::{McapError, schemas, write_recording_mcap};
use meshmimic_core::export::recording::RecordingError;
use serde_json::Value;

fn frame_ns(t: usize) -> u64 {
    (t as f64 * 1e9 / FPS).round() as u64
}

/// A small JSON-schema check: required keys, types, array items, oneOf consts, enums.
fn conforms(v: &Value, s: &Value, at: &str) -> Result<(), String> {
    if let Some(t) = s.get("type").and_then(Value::as_str) {
        let ok = match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_i64() || v.is_u64(),
            "boolean" => v.is_boolean(),
            _ => false,
        };
        if !ok {
            return Err(format!("{at}: expected {t}, found {v}"));
        }
    }
    if let Some(min) = s.get("minimum").and_then(Value::as_f64)
        && v.as_f64().is_some_and(|x| x < min)
    {
        return Err(format!("{at}: {v} below {min}"));
    }
    if let Some(one_of) = s.get("oneOf").and_then(Value::as_array)
        && !one_of.iter().any(|c| c.get("const") == Some(v))
    {
        return Err(format!("{at}: {v} is none of the enum's constants"));
    }
    if let Some(e) = s.get("enum").and_then(Value::as_array)
        && !e.contains(v)
    {
        return Err(format!("{at}: {v} not in {e:?}"));
    }
    if let Some(req) = s.get("required").and_then(Value::as_array) {
        for k in req.iter().filter_map(Value::as_str) {
            if v.get(k).is_none() {
                return Err(format!("{at}: missing required field `{k}`"));
            }
        }
    }
    if let (Some(props), Some(obj)) = (
        s.get("properties").and_then(Value::as_object),
        v.as_object(),
    ) {
        for (k, sub) in props {
            if let Some(x) = obj.get(k) {
                conforms(x, sub, &format!("{at}.{k}"))?;
            }
        }
        for k in obj.keys() {
            if !props.contains_key(k) {
                return Err(format!("{at}: field `{k}` is not in the schema"));
            }
        }
    }
    if let (Some(items), Some(arr)) = (s.get("items"), v.as_array()) {
        for (i, x) in arr.iter().enumerate() {
            conforms(x, items, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

fn unbase64(s: &str) -> Vec<u8> {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = Vec::new();
    let (mut acc, mut bits) = (0u32, 0);
    for c in s.bytes().filter(|&c| c != b'=') {
        let v = A.iter().position(|&a| a == c).expect("base64 symbol") as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    out
}

/// (schema name, schema encoding, message encoding, messages (log time, JSON)).
type Topic = (String, String, String, Vec<(u64, Value)>);

struct Read {
    topics: BTreeMap<String, Topic>,
}

fn read(path: &Path) -> Read {
    let bytes = std::fs::read(path).unwrap();
    let schemas: BTreeMap<&str, Value> = schemas().into_iter().collect();
    let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        let schema = ch
            .schema
            .as_ref()
            .unwrap_or_else(|| panic!("{} has no schema", ch.topic));
        let json_schema: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(
            Some(&json_schema),
            schemas.get(schema.name.as_str()),
            "{}: the stored schema is the writer's {}",
            ch.topic,
            schema.name
        );
        assert_eq!(
            json_schema["title"], schema.name,
            "schema title = schema name"
        );
        let msg: Value = serde_json::from_slice(&m.data)
            .unwrap_or_else(|e| panic!("{}: message is not JSON: {e}", ch.topic));
        if let Err(e) = conforms(&msg, &json_schema, &ch.topic) {
            panic!("{} does not conform to {}: {e}", ch.topic, schema.name);
        }
        assert_eq!(m.log_time, m.publish_time);
        if let Some(ts) = msg.get("timestamp") {
            let ns = ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap();
            assert_eq!(ns, m.log_time, "{}: timestamp = log time", ch.topic);
        }
        topics
            .entry(ch.topic.clone())
            .or_insert_with(|| {
                (
                    schema.name.clone(),
                    schema.encoding.clone(),
                    ch.message_encoding.clone(),
                    Vec::new(),
                )
            })
            .3
            .push((m.log_time, msg));
    }
    // The summary's statistics agree with the stream.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    let n: usize = topics.values().map(|t| t.3.len()).sum();
    assert_eq!(stats.message_count as usize, n);
    for (id, ch) in &summary.channels {
        assert_eq!(
            stats.channel_message_counts[id] as usize,
            topics[&ch.topic].3.len(),
            "{}",
            ch.topic
        );
    }
    Read { topics }
}

#[test]
fn recording_round_trips_with_foxglove_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let rec = recording(dir.path());
    let path = dir.path().join("recording.mcap");
    let summary = write_recording_mcap(&path, &rec).unwrap();
    assert!(path.exists() && !dir.path().join("recording.mcap.partial").exists());
    assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());

    let r = read(&path);
    let b = 3;
    let expected: BTreeMap<&str, (&str, usize)> = BTreeMap::from([
        ("/terrain", ("foxglove.SceneUpdate", 1)),
        ("/scene/points", ("foxglove.PointCloud", 1)),
        ("/human", ("foxglove.SceneUpdate", T)),
        ("/robot", ("foxglove.SceneUpdate", T)),
        ("/tf", ("foxglove.FrameTransform", T * b)),
        ("/camera/tf", ("foxglove.FrameTransform", T)),
        ("/camera/image", ("foxglove.CompressedImage", 2)),
        // Bands: left foot 0-1, 3-4; right foot 2-4; left hand 2-2 → 4 bands, 8 events.
        ("/contacts", ("meshmimic.ContactEvent", 8)),
        ("/contacts/log", ("foxglove.Log", 8)),
        ("/contacts/state", ("meshmimic.ContactState", T)),
    ]);
    let found: BTreeMap<&str, (&str, usize)> = r
        .topics
        .iter()
        .map(|(t, v)| (t.as_str(), (v.0.as_str(), v.3.len())))
        .collect();
    assert_eq!(found, expected);
    for (topic, (_, enc, msg_enc, _)) in &r.topics {
        assert_eq!(
            (enc.as_str(), msg_enc.as_str()),
            ("jsonschema", "json"),
            "{topic}"
        );
    }
    let summary_counts: BTreeMap<&str, usize> = summary
        .channels
        .iter()
        .map(|(k, v)| (k.as_str(), *v as usize))
        .collect();
    assert_eq!(
        summary_counts,
        expected.iter().map(|(k, v)| (*k, v.1)).collect()
    );
    assert_eq!(
        summary.messages as usize,
        expected.values().map(|v| v.1).sum::<usize>()
    );
    assert_eq!(summary.end_time_ns, frame_ns(T - 1));

    // Per-frame topics: one message at each frame time, in order.
    for topic in ["/human", "/robot", "/camera/tf", "/contacts/state"] {
        let times: Vec<u64> = r.topics[topic].3.iter().map(|m| m.0).collect();
        assert_eq!(times, (0..T).map(frame_ns).collect::<Vec<_>>(), "{topic}");
    }

    // Terrain: the mesh as one triangle list.
    let terrain = &r.topics["/terrain"].3[0].1["entities"][0];
    assert_eq!(terrain["id"], "terrain");
    assert_eq!(terrain["frame_id"], "world");
    let tri = &terrain["triangles"][0];
    assert_eq!(tri["points"].as_array().unwrap().len(), 4);
    assert_eq!(tri["indices"], serde_json::json!([0, 1, 2, 0, 2, 3]));
    assert_eq!(
        tri["points"][2],
        serde_json::json!({"x": 1.0, "y": 1.0, "z": 0.0})
    );

    // Human: the frame's vertices and the shared faces.
    for (t, (_, m)) in r.topics["/human"].3.iter().enumerate() {
        let tri = &m["entities"][0]["triangles"][0];
        assert_eq!(tri["indices"], serde_json::json!([0, 1, 2, 1, 3, 2]));
        let want = &rec.human.as_ref().unwrap().vertices[t];
        for (p, w) in tri["points"].as_array().unwrap().iter().zip(want) {
            for (k, c) in ["x", "y", "z"].iter().zip(w) {
                assert!(
                    (p[k].as_f64().unwrap() - f64::from(*c)).abs() <= 0.5e-4 + 1e-9,
                    "{t} {p}"
                );
            }
        }
    }

    // Robot: per frame a sphere (pelvis), a capsule (cylinder + 2 end spheres), a cube, and
    // a skeleton line list with one segment per parent-child pair.
    let robot = rec.robot.as_ref().unwrap();
    for (t, (_, m)) in r.topics["/robot"].3.iter().enumerate() {
        let e = &m["entities"][0];
        assert_eq!(e["spheres"].as_array().unwrap().len(), 3);
        assert_eq!(e["cylinders"].as_array().unwrap().len(), 1);
        assert_eq!(e["cubes"].as_array().unwrap().len(), 1);
        let pelvis = &e["spheres"][0];
        assert_eq!(
            pelvis["size"],
            serde_json::json!({"x": 0.2, "y": 0.2, "z": 0.2})
        );
        let px = pelvis["pose"]["position"]["x"].as_f64().unwrap();
        assert!((px - robot.poses[t][0].position[0]).abs() < 1e-12);
        let cyl = &e["cylinders"][0];
        assert!((cyl["pose"]["position"]["z"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        assert!((cyl["size"]["z"].as_f64().unwrap() - 0.2).abs() < 1e-12);
        // Capsule end caps at the segment's ends (z 0.6 and 0.4).
        let caps: Vec<f64> = [1, 2]
            .iter()
            .map(|&i| e["spheres"][i]["pose"]["position"]["z"].as_f64().unwrap())
            .collect();
        assert!(
            (caps[0] - 0.4).abs() < 1e-12 && (caps[1] - 0.6).abs() < 1e-12,
            "{caps:?}"
        );
        assert_eq!(e["lines"][0]["points"].as_array().unwrap().len(), 4);
    }

    // Transforms: one per body per frame, parent world, the FK pose.
    let tf = &r.topics["/tf"].3;
    for t in 0..T {
        for (i, name) in robot.body_names.iter().enumerate() {
            let (ns, m) = &tf[t * b + i];
            assert_eq!(*ns, frame_ns(t));
            assert_eq!(m["parent_frame_id"], "world");
            assert_eq!(m["child_frame_id"], name.as_str());
            let q = robot.poses[t][i].quat_wxyz;
            let rot = &m["rotation"];
            assert_eq!(
                [&rot["w"], &rot["x"], &rot["y"], &rot["z"]].map(|v| v.as_f64().unwrap()),
                q
            );
        }
    }
    for (t, (_, m)) in r.topics["/camera/tf"].3.iter().enumerate() {
        assert_eq!(m["child_frame_id"], "camera");
        assert!((m["translation"]["x"].as_f64().unwrap() - 0.1 * t as f64).abs() < 1e-12);
    }

    // Images: the files' bytes, formats from the extension, at their frames' times.
    let imgs = &r.topics["/camera/image"].3;
    assert_eq!((imgs[0].0, imgs[1].0), (frame_ns(0), frame_ns(1)));
    assert_eq!(imgs[0].1["format"], "png");
    assert_eq!(imgs[1].1["format"], "jpeg");
    assert_eq!(imgs[0].1["frame_id"], "camera");
    for (i, (_, m)) in imgs.iter().enumerate() {
        let file = rec.cameras[i].image.as_ref().unwrap();
        assert_eq!(
            unbase64(m["data"].as_str().unwrap()),
            std::fs::read(file).unwrap()
        );
    }
    let png = unbase64(imgs[0].1["data"].as_str().unwrap());
    assert_eq!(image::load_from_memory(&png).unwrap().width(), 4);

    // Point cloud: packed x y z float32 little-endian.
    let pc = &r.topics["/scene/points"].3[0].1;
    assert_eq!(pc["point_stride"], 12);
    assert_eq!(
        pc["fields"],
        serde_json::json!([{"name": "x", "offset": 0, "type": 7},
            {"name": "y", "offset": 4, "type": 7}, {"name": "z", "offset": 8, "type": 7}])
    );
    let data = unbase64(pc["data"].as_str().unwrap());
    let pts: Vec<[f32; 3]> = data
        .chunks(12)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect();
    assert_eq!(pts, rec.scene_points);

    // Contact events: start and end of every band, in time order, ends inclusive.
    let events: Vec<(String, String, u64, u64)> = r.topics["/contacts"]
        .3
        .iter()
        .map(|(ns, m)| {
            (
                m["part"].as_str().unwrap().to_string(),
                m["event"].as_str().unwrap().to_string(),
                m["frame"].as_u64().unwrap(),
                *ns,
            )
        })
        .collect();
    let want = [
        ("left_foot", "start", 0),
        ("left_foot", "end", 1),
        ("right_foot", "start", 2),
        ("left_hand", "start", 2),
        ("left_hand", "end", 2),
        ("left_foot", "start", 3),
        ("left_foot", "end", 4),
        ("right_foot", "end", 4),
    ];
    let mut got: Vec<_> = events
        .iter()
        .map(|(p, e, f, ns)| {
            assert_eq!(*ns, frame_ns(*f as usize));
            (p.as_str(), e.as_str(), *f as usize)
        })
        .collect();
    let mut want_sorted = want.to_vec();
    got.sort();
    want_sorted.sort();
    assert_eq!(got, want_sorted);
    let times: Vec<u64> = events.iter().map(|e| e.3).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    let state = &r.topics["/contacts/state"].3[2].1;
    assert_eq!(
        [
            &state["left_foot"],
            &state["right_foot"],
            &state["left_hand"],
            &state["right_hand"]
        ],
        [false, true, true, false].map(Value::from).each_ref()
    );

    if std::env::var("MESHMIMIC_MCAP_PY").as_deref() == Ok("1") {
        python_check(&path, &expected);
    }
}

fn python_check(path: &Path, expected: &BTreeMap<&str, (&str, usize)>) {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tools/check_mcap.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "check_mcap.py failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["ok"], true, "{v}");
    assert_eq!(v["invalid"], 0, "{v}");
    let total: usize = expected.values().map(|e| e.1).sum();
    assert_eq!(v["messages"], total, "{v}");
    for (topic, (schema, n)) in expected {
        assert_eq!(v["channels"][topic]["messages"], *n, "{topic}: {v}");
        assert_eq!(v["channels"][topic]["schema"], *schema, "{topic}: {v}");
        assert_eq!(v["channels"][topic]["validated"], *n, "{topic}: {v}");
    }
    assert_eq!(
        v["library"],
        format!("meshmimic {}", env!("CARGO_PKG_VERSION"))
    );

    // The checker is not vacuous: a message missing a required field fails it.
    let bad = path.with_file_name("bad_message.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&bad).unwrap(),
        ))
        .unwrap();
        let schema = schemas()
            .into_iter()
            .find(|s| s.0 == "foxglove.FrameTransform")
            .unwrap()
            .1
            .to_string();
        let sid = w
            .add_schema("foxglove.FrameTransform", "jsonschema", schema.as_bytes())
            .unwrap();
        let cid = w.add_channel(sid, "/tf", "json", &BTreeMap::new()).unwrap();
        let msg = serde_json::json!({"timestamp": {"sec": 0, "nsec": 0},
            "parent_frame_id": "world", "child_frame_id": "a",
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0}});
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: 1,
                log_time: 0,
                publish_time: 0,
            },
            msg.to_string().as_bytes(),
        )
        .unwrap();
        w.finish().unwrap();
    }
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&bad)
        .output()
        .unwrap();
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    assert!(!out.status.success(), "{v}");
    assert_eq!(
        (v["ok"].clone(), v["invalid"].clone()),
        (false.into(), 1.into()),
        "{v}"
    );
    assert!(v["errors"][0].as_str().unwrap().contains("rotation"), "{v}");
}

#[test]
fn inconsistent_recordings_are_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let base = recording(dir.path());

    let mut r = base.clone();
    r.fps = 0.0;
    assert!(matches!(
        write_recording_mcap(&path, &r),
        Err(McapError::Recording(RecordingError::BadFps(_)))
    ));

    let mut r = base.clone();
    r.contacts.pop();
    let e = write_recording_mcap(&path, &r).unwrap_err();
    assert!(
        matches!(
            e,
            McapError::Recording(RecordingError::FrameCount {
                what: "contacts",
                expected: 5,
                found: 4
            })
        ),
        "{e}"
    );

    let mut r = base.clone();
    r.human.as_mut().unwrap().faces.push([0, 1, 9]);
    let e = write_recording_mcap(&path, &r).unwrap_err().to_string();
    assert!(
        e.contains("human") && e.contains("face 2") && e.contains("9"),
        "{e}"
    );

    let mut r = base.clone();
    r.human.as_mut().unwrap().vertices[3].pop();
    let e = write_recording_mcap(&path, &r).unwrap_err();
    assert!(
        matches!(
            e,
            McapError::Recording(RecordingError::VertexCount { frame: 3, .. })
        ),
        "{e}"
    );

    let mut r = base.clone();
    r.robot.as_mut().unwrap().poses[2][1].quat_wxyz = [2.0, 0.0, 0.0, 0.0];
    let e = write_recording_mcap(&path, &r).unwrap_err().to_string();
    assert!(
        e.contains("frame 2") && e.contains("thigh") && e.contains("unit"),
        "{e}"
    );

    let mut r = base.clone();
    r.robot.as_mut().unwrap().geoms[0].body = 7;
    let e = write_recording_mcap(&path, &r).unwrap_err();
    assert!(
        matches!(
            e,
            McapError::Recording(RecordingError::BodyIndex {
                index: 7,
                bodies: 3,
                ..
            })
        ),
        "{e}"
    );

    let mut r = base.clone();
    r.cameras[3].image = Some(dir.path().join("frame.bmp"));
    let e = write_recording_mcap(&path, &r).unwrap_err();
    assert!(
        matches!(
            e,
            McapError::Recording(RecordingError::ImageFormat { frame: 3, .. })
        ),
        "{e}"
    );
    assert!(!path.exists(), "refused before writing");

    // A missing image file is found while writing: an error naming it, no file left.
    let mut r = base.clone();
    r.cameras[4].image = Some(dir.path().join("missing.png"));
    let e = write_recording_mcap(&path, &r).unwrap_err().to_string();
    assert!(e.contains("frame 4") && e.contains("missing.png"), "{e}");
    assert!(!path.exists() && !dir.path().join("bad.mcap.partial").exists());
}

#[test]
fn a_recording_without_optional_tracks_has_only_the_scene_channels() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = recording(dir.path());
    rec.human = None;
    rec.robot = None;
    rec.cameras.clear();
    rec.contacts.clear();
    let path = dir.path().join("scene_only.mcap");
    let s = write_recording_mcap(&path, &rec).unwrap();
    let topics: Vec<&str> = s.channels.keys().map(String::as_str).collect();
    assert_eq!(topics, ["/scene/points", "/terrain"]);
    let r = read(&path);
    assert_eq!(r.topics.len(), 2);
}
