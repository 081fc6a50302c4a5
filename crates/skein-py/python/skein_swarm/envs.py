"""Reinforcement-learning environments over skein's formation controller.

Needs the extra ``[rl]`` (``pip install 'skein-swarm[rl]'``: Gymnasium and
PettingZoo); the rest of ``skein_swarm`` never imports them.

- :class:`FormationParallelEnv`: a PettingZoo ``ParallelEnv``, one agent per
  UAV. Each agent's action is an acceleration ``(dim,)`` in ``[-1, 1]``, times
  ``max_action``, *added* to what
  skein's formation controller commands (``mode="add"``, residual learning)
  or *replacing* it (``mode="replace"``).
- :class:`FormationEnv`: the same swarm as one centralised Gymnasium ``Env``
  (the actions of all agents in one ``(N·dim,)`` vector, the observations
  concatenated, the rewards summed).

The swarm is a double integrator ``x'' = u``, stepped by semi-implicit Euler
with ``dt``; the formation controller is :func:`skein_swarm.control` (the
code the simulation runs for each agent) on the communication graph of the
scenario at ``t = 0`` (fixed-topology scenarios, such as the default
``paper-fig4``, keep it for the whole run), every other agent sensed for the
pair potential, the leader heard by each alliance's AA.

Observation of agent ``i`` (float64): its position and velocity; the
positions and velocities relative to it of the ``sensed`` nearest other
agents (zeros where there are fewer); the leader's state relative to it for
an AA (zeros for a follower) and a flag ``1`` for an AA.

Reward of agent ``i``: ``−(formation error + velocity error) − penalty ×
collisions``, where the formation error is the RMS of ``|x_i − x_j| − d_a``
over its neighbours, the velocity error ``|v_i − v_l|`` and collisions the
number of agents within ``d_safe``. An episode is truncated at the scenario's
``t_end``.
"""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - depends on the extras installed
    raise ImportError("skein_swarm.envs needs the [rl] extra: pip install 'skein-swarm[rl]'") from e

from . import _native
from ._analyze import analyze
from ._control import control


class _Swarm:
    """The shared dynamics of both environments."""

    def __init__(self, scenario, dt: float, mode: str, sensed: int, max_action: float, collision_penalty: float):
        if mode not in ("add", "replace"):
            raise ValueError(f"mode: found {mode!r}, expected 'add' or 'replace'")
        if not dt > 0:
            raise ValueError(f"dt: found {dt}, expected a step > 0")
        self.scenario = scenario if scenario is not None else _native.Scenario.preset("paper-fig4")
        self.dt, self.mode, self.max_action, self.penalty = float(dt), mode, float(max_action), float(collision_penalty)
        a = analyze(self.scenario)
        self.d_a = a["spacing"]["d_a"]["euclidean"]
        self.d_safe = a["spacing"]["d_safe"]["euclidean"]
        self.n, self.dim = self.scenario.agents, self.scenario.dim
        self.sensed = min(int(sensed), self.n - 1)
        self.steps = int(round(self.scenario.t_end / self.dt))
        self.obs_dim = 2 * self.dim + 2 * self.dim * self.sensed + 2 * self.dim + 1

    def reset(self, seed: int) -> None:
        sim = _native.Simulation(self.scenario, seed=seed)
        self.sim = sim
        self.x = np.array(sim.positions)
        self.v = np.array(sim.velocities)
        self.t, self.k = 0.0, 0
        self.alliance = np.array(sim.alliances)
        self.is_aa = np.array([r == "aa" for r in sim.roles])
        nb = sim.neighbors()
        self.neighbors = nb
        self.width = max(1, max(len(a) for a in nb))
        self.others = np.array([[j for j in range(self.n) if j != i] for i in range(self.n)], dtype=np.int64).reshape(
            self.n, self.n - 1
        )

    def leader(self) -> Dict[str, np.ndarray]:
        return self.sim.leader_at(self.t)

    def formation_control(self) -> np.ndarray:
        n, d = self.n, self.dim
        nx = np.full((n, self.width, d), np.nan)
        nv = np.full((n, self.width, d), np.nan)
        for i, a in enumerate(self.neighbors):
            nx[i, : len(a)], nv[i, : len(a)] = self.x[a], self.v[a]
        l = self.leader()
        sx = self.x[self.others] if n > 1 else np.zeros((n, 0, d))
        sa = self.alliance[self.others] if n > 1 else np.zeros((n, 0), dtype=np.int64)
        return control(
            self.scenario, np.arange(n), self.x, self.v, nx, nv, l["x"], l["v"], l["u"],
            sensed_x=sx, sensed_alliance=sa, t=self.t,
        )

    def step(self, actions: np.ndarray) -> None:
        # Actions in [-1, 1] (the normalised box RL libraries expect), scaled to max_action.
        a = self.max_action * np.clip(np.asarray(actions, dtype=np.float64).reshape(self.n, self.dim), -1.0, 1.0)
        u = a if self.mode == "replace" else self.formation_control() + a
        self.v = self.v + self.dt * u
        self.x = self.x + self.dt * self.v
        self.k += 1
        self.t = self.k * self.dt

    def observations(self) -> np.ndarray:
        n, d = self.n, self.dim
        out = np.zeros((n, self.obs_dim))
        out[:, :d], out[:, d : 2 * d] = self.x, self.v
        l = self.leader()
        for i in range(n):
            rel = self.x[self.others[i]] - self.x[i]
            near = self.others[i][np.argsort(np.einsum("ij,ij->i", rel, rel), kind="stable")[: self.sensed]]
            block = np.concatenate([self.x[near] - self.x[i], self.v[near] - self.v[i]], axis=1).ravel()
            out[i, 2 * d : 2 * d + block.size] = block
            if self.is_aa[i]:
                at = 2 * d + 2 * d * self.sensed
                out[i, at : at + d], out[i, at + d : at + 2 * d] = l["x"] - self.x[i], l["v"] - self.v[i]
                out[i, -1] = 1.0
        return out

    def rewards(self) -> np.ndarray:
        l = self.leader()
        diff = self.x[:, None, :] - self.x[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        r = np.zeros(self.n)
        for i, a in enumerate(self.neighbors):
            form = float(np.sqrt(np.mean((dist[i, a] - self.d_a) ** 2))) if len(a) else 0.0
            vel = float(np.linalg.norm(self.v[i] - l["v"]))
            hits = int(np.sum(dist[i] <= self.d_safe)) - 1
            r[i] = -(form + vel) - self.penalty * hits
        return r


class FormationParallelEnv(ParallelEnv):
    """A PettingZoo ``ParallelEnv`` of a skein swarm (module docs): agents
    ``"uav_1"`` … ``"uav_N"``, each acting with an acceleration.

    ``scenario``: a :class:`skein_swarm.Scenario` (default ``paper-fig4``);
    ``dt``: the control step; ``mode``: ``"add"`` (the action is added to the
    formation controller's acceleration) or ``"replace"``; ``sensed``: how
    many nearest agents each observes; ``max_action``: the acceleration of an
    action of 1 (actions lie in ``[-1, 1]``);
    ``collision_penalty``: per agent within ``d_safe``.
    """

    metadata = {"name": "skein_formation_v0", "render_modes": []}

    def __init__(self, scenario=None, dt: float = 0.05, mode: str = "add", sensed: int = 3,
                 max_action: float = 5.0, collision_penalty: float = 10.0):
        self._swarm = _Swarm(scenario, dt, mode, sensed, max_action, collision_penalty)
        self.possible_agents = [f"uav_{i + 1}" for i in range(self._swarm.n)]
        self.agents = []
        self.render_mode = None
        s = self._swarm
        self._obs_space = spaces.Box(-np.inf, np.inf, shape=(s.obs_dim,), dtype=np.float64)
        self._act_space = spaces.Box(-1.0, 1.0, shape=(s.dim,), dtype=np.float64)
        self._rng = np.random.default_rng()

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self):
        o = self._swarm.observations()
        return {a: o[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            for i, a in enumerate(self.possible_agents):
                self._act_space.seed(seed + i)
        self._swarm.reset(int(self._rng.integers(0, 2**63 - 1)))
        self.agents = list(self.possible_agents)
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        s = self._swarm
        act = np.zeros((s.n, s.dim))
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act[i] = actions[a]
        s.step(act)
        obs, r = self._obs(), s.rewards()
        done = s.k >= s.steps
        rewards = {a: float(r[i]) for i, a in enumerate(self.possible_agents)}
        terminations = {a: False for a in self.agents}
        truncations = {a: done for a in self.agents}
        infos = {a: {"t": s.t} for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def render(self):
        return None

    def close(self):
        pass


class FormationEnv(gymnasium.Env):
    """The swarm as one centralised Gymnasium ``Env`` (module docs): action
    ``(N·dim,)``, observation the agents' observations concatenated, reward
    their sum. Parameters as :class:`FormationParallelEnv`.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario=None, dt: float = 0.05, mode: str = "add", sensed: int = 3,
                 max_action: float = 5.0, collision_penalty: float = 10.0, render_mode=None):
        self._swarm = s = _Swarm(scenario, dt, mode, sensed, max_action, collision_penalty)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(s.n * s.obs_dim,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(s.n * s.dim,), dtype=np.float64)

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        super().reset(seed=seed)
        self._swarm.reset(int(self.np_random.integers(0, 2**63 - 1)))
        return self._swarm.observations().ravel(), {}

    def step(self, action):
        s = self._swarm
        s.step(action)
        reward = float(s.rewards().sum())
        return s.observations().ravel(), reward, False, s.k >= s.steps, {"t": s.t}
