"""Cost GAE and cost returns against hand-computed values, the buffers, and the time-limit bootstrap of costs."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_polco.algos import PCPO
from sb3_polco.algos.common.buffers import CostRolloutBuffer, DictCostRolloutBuffer, compute_gae
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

# One env, four steps: episode A is steps 0-1 (ends after step 1), episode B starts at step 2 and is still running.
COSTS = np.array([[1.0], [0.0], [2.0], [1.0]], dtype=np.float32)
VALUES = np.array([[0.5], [0.4], [0.3], [0.2]], dtype=np.float32)
STARTS = np.array([[1.0], [0.0], [1.0], [0.0]], dtype=np.float32)
LAST_VALUES = np.array([0.1], dtype=np.float32)
DONES = np.array([False])


def test_cost_gae_hand_computed_paper_defaults():
    # γ_C = 1, λ_C = 0.9:
    #   t=3: δ = 1 + 0.1 − 0.2 = 0.9,                 A = 0.9
    #   t=2: δ = 2 + 0.2 − 0.3 = 1.9,                 A = 1.9 + 0.9·0.9 = 2.71
    #   t=1: δ = 0 − 0.4 = −0.4 (episode ends),       A = −0.4
    #   t=0: δ = 1 + 0.4 − 0.5 = 0.9,                 A = 0.9 + 0.9·(−0.4) = 0.54
    advantages, returns = compute_gae(COSTS, VALUES, STARTS, LAST_VALUES, DONES, gamma=1.0, gae_lambda=0.9)
    np.testing.assert_allclose(advantages[:, 0], [0.54, -0.4, 2.71, 0.9], rtol=1e-6)
    np.testing.assert_allclose(returns[:, 0], [1.04, 0.0, 3.01, 1.1], rtol=1e-6)


def test_cost_returns_hand_computed_discounted_monte_carlo():
    # γ = 0.5, λ = 1: the returns are discounted sums, bootstrapped with V(s_T) = 0.1 for the running episode.
    _, returns = compute_gae(COSTS, VALUES, STARTS, LAST_VALUES, DONES, gamma=0.5, gae_lambda=1.0)
    np.testing.assert_allclose(returns[:, 0], [1.0 + 0.5 * 0.0, 0.0, 2.0 + 0.5 * 1.0 + 0.25 * 0.1, 1.0 + 0.5 * 0.1])


def test_truncated_episode_hand_computed():
    # Episode A is cut by a time limit after step 1 in a state with V_C = 0.6: the algorithm adds γ_C · 0.6 to the
    # cost of step 1 before storing it. γ_C = 1, λ_C = 0.9:
    #   t=1: δ = (0 + 0.6) − 0.4 = 0.2,  A = 0.2;   t=0: A = 0.9 + 0.9·0.2 = 1.08
    costs = COSTS.copy()
    costs[1] += 1.0 * 0.6
    advantages, returns = compute_gae(costs, VALUES, STARTS, LAST_VALUES, DONES, gamma=1.0, gae_lambda=0.9)
    np.testing.assert_allclose(advantages[:2, 0], [1.08, 0.2], rtol=1e-6)
    np.testing.assert_allclose(returns[:2, 0], [1.58, 0.6], rtol=1e-6)


def test_compute_gae_matches_sb3_for_rewards():
    rng = np.random.default_rng(0)
    n_steps, n_envs = 16, 3
    obs_space, action_space = spaces.Box(-1, 1, (2,)), spaces.Discrete(2)
    buffer = RolloutBuffer(n_steps, obs_space, action_space, gamma=0.9, gae_lambda=0.8, n_envs=n_envs)
    for _ in range(n_steps):
        buffer.add(
            rng.normal(size=(n_envs, 2)).astype(np.float32),
            np.zeros((n_envs, 1)),
            rng.normal(size=n_envs).astype(np.float32),
            (rng.random(n_envs) < 0.3).astype(np.float32),
            th.tensor(rng.normal(size=n_envs), dtype=th.float32),
            th.zeros(n_envs),
        )
    last_values, dones = th.tensor(rng.normal(size=n_envs), dtype=th.float32), rng.random(n_envs) < 0.5
    buffer.compute_returns_and_advantage(last_values, dones)
    advantages, returns = compute_gae(
        buffer.rewards, buffer.values, buffer.episode_starts, last_values.numpy(), dones, 0.9, 0.8
    )
    np.testing.assert_allclose(advantages, buffer.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(returns, buffer.returns, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("dict_obs", [False, True])
def test_cost_buffer_stores_costs_and_serves_them(dict_obs):
    n_steps, n_envs = 4, 1
    if dict_obs:
        obs_space = spaces.Dict({"x": spaces.Box(-1, 1, (2,)), "y": spaces.Box(-1, 1, (1,))})
        buffer = DictCostRolloutBuffer(n_steps, obs_space, spaces.Discrete(2), gamma=0.9, n_envs=n_envs)
        obs = {"x": np.zeros((n_envs, 2), dtype=np.float32), "y": np.zeros((n_envs, 1), dtype=np.float32)}
    else:
        buffer = CostRolloutBuffer(n_steps, spaces.Box(-1, 1, (2,)), spaces.Discrete(2), gamma=0.9, n_envs=n_envs)
        obs = np.zeros((n_envs, 2), dtype=np.float32)
    assert (buffer.cost_gamma, buffer.cost_gae_lambda) == (1.0, 0.9)  # paper defaults
    for step in range(n_steps):
        buffer.add(
            obs,
            np.zeros((n_envs, 1)),
            np.ones(n_envs, dtype=np.float32),
            STARTS[step],
            th.zeros(n_envs),
            th.zeros(n_envs),
            cost=COSTS[step],
            cost_value=th.tensor(VALUES[step]),
        )
    buffer.compute_returns_and_advantage(th.zeros(n_envs), DONES, last_cost_values=th.tensor(LAST_VALUES))
    np.testing.assert_allclose(buffer.cost_returns[:, 0], [1.04, 0.0, 3.01, 1.1], rtol=1e-6)

    (samples,) = list(buffer.get(batch_size=None))
    order = np.argsort(samples.old_cost_values.numpy())[::-1]  # get() shuffles; the values identify the steps
    np.testing.assert_allclose(samples.old_cost_values.numpy()[order], VALUES[:, 0])
    np.testing.assert_allclose(samples.cost_returns.numpy()[order], [1.04, 0.0, 3.01, 1.1], rtol=1e-6)
    np.testing.assert_allclose(samples.cost_advantages.numpy()[order], [0.54, -0.4, 2.71, 0.9], rtol=1e-6)
    # The reward fields are SB3's, in the same order.
    assert samples.returns.shape == samples.cost_returns.shape == (n_steps * n_envs,)

    with pytest.raises(ValueError, match="last_cost_values"):
        buffer.compute_returns_and_advantage(th.zeros(n_envs), DONES)


@pytest.mark.parametrize("truncate", [True, False])
def test_collect_rollouts_bootstraps_rewards_not_costs_on_truncation(truncate):
    """Truncated episodes get reward += γ V(terminal obs); their cost stays the step's cost (the time limit ends the
    episode's cost), and terminated episodes get neither."""
    horizon, limit = 2, 1.0
    env = make_vec_env(RiskyBanditEnv, n_envs=1, seed=0, env_kwargs=dict(horizon=horizon, cost_limit=limit, truncate=truncate))
    model = PCPO("MlpPolicy", env, n_steps=4, batch_size=4, gamma=0.9, cost_gamma=0.5, cost_limit=limit, seed=0)
    _, callback = model._setup_learn(4, None)
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=4)
    buffer = model.rollout_buffer

    raw_costs = buffer.actions[:, 0, 0]  # risky arm (1) costs 1, safe arm (0) costs 0
    raw_rewards = 0.5 + 0.5 * raw_costs
    terminal_obs = th.tensor([[1.0, limit / horizon]])
    with th.no_grad():
        terminal_value, terminal_cost_value = (v.item() for v in model.policy.predict_values_and_costs(terminal_obs))
    ends = np.array([False, True, False, True])  # steps 1 and 3 end an episode
    assert terminal_cost_value != 0.0  # a bootstrap would show
    expected_costs = raw_costs
    expected_rewards = raw_rewards + (ends * 0.9 * terminal_value if truncate else 0.0)
    np.testing.assert_allclose(buffer.costs[:, 0], expected_costs, rtol=1e-5)
    np.testing.assert_allclose(buffer.rewards[:, 0], expected_rewards, rtol=1e-5)

    # Cost GAE with the cost discount and λ (not the reward ones).
    advantages, _ = compute_gae(buffer.costs, buffer.cost_values, buffer.episode_starts, *_last_cost_value(model), 0.5, 0.9)
    np.testing.assert_allclose(buffer.cost_advantages, advantages, rtol=1e-5, atol=1e-6)
    # The tracker saw the true (not bootstrapped) episode costs.
    episodes = model._ep_cost_tracker.episodes
    assert [ep.cost for ep in episodes] == [raw_costs[:2].sum(), raw_costs[2:].sum()]
    assert all(ep.limit == limit and ep.length == horizon for ep in episodes)


def _last_cost_value(model):
    with th.no_grad():
        last = model.policy.predict_cost_values(th.as_tensor(model._last_obs)).numpy().flatten()
    return last, model._last_episode_starts


def _fit_cost_critic(model, n_rollouts):
    _, callback = model._setup_learn(n_rollouts * model.n_steps * model.n_envs, None)
    callback.on_training_start(locals(), globals())
    for _ in range(n_rollouts):
        assert model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
        model._train_critics([])  # the critics only: the policy stays as it is


def test_cost_critic_has_a_fixed_point_under_a_time_limit():
    """On a toy CMDP whose episodes end by a time limit, the cost critic converges to the true expected episode
    cost (with γ_C = 1; a V_C bootstrap at truncation would make it grow with every fit instead)."""
    horizon = 10
    env = make_vec_env(RiskyBanditEnv, n_envs=4, seed=0, env_kwargs=dict(horizon=horizon, cost_limit=3.0, truncate=True))
    model = PCPO("MlpPolicy", env, n_steps=100, batch_size=100, n_critic_updates=10, learning_rate=3e-3, cost_limit=3.0,
                 seed=0, policy_kwargs=dict(net_arch=[32]))
    with th.no_grad():  # a fixed policy: the risky arm with probability sigmoid(0.8) = 0.69 at every step
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(th.tensor([0.0, 0.8]))
    first = th.tensor([[0.0, 3.0 / horizon]])
    times = th.tensor([[t / horizon, 3.0 / horizon] for t in range(horizon)])
    with th.no_grad():
        true_cost = model.policy.get_distribution(times).distribution.probs[:, 1].sum().item()
    _fit_cost_critic(model, 30)
    with th.no_grad():
        estimate = model.policy.predict_cost_values(first).item()
    assert abs(estimate - true_cost) <= 0.05 * true_cost, (estimate, true_cost)


BANDIT_HORIZON, BANDIT_ENVS = 10, 2


def _one_bandit_rollout(constraint: str, margin: float):
    """One 4-episode rollout of PCPO(constraint, margin) on 2 bandits with budgets 2 and 6: the env, the model, the
    risky-arm pulls (each costs 1), the costs the buffer stored, and the episodes in the order they ended (episode k
    of env 0, of env 1, ...)."""
    horizon = BANDIT_HORIZON
    env = make_vec_env(RiskyBanditEnv, n_envs=BANDIT_ENVS, seed=0,
                       env_kwargs=dict(horizon=horizon, cost_limits=(2.0, 6.0)))
    model = PCPO("MlpPolicy", env, n_steps=4 * horizon, batch_size=80, cost_limit=None, constraint=constraint, seed=0,
                 cost_limit_margin=margin)
    _, callback = model._setup_learn(80, None)
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=4 * horizon)
    return (env, model, model.rollout_buffer.actions[:, :, 0], model.rollout_buffer.costs,
            model._ep_cost_tracker.rollout_episodes)


@pytest.mark.parametrize("margin", [0.0, 1.5])
def test_excess_constraint_trains_on_the_cost_beyond_each_budget(margin):
    """``constraint="excess"``: each step's training cost is its part beyond the episode's budget h − margin, so an
    episode's costs sum to max(0, C − h + margin); b is the mean of that over the episodes (under-spending does not
    offset)."""
    horizon, n_envs = BANDIT_HORIZON, BANDIT_ENVS
    env, model, raw, stored, episodes = _one_bandit_rollout("excess", margin)
    assert len(episodes) == 8 and {ep.limit for ep in episodes} == {2.0, 6.0}
    for k in range(4):
        for e in range(n_envs):
            steps, excess = raw[k * horizon:(k + 1) * horizon, e], stored[k * horizon:(k + 1) * horizon, e]
            limit = episodes[2 * k + e].limit - margin
            spent = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
            np.testing.assert_allclose(excess, np.maximum(spent + steps - limit, 0) - np.maximum(spent - limit, 0))
            assert excess.sum() == pytest.approx(max(0.0, steps.sum() - limit))
    b, _ = model._ep_cost_tracker.constraint_value(excess=True, margin=margin)
    assert b == pytest.approx(np.mean([max(0.0, ep.cost - ep.limit + margin) for ep in episodes]))
    mean_b, _ = model._ep_cost_tracker.constraint_value(margin=margin)
    assert mean_b < b  # the large budget's slack offsets the small one's overspending in the mean only
    with pytest.raises(ValueError, match="constraint"):
        PCPO("MlpPolicy", env, constraint="chance")


def test_relative_constraint_trains_on_costs_in_units_of_the_budget():
    """``constraint="relative"``: each step's training cost is c / (h + 1), so an episode sums to C / (h + 1), and b is
    the mean of (C − h) / (h + 1) plus the margin (a large budget's slack counts less than a small one's excess)."""
    horizon, n_envs, margin = BANDIT_HORIZON, BANDIT_ENVS, 0.3
    _, model, raw, stored, episodes = _one_bandit_rollout("relative", margin)
    assert {ep.limit for ep in episodes} == {2.0, 6.0}
    for k in range(4):
        for e in range(n_envs):
            limit = episodes[2 * k + e].limit
            steps = raw[k * horizon:(k + 1) * horizon, e]
            np.testing.assert_allclose(stored[k * horizon:(k + 1) * horizon, e], steps / (limit + 1.0), rtol=1e-6)
    b, _ = model._ep_cost_tracker.constraint_value(margin=margin, relative=True)
    assert b == pytest.approx(np.mean([(ep.cost - ep.limit) / (ep.limit + 1.0) for ep in episodes]) + margin)
