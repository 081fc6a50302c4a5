"""Benchmark: what calling skein from Python costs.

1. The Python-side overhead of one ``Simulation.step()`` on paper-fig4: the
   time per step of a loop of ``step()`` calls minus that of one
   ``step(n)`` call doing the same steps in Rust (target: under 5 µs).
2. A 10⁴-agent run (the ``swarm-10k`` preset) from Python against the same
   run from the CLI (``skein run``), both their ``summary.json`` wall times
   (the simulation alone) and the whole calls (target: within 5 %).

    python crates/skein-py/bench/overhead.py [--skein target/release/skein] [--preset swarm-10k]

Build both in release for numbers worth reporting (``maturin build
--release``, ``cargo build --release -p skein-cli``).
"""

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import skein_swarm as sk


def step_overhead(steps: int) -> None:
    scenario = sk.Scenario.preset("paper-fig4").with_(**{"sim.t_end": 1e9})
    best_loop = best_batch = float("inf")
    for _ in range(5):
        a, b = sk.Simulation(scenario), sk.Simulation(scenario)
        t0 = time.perf_counter()
        for _ in range(steps):
            a.step()
        best_loop = min(best_loop, (time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        b.step(steps)
        best_batch = min(best_batch, (time.perf_counter() - t0) / steps)
        assert a.t == b.t, "the same steps"
    print(f"paper-fig4, {steps} steps, best of 5:")
    print(f"  step() in a Python loop : {best_loop * 1e6:8.3f} µs per step")
    print(f"  step({steps}) in Rust   : {best_batch * 1e6:8.3f} µs per step")
    print(f"  Python-side overhead    : {(best_loop - best_batch) * 1e6:8.3f} µs per step() (target < 5 µs)")


def large_run(skein: str, preset: str) -> None:
    scenario = sk.Scenario.preset(preset)
    t0 = time.perf_counter()
    run = sk.Simulation(scenario).run()
    py_total = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        t0 = time.perf_counter()
        subprocess.run([skein, "run", "--preset", preset, "--out", str(out), "--quiet"], check=True, capture_output=True)
        cli_total = time.perf_counter() - t0
        cli = json.loads((out / "summary.json").read_text())
    py_sim, cli_sim = run.summary["wall_time_s"], cli["wall_time_s"]
    same = all(run.summary[k] == cli[k] for k in run.summary if k != "wall_time_s")
    print(f"{preset}: {scenario.agents} agents, t_end {scenario.t_end} s; same summary as the CLI: {same}")
    print(f"  simulation (summary wall_time_s): Python {py_sim:.3f} s, CLI {cli_sim:.3f} s, ratio {py_sim / cli_sim:.3f}")
    print(f"  whole call (incl. validation, recording / writing files): Python {py_total:.3f} s, CLI {cli_total:.3f} s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--skein", default="target/release/skein", help="the skein binary to compare with")
    p.add_argument("--preset", default="swarm-10k")
    p.add_argument("--steps", type=int, default=100_000)
    args = p.parse_args()
    step_overhead(args.steps)
    large_run(args.skein, args.preset)


if __name__ == "__main__":
    main()
