"""Simulation: stepping, arrays, errors, threads, Ctrl-C, memory."""

import gc
import os
import pickle
import signal
import threading
import time

import numpy as np
import pytest

import skein_swarm as sk


def fig4(**edits):
    s = sk.Scenario.preset("paper-fig4")
    return s.with_(**edits) if edits else s


def test_arrays_have_shape_dtype_and_are_read_only_copies():
    for preset, dim, n in [("paper-fig4", 2, 4), ("hierarchy-3d", 3, 12)]:
        sim = sk.Simulation(sk.Scenario.preset(preset))
        for a in (sim.positions, sim.velocities, sim.controls()):
            assert a.shape == (n, dim) and a.dtype == np.float64
            assert not a.flags.writeable
            with pytest.raises(ValueError):
                a[0, 0] = 1.0
        before = sim.positions.copy()
        sim.step()
        assert not np.array_equal(before, sim.positions), "a copy, not a view of the state"
        assert sim.alive.dtype == np.bool_ and sim.alive.shape == (n,)
        assert sim.alliances.dtype == np.int64 and sim.alliances.shape == (n,)
        assert len(sim.roles) == n and set(sim.roles) <= {"aa", "follower", "failed"}
        assert sim.leader["x"].shape == (dim,)
        nb = sim.neighbors()
        assert len(nb) == n and all(a.dtype == np.int64 for a in nb)


def test_fig4_structure_and_energy_parts():
    sim = sk.Simulation(fig4())
    assert sim.roles == ["aa", "follower", "follower", "follower"]
    assert sim.active_agents == [0]
    # The graph is undirected: j in N_i iff i in N_j.
    nb = [set(a.tolist()) for a in sim.neighbors()]
    assert all(i in nb[j] for i in range(4) for j in nb[i])
    e = sim.energy()
    assert e["J"] == pytest.approx(e["V_a"] + e["V_l"] + e["H"], rel=1e-12)
    m = sim.metrics()
    assert m["J"] == e["J"] and m["t"] == 0.0


def test_step_loop_equals_run():
    """`step()` until t_end with the stop time there is `run()`: the same state, to the bit."""
    scenario = sk.Scenario.preset("hierarchy-12").with_(**{"sim.t_end": 80.0})
    a = sk.Simulation(scenario)
    a.stop_time = scenario.t_end
    steps = 0
    while a.t < scenario.t_end:
        a.step()
        steps += 1
    assert steps >= 1000
    run = sk.Simulation(scenario).run()
    assert run.summary["steps_accepted"] == steps
    last = run.trajectory[(run.trajectory.t == scenario.t_end) & (run.trajectory.id > 0)]
    assert np.array_equal(last[["x", "y"]].to_numpy(), a.positions)
    assert np.array_equal(last[["vx", "vy"]].to_numpy(), a.velocities)


def test_step_n_equals_n_steps():
    a, b = sk.Simulation(fig4()), sk.Simulation(fig4())
    t = a.step(1000)
    for _ in range(1000):
        b.step()
    assert t == a.t == b.t > 0
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
    assert a.stats["steps_accepted"] == 1000


def test_advance_to_ends_on_the_time():
    sim = sk.Simulation(fig4())
    sim.advance_to(2.5)
    assert sim.t == 2.5
    sim.stop_time = 3.0
    with pytest.raises(sk.SimulationError, match="stop time"):
        sim.advance_to(4.0)
    assert sim.t == 3.0


def test_seed_changes_the_initial_state():
    a, b, c = sk.Simulation(fig4(), seed=1), sk.Simulation(fig4(), seed=1), sk.Simulation(fig4(), seed=2)
    assert np.array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)
    assert a.seed == 1


def test_bad_scenario_raises_scenario_error_naming_the_key():
    text = sk.Scenario.preset("paper-fig4").to_toml()
    lines = text.splitlines()
    at = next(k for k, line in enumerate(lines) if line.strip().startswith("d_a"))
    lines[at] = "d_a = -3.0"
    with pytest.raises(sk.ScenarioError) as e:
        sk.Scenario.from_str("\n".join(lines), origin="bad.toml")
    assert isinstance(e.value, ValueError)
    d = next(d for d in e.value.diagnostics if d.key == "potential.d_a")
    assert d.line == at + 1 and d.severity == "error" and d.file == "bad.toml"
    assert d.found == "-3.0" or d.found.startswith("-3")
    assert d.expected
    assert "potential.d_a" in str(e.value)


def test_edits_by_key_path():
    s = fig4()
    t = s.with_(**{"gains.a": 5.0}, sim__t_end=7)
    assert t.t_end == 7 and s.t_end == 50
    assert "a = 5.0" in t.to_toml()
    with pytest.raises(sk.ScenarioError) as e:
        s.set("gains.nope", 1)
    assert e.value.diagnostics[0].key == "gains.nope"
    assert "expected one of a, b" in str(e.value)
    s.set("sim.t_end", 9.0)
    assert s.t_end == 9.0
    with pytest.raises(TypeError):
        s.set("gains.a", object())
    assert s.validate() == []
    assert pickle.loads(pickle.dumps(s)) == s


def test_unknown_preset_and_missing_file():
    with pytest.raises(ValueError, match="paper-fig4"):
        sk.Scenario.preset("paper-fig5x")
    with pytest.raises(FileNotFoundError):
        sk.Scenario.from_toml("/nonexistent/s.toml")


def test_a_thread_runs_and_reads_during_a_long_run():
    """The GIL is released: another thread spins and reads `t` as it moves;
    a property that needs the state waits for the run instead of failing."""
    sim = sk.Simulation(fig4())
    done = threading.Event()
    counts, seen, shapes = [0], [], []

    def spin():
        while not done.is_set():
            counts[0] += 1
            seen.append(sim.t)

    def read():
        time.sleep(0.1)
        shapes.append(sim.positions.shape)  # waits for the run, never "Already borrowed"

    threads = [threading.Thread(target=spin), threading.Thread(target=read)]
    for th in threads:
        th.start()
    try:
        t0 = time.perf_counter()
        sim.run(t_end=6000.0, record_every=1.0)
        took = time.perf_counter() - t0
    finally:
        done.set()
        for th in threads:
            th.join()
    assert counts[0] > 1000, f"the other thread ran {counts[0]} times in {took:.2f} s"
    assert len(set(seen)) > 10 and max(seen) == 6000.0, f"t moved while the run went on ({took:.2f} s)"
    assert shapes == [(4, 2)]


def test_ctrl_c_interrupts_a_run_and_the_simulation_goes_on(ctrl_c):
    sim = sk.Simulation(fig4())
    sent = []

    def interrupt():
        time.sleep(0.5)
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    th = threading.Thread(target=interrupt)
    th.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run(t_end=1e6, record_every=10.0)
        caught = time.perf_counter()
    finally:
        th.join()
    assert caught - sent[0] < 0.2, f"{caught - sent[0]:.3f} s from SIGINT to KeyboardInterrupt"
    t = sim.t
    assert 0 < t < 1e6
    sim.step()
    assert sim.t > t
    assert np.isfinite(sim.positions).all()


def test_ctrl_c_interrupts_step_n(ctrl_c):
    sim = sk.Simulation(fig4())
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        sim.step(10**9)
    timer.join()
    sim.step()


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_no_memory_growth_over_1000_simulations():
    scenario = fig4()
    for _ in range(100):
        sk.Simulation(scenario).step(5)
    gc.collect()
    before = rss_bytes()
    for _ in range(1000):
        sim = sk.Simulation(scenario)
        sim.step(5)
        _ = sim.positions
        del sim
    gc.collect()
    grown = rss_bytes() - before
    assert grown < 8 * 2**20, f"RSS grew by {grown / 2**20:.1f} MiB over 1000 simulations"


def test_run_tables_export():
    run = sk.Simulation(fig4(**{"sim.t_end": 1.0})).run()
    assert list(run.trajectory.columns) == ["t", "id", "role", "x", "y", "vx", "vy"]
    assert run.trajectory["id"].dtype == np.int64
    assert len(run.trajectory) == 101 * 5
    pl = pytest.importorskip("polars")
    p = run.to_polars("metrics")
    assert isinstance(p, pl.DataFrame) and p.columns == list(run.metrics.columns)
    pytest.importorskip("pyarrow")
    a = run.to_arrow()
    assert a.num_rows == len(run.trajectory)
