//! # Potentials
//!
//! docs/model.md §6, the paper's eq. 8–10. With `r_0 < r_1 < r_2` in σ-norm units
//! (`r_0 = ‖d_safe‖_σ`, `r_1 = ‖d_a‖_σ`, `r_2 = ‖range‖_σ`), the pairwise action
//! function is
//!
//! ```text
//! φ_a'(z) = k ( 1/(r_1 − r_0)² − 1/(z − r_0)² ) · ρ_h(z / r_2)    r_0 < z < r_2
//!         = 0                                                  z ≥ r_2
//! ```
//!
//! repulsive on `(r_0, r_1)`, zero at `r_1`, attractive on `(r_1, r_2)`. Its
//! potential is `φ_a(z) = −∫_z^{r_2} φ_a'(s) ds` (zero beyond range). Where
//! `ρ_h = 1` it has the closed form `F(z) − F(h r_2) − Q` with
//! `F(s) = k (s/(r_1 − r_0)² + 1/(s − r_0))` and `Q = ∫_{h r_2}^{r_2} φ_a'`;
//! on the bump interval it is integrated by 32-point Gauss–Legendre. Keeping
//! both constants makes φ_a continuous at `h r_2`, so the energy never jumps.
//!
//! **Collision guard** (docs/model.md §7, a **\[choice\]**): for
//! `z ≤ z_c = r_0 + ε (r_1 − r_0)` the action is held at `φ_a'(z_c)` (a capped
//! barrier) and the potential continues linearly with that slope, so the
//! system stays a gradient system and never produces NaN. Default `ε = 0.01`.
//!
//! **Between alliances** (a **\[choice\]**) only the repulsive part acts:
//! `min(φ_a', 0)`, whose potential is `ψ(z) = φ_a(z) − φ_a(r_1)` for `z < r_1`
//! and 0 beyond.
//!
//! **The hot loop** ([`PairPotential::pair_weight`]) evaluates the whole pair
//! term `φ_a'(d) n_ij = w z` with `w = φ_a'(d)/s`, `s = sqrt(1 + σ|z|²)`, on
//! one square root and one division, and the bump as a minimax polynomial
//! (Horner's rule in fused multiply-adds); it agrees with
//! [`PairPotential::action`] to a few units in the last place.
//!
//! **Leader potential** (a **\[choice\]**): `"sigma"` (the paper's),
//! `φ_l(z) = ½ k_l z²` on `z = ‖e‖_σ`, quartic at its minimum; or
//! `"quadratic"`, `φ_l = ½ k_l |e|²` on the Euclidean error. The paper's `+10`
//! changes no force and is left out.
//!
//! ## References
//! - R. Olfati-Saber, "Flocking for multi-agent dynamic systems: algorithms and
//!   theory", IEEE TAC 51(3) (2006), doi:10.1109/TAC.2005.864190.
//! - G. H. Golub, J. H. Welsch, "Calculation of Gauss quadrature rules",
//!   Math. Comp. 23 (1969) 221–230, doi:10.1090/S0025-5718-69-99647-1.

use crate::error::ModelError;
use crate::math::Vector;
use crate::sigma::{bump, sigma_grad, sigma_norm, sigma_norm_of_length};

/// Number of Gauss–Legendre points used on the bump interval.
pub const QUADRATURE_POINTS: usize = 32;

/// Intervals of the table of φ_a on the bump interval `[h r_2, r_2]`.
pub const BUMP_TABLE: usize = 4096;

/// Default collision-cap fraction `ε` of `z_c = r_0 + ε (r_1 − r_0)`.
pub const DEFAULT_CAP_EPSILON: f64 = 0.01;

/// Default bump parameter `h = 0.2` (Olfati-Saber 2006).
pub const DEFAULT_H: f64 = 0.2;

/// `ρ_h` on the bump interval as `½ + u Σ_k c_k u^{2k}` with
/// `u = ½ − t ∈ [−½, ½]`, `t = (z/r_2 − h)/(1 − h)`: the minimax odd
/// polynomial of degree 15 of `½ sin(π u) = ½ (1 + cos(π t)) − ½` (Remez
/// exchange in 50-digit arithmetic, levelled error 4.5e-17; 2.4e-16 at
/// most with its double Horner evaluation against the exact bump, on
/// 200,001 points of `[0, 1]`). Evaluated by [`bump_sum`] (Estrin's
/// scheme, fused multiply-adds: the same bits on every platform), within
/// 4e-16 of the bump (tested).
const BUMP_POLY: [f64; 8] = [
    1.570796326794895,
    -2.5838563900246925,
    1.2750820199222859,
    -0.2996322642479279,
    0.041072937798232595,
    -0.0036851737345304967,
    0.00023297103444693562,
    -1.0542844888713528e-05,
];

/// The pairwise potential `φ_a` and its action function `φ_a'` (eq. 8–10).
#[derive(Debug, Clone)]
pub struct PairPotential {
    /// Gain `k`.
    pub k: f64,
    /// σ of the σ-norm.
    pub sigma: f64,
    /// Bump parameter `h ∈ (0, 1)`.
    pub h: f64,
    /// Safety distance in σ-norm, `r_0 = ‖d_safe‖_σ`.
    pub r0: f64,
    /// Desired spacing in σ-norm, `r_1 = ‖d_a‖_σ`.
    pub r1: f64,
    /// Interaction range in σ-norm, `r_2 = ‖range‖_σ`.
    pub r2: f64,
    /// Euclidean interaction range (`range`), for cheap range tests.
    pub range: f64,
    /// Euclidean safety distance (`d_safe`): a pair at or below it has collided.
    pub d_safe: f64,
    /// Collision-cap fraction `ε`.
    pub cap_epsilon: f64,
    /// `1/(r_1 − r_0)²`.
    a2: f64,
    /// `1/r_2`.
    inv_r2: f64,
    /// `1/(1 − h)`.
    inv_bump: f64,
    z_cap: f64,
    /// `z_c − r_0 > 0`.
    cap_gap: f64,
    /// `h r_2`.
    h_r2: f64,
    /// `½ + h/(1 − h)` and `1/(r_2 (1 − h))`: `u = ½ − t = bump_u0 − z bump_u1`.
    bump_u0: f64,
    bump_u1: f64,
    action_cap: f64,
    potential_cap: f64,
    potential_r1: f64,
    f_hr2: f64,
    q: f64,
    /// `G_m = −∫_{s_m}^{r_2} φ_a'` at [`BUMP_TABLE`] + 1 equidistant nodes
    /// `s_m` of `[h r_2, r_2]` (each interval by Gauss–Legendre), for cubic
    /// Hermite interpolation of φ_a on the bump interval.
    table: Vec<f64>,
    /// `φ_a'(s_m) Δ` at the same nodes (`Δ` their spacing): the Hermite
    /// slopes, evaluated once instead of twice per pair and sample.
    slopes: Vec<f64>,
    nodes: [f64; QUADRATURE_POINTS],
    weights: [f64; QUADRATURE_POINTS],
}

fn finite(name: &'static str, value: f64) -> Result<f64, ModelError> {
    if value.is_finite() { Ok(value) } else { Err(ModelError::NotFinite { name, value }) }
}

fn positive(name: &'static str, value: f64) -> Result<f64, ModelError> {
    finite(name, value)?;
    if value > 0.0 { Ok(value) } else { Err(ModelError::OutOfRange { name, value, expected: "> 0" }) }
}

impl PairPotential {
    /// The desired spacing `d_a` (Euclidean) of this potential.
    pub fn spacing(&self) -> f64 {
        crate::sigma::length_of_sigma_norm(self.r1, self.sigma)
    }

    /// The same potential with the desired spacing `d_a` (Euclidean) changed.
    pub fn with_spacing(&self, d_a: f64) -> Result<Self, ModelError> {
        Self::new(self.k, self.sigma, self.h, self.d_safe, d_a, self.range, self.cap_epsilon)
    }

    /// Builds the potential from Euclidean lengths, converting them to σ-norm
    /// as the paper does (`r_1 = ‖d_a‖_σ`).
    ///
    /// Requires `k, σ > 0`, `0 < h < 1`, `0 ≤ d_safe < d_a < range`,
    /// `0 < ε < 1` and `h r_2 > z_c` (the bump must start beyond the cap).
    pub fn new(
        k: f64,
        sigma: f64,
        h: f64,
        d_safe: f64,
        d_a: f64,
        range: f64,
        cap_epsilon: f64,
    ) -> Result<Self, ModelError> {
        positive("potential.k", k)?;
        positive("potential.sigma", sigma)?;
        finite("potential.h", h)?;
        if !(h > 0.0 && h < 1.0) {
            return Err(ModelError::OutOfRange { name: "potential.h", value: h, expected: "in (0, 1)" });
        }
        finite("potential.d_safe", d_safe)?;
        finite("potential.d_a", d_a)?;
        finite("potential.range", range)?;
        if !(0.0 <= d_safe && d_safe < d_a && d_a < range) {
            return Err(ModelError::Order {
                expected: "0 <= potential.d_safe < potential.d_a < potential.range",
                found: format!("d_safe = {d_safe}, d_a = {d_a}, range = {range}"),
            });
        }
        finite("potential.collision_cap", cap_epsilon)?;
        if !(cap_epsilon > 0.0 && cap_epsilon < 1.0) {
            return Err(ModelError::OutOfRange {
                name: "potential.collision_cap",
                value: cap_epsilon,
                expected: "in (0, 1)",
            });
        }
        let r0 = sigma_norm_of_length(d_safe, sigma);
        let r1 = sigma_norm_of_length(d_a, sigma);
        let r2 = sigma_norm_of_length(range, sigma);
        let z_cap = r0 + cap_epsilon * (r1 - r0);
        if h * r2 <= z_cap {
            return Err(ModelError::Order {
                expected: "h·‖range‖_σ above the collision cap r_0 + ε(r_1 − r_0)",
                found: format!("h·r_2 = {}, cap = {z_cap}", h * r2),
            });
        }
        let (nodes, weights) = gauss_legendre();
        let mut p = PairPotential {
            k,
            sigma,
            h,
            r0,
            r1,
            r2,
            range,
            d_safe,
            cap_epsilon,
            a2: 1.0 / ((r1 - r0) * (r1 - r0)),
            inv_r2: 1.0 / r2,
            inv_bump: 1.0 / (1.0 - h),
            z_cap,
            cap_gap: z_cap - r0,
            h_r2: h * r2,
            bump_u0: 0.5 + h / (1.0 - h),
            bump_u1: 1.0 / (r2 * (1.0 - h)),
            action_cap: 0.0,
            potential_cap: 0.0,
            potential_r1: 0.0,
            f_hr2: 0.0,
            q: 0.0,
            table: Vec::new(),
            slopes: Vec::new(),
            nodes,
            weights,
        };
        p.action_cap = p.raw_action(z_cap);
        p.f_hr2 = p.antiderivative(h * r2);
        // Cumulative integral from r_2 down to h r_2, interval by interval.
        let step = (r2 - h * r2) / BUMP_TABLE as f64;
        let mut table = vec![0.0; BUMP_TABLE + 1];
        for m in (0..BUMP_TABLE).rev() {
            let a = h * r2 + m as f64 * step;
            table[m] = table[m + 1] - p.quadrature(a, a + step);
        }
        p.q = -table[0];
        p.table = table;
        p.slopes = (0..=BUMP_TABLE).map(|m| p.raw_action(h * r2 + m as f64 * step) * step).collect();
        p.potential_cap = p.raw_potential(z_cap);
        p.potential_r1 = p.raw_potential(r1);
        Ok(p)
    }

    /// The cap point `z_c = r_0 + ε (r_1 − r_0)` of the collision guard.
    pub fn z_cap(&self) -> f64 {
        self.z_cap
    }

    /// `φ_a(r_1)`, the minimum of the potential.
    pub fn potential_min(&self) -> f64 {
        self.potential_r1
    }

    /// `φ_a'(z)` without the collision guard, for `z > r_0`.
    #[inline(always)]
    fn raw_action(&self, z: f64) -> f64 {
        if z >= self.r2 {
            return 0.0;
        }
        let b = 1.0 / (z - self.r0);
        let f = self.k * (self.a2 - b * b);
        if z < self.h * self.r2 { f } else { f * bump(z / self.r2, self.h) }
    }

    /// `F(s) = k (s/(r_1 − r_0)² + 1/(s − r_0))`, an antiderivative of φ_a' where ρ_h = 1.
    fn antiderivative(&self, s: f64) -> f64 {
        let a = 1.0 / (self.r1 - self.r0);
        self.k * (s * a * a + 1.0 / (s - self.r0))
    }

    /// `∫_a^b φ_a'(s) ds` by Gauss–Legendre (`a, b ≥ h r_2` in use).
    fn quadrature(&self, a: f64, b: f64) -> f64 {
        let mid = 0.5 * (a + b);
        let half = 0.5 * (b - a);
        let mut sum = 0.0;
        for (x, w) in self.nodes.iter().zip(&self.weights) {
            sum += w * self.raw_action(mid + half * x);
        }
        sum * half
    }

    /// `φ_a(z) = −∫_z^{r_2} φ_a'` without the collision guard, for `z > r_0`.
    fn raw_potential(&self, z: f64) -> f64 {
        let hr2 = self.h * self.r2;
        if z >= self.r2 {
            0.0
        } else if z < hr2 {
            self.antiderivative(z) - self.f_hr2 - self.q
        } else {
            self.bump_potential(z)
        }
    }

    /// φ_a on `[h r_2, r_2)` by cubic Hermite interpolation of the table,
    /// with the exact slopes φ_a' at the nodes (tabulated): error O(Δ⁴ max|φ_a⁗|),
    /// below 1e-12 of |φ_a(r_1)| for the tested parameters.
    fn bump_potential(&self, z: f64) -> f64 {
        let a = self.h * self.r2;
        let step = (self.r2 - a) / BUMP_TABLE as f64;
        let u = ((z - a) / step).clamp(0.0, BUMP_TABLE as f64);
        let m = (u.floor() as usize).min(BUMP_TABLE - 1);
        let t = u - m as f64;
        let (g0, g1) = (self.table[m], self.table[m + 1]);
        let (d0, d1) = (self.slopes[m], self.slopes[m + 1]);
        let (t2, t3) = (t * t, t * t * t);
        g0 * (2.0 * t3 - 3.0 * t2 + 1.0) + d0 * (t3 - 2.0 * t2 + t) + g1 * (-2.0 * t3 + 3.0 * t2) + d1 * (t3 - t2)
    }

    /// The action function `φ_a'(z)` with the collision guard: `φ_a'(z_c)` for `z ≤ z_c`.
    #[inline(always)]
    pub fn action(&self, z: f64) -> f64 {
        if z <= self.z_cap { self.action_cap } else { self.raw_action(z) }
    }

    /// [`PairPotential::action`] for `z < r_2` without branches (the cap by
    /// `max`, the bump by selects), for the hot loop; the same value to
    /// rounding, and exactly the same below `h r_2`.
    #[inline(always)]
    pub fn action_branchless(&self, z: f64) -> f64 {
        let zc = z.max(self.z_cap);
        let b = 1.0 / (zc - self.r0);
        let f = self.k * (self.a2 - b * b);
        let t = ((zc * self.inv_r2 - self.h) * self.inv_bump).clamp(0.0, 1.0);
        let rho = 0.5 * (1.0 + crate::sigma::cos_0_pi(std::f64::consts::PI * t));
        let rho = if zc < self.h * self.r2 { 1.0 } else { rho };
        if z < self.r2 { f * rho } else { 0.0 }
    }

    /// The weight `w = φ_a'(d)/s` of the pair term `φ_a'(d) n_ij = w z` of a
    /// pair at relative position `z` with `|z|² = z2 < range²`, where
    /// `s = sqrt(1 + σ|z|²)` and `d = ‖z‖_σ = |z|²/(s + 1)`: the hot loop of
    /// the right-hand side, branch-free, with one square root and two
    /// divisions. With `q = s + 1`, `p = s q` and
    /// `m = max(z2 − r_0 q, (z_c − r_0) q) = q (max(d, z_c) − r_0)`, the
    /// reciprocal `1/(p m)` gives `1/s` and `1/(max(d, z_c) − r_0)`; `d`
    /// has its own division, so that the bump, a minimax polynomial
    /// (`bump_sum`, by Estrin's scheme), need not wait for the reciprocal.
    /// Products that are added at once are fused (`f64::mul_add`, one
    /// rounding, the same bits at every SIMD width;
    /// `pair_weights_avx2` is the same operations on four
    /// lanes). Agrees with `action(d)/s` to a few units in the last place
    /// (tested), the collision cap included.
    #[inline(always)]
    pub fn pair_weight(&self, z2: f64) -> f64 {
        let s = self.sigma.mul_add(z2, 1.0).sqrt();
        let q = s + 1.0;
        let p = s * q;
        let m = select_max((-self.r0).mul_add(q, z2), self.cap_gap * q);
        let r = 1.0 / (p * m);
        let inv_s = q * (r * m);
        let d = z2 / q;
        let zc = select_max(d, self.z_cap);
        let b = q * (p * r);
        let f = self.k * (-b).mul_add(b, self.a2);
        // u = ½ − t with t = (zc/r_2 − h)/(1 − h), clamped to [−½, ½].
        let u = select_max(select_min((-zc).mul_add(self.bump_u1, self.bump_u0), 0.5), -0.5);
        let rho = if zc < self.h_r2 { 1.0 } else { u.mul_add(bump_sum(u * u), 0.5) };
        let phi = if d < self.r2 { f * rho } else { 0.0 };
        phi * inv_s
    }

    /// `w[k] = min(pair_weight(z2[k]), clip[k])` for every `k` (a multiple
    /// of 4 of them), written for AVX2 four lanes at a time: each lane
    /// runs [`PairPotential::pair_weight`]'s operations in its order (the
    /// selects as `maxpd`, `minpd`, a blend and a mask, which pick as the
    /// scalar `if`s do, NaN included), so the bits are the same. The
    /// compiler does not vectorise the scalar form for AVX2 with the bump
    /// by Estrin's scheme.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(crate) fn pair_weights_avx2(&self, simd: pulp::x86::V3, z2: &[f64], clip: &[f64], w: &mut [f64]) {
        use pulp::cast;
        use std::arch::x86_64::{__m256d, _CMP_LT_OQ};
        let (avx, fma) = (simd.avx, simd.fma);
        let all = |v: f64| avx._mm256_set1_pd(v);
        let (one, half) = (all(1.0), all(0.5));
        let [c0, c1, c2, c3, c4, c5, c6, c7] = BUMP_POLY.map(all);
        let (z2s, clips, ws) = (z2.as_chunks::<4>().0, clip.as_chunks::<4>().0, w.as_chunks_mut::<4>().0);
        let root = |z2: __m256d| avx._mm256_sqrt_pd(fma._mm256_fmadd_pd(all(self.sigma), z2, one));
        let Some(first) = z2s.first() else { return };
        // Each group's square root is issued one group ahead, before the
        // operations that wait on the current one, so that the divider
        // works while they run: otherwise they fill the scheduler and the
        // next group's root waits behind them (docs/performance.md, the
        // eleventh round). The same operations on the same lanes: the same
        // bits.
        let mut s_next = root(cast(*first));
        for (g, ((z2, clip), w)) in z2s.iter().zip(clips).zip(ws).enumerate() {
            let z2: __m256d = cast(*z2);
            let s = s_next;
            if let Some(z2_next) = z2s.get(g + 1) {
                s_next = root(cast(*z2_next));
            }
            let q = avx._mm256_add_pd(s, one);
            let p = avx._mm256_mul_pd(s, q);
            let m =
                avx._mm256_max_pd(fma._mm256_fmadd_pd(all(-self.r0), q, z2), avx._mm256_mul_pd(all(self.cap_gap), q));
            let r = avx._mm256_div_pd(one, avx._mm256_mul_pd(p, m));
            let inv_s = avx._mm256_mul_pd(q, avx._mm256_mul_pd(r, m));
            let d = avx._mm256_div_pd(z2, q);
            let zc = avx._mm256_max_pd(d, all(self.z_cap));
            let b = avx._mm256_mul_pd(q, avx._mm256_mul_pd(p, r));
            let f = avx._mm256_mul_pd(all(self.k), fma._mm256_fnmadd_pd(b, b, all(self.a2)));
            let u = fma._mm256_fnmadd_pd(zc, all(self.bump_u1), all(self.bump_u0));
            let u = avx._mm256_max_pd(avx._mm256_min_pd(u, half), all(-0.5));
            // bump_sum(u²), as written there.
            let x = avx._mm256_mul_pd(u, u);
            let x2 = avx._mm256_mul_pd(x, x);
            let lo = fma._mm256_fmadd_pd(fma._mm256_fmadd_pd(c3, x, c2), x2, fma._mm256_fmadd_pd(c1, x, c0));
            let hi = fma._mm256_fmadd_pd(fma._mm256_fmadd_pd(c7, x, c6), x2, fma._mm256_fmadd_pd(c5, x, c4));
            let sum = fma._mm256_fmadd_pd(hi, avx._mm256_mul_pd(x2, x2), lo);
            let flat = avx._mm256_cmp_pd::<_CMP_LT_OQ>(zc, all(self.h_r2));
            let rho = avx._mm256_blendv_pd(fma._mm256_fmadd_pd(u, sum, half), one, flat);
            let within = avx._mm256_cmp_pd::<_CMP_LT_OQ>(d, all(self.r2));
            let phi = avx._mm256_and_pd(within, avx._mm256_mul_pd(f, rho));
            *w = cast(avx._mm256_min_pd(avx._mm256_mul_pd(phi, inv_s), cast(*clip)));
        }
    }

    /// The repulsive part `min(φ_a'(z), 0)`, used between alliances.
    #[inline(always)]
    pub fn action_repulsive(&self, z: f64) -> f64 {
        if z >= self.r1 { 0.0 } else { self.action(z) }
    }

    /// The potential `φ_a(z)`, continued linearly below `z_c` (collision guard).
    pub fn potential(&self, z: f64) -> f64 {
        if z <= self.z_cap { self.potential_cap + self.action_cap * (z - self.z_cap) } else { self.raw_potential(z) }
    }

    /// The potential of the repulsive part: `φ_a(z) − φ_a(r_1)` for `z < r_1`, else 0.
    pub fn potential_repulsive(&self, z: f64) -> f64 {
        if z >= self.r1 { 0.0 } else { self.potential(z) - self.potential_r1 }
    }
}

/// `max(a, b)` as a select, one `maxpd` in SSE2 (`f64::max` also orders
/// NaN, three more instructions per pair); the arguments are never NaN.
#[inline(always)]
pub(crate) fn select_max(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// `min(a, b)` as a select, one `minpd` in SSE2 (see [`select_max`]).
#[inline(always)]
pub(crate) fn select_min(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// `Σ_k c_k x^k` of [`BUMP_POLY`] at `x = u²`, by Estrin's scheme:
/// `(c_0 + c_1 x) + x² (c_2 + c_3 x) + x⁴ ((c_4 + c_5 x) + x² (c_6 + c_7 x))`,
/// fused. Three multiply-adds deep after `x⁴` instead of Horner's seven:
/// the pair weight's longest chain of dependent operations.
#[inline(always)]
fn bump_sum(x: f64) -> f64 {
    let c = &BUMP_POLY;
    let x2 = x * x;
    let lo = c[3].mul_add(x, c[2]).mul_add(x2, c[1].mul_add(x, c[0]));
    let hi = c[7].mul_add(x, c[6]).mul_add(x2, c[5].mul_add(x, c[4]));
    hi.mul_add(x2 * x2, lo)
}

/// Nodes and weights of Gauss–Legendre quadrature on [−1, 1], by Newton's
/// method on the Legendre polynomial from Chebyshev starting guesses.
fn gauss_legendre() -> ([f64; QUADRATURE_POINTS], [f64; QUADRATURE_POINTS]) {
    let n = QUADRATURE_POINTS;
    let mut nodes = [0.0; QUADRATURE_POINTS];
    let mut weights = [0.0; QUADRATURE_POINTS];
    for i in 0..n.div_ceil(2) {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            // Three-term recurrence for P_n(x) and its derivative.
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let kf = k as f64;
                let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        nodes[i] = -x;
        nodes[n - 1 - i] = x;
        weights[i] = w;
        weights[n - 1 - i] = w;
    }
    (nodes, weights)
}

/// Which leader potential an AA feels (docs/model.md §6, a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LeaderPotentialKind {
    /// The paper's `φ_l(z) = ½ k_l z²` on `z = ‖e‖_σ` (default): quartic at its
    /// minimum, so the AA error decays only like `sqrt(b/(k_l t))`.
    #[default]
    Sigma,
    /// `φ_l = ½ k_l |e|²` on the Euclidean error: exponential convergence.
    Quadratic,
}

/// The leader potential `φ_l` of an AA with tracking error `e = x_l + c_a − x_i`.
#[derive(Debug, Clone, Copy)]
pub struct LeaderPotential {
    /// Which form.
    pub kind: LeaderPotentialKind,
    /// Gain `k_l` (the paper's `φ_l = 5z² + 10` is `k_l = 10`).
    pub k_l: f64,
    /// σ of the σ-norm.
    pub sigma: f64,
}

impl LeaderPotential {
    /// Checks `k_l > 0` and `σ > 0`.
    pub fn new(kind: LeaderPotentialKind, k_l: f64, sigma: f64) -> Result<Self, ModelError> {
        positive("gains.k_l", k_l)?;
        positive("potential.sigma", sigma)?;
        Ok(Self { kind, k_l, sigma })
    }

    /// The force on the AA, `−∇_{x_i} φ_l`: `φ_l'(‖e‖_σ) σ_ε(e) = k_l ‖e‖_σ σ_ε(e)`
    /// (sigma) or `k_l e` (quadratic).
    #[inline(always)]
    pub fn force<const D: usize>(&self, e: &Vector<D>) -> Vector<D> {
        match self.kind {
            LeaderPotentialKind::Sigma => sigma_grad(e, self.sigma) * (self.k_l * sigma_norm(e, self.sigma)),
            LeaderPotentialKind::Quadratic => e * self.k_l,
        }
    }

    /// `φ_l(e)`: `½ k_l ‖e‖_σ²` (sigma) or `½ k_l |e|²` (quadratic).
    pub fn potential<const D: usize>(&self, e: &Vector<D>) -> f64 {
        match self.kind {
            LeaderPotentialKind::Sigma => 0.5 * self.k_l * sigma_norm(e, self.sigma).powi(2),
            LeaderPotentialKind::Quadratic => 0.5 * self.k_l * e.norm_squared(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn paper() -> PairPotential {
        PairPotential::new(10.0, 1.0, 0.2, 0.0, 1.0, 10.0, DEFAULT_CAP_EPSILON).unwrap()
    }

    #[test]
    fn quadrature_rule_is_exact_for_polynomials_and_cosines() {
        let (x, w) = gauss_legendre();
        let int = |f: &dyn Fn(f64) -> f64| x.iter().zip(&w).map(|(x, w)| w * f(*x)).sum::<f64>();
        assert_relative_eq!(int(&|_| 1.0), 2.0, max_relative = 1e-14);
        assert_relative_eq!(int(&|x| x.powi(10)), 2.0 / 11.0, max_relative = 1e-13);
        assert_relative_eq!(int(&|x| x.powi(62)), 2.0 / 63.0, max_relative = 1e-12);
        assert_relative_eq!(int(&|x| (3.0 * x).cos()), 2.0 * 3f64.sin() / 3.0, max_relative = 1e-14);
    }

    #[test]
    fn action_matches_hand_values() {
        let p = paper();
        let r1 = 2f64.sqrt() - 1.0;
        let r2 = 101f64.sqrt() - 1.0;
        assert_relative_eq!(p.r1, r1, max_relative = 1e-15);
        assert_relative_eq!(p.r2, r2, max_relative = 1e-15);
        // z = 1 (< h r2 = 1.81): ρ = 1, φ' = 10 (1/r1² − 1).
        assert_relative_eq!(p.action(1.0), 10.0 * (1.0 / (r1 * r1) - 1.0), max_relative = 1e-14);
        // Midpoint of the bump, z = 0.6 r2: ρ = ½.
        let z = 0.6 * r2;
        assert_relative_eq!(p.action(z), 5.0 * (1.0 / (r1 * r1) - 1.0 / (z * z)), max_relative = 1e-13);
    }

    #[test]
    fn action_vanishes_at_desired_spacing_and_beyond_range() {
        let p = paper();
        assert!(p.action(p.r1).abs() < 1e-12, "{}", p.action(p.r1));
        assert_eq!(p.action(p.r2), 0.0);
        assert_eq!(p.action(p.r2 * 1.5), 0.0);
        assert!(p.action(0.5 * p.r1) < 0.0);
        assert!(p.action(2.0 * p.r1) > 0.0);
        assert_eq!(p.action_repulsive(2.0 * p.r1), 0.0);
        assert_eq!(p.action_repulsive(0.5 * p.r1), p.action(0.5 * p.r1));
    }

    #[test]
    fn tabulated_potential_equals_quadrature_on_the_bump_interval() {
        for p in [paper(), PairPotential::new(1.0, 1.0, 0.2, 0.2, 1.0, 2.5, 0.01).unwrap()] {
            let scale = p.potential_min().abs();
            let a = p.h * p.r2;
            let mut worst: f64 = 0.0;
            for k in 0..=10_000 {
                let z = a + (p.r2 - a) * k as f64 / 10_000.0 * 0.999_999;
                worst = worst.max((p.bump_potential(z) + p.quadrature(z, p.r2)).abs());
            }
            assert!(worst < 1e-12 * scale, "worst {worst:e} at scale {scale:e}");
        }
    }

    #[test]
    fn branchless_action_equals_the_reference() {
        for p in [paper(), PairPotential::new(3.0, 0.7, 0.3, 0.2, 1.5, 6.0, 0.02).unwrap()] {
            let mut z = 0.0;
            while z < 1.2 * p.r2 {
                let (a, b) = (p.action(z), p.action_branchless(z));
                assert!((a - b).abs() <= 1e-14 * (1.0 + a.abs()), "z = {z}: {a} vs {b}");
                if z < p.h * p.r2 || z >= p.r2 {
                    assert_eq!(a, b, "z = {z}");
                }
                z += 1e-3;
            }
        }
    }

    #[test]
    fn pair_weight_equals_the_action_over_s() {
        // w(z2) = φ_a'(d)/s, d = z2/(s + 1), over the whole range, the
        // collision cap (d ≤ z_c) and the bump included, for three sets of
        // parameters; exactly 0 at and beyond the range.
        for p in [
            paper(),
            PairPotential::new(3.0, 0.7, 0.3, 0.2, 1.5, 6.0, 0.02).unwrap(),
            PairPotential::new(1.0, 1.0, 0.2, 0.2, 1.0, 2.5, 0.01).unwrap(),
        ] {
            // Relative to the value, floored at the size k/(r_1 − r_0)² of
            // φ_a' away from the cap (where φ_a' crosses 0 at r_1 only an
            // absolute error is meaningful).
            let floor = p.k * p.a2;
            let mut worst: f64 = 0.0;
            for k in 0..=200_000 {
                let len = p.range * k as f64 / 200_000.0 * (1.0 - 1e-12);
                let z2 = len * len;
                let s = (1.0 + p.sigma * z2).sqrt();
                let reference = p.action(z2 / (s + 1.0)) / s;
                let w = p.pair_weight(z2);
                worst = worst.max((w - reference).abs() / (reference.abs() + floor));
            }
            // Worst just above the cap, where rounding in d is amplified by
            // d/(d − r_0) ≈ 5 in both forms.
            assert!(worst < 16.0 * f64::EPSILON, "worst relative difference {worst:e}");
            assert_eq!(p.pair_weight(p.range * p.range * (1.0 + 1e-15)), 0.0);
        }
    }

    #[test]
    fn bump_polynomial_is_the_bump_to_rounding() {
        // ρ_h at the bump's start, middle and end, and against the cosine
        // form, as the pair weight evaluates it (Estrin's scheme, fused);
        // plain Horner's rule agrees with it to two units in the last place.
        let rho = |t: f64| {
            let u = 0.5 - t;
            let horner = BUMP_POLY[..7].iter().rev().fold(BUMP_POLY[7], |a, c| a * u * u + c);
            let estrin = u.mul_add(bump_sum(u * u), 0.5);
            let diff = (estrin - (0.5 + u * horner)).abs();
            assert!(diff <= 2.5e-16, "t = {t}: {diff:e}");
            estrin
        };
        assert!((rho(0.0) - 1.0).abs() < 2e-16);
        assert_eq!(rho(0.5), 0.5);
        assert!(rho(1.0).abs() < 2e-16);
        for k in 0..=10_000 {
            let t = k as f64 / 10_000.0;
            let exact = 0.5 * (1.0 + (std::f64::consts::PI * t).cos());
            assert!((rho(t) - exact).abs() < 4e-16, "t = {t}: {} vs {exact}", rho(t));
        }
    }

    #[test]
    fn potential_is_the_antiderivative_everywhere() {
        let p = PairPotential::new(3.0, 0.7, 0.3, 0.2, 1.5, 6.0, 0.02).unwrap();
        let eps = 1e-6;
        let mut z = p.z_cap() + 0.01;
        while z < p.r2 * 1.1 {
            let fd = (p.potential(z + eps) - p.potential(z - eps)) / (2.0 * eps);
            assert!((fd - p.action(z)).abs() < 1e-6 * (1.0 + p.action(z).abs()), "z = {z}: fd {fd} vs {}", p.action(z));
            z += 0.0137;
        }
        // The linear continuation below the cap has the cap's slope.
        let zc = p.z_cap();
        let fd = (p.potential(zc - 0.001) - p.potential(zc - 0.002)) / 0.001;
        assert_relative_eq!(fd, p.action(zc), max_relative = 1e-9);
    }

    #[test]
    fn potential_is_continuous_at_the_bump_start_and_range() {
        let p = paper();
        let hr2 = p.h * p.r2;
        let below = p.potential(hr2 * (1.0 - 1e-13));
        let above = p.potential(hr2 * (1.0 + 1e-13));
        assert!((below - above).abs() < 1e-10, "{below} vs {above}");
        assert!(p.potential(p.r2 * (1.0 - 1e-9)).abs() < 1e-12);
        assert_eq!(p.potential(p.r2), 0.0);
        // φ_a(r1) is the minimum and negative.
        assert!(p.potential_min() < 0.0);
        for &z in &[0.5 * p.r1, 0.9 * p.r1, 1.1 * p.r1, 2.0 * p.r1, 0.5 * p.r2] {
            assert!(p.potential(z) > p.potential_min());
        }
        // Closed form, hand-checked: φ(z1) − φ(z2) = F(z1) − F(z2) for z1, z2 < h r2.
        let f = |s: f64| 10.0 * (s / (p.r1 * p.r1) + 1.0 / s);
        assert_relative_eq!(p.potential(0.3) - p.potential(1.2), f(0.3) - f(1.2), max_relative = 1e-12);
        assert_eq!(p.potential_repulsive(p.r1), 0.0);
        assert!(p.potential_repulsive(0.5 * p.r1) > 0.0);
    }

    #[test]
    fn leader_forces_are_minus_gradients() {
        let e = Vector::<3>::new(0.8, -0.4, 1.7);
        for kind in [LeaderPotentialKind::Sigma, LeaderPotentialKind::Quadratic] {
            let lp = LeaderPotential::new(kind, 10.0, 0.6).unwrap();
            let f = lp.force(&e);
            for k in 0..3 {
                let mut ep = e;
                let mut em = e;
                ep[k] += 1e-6;
                em[k] -= 1e-6;
                // e = x_l + c − x_i, so −∂/∂x_i = +∂/∂e.
                let fd = (lp.potential(&ep) - lp.potential(&em)) / 2e-6;
                assert_relative_eq!(f[k], fd, max_relative = 1e-7);
            }
        }
        let lp = LeaderPotential::new(LeaderPotentialKind::Sigma, 10.0, 1.0).unwrap();
        // |e| = 1, σ = 1: ‖e‖_σ = √2 − 1, φ_l = 5 (√2 − 1)².
        assert_relative_eq!(
            lp.potential(&Vector::<2>::new(1.0, 0.0)),
            5.0 * (2f64.sqrt() - 1.0).powi(2),
            max_relative = 1e-14
        );
    }

    #[test]
    fn impossible_parameters_are_rejected() {
        assert!(matches!(
            PairPotential::new(10.0, 1.0, 1.2, 0.0, 1.0, 10.0, 0.01),
            Err(ModelError::OutOfRange { name: "potential.h", .. })
        ));
        assert!(matches!(PairPotential::new(10.0, 1.0, 0.2, 1.0, 1.0, 10.0, 0.01), Err(ModelError::Order { .. })));
        assert!(matches!(PairPotential::new(10.0, 1.0, 0.2, 0.0, 11.0, 10.0, 0.01), Err(ModelError::Order { .. })));
        assert!(matches!(
            PairPotential::new(f64::NAN, 1.0, 0.2, 0.0, 1.0, 10.0, 0.01),
            Err(ModelError::NotFinite { name: "potential.k", .. })
        ));
        assert!(matches!(
            PairPotential::new(10.0, -1.0, 0.2, 0.0, 1.0, 10.0, 0.01),
            Err(ModelError::OutOfRange { name: "potential.sigma", .. })
        ));
    }
}
