//! # Vector aliases
//!
//! One dimension type parameter `const D: usize` (2 or 3, docs/model.md §4) runs
//! through the crate; this module names the types it is used with and the
//! flat-array views of the state.
//!
//! The state of `N` agents is one flat slice `y = [x_1 … x_N, v_1 … v_N]`,
//! positions first (`N·D` numbers), then velocities: the `[q; p]` layout the
//! symplectic integrator needs.

use nalgebra::SVector;

/// A point or direction in `R^D`.
pub type Vector<const D: usize> = SVector<f64, D>;

/// The `i`-th `D`-vector of a flat slice.
#[inline(always)]
pub fn vector_at<const D: usize>(flat: &[f64], i: usize) -> Vector<D> {
    Vector::<D>::from_column_slice(&flat[i * D..(i + 1) * D])
}

/// Writes `v` as the `i`-th `D`-vector of a flat slice.
#[inline(always)]
pub fn set_vector_at<const D: usize>(flat: &mut [f64], i: usize, v: &Vector<D>) {
    flat[i * D..(i + 1) * D].copy_from_slice(v.as_slice());
}

/// Splits a state `y = [x; v]` of `n` agents into positions and velocities.
#[inline(always)]
pub fn split_state(y: &[f64], n: usize, d: usize) -> (&[f64], &[f64]) {
    y.split_at(n * d)
}
