"""A NaN or infinity entering training stops it at once with a message naming the value, the env and the step,
instead of freezing the policy silently (NaN critics, every line search rejected, a model saved as if trained)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper

from sb3_polco.algos import PCPO, NonFiniteError
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv
from sb3_polco.envs import HazardWorldVecEnv


class Inject(gym.Wrapper):
    """RiskyBanditEnv whose ``at``-th step returns ``value`` as its reward or as ``info[key]``."""

    def __init__(self, env: gym.Env, at: int, key: str, value: float):
        super().__init__(env)
        self.at, self.key, self.value, self.t = at, key, value, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        if self.t == self.at:
            if self.key == "reward":
                reward = self.value
            else:
                info = {**info, self.key: self.value}
        return obs, reward, terminated, truncated, info


def _model(key: str, value: float, env_index: int = 1, at: int = 7, **kwargs) -> PCPO:
    def make(i):
        return lambda: Inject(RiskyBanditEnv(), at if i == env_index else -1, key, value)

    env = make_vec_env(make(0), n_envs=1)
    env = type(env)([make(i) for i in range(3)])
    return PCPO("MlpPolicy", env, n_steps=16, batch_size=48, seed=0, policy_kwargs=dict(net_arch=[8]), **kwargs)


@pytest.mark.parametrize(("key", "what", "value"), [("cost", "cost (info['cost'])", float("nan")),
                                                     ("reward", "reward", float("inf")),
                                                     ("cost_limit", "cost limit (info['cost_limit'])", float("nan"))])
def test_a_non_finite_input_stops_the_rollout_naming_env_step_and_key(key, what, value):
    model = _model(key, value, cost_limit=None)
    with pytest.raises(NonFiniteError, match=r"non-finite " + what.replace("(", r"\(").replace(")", r"\)").replace(
            "[", r"\[").replace("]", r"\]") + r" \S+ from env 1 at step 21"):
        model.learn(96)
    assert model._n_updates == 0  # nothing was trained on it


def test_a_nan_cost_with_the_polco_policy_is_named_not_an_invalid_logits_error():
    class NanCost(VecEnvWrapper):
        def reset(self):
            self.t = 0
            return self.venv.reset()

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            self.t += 1
            if self.t == 3:
                infos[0]["cost"] = float("nan")
            return obs, rewards, dones, infos

    env = NanCost(HazardWorldVecEnv("budgetary", 2, seed=0))
    model = PCPO("PolcoPolicy", env, n_steps=8, batch_size=16, policy_kwargs=dict(ground_truth=True))
    with pytest.raises(NonFiniteError, match=r"info\['cost'\].* from env 0 at step 6"):
        model.learn(32)


def test_a_nan_critic_stops_the_update(monkeypatch):
    """The critic turns NaN after the rollout (finite advantages): its fit, beside the policy step, raises."""
    model = _model("cost", 0.0, env_index=-1)  # finite inputs
    train = model.train

    def poison_then_train():
        with th.no_grad():
            model.policy.value_net.weight.fill_(float("nan"))
        train()

    monkeypatch.setattr(model, "train", poison_then_train)
    with pytest.raises(NonFiniteError, match="non-finite critic loss"):
        model.learn(48)


def test_nan_values_reach_the_advantages_and_stop_the_policy_step():
    model = _model("cost", 0.0, env_index=-1)
    with th.no_grad():
        model.policy.value_net.weight.fill_(float("nan"))
    with pytest.raises(NonFiniteError, match="reward surrogate gradient g in update 1"):
        model.learn(48)


def test_a_nan_policy_gradient_stops_the_update(monkeypatch):
    model = _model("cost", 0.0, env_index=-1)
    original = model.rollout_buffer.get

    def poisoned(batch_size=None):
        for samples in original(batch_size):
            yield samples._replace(advantages=samples.advantages * np.nan)

    monkeypatch.setattr(model.rollout_buffer, "get", poisoned)
    with pytest.raises(NonFiniteError, match="reward surrogate gradient g"):
        model.learn(48)
