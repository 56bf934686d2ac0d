//! The few dense kernels the model needs, on faer views over slices of the flat parameter
//! and workspace buffers. Nothing here allocates.
//!
//! Weight matrices are stored column-major as `rows × cols` (`rows` = output size), so
//! `y = W x` is one faer matmul of a `rows × cols` view by a column.

use faer::linalg::matmul::matmul;
use faer::{Accum, ColMut, ColRef, MatMut, MatRef, Par};

/// Scalars the model runs in: `f32` for use, `f64` for finite-difference gradient checks.
pub trait Scalar:
    faer::traits::RealField + Copy + std::fmt::Debug + Send + Sync + Default + 'static
{
    fn from_f64(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn tanh(self) -> Self;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
}

macro_rules! scalar {
    ($t:ty) => {
        impl Scalar for $t {
            #[inline]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
        }
    };
}
scalar!(f32);
scalar!(f64);

/// `y = W x (+ y if accumulate)`, `W` being `y.len() × x.len()`.
///
/// # Panics
/// If `w.len() != y.len() * x.len()`.
#[track_caller]
#[inline]
pub fn matvec<T: Scalar>(y: &mut [T], w: &[T], x: &[T], accumulate: bool) {
    let (m, n) = (y.len(), x.len());
    let w = MatRef::from_column_major_slice(w, m, n);
    let acc = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(
        ColMut::from_slice_mut(y).as_mat_mut(),
        acc,
        w,
        ColRef::from_slice(x).as_mat(),
        T::from_f64(1.0),
        Par::Seq,
    );
}

/// `dx += Wᵀ dy`, `W` being `dy.len() × dx.len()`.
#[track_caller]
#[inline]
pub fn matvec_t_add<T: Scalar>(dx: &mut [T], w: &[T], dy: &[T]) {
    let (m, n) = (dy.len(), dx.len());
    let w = MatRef::from_column_major_slice(w, m, n);
    matmul(
        ColMut::from_slice_mut(dx).as_mat_mut(),
        Accum::Add,
        w.transpose(),
        ColRef::from_slice(dy).as_mat(),
        T::from_f64(1.0),
        Par::Seq,
    );
}

/// `gW += dy xᵀ`, `gW` being `dy.len() × x.len()`.
#[track_caller]
#[inline]
pub fn outer_add<T: Scalar>(gw: &mut [T], dy: &[T], x: &[T]) {
    let (m, n) = (dy.len(), x.len());
    let gw = MatMut::from_column_major_slice_mut(gw, m, n);
    matmul(
        gw,
        Accum::Add,
        ColRef::from_slice(dy).as_mat(),
        ColRef::from_slice(x).transpose().as_mat(),
        T::from_f64(1.0),
        Par::Seq,
    );
}

#[inline]
pub fn dot<T: Scalar>(a: &[T], b: &[T]) -> T {
    let mut s = T::from_f64(0.0);
    for (x, y) in a.iter().zip(b) {
        s += *x * *y;
    }
    s
}

#[inline]
pub fn add_assign<T: Scalar>(a: &mut [T], b: &[T]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += *y;
    }
}

#[inline]
pub fn tanh_inplace<T: Scalar>(a: &mut [T]) {
    for x in a {
        *x = x.tanh();
    }
}

/// In-place softmax, stable (subtracts the max first). Returns the log-sum-exp.
pub fn softmax_inplace<T: Scalar>(a: &mut [T]) -> T {
    let mut max = a[0];
    for &x in a.iter() {
        if x > max {
            max = x;
        }
    }
    let mut sum = T::from_f64(0.0);
    for x in a.iter_mut() {
        *x = (*x - max).exp();
        sum += *x;
    }
    for x in a.iter_mut() {
        *x /= sum;
    }
    max + sum.ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_naive_loops() {
        // W = [[1, 2, 3], [4, 5, 6]] column-major.
        let w = [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0];
        let x = [1.0, -1.0, 2.0];
        let mut y = [0.0; 2];
        matvec(&mut y, &w, &x, false);
        assert_eq!(y, [5.0, 11.0]);
        matvec(&mut y, &w, &x, true);
        assert_eq!(y, [10.0, 22.0]);
        let mut dx = [0.0; 3];
        matvec_t_add(&mut dx, &w, &[1.0, 1.0]);
        assert_eq!(dx, [5.0, 7.0, 9.0]);
        let mut g = [0.0; 6];
        outer_add(&mut g, &[1.0, 2.0], &x);
        assert_eq!(g, [1.0, 2.0, -1.0, -2.0, 2.0, 4.0]);
        let mut p = [1.0f64, 2.0, 3.0];
        let lse = softmax_inplace(&mut p);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((lse - (1f64.exp() + 2f64.exp() + 3f64.exp()).ln()).abs() < 1e-12);
    }
}
