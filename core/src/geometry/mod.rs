//! Small geometric types that carry their invariants, and the linear algebra the pipeline needs.

mod eigen;
mod transform;
mod unit_vector;

pub use eigen::{SymmetricEigen3, covariance_of, outer_product_sums, symmetric_eigen3};
pub use transform::Isometry3;
pub use unit_vector::UnitVec3;
