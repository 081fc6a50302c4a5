//! # `analyze`: what a scenario promises before it is flown
//!
//! What `skein analyze --json` prints (docs/model.md §3, §6, §8), from
//! [`skein_core::analysis::analyze`] at `t_0`: the matrices `A`, `L`, `B`,
//! `La = L + B` (for `N ≤ 20`), `λ_min(La)`, `λ_2(L)`, the agents cut off
//! from every AA, `J(t_0)` and its parts, Theorem 2's dwell bound, the
//! closest initial pair and the spacings. The same keys and values; the
//! test `test_analyze_matches_cli` holds the two to each other.

use pyo3::prelude::*;
use serde_json::{Value, json};
use skein_core::analysis::{Eigenvalue, Length, analyze as analyze_model};
use skein_core::topology::TopologyMode;
use skein_scenario::{Built, BuiltModel};

use crate::scenario::validated;

/// Largest `N` for which the matrices are given (as `skein analyze`).
const MATRICES_MAX: usize = 20;

fn eigen_json(e: &Eigenvalue) -> Value {
    json!({ "value": e.value, "method": e.method.as_str(), "residual": e.residual, "converged": e.converged })
}

fn rows(m: &[f64], n: usize) -> Value {
    Value::Array(m.chunks(n).map(|r| json!(r.iter().map(|x| x + 0.0).collect::<Vec<_>>())).collect())
}

fn length_json(l: &Length) -> Value {
    json!({ "euclidean": l.euclidean, "sigma": l.sigma })
}

fn analyze_dim<const D: usize>(name: &str, built: Built<D>) -> Value {
    let mut model = built.model;
    let a = analyze_model(&model, &built.y0);
    let n = model.n();
    let matrices = (n <= MATRICES_MAX).then(|| {
        model.resample_topology(&built.y0);
        let (ga, gb) = (model.law.a, model.law.b);
        let s = &model.structure;
        let l = model.topology.la_matrix(ga, 0.0, |_| false);
        let la = model.topology.la_matrix(ga, gb, |i| s.is_aa(i));
        let mut adjacency = vec![0.0; n * n];
        for [i, j] in model.topology.active_edges() {
            let (i, j) = (i as usize, j as usize);
            adjacency[i * n + j] = ga;
            adjacency[j * n + i] = ga;
        }
        let gains: Vec<f64> = (0..n * n).map(|k| if k / n == k % n && s.is_aa(k / n) { gb } else { 0.0 }).collect();
        json!({ "A": rows(&adjacency, n), "L": rows(&l, n), "B": rows(&gains, n), "La": rows(&la, n) })
    });
    let e = &a.energy;
    let s = &a.spacing;
    let d_safe = model.law.pair.d_safe;
    json!({
        "name": name,
        "dim": D,
        "agents": n,
        "alliances": model.structure.alliances().len(),
        "topology": match model.topology.mode {
            TopologyMode::Fixed => "fixed",
            TopologyMode::Proximity(_) => "proximity",
        },
        "edges": a.edges,
        "la_nonzeros": a.la_nonzeros,
        "matrices": matrices,
        "lambda_min_La": eigen_json(&a.lambda_min_la),
        "lambda_2": a.lambda_2.as_ref().map(eigen_json),
        "connectivity_assumption": a.connected_to_aa(),
        "cut_off_agents": a.cut_off.iter().map(|i| i + 1).collect::<Vec<_>>(),
        "cut_off_alliances": a.cut_off_alliances.iter().map(|i| i + 1).collect::<Vec<_>>(),
        "energy": { "J": e.j, "V_a": e.v_a, "V_l": e.v_l, "H": e.h, "V_min": a.energy_floor, "J_plus": a.j_plus },
        "dwell": a.dwell.map(|d| json!({ "dwell": d.dwell, "bound": d.bound, "satisfied": d.satisfied })),
        "closest_pair": a.closest_pair.map(|c| json!({
            "i": c.i + 1, "j": c.j + 1, "distance": c.distance, "margin": c.margin, "d_safe": d_safe,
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

/// `skein analyze --json` of the scenario `text` (with `seed`), as JSON text.
#[pyfunction]
#[pyo3(signature = (text, origin, seed = None))]
pub fn analyze_json(py: Python<'_>, text: String, origin: String, seed: Option<u64>) -> PyResult<String> {
    let (parsed, _, built) = validated(py, &text, &origin, seed)?;
    Ok(py.detach(move || {
        let v = match built {
            BuiltModel::D2(b) => analyze_dim::<2>(&parsed.name, b),
            BuiltModel::D3(b) => analyze_dim::<3>(&parsed.name, b),
        };
        v.to_string()
    }))
}
