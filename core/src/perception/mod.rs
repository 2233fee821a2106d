//! The perception pipeline (paper 2.3): crop box, voxel grid, normals, supervoxels, LCCP
//! segmentation, target selection, RANSAC primitive fitting, and the aimed cuboid face (2.4).

pub mod aimed_face;
pub mod crop;
pub mod voxel;
pub mod normals;
pub mod supervoxel;
pub mod lccp;
pub mod segmentation;
pub mod target;
