//! MJCF `<body>` tree writer ([`RobotModel::mjcf_body_tree`]).

use std::fmt::Write;

use nalgebra::{UnitQuaternion, Vector3};

use super::{Collider, JointKind, RobotModel};

/// Smallest mass written for a moving body (MuJoCo rejects massless moving bodies).
const MIN_MASS: f64 = 1e-3;

fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}

fn v3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

fn quat(q: &UnitQuaternion<f64>) -> String {
    format!("{} {} {} {}", q.w, q.i, q.j, q.k)
}

pub(super) fn body_tree(model: &RobotModel) -> String {
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); model.bodies.len()];
    let mut roots = Vec::new();
    for (i, b) in model.bodies.iter().enumerate() {
        match b.parent {
            Some(p) => children[p].push(i),
            None => roots.push(i),
        }
    }
    let mut out = String::new();
    for r in roots {
        write_body(model, &children, r, 0, &mut out);
    }
    out
}

fn write_body(
    model: &RobotModel,
    children: &[Vec<usize>],
    i: usize,
    depth: usize,
    out: &mut String,
) {
    let ind = "  ".repeat(depth);
    let b = &model.bodies[i];
    // `write!` into a String cannot fail.
    let _ = writeln!(
        out,
        "{ind}<body name=\"{}\" pos=\"{}\" quat=\"{}\">",
        esc(&b.name),
        v3(&b.pos),
        quat(&b.quat)
    );
    let mass = b.mass.max(MIN_MASS);
    // a solid sphere of radius 5 cm of this mass, floored: small but positive
    let inertia = (0.4 * mass * 0.05 * 0.05).max(1e-6);
    let _ = writeln!(
        out,
        "{ind}  <inertial pos=\"0 0 0\" mass=\"{mass}\" diaginertia=\"{inertia} {inertia} {inertia}\"/>"
    );
    if i == 0 && model.floating {
        let _ = writeln!(out, "{ind}  <freejoint name=\"floating_base_joint\"/>");
    }
    if let Some(j) = b.joint {
        let j = &model.joints[j];
        let ty = match j.kind {
            JointKind::Hinge => "hinge",
            JointKind::Slide => "slide",
        };
        let mut s = format!(
            "{ind}  <joint name=\"{}\" type=\"{ty}\" pos=\"{}\" axis=\"{}\"",
            esc(&j.name),
            v3(&j.anchor),
            v3(&j.axis)
        );
        if j.range.0.is_finite() && j.range.1.is_finite() {
            let _ = write!(s, " limited=\"true\" range=\"{} {}\"", j.range.0, j.range.1);
        } else {
            s.push_str(" limited=\"false\"");
        }
        if j.effort_limit.is_finite() {
            let e = j.effort_limit;
            let _ = write!(s, " actuatorfrcrange=\"{} {e}\"", -e);
        }
        s.push_str("/>");
        let _ = writeln!(out, "{s}");
    }
    for c in &b.colliders {
        match c {
            Collider::Sphere { center, radius } => {
                let _ = writeln!(
                    out,
                    "{ind}  <geom type=\"sphere\" pos=\"{}\" size=\"{radius}\" contype=\"2\" conaffinity=\"1\"/>",
                    v3(center)
                );
            }
            Collider::Capsule { a, b, radius } if (a - b).norm() < 1e-9 => {
                let _ = writeln!(
                    out,
                    "{ind}  <geom type=\"sphere\" pos=\"{}\" size=\"{radius}\" contype=\"2\" conaffinity=\"1\"/>",
                    v3(&((a + b) / 2.0))
                );
            }
            Collider::Capsule { a, b, radius } => {
                let _ = writeln!(
                    out,
                    "{ind}  <geom type=\"capsule\" fromto=\"{} {}\" size=\"{radius}\" contype=\"2\" conaffinity=\"1\"/>",
                    v3(a),
                    v3(b)
                );
            }
        }
    }
    for &c in &children[i] {
        write_body(model, children, c, depth + 1, out);
    }
    let _ = writeln!(out, "{ind}</body>");
}
