//! Signed distance to the terrain solid.

use nalgebra::Vector3;

/// Signed distance (metres) from a point to the surface of a solid: `> 0` outside,
/// `< 0` inside, `0` on the surface. The terrain (primitives, TSDF, …) implements it;
/// the quality figures query it.
///
/// `Sync` so that the quality figures can query it from several threads.
pub trait SignedDistance: Sync {
    /// Signed distance of `p` to the surface.
    fn signed_distance(&self, p: &Vector3<f64>) -> f64;
}

impl<T: SignedDistance + ?Sized> SignedDistance for &T {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        (**self).signed_distance(p)
    }
}

impl<T: SignedDistance + ?Sized> SignedDistance for Box<T> {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        (**self).signed_distance(p)
    }
}

/// The half-space `z ≤ height` (flat ground, z up): `d(p) = p.z − height`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HalfSpaceGround {
    /// Height of the ground plane (m).
    pub height: f64,
}

impl SignedDistance for HalfSpaceGround {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        p.z - self.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_half_space_ground_sign() {
        let g = HalfSpaceGround { height: 0.5 };
        assert_eq!(g.signed_distance(&Vector3::new(3.0, -2.0, 0.75)), 0.25);
        assert_eq!(g.signed_distance(&Vector3::new(0.0, 0.0, 0.5)), 0.0);
        assert_eq!(g.signed_distance(&Vector3::new(0.0, 0.0, 0.25)), -0.25);
        let boxed: Box<dyn SignedDistance> = Box::new(g);
        assert_eq!(boxed.signed_distance(&Vector3::new(0.0, 0.0, 1.0)), 0.5);
    }
}
