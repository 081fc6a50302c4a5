//! # `control`: the one-agent controller as a plain function
//!
//! [`skein_core::Model::agent_control`] — the code the simulation runs for
//! each agent (docs/model.md §7, eq. 13) — over a batch of `M`
//! agents: each row gives an agent of the scenario (its role, alliance,
//! offset and limits), its own state, the messages of its communication
//! neighbours, the agents it senses and the leader's state. What a
//! simulator of one's own needs to fly skein's law.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skein_core::Vector;
use skein_core::control::{AgentInputs, AgentState, NeighborMessage, SensedAgent};
use skein_core::leader::LeaderState;

use crate::scenario::{Scenario, scenario_error};

/// The inputs of one call, as arrays.
struct Batch<'a> {
    agent: &'a [i64],
    x: numpy::ndarray::ArrayView2<'a, f64>,
    v: numpy::ndarray::ArrayView2<'a, f64>,
    nx: numpy::ndarray::ArrayView3<'a, f64>,
    nv: numpy::ndarray::ArrayView3<'a, f64>,
    sx: numpy::ndarray::ArrayView3<'a, f64>,
    sa: Option<numpy::ndarray::ArrayView2<'a, i64>>,
    leader: [numpy::ndarray::ArrayView2<'a, f64>; 3],
    t: f64,
}

fn row<const D: usize>(a: &numpy::ndarray::ArrayView2<'_, f64>, m: usize) -> Vector<D> {
    Vector::<D>::from_fn(|k, _| a[[m, k]])
}

fn at<const D: usize>(a: &numpy::ndarray::ArrayView3<'_, f64>, m: usize, j: usize) -> Vector<D> {
    Vector::<D>::from_fn(|k, _| a[[m, j, k]])
}

fn run<const D: usize>(model: &skein_core::Model<D>, b: &Batch<'_>, out: &mut [f64]) -> PyResult<()> {
    let n = model.n();
    let (mut sensed, mut neighbors) = (Vec::new(), Vec::new());
    for (m, &i) in b.agent.iter().enumerate() {
        let i = usize::try_from(i)
            .ok()
            .filter(|&i| i < n)
            .ok_or_else(|| PyValueError::new_err(format!("agent[{m}]: found {i}, expected an agent index 0..{n}")))?;
        let l = LeaderState::<D> { x: row(&b.leader[0], m), v: row(&b.leader[1], m), u: row(&b.leader[2], m) };
        let frame = model.frame(&l);
        let own = AgentState {
            x: row(&b.x, m),
            v: row(&b.v, m),
            slot: model.world_slot(i, frame),
            limits: model.limits_of(i),
        };
        let own_alliance = model.structure.alliance_of(i);
        sensed.clear();
        for j in 0..b.sx.shape()[1] {
            let x = at::<D>(&b.sx, m, j);
            if x.iter().all(|c| c.is_finite()) {
                let alliance = b.sa.as_ref().map_or(own_alliance as i64, |a| a[[m, j]]);
                sensed.push(SensedAgent { x, alliance: alliance.max(0) as usize });
            }
        }
        neighbors.clear();
        for j in 0..b.nx.shape()[1] {
            let (x, v) = (at::<D>(&b.nx, m, j), at::<D>(&b.nv, m, j));
            if x.iter().chain(v.iter()).all(|c| c.is_finite()) {
                neighbors.push(NeighborMessage { x, v, slot: None });
            }
        }
        let leader = model.leader_message(i, &l);
        let inputs = AgentInputs { own, sensed: &sensed, neighbors: &neighbors, leader };
        let u = model.agent_control(i, b.t, &inputs);
        out[m * D..(m + 1) * D].copy_from_slice(u.as_slice());
    }
    Ok(())
}

fn check_rows(name: &str, shape: &[usize], m: usize, dim: usize) -> PyResult<()> {
    if shape[0] != m || shape[shape.len() - 1] != dim {
        return Err(PyValueError::new_err(format!(
            "{name}: found shape {shape:?}, expected {m} rows (one per agent) of {dim} numbers"
        )));
    }
    Ok(())
}

/// The accelerations `u_i` of skein's formation controller (docs/model.md
/// §7) for `M` agents at once, from what each knows.
///
/// - `scenario`: the parameters (gains, potentials, alliances, offsets, limits).
/// - `agent`: int64 `(M,)`, which agent of the scenario each row is (0-based).
/// - `x`, `v`: `(M, dim)`, its own position and velocity.
/// - `neighbor_x`, `neighbor_v`: `(M, K, dim)`, the states its communication
///   neighbours sent (rows of NaN: no neighbour there), in the order the
///   simulation sums them (`Simulation.neighbors()`).
/// - `sensed_x`: `(M, S, dim)`, the agents it senses for the pair potential
///   (default: the neighbours), in ascending index for the simulation's bits;
///   `sensed_alliance`: `(M, S)` their alliances (default: its own).
/// - `leader_x`, `leader_v`, `leader_u`: `(M, dim)`, the virtual leader's
///   state (an AA hears it; `u` is fed forward to every agent).
/// - `t`: the time (the leader's feed-forward is the scenario's at `t`).
///
/// Returns float64 `(M, dim)`. Shaped formations' neighbour slots are not
/// inputs: the neighbours count as the lattice's.
#[pyfunction]
#[pyo3(signature = (scenario, agent, x, v, neighbor_x, neighbor_v, leader_x, leader_v, leader_u, sensed_x = None, sensed_alliance = None, t = 0.0))]
pub fn control<'py>(
    py: Python<'py>,
    scenario: PyRef<'_, Scenario>,
    agent: PyReadonlyArray1<'_, i64>,
    x: PyReadonlyArray2<'_, f64>,
    v: PyReadonlyArray2<'_, f64>,
    neighbor_x: PyReadonlyArray3<'_, f64>,
    neighbor_v: PyReadonlyArray3<'_, f64>,
    leader_x: PyReadonlyArray2<'_, f64>,
    leader_v: PyReadonlyArray2<'_, f64>,
    leader_u: PyReadonlyArray2<'_, f64>,
    sensed_x: Option<PyReadonlyArray3<'_, f64>>,
    sensed_alliance: Option<PyReadonlyArray2<'_, i64>>,
    t: f64,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let dim = scenario.parsed.dim;
    let agent = agent.as_slice()?;
    let m = agent.len();
    for (name, shape) in [
        ("x", x.shape()),
        ("v", v.shape()),
        ("neighbor_x", neighbor_x.shape()),
        ("neighbor_v", neighbor_v.shape()),
        ("leader_x", leader_x.shape()),
        ("leader_v", leader_v.shape()),
        ("leader_u", leader_u.shape()),
    ] {
        check_rows(name, shape, m, dim)?;
    }
    if neighbor_x.shape() != neighbor_v.shape() {
        return Err(PyValueError::new_err("neighbor_x and neighbor_v: expected the same shape"));
    }
    let sensed = sensed_x.as_ref().map(|s| s.as_array()).unwrap_or_else(|| neighbor_x.as_array());
    check_rows("sensed_x", sensed.shape(), m, dim)?;
    if let Some(a) = &sensed_alliance
        && a.shape() != &sensed.shape()[..2]
    {
        return Err(PyValueError::new_err("sensed_alliance: expected shape (M, S) of sensed_x"));
    }
    let batch = Batch {
        agent,
        x: x.as_array(),
        v: v.as_array(),
        nx: neighbor_x.as_array(),
        nv: neighbor_v.as_array(),
        sx: sensed,
        sa: sensed_alliance.as_ref().map(|a| a.as_array()),
        leader: [leader_x.as_array(), leader_v.as_array(), leader_u.as_array()],
        t,
    };
    let mut out = vec![0.0; m * dim];
    let built = |e: skein_scenario::ScenarioError| scenario_error(py, &e);
    match dim {
        2 => run::<2>(&scenario.parsed.build::<2>().map_err(built)?.model, &batch, &mut out)?,
        _ => run::<3>(&scenario.parsed.build::<3>().map_err(built)?.model, &batch, &mut out)?,
    }
    PyArray1::from_vec(py, out).reshape([m, dim])
}
