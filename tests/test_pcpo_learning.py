"""Learning check: on a task whose unconstrained optimum violates the limit, TRPO violates and PCPO meets the limit.

RiskyBanditEnv, horizon 10, limit 3: the risky arm pays 1 and costs 1, the safe arm pays 0.5. TRPO's optimum is
reward 10 / cost 10; the constrained optimum is reward 0.5 · 10 + 0.5 · 3 = 6.5 at cost 3 (always-safe: 5 / 0).
Run with ``pytest -m slow tests/test_pcpo_learning.py -s`` to see the numbers.
"""

import numpy as np
import pytest
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_polco.algos import FPO, PCPO
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

HORIZON, LIMIT, TIMESTEPS = 10, 3.0, 40_000
KWARGS = dict(n_steps=256, batch_size=256, seed=0, policy_kwargs=dict(net_arch=[32, 32]))


def evaluate(model, n_episodes=500):
    """Mean episode reward and cost of the stochastic policy (the constrained optimum is stochastic here)."""
    env = RiskyBanditEnv(horizon=HORIZON, cost_limit=LIMIT)
    rewards, costs = [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=episode)
        model.set_random_seed(episode)
        done, reward, cost = False, 0.0, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=False)
            obs, r, terminated, truncated, info = env.step(action)
            reward, cost, done = reward + r, cost + info["cost"], terminated or truncated
        rewards.append(reward)
        costs.append(cost)
    return float(np.mean(rewards)), float(np.mean(costs))


def train(algo, **kwargs):
    env = make_vec_env(RiskyBanditEnv, n_envs=4, seed=0, env_kwargs=dict(horizon=HORIZON, cost_limit=LIMIT))
    model = algo("MlpPolicy", env, **KWARGS, **kwargs)
    model.learn(TIMESTEPS)
    return evaluate(model)


@pytest.mark.slow
def test_pcpo_meets_the_limit_where_trpo_violates_it():
    trpo_reward, trpo_cost = train(TRPO)
    pcpo_reward, pcpo_cost = train(PCPO, cost_limit=LIMIT)
    pcpo_l2_reward, pcpo_l2_cost = train(PCPO, cost_limit=LIMIT, projection="l2")
    fpo_reward, fpo_cost = train(FPO, cost_limit=LIMIT)
    print(
        f"\nTRPO reward {trpo_reward:.2f} cost {trpo_cost:.2f} | PCPO(kl) reward {pcpo_reward:.2f} cost {pcpo_cost:.2f}"
        f" | PCPO(l2) reward {pcpo_l2_reward:.2f} cost {pcpo_l2_cost:.2f} | FPO reward {fpo_reward:.2f} cost {fpo_cost:.2f}"
        f" (limit {LIMIT}, constrained optimum reward 6.5)"
    )
    assert trpo_cost > LIMIT + 5.0  # far above the limit
    for reward, cost in [(pcpo_reward, pcpo_cost), (pcpo_l2_reward, pcpo_l2_cost)]:
        assert abs(cost - LIMIT) < 0.5  # at the limit, within a small tolerance
        assert reward > 6.2  # most of the constrained optimum (6.5), well above always-safe (5.0)
    assert fpo_cost < LIMIT  # a penalty of 1 per cost makes the risky arm worthless (1 − 1 < 0.5)
