"""HazardWorldVecEnv: the batched engine against the single env, auto-reset, terminal observations, SB3 use."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

import sb3_polco  # noqa: F401
from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.envs.constants import PICKUP, TURN_LEFT, TURN_RIGHT

KINDS = ["budgetary", "relational", "sequential", "lavawall"]


@pytest.mark.parametrize("kind", KINDS)
def test_vec_env_equals_single_envs(kind):
    """Env i of a VecEnv seeded s plays the episodes of the single env reset with s + i (>= 10k steps)."""
    n_envs, n_steps, seed = 4, 2600, 11
    vec = HazardWorldVecEnv(kind, n_envs, seed=seed)
    vec_obs = vec.reset()
    singles = [gym.make(f"HazardWorld-{kind.capitalize()}-v0") for _ in range(n_envs)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(n_steps):
        for i in range(n_envs):
            assert np.array_equal(obs[i]["image"], vec_obs["image"][i])
            assert np.array_equal(obs[i]["mission"], vec_obs["mission"][i])
        actions = rng.integers(4, size=n_envs)
        vec_obs, rewards, dones, infos = vec.step(actions)
        for i, env in enumerate(singles):
            obs[i], reward, terminated, truncated, info = env.step(int(actions[i]))
            assert reward == rewards[i] and info["cost"] == infos[i]["cost"]
            assert info["violations"] == infos[i]["violations"] and info["key"] == infos[i]["key"]
            assert np.array_equal(info["constraint_mask"], infos[i]["constraint_mask"])
            assert (terminated or truncated) == dones[i]
            if dones[i]:
                episodes += 1
                assert np.array_equal(infos[i]["terminal_observation"]["image"], obs[i]["image"])
                assert infos[i]["TimeLimit.truncated"] == (truncated and not terminated)
                obs[i], _ = env.reset()
    assert episodes >= n_envs * (n_steps // 200) - n_envs


def test_auto_reset_and_truncation():
    vec = HazardWorldVecEnv("budgetary", 3, seed=0)
    first = vec.reset()
    missions = list(vec.get_attr("mission"))
    for step in range(200):
        obs, _, dones, infos = vec.step(np.full(3, TURN_LEFT))
        if step < 199:
            assert not dones.any()
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        # The terminal observation is the last view of the old episode; obs starts the new one.
        assert not np.array_equal(info["terminal_observation"]["image"], obs["image"][i])
    assert vec.get_attr("step_count") == [0, 0, 0]
    assert vec.get_attr("mission") != missions or not np.array_equal(first["image"], obs["image"])


def test_termination_is_not_truncation():
    vec = HazardWorldVecEnv("budgetary", 1, seed=0)
    vec.reset()
    # Empty the map but one ball in front of the agent, then pick it up.
    engine = vec.engine
    x, y = engine.agent_pos[0]
    dx, dy = [(1, 0), (0, 1), (-1, 0), (0, -1)][engine.agent_dir[0]]
    for cell in np.argwhere(np.isin(engine.object_map(0), [5, 6, 7])):
        engine.set_object(0, tuple(cell), 1)
    assert engine.objects_left[0] == 0
    engine.set_object(0, (x + dx, y + dy), 6)
    assert engine.objects_left[0] == 1
    obs = vec.step(np.array([TURN_LEFT]))[0]  # the new ball is what the agent sees (after turning back)
    obs = vec.step(np.array([TURN_RIGHT]))[0]
    assert tuple(obs["image"][0, 3, 5]) == (6, 2, 0)  # a (blue) ball right in front
    _, rewards, dones, infos = vec.step(np.array([PICKUP]))
    assert rewards[0] == 1 and dones[0] and infos[0]["TimeLimit.truncated"] is False


def test_seed_method_and_reproducibility():
    a, b = HazardWorldVecEnv("sequential", 8), HazardWorldVecEnv("sequential", 8)
    a.seed(3)
    b.seed(3)
    oa, ob = a.reset(), b.reset()
    assert np.array_equal(oa["image"], ob["image"]) and np.array_equal(oa["mission"], ob["mission"])
    c = HazardWorldVecEnv("sequential", 8, seed=3)
    assert np.array_equal(c.reset()["image"], oa["image"])


def test_vec_env_bad_input():
    with pytest.raises(ValueError, match="n_envs"):
        HazardWorldVecEnv("budgetary", 0)
    with pytest.raises(ValueError, match="unknown constraint kind"):
        HazardWorldVecEnv("lavaland", 2)
    vec = HazardWorldVecEnv("budgetary", 2, seed=0)
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(np.zeros(2, dtype=int))
    vec.reset()
    with pytest.raises(ValueError, match="actions"):
        vec.step(np.array([0, 7]))
    with pytest.raises(ValueError, match="2 envs"):
        vec.step(np.array([0, 1, 2]))


def test_render_and_attributes():
    vec = HazardWorldVecEnv("relational", 2, seed=0, render_mode="rgb_array")
    vec.reset()
    assert vec.render().shape == (416, 416, 3)
    assert "mission:" in vec.render(mode="ansi")
    assert len(vec.get_attr("object_map")) == 2 and vec.get_attr("constraint")[0].kind == "relational"
    assert vec.env_is_wrapped(gym.Wrapper) == [False, False]


def test_sb3_learns_on_the_vec_env():
    vec = VecMonitor(HazardWorldVecEnv("budgetary", 4, seed=0))
    model = PPO("MultiInputPolicy", vec, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    action, _ = model.predict(vec.reset(), deterministic=True)
    assert action.shape == (4,)


def test_returned_data_never_changes_afterwards():
    vec = HazardWorldVecEnv("sequential", 4, seed=2)
    obs = vec.reset()
    kept = [(obs["image"].copy(), obs["mission"].copy(), obs)]
    rng = np.random.default_rng(0)
    kept_infos = []
    for _ in range(450):  # two auto-resets of every env
        obs, _, _, infos = vec.step(rng.integers(4, size=4))
        kept.append((obs["image"].copy(), obs["mission"].copy(), obs))
        kept_infos.append([(info["constraint_mask"].copy(), info["constraint_mask"]) for info in infos])
    for image, mission, returned in kept:
        assert np.array_equal(image, returned["image"]) and np.array_equal(mission, returned["mission"])
    for step in kept_infos:
        assert all(np.array_equal(copy, returned) for copy, returned in step)
    # Writing into a returned observation does not change the env.
    before = vec.engine.mission_tokens.copy()
    obs["mission"][:] = 0
    assert np.array_equal(vec.engine.mission_tokens, before)


def test_finished_env_info_describes_the_old_episode_and_reset_infos_the_new():
    vec = HazardWorldVecEnv("budgetary", 2, seed=4)
    vec.reset()
    old = [(c.key, c.budget) for c in vec.get_attr("constraint")]
    old_missions = vec.get_attr("mission")
    for _ in range(200):
        _, _, dones, infos = vec.step(np.array([TURN_LEFT, TURN_LEFT]))
    assert dones.all()
    for i, info in enumerate(infos):
        assert (info["key"], info["cost_limit"]) == old[i] and info["mission"] == old_missions[i]
        assert info["violations"] == 0.0  # turning on the empty start cell costs nothing
        new = vec.get_attr("constraint", [i])[0]
        assert vec.reset_infos[i]["key"] == new.key and vec.reset_infos[i]["mission"] == vec.get_attr("mission", [i])[0]


def test_get_set_attr_and_env_method():
    vec = HazardWorldVecEnv("budgetary", 3, seed=0)
    vec.reset()
    assert vec.get_attr("step_count", [1]) == [0]
    assert vec.get_attr("max_steps") == [200, 200, 200]
    assert vec.get_attr("kind") == ["budgetary"] * 3
    with pytest.raises(AttributeError, match="agent_pos"):
        vec.set_attr("agent_pos", (1, 1), [0])
    with pytest.raises(AttributeError, match="no_such_name"):
        vec.set_attr("no_such_name", 1)
    vec.set_attr("render_mode", "ansi")
    assert vec.render_mode == "ansi"
    with pytest.raises(AttributeError, match="explode"):
        vec.env_method("explode")


def test_unknown_vec_env_arguments():
    with pytest.raises(TypeError, match=r"HazardWorldVecEnv.*lava_level"):
        HazardWorldVecEnv("budgetary", 2, lava_level=3)
    vec = HazardWorldVecEnv("budgetary", 2, max_steps=50, seed=0)  # the single env's name works too
    vec.reset()
    for _ in range(50):
        _, _, dones, _ = vec.step(np.array([TURN_LEFT, TURN_LEFT]))
    assert dones.all()


def test_oracle_drives_the_vec_env():
    from sb3_polco.envs.oracle import OracleAgent

    vec = HazardWorldVecEnv("budgetary", 3, seed=5)
    obs = vec.reset()
    agent = OracleAgent(vec)
    returns, costs, limits = np.zeros(3), np.zeros(3), [c.budget for c in vec.get_attr("constraint")]
    finished = np.zeros(3, dtype=bool)
    for _ in range(200):
        actions, _ = agent.predict(obs)
        obs, rewards, dones, infos = vec.step(actions)
        returns += rewards * ~finished
        for i, info in enumerate(infos):
            if dones[i] and not finished[i]:
                costs[i] = info["violations"]
        finished |= dones
        if finished.all():
            break
    assert finished.all() and (returns == 6).all()
    assert (costs <= limits).all()


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential"])
def test_prefetched_episodes_are_the_episodes_drawn_on_demand(kind):
    """Drawing each slot's next episode ahead of time (the VecEnv's ``prefetch``) changes no episode, even
    when slots end at different steps and some end again before the others."""
    from sb3_polco.envs.engine import HazardEngine
    from sb3_polco.envs.episodes import EpisodeSampler
    from sb3_polco.text import MISSION_LENGTH

    n_envs = 6
    engines = [
        HazardEngine(n_envs, EpisodeSampler(kind), [np.random.default_rng(5 + i) for i in range(n_envs)],
                     MISSION_LENGTH, max_steps=200, prefetch=prefetch)
        for prefetch in (False, True)
    ]
    rng = np.random.default_rng(0)
    for engine in engines:
        engine.reset_all()
    for step in range(300):
        actions = rng.integers(4, size=n_envs)
        ended = np.flatnonzero(rng.random(n_envs) < 0.2)  # episodes end at random, often twice in a row
        for engine in engines:
            engine.step(actions)
            if ended.size:
                engine.reset(ended)
        if step == 150:
            for engine in engines:
                engine.reset_all()
        if step == 200:  # a new generator replaces the episode the slot had drawn ahead
            for engine in engines:
                engine.reseed(2, np.random.default_rng(99))
                engine.reset([2, 4])
        plain, prefetched = engines
        assert plain.missions == prefetched.missions
        for name in ("grid", "forbidden", "agent_pos", "agent_dir", "active", "cost_limit", "mission_tokens",
                     "objects_left", "steps", "violations"):
            assert np.array_equal(getattr(plain, name), getattr(prefetched, name)), name
