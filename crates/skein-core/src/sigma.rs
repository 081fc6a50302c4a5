//! # σ-norm and bump function
//!
//! docs/model.md §5, the paper's eq. 11–12 (after Olfati-Saber 2006):
//!
//! ```text
//! ‖z‖_σ   = ( sqrt(1 + σ|z|²) − 1 ) / σ,        σ > 0
//! σ_ε(z)  = ∇‖z‖_σ = z / sqrt(1 + σ|z|²)
//! ρ_h(s)  = 1                                   0 ≤ s < h
//!         = ½ (1 + cos(π (s − h) / (1 − h)))    h ≤ s ≤ 1
//!         = 0                                   otherwise
//! ```
//!
//! The σ-norm is differentiable everywhere (unlike `|z|`), which keeps the
//! potentials smooth at `z = 0`. The bump function `ρ_h` takes the potential
//! smoothly to zero at the interaction range; `h` is a **\[choice\]**, default
//! 0.2 (Olfati-Saber's value).
//!
//! ## References
//! - R. Olfati-Saber, "Flocking for multi-agent dynamic systems: algorithms and
//!   theory", IEEE Trans. Automatic Control 51(3) (2006) 401–420,
//!   doi:10.1109/TAC.2005.864190.

use crate::math::Vector;
use std::f64::consts::PI;

/// `‖s‖_σ` of a Euclidean length `s ≥ 0`: `(sqrt(1 + σ s²) − 1) / σ`.
///
/// Computed as `s² / (sqrt(1 + σ s²) + 1)`, the same value without the
/// cancellation of the textbook form at small `s`.
#[inline(always)]
pub fn sigma_norm_of_length(s: f64, sigma: f64) -> f64 {
    sigma_norm_of_squared(s * s, sigma)
}

/// `‖z‖_σ` from `|z|²`.
#[inline(always)]
pub fn sigma_norm_of_squared(z2: f64, sigma: f64) -> f64 {
    z2 / ((1.0 + sigma * z2).sqrt() + 1.0)
}

/// `‖z‖_σ = (sqrt(1 + σ|z|²) − 1) / σ` (eq. 11).
#[inline(always)]
pub fn sigma_norm<const D: usize>(z: &Vector<D>, sigma: f64) -> f64 {
    sigma_norm_of_squared(z.norm_squared(), sigma)
}

/// The Euclidean length whose σ-norm is `n ≥ 0`: the inverse of
/// [`sigma_norm_of_length`], `s = sqrt(n (σ n + 2))`.
#[inline]
pub fn length_of_sigma_norm(n: f64, sigma: f64) -> f64 {
    (n * (sigma * n + 2.0)).sqrt()
}

/// `σ_ε(z) = z / sqrt(1 + σ|z|²)`, the gradient of the σ-norm.
#[inline(always)]
pub fn sigma_grad<const D: usize>(z: &Vector<D>, sigma: f64) -> Vector<D> {
    z / (1.0 + sigma * z.norm_squared()).sqrt()
}

/// The bump function `ρ_h(s)` of eq. 12 (`0 < h < 1`).
#[inline(always)]
pub fn bump(s: f64, h: f64) -> f64 {
    if (0.0..h).contains(&s) {
        1.0
    } else if (h..=1.0).contains(&s) {
        0.5 * (1.0 + cos_0_pi(PI * (s - h) / (1.0 - h)))
    } else {
        0.0
    }
}

/// `cos θ` for `θ ∈ [0, π]`, as `sin φ` with `φ = π/2 − θ ∈ [−π/2, π/2]`
/// by its Taylor polynomial to `φ²³` (truncation below 1e-18): within 2 ulp
/// of the correctly rounded value, several times faster than a general
/// `cos` (no range reduction), and the same bits on every platform (plain
/// IEEE multiply and add, no FMA). The bump function is the hot spot of the
/// right-hand side for dense swarms.
#[inline(always)]
pub fn cos_0_pi(theta: f64) -> f64 {
    // 1/(2k+1)! with alternating signs, k = 0..=11.
    const C: [f64; 12] = [
        1.0,
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 355_687_428_096_000.0,
        -1.0 / 121_645_100_408_832_000.0,
        1.0 / 51_090_942_171_709_440_000.0,
        -1.0 / 25_852_016_738_884_976_640_000.0,
    ];
    // π/2 as a sum of two doubles keeps φ accurate near θ = π/2.
    const HALF_PI_HI: f64 = std::f64::consts::FRAC_PI_2;
    const HALF_PI_LO: f64 = 6.123_233_995_736_766e-17;
    let phi = (HALF_PI_HI - theta) + HALF_PI_LO;
    let p2 = phi * phi;
    let mut acc = C[11];
    for c in C[..11].iter().rev() {
        acc = acc * p2 + c;
    }
    acc * phi
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn sigma_norm_matches_hand_values() {
        // ‖(3,4)‖_1 = sqrt(26) − 1; ‖1‖_1 = √2 − 1; ‖2‖_0.5 = (sqrt(3) − 1)/0.5.
        let z = Vector::<2>::new(3.0, 4.0);
        assert_relative_eq!(sigma_norm(&z, 1.0), 26f64.sqrt() - 1.0, max_relative = 1e-15);
        assert_relative_eq!(sigma_norm_of_length(1.0, 1.0), 2f64.sqrt() - 1.0, max_relative = 1e-15);
        assert_relative_eq!(sigma_norm_of_length(2.0, 0.5), (3f64.sqrt() - 1.0) / 0.5, max_relative = 1e-15);
        // Small z: ‖z‖_σ ≈ |z|²/2 − σ|z|⁴/8, where the textbook form loses all digits.
        let s: f64 = 1e-9;
        assert_relative_eq!(sigma_norm_of_length(s, 1.0), s * s / 2.0, max_relative = 1e-12);
    }

    #[test]
    fn sigma_norm_inverse_round_trips() {
        for &(s, sigma) in &[(0.0, 1.0), (0.3, 1.0), (10.0, 1.0), (2.5, 0.1), (7.0, 3.0)] {
            let n = sigma_norm_of_length(s, sigma);
            assert_relative_eq!(length_of_sigma_norm(n, sigma), s, epsilon = 1e-14, max_relative = 1e-13);
        }
    }

    #[test]
    fn sigma_grad_is_the_gradient() {
        let z = Vector::<3>::new(0.7, -1.3, 2.1);
        let sigma = 0.8;
        let g = sigma_grad(&z, sigma);
        let eps = 1e-6;
        for k in 0..3 {
            let mut zp = z;
            let mut zm = z;
            zp[k] += eps;
            zm[k] -= eps;
            let fd = (sigma_norm(&zp, sigma) - sigma_norm(&zm, sigma)) / (2.0 * eps);
            assert_relative_eq!(g[k], fd, max_relative = 1e-8);
        }
        // Hand value: σ_ε((3,4)) at σ = 1 is (3,4)/sqrt(26).
        let g = sigma_grad(&Vector::<2>::new(3.0, 4.0), 1.0);
        assert_relative_eq!(g[0], 3.0 / 26f64.sqrt(), max_relative = 1e-15);
        assert_relative_eq!(g[1], 4.0 / 26f64.sqrt(), max_relative = 1e-15);
    }

    #[test]
    fn polynomial_cosine_matches_the_library_on_0_pi() {
        let mut worst: f64 = 0.0;
        for k in 0..=200_000 {
            let t = PI * k as f64 / 200_000.0;
            worst = worst.max((cos_0_pi(t) - t.cos()).abs());
        }
        assert!(worst < 4e-16, "{worst:e}");
        assert_eq!(cos_0_pi(0.0), 1.0);
        assert!((cos_0_pi(PI) + 1.0).abs() < 2.3e-16);
        assert!(cos_0_pi(PI / 2.0).abs() < 1e-16);
    }

    #[test]
    fn bump_matches_hand_values() {
        let h = 0.2;
        assert_eq!(bump(0.0, h), 1.0);
        assert_eq!(bump(0.19, h), 1.0);
        assert_relative_eq!(bump(0.2, h), 1.0, max_relative = 1e-15);
        // Midpoint of [h, 1]: cos(π/2) = 0, so ρ = 1/2.
        assert_relative_eq!(bump(0.6, h), 0.5, max_relative = 1e-14);
        // s = h + (1−h)/3: ½(1 + cos(π/3)) = 3/4.
        assert_relative_eq!(bump(0.2 + 0.8 / 3.0, h), 0.75, max_relative = 1e-14);
        assert!(bump(1.0, h).abs() < 1e-16);
        assert_eq!(bump(1.0001, h), 0.0);
        assert_eq!(bump(-0.1, h), 0.0);
    }
}
