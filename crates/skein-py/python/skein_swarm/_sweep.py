"""``skein sweep`` from Python, on any ``concurrent.futures.Executor``."""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Dict, Iterable, List, Optional

import pandas as pd

from . import _native

#: The columns of ``sweep.csv`` after the swept key's.
COLUMNS = [
    "seed",
    "status",
    "t_reached",
    "final_max_velocity_error",
    "final_aa_position_error",
    "final_formation_error_max",
    "min_pair_distance",
    "collision_count",
    "min_obstacle_clearance",
    "lambda_min_La_min",
    "wall_time_ms",
    "reason",
]


def _nan(x):
    return float("nan") if x is None else x


def _run_point(text: str, origin: str, seed: Optional[int]) -> Dict[str, Any]:
    """One point of a sweep: the row of ``skein sweep`` (a module-level
    function, so that process pools and clusters can pickle it)."""
    try:
        s = json.loads(_native.run_summary(text, origin, seed))
    except _native.SimulationError as e:
        return {"seed": seed, "status": "failed", "reason": str(e)}
    formation = [e for e in s["final_formation_error"] if e is not None]
    return {
        "seed": s["seed"],
        "status": s["status"],
        "t_reached": s["t_reached"],
        "final_max_velocity_error": _nan(s["final_max_velocity_error"]),
        "final_aa_position_error": _nan(s["final_aa_position_error"]),
        "final_formation_error_max": max(formation) if formation else None,
        "min_pair_distance": _nan(s["min_pair_distance"]),
        "collision_count": s["collision_count"],
        "min_obstacle_clearance": s["min_obstacle_clearance"],
        "lambda_min_La_min": s["lambda_min_La_min"],
        "wall_time_ms": s["wall_time_s"] * 1e3,
        "reason": s.get("reason"),
    }


def sweep(
    scenario: "_native.Scenario",
    param: str,
    values: Iterable[Any],
    seeds: Optional[Iterable[int]] = None,
    executor=None,
) -> pd.DataFrame:
    """Runs ``scenario`` for each value of the key ``param`` (a key path, as
    ``skein sweep --param``: ``gains.a``, ``potential.d_a``,
    ``alliances.0.offset``) and each seed (None: the scenario's), and returns
    one row per run, by value then seed: the rows of ``skein sweep``
    (``sweep.csv``'s columns, the key's first).

    Every point is validated before any run starts (a bad value raises
    :class:`ScenarioError` and runs nothing). Each run computes what ``skein
    run`` would summarise, writing nothing. ``executor``: any
    ``concurrent.futures.Executor`` (a ``ProcessPoolExecutor``, a
    ``dask.distributed`` client's ``get_executor()``, ...) or anything with
    ``submit(fn, *args)`` returning a future; None runs the points on a
    thread pool of ``os.cpu_count()`` threads (runs release the GIL).
    """
    values = list(values)
    seed_list: List[Optional[int]] = [None] if seeds is None else [int(s) for s in seeds]
    points = []
    for value in values:
        edited = scenario.with_(**{param: value})
        points += [(value, edited.to_toml(), edited.origin, seed) for seed in seed_list]
    own = executor is None
    if own:
        executor = ThreadPoolExecutor(max_workers=os.cpu_count() or 1)
    try:
        futures = [executor.submit(_run_point, text, origin, seed) for _, text, origin, seed in points]
        rows = [f.result() for f in futures]
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
    table = pd.DataFrame([{param: value, **row} for (value, *_), row in zip(points, rows)], columns=[param] + COLUMNS)
    table["seed"] = table["seed"].astype("int64")
    table["collision_count"] = table["collision_count"].fillna(0).astype("int64")
    return table
