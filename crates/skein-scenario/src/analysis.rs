//! # What a scenario promises before it is flown
//!
//! The analysis at `t_0` (docs/model.md §3, §6, §8) of a built scenario,
//! [`skein_core::analysis::analyze`] with what is needed to show it: the
//! adjacency `A`, the Laplacian `L`, the leader gains `B` and `La = L + B`
//! (for `N ≤` [`PRINT_MATRICES_MAX`]), `λ_min(La)` and `λ_2(L)`, the agents
//! cut off from every AA, `J(t_0)` and its parts, Theorem 2's dwell bound,
//! the closest initial pair and the spacings. [`to_json`] is what
//! `skein analyze --json` prints and the Python package returns.

use serde_json::{Value, json};
use skein_core::analysis::{Analysis, Eigenvalue, Length, analyze};
use skein_core::topology::TopologyMode;

use crate::{Built, BuiltModel, Scenario};

/// Largest `N` for which the matrices are printed.
pub const PRINT_MATRICES_MAX: usize = 20;

/// The analysis of a scenario with what is needed to print it.
pub struct Analyzed {
    /// Scenario name.
    pub name: String,
    /// Dimension.
    pub dim: usize,
    /// Number of alliances.
    pub alliances: usize,
    /// `fixed` or `proximity`.
    pub mode: &'static str,
    /// `a*`.
    pub a: f64,
    /// `b*`.
    pub b: f64,
    /// `d_safe` (Euclidean).
    pub d_safe: f64,
    /// The core's analysis.
    pub analysis: Analysis,
    /// `A`, `L`, `B`, `La` (row-major `N×N`), when `N ≤ PRINT_MATRICES_MAX`.
    pub matrices: Option<[Vec<f64>; 4]>,
}

/// The analysis at `t_0` of `scenario`'s model (as validation built it).
pub fn analyze_built(scenario: &Scenario, built: BuiltModel) -> Analyzed {
    match built {
        BuiltModel::D2(b) => analyze_dim::<2>(scenario, b),
        BuiltModel::D3(b) => analyze_dim::<3>(scenario, b),
    }
}

fn analyze_dim<const D: usize>(scenario: &Scenario, built: Built<D>) -> Analyzed {
    let mut model = built.model;
    let analysis = analyze(&model, &built.y0);
    let n = model.n();
    let matrices = (n <= PRINT_MATRICES_MAX).then(|| {
        model.resample_topology(&built.y0);
        let (a, b) = (model.law.a, model.law.b);
        let s = &model.structure;
        let l = model.topology.la_matrix(a, 0.0, |_| false);
        let la = model.topology.la_matrix(a, b, |i| s.is_aa(i));
        let mut adjacency = vec![0.0; n * n];
        for [i, j] in model.topology.active_edges() {
            let (i, j) = (i as usize, j as usize);
            adjacency[i * n + j] = a;
            adjacency[j * n + i] = a;
        }
        let gains: Vec<f64> = (0..n * n).map(|k| if k / n == k % n && s.is_aa(k / n) { b } else { 0.0 }).collect();
        [adjacency, l, gains, la]
    });
    Analyzed {
        name: scenario.name.clone(),
        dim: D,
        alliances: model.structure.alliances().len(),
        mode: match model.topology.mode {
            TopologyMode::Fixed => "fixed",
            TopologyMode::Proximity(_) => "proximity",
        },
        a: model.law.a,
        b: model.law.b,
        d_safe: model.law.pair.d_safe,
        analysis,
        matrices,
    }
}

fn eigen_json(e: &Eigenvalue) -> Value {
    json!({ "value": e.value, "method": e.method.as_str(), "residual": e.residual, "converged": e.converged })
}

fn rows(m: &[f64], n: usize) -> Value {
    Value::Array(m.chunks(n).map(|r| json!(r.iter().map(|x| x + 0.0).collect::<Vec<_>>())).collect())
}

fn length_json(l: &Length) -> Value {
    json!({ "euclidean": l.euclidean, "sigma": l.sigma })
}

/// The analysis as JSON (ids 1-based; infinities and NaN as null).
pub fn to_json(r: &Analyzed) -> Value {
    let a = &r.analysis;
    let n = a.agents;
    let e = &a.energy;
    let s = &a.spacing;
    json!({
        "name": r.name,
        "dim": r.dim,
        "agents": n,
        "alliances": r.alliances,
        "topology": r.mode,
        "edges": a.edges,
        "la_nonzeros": a.la_nonzeros,
        "matrices": r.matrices.as_ref().map(|[adj, l, b, la]| json!({
            "A": rows(adj, n), "L": rows(l, n), "B": rows(b, n), "La": rows(la, n),
        })),
        "lambda_min_La": eigen_json(&a.lambda_min_la),
        "lambda_2": a.lambda_2.as_ref().map(eigen_json),
        "connectivity_assumption": a.connected_to_aa(),
        "cut_off_agents": a.cut_off.iter().map(|i| i + 1).collect::<Vec<_>>(),
        "cut_off_alliances": a.cut_off_alliances.iter().map(|i| i + 1).collect::<Vec<_>>(),
        "energy": { "J": e.j, "V_a": e.v_a, "V_l": e.v_l, "H": e.h, "V_min": a.energy_floor, "J_plus": a.j_plus },
        "dwell": a.dwell.map(|d| json!({ "dwell": d.dwell, "bound": d.bound, "satisfied": d.satisfied })),
        "closest_pair": a.closest_pair.map(|c| json!({
            "i": c.i + 1, "j": c.j + 1, "distance": c.distance, "margin": c.margin, "d_safe": r.d_safe,
        })),
        "spacing": {
            "d_safe": length_json(&s.d_safe),
            "d_a": length_json(&s.d_a),
            "bump_start": length_json(&s.bump_start),
            "range": length_json(&s.range),
        },
        "theorem2_hypotheses": a.theorem2_holds(),
    })
}
