"""POLCO end to end: PCPO("PolcoPolicy", env).learn(), the baselines, and one zip that holds everything."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

import sb3_polco  # noqa: F401
from sb3_polco import FPO, PCPO, TRPO, HazardWorldVecEnv, PolcoVecEnv
from sb3_polco.interpreter.io import save_interpreter
from tests.test_policies import untrained_interpreter

ALGOS = [PCPO, TRPO, FPO]



@pytest.fixture(scope="module")
def interpreter_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("interpreter") / "budgetary.pt"
    save_interpreter(untrained_interpreter("budgetary"), path)
    return path


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("policy", ["PolcoPolicy", "CFPolicy", "PolcoPolicy-gt"])
def test_short_learn(algo, policy, interpreter_file):
    kwargs = {}
    if policy == "PolcoPolicy":
        kwargs = dict(interpreter=str(interpreter_file))
    elif policy == "PolcoPolicy-gt":
        policy, kwargs = "PolcoPolicy", dict(ground_truth=True)
    model = algo(policy, HazardWorldVecEnv("budgetary", 4, seed=0), n_steps=32, batch_size=64, seed=0,
                 policy_kwargs=kwargs)
    model.learn(256)
    assert model.num_timesteps == 256
    assert isinstance(model.env, PolcoVecEnv) == (policy == "PolcoPolicy")


def test_polco_trains_on_the_estimated_cost(interpreter_file):
    model = PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", 4, seed=0), n_steps=32, batch_size=64, seed=0,
                 policy_kwargs=dict(interpreter=str(interpreter_file)))
    assert (model.estimated_cost_info_key, model.estimated_cost_limit_info_key) == ("estimated_cost",
                                                                                    "estimated_cost_limit")
    interpreter = model.policy.interpreter
    before = {k: v.clone() for k, v in interpreter.state_dict().items()}
    model.learn(256)
    # The frozen interpreter does not move under PCPO's Fisher-vector products and line search.
    assert all(torch.equal(before[k], v) for k, v in interpreter.state_dict().items())
    assert model.env.interpreter is interpreter  # one module, shared by the wrapper and the policy
    gt = PCPO("PolcoPolicy", HazardWorldVecEnv("budgetary", 4, seed=0), policy_kwargs=dict(ground_truth=True))
    assert gt.estimated_cost_info_key is None  # ground truth: the env's own cost


def test_save_load_in_a_fresh_process_without_the_interpreter_file(tmp_path, interpreter_file):
    model = PCPO("PolcoPolicy", HazardWorldVecEnv("sequential", 3, seed=0), n_steps=32, batch_size=48, seed=0,
                 policy_kwargs=dict(interpreter=str(_sequential_file(tmp_path))))
    model.learn(96)
    model.save(tmp_path / "polco.zip")
    (tmp_path / "sequential.pt").unlink()  # the zip must hold everything

    raw = HazardWorldVecEnv("sequential", 3, seed=5)
    obs, state, starts, here = raw.reset(), None, np.ones(3, dtype=bool), []
    for _ in range(60):
        actions, state = model.predict(obs, state, starts, deterministic=True)
        here.append(actions.tolist())
        obs, _, starts, _ = raw.step(actions)

    script = f"""
import json, numpy as np, sb3_polco
from sb3_polco import PCPO, HazardWorldVecEnv
model = PCPO.load({str(tmp_path / "polco.zip")!r})
raw = HazardWorldVecEnv("sequential", 3, seed=5)
obs, state, starts, out = raw.reset(), None, np.ones(3, dtype=bool), []
for _ in range(60):
    actions, state = model.predict(obs, state, starts, deterministic=True)
    out.append(actions.tolist())
    obs, _, starts, _ = raw.step(actions)
print(json.dumps(out))
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == here


def test_load_with_a_raw_env_wraps_it_and_trains_on(tmp_path, interpreter_file):
    model = FPO("PolcoPolicy", HazardWorldVecEnv("budgetary", 4, seed=0), n_steps=32, batch_size=64, seed=0,
                policy_kwargs=dict(interpreter=str(interpreter_file)))
    model.learn(128)
    model.save(tmp_path / "fpo.zip")
    loaded = FPO.load(tmp_path / "fpo.zip", env=HazardWorldVecEnv("budgetary", 2, seed=1))
    assert isinstance(loaded.env, PolcoVecEnv) and loaded.n_envs == 2
    loaded.learn(64)
    params = dict(model.policy.named_parameters())
    for name, p in loaded.policy.interpreter.named_parameters(prefix="features_extractor.interpreter"):
        assert torch.equal(p, params[name])


def _sequential_file(tmp_path):
    path = tmp_path / "sequential.pt"
    save_interpreter(untrained_interpreter("sequential"), path)
    return path
