//! # `skein analyze`
//!
//! What a scenario promises before it is flown (docs/model.md §3, §6, §8), from
//! [`skein_core::analysis::analyze`] at `t_0`:
//!
//! - the adjacency `A`, the Laplacian `L`, the leader gains `B` and
//!   `La = L + B` (printed when `N ≤ 20`, otherwise their size and non-zeros);
//! - `λ_min(La)` (the connectivity assumption of the paper's §4.2 holds iff it
//!   is positive) and `λ_2(L)`, the agents with no path to an AA and their
//!   alliances;
//! - `J(t_0)`, its parts, `V_min` and `J⁺ = J − V_min`; Theorem 2's dwell
//!   bound `τ_d* = min(r_s − r_nb, r_nb − r_a) √σ / (2 √(2 J⁺))` and whether
//!   `dwell < τ_d*` (proximity mode);
//! - the closest initial pair and its margin over `d_safe`; `d_safe`, `d_a`
//!   (the equilibrium spacing of one pair), the start of the bump and the
//!   range, in Euclidean and σ-norm units.
//!
//! [`report`] renders it as text, [`to_json`] as JSON (`--json`).

use skein_core::analysis::{Eigenvalue, Length};
pub use skein_scenario::analysis::{Analyzed, PRINT_MATRICES_MAX, analyze_built, to_json};

fn ids(list: &[usize]) -> String {
    list.iter().map(|i| (i + 1).to_string()).collect::<Vec<_>>().join(", ")
}

fn matrix(title: &str, m: &[f64], n: usize) -> String {
    let cells: Vec<String> = m.iter().map(|x| format!("{}", x + 0.0)).collect();
    let width = cells.iter().map(|c| c.len()).max().unwrap_or(1).max(n.to_string().len());
    let mut out = format!("{title}\n{:>4}", "");
    for j in 0..n {
        out += &format!(" {:>width$}", j + 1);
    }
    out.push('\n');
    for i in 0..n {
        out += &format!("{:>4}", i + 1);
        for j in 0..n {
            out += &format!(" {:>width$}", cells[i * n + j]);
        }
        out.push('\n');
    }
    out
}

/// Six significant digits, fixed-point when that reads well.
fn num(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) { format!("{x:.6}") } else { format!("{x:.6e}") }
}

fn eigen(e: &Eigenvalue) -> String {
    match e.method.as_str() {
        m @ ("lanczos" | "shift-invert") => format!(
            "{} ({m}, residual {:.1e}{})",
            num(e.value),
            e.residual,
            if e.converged { "" } else { ", NOT converged" }
        ),
        m => format!("{} ({m})", num(e.value)),
    }
}

/// A number as given when it is short (`0.1`), else to 6 decimals.
fn short(x: f64) -> String {
    let s = format!("{x}");
    if s.len() <= 8 { s } else { format!("{x:.6}") }
}

fn length(name: &str, sigma_name: &str, l: &Length) -> String {
    format!("{name} = {} (σ-norm {sigma_name} = {})", short(l.euclidean), short(l.sigma))
}

/// The text report.
pub fn report(r: &Analyzed) -> String {
    let a = &r.analysis;
    let n = a.agents;
    let mut out = format!(
        "{}: analysis at t0 = 0 ({}-D, {} agents, {} alliance{}, {} topology, {} edges)\n\n",
        r.name,
        r.dim,
        n,
        r.alliances,
        if r.alliances == 1 { "" } else { "s" },
        r.mode,
        a.edges
    );
    match &r.matrices {
        Some([adj, l, b, la]) => {
            out += &matrix(&format!("A (a* = {}):", r.a), adj, n);
            out += &matrix("L (l_ii = Σ_k a_ik, l_ij = −a_ij):", l, n);
            out += &matrix(&format!("B (b* = {} on the AAs):", r.b), b, n);
            out += &matrix("La = L + B:", la, n);
            out.push('\n');
        }
        None => {
            out += &format!(
                "A, L, B, La: {n}×{n}; A has {} non-zeros, L and La {} (matrices printed for N ≤ {PRINT_MATRICES_MAX})\n\n",
                2 * a.edges,
                a.la_nonzeros
            );
        }
    }
    let verdict = if a.connected_to_aa() {
        "> 0: every agent has a path to an AA (connectivity assumption holds)".to_string()
    } else {
        "= 0: connectivity assumption FAILS".to_string()
    };
    out += &format!("lambda_min(La) = {}  {verdict}\n", eigen(&a.lambda_min_la));
    match &a.lambda_2 {
        Some(e) => {
            let c = if e.value > 0.0 { "connected" } else { "disconnected" };
            out += &format!("lambda_2(L)    = {}  graph {c}\n", eigen(e));
        }
        None => out += "lambda_2(L)    = undefined (one agent)\n",
    }
    if a.cut_off.is_empty() {
        out += "cut off from every AA: none\n";
    } else {
        let al: Vec<usize> = a.cut_off_alliances.to_vec();
        out += &format!("cut off from every AA: agents {} (alliances {})\n", ids(&a.cut_off), ids(&al));
    }
    let e = &a.energy;
    out += &format!(
        "\nJ(t0) = {:.6} = V_a {:.6} + V_l {:.6} + H {:.6}\nV_min = {:.6}, J+ = J - V_min = {:.6}\n",
        e.j, e.v_a, e.v_l, e.h, a.energy_floor, a.j_plus
    );
    match &a.dwell {
        None => out += "dwell bound (Theorem 2): fixed topology, no dwell condition\n",
        Some(d) => {
            let v = if d.satisfied { "satisfies the bound" } else { "VIOLATES the bound (dwell >= tau_d*)" };
            out += &format!("dwell bound (Theorem 2): tau_d* = {} s; dwell = {} s {v}\n", num(d.bound), d.dwell);
        }
    }
    match &a.closest_pair {
        None => out += "closest pair: none (one agent)\n",
        Some(c) => {
            let ok = if c.margin > 0.0 { "" } else { " (Theorem 2 needs every pair beyond d_safe)" };
            out += &format!(
                "closest pair: agents {}-{} at {:.6}, margin {:.6} over d_safe = {}{ok}\n",
                c.i + 1,
                c.j + 1,
                c.distance,
                c.margin,
                r.d_safe
            );
        }
    }
    let s = &a.spacing;
    out += &format!(
        "\npotential: {}\n           {}\n           {}\n           {}\n",
        length("d_safe", "r0", &s.d_safe),
        length("d_a (equilibrium spacing of a pair)", "r1", &s.d_a),
        length("bump start", "h r2", &s.bump_start),
        length("range", "r2", &s.range),
    );
    out += &format!("Theorem 2 hypotheses: {}\n", if a.theorem2_holds() { "hold" } else { "do NOT hold" });
    out
}
