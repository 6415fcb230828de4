//! Small fixed-size linear algebra: the joint-space types, and what the core needs beyond
//! nalgebra's no_std surface: the matrix exponential (construction time only) and symmetric
//! helpers (step path, bounded).

use nalgebra::SMatrix;

/// Two-element column vector (joint space).
pub type Vector2 = nalgebra::Vector2<f64>;
/// 2x2 matrix (joint space).
pub type Matrix2 = nalgebra::Matrix2<f64>;

/// Matrix exponential `e^A` by scaling and squaring with a truncated Taylor series.
///
/// `A` is scaled by `2^-s` until its infinity norm is at most 1/2; 18 Taylor terms then bound the
/// truncation error below `0.5^19 / 19! ~ 1e-23` relative, far under f64 precision; `s` is capped
/// at 60 squarings. Runs at construction time only.
pub fn expm<const N: usize>(a: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let mut norm = 0.0_f64;
    for r in 0..N {
        let mut row = 0.0;
        for c in 0..N {
            row += libm::fabs(a.get((r, c)).copied().unwrap_or(0.0));
        }
        norm = norm.max(row);
    }
    let mut s = 0_u32;
    let mut scaled_norm = norm;
    while scaled_norm > 0.5 && s < 60 {
        scaled_norm *= 0.5;
        s += 1;
    }
    let scale = libm::pow(2.0, -(s as f64));
    let x = a * scale;
    let mut term = SMatrix::<f64, N, N>::identity();
    let mut sum = SMatrix::<f64, N, N>::identity();
    for k in 1..=18 {
        term = term * x / (k as f64);
        sum += term;
    }
    for _ in 0..s {
        sum = sum * sum;
    }
    sum
}

/// Replaces `P` by `(P + P^T) / 2`.
#[inline]
pub fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
    let t = p.transpose();
    *p = (*p + t) * 0.5;
}

/// Replaces `P` by `(P + P^T) / 2` (bit for bit as [`symmetrize`]: each pair of mirrored entries
/// is computed once, and the sum is the same in either order) and returns true when every entry
/// of the result is finite: one pass instead of two on the step path.
#[inline]
pub fn symmetrize_finite<const N: usize>(p: &mut SMatrix<f64, N, N>) -> bool {
    let mut finite = true;
    for r in 0..N {
        for c in r..N {
            let a = p.get((r, c)).copied().unwrap_or(0.0);
            let b = p.get((c, r)).copied().unwrap_or(0.0);
            let s = (a + b) * 0.5;
            finite &= s.is_finite();
            if let Some(v) = p.get_mut((r, c)) {
                *v = s;
            }
            if let Some(v) = p.get_mut((c, r)) {
                *v = s;
            }
        }
    }
    finite
}

/// True when every entry is finite.
#[inline]
pub fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|x| x.is_finite())
}

/// True when the symmetric matrix is positive definite (Cholesky succeeds). Bounded: N^3/6 flops.
pub fn is_positive_definite<const N: usize>(p: &SMatrix<f64, N, N>) -> bool {
    all_finite(p) && p.cholesky().is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_rotation_generator() {
        let w = 3.0;
        let a = Matrix2::new(0.0, -w, w, 0.0);
        let e = expm(&a);
        let want = Matrix2::new(libm::cos(w), -libm::sin(w), libm::sin(w), libm::cos(w));
        assert!((e - want).abs().max() < 1e-13, "{e} vs {want}");
    }

    #[test]
    fn expm_of_diagonal_large_norm() {
        let a = Matrix2::new(-250.0, 0.0, 0.0, 3.0);
        let e = expm(&a);
        assert!((e.m11 - libm::exp(-250.0)).abs() < 1e-30);
        assert!((e.m22 / libm::exp(3.0) - 1.0).abs() < 1e-13);
    }
}
