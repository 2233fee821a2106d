//! Eigen-decomposition of symmetric 3x3 matrices (cyclic Jacobi rotations, Golub & Van Loan
//! 2013, section 8.5), and covariance of a point set. Used for normals (smallest eigenvector of
//! the local covariance) and for PCA of plane inliers (the paper's cuboid, section 2.3).

use glam::{DMat3, DVec3, Vec3};

/// Eigenvalues in ascending order with their unit eigenvectors (columns match values).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SymmetricEigen3 {
    /// Eigenvalues, ascending.
    pub values: [f64; 3],
    /// Unit eigenvectors, `vectors[i]` belongs to `values[i]`; a right-handed orthonormal set.
    pub vectors: [DVec3; 3],
}

/// Eigen-decomposition of a symmetric matrix. Non-finite input gives the identity basis with
/// NaN values, which callers treat as degenerate.
pub fn symmetric_eigen3(m: DMat3) -> SymmetricEigen3 {
    let mut a = [[m.x_axis.x, m.y_axis.x, m.z_axis.x], [m.x_axis.y, m.y_axis.y, m.z_axis.y], [
        m.x_axis.z, m.y_axis.z, m.z_axis.z,
    ]];
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if !a.iter().flatten().all(|x| x.is_finite()) {
        return SymmetricEigen3 { values: [f64::NAN; 3], vectors: [DVec3::X, DVec3::Y, DVec3::Z] };
    }
    for _sweep in 0..32 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let scale = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in &mut a {
                let akp = row[p];
                let akq = row[q];
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            a[p] = std::array::from_fn(|k| c * row_p[k] - s * row_q[k]);
            a[q] = std::array::from_fn(|k| s * row_p[k] + c * row_q[k]);
            for row in &mut v {
                let vkp = row[p];
                let vkq = row[q];
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let col = |j: usize| DVec3::new(v[0][j], v[1][j], v[2][j]).normalize_or_zero();
    let e0 = col(order[0]);
    let e1 = col(order[1]);
    // Keep the set right-handed.
    let e2 = e0.cross(e1).normalize_or_zero();
    SymmetricEigen3 {
        values: [a[order[0]][order[0]], a[order[1]][order[1]], a[order[2]][order[2]]],
        vectors: [e0, e1, e2],
    }
}

/// The sums of the outer products `d d^T` of `deltas` (offsets from a centre), as the entries
/// `[xx, xy, xz, yy, yz, zz]` of a symmetric matrix (divide by the count for a covariance; the
/// form `crate::perception::normals::plane_fit` takes).
pub fn outer_product_sums(deltas: impl IntoIterator<Item = DVec3>) -> [f64; 6] {
    let mut c = [0.0f64; 6];
    for d in deltas {
        c[0] += d.x * d.x;
        c[1] += d.x * d.y;
        c[2] += d.x * d.z;
        c[3] += d.y * d.y;
        c[4] += d.y * d.z;
        c[5] += d.z * d.z;
    }
    c
}

/// Mean and covariance (divided by n) of the finite points; `None` when there are none.
pub fn covariance_of(points: impl IntoIterator<Item = Vec3>) -> Option<(DVec3, DMat3)> {
    let mut n = 0usize;
    let mut sum = DVec3::ZERO;
    let finite = points.into_iter().filter(|p| p.is_finite()).map(|p| p.as_dvec3()).inspect(|d| {
        n += 1;
        sum += *d;
    });
    let outer = outer_product_sums(finite);
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let mean = sum / nf;
    let xx = outer[0] / nf - mean.x * mean.x;
    let xy = outer[1] / nf - mean.x * mean.y;
    let xz = outer[2] / nf - mean.x * mean.z;
    let yy = outer[3] / nf - mean.y * mean.y;
    let yz = outer[4] / nf - mean.y * mean.z;
    let zz = outer[5] / nf - mean.z * mean.z;
    let cov = DMat3::from_cols(DVec3::new(xx, xy, xz), DVec3::new(xy, yy, yz), DVec3::new(xz, yz, zz));
    Some((mean, cov))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_rotated_diagonal_matrix() {
        let r = DMat3::from_quat(glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.2));
        let d = DMat3::from_diagonal(DVec3::new(5.0, 0.1, 2.0));
        let m = r * d * r.transpose();
        let e = symmetric_eigen3(m);
        assert!((e.values[0] - 0.1).abs() < 1e-9);
        assert!((e.values[1] - 2.0).abs() < 1e-9);
        assert!((e.values[2] - 5.0).abs() < 1e-9);
        for (val, vec) in e.values.iter().zip(e.vectors) {
            assert!((m * vec - vec * *val).length() < 1e-8);
        }
        assert!((e.vectors[0].cross(e.vectors[1]) - e.vectors[2]).length() < 1e-9);
    }

    #[test]
    fn covariance_ignores_non_finite_points() {
        let pts = [Vec3::new(0.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0), Vec3::NAN];
        let (mean, cov) = covariance_of(pts).expect("two finite points");
        assert!((mean.x - 1.0).abs() < 1e-12);
        assert!((cov.x_axis.x - 1.0).abs() < 1e-12);
        assert!(covariance_of([Vec3::NAN]).is_none());
    }

    #[test]
    fn degenerate_input_is_flagged() {
        let e = symmetric_eigen3(DMat3::from_diagonal(DVec3::new(f64::NAN, 1.0, 1.0)));
        assert!(e.values[0].is_nan());
        let z = symmetric_eigen3(DMat3::ZERO);
        assert!(z.values.iter().all(|v| *v == 0.0));
    }
}
