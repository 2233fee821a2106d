//! The perception pipeline (paper 2.3): crop box, voxel grid, normals, supervoxels, LCCP
//! segmentation, target selection, RANSAC primitive fitting, and the aimed cuboid face (2.4).

pub mod aimed_face;
pub mod extent;
pub mod fit;
pub mod fit_cuboid;
pub mod fit_cylinder;
pub mod fit_plane;
pub mod fit_sphere;
mod least_squares;
pub mod model_select;
pub mod ransac;
