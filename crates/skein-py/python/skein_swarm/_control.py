"""The one-agent formation controller as a plain, vectorised function."""

from __future__ import annotations

from typing import Optional

import numpy as np

from . import _native


def _rows(a, m: int, dim: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape == (dim,):
        a = np.broadcast_to(a, (m, dim))
    return np.ascontiguousarray(a)


def control(
    scenario: "_native.Scenario",
    agent,
    x,
    v,
    neighbor_x,
    neighbor_v,
    leader_x,
    leader_v,
    leader_u=None,
    sensed_x=None,
    sensed_alliance=None,
    t: float = 0.0,
) -> np.ndarray:
    """The accelerations ``u_i`` of skein's formation controller
    (docs/model.md §7, eq. 13) for ``M`` agents at once, from what each
    knows — the code the simulation runs for each agent, so that skein's
    control law drops into another simulator.

    - ``scenario``: the parameters (gains, potentials, alliances, offsets, limits).
    - ``agent``: ``(M,)`` ints, which agent of the scenario each row is (0-based;
      a scalar for one agent).
    - ``x``, ``v``: ``(M, dim)``, its own position and velocity.
    - ``neighbor_x``, ``neighbor_v``: ``(M, K, dim)``, the states its communication
      neighbours sent (rows of NaN where it has fewer than ``K``), in the order
      of ``Simulation.neighbors()``.
    - ``leader_x``, ``leader_v``, ``leader_u``: ``(dim,)`` or ``(M, dim)``, the
      virtual leader's state (an AA hears it; ``leader_u`` defaults to zero).
    - ``sensed_x``: ``(M, S, dim)``, the agents it senses for the pair potential
      (default: the neighbours; ascending index for the simulation's bits);
      ``sensed_alliance``: ``(M, S)`` their alliances (default: its own).
    - ``t``: the time (the feed-forward ``u_l`` is the scenario leader's at ``t``).

    Returns a float64 ``(M, dim)`` array (``(dim,)`` for a scalar ``agent``).
    """
    scalar = np.ndim(agent) == 0
    agent = np.atleast_1d(np.asarray(agent, dtype=np.int64))
    m, dim = len(agent), scenario.dim
    x, v = _rows(x, m, dim, "x"), _rows(v, m, dim, "v")
    nx = np.asarray(neighbor_x, dtype=np.float64)
    nv = np.asarray(neighbor_v, dtype=np.float64)
    if scalar and nx.ndim == 2:
        nx, nv = nx[None], nv[None]
    lx, lv = _rows(leader_x, m, dim, "leader_x"), _rows(leader_v, m, dim, "leader_v")
    lu = _rows(np.zeros(dim) if leader_u is None else leader_u, m, dim, "leader_u")
    sx = None if sensed_x is None else np.ascontiguousarray(np.asarray(sensed_x, dtype=np.float64))
    if scalar and sx is not None and sx.ndim == 2:
        sx = sx[None]
    sa = None if sensed_alliance is None else np.ascontiguousarray(np.asarray(sensed_alliance, dtype=np.int64))
    if scalar and sa is not None and sa.ndim == 1:
        sa = sa[None]
    u = _native.control(
        scenario, agent, x, v, np.ascontiguousarray(nx), np.ascontiguousarray(nv), lx, lv, lu, sx, sa, float(t)
    )
    return u[0] if scalar else u
