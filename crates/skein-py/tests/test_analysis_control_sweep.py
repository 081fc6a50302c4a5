"""analyze() and sweep() against the CLI; control() against the simulation."""

import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import skein_swarm as sk


def plain(x):
    """numpy arrays as lists, for comparing with JSON."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


@pytest.mark.parametrize("preset", ["paper-fig4", "proximity-2x6"])
def test_analyze_matches_cli(preset, skein):
    cli = json.loads(skein("analyze", "--preset", preset, "--json").stdout)
    ours = sk.analyze(sk.Scenario.preset(preset))
    assert plain(ours) == cli
    if ours["agents"] <= 20:
        la = ours["matrices"]["La"]
        assert la.shape == (ours["agents"],) * 2 and la.dtype == np.float64
        assert np.linalg.eigvalsh(la).min() == pytest.approx(ours["lambda_min_La"]["value"], rel=1e-9)


@pytest.mark.parametrize("preset", ["paper-fig4", "hierarchy-12"])
def test_control_equals_the_simulation_controls(preset):
    """The one-agent controller on what each agent knows gives the simulation's u_i, to the bit."""
    scenario = sk.Scenario.preset(preset)
    sim = sk.Simulation(scenario)
    sim.advance_to(1.0)
    x, v, n, dim = sim.positions, sim.velocities, sim.n_agents, sim.dim
    nb = sim.neighbors()
    k = max(len(a) for a in nb)
    nx = np.full((n, k, dim), np.nan)
    nv = np.full((n, k, dim), np.nan)
    for i, a in enumerate(nb):
        nx[i, : len(a)], nv[i, : len(a)] = x[a], v[a]
    others = [[j for j in range(n) if j != i] for i in range(n)]
    sx = np.stack([x[o] for o in others])
    sa = np.stack([sim.alliances[o] for o in others])
    leader = sim.leader
    u = sk.control(
        scenario, np.arange(n), x, v, nx, nv, leader["x"], leader["v"], leader["u"],
        sensed_x=sx, sensed_alliance=sa, t=sim.t,
    )
    assert u.shape == (n, dim) and u.dtype == np.float64
    assert np.array_equal(u, sim.controls())
    one = sk.control(scenario, 1, x[1], v[1], nx[1], nv[1], leader["x"], leader["v"], leader["u"],
                     sensed_x=sx[1], sensed_alliance=sa[1], t=sim.t)
    assert np.array_equal(one, u[1])


def test_control_checks_shapes():
    s = sk.Scenario.preset("paper-fig4")
    with pytest.raises(ValueError, match="neighbor_x"):
        sk.control(s, [0, 1], np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((3, 1, 2)), np.zeros((3, 1, 2)),
                   np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="agent"):
        sk.control(s, [7], np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)),
                   np.zeros(2), np.zeros(2))


def same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def cli_sweep_rows(skein, tmp_path, preset, param, values, seeds):
    out = tmp_path / "sweep"
    skein("sweep", "--preset", preset, "--param", param, "--values", values, "--seeds", seeds, "--out", out)
    return json.loads((out / "sweep.json").read_text())["rows"]


def assert_rows_equal(table, rows, param):
    assert len(table) == len(rows)
    for (_, ours), cli in zip(table.iterrows(), rows):
        assert ours[param] == cli["value"]
        for c in sk._sweep.COLUMNS:
            if c == "wall_time_ms":
                continue
            theirs = cli.get(c)
            if theirs is None and c != "reason":
                theirs = float("nan") if c not in ("final_formation_error_max", "min_obstacle_clearance", "lambda_min_La_min") else None
            mine = ours[c]
            if isinstance(mine, float) and math.isnan(mine) and theirs is None:
                continue
            assert same(mine, theirs), (c, mine, theirs)


@pytest.fixture(scope="module")
def sweep_case():
    return "paper-fig4", "gains.a", [1.0, 2.0, 4.0], [1, 2]


def test_sweep_threads_and_process_pool_equal_cli(skein, tmp_path, sweep_case):
    preset, param, values, seeds = sweep_case
    rows = cli_sweep_rows(skein, tmp_path, preset, param, "1.0,2.0,4.0", "1..3")
    scenario = sk.Scenario.preset(preset)
    assert_rows_equal(sk.sweep(scenario, param, values, seeds), rows, param)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        assert_rows_equal(sk.sweep(scenario, param, values, seeds, executor=pool), rows, param)


def test_sweep_on_a_dask_cluster_equals_cli(skein, tmp_path, sweep_case):
    distributed = pytest.importorskip("dask.distributed")
    preset, param, values, seeds = sweep_case
    rows = cli_sweep_rows(skein, tmp_path, preset, param, "1.0,2.0,4.0", "1..3")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            table = sk.sweep(sk.Scenario.preset(preset), param, values, seeds, executor=client.get_executor())
            workers = client.run(lambda: __import__("os").getpid())
    assert len(set(workers.values())) == 2, "two worker processes"
    assert_rows_equal(table, rows, param)


def test_sweep_validates_every_point_first():
    with pytest.raises(sk.ScenarioError) as e:
        sk.sweep(sk.Scenario.preset("paper-fig4"), "gains.a", [1.0, -1.0])
    assert e.value.diagnostics[0].key == "gains.a"
