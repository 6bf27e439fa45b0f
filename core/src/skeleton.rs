//! The 22 SMPL-X body joints, in the order every clip bundle starts `joint_names` with.

/// Number of SMPL-X body joints used by the metrics and the pipeline.
pub const NUM_BODY_JOINTS: usize = 22;

/// The 22 SMPL-X body joint names, in bundle order (DESIGN.md).
pub const BODY_JOINT_NAMES: [&str; NUM_BODY_JOINTS] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
];

/// The four contact parts, in [`ContactState`] order.
pub const CONTACT_PARTS: [&str; 4] = ["left_foot", "right_foot", "left_hand", "right_hand"];

/// Which of the four contact parts touch the terrain in one frame: left foot, right foot,
/// left hand, right hand ([`CONTACT_PARTS`] order; `state[k]` reads part `k`). Serialised
/// as the four booleans.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(transparent)]
pub struct ContactState(pub [bool; 4]);

impl ContactState {
    pub const NONE: Self = Self([false; 4]);

    pub fn left_foot(self) -> bool {
        self.0[0]
    }

    pub fn right_foot(self) -> bool {
        self.0[1]
    }

    pub fn left_hand(self) -> bool {
        self.0[2]
    }

    pub fn right_hand(self) -> bool {
        self.0[3]
    }

    /// The parts in contact, by name.
    pub fn parts(self) -> impl Iterator<Item = &'static str> {
        CONTACT_PARTS
            .into_iter()
            .zip(self.0)
            .filter_map(|(n, on)| on.then_some(n))
    }

    pub fn iter(self) -> impl Iterator<Item = bool> {
        self.0.into_iter()
    }
}

impl From<[bool; 4]> for ContactState {
    fn from(v: [bool; 4]) -> Self {
        Self(v)
    }
}

impl PartialEq<[bool; 4]> for ContactState {
    fn eq(&self, other: &[bool; 4]) -> bool {
        self.0 == *other
    }
}

impl<'a> IntoIterator for &'a ContactState {
    type Item = &'a bool;
    type IntoIter = std::slice::Iter<'a, bool>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl IntoIterator for ContactState {
    type Item = bool;
    type IntoIter = std::array::IntoIter<bool, 4>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.into_iter()
    }
}

impl std::ops::Index<usize> for ContactState {
    type Output = bool;
    fn index(&self, k: usize) -> &bool {
        &self.0[k]
    }
}

impl std::ops::IndexMut<usize> for ContactState {
    fn index_mut(&mut self, k: usize) -> &mut bool {
        &mut self.0[k]
    }
}

/// Parent of each body joint in the SMPL-X kinematic tree (`None` for the pelvis).
pub const BODY_JOINT_PARENTS: [Option<usize>; NUM_BODY_JOINTS] = [
    None,
    Some(0),
    Some(0),
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
    Some(7),
    Some(8),
    Some(9),
    Some(9),
    Some(9),
    Some(12),
    Some(13),
    Some(14),
    Some(16),
    Some(17),
    Some(18),
    Some(19),
];

/// Named indices into [`BODY_JOINT_NAMES`].
pub mod joint {
    pub const PELVIS: usize = 0;
    pub const L_HIP: usize = 1;
    pub const R_HIP: usize = 2;
    pub const SPINE1: usize = 3;
    pub const L_KNEE: usize = 4;
    pub const R_KNEE: usize = 5;
    pub const SPINE2: usize = 6;
    pub const L_ANKLE: usize = 7;
    pub const R_ANKLE: usize = 8;
    pub const SPINE3: usize = 9;
    pub const L_FOOT: usize = 10;
    pub const R_FOOT: usize = 11;
    pub const NECK: usize = 12;
    pub const L_COLLAR: usize = 13;
    pub const R_COLLAR: usize = 14;
    pub const HEAD: usize = 15;
    pub const L_SHOULDER: usize = 16;
    pub const R_SHOULDER: usize = 17;
    pub const L_ELBOW: usize = 18;
    pub const R_ELBOW: usize = 19;
    pub const L_WRIST: usize = 20;
    pub const R_WRIST: usize = 21;
}

/// Per-vertex contact part labels (`human.npz:vertex_part`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum VertexPart {
    None = 0,
    LeftFoot = 1,
    RightFoot = 2,
    LeftHand = 3,
    RightHand = 4,
    OtherContact = 5,
}

impl VertexPart {
    /// Decodes a stored label; `None` for values outside 0..=5.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::LeftFoot,
            2 => Self::RightFoot,
            3 => Self::LeftHand,
            4 => Self::RightHand,
            5 => Self::OtherContact,
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_precede_children() {
        for (j, p) in BODY_JOINT_PARENTS.iter().enumerate() {
            if let Some(p) = p {
                assert!(*p < j, "joint {j} has parent {p} after it");
            } else {
                assert_eq!(j, 0);
            }
        }
    }
}
