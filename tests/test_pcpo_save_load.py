"""Save/load of PCPO and FPO (sb3-contrib test_save_load.py style): identical predictions, cost head restored."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_polco.algos import FPO, PCPO
from sb3_polco.algos.common.buffers import DictCostRolloutBuffer
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

SMALL = dict(n_steps=64, batch_size=64, seed=0, policy_kwargs=dict(net_arch=[16]))


def observations(dict_obs, n=20):
    rng = np.random.default_rng(0)
    obs = rng.random((n, 2)).astype(np.float32)
    return {"time": obs[:, :1], "limit": obs[:, 1:]} if dict_obs else obs


@pytest.mark.parametrize("algo,dict_obs", [(PCPO, False), (PCPO, True), (FPO, False)])
def test_save_load_identical_predictions(tmp_path, algo, dict_obs):
    env = make_vec_env(RiskyBanditEnv, n_envs=2, seed=0, env_kwargs=dict(dict_obs=dict_obs, continuous_actions=True))
    policy = "MultiInputPolicy" if dict_obs else "MlpPolicy"
    kwargs = dict(cost_limit=2.5, cost_gamma=0.97, cost_gae_lambda=0.8, cost_info_key="cost", **SMALL)
    if algo is PCPO:
        kwargs.update(projection="l2", recovery_kl_factor=5.0)
    model = algo(policy, env, **kwargs)
    model.learn(2 * 128)

    obs = observations(dict_obs)
    actions, _ = model.predict(obs, deterministic=True)
    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        values, cost_values = model.policy.predict_values_and_costs(obs_tensor)

    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip", env=env)

    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    with th.no_grad():
        loaded_values, loaded_cost_values = loaded.policy.predict_values_and_costs(obs_tensor)
    th.testing.assert_close(loaded_values, values)
    th.testing.assert_close(loaded_cost_values, cost_values)
    # The new constructor arguments and the cost buffer are restored.
    assert (loaded.cost_limit, loaded.cost_gamma, loaded.cost_gae_lambda) == (2.5, 0.97, 0.8)
    assert (loaded.rollout_buffer.cost_gamma, loaded.rollout_buffer.cost_gae_lambda) == (0.97, 0.8)
    assert isinstance(loaded.rollout_buffer, DictCostRolloutBuffer) == dict_obs
    if algo is PCPO:
        assert (loaded.projection, loaded.recovery_kl_factor) == ("l2", 5.0)
    # And it keeps learning.
    loaded.learn(128, reset_num_timesteps=False)


def test_load_without_env_and_predict(tmp_path):
    env = make_vec_env(RiskyBanditEnv, n_envs=1, seed=0)
    model = PCPO("MlpPolicy", env, cost_limit=3.0, **SMALL)
    model.save(tmp_path / "pcpo")
    loaded = PCPO.load(tmp_path / "pcpo")
    obs = observations(False)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_a_model_of_another_algorithm_names_the_class_and_the_command_line_option(tmp_path, capsys):
    from sb3_polco.algos import TRPO
    from sb3_polco.cli.main import main

    env = make_vec_env(RiskyBanditEnv, n_envs=1, seed=0)
    path = tmp_path / "pcpo.zip"
    PCPO("MlpPolicy", env, **SMALL).save(path)
    with pytest.raises(ValueError, match=r"holds a PCPO model, not TRPO: load it with PCPO\.load"):
        TRPO.load(path)
    assert main(["evaluate", "--model", str(path), "--algo", "trpo", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("polco evaluate: error:") and "--algo pcpo" in err and err.count("\n") == 1
