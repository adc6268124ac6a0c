"""rl-zoo style configs (sb3_polco/zoo_configs/*.yml), `polco train --config`, and the rl-zoo launcher
`python -m sb3_polco.zoo`."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import gym_patches_undone as _gym_patches_undone

from sb3_polco import FPO, PCPO, TRPO
from sb3_polco.algos.defaults import (
    BATCH_STEPS,
    COST_ALGO_KWARGS,
    DEFAULT_ALGO_KWARGS,
    PCPO_BATCH_STEPS,
    PCPO_CONSTRAINT_KWARGS,
)
from sb3_polco.cli.main import _train_settings as train_settings
from sb3_polco.cli.main import build_parser, main
from sb3_polco.cli.training import TrainSettings
from sb3_polco.envs.registration import ENV_IDS, kind_of
from sb3_polco.runtime import cpu_description
from sb3_polco.zoo.config import (
    FILE_ALGOS,
    LinearSchedule,
    PretrainedInterpreter,
    ZooConfigError,
    algo_of_file,
    check_entry,
    config_entry,
    load_train_kwargs,
    parse_dict_string,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "sb3_polco" / "zoo_configs"
SHIPPED = {"pcpo": ("pcpo", "PolcoPolicy"), "trpo": ("trpo", "PolcoPolicy"), "fpo": ("fpo", "PolcoPolicy"),
           "trpo_cf": ("trpo", "CFPolicy"), "pcpo_cf": ("pcpo", "CFPolicy")}
BUDGETARY = "HazardWorld-Budgetary-v0"


@pytest.fixture(autouse=True)
def _undo_rl_zoo_gym_patches():
    """The other test files in this worker must keep gymnasium's own TimeLimit."""
    with _gym_patches_undone():
        yield


def _tiny_config(path: Path, **entry) -> Path:
    base = {"n_envs": 2, "n_timesteps": 16, "policy": "PolcoPolicy",
            "policy_kwargs": {"interpreter": "pretrained:budgetary:4"}, "env_kwargs": {"text_source": "synthetic"},
            "n_steps": 8, "batch_size": 16}
    path.write_text(yaml.safe_dump({BUDGETARY: {**base, **entry}}))
    return path


# ----------------------------------------------------------------------------------------------------------------
# The shipped files
# ----------------------------------------------------------------------------------------------------------------
def test_every_method_has_a_file_with_every_env():
    assert {p.stem for p in CONFIGS.glob("*.yml")} == set(SHIPPED) == set(FILE_ALGOS)
    for stem in SHIPPED:
        text = (CONFIGS / f"{stem}.yml").read_text()
        assert text.startswith("#") and "algos/defaults.py" in text.split("\n\n")[0]  # says where the values come from
        assert set(yaml.safe_load(text)) == set(ENV_IDS)


@pytest.mark.parametrize("env_id", list(ENV_IDS))
@pytest.mark.parametrize("stem", list(SHIPPED))
def test_shipped_config_loads_and_validates(stem, env_id):
    path = CONFIGS / f"{stem}.yml"
    algo, policy = SHIPPED[stem]
    assert algo_of_file(path) == algo
    values = load_train_kwargs(path, env_id)
    settings = TrainSettings(**values)
    settings.check()
    assert (settings.env, settings.algo, settings.policy) == (env_id, algo, policy)
    assert settings.interpreter is None and not settings.ground_truth  # pretrained:<kind> -> pre-train in the run
    kwargs = settings.algo_kwargs
    # The values of algos/defaults.py (what `polco train` uses): the paper's 10,000-step batches, PCPO's on Budgetary.
    batch = PCPO_BATCH_STEPS.get(kind_of(env_id), BATCH_STEPS) if algo == "pcpo" else BATCH_STEPS
    assert kwargs["n_steps"] * settings.n_envs == batch
    for key, value in DEFAULT_ALGO_KWARGS.items():
        assert kwargs[key] == value, f"{path} [{env_id}]: {key}={kwargs[key]!r}, training.py has {value!r}"
    if algo != "trpo":
        assert {k: kwargs[k] for k in COST_ALGO_KWARGS} == COST_ALGO_KWARGS
    constraint = PCPO_CONSTRAINT_KWARGS.get(kind_of(env_id), {}) if algo == "pcpo" else {}
    for key in ("constraint", "cost_limit_margin"):
        assert kwargs.get(key) == constraint.get(key), f"{path} [{env_id}]: {key}"
    assert kwargs.get("penalty") == (1.0 if algo == "fpo" else None)
    # rl-zoo's view of the same entry: PolcoPolicy names the interpreter of the env's kind.
    zoo = check_entry(config_entry(path, env_id), env_id, algo, lambda key: str(path), for_zoo=True)
    if policy == "PolcoPolicy":
        assert zoo["interpreter"] == PretrainedInterpreter(kind_of(env_id))
    else:
        assert "interpreter" not in zoo and zoo["policy_kwargs"] == {}


# ----------------------------------------------------------------------------------------------------------------
# polco train --config
# ----------------------------------------------------------------------------------------------------------------
def test_train_config_tiny_run_writes_the_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--config", str(CONFIGS / "pcpo.yml"), "--timesteps", "32", "--n-envs", "4",
            "--hyperparams", "n_steps:8", "batch_size:32", "--pretrain-trajectories", "4", "--eval-episodes", "4",
            "--text-source", "synthetic", "--out", str(out), "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["timesteps"] == 32 and summary["overall"]["n_episodes"] == 4
    assert {p.name for p in out.iterdir()} >= {"interpreter.pt", "model.zip", "tb", "eval.json", "run.json"}
    run = json.loads((out / "run.json").read_text())
    assert (run["env"], run["algo"], run["policy"], run["n_envs"], run["pretrain_trajectories"]) == (
        BUDGETARY, "pcpo", "PolcoPolicy", 4, 4)
    # What ran: package versions, the CPU and the commit of this checkout.
    assert run["provenance"]["versions"]["torch"] and run["provenance"]["versions"]["stable_baselines3"]
    assert run["provenance"]["cpu"] == cpu_description()
    commit = run["provenance"]["git_commit"]
    assert commit is None or (len(commit) == 40 and int(commit, 16) >= 0)
    # --hyperparams over the file, the file over training.py's defaults.
    assert run["algo_kwargs"]["n_steps"] == 8 and run["algo_kwargs"]["batch_size"] == 32
    assert run["algo_kwargs"]["projection"] == "kl" and run["algo_kwargs"]["cost_gae_lambda"] == 0.9
    model = PCPO.load(out / "model.zip", device="cpu")
    assert model.n_steps == 8 and model.target_kl == 0.02


def _settings(*argv: str) -> TrainSettings:
    return train_settings(build_parser().parse_args(["train", *argv]))


def test_options_given_override_the_file(tmp_path):
    conf = str(CONFIGS / "pcpo.yml")
    from_file = _settings("--config", conf, "--env", "HazardWorld-Sequential-v0")
    assert (from_file.n_envs, from_file.timesteps, from_file.algo_kwargs["n_steps"]) == (50, 1_000_000, 200)
    given = _settings("--config", conf, "--env", "HazardWorld-Sequential-v0", "--n-envs", "4", "--timesteps", "64",
                      "--seed", "3", "--algo", "pcpo", "--hyperparams", "target_kl:0.02", "learning_rate:lin_1e-3")
    assert (given.n_envs, given.timesteps, given.seed, given.algo) == (4, 64, 3, "pcpo")
    # PCPO's own arguments are no TRPO arguments: another --algo needs its own file.
    with pytest.raises(ZooConfigError, match=r"projection='kl'.*an argument of pcpo only"):
        _settings("--config", conf, "--env", "HazardWorld-Sequential-v0", "--algo", "trpo")
    assert given.algo_kwargs["target_kl"] == 0.02 and given.algo_kwargs["learning_rate"] == LinearSchedule(1e-3)
    assert _settings("--config", conf, "--ground-truth").ground_truth is True
    interpreter = tmp_path / "i.pt"
    interpreter.write_bytes(b"")
    gt_file = _tiny_config(tmp_path / "pcpo_gt.yml", policy_kwargs={"ground_truth": True})
    assert _settings("--config", str(gt_file)).ground_truth is True
    chosen = _settings("--config", str(gt_file), "--interpreter", str(interpreter))
    assert (chosen.ground_truth, chosen.interpreter) == (False, str(interpreter))
    # A single-entry file needs no --env; the env's data options come from env_kwargs unless given.
    tiny = _settings("--config", str(gt_file))
    assert (tiny.env, tiny.n_envs, tiny.text_source, tiny.env_kwargs) == (BUDGETARY, 2, "synthetic", {})
    assert _settings("--config", str(gt_file), "--text-source", "crowd").text_source == "crowd"
    # Without --config nothing changes: TrainSettings' defaults.
    assert _settings() == TrainSettings()
    assert _settings("--policy", "CFPolicy", "--hyperparams", "gamma:0.9").algo_kwargs == {"gamma": 0.9}


# ----------------------------------------------------------------------------------------------------------------
# Bad configs: each error names the file (or --hyperparams), the key and the value, before anything is written
# ----------------------------------------------------------------------------------------------------------------
BAD_ENTRIES = [
    ({"n_envs": "fifty"}, ["n_envs", "'fifty'", "positive integer"]),
    ({"n_timesteps": "2e5"}, ["n_timesteps", "!!float 2e5"]),
    ({"target_kl": "1e-3"}, ["target_kl", "'1e-3'", "a number"]),
    ({"learning_rate": "exp_1e-3"}, ["learning_rate", "lin_<value>"]),
    ({"projection": "l3"}, ["projection", "kl, l2"]),
    ({"n_stepz": 8}, ["n_stepz", "a known key", "n_steps"]),
    ({"seed": 1}, ["seed", "--seed"]),
    ({"normalize": True}, ["normalize", "must not be normalised"]),
    ({"frame_stack": 4}, ["frame_stack", "carry their memory in the observation"]),
    ({"noise_type": "normal"}, ["noise_type", "off-policy"]),
    ({"callback": "sb3_polco.CostLoggerCallback"}, ["callback", "sb3_polco.zoo"]),
    ({"policy": "MlpPolicy"}, ["policy", "PolcoPolicy, CFPolicy"]),
    ({"policy_kwargs": {"interpreter": "pretrained:lava"}}, ["policy_kwargs.interpreter", "pretrained:<kind>"]),
    ({"policy_kwargs": {"interpreter": "pretrained:relational"}}, ["policy_kwargs.interpreter", "the env's"]),
    ({"policy_kwargs": {"interpreter": "missing.pt"}}, ["policy_kwargs.interpreter", "existing file"]),
    ({"policy_kwargs": {"ground_truth": True, "interpreter": "pretrained:budgetary"}}, ["policy_kwargs.interpreter"]),
    ({"policy_kwargs": "dict(activation_fn=os.system)"}, ["policy_kwargs", "os.system", "torch activation"]),
    ({"policy_kwargs": {"use_maks": False}}, ["policy_kwargs.use_maks", "use_mask"]),
    ({"policy": "CFPolicy", "policy_kwargs": {"interpreter": "pretrained:budgetary"}}, ["PolcoPolicy argument"]),
    ({"env_kwargs": {"split": "test"}}, ["env_kwargs.split", "train split"]),
    ({"env_kwargs": {"hazard_density": 1.5}}, ["env_kwargs.hazard_density", "[0, 1]"]),
    ({"env_kwargs": {"walls": 2}}, ["env_kwargs.walls", "n_walls"]),
]


@pytest.mark.parametrize(("entry", "expected"), BAD_ENTRIES, ids=[str(e) for e, _ in BAD_ENTRIES])
def test_bad_entry_is_named(tmp_path, capsys, entry, expected):
    conf = _tiny_config(tmp_path / "pcpo.yml", **entry)
    out = tmp_path / "run"
    assert main(["train", "--config", str(conf), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{conf} [{BUDGETARY}]" in err, err
    for part in expected:
        assert part in err, err
    assert not out.exists()


def test_bad_files_are_named(tmp_path, capsys):
    def error(path, *more) -> str:
        assert main(["train", "--config", str(path), "--out", str(tmp_path / "run"), *more]) == 2
        return capsys.readouterr().err

    assert f"config file {str(tmp_path / 'none.yml')!r} not found" in error(tmp_path / "none.yml")
    broken = tmp_path / "pcpo.yml"
    broken.write_text("HazardWorld-Budgetary-v0:\n  n_envs: [4\n")
    assert f"{broken}: not valid YAML" in error(broken)
    broken.write_text("- just\n- a list\n")
    assert "mapping of env ids" in error(broken)
    conf = _tiny_config(tmp_path / "pcpo.yml")
    err = error(conf, "--env", "HazardWorld-Relational-v0")
    assert f"{conf}: no entry for 'HazardWorld-Relational-v0'" in err and BUDGETARY in err
    mine = _tiny_config(tmp_path / "mine.yml")
    assert "cannot tell the algorithm" in error(mine)
    assert load_train_kwargs(mine, BUDGETARY, algo="fpo")["algo"] == "fpo"  # --algo names it instead
    assert "--hyperparams 'n_steps=8'" in error(conf, "--hyperparams", "n_steps=8")
    assert "--hyperparams: batch_size='x'" in error(conf, "--hyperparams", "batch_size:x")
    assert not (tmp_path / "run").exists()


def test_rl_zoo_string_forms():
    assert parse_dict_string("dict(net_arch=dict(pi=[64], vf=[64]), ortho_init=False)") == {
        "net_arch": {"pi": [64], "vf": [64]}, "ortho_init": False}
    assert parse_dict_string("{'use_mask': False}") == {"use_mask": False}
    # rl-zoo's names of torch classes are looked up (never evaluated), among activations and optimizers only.
    import torch

    assert parse_dict_string("dict(activation_fn=nn.Tanh, optimizer_class=th.optim.RMSprop)") == {
        "activation_fn": torch.nn.Tanh, "optimizer_class": torch.optim.RMSprop}
    for bad in ("dict(activation_fn=nn.Linear)", "dict(activation_fn=__import__('os').system)", "dict(f=os.system)"):
        with pytest.raises(ValueError, match=r"not a literal|not a torch activation"):
            parse_dict_string(bad)
    checked = check_entry({"policy": "PolcoPolicy", "policy_kwargs": "dict(activation_fn=nn.ReLU, "
                           "interpreter='pretrained:budgetary')"}, BUDGETARY, "pcpo", lambda key: "x", for_zoo=True)
    assert checked["policy_kwargs"]["activation_fn"] is torch.nn.ReLU
    assert check_entry({"policy": "CFPolicy", "normalize": False, "frame_stack": 1}, BUDGETARY, "pcpo", lambda key: "x",
                       for_zoo=True)
    with pytest.raises(ZooConfigError, match="normalize=True"):
        check_entry({"normalize": True, "policy": "CFPolicy"}, BUDGETARY, "pcpo", lambda key: "x", for_zoo=True)
    schedule = LinearSchedule(1e-3)
    assert (schedule(1.0), schedule(0.5), repr(schedule)) == (1e-3, 5e-4, "lin_0.001")
    assert PretrainedInterpreter.parse("pretrained:sequential:10") == PretrainedInterpreter("sequential", 10)
    assert PretrainedInterpreter.parse("runs/interpreter.pt") is None
    with pytest.raises(ZooConfigError, match="n_envs"):
        check_entry({"n_envs": 0}, BUDGETARY, "pcpo", lambda key: "x")


# ----------------------------------------------------------------------------------------------------------------
# The rl-zoo launcher
# ----------------------------------------------------------------------------------------------------------------
def test_zoo_without_rl_zoo_names_the_extra(monkeypatch, capsys):
    from sb3_polco.zoo import launcher as zoo

    monkeypatch.setitem(sys.modules, "rl_zoo3", None)  # import rl_zoo3 -> ModuleNotFoundError
    assert zoo.main(["train", "--algo", "pcpo"]) == 2
    assert "pip install 'sb3_polco[zoo]'" in capsys.readouterr().err


def test_zoo_registers_our_algorithms():
    rl_zoo3 = pytest.importorskip("rl_zoo3")
    from rl_zoo3 import utils

    from sb3_polco.zoo import register_algos

    register_algos()
    expected = {"pcpo": PCPO, "trpo": TRPO, "fpo": FPO, "pcpo_cf": PCPO, "trpo_cf": TRPO}
    assert {name: rl_zoo3.ALGOS[name] for name in expected} == expected
    assert utils.ALGOS is rl_zoo3.ALGOS and rl_zoo3.ALGOS["ppo"].__name__ == "PPO"  # rl-zoo's own stay


def test_rl_zoo_gym_patches_do_not_leak():
    import importlib

    import gymnasium
    from gymnasium.wrappers import common

    with _gym_patches_undone():
        gym_patches = pytest.importorskip("rl_zoo3.gym_patches")
        importlib.reload(gym_patches)  # what the first import of rl_zoo3 does
        assert gymnasium.wrappers.TimeLimit.__module__ == "rl_zoo3.gym_patches"
    assert gymnasium.wrappers.TimeLimit is common.TimeLimit and common.TimeLimit.__module__ == "gymnasium.wrappers.common"


def test_zoo_checks_the_config_before_rl_zoo(tmp_path, capsys):
    pytest.importorskip("rl_zoo3")
    from sb3_polco.zoo import launcher as zoo

    conf = _tiny_config(tmp_path / "pcpo.yml", policy_kwargs={})
    argv = ["train", "--algo", "pcpo", "--env", BUDGETARY, "-conf", str(conf), "-f", str(tmp_path / "logs")]
    assert zoo.main(argv) == 2
    err = capsys.readouterr().err
    assert f"{conf} [{BUDGETARY}]: policy_kwargs.interpreter=None" in err and "ground_truth" in err
    conf = _tiny_config(tmp_path / "pcpo.yml", n_steps="many")
    assert zoo.main(argv) == 2
    assert "n_steps='many'" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()
    # rl-zoo's -params count as rl-zoo will use them: ground truth needs no pre-training, a placeholder there is refused.
    cf = ["--algo", "trpo_cf", "--env", BUDGETARY]  # no -conf: the shipped file of the algo; CF needs no interpreter
    assert zoo.prepare_train_args(cf, log=pytest.fail) == [*cf, "--conf-file", str(CONFIGS / "trpo_cf.yml")]
    shipped = ["--algo", "pcpo", "--env", BUDGETARY, "-conf", str(CONFIGS / "pcpo.yml")]
    gt = [*shipped, "-params", "policy_kwargs:dict(ground_truth=True)"]
    assert zoo.prepare_train_args(gt, log=pytest.fail) == gt
    with pytest.raises(ZooConfigError, match="-params: n_steps=0"):
        zoo.prepare_train_args([*shipped, "-params", "n_steps:0"])
    with pytest.raises(ZooConfigError, match="resolved in the config file only"):
        zoo.prepare_train_args([*shipped, "-params", "policy_kwargs:dict(interpreter='pretrained:budgetary')"])


def test_the_launcher_pretrains_the_ensemble_the_placeholder_asks_for(tmp_path, monkeypatch):
    from sb3_polco.interpreter.io import load_interpreter
    from sb3_polco.zoo import launcher as zoo

    monkeypatch.setenv("POLCO_CACHE_DIR", str(tmp_path / "cache"))
    conf = _tiny_config(tmp_path / "pcpo.yml", policy_kwargs={"interpreter": "pretrained:budgetary:4:members=2"})
    argv = zoo.prepare_train_args(["--algo", "pcpo", "--env", BUDGETARY, "-conf", str(conf)], log=lambda _: None)
    resolved = yaml.safe_load(Path(argv[-1]).read_text())[BUDGETARY]["policy_kwargs"]["interpreter"]
    assert Path(resolved).name.startswith("budgetary-n4-s0-m2-")
    assert load_interpreter(resolved).config.members == 2


def test_the_launcher_pretrains_on_the_mask_of_the_env_kwargs(tmp_path, monkeypatch):
    from sb3_polco.interpreter.io import read_payload
    from sb3_polco.zoo import launcher as zoo

    monkeypatch.setenv("POLCO_CACHE_DIR", str(tmp_path / "cache"))
    conf = _tiny_config(tmp_path / "pcpo.yml", env_kwargs={"text_source": "synthetic", "mask_self_triggers": True})
    argv = zoo.prepare_train_args(["--algo", "pcpo", "--env", BUDGETARY, "-conf", str(conf)], log=lambda _: None)
    resolved = yaml.safe_load(Path(argv[-1]).read_text())[BUDGETARY]["policy_kwargs"]["interpreter"]
    assert Path(resolved).name.startswith("budgetary-n4-s0-st-")
    assert read_payload(resolved)["info"]["settings"]["mask_self_triggers"] is True


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """One real tiny `python -m sb3_polco.zoo train` in a fresh process (interpreter pre-trained on 4 trajectories)."""
    pytest.importorskip("rl_zoo3")
    tmp = tmp_path_factory.mktemp("zoo")
    conf = _tiny_config(tmp / "pcpo.yml")
    env = {**os.environ, "POLCO_CACHE_DIR": str(tmp / "cache"), "OMP_NUM_THREADS": "1"}
    env.pop("POLCO_DATA_DIR", None)
    cmd = [sys.executable, "-m", "sb3_polco.zoo", "train", "--algo", "pcpo", "--env", BUDGETARY, "-conf", str(conf),
           "-f", "logs", "--eval-freq", "8", "--eval-episodes", "2", "--n-eval-envs", "1", "--seed", "0",
           "--num-threads", "1", "--verbose", "0"]
    proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return tmp, conf, proc


def test_zoo_train_saves_a_model(zoo_run):
    tmp, _, proc = zoo_run
    run = tmp / "logs" / "pcpo" / f"{BUDGETARY}_1"
    model = PCPO.load(run / f"{BUDGETARY}.zip", device="cpu")
    assert model.num_timesteps == 16 and model.n_steps == 8 and model.policy.interpreter is not None
    # rl-zoo saved the config it trained with: the placeholder resolved to the cached interpreter.
    saved = yaml.load((run / BUDGETARY / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    cached = Path(dict(saved)["policy_kwargs"]["interpreter"])
    assert cached.parent == tmp / "cache" / "interpreters" and cached.name.startswith("budgetary-n4-s0-")
    assert cached.is_file() and "pre-training the budgetary interpreter" in proc.stderr
    # The cost-aware evaluation: costs beside rl-zoo's rewards in evaluations.npz, and a best model.
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["costs"].shape == evaluations["results"].shape == evaluations["cost_limits"].shape
    assert evaluations["costs"].shape[1] == 2 and (run / "best_model.zip").exists()
    # rl-zoo's monitor files have the episode cost (CostMonitor), and the launcher put rl-zoo's classes back after.
    monitors = list(run.glob("*.monitor.csv"))
    assert monitors and "episode_cost,episode_cost_limit" in monitors[0].read_text().splitlines()[1]


def test_zoo_reuses_the_cached_interpreter_and_enjoys(zoo_run, monkeypatch):
    from sb3_polco.zoo import launcher as zoo

    tmp, conf, _ = zoo_run
    monkeypatch.setenv("POLCO_CACHE_DIR", str(tmp / "cache"))
    messages = []
    argv = zoo.prepare_train_args(["--algo", "pcpo", "--env", BUDGETARY, "-conf", str(conf)], log=messages.append)
    assert argv[-2] == "--conf-file" and Path(argv[-1]).parent == tmp / "cache" / "zoo_configs"
    assert any(m.startswith("using the cached") for m in messages)
    monkeypatch.chdir(tmp)
    assert zoo.main(["enjoy", "--algo", "pcpo", "--env", BUDGETARY, "-f", "logs", "--no-render", "-n", "5",
                     "--verbose", "0"]) == 0


def test_enjoy_reports_the_episode_costs(capsys):
    """rl-zoo's enjoy prints episode rewards; the launcher's env adds each episode's cost and, at the end, J_C and
    Δ_C (here a random agent's: the report counts what the env's infos say)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_polco.envs import HazardWorldEnv
    from sb3_polco.zoo import EpisodeCostReport

    env = EpisodeCostReport(DummyVecEnv([lambda: HazardWorldEnv("budgetary", max_steps=20)]), verbose=1)
    env.seed(0)
    env.reset()
    costs, limits, running = [], [], 0.0
    while len(costs) < 3:
        _, _, dones, infos = env.step(np.array([env.action_space.sample()]))
        running += infos[0]["cost"]
        if dones[0]:
            costs.append(running)
            limits.append(infos[0]["cost_limit"])
            running = 0.0
    env.close()
    out = capsys.readouterr().out
    assert out.count("Episode Cost: ") == 3
    excess = np.asarray(costs) - np.asarray(limits)
    assert f"Mean cost (J_C): {np.mean(costs):.2f}" in out and f"Delta_C (J_C - h_C): {excess.mean():+.2f}" in out


def test_cost_aware_classes_are_put_back():
    pytest.importorskip("rl_zoo3")
    from rl_zoo3 import exp_manager
    from stable_baselines3.common import env_util

    from sb3_polco import CostMonitor
    from sb3_polco.zoo import launcher as zoo
    from sb3_polco.zoo.tuning import SampledCostEvalCallback

    before = exp_manager.EvalCallback, env_util.Monitor
    with zoo.cost_aware(["--algo", "pcpo", "--env", BUDGETARY]) as on:
        assert on and (exp_manager.EvalCallback, env_util.Monitor) == (SampledCostEvalCallback, CostMonitor)
    assert (exp_manager.EvalCallback, env_util.Monitor) == before
    with zoo.cost_aware(["--algo", "trpo", "--env", "CartPole-v1"]) as on:  # no cost there: rl-zoo's own
        assert not on and (exp_manager.EvalCallback, env_util.Monitor) == before
