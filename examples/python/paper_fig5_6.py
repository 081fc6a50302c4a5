"""The paper's Fig. 5 (positions) and Fig. 6 (velocities) from Python.

Runs the ``paper-fig4`` preset (a virtual leader and four agents, one AA,
fixed topology, 50 s) with skein's Rust core and draws each coordinate of
each agent and of the leader against time with matplotlib, as ``skein plot``
draws its ``positions`` and ``velocities`` figures::

    python examples/python/paper_fig5_6.py [--out DIR] [--seed N]

Writes ``DIR/fig5_positions.png`` and ``DIR/fig6_velocities.png`` (default
``out/python-fig5-6``) and prints the final velocity error, which falls below
1e-2 as the agents reach consensus with the leader.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import skein_swarm as sk  # noqa: E402

COLOURS = {"leader": "black", "aa": "tab:red", "follower": "tab:blue"}


def figure(run: sk.Run, velocity: bool, path: Path) -> None:
    """One panel per coordinate, one line per agent and the leader, against time."""
    tr = run.trajectory
    axes = ["x", "y", "z"][: run.summary["dim"]]
    columns = [f"v{a}" for a in axes] if velocity else axes
    fig, panels = plt.subplots(len(columns), 1, sharex=True, figsize=(8, 3 * len(columns)))
    for panel, column in zip(panels, columns):
        for agent_id, rows in tr.groupby("id"):
            role = str(rows["role"].iloc[0])
            label = "leader" if agent_id == 0 else f"agent {agent_id} ({role})"
            style = "--" if agent_id == 0 else "-"
            panel.plot(rows["t"], rows[column], style, color=COLOURS.get(role, "tab:gray"), lw=1.2, label=label)
        panel.set_ylabel(column)
        panel.grid(alpha=0.3)
    panels[0].legend(loc="best", fontsize="small")
    panels[-1].set_xlabel("t (s)")
    what = "velocities" if velocity else "positions"
    fig.suptitle(f"{run.summary['name']}: {what} (the paper's Fig. {6 if velocity else 5})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description="The paper's Fig. 5 and Fig. 6 from Python.")
    p.add_argument("--out", type=Path, default=Path("out/python-fig5-6"))
    p.add_argument("--seed", type=int, default=None, help="seed of the initial state (default: the preset's)")
    args = p.parse_args()
    run = sk.Simulation(sk.Scenario.preset("paper-fig4"), seed=args.seed).run()
    args.out.mkdir(parents=True, exist_ok=True)
    figure(run, velocity=False, path=args.out / "fig5_positions.png")
    figure(run, velocity=True, path=args.out / "fig6_velocities.png")
    print(f"final max velocity error {run.summary['final_max_velocity_error']:.3e}; figures in {args.out}")


if __name__ == "__main__":
    main()
