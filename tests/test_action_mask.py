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
from sb3_polco.policies.action_mask import allowed_actions, within_budget_actions
from sb3_polco.policies.polco_vec_env import COST_LIMIT_KEY, COST_TOTAL_KEY, MASK_KEY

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


def shield_views(own=0.0, front=(EMPTY, 0.0), ahead=(EMPTY, 0.0), sides=(EMPTY, 0.0), beside=(EMPTY, 0.0)):
    """One view and mask: the own cell (3, 6), the front cell (3, 5), (3, 4) ahead of it, (2, 5) and (4, 5) beside
    it, (2, 6) and (4, 6) beside the agent, each a (type, M̂_C) pair."""
    images = torch.full((1, 7, 7, 3), EMPTY, dtype=torch.uint8)
    mask = torch.zeros(1, 7, 7)
    mask[0, 3, 6] = own
    for (x, y), (kind, value) in {(3, 5): front, (3, 4): ahead, (2, 5): sides, (4, 5): sides, (2, 6): beside,
                                  (4, 6): beside}.items():
        images[0, x, y, 0], mask[0, x, y] = kind, value
    return mask, images


def within(views, total, limit):
    return within_budget_actions(*views, torch.tensor([float(total)]), torch.tensor([float(limit)]))[0].tolist()


def test_the_shield_rules_out_what_would_cost_beyond_the_budget():
    #                                                                   left   right  forward pickup
    lava_ahead = shield_views(front=(LAVA, 1.0))
    assert within(lava_ahead, 0, 0) == [True, True, False, True]  # budget spent: not onto the lava
    assert within(lava_ahead, 2, 3) == [True, True, True, True]  # one violation left, and (3, 4) leads off it
    assert within(lava_ahead, 0, 0.4) == [True, True, False, True]  # ĥ_C is rounded: a budget of 0
    assert within(lava_ahead, 0, 0.6) == [True, True, True, True]
    on_lava = shield_views(own=1.0)
    assert within(on_lava, 1, 1) == [False, False, True, False]  # only the free move off it
    assert within(on_lava, 0, 1) == [True, True, True, True]  # a turn costs one, and (2, 6) / (4, 6) lead off
    # Onto lava with walls ahead and beside it: leaving takes two turns on it, so the step needs three violations.
    walled = shield_views(front=(LAVA, 1.0), ahead=(WALL, 0.0), sides=(WALL, 0.0))
    assert within(walled, 0, 2)[FORWARD] is False and within(walled, 0, 3)[FORWARD] is True
    # On lava facing lava, with water (free) beside: a turn costs one and the next move is free.
    boxed = shield_views(own=1.0, front=(LAVA, 1.0), ahead=(LAVA, 1.0), beside=(WATER, 0.0))
    # A turn: one violation; forward onto the lava and a pick-up in place: one and one more turn on lava after it.
    assert within(boxed, 2, 3) == [True, True, False, False]
    assert within(boxed, 3, 3) == [False, False, False, False]  # every action costs: what the policy gets is below


@pytest.mark.parametrize("kind, env_kwargs", [("budgetary", {}), ("relational", {}),
                                              ("sequential", {"mask_self_triggers": True})])
def test_with_the_true_mask_the_shield_keeps_every_episode_within_its_budget(kind, env_kwargs):
    from sb3_polco.evaluation import evaluate_vec

    def episodes(shield):
        torch.manual_seed(0)
        m = PCPO("PolcoPolicy", HazardWorldVecEnv(kind, 4, seed=0, **env_kwargs), **TINY,
                 policy_kwargs=dict(ground_truth=True, mask_costly_actions=shield))
        return evaluate_vec(m, kind, 16, seed=0, n_envs=8, with_oracle=False, **env_kwargs)

    assert any(e.cost > e.cost_limit for e in episodes(False))  # the untrained policy overspends
    shielded = episodes(True)
    assert all(e.cost <= e.cost_limit for e in shielded) and sum(e.reward for e in shielded) > 0


def test_where_every_action_costs_the_shield_leaves_the_other_mask():
    m = model(kind="budgetary")
    mask, images = shield_views(own=1.0, front=(WALL, 0.0), beside=(WALL, 0.0))
    obs = {"image": images, MASK_KEY: mask, COST_TOTAL_KEY: torch.tensor([[1.0]]), COST_LIMIT_KEY: torch.tensor([[1.0]])}
    assert m.policy.action_mask(obs).tolist() == allowed_actions(images).tolist()  # on lava against walls: turns
    m.policy.mask_costly_actions = True
    assert m.policy.action_mask(obs).tolist() == allowed_actions(images).tolist()
    obs[MASK_KEY], obs["image"] = shield_views(own=1.0)  # on lava, a free cell ahead
    assert m.policy.action_mask(obs).tolist() == [[False, False, True, False]]


def test_the_shield_is_saved_with_the_policy(tmp_path):
    m = PCPO("PolcoPolicy", HazardWorldVecEnv("relational", 4, seed=0), **TINY,
             policy_kwargs=dict(ground_truth=True, mask_costly_actions=True))
    m.save(tmp_path / "shielded.zip")
    assert PCPO.load(tmp_path / "shielded.zip").policy.mask_costly_actions is True
    assert model(kind="relational").policy.mask_costly_actions is False  # off by default


def test_a_blocked_forward_move_is_shielded_as_staying_put():
    # On lava facing a wall, (2, 6) beside it free: a pressed forward stays on the lava like a pick-up.
    walled = shield_views(own=1.0, front=(WALL, 0.0), beside=(EMPTY, 0.0))
    assert within(walled, 0, 2) == [True, True, True, True]
    assert within(walled, 1, 2) == [True, True, False, False]  # staying costs one, and a turn more to leave
