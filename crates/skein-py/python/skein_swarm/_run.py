"""A run's tables and summary: from a :class:`Simulation` or a CLI output folder."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np
import pandas as pd

#: The role names of the trajectory's ``role`` column, in code order.
ROLES = ["leader", "aa", "follower", "failed"]

_INT_COLUMNS = {"id", "graph_switches", "messages_sent", "messages_delivered", "messages_lost"}


def _roles(values) -> pd.Categorical:
    return pd.Categorical(values, categories=ROLES)


class Run:
    """A run: ``trajectory`` and ``metrics`` as :class:`pandas.DataFrame`,
    ``summary`` as a dict.

    ``trajectory`` has the columns of ``skein run``'s ``trajectory.csv``
    (``t, id, role, x, y[, z], vx, vy[, vz]``; one row per agent per output
    time, id 0 the virtual leader; ``role`` a categorical of ``leader, aa,
    follower, failed``); ``metrics`` those of ``metrics.csv``; ``summary`` the
    keys of ``summary.json``. The same seed gives the same numbers as the
    CLI, to the bit (but for ``wall_time_s``).
    """

    def __init__(self, trajectory: pd.DataFrame, metrics: pd.DataFrame, summary: Dict[str, Any]):
        self.trajectory = trajectory
        self.metrics = metrics
        self.summary = summary

    @classmethod
    def _from_native(cls, d: Dict[str, Any]) -> "Run":
        tr = dict(d["trajectory"])
        tr["role"] = pd.Categorical.from_codes(tr["role"].astype(np.int8), categories=d["roles"])
        trajectory = pd.DataFrame(tr, copy=False)
        metrics = pd.DataFrame(dict(d["metrics"]), copy=False)
        return cls(trajectory, metrics, json.loads(d["summary"]))

    def to_arrow(self, table: str = "trajectory"):
        """``table`` (``"trajectory"`` or ``"metrics"``) as a :class:`pyarrow.Table` (needs pyarrow)."""
        import pyarrow as pa

        return pa.Table.from_pandas(self._table(table), preserve_index=False)

    def to_polars(self, table: str = "trajectory"):
        """``table`` (``"trajectory"`` or ``"metrics"``) as a :class:`polars.DataFrame` (needs polars)."""
        import polars as pl

        return pl.from_pandas(self._table(table))

    def _table(self, table: str) -> pd.DataFrame:
        if table == "trajectory":
            return self.trajectory
        if table == "metrics":
            return self.metrics
        raise ValueError(f"table: found {table!r}, expected 'trajectory' or 'metrics'")

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Run(name={s.get('name')!r}, status={s.get('status')!r}, t_reached={s.get('t_reached')}, "
            f"trajectory={len(self.trajectory)} rows, metrics={len(self.metrics)} rows)"
        )


def _read_table(folder: Path, stem: str) -> Optional[pd.DataFrame]:
    csv, parquet = folder / f"{stem}.csv", folder / f"{stem}.parquet"
    if csv.exists():
        # The shortest decimal skein writes must parse back to the same bits:
        # pandas 3 parses so by default, older pandas with "round_trip".
        exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
        df = pd.read_csv(csv, dtype={"role": str}, **exact)
    elif parquet.exists():
        try:
            import pyarrow.parquet as pq
        except ImportError as e:
            raise ImportError(f"{parquet} needs pyarrow: pip install 'skein-swarm[arrow]'") from e
        df = pq.read_table(parquet).to_pandas()
    else:
        return None
    for c in df.columns:
        if c in _INT_COLUMNS:
            df[c] = df[c].astype(np.int64)
    if "role" in df.columns:
        df["role"] = _roles(df["role"])
    return df


def load_run(folder: "str | os.PathLike[str]") -> Run:
    """Reads a ``skein run`` output folder (CSV or Parquet) into a :class:`Run`.

    ``summary.json`` is required; a folder without a trajectory (``[output]
    trajectory = false``) gives an empty ``trajectory``.
    """
    folder = Path(folder)
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise FileNotFoundError(f"{folder}: no summary.json, expected the output folder of `skein run`")
    summary = json.loads(summary_path.read_text())
    metrics = _read_table(folder, "metrics")
    if metrics is None:
        raise FileNotFoundError(f"{folder}: neither metrics.csv nor metrics.parquet")
    trajectory = _read_table(folder, "trajectory")
    if trajectory is None:
        trajectory = pd.DataFrame()
    return Run(trajectory, metrics, summary)
