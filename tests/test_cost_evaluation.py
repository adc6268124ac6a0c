"""Cost-aware evaluation, SB3-style: evaluate_policy_with_costs, CostEvalCallback, CostMonitor, and PCPO on a
Safety-Gymnasium style env of our own through CostInfoWrapper."""

import csv

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_polco import PCPO, CostEvalCallback, CostInfoWrapper, CostMonitor, evaluate_policy_with_costs
from sb3_polco.algos.common.evaluation import CostEvaluation
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv, SixTupleCostEnv

SMALL = dict(n_steps=32, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[8]))


@pytest.fixture(scope="module")
def model():
    env = make_vec_env(RiskyBanditEnv, n_envs=2, seed=0, env_kwargs=dict(cost_limits=(1.0, 4.0)))
    model = PCPO("MlpPolicy", env, **SMALL)
    model.learn(128)
    return model


def _bandit(seed, n_envs=3):
    return make_vec_env(RiskyBanditEnv, n_envs=n_envs, seed=seed, env_kwargs=dict(cost_limits=(1.0, 4.0)))


def test_the_same_episodes_as_evaluate_policy_and_their_costs(model):
    model.set_random_seed(0)
    rewards, lengths = evaluate_policy(model, _bandit(5), n_eval_episodes=7, deterministic=False,
                                       return_episode_rewards=True)
    model.set_random_seed(0)
    result = evaluate_policy_with_costs(model, _bandit(5), n_eval_episodes=7, deterministic=False)
    np.testing.assert_array_equal(result.rewards, rewards)
    np.testing.assert_array_equal(result.lengths, lengths)
    # In the bandit the reward is 0.5 + 0.5 · cost each step: the episode cost follows from the episode reward.
    np.testing.assert_allclose(result.costs, 2 * (result.rewards - 0.5 * result.lengths))
    assert set(result.cost_limits) <= {1.0, 4.0} and len(result.costs) == 7
    assert result.cost_violation == pytest.approx(np.mean(result.costs - result.cost_limits))


def test_best_model_is_chosen_by_feasibility_first():
    def evaluation(reward, cost, limit=2.0):
        return CostEvaluation(np.array([reward]), np.array([10]), np.array([cost]), np.array([limit]))

    safe_poor, unsafe_rich, safer_unsafe = evaluation(1.0, 2.0), evaluation(9.0, 5.0), evaluation(8.0, 3.0)
    assert CostEvalCallback.is_better(safe_poor, unsafe_rich)
    assert not CostEvalCallback.is_better(unsafe_rich, safe_poor)  # by reward alone it would win
    assert CostEvalCallback.is_better(safer_unsafe, unsafe_rich)
    assert CostEvalCallback.is_better(evaluation(2.0, 1.0), safe_poor)


def test_cost_eval_callback_logs_and_stores_costs(tmp_path):
    env = _bandit(0, n_envs=2)
    callback = CostEvalCallback(_bandit(1, n_envs=2), n_eval_episodes=4, eval_freq=16, log_path=str(tmp_path),
                                best_model_save_path=str(tmp_path), verbose=0)
    model = PCPO("MlpPolicy", env, **SMALL)
    model.learn(96, callback=callback)
    data = np.load(tmp_path / "evaluations.npz")
    assert data["costs"].shape == data["results"].shape == data["cost_limits"].shape == (len(data["timesteps"]), 4)
    last = callback.last_evaluation
    np.testing.assert_array_equal(data["costs"][-1], last.costs)
    assert (tmp_path / "best_model.zip").exists()
    assert {"eval/mean_cost", "eval/cost_violation", "eval/violation_rate"} <= set(_recorded_keys(model, callback))


def _recorded_keys(model, callback):
    """The keys one more evaluation records (run by hand with a capturing logger)."""
    from stable_baselines3.common.logger import Logger

    recorded = {}

    class Capture(Logger):
        def record(self, key, value, exclude=None):
            recorded[key] = value

        def dump(self, step=0):
            pass

    callback.model._logger = Capture(folder=None, output_formats=[])
    callback.n_calls = callback.eval_freq
    callback._on_step()
    assert recorded["eval/mean_cost"] == pytest.approx(callback.last_evaluation.mean_cost)
    return recorded


def test_cost_monitor_writes_the_episode_cost(tmp_path):
    env = CostMonitor(RiskyBanditEnv(cost_limit=2.0), str(tmp_path / "bandit"))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    costs, total = [], 0.0
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(int(rng.integers(2)))
        total += info["cost"]
        if terminated or truncated:
            costs.append(total)
            total = 0.0
            env.reset()
    env.close()
    with open(tmp_path / "bandit.monitor.csv") as handle:
        header = handle.readline()  # SB3's JSON comment line
        rows = list(csv.DictReader(handle))
    assert header.startswith("#") and list(rows[0]) == ["r", "l", "t", "episode_cost", "episode_cost_limit"]
    np.testing.assert_array_equal([float(row["episode_cost"]) for row in rows], costs)
    assert all(float(row["episode_cost_limit"]) == 2.0 for row in rows)
    assert isinstance(env, Monitor)


def test_pcpo_on_a_safety_gymnasium_style_env():
    env = DummyVecEnv([lambda: Monitor(CostInfoWrapper(SixTupleCostEnv(cost_limit=3.0)))] * 2)
    model = PCPO("MlpPolicy", env, **SMALL)
    model.learn(128)
    assert len(model._ep_cost_tracker.episodes) > 0  # costs reached PCPO through info["cost"]
    result = evaluate_policy_with_costs(model, env, n_eval_episodes=4)
    assert (result.cost_limits == 3.0).all() and (result.costs >= 0).all()


def test_omnisafe_names_mirror_the_rollout_metrics():
    from stable_baselines3.common.logger import Logger

    from sb3_polco.algos import OmniSafeNamesCallback

    recorded = {}

    class Capture(Logger):
        def record(self, key, value, exclude=None):
            recorded.setdefault(key, []).append(value)
            super().record(key, value, exclude)

    model = PCPO("MlpPolicy", _bandit(0, n_envs=2), **SMALL)
    model.set_logger(Capture(folder=None, output_formats=[]))
    model.learn(128, callback=OmniSafeNamesCallback())
    assert recorded["Metrics/EpCost"][-1] == pytest.approx(recorded["rollout/ep_cost_mean"][-1])
    assert recorded["Metrics/EpRet"][-1] == pytest.approx(recorded["rollout/ep_rew_mean"][-1])
    assert recorded["Metrics/EpLen"][-1] == pytest.approx(recorded["rollout/ep_len_mean"][-1])


def test_a_grouping_must_fit_the_env_kind(capsys):
    """A Budgetary key's number is h_C: grouped "by distance" the budgets were labelled as distances."""
    from sb3_polco.cli.main import main
    from sb3_polco.evaluation import check_group_by, evaluate_vec, groupings, summarize

    assert groupings("relational") == ("cost_limit", "distance", "key", "mission")
    assert groupings("budgetary") == groupings("lavawall") == groupings("sequential") == ("cost_limit", "key", "mission")
    budgetary = evaluate_vec("random", "budgetary", 2, n_envs=2, with_oracle=False, text_source="synthetic")
    with pytest.raises(ValueError, match=r"cannot group budgetary episodes by distance \(their keys' number is the "
                                         r"budget h_C, not a distance d\); expected one of cost_limit, key, mission"):
        summarize(budgetary, group_by="distance")
    with pytest.raises(ValueError, match="cannot group sequential episodes by distance"):
        check_group_by("sequential", "distance")
    relational = evaluate_vec("random", "relational", 2, n_envs=2, with_oracle=False, text_source="synthetic")
    by_distance = summarize(relational, group_by="distance")["by_distance"]
    assert set(by_distance) == {r.key[-1] for r in relational}
    assert main(["evaluate", "--agent", "random", "--env", "HazardWorld-Budgetary-v0", "--group-by", "distance",
                 "--episodes", "2", "--n-envs", "2", "--text-source", "synthetic", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("polco evaluate: error: cannot group budgetary episodes by distance") and err.count("\n") == 1
