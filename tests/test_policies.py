"""PolcoPolicy, ConstraintFusionPolicy and PolcoVecEnv: shapes, parameter counts, carried state, ablations."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

import sb3_polco  # noqa: F401
from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.interpreter.model import ConstraintInterpreter, default_config
from sb3_polco.policies import ConstraintFusionPolicy, PolcoPolicy, PolcoVecEnv
from sb3_polco.policies.polco_vec_env import (
    COST_LIMIT_KEY,
    COST_TOTAL_KEY,
    MASK_KEY,
    MEMORY_KEY,
    OWN_CELL_KEY,
    TIME_LEFT_KEY,
)
from sb3_polco.text import CrowdTextSource, SyntheticTextSource, Vocabulary


def untrained_interpreter(kind: str, texts=None) -> ConstraintInterpreter:
    source = SyntheticTextSource(kind)
    texts = texts or [t for key in source.keys for t in source.texts(key)]
    torch.manual_seed(0)
    return ConstraintInterpreter(default_config(kind), Vocabulary.build(texts)).eval()


def n_params(module) -> int:
    return sum(p.numel() for p in module.parameters())


def n_actor_params(policy) -> int:
    parts = (policy.pi_features_extractor, policy.mlp_extractor.policy_net, policy.action_net)
    return sum(p.numel() for p in {id(p): p for part in parts for p in part.parameters()}.values())


@pytest.mark.parametrize("kind", ["budgetary", "sequential"])
def test_polco_vec_env_observation(kind):
    interpreter = untrained_interpreter(kind)
    env = PolcoVecEnv(HazardWorldVecEnv(kind, 3, seed=0), interpreter)
    obs = env.reset()
    assert env.observation_space.contains({k: v[0] for k, v in obs.items()})
    assert obs[MASK_KEY].shape == (3, 7, 7) and obs[COST_TOTAL_KEY].shape == (3, 1)
    assert (kind == "sequential") == (MEMORY_KEY in obs)
    assert (obs[COST_TOTAL_KEY] == 0).all()
    rng = np.random.default_rng(0)
    for _ in range(205):
        obs, _, _, infos = env.step(rng.integers(4, size=3))
        assert {"estimated_cost", "estimated_cost_limit", "cost"} <= set(infos[0])
    # The terminal observation carries the POLCO keys too (SB3 bootstraps the value of truncated episodes on it).
    assert all(MASK_KEY in info["terminal_observation"] for info in infos if "terminal_observation" in info)


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential"])
def test_ground_truth_cost_total_and_budget_mask_equal_the_truth(kind):
    env = PolcoVecEnv(HazardWorldVecEnv(kind, 4, seed=1))
    obs = env.reset()
    truth = np.zeros(4)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(450):
        previous = obs
        obs, _, dones, infos = env.step(rng.choice(4, size=4, p=[0.2, 0.2, 0.5, 0.1]))
        for i, info in enumerate(infos):
            truth[i] += info["cost"]
            assert info["estimated_cost"] == info["cost"]
            if dones[i]:
                final = info["terminal_observation"]
                assert final[COST_TOTAL_KEY][0] == truth[i] == info["violations"]
                truth[i] = 0.0
            else:
                assert obs[COST_TOTAL_KEY][i, 0] == truth[i] == info["violations"]
                assert np.array_equal(obs[MASK_KEY][i], info["constraint_mask"])
                assert obs[COST_LIMIT_KEY][i, 0] == info["cost_limit"]
                checked += 1
        assert previous is not obs
    assert checked > 1500
    # M̂_B in ground-truth mode = M_C * (violations - h_C).
    policy = PPO(PolcoPolicy, env, n_steps=8, batch_size=8, policy_kwargs=dict(ground_truth=True)).policy
    tensors, _ = policy.obs_to_tensor(obs)
    _, budget, _ = policy.features_extractor.masks(tensors)
    expected = obs[MASK_KEY] * (obs[COST_TOTAL_KEY] - obs[COST_LIMIT_KEY])[:, :, None]
    assert np.allclose(budget.numpy(), np.clip(expected, -10, 10))


def test_learned_cost_estimate_with_a_perfect_mask_is_exact():
    """With M̂_C replaced by the truth, the wrapper's estimated cost is the env's cost (the formula, not luck)."""
    interpreter = untrained_interpreter("budgetary")
    env = PolcoVecEnv(HazardWorldVecEnv("budgetary", 4, seed=2), interpreter)
    env.reset()
    tracker = env.tracker
    rng = np.random.default_rng(2)
    masks = np.stack([info["constraint_mask"] for info in env.venv.reset_infos])
    for _ in range(300):
        tracker.state.mask = torch.as_tensor(masks, dtype=torch.float32)  # a perfect interpreter
        _, _, dones, infos = env.step(rng.choice(4, size=4, p=[0.2, 0.2, 0.5, 0.1]))
        assert [info["estimated_cost"] for info in infos] == [info["cost"] for info in infos]
        masks = np.stack([env.venv.reset_infos[i]["constraint_mask"] if d else info["constraint_mask"]
                          for i, (d, info) in enumerate(zip(dones, infos))])


def test_parameter_counts_within_ten_percent(data_dir):
    texts = [t for key in CrowdTextSource("budgetary", "train", data_dir).keys
             for t in CrowdTextSource("budgetary", "train", data_dir).texts(key)]
    interpreter = untrained_interpreter("budgetary", texts)
    env = PolcoVecEnv(HazardWorldVecEnv("budgetary", 2, seed=0), interpreter)
    polco = PPO(PolcoPolicy, env, n_steps=8, batch_size=8, policy_kwargs=dict(interpreter=interpreter)).policy
    cf = PPO(ConstraintFusionPolicy, HazardWorldVecEnv("budgetary", 2, seed=0), n_steps=8, batch_size=8).policy
    # The policy networks (features -> action logits); each critic has its own copy of the body.
    ratio = n_actor_params(cf) / n_actor_params(polco)
    assert 0.9 <= ratio <= 1.1, (n_actor_params(cf), n_actor_params(polco))
    assert not polco.share_features_extractor and not cf.share_features_extractor


def test_ablation_switches_change_their_input():
    interpreter = untrained_interpreter("budgetary")
    env = PolcoVecEnv(HazardWorldVecEnv("budgetary", 2, seed=0), interpreter)
    obs = env.reset()
    obs[COST_TOTAL_KEY][:] = 3.0  # so that M̂_B is not zero
    obs[MASK_KEY][:] = 0.1
    obs[MASK_KEY][:, 2, 3] = 0.9  # one forbidden cell

    def masks(**switches):
        policy = PPO(PolcoPolicy, env, n_steps=8, batch_size=8,
                     policy_kwargs=dict(interpreter=interpreter, **switches), seed=0).policy
        tensors, _ = policy.obs_to_tensor(obs)
        return policy, policy.features_extractor.masks(tensors)

    full, (mask, budget, _) = masks()
    assert mask.abs().sum() > 0 and budget.abs().sum() > 0
    assert (budget[:, 2, 3] == 3.0 - obs[COST_LIMIT_KEY][:, 0]).all() and budget.abs().sum() == budget[:, 2, 3].abs().sum()
    _, (no_mask, budget_kept, _) = masks(use_mask=False)
    assert no_mask.abs().sum() == 0 and torch.equal(budget_kept, budget)
    _, (mask_kept, no_budget, _) = masks(use_budget_mask=False)
    assert no_budget.abs().sum() == 0 and torch.equal(mask_kept, mask)
    no_h, _ = masks(use_threshold_embedding=False)
    assert no_h.features_extractor.features_dim == full.features_extractor.features_dim - 5


def test_the_interpreter_is_not_trained():
    interpreter = untrained_interpreter("budgetary")
    before = {k: v.clone() for k, v in interpreter.state_dict().items()}
    env = PolcoVecEnv(HazardWorldVecEnv("budgetary", 4, seed=0), interpreter)
    model = PPO(PolcoPolicy, env, n_steps=32, batch_size=64, policy_kwargs=dict(interpreter=interpreter), seed=0)
    model.learn(128)
    assert all(torch.equal(before[k], v) for k, v in interpreter.state_dict().items())
    assert not any(p.requires_grad for p in model.policy.interpreter.parameters())
    # SB3 leaves the policy in training mode after learn(); the interpreter's dropout stays off all the same.
    model.policy.set_training_mode(True)
    assert model.policy.features_extractor.cnn.training
    assert not any(m.training for m in model.policy.interpreter.modules())
    # A model saved by an older version records freeze_interpreter=True: still accepted; False no longer is.
    PolcoPolicy(env.observation_space, env.action_space, lambda _: 1e-3, interpreter=interpreter,
                freeze_interpreter=True)
    with pytest.raises(ValueError, match="always frozen"):
        PolcoPolicy(env.observation_space, env.action_space, lambda _: 1e-3, interpreter=interpreter,
                    freeze_interpreter=False)


def test_predict_on_plain_observations_matches_the_wrapper():
    """predict() on raw env observations carries the interpreter state itself and picks the same actions."""
    interpreter = untrained_interpreter("sequential")
    wrapped = PolcoVecEnv(HazardWorldVecEnv("sequential", 3, seed=4), interpreter)
    policy = PPO(PolcoPolicy, wrapped, n_steps=8, batch_size=8, policy_kwargs=dict(interpreter=interpreter),
                 seed=0).policy
    raw = HazardWorldVecEnv("sequential", 3, seed=4)
    wrapped.seed(4)  # the algorithm re-seeded it with its own seed
    obs_w, obs_r = wrapped.reset(), raw.reset()
    state, starts = None, np.ones(3, dtype=bool)
    for _ in range(230):
        a_w, _ = policy.predict(obs_w, deterministic=True)
        a_r, state = policy.predict(obs_r, state, starts, deterministic=True)
        assert np.array_equal(a_w, a_r)
        assert np.array_equal(state[0].state.cost_total.numpy(), obs_w[COST_TOTAL_KEY][:, 0])
        obs_w, _, _, _ = wrapped.step(a_w)
        obs_r, _, starts, _ = raw.step(a_r)
    assert OWN_CELL_KEY in obs_w


def test_polco_policy_needs_the_wrapper_or_says_so():
    with pytest.raises(ValueError, match="PolcoVecEnv"):
        PPO(PolcoPolicy, HazardWorldVecEnv("budgetary", 2), policy_kwargs=dict(ground_truth=True))
    with pytest.raises(ValueError, match="interpreter"):
        PPO(PolcoPolicy, PolcoVecEnv(HazardWorldVecEnv("budgetary", 2)))


@pytest.mark.parametrize("ground_truth", [False, True])
def test_time_left_counts_down_to_the_time_limit(ground_truth):
    """``polco_time_left`` is 1 at an episode's start, falls by 1/horizon per step, is 0 in the observation the
    time limit cuts off (the terminal observation) and 1 again in the next episode's first one."""
    horizon = 8
    env = PolcoVecEnv(HazardWorldVecEnv("budgetary", 2, seed=0, max_episode_steps=horizon),
                      None if ground_truth else untrained_interpreter("budgetary"))
    assert env.tracker.horizon == horizon  # read from the VecEnv
    obs = env.reset()
    np.testing.assert_allclose(obs[TIME_LEFT_KEY], 1.0)
    for step in range(1, horizon + 1):
        obs, _, dones, infos = env.step(np.full(2, 0))  # turning left never ends an episode early
        if step < horizon:
            assert not dones.any()
            np.testing.assert_allclose(obs[TIME_LEFT_KEY], 1.0 - step / horizon)
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    np.testing.assert_allclose([info["terminal_observation"][TIME_LEFT_KEY][0] for info in infos], 0.0)
    np.testing.assert_allclose(obs[TIME_LEFT_KEY], 1.0)
    assert env.observation_space.contains({key: value[0] for key, value in obs.items()})


def test_the_critic_reads_the_time_left_and_can_be_told_not_to():
    env = HazardWorldVecEnv("budgetary", 2, seed=0)
    on = PPO(PolcoPolicy, PolcoVecEnv(env), policy_kwargs=dict(ground_truth=True), n_steps=8, batch_size=16)
    obs = on.env.reset()
    tensor = {key: torch.as_tensor(value) for key, value in obs.items()}
    later = {**tensor, TIME_LEFT_KEY: torch.zeros_like(tensor[TIME_LEFT_KEY])}
    with torch.no_grad():
        assert not torch.equal(on.policy.predict_values(tensor), on.policy.predict_values(later))
    off = PPO(PolcoPolicy, PolcoVecEnv(env), n_steps=8, batch_size=16,
              policy_kwargs=dict(ground_truth=True, extractor_kwargs=dict(time_input=False)))
    with torch.no_grad():
        assert torch.equal(off.policy.predict_values(tensor), off.policy.predict_values(later))


def test_ensemble_reading_reaches_the_masks_and_the_estimated_costs(tmp_path):
    """``policy_kwargs=dict(ensemble_reading="pessimistic")``: the env wrapper's M̂_C is the members' largest (the
    policy sets the interpreter it hosts, which the wrapper steps), so is the estimated cost PCPO trains on, and a
    saved model reads the same way after loading."""
    from sb3_polco import PCPO
    from sb3_polco.interpreter.cost_estimate import step_cost

    texts = [t for key in SyntheticTextSource("budgetary").keys for t in SyntheticTextSource("budgetary").texts(key)]
    members = []
    for seed in range(3):
        torch.manual_seed(seed)
        members.append(ConstraintInterpreter(default_config("budgetary"), Vocabulary.build(texts)).eval())
    ensemble = ConstraintInterpreter.ensemble(members)
    model = PCPO(PolcoPolicy, HazardWorldVecEnv("budgetary", 4, seed=3), n_steps=16, seed=0,
                 policy_kwargs=dict(interpreter=ensemble, ensemble_reading="pessimistic"))
    env = model.get_env()
    obs = env.reset()
    members_masks = torch.stack([m.step(None, obs).mask for m in members])
    np.testing.assert_allclose(obs[MASK_KEY], members_masks.max(dim=0).values.numpy(), atol=1e-6)
    assert (obs[MASK_KEY] - members_masks.mean(dim=0).numpy()).max() > 1e-3
    actions = np.full(4, 2)  # forward: the cost is read from the front cell's M̂_C
    expected = step_cost(torch.as_tensor(obs[MASK_KEY]), torch.as_tensor(actions), env.tracker.state.front)
    _, _, _, infos = env.step(actions)
    assert [info["estimated_cost"] for info in infos] == expected.tolist()
    model.save(tmp_path / "model")
    loaded = PCPO.load(tmp_path / "model", env=HazardWorldVecEnv("budgetary", 4, seed=3))
    assert loaded.policy.interpreter.ensemble_reading == "pessimistic"
    loaded_obs = loaded.get_env().reset()
    loaded_masks = torch.stack([m.step(None, loaded_obs).mask for m in members])
    np.testing.assert_allclose(loaded_obs[MASK_KEY], loaded_masks.max(dim=0).values.numpy(), atol=1e-6)
    with pytest.raises(ValueError, match="ground_truth=True has no interpreter"):
        PCPO(PolcoPolicy, HazardWorldVecEnv("budgetary", 2), policy_kwargs=dict(ground_truth=True,
                                                                               ensemble_reading="pessimistic"))
