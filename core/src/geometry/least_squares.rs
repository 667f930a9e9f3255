//! Linear least squares min ‖J x − b‖ over a stream of rows, in `f32`.
//!
//! Each row is rotated into an upper-triangular R and its right-hand side by Givens rotations
//! (Golub & Van Loan, *Matrix Computations*, 4th ed., 5.1.8 and 5.2.5): the solution is that
//! of R x = Qᵀb by back substitution. Unlike the normal equations JᵀJ x = Jᵀb, whose condition
//! is that of J squared, it loses only as many digits as J's condition, which is what lets a
//! Gauss–Newton step of a fit to a small patch of a surface be solved in single precision. No
//! row is stored: the memory is N² + N numbers whatever the rows' count.
//!
//! Nothing here panics; a problem whose rows do not determine x gives `None`.
//!
//! ```
//! use gpmp_core::geometry::least_squares::LeastSquares;
//! // y = 2 x + 1 through three points.
//! let mut ls = LeastSquares::<2>::new();
//! for (x, y) in [(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)] {
//!     ls.add(&[x, 1.0], y);
//! }
//! let [a, b] = ls.solve().unwrap();
//! assert!((a - 2.0).abs() < 1e-6 && (b - 1.0).abs() < 1e-6);
//! ```

/// The triangular factor of the rows seen so far (see the [module](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeastSquares<const N: usize> {
    /// R, row-major; below the diagonal stays 0.
    r: [[f32; N]; N],
    /// Qᵀb's first N entries.
    qtb: [f32; N],
    /// Rows added.
    rows: u32,
}

impl<const N: usize> Default for LeastSquares<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> LeastSquares<N> {
    /// No rows yet.
    pub const fn new() -> Self {
        Self {
            r: [[0.0; N]; N],
            qtb: [0.0; N],
            rows: 0,
        }
    }

    /// Rows added.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// Adds the equation `row · x = rhs`. A row or right-hand side that is not finite is not
    /// added, and `false` says so.
    pub fn add(&mut self, row: &[f32; N], rhs: f32) -> bool {
        if !(rhs.is_finite() && row.iter().all(|v| v.is_finite())) {
            return false;
        }
        let (mut a, mut b) = (*row, rhs);
        for k in 0..N {
            if a[k] == 0.0 {
                continue;
            }
            let rk = self.r[k][k];
            // hypot(rk, a[k]) without its scaling, unless the squares overflow.
            let mut h = libm::sqrtf(rk * rk + a[k] * a[k]);
            if !h.is_finite() {
                h = libm::hypotf(rk, a[k]);
            }
            let inv = 1.0 / h;
            let (c, s) = (rk * inv, a[k] * inv);
            for j in k..N {
                let (x, y) = (self.r[k][j], a[j]);
                self.r[k][j] = c * x + s * y;
                a[j] = c * y - s * x;
            }
            let (x, y) = (self.qtb[k], b);
            self.qtb[k] = c * x + s * y;
            b = c * y - s * x;
        }
        self.rows = self.rows.saturating_add(1);
        true
    }

    /// The x that minimises ‖J x − b‖, or `None` where R's diagonal holds a pivot below
    /// `1e-6` of its largest (the rows leave a direction of x undetermined).
    pub fn solve(&self) -> Option<[f32; N]> {
        let big = (0..N).map(|k| self.r[k][k].abs()).fold(0.0, f32::max);
        if !(big > 0.0 && big.is_finite()) {
            return None;
        }
        let mut x = [0.0; N];
        for k in (0..N).rev() {
            let d = self.r[k][k];
            if d.abs() <= 1e-6 * big {
                return None;
            }
            let mut s = self.qtb[k];
            for j in k + 1..N {
                s -= self.r[k][j] * x[j];
            }
            x[k] = s / d;
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::{RngCore, SeedableRng};

    /// The straightforward solution it stands in for: the normal equations, solved by LU.
    fn normal_equations(rows: &[([f32; 4], f32)]) -> Option<[f32; 4]> {
        let (mut jtj, mut jtb) = (
            nalgebra::Matrix4::<f32>::zeros(),
            nalgebra::Vector4::zeros(),
        );
        for (r, b) in rows {
            let v = nalgebra::Vector4::from(*r);
            jtj += v * v.transpose();
            jtb += v * *b;
        }
        jtj.lu().solve(&jtb).map(|x| [x[0], x[1], x[2], x[3]])
    }

    #[test]
    fn agrees_with_the_normal_equations_on_random_well_posed_problems() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut u = || (rng.next_u32() as f32 / u32::MAX as f32) * 2.0 - 1.0;
        for trial in 0..200 {
            let n = 6 + trial % 50;
            let rows: [([f32; 4], f32); 64] = core::array::from_fn(|_| {
                let r = [u(), u(), u(), u()];
                (r, u())
            });
            let rows = &rows[..n];
            let mut ls = LeastSquares::<4>::new();
            for (r, b) in rows {
                assert!(ls.add(r, *b));
            }
            assert_eq!(ls.rows(), n as u32);
            let (Some(a), Some(b)) = (ls.solve(), normal_equations(rows)) else {
                continue;
            };
            for k in 0..4 {
                assert!(
                    (a[k] - b[k]).abs() < 1e-3 * (1.0 + b[k].abs()),
                    "{a:?} {b:?}"
                );
            }
        }
    }

    /// Rows that leave a direction free, and rows that are not numbers, give no solution.
    #[test]
    fn an_undetermined_or_bad_problem_has_no_solution() {
        let mut ls = LeastSquares::<3>::new();
        assert_eq!(ls.solve(), None);
        ls.add(&[1.0, 0.0, 0.0], 1.0);
        ls.add(&[0.0, 1.0, 0.0], 1.0);
        ls.add(&[1.0, 1.0, 0.0], 2.0);
        assert_eq!(ls.solve(), None);
        assert!(!ls.add(&[f32::NAN, 0.0, 1.0], 1.0));
        assert!(!ls.add(&[0.0, 0.0, 1.0], f32::INFINITY));
        assert_eq!(ls.rows(), 3);
        ls.add(&[0.0, 0.0, 2.0], 1.0);
        let x = ls.solve().unwrap();
        assert!((x[0] - 1.0).abs() < 1e-6 && (x[1] - 1.0).abs() < 1e-6);
        assert!((x[2] - 0.5).abs() < 1e-6);
    }

    /// Where the normal equations lose the answer in single precision, the rotations keep it:
    /// a line fitted to points far from the origin along x.
    #[test]
    fn keeps_the_digits_the_normal_equations_lose() {
        let mut ls = LeastSquares::<2>::new();
        let (mut jtj, mut jtb) = (
            nalgebra::Matrix2::<f32>::zeros(),
            nalgebra::Vector2::zeros(),
        );
        for i in 0..21 {
            let x = 30.0 + i as f32 * 0.05;
            let y = 0.5 * x - 20.0;
            ls.add(&[x, 1.0], y);
            let v = nalgebra::Vector2::new(x, 1.0);
            jtj += v * v.transpose();
            jtb += v * y;
        }
        let [a, b] = ls.solve().unwrap();
        let ne = jtj.lu().solve(&jtb).unwrap_or_default();
        let (qr_err, ne_err) = ((a - 0.5).abs(), (ne[0] - 0.5).abs());
        assert!(qr_err < 1e-4 && (b + 20.0).abs() < 1e-2, "{a} {b}");
        assert!(
            ne_err > 10.0 * qr_err,
            "normal equations {ne:?}, rotations {a} {b}"
        );
    }
}
