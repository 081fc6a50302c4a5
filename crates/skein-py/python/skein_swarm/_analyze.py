"""What ``skein analyze --json`` prints, with numpy arrays for the matrices."""

from __future__ import annotations

import json
from typing import Any, Dict, Optional

import numpy as np

from . import _native


def analyze(scenario: "_native.Scenario", seed: Optional[int] = None) -> Dict[str, Any]:
    """The analysis of ``scenario`` at ``t_0`` (docs/model.md §3, §6, §8), as
    ``skein analyze --json`` prints it (ids 1-based; infinities and NaN as
    None): ``lambda_min_La``, ``lambda_2``, ``connectivity_assumption``,
    ``cut_off_agents``, ``energy`` (``J``, ``V_a``, ``V_l``, ``H``, ``V_min``,
    ``J_plus``), ``dwell``, ``closest_pair``, ``spacing``,
    ``theorem2_hypotheses``, and for ``N ≤ 20`` ``matrices`` ``A``, ``L``,
    ``B``, ``La`` as float64 ``(N, N)`` arrays.
    """
    out = json.loads(_native.analyze_json(scenario.to_toml(), scenario.origin, seed))
    if out.get("matrices") is not None:
        out["matrices"] = {k: np.array(v, dtype=np.float64) for k, v in out["matrices"].items()}
    return out
