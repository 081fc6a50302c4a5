//! # Graph spectra
//!
//! MODEL.md §2: the connectivity assumption holds iff `La = L + B` is
//! positive definite, `λ_min(La) > 0`; `λ_m = min_t λ_min(La(t))` is the
//! convergence-rate figure of Theorem 3. Dense symmetric eigenvalues here
//! (nalgebra's symmetric QR), for up to a few thousand agents.

use nalgebra::DMatrix;

/// Eigenvalues, ascending, of a symmetric `n×n` row-major matrix.
pub fn symmetric_eigenvalues(m: &[f64], n: usize) -> Vec<f64> {
    if n == 0 {
        return Vec::new();
    }
    let a = DMatrix::from_row_slice(n, n, m);
    let mut ev: Vec<f64> = a.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev
}

/// `λ_min` of a symmetric `n×n` row-major matrix (NaN for `n = 0`).
pub fn lambda_min(m: &[f64], n: usize) -> f64 {
    symmetric_eigenvalues(m, n).first().copied().unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::Topology;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    #[test]
    fn path_and_cycle_laplacians_have_known_spectra() {
        // Path P_n: λ_k = 2 − 2 cos(kπ/n); cycle C_n: λ_k = 2 − 2 cos(2kπ/n).
        let n = 7;
        let path: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        let t = Topology::fixed(n, &path).unwrap();
        let ev = symmetric_eigenvalues(&t.la_matrix(1.0, 0.0, |_| false), n);
        let mut want: Vec<f64> = (0..n).map(|k| 2.0 - 2.0 * (k as f64 * PI / n as f64).cos()).collect();
        want.sort_by(f64::total_cmp);
        for (a, b) in ev.iter().zip(&want) {
            assert_relative_eq!(a, b, epsilon = 1e-12);
        }
        let mut cycle = path.clone();
        cycle.push([n - 1, 0]);
        let t = Topology::fixed(n, &cycle).unwrap();
        let ev = symmetric_eigenvalues(&t.la_matrix(1.0, 0.0, |_| false), n);
        let mut want: Vec<f64> = (0..n).map(|k| 2.0 - 2.0 * (2.0 * k as f64 * PI / n as f64).cos()).collect();
        want.sort_by(f64::total_cmp);
        for (a, b) in ev.iter().zip(&want) {
            assert_relative_eq!(a, b, epsilon = 1e-12);
        }
    }

    #[test]
    fn leader_gain_makes_la_definite() {
        // Star on 4 agents, AA at the centre, a = 1, b = 1: La has λ_min > 0;
        // with the AA cut off from a leaf, λ_min = 0.
        let t = Topology::fixed(4, &[[0, 1], [0, 2], [0, 3]]).unwrap();
        assert!(lambda_min(&t.la_matrix(1.0, 1.0, |i| i == 0), 4) > 0.0);
        let t = Topology::fixed(4, &[[0, 1], [0, 2]]).unwrap();
        assert_relative_eq!(lambda_min(&t.la_matrix(1.0, 1.0, |i| i == 0), 4), 0.0, epsilon = 1e-14);
    }
}
