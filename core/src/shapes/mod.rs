//! Geometric primitives the pipeline fits (paper 2.3): sphere, cylinder, cuboid, and the plane
//! the cuboid is built from. One file per shape; every type carries its invariants (unit axes,
//! positive sizes) and documents its units.

mod cuboid;
mod cylinder;
mod plane;
mod sphere;

pub use cuboid::Cuboid;
pub use cylinder::Cylinder;
pub use plane::Plane;
pub use sphere::Sphere;

use serde::{Deserialize, Serialize};

/// Which primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// A ball.
    Sphere,
    /// A can, tube or cap.
    Cylinder,
    /// A box.
    Cuboid,
}

impl ModelKind {
    /// All kinds in a fixed order (the order fits are reported in).
    pub const ALL: [Self; 3] = [Self::Sphere, Self::Cylinder, Self::Cuboid];

    /// Lowercase name, as used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sphere => "sphere",
            Self::Cylinder => "cylinder",
            Self::Cuboid => "cuboid",
        }
    }

    /// Parses a lowercase name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A fitted primitive.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Primitive {
    /// See [`Sphere`].
    Sphere(Sphere),
    /// See [`Cylinder`].
    Cylinder(Cylinder),
    /// See [`Cuboid`].
    Cuboid(Cuboid),
}

impl Primitive {
    /// Its kind.
    pub fn kind(&self) -> ModelKind {
        match self {
            Self::Sphere(_) => ModelKind::Sphere,
            Self::Cylinder(_) => ModelKind::Cylinder,
            Self::Cuboid(_) => ModelKind::Cuboid,
        }
    }

    /// Its centre in metres.
    pub fn center_m(&self) -> glam::Vec3 {
        match self {
            Self::Sphere(s) => s.center_m,
            Self::Cylinder(c) => c.center_m,
            Self::Cuboid(b) => b.center_m,
        }
    }

    /// Unsigned distance from `p` to the primitive's surface, metres.
    pub fn surface_distance_m(&self, p: glam::Vec3) -> f32 {
        match self {
            Self::Sphere(s) => s.surface_distance_m(p),
            Self::Cylinder(c) => c.lateral_distance_m(p),
            Self::Cuboid(b) => b.surface_distance_m(p),
        }
    }
}
