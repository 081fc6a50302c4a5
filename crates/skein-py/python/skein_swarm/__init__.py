"""skein from Python: UAV swarm formation control on skein's Rust core.

A virtual leader, active agents (AA) that lead alliances and hear the leader,
and followers that talk to their neighbours, driven by second-order consensus
with σ-norm potentials (docs/model.md of the skein repository).

- :class:`Scenario`: a validated scenario file (``from_toml``, ``from_str``,
  ``preset``; ``with_``/``set`` by the key paths of ``skein sweep``).
- :class:`Simulation`: a steppable run (``step``, ``advance_to``, ``run``);
  ``positions``/``velocities`` as read-only float64 ``(N, dim)`` copies.
- :class:`Run`: a run's trajectory and metrics as pandas DataFrames and its
  summary as a dict, the same as ``skein run``'s files; :func:`load_run`
  reads a ``skein run`` output folder into one.
- :func:`control`: the one-agent formation controller, vectorised.
- :func:`analyze`: what ``skein analyze --json`` prints.
- :func:`sweep`: ``skein sweep`` on any ``concurrent.futures.Executor``.
- :func:`tune`: ``skein tune``'s CMA-ES gain tuning over seeds, as a DataFrame.
- :mod:`skein_swarm.envs`: PettingZoo and Gymnasium environments (extra ``[rl]``).
"""

from ._native import (
    Diagnostic,
    Scenario,
    ScenarioError,
    Simulation,
    SimulationError,
    __version__,
)
from ._native import presets as _presets
from ._run import Run, load_run
from ._control import control
from ._analyze import analyze
from ._sweep import sweep
from ._tune import Tuned, tune


def presets():
    """The built-in scenarios: a dict of name to one-line description."""
    return dict(_presets())


__all__ = [
    "Diagnostic",
    "Run",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "SimulationError",
    "analyze",
    "control",
    "load_run",
    "presets",
    "sweep",
    "tune",
    "Tuned",
    "__version__",
]
