//! The scene stage (paper §3.1): back-projected points, planar polygon primitives, the
//! export frame, and the terrain they give.

pub mod convex;
pub mod export;
pub mod fit;
pub mod points;
pub mod polygon;
pub mod preview;
pub mod primitives;

pub use polygon::Polygon2;
pub use primitives::{
    EditError, PlanarPolygon, PrimitiveEdit, PrimitiveId, PrimitiveSet, Solid, SolidId, SurfaceKind,
};
pub mod stage;
