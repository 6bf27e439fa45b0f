//! BVH of any rig: the HIERARCHY (ROOT / JOINT / End Site, OFFSET, CHANNELS of any count
//! and order per joint), the MOTION frames, forward kinematics to world joint positions,
//! and a joint-name map (TOML data, `maps/*.toml`) onto the 22 SMPL-X body joints.
//!
//! Rotation convention: the channels' rotations compose in the order they are listed,
//! intrinsically (`R = R_c1 · R_c2 · R_c3`), degrees. A joint's local transform is
//! `T(offset) · R`; position channels replace the matching offset component.
//!
//! # Joint maps
//!
//! ```toml
//! name = "my_rig"
//! units_to_metres = 0.01   # cm
//! up = "y"                 # "y" or "z"
//! skip_frames = 0          # frames to drop at the start (e.g. a T-pose)
//! notes = ["free text, copied into MocapClip::notes"]
//!
//! [joints]                 # all 22 SMPL-X body joints
//! pelvis = "Hips"          # a source joint (its origin)
//! spine2 = { from = "Spine", to = "Chest", t = 0.5 }   # a point t of the way from → to
//! head = { joint = "Head", offset = [3, 0, 0] }       # a point in a joint's frame (file units)
//! left_foot = "Toes_L.end" # `<joint>.end`: the joint's End Site
//!
//! [hand_tips]              # optional: a point beyond each wrist
//! left = "Hand_L.end"
//! right = "Hand_R.end"
//! ```
//!
//! A rig goes through the first built-in map ([`builtin_maps`]) whose joint names all occur
//! in the file, or a named one ([`read_with_named_map`]), or a user map file
//! ([`read_with_map`]).

use super::{Joints, MocapClip, MocapError, MotionFormat};
use crate::skeleton::{BODY_JOINT_NAMES, NUM_BODY_JOINTS};
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The built-in joint maps, in the order automatic selection tries them.
const BUILTIN_MAPS: [(&str, &str); 2] = [
    ("maps/cmu_iclone.toml", include_str!("maps/cmu_iclone.toml")),
    (
        "maps/bandai_namco.toml",
        include_str!("maps/bandai_namco.toml"),
    ),
];

/// One channel of a BVH joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
}

/// One joint of the hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    /// Offset from the parent joint, file units.
    pub offset: Vector3<f64>,
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel in a frame's numbers.
    pub first_channel: usize,
    /// The End Site's offset, when the joint has one.
    pub end_site: Option<Vector3<f64>>,
}

/// A parsed BVH file.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// Joints in file order (parents before children).
    pub joints: Vec<BvhJoint>,
    /// `Frame Time`, seconds.
    pub frame_time: f64,
    /// One row of channel values per frame (`num_channels` numbers each).
    pub frames: Vec<Vec<f64>>,
}

/// A named point of the rig: a joint's origin or its End Site.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PointRef {
    Joint(usize),
    End(usize),
}

impl Bvh {
    /// Total number of channels (numbers per frame).
    pub fn num_channels(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    fn point(&self, name: &str) -> Option<PointRef> {
        if let Some(i) = self.joint_index(name) {
            return Some(PointRef::Joint(i));
        }
        let base = name.strip_suffix(".end")?;
        let i = self.joint_index(base)?;
        self.joints[i].end_site.map(|_| PointRef::End(i))
    }

    /// World rotation and position (file units and axes) of every joint at `frame`.
    pub fn world_transforms(&self, frame: usize) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
        let values: &[f64] = self.frames.get(frame).map(|v| v.as_slice()).unwrap_or(&[]);
        let mut out: Vec<(Matrix3<f64>, Vector3<f64>)> = Vec::with_capacity(self.joints.len());
        for joint in &self.joints {
            let mut t = joint.offset;
            let mut r = Matrix3::identity();
            for (k, ch) in joint.channels.iter().enumerate() {
                let v = values.get(joint.first_channel + k).copied().unwrap_or(0.0);
                let axis = match ch {
                    Channel::Xposition => {
                        t.x = v;
                        continue;
                    }
                    Channel::Yposition => {
                        t.y = v;
                        continue;
                    }
                    Channel::Zposition => {
                        t.z = v;
                        continue;
                    }
                    Channel::Xrotation => Vector3::x_axis(),
                    Channel::Yrotation => Vector3::y_axis(),
                    Channel::Zrotation => Vector3::z_axis(),
                };
                r *= Rotation3::from_axis_angle(&axis, v.to_radians()).into_inner();
            }
            out.push(match joint.parent {
                Some(p) => (out[p].0 * r, out[p].1 + out[p].0 * t),
                None => (r, t),
            });
        }
        out
    }

    /// World position (file units and axes) of every joint origin and End Site at `frame`.
    /// Returns (joint origins, End Sites (None where a joint has none)).
    pub fn world_positions(&self, frame: usize) -> (Vec<Point3<f64>>, Vec<Option<Point3<f64>>>) {
        let tf = self.world_transforms(frame);
        let ends = self
            .joints
            .iter()
            .zip(&tf)
            .map(|(j, (r, p))| j.end_site.map(|e| Point3::from(p + r * e)))
            .collect();
        (tf.iter().map(|(_, p)| Point3::from(*p)).collect(), ends)
    }
}

/// A map point resolved against a rig.
#[derive(Clone, Copy, Debug)]
enum Resolved {
    /// a + (b − a) t.
    Along(PointRef, PointRef, f64),
    /// An offset in joint i's frame.
    Local(usize, Vector3<f64>),
}

/// Token of the hierarchy with its 1-based line.
struct Tokens<'a> {
    path: &'a Path,
    toks: Vec<(usize, &'a str)>,
    at: usize,
    /// Line of the last token (for errors at the end of the hierarchy).
    last_line: usize,
}

impl<'a> Tokens<'a> {
    fn err(
        &self,
        line: usize,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> MocapError {
        MocapError::Syntax {
            path: self.path.to_path_buf(),
            line,
            expected: expected.into(),
            found: found.into(),
        }
    }

    fn next(&mut self, expected: &str) -> Result<(usize, &'a str), MocapError> {
        match self.toks.get(self.at) {
            Some(&t) => {
                self.at += 1;
                Ok(t)
            }
            None => Err(self.err(self.last_line, expected, "the end of the hierarchy")),
        }
    }

    fn peek(&self) -> Option<&'a str> {
        self.toks.get(self.at).map(|t| t.1)
    }

    fn expect(&mut self, word: &str) -> Result<usize, MocapError> {
        let (line, t) = self.next(&format!("`{word}`"))?;
        if t.eq_ignore_ascii_case(word) {
            Ok(line)
        } else {
            Err(self.err(line, format!("`{word}`"), format!("`{t}`")))
        }
    }

    fn number(&mut self, what: &str) -> Result<f64, MocapError> {
        let (line, t) = self.next(what)?;
        parse_number(t).ok_or_else(|| self.err(line, what, format!("`{t}`")))
    }

    fn vector(&mut self, what: &str) -> Result<Vector3<f64>, MocapError> {
        Ok(Vector3::new(
            self.number(what)?,
            self.number(what)?,
            self.number(what)?,
        ))
    }
}

fn parse_number(t: &str) -> Option<f64> {
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// Parses BVH text; `path` is used in errors only.
pub fn parse(text: &str, path: &Path) -> Result<Bvh, MocapError> {
    let lines: Vec<&str> = text.lines().collect();
    let motion_line = lines
        .iter()
        .position(|l| l.trim().eq_ignore_ascii_case("MOTION"))
        .ok_or_else(|| MocapError::Syntax {
            path: path.to_path_buf(),
            line: lines.len(),
            expected: "a `MOTION` section".into(),
            found: "the end of the file".into(),
        })?;
    let toks: Vec<(usize, &str)> = lines[..motion_line]
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t)))
        .collect();
    let mut tk = Tokens {
        path,
        last_line: toks.last().map(|t| t.0).unwrap_or(1),
        toks,
        at: 0,
    };
    tk.expect("HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut channel_count = 0usize;
    while tk.peek().is_some() {
        let (line, t) = tk.next("`ROOT`")?;
        if !t.eq_ignore_ascii_case("ROOT") {
            return Err(tk.err(line, "`ROOT`", format!("`{t}`")));
        }
        parse_joint(&mut tk, None, &mut joints, &mut channel_count, 0)?;
    }
    if joints.is_empty() {
        return Err(tk.err(tk.last_line, "a `ROOT` joint", "none"));
    }

    // MOTION: `Frames: N`, `Frame Time: t`, then one line of numbers per frame.
    let syntax = |line: usize, expected: String, found: String| MocapError::Syntax {
        path: path.to_path_buf(),
        line,
        expected,
        found,
    };
    let mut rest = lines
        .iter()
        .enumerate()
        .skip(motion_line + 1)
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let eof = lines.len() + 1;
    let header_value =
        |item: Option<(usize, &str)>, key: &str| -> Result<(usize, f64), MocapError> {
            let (line, l) = item.ok_or_else(|| {
                syntax(
                    eof,
                    format!("`{key} <number>`"),
                    "the end of the file".into(),
                )
            })?;
            let value = l
                .get(..key.len())
                .filter(|k| k.eq_ignore_ascii_case(key))
                .and_then(|_| parse_number(l[key.len()..].trim()));
            value
                .map(|v| (line, v))
                .ok_or_else(|| syntax(line, format!("`{key} <number>`"), format!("`{l}`")))
        };
    let (frames_line, n_frames) = header_value(rest.next(), "Frames:")?;
    if n_frames < 0.0 || n_frames.fract() != 0.0 {
        return Err(syntax(
            frames_line,
            "a whole number of frames".into(),
            format!("{n_frames}"),
        ));
    }
    let n_frames = n_frames as usize;
    let (ft_line, frame_time) = header_value(rest.next(), "Frame Time:")?;
    if frame_time <= 0.0 {
        return Err(syntax(
            ft_line,
            "a positive frame time".into(),
            format!("{frame_time}"),
        ));
    }
    // Not `n_frames`: the header's count is checked against the lines present below, and
    // a claim of 10^12 frames must be that error, not a 10^12-element allocation.
    let mut frames = Vec::with_capacity(n_frames.min(lines.len() - motion_line));
    let mut last_line = ft_line;
    for (line, l) in rest.by_ref().take(n_frames) {
        last_line = line;
        let mut row = Vec::with_capacity(channel_count);
        for t in l.split_whitespace() {
            let v =
                parse_number(t).ok_or_else(|| syntax(line, "a number".into(), format!("`{t}`")))?;
            row.push(v);
        }
        if row.len() != channel_count {
            return Err(syntax(
                line,
                format!(
                    "{channel_count} numbers (the channels of {} joints)",
                    joints.len()
                ),
                format!("{} numbers", row.len()),
            ));
        }
        frames.push(row);
    }
    if frames.len() < n_frames {
        return Err(syntax(
            last_line + 1,
            format!("{n_frames} frame lines (`Frames: {n_frames}`, line {frames_line})"),
            format!("{} frame lines", frames.len()),
        ));
    }
    if let Some((line, _)) = rest.next() {
        return Err(syntax(
            line,
            format!("the end of the file after {n_frames} frames (`Frames: {n_frames}`)"),
            "another frame line".into(),
        ));
    }
    Ok(Bvh {
        joints,
        frame_time,
        frames,
    })
}

/// The deepest joint nesting read (the hierarchy is read recursively: a deeper file is an
/// error, not a stack overflow; real rigs nest a few dozen joints deep).
pub const MAX_JOINT_DEPTH: usize = 256;

/// Parses `name { OFFSET … CHANNELS … (JOINT … | End Site { … })* }` after ROOT / JOINT;
/// `depth` is the number of joints above this one.
fn parse_joint(
    tk: &mut Tokens,
    parent: Option<usize>,
    joints: &mut Vec<BvhJoint>,
    channel_count: &mut usize,
    depth: usize,
) -> Result<(), MocapError> {
    let (line, name) = tk.next("a joint name")?;
    if depth >= MAX_JOINT_DEPTH {
        return Err(tk.err(
            line,
            format!("at most {MAX_JOINT_DEPTH} nested joints"),
            format!("joint `{name}` at depth {}", depth + 1),
        ));
    }
    let name = name.to_string();
    tk.expect("{")?;
    tk.expect("OFFSET")?;
    let offset = tk.vector("an OFFSET number")?;
    let mut channels = Vec::new();
    if tk
        .peek()
        .is_some_and(|t| t.eq_ignore_ascii_case("CHANNELS"))
    {
        tk.next("`CHANNELS`")?;
        let (line, t) = tk.next("a channel count")?;
        let n: usize = t
            .parse()
            .map_err(|_| tk.err(line, "a channel count", format!("`{t}`")))?;
        for _ in 0..n {
            let (line, t) = tk.next("a channel name")?;
            let ch = Channel::parse(t).ok_or_else(|| {
                tk.err(
                    line,
                    "a channel name (X/Y/Z position or rotation)",
                    format!("`{t}`"),
                )
            })?;
            channels.push(ch);
        }
    }
    let index = joints.len();
    joints.push(BvhJoint {
        name,
        parent,
        offset,
        first_channel: *channel_count,
        channels,
        end_site: None,
    });
    *channel_count += joints[index].channels.len();
    loop {
        let (line, t) = tk.next("`JOINT`, `End Site` or `}`")?;
        if t == "}" {
            return Ok(());
        } else if t.eq_ignore_ascii_case("JOINT") {
            parse_joint(tk, Some(index), joints, channel_count, depth + 1)?;
        } else if t.eq_ignore_ascii_case("End") {
            tk.expect("Site")?;
            tk.expect("{")?;
            tk.expect("OFFSET")?;
            let end = tk.vector("an OFFSET number")?;
            tk.expect("}")?;
            joints[index].end_site = Some(end);
        } else {
            return Err(tk.err(line, "`JOINT`, `End Site` or `}`", format!("`{t}`")));
        }
    }
}

/// A point of the map: a source joint (or `<joint>.end`), or a point along a bone.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PointSpec {
    /// A source joint's origin, or `<joint>.end` for its End Site.
    Joint(String),
    /// The point `t` of the way from `from` to `to` (t outside 0..1 extrapolates).
    Along { from: String, to: String, t: f64 },
    /// A point fixed in a joint's frame: `offset` (file units, the joint's local axes).
    Local { joint: String, offset: [f64; 3] },
}

impl PointSpec {
    fn names(&self) -> Vec<&str> {
        match self {
            PointSpec::Joint(n) => vec![n.as_str()],
            PointSpec::Along { from, to, .. } => vec![from.as_str(), to.as_str()],
            PointSpec::Local { joint, .. } => vec![joint.as_str()],
        }
    }
}

/// The source's up axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    Y,
    Z,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandTips {
    pub left: PointSpec,
    pub right: PointSpec,
}

/// A joint-name map from a rig onto the SMPL-X body joints (see the module docs).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointMap {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub units_to_metres: f64,
    pub up: UpAxis,
    #[serde(default)]
    pub skip_frames: usize,
    #[serde(default)]
    pub notes: Vec<String>,
    pub joints: BTreeMap<String, PointSpec>,
    pub hand_tips: Option<HandTips>,
}

impl JointMap {
    /// Parses and checks a map (every SMPL-X body joint present, no others, t finite).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<JointMap, MocapError> {
        let map: JointMap = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
                .unwrap_or(1);
            MocapError::Syntax {
                path: path.to_path_buf(),
                line,
                expected: "a joint map (name, units_to_metres, up, [joints], see mocap::bvh)"
                    .into(),
                found: e.message().to_string(),
            }
        })?;
        let bad = |message: String| MocapError::JointMap {
            path: path.to_path_buf(),
            message,
        };
        let missing: Vec<&str> = BODY_JOINT_NAMES
            .iter()
            .copied()
            .filter(|n| !map.joints.contains_key(*n))
            .collect();
        if !missing.is_empty() {
            return Err(bad(format!(
                "map `{}` does not place the SMPL-X joints {}",
                map.name,
                missing.join(", ")
            )));
        }
        let unknown: Vec<&str> = map
            .joints
            .keys()
            .map(|k| k.as_str())
            .filter(|k| !BODY_JOINT_NAMES.contains(k))
            .collect();
        if !unknown.is_empty() {
            return Err(bad(format!(
                "map `{}` names {} which are not SMPL-X body joints ({})",
                map.name,
                unknown.join(", "),
                BODY_JOINT_NAMES.join(", ")
            )));
        }
        let all_specs = map
            .joints
            .values()
            .chain(map.hand_tips.iter().flat_map(|h| [&h.left, &h.right]));
        for spec in all_specs {
            let finite = match spec {
                PointSpec::Joint(_) => true,
                PointSpec::Along { t, .. } => t.is_finite(),
                PointSpec::Local { offset, .. } => offset.iter().all(|v| v.is_finite()),
            };
            if !finite {
                return Err(bad(format!(
                    "map `{}`: a non-finite number in {spec:?}",
                    map.name
                )));
            }
        }
        if !(map.units_to_metres.is_finite() && map.units_to_metres > 0.0) {
            return Err(bad(format!(
                "map `{}`: units_to_metres must be positive, found {}",
                map.name, map.units_to_metres
            )));
        }
        Ok(map)
    }

    /// Every source name the map needs.
    pub fn required_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self
            .joints
            .values()
            .chain(self.hand_tips.iter().flat_map(|h| [&h.left, &h.right]))
            .flat_map(|s| s.names())
            .collect();
        names.sort_unstable();
        names.dedup();
        names
    }

    /// The required names the rig lacks.
    pub fn missing_in(&self, bvh: &Bvh) -> Vec<String> {
        self.required_names()
            .into_iter()
            .filter(|n| bvh.point(n).is_none())
            .map(String::from)
            .collect()
    }
}

/// The built-in maps, in automatic-selection order.
pub fn builtin_maps() -> Result<Vec<JointMap>, MocapError> {
    BUILTIN_MAPS
        .iter()
        .map(|(file, text)| JointMap::from_toml_str(text, Path::new(file)))
        .collect()
}

fn read_file(path: &Path) -> Result<String, MocapError> {
    std::fs::read_to_string(path).map_err(|source| MocapError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a BVH through the first built-in map that fits its rig.
pub fn read(path: &Path) -> Result<MocapClip, MocapError> {
    let bvh = parse(&read_file(path)?, path)?;
    let maps = builtin_maps()?;
    let map = choose_map(&bvh, &maps, path)?;
    to_clip(&bvh, map, path)
}

/// The first map whose names all occur in the rig; otherwise a `JointMap` error naming,
/// for each map, the joints the rig lacks.
pub fn choose_map<'m>(
    bvh: &Bvh,
    maps: &'m [JointMap],
    path: &Path,
) -> Result<&'m JointMap, MocapError> {
    let mut report = Vec::new();
    for map in maps {
        let missing = map.missing_in(bvh);
        if missing.is_empty() {
            return Ok(map);
        }
        report.push(format!(
            "map `{}` lacks {} joint(s): {}",
            map.name,
            missing.len(),
            missing.join(", ")
        ));
    }
    let root = bvh.joints.first().map(|j| j.name.as_str()).unwrap_or("?");
    Err(MocapError::JointMap {
        path: path.to_path_buf(),
        message: format!(
            "no joint map fits this rig (root `{root}`, {} joints); {}; give a map file \
             (mocap::bvh::read_with_map)",
            bvh.joints.len(),
            report.join("; ")
        ),
    })
}

/// Reads a BVH through the built-in map called `name`.
pub fn read_with_named_map(path: &Path, name: &str) -> Result<MocapClip, MocapError> {
    let maps = builtin_maps()?;
    let map = maps.iter().find(|m| m.name == name).ok_or_else(|| {
        let names: Vec<&str> = maps.iter().map(|m| m.name.as_str()).collect();
        MocapError::JointMap {
            path: path.to_path_buf(),
            message: format!(
                "no built-in joint map `{name}` (there are: {})",
                names.join(", ")
            ),
        }
    })?;
    let bvh = parse(&read_file(path)?, path)?;
    to_clip(&bvh, map, path)
}

/// Reads a BVH through the map in the TOML file `map_path`.
pub fn read_with_map(path: &Path, map_path: &Path) -> Result<MocapClip, MocapError> {
    let map = JointMap::from_toml_str(&read_file(map_path)?, map_path)?;
    let bvh = parse(&read_file(path)?, path)?;
    to_clip(&bvh, &map, path)
}

/// `1 / frame_time`, snapped to a whole rate when the printed frame time is a rounding
/// of one (0.0333333 → 30, 0.016667 → 60).
fn frame_rate(frame_time: f64) -> (f64, bool) {
    let fps = 1.0 / frame_time;
    let whole = fps.round();
    if whole >= 1.0 && (fps - whole).abs() < 0.01 && (fps - whole).abs() > 0.0 {
        (whole, true)
    } else {
        (fps, false)
    }
}

/// Maps a parsed BVH through `map` to a clip (metres, z up).
pub fn to_clip(bvh: &Bvh, map: &JointMap, path: &Path) -> Result<MocapClip, MocapError> {
    let missing = map.missing_in(bvh);
    if !missing.is_empty() {
        return Err(MocapError::JointMap {
            path: path.to_path_buf(),
            message: format!(
                "map `{}` names joints this rig lacks: {}",
                map.name,
                missing.join(", ")
            ),
        });
    }
    // Resolved specs: the point a + (b − a) t, or an offset in a joint's frame.
    let resolve = |spec: &PointSpec| -> Result<Resolved, MocapError> {
        let get = |n: &str| {
            bvh.point(n).ok_or_else(|| MocapError::JointMap {
                path: path.to_path_buf(),
                message: format!("map `{}` names `{n}`, which this rig lacks", map.name),
            })
        };
        Ok(match spec {
            PointSpec::Joint(n) => {
                let p = get(n)?;
                Resolved::Along(p, p, 0.0)
            }
            PointSpec::Along { from, to, t } => Resolved::Along(get(from)?, get(to)?, *t),
            PointSpec::Local { joint, offset } => match get(joint)? {
                PointRef::Joint(i) => Resolved::Local(i, Vector3::from(*offset)),
                PointRef::End(i) => {
                    let e = bvh.joints[i].end_site.unwrap_or_else(Vector3::zeros);
                    Resolved::Local(i, e + Vector3::from(*offset))
                }
            },
        })
    };
    let mut specs = Vec::with_capacity(NUM_BODY_JOINTS);
    for name in BODY_JOINT_NAMES {
        let spec = map.joints.get(name).ok_or_else(|| MocapError::JointMap {
            path: path.to_path_buf(),
            message: format!("map `{}` does not place `{name}`", map.name),
        })?;
        specs.push(resolve(spec)?);
    }
    let tips = match &map.hand_tips {
        Some(h) => Some([resolve(&h.left)?, resolve(&h.right)?]),
        None => None,
    };
    let s = map.units_to_metres;
    let convert = |p: Point3<f64>| -> Point3<f64> {
        match map.up {
            // +90° about x: x → x, y → z, z → −y (a proper rotation: handedness kept).
            UpAxis::Y => Point3::new(p.x * s, -p.z * s, p.y * s),
            UpAxis::Z => p * s,
        }
    };
    let mut joints: Vec<Joints> = Vec::with_capacity(bvh.frames.len());
    let mut hand_tips = tips.map(|_| Vec::with_capacity(bvh.frames.len()));
    for f in map.skip_frames.min(bvh.frames.len())..bvh.frames.len() {
        let tf = bvh.world_transforms(f);
        let at = |r: PointRef| -> Vector3<f64> {
            match r {
                PointRef::Joint(i) => tf[i].1,
                PointRef::End(i) => {
                    tf[i].1 + tf[i].0 * bvh.joints[i].end_site.unwrap_or_else(Vector3::zeros)
                }
            }
        };
        let blend = |r: Resolved| {
            let p = match r {
                Resolved::Along(a, b, t) => {
                    let (pa, pb) = (at(a), at(b));
                    pa + (pb - pa) * t
                }
                Resolved::Local(i, o) => tf[i].1 + tf[i].0 * o,
            };
            convert(Point3::from(p))
        };
        joints.push(std::array::from_fn(|j| blend(specs[j])));
        if let (Some(tips), Some(out)) = (tips, hand_tips.as_mut()) {
            out.push([blend(tips[0]), blend(tips[1])]);
        }
    }

    let (fps, snapped) = frame_rate(bvh.frame_time);
    let mut notes = vec![format!(
        "BVH joint map `{}`{}",
        map.name,
        if map.description.is_empty() {
            String::new()
        } else {
            format!(": {}", map.description)
        }
    )];
    notes.push(format!("units × {} to metres", map.units_to_metres));
    if map.up == UpAxis::Y {
        notes.push("Y-up converted to z-up by +90° about x (x → x, y → z, z → −y)".into());
    }
    if map.skip_frames > 0 {
        notes.push(format!(
            "the first {} frame(s) skipped (map `{}`)",
            map.skip_frames, map.name
        ));
    }
    if snapped {
        notes.push(format!(
            "fps {fps} from Frame Time {} (1 / frame time = {:.4}, snapped to the whole rate)",
            bvh.frame_time,
            1.0 / bvh.frame_time
        ));
    }
    let described = BODY_JOINT_NAMES
        .iter()
        .filter_map(|n| map.joints.get(*n).map(|s| (n.to_string(), s)))
        .chain(map.hand_tips.iter().flat_map(|h| {
            [
                ("left hand tip".to_string(), &h.left),
                ("right hand tip".to_string(), &h.right),
            ]
        }));
    for (name, spec) in described {
        match spec {
            PointSpec::Joint(_) => {}
            PointSpec::Along { from, to, t } if (t - 0.5).abs() < 1e-12 => {
                notes.push(format!("{name} is the midpoint of {from} and {to}"));
            }
            PointSpec::Along { from, to, t } => {
                notes.push(format!("{name} is {t} of the way from {from} to {to}"));
            }
            PointSpec::Local { joint, offset } => {
                notes.push(format!(
                    "{name} is the point {offset:?} (file units) in {joint}'s frame"
                ));
            }
        }
    }
    notes.extend(map.notes.iter().cloned());
    Ok(MocapClip {
        name: stem(path),
        source: path.to_path_buf(),
        format: MotionFormat::Bvh,
        fps,
        joints,
        hand_tips,
        solids: Vec::new(),
        notes,
    })
}

pub(super) fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::testing::{check_clip, reference_dir, sorted_files};
    use crate::skeleton::joint;

    const TWO_JOINTS: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 0 0 0
1 2 3 90 0 0 90 0 90
";

    #[test]
    fn two_joint_rig_exact_fk() -> Result<(), MocapError> {
        let bvh = parse(TWO_JOINTS, Path::new("two.bvh"))?;
        assert_eq!(bvh.joints.len(), 2);
        assert_eq!(bvh.num_channels(), 9);
        assert_eq!(bvh.frames.len(), 2);
        assert_eq!(bvh.joints[1].parent, Some(0));
        assert_eq!(bvh.joints[1].first_channel, 6);
        let close = |a: Point3<f64>, b: [f64; 3]| (a - Point3::from(b)).norm() < 1e-9;
        // Frame 0: no rotation; position channels replace the root's offset.
        let (o, e) = bvh.world_positions(0);
        assert!(close(o[0], [1.0, 2.0, 3.0]));
        assert!(close(o[1], [1.0, -8.0, 3.0]));
        assert!(e[1].is_some_and(|p| close(p, [1.0, -13.0, 3.0])));
        // Frame 1: root Rz(90): (0,-10,0) → (10,0,0). Knee: Rz(90)·Rx(90) (intrinsic,
        // in listed order); (0,-5,0) under Rx(90) → (0,0,-5), under the world Rz(180) → (0,0,-5).
        let (o, e) = bvh.world_positions(1);
        assert!(close(o[1], [11.0, 2.0, 3.0]), "{:?}", o[1]);
        assert!(
            e[1].is_some_and(|p| close(p, [11.0, 2.0, -2.0])),
            "{:?}",
            e[1]
        );
        Ok(())
    }

    #[test]
    fn rotation_order_is_the_listed_order() -> Result<(), MocapError> {
        // Same numbers, knee channels listed X Y Z: R = Rx(90)·Rz(90); (0,-5,0) → Rz: (5,0,0)
        // → Rx: (5,0,0) → the root's Rz(90): (0,5,0).
        let text = TWO_JOINTS.replace(
            "CHANNELS 3 Zrotation Yrotation Xrotation",
            "CHANNELS 3 Xrotation Yrotation Zrotation",
        );
        let bvh = parse(&text, Path::new("two.bvh"))?;
        let (_, e) = bvh.world_positions(1);
        let p = e[1].map(|p| p - Point3::new(11.0, 7.0, 3.0));
        assert!(p.is_some_and(|d| d.norm() < 1e-9), "{:?}", e[1]);
        Ok(())
    }

    #[test]
    fn truncated_frames_give_syntax_with_the_line() {
        // 2 frames announced, 1 given: the error points at the line after the last frame.
        let text = TWO_JOINTS.replace("1 2 3 90 0 0 90 0 90\n", "");
        match parse(&text, Path::new("t.bvh")) {
            Err(MocapError::Syntax {
                line,
                expected,
                found,
                ..
            }) => {
                assert_eq!(line, 20);
                assert!(expected.contains("2 frame lines"), "{expected}");
                assert!(found.contains("1 frame lines"), "{found}");
            }
            other => panic!("expected Syntax, got {other:?}"),
        }
        // A frame line with 8 numbers for 9 channels.
        let text = TWO_JOINTS.replace("1 2 3 90 0 0 90 0 90", "1 2 3 90 0 0 0 0");
        match parse(&text, Path::new("t.bvh")) {
            Err(MocapError::Syntax {
                line,
                expected,
                found,
                ..
            }) => {
                assert_eq!(line, 20);
                assert!(expected.starts_with("9 numbers"), "{expected}");
                assert_eq!(found, "8 numbers");
            }
            other => panic!("expected Syntax, got {other:?}"),
        }
        // A hierarchy cut off inside a joint.
        let text = TWO_JOINTS.replace("    OFFSET 0 -5 0\n", "");
        match parse(&text, Path::new("t.bvh")) {
            Err(MocapError::Syntax {
                line,
                expected,
                found,
                ..
            }) => {
                // The removed line's `}` follows the End Site's `{` on line 12.
                assert_eq!(line, 12);
                assert!(expected.contains("OFFSET"), "{expected}");
                assert_eq!(found, "`}`");
            }
            other => panic!("expected Syntax, got {other:?}"),
        }
    }

    #[test]
    fn unknown_rig_gives_joint_map_naming_the_missing_joints() -> Result<(), MocapError> {
        let bvh = parse(TWO_JOINTS, Path::new("two.bvh"))?;
        let maps = builtin_maps()?;
        assert_eq!(maps.len(), 2);
        match choose_map(&bvh, &maps, Path::new("two.bvh")) {
            Err(MocapError::JointMap { message, .. }) => {
                assert!(message.contains("map `cmu_iclone` lacks"), "{message}");
                assert!(message.contains("CC_Base_L_Thigh"), "{message}");
                assert!(message.contains("map `bandai_namco` lacks"), "{message}");
                assert!(message.contains("UpperLeg_L"), "{message}");
                assert!(message.contains("root `Hips`"), "{message}");
            }
            other => panic!("expected JointMap, got {other:?}"),
        }
        Ok(())
    }

    #[test]
    fn user_map_file_and_map_errors() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let bvh_path = dir.path().join("two.bvh");
        std::fs::write(&bvh_path, TWO_JOINTS)?;
        // Every SMPL-X joint at the knee except the pelvis; spine1 between both.
        let mut map = String::from(
            "name = \"two\"\nunits_to_metres = 0.1\nup = \"z\"\n[joints]\npelvis = \"Hips\"\n",
        );
        for n in BODY_JOINT_NAMES.iter().skip(1) {
            if *n == "spine1" {
                map.push_str("spine1 = { from = \"Hips\", to = \"Knee.end\", t = 0.25 }\n");
            } else {
                map.push_str(&format!("{n} = \"Knee\"\n"));
            }
        }
        let map_path = dir.path().join("two.toml");
        std::fs::write(&map_path, &map)?;
        let clip = read_with_map(&bvh_path, &map_path)?;
        assert_eq!(clip.len(), 2);
        assert_eq!(clip.fps, 2.0);
        assert!(clip.hand_tips.is_none());
        // Hand tips as a point in the knee's frame and as its End Site. Frame 1: the knee's
        // world rotation is Rz(180)·Rx(90), so its local (1,0,0) is world (-1,0,0).
        let with_tips = format!(
            "{map}[hand_tips]\nleft = {{ joint = \"Knee\", offset = [1, 0, 0] }}\nright = \"Knee.end\"\n"
        );
        std::fs::write(&map_path, &with_tips)?;
        let clip = read_with_map(&bvh_path, &map_path)?;
        let tips = clip.hand_tips.as_ref().map(|h| h[1]);
        assert!(
            tips.is_some_and(|[l, r]| (l - Point3::new(1.0, 0.2, 0.3)).norm() < 1e-9
                && (r - Point3::new(1.1, 0.2, -0.2)).norm() < 1e-9),
            "{tips:?}"
        );
        std::fs::write(&map_path, &map)?;
        // Frame 0: Hips (1,2,3) → ×0.1; Knee.end (1,-13,3); spine1 = 1/4 of the way.
        let s1 = clip.joints[0][joint::SPINE1];
        assert!(
            (s1 - Point3::new(0.1, -0.1750, 0.3)).norm() < 1e-9,
            "{s1:?}"
        );
        assert!(
            clip.notes
                .iter()
                .any(|n| n.contains("spine1 is 0.25 of the way"))
        );
        // A map missing a SMPL-X joint.
        let short = map.replace("head = \"Knee\"\n", "");
        std::fs::write(&map_path, short)?;
        match read_with_map(&bvh_path, &map_path) {
            Err(MocapError::JointMap { message, .. }) => assert!(message.contains("head")),
            other => panic!("expected JointMap, got {other:?}"),
        }
        // A map that is not TOML: Syntax with its line.
        std::fs::write(&map_path, "name = \"x\"\nunits_to_metres = = 1\n")?;
        match read_with_map(&bvh_path, &map_path) {
            Err(MocapError::Syntax { line, .. }) => assert_eq!(line, 2),
            other => panic!("expected Syntax, got {other:?}"),
        }
        // A map naming a joint the rig lacks.
        std::fs::write(
            &map_path,
            map.replace("pelvis = \"Hips\"", "pelvis = \"Root\""),
        )?;
        match read_with_map(&bvh_path, &map_path) {
            Err(MocapError::JointMap { message, .. }) => assert!(message.contains("Root")),
            other => panic!("expected JointMap, got {other:?}"),
        }
        Ok(())
    }

    fn read_folder(folder: &str, map_name: &str, fps: f64, frames: &[(&str, usize)]) {
        let Some(dir) = reference_dir(folder) else {
            return;
        };
        let files = sorted_files(&dir, "bvh");
        assert_eq!(files.len(), frames.len(), "{files:?}");
        for (file, (stem, n)) in files.iter().zip(frames) {
            assert!(file.to_string_lossy().contains(stem), "{file:?}");
            let clip = match read(file) {
                Ok(c) => c,
                Err(e) => panic!("{e}"),
            };
            assert!(clip.notes[0].contains(map_name), "{:?}", clip.notes);
            assert_eq!(clip.len(), *n, "{file:?}");
            assert_eq!(clip.fps, fps, "{file:?}");
            assert!(clip.hand_tips.as_ref().is_some_and(|h| h.len() == *n));
            check_clip(&clip);
        }
    }

    #[test]
    fn reads_every_bandai_namco_bvh() {
        read_folder(
            "bandai_namco_1",
            "bandai_namco",
            30.0,
            &[
                ("dance-short", 1901),
                ("kick", 358),
                ("punch", 224),
                ("run", 24),
                ("walk_normal", 195),
                ("walk_tired", 247),
            ],
        );
    }

    #[test]
    fn reads_every_cmu_iclone_bvh() {
        // Frames in the files: 1376, 1169, 215, 182; frame 0 (the T-pose) is skipped.
        read_folder(
            "cmu_iclone",
            "cmu_iclone",
            60.0,
            &[
                ("001_01", 1375),
                ("001_14", 1168),
                ("003_01", 214),
                ("003_02", 181),
            ],
        );
    }

    /// Found in review for tests/fuzz.rs (its huge-number mutations cover it): `Frames: 1e12`
    /// reserved room for 10^12 frames before a line was read (an out-of-memory abort); now
    /// it is the frame-count error.
    #[test]
    fn a_huge_frame_count_is_an_error_not_an_allocation() {
        for claim in ["1e12", "999999999999"] {
            let text = TWO_JOINTS.replace("Frames: 2", &format!("Frames: {claim}"));
            match parse(&text, Path::new("huge.bvh")) {
                Err(MocapError::Syntax {
                    expected, found, ..
                }) => {
                    assert!(
                        expected.starts_with("1000000000000 frame lines")
                            || expected.starts_with("999999999999 frame lines"),
                        "{expected}"
                    );
                    assert_eq!(found, "2 frame lines");
                }
                other => panic!("expected Syntax, got {other:?}"),
            }
        }
    }

    /// Found in review for tests/fuzz.rs (as the MJCF reader's stack overflow was found by
    /// it): thousands of nested JOINTs overflow the stack of the recursive hierarchy
    /// reader; deeper than MAX_JOINT_DEPTH is now a Syntax error.
    #[test]
    fn deeply_nested_joints_are_an_error_not_a_stack_overflow() {
        let nest = |n: usize| {
            let open = "JOINT j { OFFSET 0 0 0 CHANNELS 0 ".repeat(n);
            TWO_JOINTS.replacen(
                "  JOINT Knee",
                &format!("{open}{}\n  JOINT Knee", "} ".repeat(n)),
                1,
            )
        };
        let ok = parse(&nest(MAX_JOINT_DEPTH - 2), Path::new("deep.bvh"));
        assert_eq!(ok.map(|b| b.joints.len()).ok(), Some(MAX_JOINT_DEPTH));
        match parse(&nest(5000), Path::new("deep.bvh")) {
            Err(MocapError::Syntax {
                line,
                expected,
                found,
                ..
            }) => {
                assert_eq!(line, 6);
                assert_eq!(expected, "at most 256 nested joints");
                assert_eq!(found, "joint `j` at depth 257");
            }
            other => panic!("expected Syntax, got {other:?}"),
        }
    }
}
