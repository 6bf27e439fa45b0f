//! URDF loader.
//!
//! Every `<link>` becomes a [`Body`] (fixed-joint links too, with `joint: None`), in depth-first
//! order from the root link following the joints' document order. The joint frame is the child
//! frame: child `pos`/`quat` = joint `<origin xyz rpy>` (rpy fixed-axis roll-pitch-yaw,
//! R = Rz(y)·Ry(p)·Rx(r)), anchor = 0. Joint types revolute, continuous, prismatic and fixed;
//! floating/planar are errors. A root link named `world` is dropped (fixed base, its single child
//! is the root); any other root link gives a floating base. Colliders: `<collision>` spheres,
//! cylinders and capsules (→ capsule along the local z of the collision origin, half-length =
//! length/2); mesh and box are skipped. Masses from `<inertial><mass value>`. With meshes
//! ([`parse_with_meshes`]): `<visual>` and `<collision>` `<geometry><mesh filename scale>` with
//! their `<origin>`, visuals' colour from `<material><color rgba>` (inline or a top-level
//! `<material name>`).

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use roxmltree::Node;

use super::meshes::{MeshGeomRef, MeshRole};
use super::{Body, Collider, Joint, JointKind, RobotError, RobotModel};

struct P<'s> {
    source: &'s str,
}

fn label(node: Node) -> String {
    match node.attribute("name") {
        Some(n) => format!("{} name=\"{n}\"", node.tag_name().name()),
        None => node.tag_name().name().to_owned(),
    }
}

impl P<'_> {
    fn bad(&self, node: Node, attr: &str, expected: &str, found: &str) -> RobotError {
        RobotError::BadAttribute {
            file: self.source.to_owned(),
            element: label(node),
            attribute: attr.to_owned(),
            expected: expected.to_owned(),
            found: found.to_owned(),
        }
    }

    fn missing(&self, node: Node, attr: &str) -> RobotError {
        RobotError::MissingAttribute {
            file: self.source.to_owned(),
            element: label(node),
            attribute: attr.to_owned(),
        }
    }

    fn nums<const N: usize>(&self, node: Node, attr: &str) -> Result<Option<[f64; N]>, RobotError> {
        let Some(text) = node.attribute(attr) else {
            return Ok(None);
        };
        super::parse_numbers(text)
            .map(Some)
            .ok_or_else(|| self.bad(node, attr, &super::numbers_expected(N), text))
    }

    fn num(&self, node: Node, attr: &str) -> Result<Option<f64>, RobotError> {
        Ok(self.nums::<1>(node, attr)?.map(|[v]| v))
    }

    fn required(&self, node: Node, attr: &str) -> Result<f64, RobotError> {
        self.num(node, attr)?
            .ok_or_else(|| self.missing(node, attr))
    }

    /// `<origin xyz rpy>` child of `node` (identity if absent).
    fn origin(&self, node: Node) -> Result<Isometry3<f64>, RobotError> {
        let Some(o) = node.children().find(|n| n.has_tag_name("origin")) else {
            return Ok(Isometry3::identity());
        };
        let xyz = self.nums::<3>(o, "xyz")?.unwrap_or([0.0; 3]);
        let [r, p, y] = self.nums::<3>(o, "rpy")?.unwrap_or([0.0; 3]);
        Ok(Isometry3::from_parts(
            Translation3::new(xyz[0], xyz[1], xyz[2]),
            rpy_quat(r, p, y),
        ))
    }

    fn collider(&self, coll: Node) -> Result<Option<Collider>, RobotError> {
        let origin = self.origin(coll)?;
        let Some(geom) = coll
            .children()
            .find(|n| n.has_tag_name("geometry"))
            .and_then(|g| g.children().find(Node::is_element))
        else {
            return Ok(None);
        };
        match geom.tag_name().name() {
            "sphere" => Ok(Some(Collider::Sphere {
                center: origin.translation.vector,
                radius: self.required(geom, "radius")?,
            })),
            "cylinder" | "capsule" => {
                let radius = self.required(geom, "radius")?;
                let half = self.required(geom, "length")? / 2.0;
                let a = origin.transform_point(&[0.0, 0.0, -half].into()).coords;
                let b = origin.transform_point(&[0.0, 0.0, half].into()).coords;
                Ok(Some(Collider::Capsule { a, b, radius }))
            }
            _ => Ok(None),
        }
    }
}

impl P<'_> {
    /// The mesh of a `<visual>` or `<collision>` element (None for other geometry).
    fn mesh(
        &self,
        elem: Node,
        role: MeshRole,
        body: usize,
        link: &str,
        materials: &HashMap<String, [f32; 4]>,
    ) -> Result<Option<MeshGeomRef>, RobotError> {
        let Some(mesh) = elem
            .children()
            .find(|n| n.has_tag_name("geometry"))
            .and_then(|g| g.children().find(|n| n.has_tag_name("mesh")))
        else {
            return Ok(None);
        };
        let file = mesh
            .attribute("filename")
            .ok_or_else(|| self.missing(mesh, "filename"))?;
        let scale = match mesh.attribute("scale") {
            None => Vector3::repeat(1.0),
            Some(text) => match super::parse_upto::<3>(text) {
                Some(([s, _, _], 1)) => Vector3::repeat(s),
                Some((v, 3)) => Vector3::from(v),
                _ => return Err(self.bad(mesh, "scale", "1 or 3 numbers", text)),
            },
        };
        let rgba = match elem.children().find(|n| n.has_tag_name("material")) {
            Some(m) => match m.children().find(|n| n.has_tag_name("color")) {
                Some(c) => self.nums::<4>(c, "rgba")?.map(|v| v.map(|x| x as f32)),
                None => m.attribute("name").and_then(|n| materials.get(n)).copied(),
            },
            None => None,
        };
        let tag = elem.tag_name().name();
        let label = match elem.attribute("name") {
            Some(n) => format!("<{tag} name=\"{n}\"> of link \"{link}\""),
            None => format!("<{tag}> of link \"{link}\""),
        };
        Ok(Some(MeshGeomRef {
            body,
            role,
            pose: self.origin(elem)?,
            file: Some(file.to_owned()),
            scale,
            rgba,
            label,
        }))
    }
}

/// URDF rpy: fixed-axis roll (x), pitch (y), yaw (z): R = Rz(y)·Ry(p)·Rx(r).
pub fn rpy_quat(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
}

struct UJoint<'a, 'i> {
    node: Node<'a, 'i>,
    parent: String,
    child: String,
}

pub(super) fn parse(text: &str, source: &str) -> Result<RobotModel, RobotError> {
    parse_impl(text, source, false).map(|(model, _)| model)
}

/// [`parse`] with the links' visual and collision meshes (file names as written).
pub(super) fn parse_with_meshes(
    text: &str,
    source: &str,
) -> Result<(RobotModel, Vec<MeshGeomRef>), RobotError> {
    parse_impl(text, source, true)
}

fn parse_impl(
    text: &str,
    source: &str,
    want_meshes: bool,
) -> Result<(RobotModel, Vec<MeshGeomRef>), RobotError> {
    let p = P { source };
    let doc = roxmltree::Document::parse(text).map_err(|e| RobotError::Xml {
        file: source.to_owned(),
        message: e.to_string(),
    })?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(RobotError::Structure {
            file: source.to_owned(),
            message: format!(
                "root element is <{}>, expected <robot>",
                robot.tag_name().name()
            ),
        });
    }
    let structure = |message: String| RobotError::Structure {
        file: source.to_owned(),
        message,
    };
    let mut links: HashMap<String, Node> = HashMap::new();
    let mut link_order = Vec::new();
    for l in robot.children().filter(|n| n.has_tag_name("link")) {
        let name = l.attribute("name").ok_or_else(|| p.missing(l, "name"))?;
        if links.insert(name.to_owned(), l).is_some() {
            return Err(structure(format!("duplicate link \"{name}\"")));
        }
        link_order.push(name.to_owned());
    }
    // Top-level <material name><color rgba/></material>, for visuals that name one.
    let mut materials: HashMap<String, [f32; 4]> = HashMap::new();
    if want_meshes {
        for m in robot.children().filter(|n| n.has_tag_name("material")) {
            if let (Some(name), Some(c)) = (
                m.attribute("name"),
                m.children().find(|n| n.has_tag_name("color")),
            ) && let Some(rgba) = p.nums::<4>(c, "rgba")?
            {
                materials.insert(name.to_owned(), rgba.map(|x| x as f32));
            }
        }
    }
    let mut meshes = Vec::new();
    let mut joints = Vec::new();
    for j in robot.children().filter(|n| n.has_tag_name("joint")) {
        let link_of = |tag: &str| -> Result<String, RobotError> {
            let e = j
                .children()
                .find(|n| n.has_tag_name(tag))
                .ok_or_else(|| structure(format!("<{}> has no <{tag}>", label(j))))?;
            let name = e.attribute("link").ok_or_else(|| p.missing(e, "link"))?;
            if !links.contains_key(name) {
                return Err(structure(format!(
                    "<{}>: unknown link \"{name}\"",
                    label(j)
                )));
            }
            Ok(name.to_owned())
        };
        joints.push(UJoint {
            node: j,
            parent: link_of("parent")?,
            child: link_of("child")?,
        });
    }
    let mut parent_joint: HashMap<&str, usize> = HashMap::new();
    for (k, j) in joints.iter().enumerate() {
        if parent_joint.insert(j.child.as_str(), k).is_some() {
            return Err(structure(format!(
                "link \"{}\" has two parent joints",
                j.child
            )));
        }
    }
    let roots: Vec<&String> = link_order
        .iter()
        .filter(|l| !parent_joint.contains_key(l.as_str()))
        .collect();
    let [root] = roots.as_slice() else {
        return Err(structure(format!(
            "expected exactly one root link, found {}",
            roots.len()
        )));
    };
    // Each link's child joints in document order, gathered once (a scan of every joint
    // per link was quadratic in the number of joints).
    let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
    for (k, j) in joints.iter().enumerate() {
        children.entry(j.parent.as_str()).or_default().push(k);
    }
    let children_of =
        |link: &str| -> Vec<usize> { children.get(link).cloned().unwrap_or_default() };
    let mut model = RobotModel {
        name: robot.attribute("name").unwrap_or("robot").to_owned(),
        bodies: Vec::new(),
        joints: Vec::new(),
        floating: true,
    };
    // (link name, joint index into `joints` that attaches it, parent body)
    let mut stack: Vec<(String, Option<usize>, Option<usize>)> = Vec::new();
    if root.as_str() == "world" {
        model.floating = false;
        let kids = children_of("world");
        let [k] = kids.as_slice() else {
            return Err(structure(format!(
                "link \"world\" must have exactly one child, found {}",
                kids.len()
            )));
        };
        stack.push((joints[*k].child.clone(), Some(*k), None));
    } else {
        stack.push(((*root).clone(), None, None));
    }
    while let Some((link, via, parent)) = stack.pop() {
        let index = model.bodies.len();
        let node = links[&link];
        let mut body = Body {
            name: link.clone(),
            parent,
            pos: Vector3::zeros(),
            quat: UnitQuaternion::identity(),
            joint: None,
            colliders: Vec::new(),
            mass: 0.0,
        };
        if let Some(mass) = node
            .children()
            .find(|n| n.has_tag_name("inertial"))
            .and_then(|i| i.children().find(|n| n.has_tag_name("mass")))
        {
            body.mass = p.required(mass, "value")?;
        }
        for coll in node.children().filter(|n| n.has_tag_name("collision")) {
            if let Some(c) = p.collider(coll)? {
                body.colliders.push(c);
            }
        }
        if want_meshes {
            for elem in node.children().filter(Node::is_element) {
                let role = match elem.tag_name().name() {
                    "visual" => MeshRole::Visual,
                    "collision" => MeshRole::Collision,
                    _ => continue,
                };
                if let Some(m) = p.mesh(elem, role, index, &link, &materials)? {
                    meshes.push(m);
                }
            }
        }
        if let Some(k) = via {
            let jn = joints[k].node;
            let origin = p.origin(jn)?;
            body.pos = origin.translation.vector;
            body.quat = origin.rotation;
            let ty = jn.attribute("type").ok_or_else(|| p.missing(jn, "type"))?;
            let kind = match ty {
                "revolute" | "continuous" => Some(JointKind::Hinge),
                "prismatic" => Some(JointKind::Slide),
                "fixed" => None,
                "floating" | "planar" => {
                    return Err(RobotError::Unsupported {
                        file: source.to_owned(),
                        element: label(jn),
                        what: format!("{ty} joints"),
                    });
                }
                other => {
                    return Err(p.bad(
                        jn,
                        "type",
                        "revolute, continuous, prismatic or fixed",
                        other,
                    ));
                }
            };
            if let Some(kind) = kind {
                let axis = match jn.children().find(|n| n.has_tag_name("axis")) {
                    Some(a) => p
                        .nums::<3>(a, "xyz")?
                        .map(Vector3::from)
                        .unwrap_or_else(Vector3::x),
                    None => Vector3::x(),
                };
                let n = axis.norm();
                if n < 1e-12 {
                    return Err(structure(format!("<{}>: zero axis", label(jn))));
                }
                let limit = jn.children().find(|n| n.has_tag_name("limit"));
                let mut range = (f64::NEG_INFINITY, f64::INFINITY);
                let mut effort_limit = f64::INFINITY;
                let mut velocity_limit = f64::INFINITY;
                if let Some(l) = limit {
                    if ty != "continuous" {
                        range = (
                            p.num(l, "lower")?.unwrap_or(0.0),
                            p.num(l, "upper")?.unwrap_or(0.0),
                        );
                    }
                    effort_limit = p.num(l, "effort")?.unwrap_or(f64::INFINITY);
                    velocity_limit = p.num(l, "velocity")?.unwrap_or(f64::INFINITY);
                }
                let j = model.joints.len();
                model.joints.push(Joint {
                    name: jn.attribute("name").unwrap_or("").to_owned(),
                    body: index,
                    kind,
                    axis: axis / n,
                    anchor: Vector3::zeros(),
                    range,
                    velocity_limit,
                    effort_limit,
                });
                body.joint = Some(j);
            }
        }
        model.bodies.push(body);
        // push children in reverse so that the first joint's child is visited first
        for k in children_of(&link).into_iter().rev() {
            stack.push((joints[k].child.clone(), Some(k), Some(index)));
        }
    }
    Ok((model, meshes))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found in review for tests/fuzz.rs: each link's child joints were found by scanning
    /// every joint (quadratic in the joints); a 20 000-link chain now parses in one pass.
    #[test]
    fn a_long_chain_parses_in_linear_time() {
        let n = 20_000;
        let mut text = String::from("<robot name=\"chain\">");
        for i in 0..n {
            text.push_str(&format!("<link name=\"l{i}\"/>"));
        }
        for i in 1..n {
            text.push_str(&format!(
                "<joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/>\
                 <child link=\"l{i}\"/></joint>",
                i - 1
            ));
        }
        text.push_str("</robot>");
        let start = std::time::Instant::now();
        let m = parse(&text, "chain.urdf").unwrap();
        let secs = start.elapsed().as_secs_f64();
        assert_eq!((m.bodies.len(), m.joints.len()), (n, n - 1));
        assert_eq!(m.bodies[n - 1].parent, Some(n - 2));
        assert!(secs < 5.0, "{secs} s");
    }
}
