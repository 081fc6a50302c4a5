"""``skein tune`` from Python: CMA-ES over scenario keys, over seeds."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Dict, Iterable, Mapping, Optional, Tuple

import pandas as pd

from . import _native


@dataclass
class Tuned:
    """The result of :func:`tune`.

    - ``table``: every evaluation, one row each, by generation then rank
      (``tune.csv``'s columns: ``generation``, ``index``, the keys' values,
      the objective and its terms, the candidate's ``y0``, ``y1``, ...).
    - ``best``: the best point's keys and values (the smallest objective,
      the earliest on a tie); empty when nothing was evaluated.
    - ``best_row``: its row of ``table`` (None when empty).
    - ``scenario``: the scenario with the best values set.
    - ``stopped_by``: the budget or CMA-ES's stopping rule.
    """

    table: pd.DataFrame
    best: Dict[str, float]
    best_row: Optional[pd.Series]
    scenario: "_native.Scenario"
    stopped_by: str


_TERMS = [
    ("objective", "objective"),
    ("feasible", "feasible"),
    ("cost", "cost"),
    ("violation", "violation"),
    ("infeasible_seeds", "infeasible_seeds"),
    ("velocity_settling_mean", "velocity_settling_mean"),
    ("velocity_settling_worst", "velocity_settling_worst"),
    ("aa_settling_mean", "aa_settling_mean"),
    ("aa_settling_worst", "aa_settling_worst"),
    ("control_effort_mean", "control_effort_mean"),
    ("min_pair_distance_worst", "min_pair_distance"),
    ("max_u_worst", "max_u"),
    ("worst_seed", "worst_seed"),
    ("velocity_unsettled", "velocity_unsettled"),
    ("aa_unsettled", "aa_unsettled"),
]


def _nan(x):
    return float("nan") if x is None else x


def tune(
    scenario: "_native.Scenario",
    params: Mapping[str, Tuple[float, float]],
    *,
    log: Iterable[str] = (),
    seeds: Optional[Iterable[int]] = None,
    budget: int = 40,
    population: Optional[int] = None,
    tune_seed: int = 0,
) -> Tuned:
    """Tunes the keys of ``params`` (key path → ``(low, high)``, as ``skein
    tune --param KEY=LOW..HIGH``; the keys in ``log`` on a log scale) with
    CMA-ES against the scenario's ``[tune]`` objective over ``seeds`` (None:
    the scenario's seed), with ``budget`` evaluations in whole generations of
    ``population`` points (default ``4 + ⌊3 ln n⌋``), CMA-ES drawing from
    ``tune_seed``. The same arguments give the same table as ``skein
    tune``'s ``tune.csv``, to the bit. Bad keys, ranges or budgets raise
    ``ValueError`` before any run; Ctrl-C stops after the runs in progress
    and raises ``KeyboardInterrupt``. Writes nothing.
    """
    specs = [f"{key}={float(lo)!r}..{float(hi)!r}" for key, (lo, hi) in params.items()]
    seed_list = [int(scenario.seed)] if seeds is None else [int(s) for s in seeds]
    raw = json.loads(
        _native.tune_json(
            scenario.to_toml(), scenario.origin, specs, list(log), seed_list, int(budget), population, int(tune_seed)
        )
    )
    keys = [p["key"] for p in raw["params"]]
    rows = []
    for r in raw["rows"]:
        row = {"generation": r["generation"], "index": r["index"]}
        row.update({k: v for k, v in zip(keys, r["values"])})
        row.update({col: _nan(r[field]) for col, field in _TERMS})
        row.update({f"y{k}": y for k, y in enumerate(r["y"])})
        row["reason"] = r.get("reason") or ""
        rows.append(row)
    columns = ["generation", "index", *keys, *(c for c, _ in _TERMS), *(f"y{k}" for k in range(len(keys))), "reason"]
    table = pd.DataFrame(rows, columns=columns)
    best_at = raw["best"]
    if best_at is None:
        return Tuned(table, {}, None, scenario, raw["stopped_by"])
    best = dict(zip(keys, raw["rows"][best_at]["values"]))
    return Tuned(table, best, table.iloc[best_at], scenario.with_(**best), raw["stopped_by"])
