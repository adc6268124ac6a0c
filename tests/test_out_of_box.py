"""``PCPO("PolcoPolicy", env).learn()`` with no policy argument: the interpreter for the env's texts is pre-trained
on first use and cached (sb3_polco/interpreter/cache.py)."""

import pytest

from sb3_polco import PCPO
from sb3_polco.envs.vec_env import HazardWorldVecEnv
from sb3_polco.interpreter import cache

SMALL = dict(n_steps=16, batch_size=32, seed=0)


@pytest.fixture
def small_stage1(tmp_path, monkeypatch):
    """A private cache and an 8-trajectory default Stage 1 (5,000 take minutes)."""
    monkeypatch.setenv("POLCO_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(cache, "DEFAULT_TRAJECTORIES", 8)
    return tmp_path / "cache" / "interpreters"


@pytest.mark.parametrize("kind", ["budgetary", "sequential", "lavawall"])
def test_polco_policy_needs_no_argument(small_stage1, kind):
    env = HazardWorldVecEnv(kind, n_envs=2, seed=0, text_source="synthetic")
    model = PCPO("PolcoPolicy", env, **SMALL)
    model.learn(32)
    files = list(small_stage1.glob("*.pt"))
    interpreter_kind = "budgetary" if kind == "lavawall" else kind  # Lavawall's texts are Budgetary lava texts
    assert len(files) == 1 and files[0].name.startswith(f"{interpreter_kind}-n8-s0-")
    assert model.policy.interpreter.kind == interpreter_kind

    # The second model loads the cached file: no second Stage 1.
    before = files[0].stat().st_mtime_ns
    second = PCPO("PolcoPolicy", HazardWorldVecEnv(kind, n_envs=2, seed=1, text_source="synthetic"), **SMALL)
    assert files[0].stat().st_mtime_ns == before
    for name, tensor in model.policy.interpreter.state_dict().items():
        assert second.policy.interpreter.state_dict()[name].equal(tensor)


def test_crowd_and_synthetic_texts_never_share_an_interpreter(small_stage1, data_dir):
    PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", n_envs=2, text_source="synthetic"), **SMALL)
    PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", n_envs=2, data_dir=data_dir), **SMALL)
    assert len(list(small_stage1.glob("budgetary-n8-s0-*.pt"))) == 2


def test_a_new_default_model_never_loads_an_older_cached_file(small_stage1, monkeypatch):
    import dataclasses

    from sb3_polco.constraints import Kind
    from sb3_polco.interpreter import kinds

    first = cache.pretrained_interpreter("relational", 8, text_source="synthetic", progress=False, log=None)
    view_only = dataclasses.replace(kinds.KIND_SETTINGS[Kind.RELATIONAL], seen_map=False)
    monkeypatch.setitem(kinds.KIND_SETTINGS, Kind.RELATIONAL, view_only)
    second = cache.pretrained_interpreter("relational", 8, text_source="synthetic", progress=False, log=None)
    assert second != first and first.is_file() and second.is_file()


def test_the_placeholder_sets_the_stage1_budget_and_is_checked(small_stage1):
    env = HazardWorldVecEnv("budgetary", n_envs=2, text_source="synthetic")
    PCPO("PolcoPolicy", env, policy_kwargs={"interpreter": "pretrained:budgetary:9"}, **SMALL)
    assert [path.name.split("-")[1] for path in small_stage1.glob("*.pt")] == ["n9"]
    with pytest.raises(ValueError, match="the env's texts are budgetary constraints"):
        PCPO("PolcoPolicy", env, policy_kwargs={"interpreter": "pretrained:relational:9"}, **SMALL)


def test_the_placeholder_asks_for_an_ensemble(small_stage1):
    env = HazardWorldVecEnv("budgetary", n_envs=2, text_source="synthetic")
    model = PCPO("PolcoPolicy", env, policy_kwargs={"interpreter": "pretrained:budgetary:8:members=2"}, **SMALL)
    assert model.policy.interpreter.config.members == 2
    single = PCPO("PolcoPolicy", env, policy_kwargs={"interpreter": "pretrained:budgetary:8"}, **SMALL)
    assert single.policy.interpreter.config.members == 1
    # Two files: the ensemble's named for its members, the single model's as before ensembles could be cached.
    names = sorted(path.name.rsplit("-", 1)[0] for path in small_stage1.glob("*.pt"))
    assert names == ["budgetary-n8-s0", "budgetary-n8-s0-m2"]
    # Member 0 of the ensemble is the single model (seed 0); the member seeds 0, 1 differ.
    ensemble = model.policy.interpreter
    for name, tensor in single.policy.interpreter.mask_module.state_dict().items():
        assert ensemble.mask_module.members[0].state_dict()[name].equal(tensor), name


def test_ground_truth_needs_no_interpreter(small_stage1):
    PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", n_envs=2, text_source="synthetic"),
         policy_kwargs={"ground_truth": True}, **SMALL)
    assert not small_stage1.exists()


def test_the_interpreter_learns_the_mask_the_env_shows(small_stage1):
    """An env made with mask_self_triggers (a VecEnv of single envs, or the batched one) gets an interpreter
    pre-trained on that mask, cached apart from the other."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_polco.interpreter.io import load_interpreter, read_payload

    PCPO("PolcoPolicy", HazardWorldVecEnv("sequential", n_envs=2, text_source="synthetic"), **SMALL)
    singles = DummyVecEnv([lambda: gym.make("HazardWorld-Sequential-v0", text_source="synthetic",
                                            mask_self_triggers=True)] * 2)
    PCPO("PolcoPolicy", singles, **SMALL)
    files = sorted(small_stage1.glob("*.pt"))
    assert [path.name.rsplit("-", 1)[0] for path in files] == ["sequential-n8-s0", "sequential-n8-s0-st"]
    assert [read_payload(path)["info"]["settings"]["mask_self_triggers"] for path in files] == [False, True]
    batched = PCPO("PolcoPolicy", HazardWorldVecEnv("sequential", n_envs=2, text_source="synthetic",
                                                    mask_self_triggers=True), **SMALL)
    assert sorted(small_stage1.glob("*.pt")) == files  # the cached file of that mask
    marked = load_interpreter(files[1]).state_dict()
    assert all(batched.policy.interpreter.state_dict()[name].equal(tensor) for name, tensor in marked.items())
