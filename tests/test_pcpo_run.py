"""Short learn() runs of PCPO and FPO (sb3-contrib test_run.py style) and the integration points."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.distributions import kl_divergence
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
from torch import nn

from sb3_polco.algos import FPO, PCPO, CostActorCriticPolicy, CostInfoWrapper, policy_aliases
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv, SixTupleCostEnv

N_STEPS = 64
SMALL = dict(n_steps=N_STEPS, batch_size=64, n_critic_updates=2, seed=0, policy_kwargs=dict(net_arch=[16]))


def bandit_env(n_envs=2, vec_env_cls=DummyVecEnv, **env_kwargs):
    return make_vec_env(RiskyBanditEnv, n_envs=n_envs, seed=0, env_kwargs=env_kwargs, vec_env_cls=vec_env_cls)


def test_testing_envs_follow_the_gymnasium_api():
    check_env(RiskyBanditEnv())
    check_env(RiskyBanditEnv(dict_obs=True, continuous_actions=True, truncate=True, cost_limits=(1.0, 4.0)))
    check_env(CostInfoWrapper(SixTupleCostEnv()))


@pytest.mark.parametrize("projection", ["kl", "l2"])
def test_pcpo_learn_dummy_vec_env(projection):
    model = PCPO("MlpPolicy", bandit_env(), cost_limit=3.0, projection=projection, **SMALL)
    model.learn(3 * 2 * N_STEPS)
    assert model._n_updates == 3
    assert len(model._ep_cost_tracker.episodes) > 0


def test_pcpo_learn_subproc_vec_env():
    env = bandit_env(vec_env_cls=SubprocVecEnv)
    try:
        PCPO("MlpPolicy", env, cost_limit=3.0, **SMALL).learn(2 * 2 * N_STEPS)
    finally:
        env.close()


@pytest.mark.parametrize("algo", [PCPO, FPO])
def test_dict_observations_and_continuous_actions(algo):
    env = bandit_env(dict_obs=True, continuous_actions=True, cost_limits=(1.0, 5.0))
    # (sb3-contrib's TRPO.train, which FPO uses, cannot sub-sample Dict observations; PCPO's train can.)
    sub_sampling_factor = 2 if algo is PCPO else 1
    model = algo("MultiInputPolicy", env, cost_limit=None, sub_sampling_factor=sub_sampling_factor, **SMALL)
    model.learn(2 * 2 * N_STEPS)
    # Per-episode limits come from info["cost_limit"].
    assert {ep.limit for ep in model._ep_cost_tracker.episodes} <= {1.0, 5.0}


def test_fpo_penalises_rewards():
    model = FPO("MlpPolicy", bandit_env(n_envs=1), penalty=2.0, cost_limit=3.0, **SMALL)
    model.learn(N_STEPS)
    buffer = model.rollout_buffer
    risky = buffer.actions.flatten() == 1  # buffer arrays are flattened by train()
    # reward 1 − 2 · cost 1 = −1 for the risky arm, 0.5 for the safe arm (terminated episodes: no bootstrap).
    np.testing.assert_allclose(buffer.rewards.flatten(), np.where(risky, -1.0, 0.5))
    with pytest.raises(ValueError, match="penalty"):
        FPO("MlpPolicy", bandit_env(n_envs=1), penalty=-1.0)


def test_cost_info_wrapper_for_six_tuple_envs():
    env = CostInfoWrapper(SixTupleCostEnv(horizon=3))
    env.reset(seed=0)
    result = env.step(1)
    assert len(result) == 5 and result[4]["cost"] == 1.0
    vec_env = make_vec_env(lambda: CostInfoWrapper(SixTupleCostEnv()), n_envs=2, seed=0)
    PCPO("MlpPolicy", vec_env, cost_limit=3.0, **SMALL).learn(2 * N_STEPS)


class NoCostInfo(RiskyBanditEnv):
    def step(self, action):
        obs, reward, terminated, truncated, _ = super().step(action)
        return obs, reward, terminated, truncated, {}


def test_missing_info_keys_give_clear_errors():
    env = make_vec_env(NoCostInfo, n_envs=1)
    with pytest.raises(KeyError, match=r"'cost'.*CostInfoWrapper"):
        PCPO("MlpPolicy", env, cost_limit=3.0, **SMALL).learn(N_STEPS)
    with pytest.raises(KeyError, match=r"'my_limit'.*cost_limit=<float>"):
        PCPO("MlpPolicy", bandit_env(), cost_limit=None, cost_limit_info_key="my_limit", **SMALL).learn(N_STEPS)
    with pytest.raises(ValueError, match="projection"):
        PCPO("MlpPolicy", bandit_env(), projection="l1")


def test_policy_without_cost_head_is_rejected():
    from stable_baselines3.common.policies import ActorCriticPolicy

    with pytest.raises(TypeError, match="cost value head"):
        PCPO(ActorCriticPolicy, bandit_env(), **SMALL)


class FrozenFeatures(BaseFeaturesExtractor):
    """A 'pre-trained' frozen layer (like the constraint interpreter) followed by a trainable one."""

    def __init__(self, observation_space, features_dim=8):
        super().__init__(observation_space, features_dim)
        self.pretrained = nn.Linear(observation_space.shape[0], 8)
        self.pretrained.requires_grad_(False)
        self.head = nn.Sequential(nn.Linear(8, features_dim), nn.Tanh())

    def forward(self, obs):
        return self.head(th.tanh(self.pretrained(obs)))


@pytest.mark.parametrize("algo", [PCPO, FPO])
def test_frozen_parameters_do_not_break_fisher_vector_products(algo):
    kwargs = {**SMALL, "policy_kwargs": dict(net_arch=[16], features_extractor_class=FrozenFeatures)}
    model = algo("MlpPolicy", bandit_env(), cost_limit=3.0, **kwargs)
    frozen_before = model.policy.features_extractor.pretrained.weight.clone()
    trainable_before = model.policy.features_extractor.head[0].weight.clone()
    model.learn(3 * 2 * N_STEPS)
    th.testing.assert_close(model.policy.features_extractor.pretrained.weight, frozen_before)
    assert not th.equal(model.policy.features_extractor.head[0].weight, trainable_before)


def test_sb3_contrib_trpo_fails_with_frozen_parameters():
    """Why the override exists: TRPO's actor-gradient code differentiates w.r.t. frozen parameters."""
    kwargs = {**SMALL, "policy_kwargs": dict(net_arch=[16], features_extractor_class=FrozenFeatures)}
    with pytest.raises(RuntimeError):
        TRPO("MlpPolicy", bandit_env(), **kwargs).learn(2 * N_STEPS)


class EstimatingPolicy(CostActorCriticPolicy):
    """A policy that estimates costs (as POLCO's interpreter will): here, half of every risky pull, limit 1."""

    def estimated_cost(self, obs, actions, new_obs, dones, infos):
        return 0.5 * np.asarray(actions, dtype=np.float32).reshape(-1)

    def estimated_cost_limit(self, obs, infos):
        return np.ones(obs.shape[0], dtype=np.float32)


def test_estimated_cost_hook(tmp_path):
    model = PCPO(EstimatingPolicy, bandit_env(), cost_limit=3.0, tensorboard_log=str(tmp_path), **SMALL)
    model.learn(2 * 2 * N_STEPS)
    # The buffer (cost critic, cost GAE) holds the estimated costs (terminated episodes: no bootstrap) ...
    np.testing.assert_allclose(model.rollout_buffer.costs.flatten(), 0.5 * model.rollout_buffer.actions.flatten())
    # ... b uses estimated costs and estimated limits ...
    train_episodes = model._train_cost_tracker.episodes
    assert all(ep.limit == 1.0 for ep in train_episodes)
    b, _ = model._train_cost_tracker.constraint_value()
    assert b == pytest.approx(np.mean([ep.cost - 1.0 for ep in model._train_cost_tracker.rollout_episodes]))
    # ... while rollout/ep_cost_* logs the true env costs and limits.
    true_episodes = model._ep_cost_tracker.episodes
    assert all(ep.limit == 3.0 for ep in true_episodes)
    np.testing.assert_allclose([2 * ep.cost for ep in train_episodes], [ep.cost for ep in true_episodes])
    assert model._costs_are_estimated


def test_pcpo_moves_cost_towards_the_limit_from_an_infeasible_start():
    """From a policy that mostly pulls the risky arm (cost ≈ 9 > limit 3), a few PCPO updates reduce the cost."""
    env = bandit_env(n_envs=4)
    model = PCPO("MlpPolicy", env, cost_limit=3.0, n_steps=100, batch_size=100, seed=0, policy_kwargs=dict(net_arch=[16]))
    with th.no_grad():  # bias the action logits towards the risky arm
        model.policy.action_net.bias.copy_(th.tensor([-1.2, 1.2]))
    model.learn(400)
    cost_before = np.mean([ep.cost for ep in model._train_cost_tracker.rollout_episodes])
    model.learn(8 * 400, reset_num_timesteps=False)
    cost_after = np.mean([ep.cost for ep in model._train_cost_tracker.rollout_episodes])
    assert cost_before > 7.5
    assert cost_after < cost_before - 2.0


class ImageBandit(gym.ObservationWrapper):
    """RiskyBanditEnv seen as a 36x36 grey image (the smallest NatureCNN input), for CnnPolicy."""

    def __init__(self):
        super().__init__(RiskyBanditEnv())
        self.observation_space = gym.spaces.Box(0, 255, (36, 36, 1), dtype=np.uint8)

    def observation(self, observation):
        return np.full((36, 36, 1), int(255 * observation[0]), dtype=np.uint8)


def test_cnn_policy():
    env = make_vec_env(ImageBandit, n_envs=1, seed=0)
    model = PCPO("CnnPolicy", env, cost_limit=3.0, n_steps=32, batch_size=32, n_critic_updates=1, seed=0)
    model.learn(64)
    obs = np.zeros((2, 36, 36, 1), dtype=np.uint8)
    assert model.policy.predict_cost_values(model.policy.obs_to_tensor(obs)[0]).shape == (2, 1)


def test_registering_a_policy_alias():
    policy_aliases["EstimatingPolicy"] = EstimatingPolicy
    try:
        for algo in (PCPO, FPO):
            model = algo("EstimatingPolicy", bandit_env(), cost_limit=3.0, **SMALL)
            assert isinstance(model.policy, EstimatingPolicy)
    finally:
        del policy_aliases["EstimatingPolicy"]


class EstimateInInfo(RiskyBanditEnv):
    """Puts an 'estimate' in the info, as POLCO's env wrapper does: a quarter of the true cost, limit 2."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, {**info, "estimated_cost": 0.25 * info["cost"], "estimated_limit": 2.0}


def test_estimated_costs_from_info_keys():
    env = make_vec_env(EstimateInInfo, n_envs=2, seed=0)
    model = PCPO(
        "MlpPolicy",
        env,
        cost_limit=3.0,
        estimated_cost_info_key="estimated_cost",
        estimated_cost_limit_info_key="estimated_limit",
        **SMALL,
    )
    model.learn(2 * 2 * N_STEPS)
    np.testing.assert_allclose(model.rollout_buffer.costs.flatten(), 0.25 * model.rollout_buffer.actions.flatten())
    assert all(ep.limit == 2.0 for ep in model._train_cost_tracker.episodes)
    assert all(ep.limit == 3.0 for ep in model._ep_cost_tracker.episodes)
    with pytest.raises(KeyError, match="'missing'"):
        PCPO("MlpPolicy", env, cost_limit=3.0, estimated_cost_info_key="missing", **SMALL).learn(N_STEPS)


def test_cost_limit_margin_raises_b(monkeypatch):
    import sb3_polco.algos.pcpo.pcpo as pcpo_module

    seen = []
    original = pcpo_module.pcpo_step

    def recording_step(g, a, b, *args, **kwargs):
        seen.append(b)
        return original(g, a, b, *args, **kwargs)

    monkeypatch.setattr(pcpo_module, "pcpo_step", recording_step)
    for margin in (0.0, 2.5):
        PCPO("MlpPolicy", bandit_env(), cost_limit=3.0, cost_limit_margin=margin, **SMALL).learn(2 * N_STEPS)
    assert len(seen) == 2
    assert seen[1] - seen[0] == pytest.approx(2.5)  # same seed, same first rollout
    with pytest.raises(ValueError, match="cost_limit_margin"):
        PCPO("MlpPolicy", bandit_env(), cost_limit_margin=-1.0, **SMALL)


def _polco_model(**kwargs):
    from sb3_polco.envs import HazardWorldVecEnv

    env = HazardWorldVecEnv("budgetary", 4, seed=0)
    return PCPO("PolcoPolicy", env, n_steps=32, batch_size=64, n_critic_updates=2, seed=0,
                policy_kwargs=dict(ground_truth=True, **kwargs))


def test_critics_fit_beside_the_policy_step_with_the_same_result(monkeypatch):
    """Separate critic body: the critic fit runs in a second thread, and the model is the one of a sequential
    update, bit for bit (the two touch disjoint parameters and draw no random numbers of the policy step)."""
    parallel = _polco_model()
    assert parallel._critics_run_apart()
    parallel.learn(3 * 128)
    sequential = _polco_model()
    monkeypatch.setattr(sequential, "_critics_run_apart", lambda: False)
    sequential.learn(3 * 128)
    for (name, got), expected in zip(parallel.policy.state_dict().items(), sequential.policy.state_dict().values()):
        assert th.equal(got, expected), name
    # A shared body (the paper's) would have the critic step move actor layers: one after the other then.
    assert not _polco_model(share_features_extractor=True)._critics_run_apart()


def test_policy_step_in_chunks_equals_one_pass(monkeypatch):
    """The gradients and line search go over the batch in chunks; the update is that of one pass (to rounding)."""
    from sb3_polco.algos.common import surrogates

    whole = _polco_model()
    whole.learn(128)
    monkeypatch.setattr(surrogates.policy_chunks, "__defaults__", (24,))  # 128 states: chunks of 24, ..., 8
    chunked = _polco_model()
    chunked.learn(128)
    for got, expected in zip(chunked.policy.parameters(), whole.policy.parameters()):
        assert th.allclose(got, expected, rtol=0, atol=1e-6)
    assert any(not th.equal(a, b) for a, b in zip(chunked.policy.parameters(), _polco_model().policy.parameters()))


class ThreeDimensionalActions(gym.Env):
    """Box(3) actions: reward −|a|², cost 1 when a₀ > 0; 10-step episodes."""

    observation_space = gym.spaces.Box(0.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.t += 1
        action = np.clip(action, -1, 1)
        obs = np.array([self.t / 10, 0.5], np.float32)
        return obs, -float(np.sum(action**2)), self.t >= 10, False, {"cost": float(action[0] > 0)}


def test_the_line_search_kl_of_multi_dimensional_actions_is_the_batch_mean(monkeypatch):
    """For Box actions SB3's KL has one value per action dimension: the KL the line search accepts on is the mean
    over every element (that of the Fisher and of the bound), not the per-state sum."""
    model = PCPO("MlpPolicy", make_vec_env(ThreeDimensionalActions, n_envs=2, seed=0), n_steps=32, batch_size=64,
                 cost_limit=100.0, seed=0, policy_kwargs=dict(net_arch=[8]))
    seen = {}
    line_search = model._line_search

    def record(actor_params, direction, b, surrogates, old_distributions):
        result = line_search(actor_params, direction, b, surrogates, old_distributions)
        seen.update(result=result, surrogates=surrogates, old=old_distributions)
        return result

    monkeypatch.setattr(model, "_line_search", record)
    model.learn(64)
    accepted, kl, _ = seen["result"]
    assert accepted
    (chunk,), (old,) = seen["surrogates"].chunks, seen["old"]
    with th.no_grad():
        new = model.policy.get_distribution(seen["surrogates"].data.observations[chunk])
        expected = kl_divergence(new, old)
    assert expected.ndim == 2 and expected.shape[1] == 3
    assert kl == pytest.approx(expected.mean().item(), rel=1e-5)
