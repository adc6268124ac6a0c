"""``mask_noop_actions``: a forward move into a wall or an object and a pick-up with nothing in front get
probability 0 in every path to the action distribution (rollouts, updates, predict), and nothing changes without it."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

import sb3_polco  # noqa: F401
from sb3_polco import PCPO
from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.envs.constants import BALL, EMPTY, FORWARD, KEY, LAVA, PICKUP, WALL, WATER
from sb3_polco.interpreter.own_cell import WALKABLE_TABLE
from sb3_polco.policies import ConstraintFusionPolicy, PolcoPolicy
from sb3_polco.policies.action_mask import allowed_actions

TINY = dict(n_steps=16, batch_size=64, n_critic_updates=1, seed=0)


def views(fronts) -> torch.Tensor:
    images = torch.full((len(fronts), 7, 7, 3), EMPTY, dtype=torch.uint8)
    images[:, 3, 5, 0] = torch.as_tensor(fronts)
    return images


def test_allowed_actions_follow_the_front_cell():
    allowed = allowed_actions(views([EMPTY, LAVA, WATER, WALL, BALL, KEY]))
    #                                left   right  forward pickup
    assert allowed.tolist() == [[True, True, True, False],   # empty floor: walk on, nothing to pick up
                                [True, True, True, False],   # hazards are walkable
                                [True, True, True, False],
                                [True, True, False, False],  # a wall: only the turns
                                [True, True, False, True],   # an object blocks and can be picked up
                                [True, True, False, True]]


def model(policy="PolcoPolicy", mask=True, algo=PCPO, kind="sequential"):
    kwargs = dict(ground_truth=True) if policy == "PolcoPolicy" else {}
    settings = TINY if algo is PCPO else dict(n_steps=16, batch_size=64, seed=0)
    return algo(policy, HazardWorldVecEnv(kind, 4, seed=0), policy_kwargs=dict(mask_noop_actions=mask, **kwargs),
                **settings)


def observations(m, steps=60):
    """Observations the model's own env produced, with the policy acting (so masks vary)."""
    env, obs, batch = m.env, m.env.reset(), []
    for _ in range(steps):
        batch.append(obs)
        actions, _ = m.predict(obs)
        obs, *_ = env.step(actions)
    return {k: np.concatenate([b[k] for b in batch]) for k in batch[0]}


@pytest.mark.parametrize("policy", ["PolcoPolicy", "CFPolicy"])
def test_every_path_gives_no_op_actions_probability_zero(policy):
    m = model(policy)
    obs = observations(m)
    tensor, _ = m.policy.obs_to_tensor(obs)
    allowed = allowed_actions(tensor["image"])
    assert (~allowed).any(axis=0)[[FORWARD, PICKUP]].all()  # both kinds of no-op occur in the batch
    with torch.no_grad():
        probs = m.policy.get_distribution(tensor).distribution.probs  # the update's distribution (and predict's)
        actions, _, _, log_prob = m.policy.forward_with_costs(tensor)  # the rollout's
        _, log_prob_eval, _ = m.policy.evaluate_actions(tensor, actions)  # PPO's
        forward_actions, _, _ = m.policy(tensor)
    assert (probs[~allowed] == 0).all() and torch.allclose(probs.sum(1), torch.ones(len(probs)))
    assert allowed[torch.arange(len(actions)), actions].all()
    assert allowed[torch.arange(len(actions)), forward_actions].all()
    # the rollout's log-probabilities are the update's: the ratio of a policy step starts at 1
    chosen = probs[torch.arange(len(actions)), actions].log()
    assert torch.allclose(log_prob, chosen, atol=1e-5) and torch.allclose(log_prob_eval, chosen, atol=1e-5)


def test_without_the_option_nothing_is_masked():
    m = model(mask=False)
    tensor, _ = m.policy.obs_to_tensor(observations(m, steps=10))
    with torch.no_grad():
        probs = m.policy.get_distribution(tensor).distribution.probs
    assert (probs > 0).all()


def test_a_masked_policy_trains_and_keeps_the_option_when_saved(tmp_path):
    m = model()
    m.learn(128)
    assert all(np.isfinite(v) for k, v in m.logger.name_to_value.items() if isinstance(v, float))
    played = []
    env, obs = m.env, m.env.reset()
    for _ in range(50):
        actions, _ = m.predict(obs)
        played.append((obs["image"][:, 3, 5, 0].copy(), actions))
        obs, *_ = env.step(actions)
    for fronts, actions in played:
        assert not ((actions == FORWARD) & ~WALKABLE_TABLE[fronts]).any()
    m.save(tmp_path / "masked.zip")
    assert PCPO.load(tmp_path / "masked.zip").policy.mask_noop_actions is True
    m.policy.save(tmp_path / "policy.pth")  # the policy alone: its constructor parameters
    assert PolcoPolicy.load(tmp_path / "policy.pth").mask_noop_actions is True


def test_sb3_ppo_samples_only_allowed_actions():
    m = model(ConstraintFusionPolicy, algo=PPO)
    m.learn(64)
    tensor, _ = m.policy.obs_to_tensor(observations(m, steps=20))
    with torch.no_grad():
        actions, _, _ = m.policy(tensor)
    assert allowed_actions(tensor["image"])[torch.arange(len(actions)), actions].all()


def _without_model_format(path, out):
    """A copy of a model zip as versions before the mask saved it: no ``model_format`` in its data."""
    import json
    import zipfile

    with zipfile.ZipFile(path) as source, zipfile.ZipFile(out, "w") as copy:
        for item in source.infolist():
            content = source.read(item.filename)
            if item.filename == "data":
                data = json.loads(content)
                del data["model_format"]
                content = json.dumps(data).encode()
            copy.writestr(item, content)


def test_the_mask_is_the_default_and_older_models_load_as_they_were_trained(tmp_path):
    m = PCPO("PolcoPolicy", HazardWorldVecEnv("sequential", 4, seed=0), policy_kwargs=dict(ground_truth=True), **TINY)
    assert m.policy.mask_noop_actions is True and "mask_noop_actions" not in m.policy_kwargs
    m.save(tmp_path / "new.zip")
    assert PCPO.load(tmp_path / "new.zip").policy.mask_noop_actions is True
    _without_model_format(tmp_path / "new.zip", tmp_path / "older.zip")
    older = PCPO.load(tmp_path / "older.zip")
    assert older.policy.mask_noop_actions is False
    tensor, _ = older.policy.obs_to_tensor(older.env.reset() if older.env else m.env.reset())
    with torch.no_grad():
        assert (older.policy.get_distribution(tensor).distribution.probs > 0).all()
    older.save(tmp_path / "older-again.zip")  # saved again, it keeps acting unmasked
    assert PCPO.load(tmp_path / "older-again.zip").policy.mask_noop_actions is False
