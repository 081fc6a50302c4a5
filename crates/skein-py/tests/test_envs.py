"""The RL environments pass their libraries' API checkers and fly skein's law."""

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import skein_swarm as sk  # noqa: E402
from skein_swarm.envs import FormationEnv, FormationParallelEnv  # noqa: E402


def short(**edits):
    return sk.Scenario.preset("paper-fig4").with_(**{"sim.t_end": 2.0, **edits})


def test_pettingzoo_parallel_api():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(FormationParallelEnv(short()), num_cycles=50)


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(FormationEnv(short()), skip_render_check=True)


def test_zero_actions_fly_the_formation_controller():
    """With zero residual actions the agents approach the leader's velocity, as the simulation's do."""
    env = FormationParallelEnv(sk.Scenario.preset("paper-fig4").with_(**{"sim.t_end": 20.0}), dt=0.01)
    obs, _ = env.reset(seed=0)
    first = None
    while env.agents:
        obs, rewards, term, trunc, info = env.step({a: np.zeros(2) for a in env.agents})
        first = first or rewards
    s = env._swarm
    v_l = s.leader()["v"]
    assert np.abs(s.v - v_l).max() < 0.1
    assert sum(rewards.values()) > sum(first.values())


def test_replace_mode_with_zero_action_keeps_velocities():
    env = FormationParallelEnv(short(), mode="replace")
    env.reset(seed=1)
    v0 = env._swarm.v.copy()
    env.step({a: np.zeros(2) for a in env.agents})
    assert np.array_equal(env._swarm.v, v0)


def test_observation_holds_the_leader_for_the_aa_only():
    env = FormationParallelEnv(short())
    obs, _ = env.reset(seed=2)
    assert obs["uav_1"][-1] == 1.0 and obs["uav_2"][-1] == 0.0
    assert not obs["uav_2"][-5:-1].any()
