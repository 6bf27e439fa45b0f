//! The paper's eight test scenes (§4.3): terrain and motion script of each.
//!
//! | scene | terrain | motion |
//! |---|---|---|
//! | `walk1` | flat ground | walk 6.5 m |
//! | `jb1` | 40 cm box | walk, two-footed jump onto the box, walk on it |
//! | `jb2` | 40 cm box | run-up, single-leg jump onto the box, jump down the far side |
//! | `cb1` | 50 cm box | climb with both hands, walk to the edge, step down with one hand on the box |
//! | `cb2` | 60 cm box | side climb (body turned) with both hands |
//! | `sv1` | 40 cm box | run-up, single-hand safety vault over the box |
//! | `sv2` | 40 cm box | run-up, two-hand safety vault over the box |
//! | `jcd1` | 20 cm + 60 cm boxes | jump onto the 20 cm box, climb the 60 cm one, step down with one hand |

use super::motion::{Script, ScriptBuilder};
use super::terrain::{Terrain, TerrainBox};
use nalgebra::Point3;
use std::fmt;
use std::str::FromStr;

/// One of the paper's eight scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SceneKind {
    Walk1,
    Jb1,
    Jb2,
    Cb1,
    Cb2,
    Sv1,
    Sv2,
    Jcd1,
}

impl SceneKind {
    /// All scenes, in the paper's order.
    pub const ALL: [SceneKind; 8] = [
        Self::Walk1,
        Self::Jb1,
        Self::Jb2,
        Self::Cb1,
        Self::Cb2,
        Self::Sv1,
        Self::Sv2,
        Self::Jcd1,
    ];

    /// The scene's name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Walk1 => "walk1",
            Self::Jb1 => "jb1",
            Self::Jb2 => "jb2",
            Self::Cb1 => "cb1",
            Self::Cb2 => "cb2",
            Self::Sv1 => "sv1",
            Self::Sv2 => "sv2",
            Self::Jcd1 => "jcd1",
        }
    }

    /// One line on what happens in the scene.
    pub fn description(self) -> &'static str {
        match self {
            Self::Walk1 => "walk on a flat plane",
            Self::Jb1 => "jump onto a 40 cm box",
            Self::Jb2 => "running single-leg jump onto a 40 cm box and drop down",
            Self::Cb1 => {
                "climb onto a 50 cm box, walk to the edge, descend with single-hand support"
            }
            Self::Cb2 => "side climb onto a 60 cm box",
            Self::Sv1 => "single-hand safety vault over a 40 cm box",
            Self::Sv2 => "double-hand safety vault over a 40 cm box",
            Self::Jcd1 => {
                "jump onto a 20 cm box, climb onto a 60 cm box, descend with single-hand support"
            }
        }
    }

    /// Box heights in metres, in the order the person meets them.
    pub fn box_heights_m(self) -> &'static [f64] {
        match self {
            Self::Walk1 => &[],
            Self::Jb1 | Self::Jb2 | Self::Sv1 | Self::Sv2 => &[0.4],
            Self::Cb1 => &[0.5],
            Self::Cb2 => &[0.6],
            Self::Jcd1 => &[0.2, 0.6],
        }
    }
}

impl fmt::Display for SceneKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Error for an unknown scene name.
#[derive(Debug, thiserror::Error)]
#[error("unknown scene \"{0}\"; expected one of walk1 jb1 jb2 cb1 cb2 sv1 sv2 jcd1")]
pub struct UnknownScene(pub String);

impl FromStr for SceneKind {
    type Err = UnknownScene;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownScene(s.to_string()))
    }
}

const WALK: (f64, f64, f64) = (0.62, 0.42, 0.12);
const JOG: (f64, f64, f64) = (0.95, 0.3, 0.03);

/// Climbs onto a box whose front face is at `front_x` with both hands.
fn climb(b: &mut ScriptBuilder<'_>, front_x: f64, top: f64, side_yaw: f64) {
    let t = b.t;
    b.hands_on(&[0, 1], front_x + 0.35, 0.2, t + 0.25, t + 1.1);
    if side_yaw != 0.0 {
        b.t += 0.3;
        b.key_heading(side_yaw);
        b.t = t;
    }
    b.t = t + 0.3;
    b.key_lean(0.7);
    b.key_pelvis_over_feet(0.0, -0.12);
    // Lead with the left foot onto the top.
    b.t = t + 0.45;
    b.lift(0);
    b.t = t + 1.0;
    b.land(0, front_x + 0.28, 0.12, b.t);
    let l = b.foot(0);
    let r = b.foot(1);
    // Turned side-on, the trailing hip comes over the front edge; keep the hips behind it
    // while the rear foot still carries the weight, or the pelvis (which the rear leg holds
    // low) sinks the thigh and the belly into the edge (the truth penetrated 1.65 cm).
    let mid_x = 0.5 * (l.x + r.x);
    let hips_x = if side_yaw != 0.0 {
        mid_x.min(front_x - 0.15)
    } else {
        mid_x
    };
    b.key_pelvis(b.t, Point3::new(hips_x, 0.0, r.z + 0.86));
    b.t = t + 1.2;
    b.lift(1);
    b.key_lean(0.55);
    b.t = t + 1.65;
    b.land(1, front_x + 0.3, -0.12, b.t);
    b.key_pelvis(b.t, Point3::new(front_x + 0.3, 0.0, top + 0.74));
    b.t = t + 2.2;
    if side_yaw != 0.0 {
        b.key_heading(0.0);
    }
    b.key_lean(0.05);
    b.key_pelvis_over_feet(0.0, 0.0);
}

/// Steps down from a box whose back face is at `edge_x`, the left hand on the top.
fn descend_one_hand(b: &mut ScriptBuilder<'_>, edge_x: f64, top: f64) {
    // Lean over and hold the edge with the left hand while the right leg reaches down.
    let t = b.t;
    b.hands_on(&[0], edge_x - 0.04, 0.3, t + 0.45, t + 1.0);
    b.t = t + 0.4;
    b.key_lean(0.9);
    b.key_pelvis_over_feet(-0.05, -0.15);
    b.t = t + 0.6;
    b.lift(1);
    b.t = t + 1.2;
    b.land(1, edge_x + 0.3, -0.12, b.t);
    b.key_lean(0.4);
    b.key_pelvis(b.t, Point3::new(edge_x + 0.02, 0.0, top * 0.5 + 0.76));
    b.t = t + 1.35;
    b.lift(0);
    b.t = t + 1.8;
    b.land(0, edge_x + 0.4, 0.12, b.t);
    b.key_lean(0.15);
    b.key_pelvis_over_feet(0.0, -0.06);
    b.t = t + 2.25;
    b.key_lean(0.05);
    b.key_pelvis_over_feet(0.0, 0.0);
}

/// Safety vault over a box spanning `front_x..back_x`, with the given hands.
fn vault(b: &mut ScriptBuilder<'_>, front_x: f64, back_x: f64, top: f64, hands: &[usize]) {
    let t = b.t;
    let mid = 0.5 * (front_x + back_x);
    b.hands_on(hands, mid + 0.1, 0.17, t + 0.15, t + 0.45);
    b.t = t + 0.1;
    b.key_lean(0.6);
    b.key_pelvis_over_feet(0.05, -0.1);
    b.t = t + 0.22;
    b.lift(0);
    b.lift(1);
    b.key_pelvis(t + 0.5, Point3::new(mid, 0.0, top + 0.6));
    b.t = t + 0.95;
    b.land(0, back_x + 0.55, 0.1, b.t);
    b.key_pelvis(b.t, Point3::new(back_x + 0.5, 0.0, 0.78));
    b.t = t + 1.05;
    b.land(1, back_x + 0.75, -0.1, b.t);
    b.key_lean(0.25);
    b.t = t + 1.45;
    b.key_pelvis_over_feet(0.0, -0.06);
    b.key_lean(0.08);
}

/// Terrain and motion script of a scene (design frame: x forward, z up, start at x = 0).
pub fn build(kind: SceneKind) -> (Terrain, Script) {
    let boxes = match kind {
        SceneKind::Walk1 => vec![],
        SceneKind::Jb1 => vec![TerrainBox::aligned(2.9, 4.3, -0.7, 0.7, 0.4)],
        SceneKind::Jb2 => vec![TerrainBox::aligned(4.0, 5.0, -0.7, 0.7, 0.4)],
        SceneKind::Cb1 => vec![TerrainBox::aligned(2.5, 4.1, -0.7, 0.7, 0.5)],
        SceneKind::Cb2 => vec![TerrainBox::aligned(2.5, 3.7, -0.8, 0.8, 0.6)],
        SceneKind::Sv1 | SceneKind::Sv2 => vec![TerrainBox::aligned(3.0, 3.6, -0.8, 0.8, 0.4)],
        SceneKind::Jcd1 => vec![
            TerrainBox::aligned(2.5, 3.3, -0.7, 0.7, 0.2),
            TerrainBox::aligned(3.3, 4.7, -0.7, 0.7, 0.6),
        ],
    };
    let terrain = Terrain { boxes };
    let mut b = ScriptBuilder::new(&terrain, 0.0);
    let (ws, wsw, wd) = WALK;
    let (js, jsw, jd) = JOG;
    match kind {
        SceneKind::Walk1 => {
            b.hold(0.8, 0.0);
            b.walk_to(6.5, ws, wsw, wd, -0.02);
            b.hold(0.6, 0.0);
        }
        SceneKind::Jb1 => {
            b.hold(0.6, 0.0);
            b.walk_to(2.45, ws, wsw, wd, -0.02);
            b.jump_to(3.3, 0.45, 0.22);
            b.hold(0.5, 0.0);
            b.walk_to(3.95, ws, wsw, wd, -0.02);
        }
        SceneKind::Jb2 => {
            b.hold(0.5, 0.0);
            b.walk_to(3.2, js, jsw, jd, -0.05);
            // Single-leg take-off from the left foot, land on the right on the box.
            b.t += 0.05;
            b.key_pelvis_over_feet(0.1, -0.12);
            b.lift(1);
            b.t += 0.2;
            b.key_pelvis_over_feet(0.2, 0.02);
            b.lift(0);
            let t_off = b.t;
            b.key_pelvis(t_off + 0.2, Point3::new(3.85, 0.0, 1.45));
            b.t += 0.42;
            b.land(1, 4.3, -0.1, b.t);
            b.key_pelvis(b.t, Point3::new(4.3, 0.0, 1.22));
            b.t += 0.25;
            b.land(0, 4.45, 0.1, b.t);
            b.key_pelvis_over_feet(0.0, -0.12);
            b.t += 0.15;
            b.hold(0.35, 0.0);
            b.walk_to(4.7, ws, wsw, wd, 0.0);
            b.jump_to(5.6, 0.42, 0.1);
        }
        SceneKind::Cb1 => {
            b.hold(0.6, 0.0);
            b.walk_to(2.12, ws, wsw, wd, -0.02);
            climb(&mut b, 2.5, 0.5, 0.0);
            b.hold(0.3, 0.0);
            b.walk_to(3.82, ws, wsw, wd, -0.02);
            descend_one_hand(&mut b, 4.1, 0.5);
        }
        SceneKind::Cb2 => {
            b.hold(0.6, 0.0);
            b.walk_to(2.12, ws, wsw, wd, -0.02);
            climb(&mut b, 2.5, 0.6, 0.35);
            b.hold(0.4, 0.0);
            b.walk_to(3.4, ws, wsw, wd, -0.02);
        }
        SceneKind::Sv1 | SceneKind::Sv2 => {
            b.hold(0.5, 0.0);
            b.walk_to(2.55, js, jsw, jd, -0.05);
            let hands: &[usize] = if kind == SceneKind::Sv1 {
                &[0]
            } else {
                &[0, 1]
            };
            vault(&mut b, 3.0, 3.6, 0.4, hands);
            b.walk_to(6.2, js, jsw, jd, -0.05);
        }
        SceneKind::Jcd1 => {
            b.hold(0.6, 0.0);
            b.walk_to(2.1, ws, wsw, wd, -0.02);
            b.jump_to(2.85, 0.4, 0.12);
            b.hold(0.2, 0.0);
            climb(&mut b, 3.3, 0.6, 0.0);
            b.walk_to(4.42, ws, wsw, wd, -0.02);
            descend_one_hand(&mut b, 4.7, 0.6);
        }
    }
    let script = b.finish(0.5);
    (terrain, script)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for k in SceneKind::ALL {
            assert_eq!(k.name().parse::<SceneKind>().ok(), Some(k));
        }
        assert!("jb3".parse::<SceneKind>().is_err());
    }

    #[test]
    fn box_heights_match_the_paper() {
        for k in SceneKind::ALL {
            let (terrain, _) = build(k);
            let h: Vec<f64> = terrain.boxes.iter().map(|b| b.height).collect();
            assert_eq!(h, k.box_heights_m(), "{k}");
        }
    }

    #[test]
    fn durations_between_5_and_12_s() {
        for k in SceneKind::ALL {
            let (_, s) = build(k);
            println!("{k}: {:.2} s", s.duration_s);
            assert!(
                (5.0..=12.0).contains(&s.duration_s),
                "{k}: {} s",
                s.duration_s
            );
        }
    }
}
