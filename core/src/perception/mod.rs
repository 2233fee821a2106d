//! The perception pipeline (paper 2.3): crop box, voxel grid, normals, supervoxels, LCCP
//! segmentation, target selection, RANSAC primitive fitting, and the aimed cuboid face (2.4).
//! [`pipeline::perceive`] runs them all on one frame.

pub mod aimed_face;
pub mod crop;
pub mod extent;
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
pub mod support_split;
pub mod target;
pub mod voxel;

/// Collects `iter` into a vector reserved for the iterator's upper size bound (its lower bound
/// when it has none). A filtered iterator's lower bound is 0, so `collect` grows its vector by
/// doubling, a reallocation and a copy each time: on the hot paths of [`pipeline::perceive`]
/// that was about 2 % of its instructions (callgrind over `dorsal bench --frames 2`). The result
/// is the same as `collect`'s; only the capacity differs.
pub(crate) fn collect_reserved<T>(iter: impl Iterator<Item = T>) -> Vec<T> {
    let (lower, upper) = iter.size_hint();
    let mut out = Vec::with_capacity(upper.unwrap_or(lower));
    out.extend(iter);
    out
}

#[cfg(test)]
mod tests {
    use super::collect_reserved;

    #[test]
    fn collect_reserved_gives_collects_items_with_room_for_the_upper_bound() {
        let filtered = || (0..1000u32).filter(|v| v % 7 == 3);
        let reserved = collect_reserved(filtered());
        assert_eq!(reserved, filtered().collect::<Vec<_>>());
        assert!(reserved.capacity() >= 1000, "capacity {}", reserved.capacity());
        // No upper bound: the lower one.
        let unbounded = collect_reserved(std::iter::repeat(5u8).take_while(|_| false));
        assert!(unbounded.is_empty());
    }
}
