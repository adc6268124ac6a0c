"""Small input faults get a clear error (or are accepted) the same way everywhere: duplicate JSON keys, a byte-order
mark, bad seeds, stepping a finished episode, action types of the single env and the VecEnv."""

import json

import gymnasium as gym
import numpy as np
import pytest

import sb3_polco  # noqa: F401 (registers the envs)
from sb3_polco.cli.main import main
from sb3_polco.constraints import all_keys
from sb3_polco.envs.vec_env import HazardWorldVecEnv
from sb3_polco.text.sources import TextDataError, load_constraint_file


def _dataset_text(duplicate: str | None = None) -> str:
    entries = [f'"{key}": ["Do not touch the lava more than twice."]' for key in all_keys("budgetary")]
    if duplicate:
        entries.append(f'"{duplicate}": ["Stay off the water."]')
    return "{" + ", ".join(entries) + "}"


def test_a_duplicate_key_is_an_error_naming_it(tmp_path):
    path = tmp_path / "budgetary-train.json"
    path.write_text(_dataset_text(duplicate="lava2"))
    json.loads(path.read_text())  # plain JSON would keep the last value silently
    with pytest.raises(TextDataError, match="key 'lava2' appears twice"):
        load_constraint_file(path, "budgetary")


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "budgetary-train.json"
    path.write_bytes(b"\xef\xbb\xbf" + _dataset_text().encode())
    assert load_constraint_file(path, "budgetary")["lava2"] == ["Do not touch the lava more than twice."]


@pytest.mark.parametrize("command", [["rollout"], ["train", "--ground-truth"], ["pretrain", "--kind", "budgetary",
                                                                               "--out", "x.pt"]])
def test_a_negative_seed_names_the_option(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--seed", "-1"])
    assert exit_info.value.code == 2
    assert "argument --seed: expected a seed, an integer >= 0, got -1" in capsys.readouterr().err


def test_stepping_a_finished_episode_raises():
    env = gym.make("HazardWorld-Budgetary-v0", text_source="synthetic", max_steps=3)
    with pytest.raises(gym.error.ResetNeeded, match="before reset"):
        env.unwrapped.step(0)
    env.reset(seed=0)
    for _ in range(3):
        *_, terminated, truncated, _ = env.step(2)
    assert terminated or truncated
    with pytest.raises(gym.error.ResetNeeded, match="after the episode ended"):
        env.step(2)
    env.reset(seed=1)
    env.step(2)  # a new episode steps again


@pytest.mark.parametrize("action,accepted", [(2, True), (np.int64(2), True), (2.0, True), (np.array(2), True),
                                             (2.5, False), (4, False), (-1, False), ("2", False), (True, False)])
def test_the_single_env_and_the_vec_env_accept_the_same_actions(action, accepted):
    env = gym.make("HazardWorld-Budgetary-v0", text_source="synthetic").unwrapped
    env.reset(seed=0)
    vec = HazardWorldVecEnv("budgetary", n_envs=1, seed=0, text_source="synthetic")
    vec.reset()
    if accepted:
        env.step(action)
        vec.step(np.array([action]))
    else:
        with pytest.raises(ValueError, match=r"HazardWorldEnv: actions must be integers in 0\.\.3"):
            env.step(action)
        with pytest.raises(ValueError, match=r"HazardWorldVecEnv: actions must be integers in 0\.\.3"):
            vec.step(np.array([action]))
