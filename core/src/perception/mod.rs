//! The perception pipeline (paper 2.3): crop box, voxel grid, normals, supervoxels, LCCP
//! segmentation, target selection, RANSAC primitive fitting, and the aimed cuboid face (2.4).
//! [`pipeline::perceive`] runs them all on one frame.

pub mod aimed_face;
pub mod crop;
pub mod fit;
pub mod fit_cuboid;
pub mod fit_cylinder;
pub mod fit_plane;
pub mod fit_sphere;
pub mod lccp;
mod least_squares;
pub mod model_select;
pub mod normals;
pub mod pipeline;
pub mod ransac;
pub mod segmentation;
pub mod supervoxel;
pub mod target;
pub mod voxel;
