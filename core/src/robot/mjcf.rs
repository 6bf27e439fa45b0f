//! MJCF (MuJoCo XML) loader.
//!
//! Supported: `<compiler angle eulerseq autolimits>` (MuJoCo's default angle unit is DEGREE), body
//! orientation by `quat` (w x y z), `euler`, `axisangle`, `xyaxes`, `zaxis`; `<default>` classes
//! (nested) with `class`/`childclass` for joint and geom attributes; joints `hinge`/`slide`/`free`
//! (and `<freejoint/>`) with `limited`, `range`, `axis`, `pos`, `actuatorfrcrange`; geoms
//! `sphere`, `capsule` and `cylinder` (→ capsule) with `fromto` or `pos` + orientation + `size`;
//! `<inertial mass>`.
//!
//! Not colliders (skipped): mesh, box, plane, ellipsoid, hfield, sdf geoms and geoms with
//! `contype="0" conaffinity="0"` (visual only). With meshes ([`parse_with_meshes`]): mesh geoms
//! (`type="mesh"`, or a `mesh` attribute without a type) with their pose, role and colour, their
//! `<asset><mesh name file scale>` (defaults by `<default><mesh>`, the name defaulting to the
//! file's stem), `<compiler meshdir assetdir strippath>` and `<asset><material name rgba>`. Only the first top-level body's tree is loaded
//! (the robot); other top-level bodies and world geoms are ignored, as are unknown elements and
//! attributes. Errors: ball joints, free joints below the root, more than one joint per body,
//! joint `ref`, `<frame>`, `<include>`/`<replicate>`/`<attach>`, and malformed numbers (naming the
//! element and attribute).

use std::collections::HashMap;

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};
use roxmltree::Node;

use super::meshes::{MeshGeomRef, MeshRole};
use super::{Body, Collider, Joint, JointKind, RobotError, RobotModel};

type Attrs = HashMap<String, String>;

#[derive(Clone, Default)]
struct Class {
    joint: Attrs,
    geom: Attrs,
    mesh: Attrs,
}

/// An `<asset><mesh>`: its file (as written, before meshdir) and scale.
struct MeshAsset {
    file: Option<String>,
    scale: Vector3<f64>,
}

struct Ctx<'s> {
    source: &'s str,
    degree: bool,
    eulerseq: [u8; 3],
    autolimits: bool,
    classes: HashMap<String, Class>,
    /// Collect mesh geoms (and read `<asset>`), for [`parse_with_meshes`].
    meshes: bool,
    meshdir: Option<String>,
    assetdir: Option<String>,
    strippath: bool,
    mesh_assets: HashMap<String, MeshAsset>,
    materials: HashMap<String, [f32; 4]>,
}

/// An element's attributes merged over its default class, with a label for errors.
struct Elem<'c> {
    label: String,
    attrs: Attrs,
    ctx: &'c Ctx<'c>,
}

fn label(node: Node) -> String {
    match node.attribute("name") {
        Some(n) => format!("{} name=\"{n}\"", node.tag_name().name()),
        None => node.tag_name().name().to_owned(),
    }
}

fn own_attrs(node: Node) -> Attrs {
    node.attributes()
        .map(|a| (a.name().to_owned(), a.value().to_owned()))
        .collect()
}

impl<'c> Elem<'c> {
    fn new(node: Node, defaults: Option<&Attrs>, ctx: &'c Ctx<'c>) -> Self {
        let mut attrs = defaults.cloned().unwrap_or_default();
        attrs.extend(own_attrs(node));
        Elem {
            label: label(node),
            attrs,
            ctx,
        }
    }

    fn get(&self, attr: &str) -> Option<&str> {
        self.attrs.get(attr).map(String::as_str)
    }

    fn bad(&self, attr: &str, expected: &str, found: &str) -> RobotError {
        RobotError::BadAttribute {
            file: self.ctx.source.to_owned(),
            element: self.label.clone(),
            attribute: attr.to_owned(),
            expected: expected.to_owned(),
            found: found.to_owned(),
        }
    }

    /// Exactly `N` numbers, if the attribute is present.
    fn vec<const N: usize>(&self, attr: &str) -> Result<Option<[f64; N]>, RobotError> {
        let Some(text) = self.get(attr) else {
            return Ok(None);
        };
        super::parse_numbers(text)
            .map(Some)
            .ok_or_else(|| self.bad(attr, &super::numbers_expected(N), text))
    }

    /// 1 to `N` numbers (MuJoCo `size`), padded with 0.
    fn upto<const N: usize>(&self, attr: &str) -> Result<Option<([f64; N], usize)>, RobotError> {
        let Some(text) = self.get(attr) else {
            return Ok(None);
        };
        super::parse_upto(text)
            .map(Some)
            .ok_or_else(|| self.bad(attr, &format!("1 to {N} numbers"), text))
    }

    fn v3(&self, attr: &str) -> Result<Option<Vector3<f64>>, RobotError> {
        Ok(self.vec::<3>(attr)?.map(Vector3::from))
    }

    fn int(&self, attr: &str, default: i64) -> Result<i64, RobotError> {
        match self.get(attr) {
            None => Ok(default),
            Some(t) => t
                .trim()
                .parse()
                .map_err(|_| self.bad(attr, "an integer", t)),
        }
    }

    fn angle(&self, v: f64) -> f64 {
        if self.ctx.degree { v.to_radians() } else { v }
    }

    /// Orientation from quat / axisangle / euler / xyaxes / zaxis (identity if none).
    fn orientation(&self) -> Result<UnitQuaternion<f64>, RobotError> {
        if let Some([w, x, y, z]) = self.vec::<4>("quat")? {
            let q = nalgebra::Quaternion::new(w, x, y, z);
            if q.norm() < 1e-12 {
                return Err(self.bad(
                    "quat",
                    "a non-zero quaternion",
                    self.get("quat").unwrap_or(""),
                ));
            }
            return Ok(UnitQuaternion::from_quaternion(q));
        }
        if let Some([x, y, z, a]) = self.vec::<4>("axisangle")? {
            let axis = Vector3::new(x, y, z);
            if axis.norm() < 1e-12 {
                return Err(self.bad(
                    "axisangle",
                    "a non-zero axis",
                    self.get("axisangle").unwrap_or(""),
                ));
            }
            return Ok(UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(axis),
                self.angle(a),
            ));
        }
        if let Some(e) = self.vec::<3>("euler")? {
            let mut q = UnitQuaternion::identity();
            for (k, &c) in self.ctx.eulerseq.iter().enumerate() {
                let axis = match c.to_ascii_lowercase() {
                    b'x' => Vector3::x_axis(),
                    b'y' => Vector3::y_axis(),
                    _ => Vector3::z_axis(),
                };
                let r = UnitQuaternion::from_axis_angle(&axis, self.angle(e[k]));
                // lower case: rotating (intrinsic) axes; upper case: fixed (extrinsic) axes
                q = if c.is_ascii_lowercase() { q * r } else { r * q };
            }
            return Ok(q);
        }
        if let Some(v) = self.vec::<6>("xyaxes")? {
            let text = self.get("xyaxes").unwrap_or("");
            let x = Vector3::new(v[0], v[1], v[2]);
            let y = Vector3::new(v[3], v[4], v[5]);
            let xn = x.norm();
            if xn < 1e-12 {
                return Err(self.bad("xyaxes", "a non-zero x axis", text));
            }
            let x = x / xn;
            let y = y - x * x.dot(&y);
            let yn = y.norm();
            if yn < 1e-12 {
                return Err(self.bad("xyaxes", "a y axis not parallel to x", text));
            }
            let y = y / yn;
            let z = x.cross(&y);
            let m = Matrix3::from_columns(&[x, y, z]);
            return Ok(UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(m),
            ));
        }
        if let Some(z) = self.v3("zaxis")? {
            if z.norm() < 1e-12 {
                return Err(self.bad(
                    "zaxis",
                    "a non-zero vector",
                    self.get("zaxis").unwrap_or(""),
                ));
            }
            return Ok(zaxis_quat(&z));
        }
        Ok(UnitQuaternion::identity())
    }
}

/// The minimal rotation taking +z to `z` (MuJoCo `zaxis`).
pub(crate) fn zaxis_quat(z: &Vector3<f64>) -> UnitQuaternion<f64> {
    let from = Vector3::z();
    UnitQuaternion::rotation_between(&from, z).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    })
}

fn xml_error(source: &str, e: roxmltree::Error) -> RobotError {
    RobotError::Xml {
        file: source.to_owned(),
        message: e.to_string(),
    }
}

fn unsupported(source: &str, node: Node, what: &str) -> RobotError {
    RobotError::Unsupported {
        file: source.to_owned(),
        element: label(node),
        what: what.to_owned(),
    }
}

fn parse_compiler(node: Node, ctx: &mut Ctx) -> Result<(), RobotError> {
    let e = Elem {
        label: label(node),
        attrs: own_attrs(node),
        ctx,
    };
    let mut degree = ctx.degree;
    let mut seq = ctx.eulerseq;
    let mut autolimits = ctx.autolimits;
    if let Some(a) = e.get("angle") {
        degree = match a {
            "degree" => true,
            "radian" => false,
            _ => return Err(e.bad("angle", "\"degree\" or \"radian\"", a)),
        };
    }
    if let Some(s) = e.get("eulerseq") {
        let b = s.as_bytes();
        if b.len() != 3 || !b.iter().all(|c| b"xyzXYZ".contains(c)) {
            return Err(e.bad("eulerseq", "3 of the letters xyzXYZ", s));
        }
        seq = [b[0], b[1], b[2]];
    }
    if let Some(s) = e.get("autolimits") {
        autolimits = bool_attr(&e, "autolimits", s)?;
    }
    let strippath = match e.get("strippath") {
        Some(s) => Some(bool_attr(&e, "strippath", s)?),
        None => None,
    };
    let meshdir = e.get("meshdir").map(str::to_owned);
    let assetdir = e.get("assetdir").map(str::to_owned);
    if let Some(s) = strippath {
        ctx.strippath = s;
    }
    if meshdir.is_some() {
        ctx.meshdir = meshdir;
    }
    if assetdir.is_some() {
        ctx.assetdir = assetdir;
    }
    ctx.degree = degree;
    ctx.eulerseq = seq;
    ctx.autolimits = autolimits;
    Ok(())
}

fn bool_attr(e: &Elem, attr: &str, s: &str) -> Result<bool, RobotError> {
    match s {
        "true" => Ok(true),
        "false" => Ok(false),
        _ => Err(e.bad(attr, "\"true\" or \"false\"", s)),
    }
}

fn parse_default(node: Node, parent: &Class, top: bool, ctx: &mut Ctx) -> Result<(), RobotError> {
    let name = match node.attribute("class") {
        Some(c) => c.to_owned(),
        None if top => "main".to_owned(),
        None => {
            return Err(RobotError::MissingAttribute {
                file: ctx.source.to_owned(),
                element: "default".to_owned(),
                attribute: "class".to_owned(),
            });
        }
    };
    // A second top-level <default> adds to "main" (MuJoCo reads them all into it).
    let mut class = match ctx.classes.get(&name) {
        Some(main) if top => main.clone(),
        _ => parent.clone(),
    };
    for child in node.children().filter(Node::is_element) {
        match child.tag_name().name() {
            "joint" => class.joint.extend(own_attrs(child)),
            "geom" => class.geom.extend(own_attrs(child)),
            "mesh" => class.mesh.extend(own_attrs(child)),
            _ => {}
        }
    }
    ctx.classes.insert(name, class.clone());
    for child in node.children().filter(|n| n.has_tag_name("default")) {
        parse_default(child, &class, false, ctx)?;
    }
    Ok(())
}

struct Builder {
    bodies: Vec<Body>,
    joints: Vec<Joint>,
    floating: bool,
    meshes: Vec<MeshGeomRef>,
}

fn class_for<'a>(
    node: Node,
    childclass: &str,
    ctx: &'a Ctx,
) -> Result<Option<&'a Class>, RobotError> {
    let name = node.attribute("class").unwrap_or(childclass);
    match ctx.classes.get(name) {
        Some(c) => Ok(Some(c)),
        None if name == "main" => Ok(None),
        None => Err(RobotError::Structure {
            file: ctx.source.to_owned(),
            message: format!("<{}>: unknown default class \"{name}\"", label(node)),
        }),
    }
}

fn parse_body(
    node: Node,
    parent: Option<usize>,
    childclass: &str,
    ctx: &Ctx,
    out: &mut Builder,
) -> Result<(), RobotError> {
    let source = ctx.source;
    let index = out.bodies.len();
    let childclass = node.attribute("childclass").unwrap_or(childclass);
    if childclass != "main" && !ctx.classes.contains_key(childclass) {
        return Err(RobotError::Structure {
            file: source.to_owned(),
            message: format!("<{}>: unknown default class \"{childclass}\"", label(node)),
        });
    }
    let e = Elem::new(node, None, ctx);
    let pos = e.v3("pos")?.unwrap_or_else(Vector3::zeros);
    let quat = e.orientation()?;
    let name = node
        .attribute("name")
        .map(str::to_owned)
        .unwrap_or_else(|| format!("body_{index}"));
    out.bodies.push(Body {
        name,
        parent,
        pos,
        quat,
        joint: None,
        colliders: Vec::new(),
        mass: 0.0,
    });
    let mut children = Vec::new();
    for child in node.children().filter(Node::is_element) {
        match child.tag_name().name() {
            "body" => children.push(child),
            "inertial" => {
                let ie = Elem::new(child, None, ctx);
                let mass = ie.vec::<1>("mass")?.map(|[m]| m).unwrap_or(0.0);
                if mass < 0.0 {
                    return Err(ie.bad(
                        "mass",
                        "a non-negative number",
                        ie.get("mass").unwrap_or(""),
                    ));
                }
                out.bodies[index].mass = mass;
            }
            "freejoint" => set_free(child, parent, ctx, out)?,
            "joint" => {
                let class = class_for(child, childclass, ctx)?;
                let je = Elem::new(child, class.map(|c| &c.joint), ctx);
                parse_joint(child, &je, index, parent, ctx, out)?;
            }
            "geom" => {
                let class = class_for(child, childclass, ctx)?;
                let ge = Elem::new(child, class.map(|c| &c.geom), ctx);
                if let Some(c) = parse_geom(&ge)? {
                    out.bodies[index].colliders.push(c);
                }
                if ctx.meshes
                    && let Some(m) = mesh_geom(&ge, index, &out.bodies[index].name)?
                {
                    out.meshes.push(m);
                }
            }
            "frame" => return Err(unsupported(source, child, "<frame>")),
            "include" | "replicate" | "attach" => {
                return Err(unsupported(source, child, "this element"));
            }
            _ => {}
        }
    }
    for child in children {
        parse_body(child, Some(index), childclass, ctx, out)?;
    }
    Ok(())
}

fn set_free(
    node: Node,
    parent: Option<usize>,
    ctx: &Ctx,
    out: &mut Builder,
) -> Result<(), RobotError> {
    if parent.is_some() {
        return Err(unsupported(
            ctx.source,
            node,
            "a free joint below the root body",
        ));
    }
    if out.floating || out.bodies[0].joint.is_some() {
        return Err(unsupported(
            ctx.source,
            node,
            "more than one joint in a body",
        ));
    }
    out.floating = true;
    Ok(())
}

fn parse_joint(
    node: Node,
    e: &Elem,
    body: usize,
    parent: Option<usize>,
    ctx: &Ctx,
    out: &mut Builder,
) -> Result<(), RobotError> {
    let kind = match e.get("type").unwrap_or("hinge") {
        "hinge" => JointKind::Hinge,
        "slide" => JointKind::Slide,
        "free" => return set_free(node, parent, ctx, out),
        "ball" => return Err(unsupported(ctx.source, node, "ball joints")),
        other => return Err(e.bad("type", "hinge, slide, free or ball", other)),
    };
    if out.bodies[body].joint.is_some() || (body == 0 && out.floating) {
        return Err(unsupported(
            ctx.source,
            node,
            "more than one joint in a body",
        ));
    }
    if let Some([r]) = e.vec::<1>("ref")?
        && r != 0.0
    {
        return Err(unsupported(ctx.source, node, "a non-zero joint `ref`"));
    }
    let axis = e.v3("axis")?.unwrap_or_else(Vector3::z);
    let n = axis.norm();
    if n < 1e-12 {
        return Err(e.bad("axis", "a non-zero vector", e.get("axis").unwrap_or("")));
    }
    let anchor = e.v3("pos")?.unwrap_or_else(Vector3::zeros);
    let range = e.vec::<2>("range")?;
    let limited = match e.get("limited").unwrap_or("auto") {
        "true" => true,
        "false" => false,
        "auto" => ctx.autolimits && range.is_some(),
        other => return Err(e.bad("limited", "\"true\", \"false\" or \"auto\"", other)),
    };
    let range = match (limited, range) {
        (true, Some([lo, hi])) => {
            let (lo, hi) = match kind {
                JointKind::Hinge => (e.angle(lo), e.angle(hi)),
                JointKind::Slide => (lo, hi),
            };
            if lo > hi {
                return Err(e.bad("range", "lower <= upper", e.get("range").unwrap_or("")));
            }
            (lo, hi)
        }
        (true, None) => {
            return Err(RobotError::MissingAttribute {
                file: ctx.source.to_owned(),
                element: e.label.clone(),
                attribute: "range".to_owned(),
            });
        }
        (false, _) => (f64::NEG_INFINITY, f64::INFINITY),
    };
    let frc = e.vec::<2>("actuatorfrcrange")?;
    let frc_limited = match e.get("actuatorfrclimited").unwrap_or("auto") {
        "true" => true,
        "false" => false,
        _ => ctx.autolimits && frc.is_some(),
    };
    let effort_limit = match (frc_limited, frc) {
        (true, Some([lo, hi])) => lo.abs().max(hi.abs()),
        _ => f64::INFINITY,
    };
    let j = out.joints.len();
    out.joints.push(Joint {
        name: node
            .attribute("name")
            .map(str::to_owned)
            .unwrap_or_else(|| format!("joint_{j}")),
        body,
        kind,
        axis: axis / n,
        anchor,
        range,
        velocity_limit: f64::INFINITY,
        effort_limit,
    });
    out.bodies[body].joint = Some(j);
    Ok(())
}

fn parse_geom(e: &Elem) -> Result<Option<Collider>, RobotError> {
    let default_type = if e.get("mesh").is_some() {
        "mesh"
    } else {
        "sphere"
    };
    let ty = e.get("type").unwrap_or(default_type);
    if !matches!(ty, "sphere" | "capsule" | "cylinder") {
        return Ok(None);
    }
    let contype = e.int("contype", 1)?;
    let conaffinity = e.int("conaffinity", 1)?;
    if contype == 0 && conaffinity == 0 {
        return Ok(None);
    }
    let size = e.upto::<3>("size")?;
    let radius = size.map(|(s, _)| s[0]);
    let missing = || RobotError::MissingAttribute {
        file: e.ctx.source.to_owned(),
        element: e.label.clone(),
        attribute: "size".to_owned(),
    };
    if ty == "sphere" {
        let radius = radius.ok_or_else(missing)?;
        let center = e.v3("pos")?.unwrap_or_else(Vector3::zeros);
        return Ok(Some(Collider::Sphere { center, radius }));
    }
    if let Some(ft) = e.vec::<6>("fromto")? {
        let radius = radius.ok_or_else(missing)?;
        return Ok(Some(Collider::Capsule {
            a: Vector3::new(ft[0], ft[1], ft[2]),
            b: Vector3::new(ft[3], ft[4], ft[5]),
            radius,
        }));
    }
    let (s, n) = size.ok_or_else(missing)?;
    if n < 2 {
        return Err(e.bad(
            "size",
            "2 numbers (radius, half-length) without fromto",
            e.get("size").unwrap_or(""),
        ));
    }
    let pos = e.v3("pos")?.unwrap_or_else(Vector3::zeros);
    let axis = e.orientation()? * Vector3::new(0.0, 0.0, s[1]);
    Ok(Some(Collider::Capsule {
        a: pos - axis,
        b: pos + axis,
        radius: s[0],
    }))
}

/// MuJoCo's default geom colour (a material's colour shows unless the geom sets another).
const DEFAULT_GEOM_RGBA: [f32; 4] = [0.5, 0.5, 0.5, 1.0];

/// A mesh geom of body `body` (None for other geoms): its pose in the body frame, role,
/// colour and the mesh asset's file and scale. Visual when `contype="0" conaffinity="0"`, or
/// when neither is given and `group` is 1 or 2 (MuJoCo's convention for visual groups);
/// collision otherwise. A mesh name not in `<asset>` is an error.
fn mesh_geom(e: &Elem, body: usize, body_name: &str) -> Result<Option<MeshGeomRef>, RobotError> {
    let Some(mesh) = e.get("mesh") else {
        return Ok(None);
    };
    if e.get("type").unwrap_or("mesh") != "mesh" {
        return Ok(None);
    }
    let ctx = e.ctx;
    let asset = ctx.mesh_assets.get(mesh).ok_or_else(|| {
        let mut names: Vec<&str> = ctx.mesh_assets.keys().map(String::as_str).collect();
        names.sort_unstable();
        RobotError::Structure {
            file: ctx.source.to_owned(),
            message: format!(
                "<{}> in body \"{body_name}\": mesh \"{mesh}\" is not an <asset><mesh> (assets: {})",
                e.label,
                if names.is_empty() { "none".to_owned() } else { names.join(", ") }
            ),
        }
    })?;
    let contype = e.get("contype").map(|_| e.int("contype", 1)).transpose()?;
    let conaffinity = e
        .get("conaffinity")
        .map(|_| e.int("conaffinity", 1))
        .transpose()?;
    let group = e.int("group", 0)?;
    let role = match (contype, conaffinity) {
        (Some(0), Some(0)) => MeshRole::Visual,
        (None, None) if matches!(group, 1 | 2) => MeshRole::Visual,
        _ => MeshRole::Collision,
    };
    let rgba = e.vec::<4>("rgba")?.map(|c| c.map(|x| x as f32));
    let material = e
        .get("material")
        .and_then(|m| ctx.materials.get(m))
        .copied();
    let rgba = match (rgba, material) {
        (Some(c), _) if c != DEFAULT_GEOM_RGBA => Some(c),
        (_, Some(m)) => Some(m),
        (c, None) => c,
    };
    let pos = e.v3("pos")?.unwrap_or_else(Vector3::zeros);
    let pose = nalgebra::Isometry3::from_parts(pos.into(), e.orientation()?);
    let label = format!("<{}> in body \"{body_name}\" (mesh \"{mesh}\")", e.label);
    let file = asset.file.as_deref().map(|f| {
        let f = if ctx.strippath {
            f.rsplit(['/', '\\']).next().unwrap_or(f)
        } else {
            f
        };
        let dir = ctx.meshdir.as_deref().or(ctx.assetdir.as_deref());
        match dir {
            Some(d) if !std::path::Path::new(f).is_absolute() => std::path::Path::new(d)
                .join(f)
                .to_string_lossy()
                .into_owned(),
            _ => f.to_owned(),
        }
    });
    Ok(Some(MeshGeomRef {
        body,
        role,
        pose,
        file,
        scale: asset.scale,
        rgba,
        label,
    }))
}

/// `<asset>`'s meshes and materials (for [`parse_with_meshes`]).
fn parse_asset(node: Node, ctx: &mut Ctx) -> Result<(), RobotError> {
    for child in node.children().filter(Node::is_element) {
        match child.tag_name().name() {
            "mesh" => {
                let class_name = child.attribute("class").unwrap_or("main");
                let defaults = match ctx.classes.get(class_name) {
                    Some(c) => Some(c.mesh.clone()),
                    None if class_name == "main" => None,
                    None => {
                        return Err(RobotError::Structure {
                            file: ctx.source.to_owned(),
                            message: format!(
                                "<{}>: unknown default class \"{class_name}\"",
                                label(child)
                            ),
                        });
                    }
                };
                let e = Elem::new(child, defaults.as_ref(), ctx);
                let file = e.get("file").map(str::to_owned);
                let scale = e.v3("scale")?.unwrap_or_else(|| Vector3::repeat(1.0));
                // MuJoCo: the name defaults to the file name without its extension.
                let name = match (e.get("name"), &file) {
                    (Some(n), _) => n.to_owned(),
                    (None, Some(f)) => std::path::Path::new(f)
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_else(|| f.clone()),
                    (None, None) => continue,
                };
                ctx.mesh_assets.insert(name, MeshAsset { file, scale });
            }
            "material" => {
                let e = Elem::new(child, None, ctx);
                let rgba = e.vec::<4>("rgba")?.unwrap_or([1.0; 4]).map(|x| x as f32);
                if let Some(name) = child.attribute("name") {
                    ctx.materials.insert(name.to_owned(), rgba);
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// The deepest nesting of `<body>` (or `<default>`) elements read: the readers descend
/// recursively, so a deeper file is an error rather than a stack overflow (real robots
/// nest a few dozen bodies deep).
pub(crate) const MAX_NESTING: usize = 256;

/// Fails when `tag` elements nest more than [`MAX_NESTING`] deep at `node` (counted
/// without recursion: parent-child chains of `tag` only, as the recursive readers walk).
fn check_nesting(node: Node, tag: &str, source: &str) -> Result<(), RobotError> {
    let mut deepest = 0;
    let mut stack = vec![(node, 1usize)];
    while let Some((n, depth)) = stack.pop() {
        deepest = deepest.max(depth);
        stack.extend(
            n.children()
                .filter(|c| c.has_tag_name(tag))
                .map(|c| (c, depth + 1)),
        );
    }
    if deepest > MAX_NESTING {
        return Err(RobotError::Structure {
            file: source.to_owned(),
            message: format!(
                "<{tag}> elements nest {deepest} deep at <{}>, expected at most {MAX_NESTING}",
                label(node)
            ),
        });
    }
    Ok(())
}

pub(super) fn parse(text: &str, source: &str) -> Result<RobotModel, RobotError> {
    parse_impl(text, source, false).map(|(model, _)| model)
}

/// [`parse`] with the model's mesh geoms (their files relative to meshdir/assetdir, not yet
/// to the model file's folder).
pub(super) fn parse_with_meshes(
    text: &str,
    source: &str,
) -> Result<(RobotModel, Vec<MeshGeomRef>), RobotError> {
    parse_impl(text, source, true)
}

fn parse_impl(
    text: &str,
    source: &str,
    meshes: bool,
) -> Result<(RobotModel, Vec<MeshGeomRef>), RobotError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| xml_error(source, e))?;
    let root = doc.root_element();
    if !root.has_tag_name("mujoco") {
        return Err(RobotError::Structure {
            file: source.to_owned(),
            message: format!(
                "root element is <{}>, expected <mujoco>",
                root.tag_name().name()
            ),
        });
    }
    let mut ctx = Ctx {
        source,
        degree: true,
        eulerseq: *b"xyz",
        autolimits: true,
        classes: HashMap::new(),
        meshes,
        meshdir: None,
        assetdir: None,
        strippath: false,
        mesh_assets: HashMap::new(),
        materials: HashMap::new(),
    };
    for child in root.children().filter(Node::is_element) {
        match child.tag_name().name() {
            "compiler" => parse_compiler(child, &mut ctx)?,
            "default" => {
                check_nesting(child, "default", source)?;
                parse_default(child, &Class::default(), true, &mut ctx)?;
            }
            "include" => return Err(unsupported(source, child, "<include>")),
            _ => {}
        }
    }
    if meshes {
        for asset in root.children().filter(|n| n.has_tag_name("asset")) {
            parse_asset(asset, &mut ctx)?;
        }
    }
    let mut top = None;
    for wb in root.children().filter(|n| n.has_tag_name("worldbody")) {
        for child in wb.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "body" if top.is_none() => top = Some(child),
                "frame" => return Err(unsupported(source, child, "<frame>")),
                "include" | "replicate" | "attach" => {
                    return Err(unsupported(source, child, "this element"));
                }
                _ => {}
            }
        }
    }
    let top = top.ok_or_else(|| RobotError::Structure {
        file: source.to_owned(),
        message: "no <body> in <worldbody>".to_owned(),
    })?;
    let mut out = Builder {
        bodies: Vec::new(),
        joints: Vec::new(),
        floating: false,
        meshes: Vec::new(),
    };
    check_nesting(top, "body", source)?;
    parse_body(top, None, "main", &ctx, &mut out)?;
    let model = RobotModel {
        name: root.attribute("model").unwrap_or("robot").to_owned(),
        bodies: out.bodies,
        joints: out.joints,
        floating: out.floating,
    };
    Ok((model, out.meshes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nested(tag: &str, depth: usize) -> String {
        let (open, close) = (format!("<{tag}>"), format!("</{tag}>"));
        let inner = format!("{}{}", open.repeat(depth), close.repeat(depth));
        match tag {
            "body" => format!("<mujoco><worldbody>{inner}</worldbody></mujoco>"),
            _ => format!("<mujoco>{inner}<worldbody><body/></worldbody></mujoco>"),
        }
    }

    /// Found by tests/fuzz.rs: 2995 nested <body> elements overflowed the stack of the
    /// recursive descent; deep nesting is now a specific error.
    #[test]
    fn deeply_nested_bodies_are_an_error_not_a_stack_overflow() {
        let ok = parse(&nested("body", MAX_NESTING), "deep.xml");
        assert_eq!(ok.map(|m| m.bodies.len()).ok(), Some(MAX_NESTING));
        for tag in ["body", "default"] {
            let e = parse(&nested(tag, 5000), "deep.xml")
                .map(|_| ())
                .unwrap_err();
            let m = e.to_string();
            assert!(
                m.starts_with("deep.xml: ")
                    && m.contains(&format!("<{tag}> elements nest 5000 deep"))
                    && m.contains("expected at most 256"),
                "{m}"
            );
        }
    }
}
