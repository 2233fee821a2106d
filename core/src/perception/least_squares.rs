//! Small dense least-squares helpers for the refinements of the primitive fits: normal equations
//! `J^T J delta = -J^T r` accumulated point by point and solved by Gaussian elimination with
//! partial pivoting (Golub & Van Loan 2013, algorithm 3.4.1), in `f64`.

/// Relative pivot size below which a system is treated as singular (`f64` has ~1e-16
/// precision; the normal equations square the condition number, so 1e-12 leaves room).
const SINGULAR_PIVOT_RATIO: f64 = 1e-12;

/// Solves `a x = b`; `None` when `a` is singular (relative to its largest entry) or not finite.
pub(crate) fn solve<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale.is_finite() && scale > 0.0 && b.iter().all(|v| v.is_finite())) {
        return None;
    }
    for col in 0..N {
        let mut pivot_row = col;
        for row in col + 1..N {
            if a[row][col].abs() > a[pivot_row][col].abs() {
                pivot_row = row;
            }
        }
        if a[pivot_row][col].abs() <= SINGULAR_PIVOT_RATIO * scale {
            return None;
        }
        a.swap(col, pivot_row);
        b.swap(col, pivot_row);
        let pivot = a[col][col];
        for row in col + 1..N {
            let factor = a[row][col] / pivot;
            if factor == 0.0 {
                continue;
            }
            let pivot_row_values = a[col];
            for (k, value) in a[row].iter_mut().enumerate().skip(col) {
                *value -= factor * pivot_row_values[k];
            }
            b[row] -= factor * b[col];
        }
    }
    let mut x = [0.0f64; N];
    for row in (0..N).rev() {
        let tail: f64 = (row + 1..N).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - tail) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Gauss-Newton normal equations `J^T J` and `J^T r`, accumulated one residual at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct NormalEquations<const N: usize> {
    jtj: [[f64; N]; N],
    jtr: [f64; N],
    rss: f64,
    count: usize,
}

impl<const N: usize> NormalEquations<N> {
    /// Empty sums.
    pub(crate) fn new() -> Self {
        Self { jtj: [[0.0; N]; N], jtr: [0.0; N], rss: 0.0, count: 0 }
    }

    /// Adds one residual `r` with Jacobian row `j` (`dr / dparams`).
    pub(crate) fn add(&mut self, j: [f64; N], r: f64) {
        for row in 0..N {
            for col in row..N {
                self.jtj[row][col] += j[row] * j[col];
            }
            self.jtr[row] += j[row] * r;
        }
        self.rss += r * r;
        self.count += 1;
    }

    /// Number of residuals added.
    pub(crate) fn count(&self) -> usize {
        self.count
    }

    /// Sum of squared residuals added.
    pub(crate) fn rss(&self) -> f64 {
        self.rss
    }

    /// The Levenberg-Marquardt step `delta` solving `(J^T J + lambda diag(J^T J)) delta = -J^T r`
    /// (`lambda = 0` is plain Gauss-Newton); `None` when singular.
    pub(crate) fn step(&self, lambda: f64) -> Option<[f64; N]> {
        // Mirror the upper triangle and damp the diagonal.
        let a: [[f64; N]; N] = std::array::from_fn(|row| {
            std::array::from_fn(|col| match col.cmp(&row) {
                std::cmp::Ordering::Less => self.jtj[col][row],
                std::cmp::Ordering::Equal => self.jtj[row][row] * (1.0 + lambda),
                std::cmp::Ordering::Greater => self.jtj[row][col],
            })
        });
        let b = self.jtr.map(|v| -v);
        solve(a, b)
    }
}

/// Points per block of [`for_each_block`].
pub(crate) const EQUATION_BLOCK: usize = 4;

/// Calls `block(points, len)` on `points` a block of [`EQUATION_BLOCK`] at a time, in order,
/// for the normal equations of the sphere's and cylinder's refinements: their geometry written
/// lane by lane over a block is done in SIMD registers, so the square roots and divisions go two
/// to an SSE2 register, and `block` adds its first `len` points' rows point by point. The last
/// block is padded with copies of its first point (`len` counts only the real ones). Stops at,
/// and returns, the first `false` (a point without a row).
pub(crate) fn for_each_block(
    points: &[glam::Vec3],
    mut block: impl FnMut(&[glam::Vec3; EQUATION_BLOCK], usize) -> bool,
) -> bool {
    let (whole, rest) = points.as_chunks::<EQUATION_BLOCK>();
    if !whole.iter().all(|b| block(b, EQUATION_BLOCK)) {
        return false;
    }
    let Some(&first) = rest.first() else { return true };
    let mut last = [first; EQUATION_BLOCK];
    last[..rest.len()].copy_from_slice(rest);
    block(&last, rest.len())
}

/// Largest number of damping increases tried per Levenberg-Marquardt iteration before giving up.
const MAX_DAMPING_TRIES: usize = 6;

/// Initial Levenberg-Marquardt damping (relative to the diagonal of `J^T J`): small, so a good
/// start takes plain Gauss-Newton steps.
const INITIAL_DAMPING: f64 = 1e-6;

/// Relative decrease of the residual sum of squares below which the iteration stops: at 1e-6
/// the parameters move by about a thousandth of their noise-level uncertainty per step.
const CONVERGED_RELATIVE_DECREASE: f64 = 1e-6;

/// Levenberg-Marquardt (Marquardt 1963) over a parameterisation `P`: `equations(p)` builds the
/// normal equations at `p` (`None` when `p` is unusable), `apply(p, delta)` moves `p` by a step.
/// Runs at most `iterations` accepted steps and returns the best parameters reached (the start
/// when no step lowers the residual sum of squares); `None` only when `equations(initial)` fails.
pub(crate) fn levenberg_marquardt<const N: usize, P: Copy>(
    initial: P,
    iterations: usize,
    equations: impl Fn(&P) -> Option<NormalEquations<N>>,
    apply: impl Fn(&P, [f64; N]) -> Option<P>,
) -> Option<P> {
    let mut p = initial;
    let mut ne = equations(&p)?;
    let mut lambda = INITIAL_DAMPING;
    for _ in 0..iterations {
        let mut accepted = false;
        for _ in 0..MAX_DAMPING_TRIES {
            let Some(delta) = ne.step(lambda) else {
                lambda *= 10.0;
                continue;
            };
            let Some(candidate) = apply(&p, delta) else {
                lambda *= 10.0;
                continue;
            };
            match equations(&candidate) {
                Some(next) if next.count() == ne.count() && next.rss() <= ne.rss() => {
                    let decrease = ne.rss() - next.rss();
                    let done = decrease <= CONVERGED_RELATIVE_DECREASE * ne.rss();
                    p = candidate;
                    ne = next;
                    lambda = (lambda * 0.1).max(1e-12);
                    accepted = !done;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !accepted {
            break;
        }
    }
    Some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_pivoting_system_and_refuses_singular_ones() {
        // The first pivot is zero, so this needs a row swap.
        let a = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        let x_true = [1.0, -2.0, 0.5];
        let b = std::array::from_fn(|r| (0..3).map(|c| a[r][c] * x_true[c]).sum());
        let x = solve(a, b).unwrap();
        for k in 0..3 {
            assert!((x[k] - x_true[k]).abs() < 1e-12);
        }
        assert!(solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 2.0]).is_none());
        assert!(solve([[f64::NAN, 0.0], [0.0, 1.0]], [1.0, 2.0]).is_none());
        assert!(solve([[0.0; 2]; 2], [0.0, 0.0]).is_none());
    }

    #[test]
    fn normal_equations_fit_a_line() {
        // r = a x + b - y for y = 2x + 1: the step from (0, 0) lands on (2, 1).
        let mut ne = NormalEquations::<2>::new();
        for i in 0..10 {
            let x = f64::from(i);
            ne.add([x, 1.0], -(2.0 * x + 1.0));
        }
        let d = ne.step(0.0).unwrap();
        assert!((d[0] - 2.0).abs() < 1e-9 && (d[1] - 1.0).abs() < 1e-9);
        assert_eq!(ne.count(), 10);
        assert!(ne.rss() > 0.0);
    }

    #[test]
    fn levenberg_marquardt_finds_a_square_root() {
        // Minimise (x^2 - 2)^2 from x = 1: one residual r = x^2 - 2, dr/dx = 2x.
        let equations = |x: &f64| {
            let mut ne = NormalEquations::<1>::new();
            ne.add([2.0 * x], x * x - 2.0);
            Some(ne)
        };
        let x = levenberg_marquardt(1.0f64, 50, equations, |x, d| Some(x + d[0])).unwrap();
        assert!((x - 2f64.sqrt()).abs() < 1e-6, "x = {x}");
        // A step function that always fails leaves the start unchanged.
        let stay = levenberg_marquardt(1.0f64, 5, equations, |_, _| None).unwrap();
        assert!((stay - 1.0).abs() < 1e-15);
    }
}
