"""Small input faults get a clear error (or are accepted) the same way everywhere: duplicate JSON keys, a byte-order
mark, bad seeds, stepping a finished episode, action types of the single env and the VecEnv, out-of-range
hyperparameters and options that do not go together (refused by `polco train` before it writes anything)."""

import json
import re

import gymnasium as gym
import numpy as np
import pytest

import sb3_polco  # noqa: F401 (registers the envs)
from sb3_polco.algos.defaults import out_of_range
from sb3_polco.cli.arguments import MAX_SEED, MAX_TRAIN_SEED
from sb3_polco.cli.main import _train_settings, build_parser, main
from sb3_polco.cli.training import TrainSettings, _check_buildable, train
from sb3_polco.constraints import all_keys
from sb3_polco.envs.vec_env import HazardWorldVecEnv
from sb3_polco.text.sources import TextDataError, load_constraint_file
from sb3_polco.zoo.config import check_entry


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


@pytest.mark.parametrize("seed", ["-1", str(2**31), "18446744073709551615", "99999999999999999999"])
@pytest.mark.parametrize("command", [  # tiny sizes: a seed that were accepted would run
    ["rollout", "--episodes", "2", "--text-source", "synthetic"],
    ["train", "--ground-truth", "--timesteps", "64", "--n-envs", "2", "--eval-episodes", "2", "--text-source",
     "synthetic", "--hyperparams", "n_steps:32", "batch_size:32"],
    ["evaluate", "--agent", "random", "--episodes", "2", "--n-envs", "2", "--text-source", "synthetic"],
    ["pretrain", "--kind", "budgetary", "--out", "x.pt", "--trajectories", "8", "--epochs", "1", "--text-source",
     "synthetic"]])
def test_a_seed_out_of_range_names_the_option_and_the_range(command, seed, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--seed", seed])
    assert exit_info.value.code == 2
    largest = MAX_TRAIN_SEED if command[0] == "train" else MAX_SEED
    assert f"argument --seed: expected a seed, an integer from 0 to {largest}, got {seed}" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written (train: no runs/ folder)


def test_the_largest_seeds_keep_every_derived_seed_valid(tmp_path, capsys):
    """Env i of a VecEnv plays seed + i (below numpy's 2**32); a run's evaluation 10,000 + seed, which `polco
    evaluate --seed` takes, to replay it."""
    from sb3_polco.evaluation import TEST_SEED_OFFSET

    assert (MAX_SEED, MAX_TRAIN_SEED + TEST_SEED_OFFSET) == (2**31 - 1, MAX_SEED)
    assert main(["evaluate", "--agent", "random", "--seed", str(MAX_SEED), "--episodes", "4", "--n-envs", "4",
                 "--text-source", "synthetic", "--json"]) == 0
    with pytest.raises(SystemExit):
        main(["train", "--seed", str(MAX_TRAIN_SEED + 1), "--out", str(tmp_path / "run")])
    assert f"expected a seed, an integer from 0 to {MAX_TRAIN_SEED}, got {MAX_TRAIN_SEED + 1}" in capsys.readouterr().err
    with pytest.raises(ValueError, match=f"seed={MAX_TRAIN_SEED + 1}; expected an integer from 0 to {MAX_TRAIN_SEED}"):
        TrainSettings(ground_truth=True, seed=MAX_TRAIN_SEED + 1).check()
    assert not (tmp_path / "run").exists()


#: `polco train` on the smallest budget: a run that is not refused trains 64 steps
TINY_TRAIN = ["train", "--ground-truth", "--timesteps", "64", "--n-envs", "2", "--eval-episodes", "2", "--text-source",
              "synthetic", "-q"]

#: hyperparameters outside their ranges, with the range each message names
OUT_OF_RANGE = [
    ("gamma", 2, "a number in (0, 1]"),
    ("cost_gamma", 0, "a number in (0, 1]"),
    ("gae_lambda", -3, "a number in [0, 1]"),
    ("target_kl", -1, "a number > 0"),
    ("learning_rate", -1, "a number > 0, or lin_<value> with a value > 0"),
    ("cost_limit", -1, "a number > -1, or null (constraint 'relative' divides by cost_limit + 1)"),
    ("line_search_shrinking_factor", 1.5, "a number in (0, 1)"),
    ("cost_limit_margin", -0.5, "a number >= 0"),
]


@pytest.mark.parametrize("key, value, expected", OUT_OF_RANGE)
def test_an_out_of_range_hyperparameter_is_refused_before_writing(key, value, expected, tmp_path, capsys):
    out = tmp_path / "run"
    code = main([*TINY_TRAIN, "--hyperparams", "n_steps:32", "batch_size:32", f"{key}:{value}", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err == f"polco train: error: --hyperparams: {key}={value!r}; expected {expected}\n"
    assert not out.exists()


@pytest.mark.parametrize("key, value, expected", [*OUT_OF_RANGE[:5], ("policy_kwargs", {"net_arch": [-1]},
                                                                    "a list of layer sizes (positive integers)")])
def test_an_out_of_range_hyperparameter_in_a_config_file_names_the_file(key, value, expected, tmp_path, capsys):
    import yaml

    config = tmp_path / "pcpo.yml"
    config.write_text(yaml.safe_dump({"HazardWorld-Budgetary-v0": {"n_steps": 32, "batch_size": 32, key: value}}))
    out = tmp_path / "run"
    assert main([*TINY_TRAIN, "--config", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    name, shown = (key, value) if key != "policy_kwargs" else ("policy_kwargs.net_arch", [-1])
    assert err.startswith(f"polco train: error: {config} [HazardWorld-Budgetary-v0]: {name}={shown!r}; expected "
                          f"{expected}") and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("item, message", [
    ("policy_kwargs:{net_arch:[-1]}", "policy_kwargs.net_arch=[-1]; expected a list of layer sizes"),
    ("policy_kwargs:{net_arch:{pi:[0], vf:[64]}}", "policy_kwargs.net_arch={'pi': [0], 'vf': [64]}; expected"),
    ("learning_rate:lin_-1", "learning_rate='lin_-1'; expected a number or lin_<value>"),
    ("n_critic_updates:0", "n_critic_updates=0; expected a positive integer"),
])
def test_a_bad_network_or_schedule_is_refused_before_writing(item, message, tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TINY_TRAIN, "--hyperparams", item, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--hyperparams: {message}" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_model_that_cannot_be_built_is_refused_before_writing(tmp_path, capsys):
    """What the checks of the settings let through fails while the model is built, before anything is written."""
    out = tmp_path / "run"
    assert main([*TINY_TRAIN, "--n-envs", "1", "--hyperparams", "n_steps:1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("polco train: error: the pcpo model cannot be built from these settings") and len(
        err.splitlines()) == 1
    assert "`n_steps * n_envs` must be greater than 1" in err
    assert not out.exists()


def test_a_negative_cost_limit_is_refused_only_where_the_constraint_divides_by_it():
    """Budgetary PCPO keeps the mean of (C − h) / (h + 1): h must be > −1. The mean of C − h (the paper's, PCPO's on
    the other kinds) and its excess take any number: a negative limit leaves no policy feasible, every update a
    recovery step, but nothing is undefined."""
    assert out_of_range("pcpo", "budgetary", {"cost_limit": -1})[0] == "cost_limit"
    assert out_of_range("pcpo", "budgetary", {"cost_limit": -0.5}) is None
    assert out_of_range("pcpo", "budgetary", {"cost_limit": -1, "constraint": "mean"}) is None
    assert out_of_range("pcpo", "relational", {"cost_limit": -1}) is None
    assert out_of_range("pcpo", "relational", {"cost_limit": -1, "constraint": "relative"})[0] == "cost_limit"
    assert out_of_range("fpo", "budgetary", {"cost_limit": -1}) is None
    assert out_of_range("pcpo", "budgetary", {"cost_limit": None, "recovery_kl_factor": None}) is None
    # A config file says the same; null is the paper's unbounded recovery step.
    entry = check_entry({"cost_limit": -2, "recovery_kl_factor": None}, "HazardWorld-Relational-v0", "pcpo", str)
    assert entry["algo_kwargs"] == {"cost_limit": -2, "recovery_kl_factor": None}
    with pytest.raises(ValueError, match=r"cost_limit=-2; expected a number > -1"):
        check_entry({"cost_limit": -2}, "HazardWorld-Budgetary-v0", "pcpo", str)
    with pytest.raises(ValueError, match=r"cost_limit=-2; expected a number > -1"):  # rl-zoo: PCPO's own default
        check_entry({"cost_limit": -2, "constraint": "relative", "policy": "CFPolicy"}, "HazardWorld-Relational-v0",
                    "pcpo", str, for_zoo=True)
    assert check_entry({"cost_limit": -2, "policy": "CFPolicy"}, "HazardWorld-Budgetary-v0", "pcpo", str,
                       for_zoo=True)["algo_kwargs"] == {"cost_limit": -2}


@pytest.mark.parametrize("algo_kwargs, message", [
    ({"gamma": 2}, "algo_kwargs gamma=2; expected a number in (0, 1]"),
    ({"gae_lambda": float("nan")}, "algo_kwargs gae_lambda=nan; expected a number in [0, 1]"),
    ({"n_steps": 0}, "algo_kwargs n_steps=0; expected a positive integer"),
    ({"learning_rate": lambda progress: -1e-3 * progress}, "algo_kwargs learning_rate=<function"),
])
def test_train_settings_check_the_ranges_too(algo_kwargs, message, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=re.escape(message)):
        train(TrainSettings(ground_truth=True, text_source="synthetic", n_envs=2, timesteps=64, eval_episodes=2,
                            algo_kwargs={"n_steps": 32, "batch_size": 32, **algo_kwargs}, out=str(out)), progress=False)
    assert not out.exists()


@pytest.fixture
def interpreter_file(tmp_path):
    """An (untrained) Budgetary interpreter file, as `polco pretrain` writes one."""
    from sb3_polco.interpreter.io import save_interpreter
    from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig
    from sb3_polco.text import SyntheticTextSource, Vocabulary

    source = SyntheticTextSource("budgetary")
    model = ConstraintInterpreter(InterpreterConfig("budgetary"), Vocabulary.build([t for _, t in source.pairs()]))
    return str(save_interpreter(model, tmp_path / "i.pt", info={"settings": {"kind": "budgetary"}}))


@pytest.mark.parametrize("options, message", [
    (["--policy", "CFPolicy", "--interpreter", "FILE"],
     "interpreter applies to PolcoPolicy only; CFPolicy (Constraint Fusion) encodes the constraint text itself"),
    (["--interpreter", "FILE", "--pretrain-members", "2"],
     "--pretrain-members applies only when the interpreter is pre-trained here, and the run uses the interpreter"),
    (["--interpreter", "FILE", "--pretrain-trajectories", "9"], "--pretrain-trajectories applies only when"),
    (["--interpreter", "FILE", "--pretrain-text-encoder", "minilm"], "--pretrain-text-encoder applies only when"),
    (["--ground-truth", "--pretrain-members", "2"], "and ground_truth uses the env's M_C and h_C"),
    (["--policy", "CFPolicy", "--pretrain-trajectories", "9"], "and CFPolicy has no interpreter"),
])
def test_options_an_interpreter_makes_meaningless_are_refused(options, message, interpreter_file, tmp_path, capsys):
    out = tmp_path / "run"
    options = [interpreter_file if option == "FILE" else option for option in options]
    assert main(["train", *TINY_TRAIN[2:], *options, "--hyperparams", "n_steps:32", "batch_size:32", "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("polco train: error: ") and message in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("options, message", [
    (["--pretrain-trajectories", "8", "--hyperparams", "policy_kwargs:{ensemble_reading: cautious}"],
     "policy_kwargs ensemble_reading='cautious'; expected one of mean, pessimistic"),
    (["--pretrain-trajectories", "8", "--hyperparams", "policy_kwargs:{ensemble_reading: pessimistic}"],
     "the interpreter pre-trained here is one model (--pretrain-members K)"),
    (["--ground-truth", "--hyperparams", "policy_kwargs:{ensemble_reading: pessimistic}"],
     "combines an interpreter's members, and ground_truth uses the env's M_C and h_C"),
    (["--interpreter", "FILE", "--hyperparams", "policy_kwargs:{ensemble_reading: pessimistic}"],
     "ensemble_reading='pessimistic' combines the members of an ensemble; this interpreter is one model"),
])
def test_an_ensemble_reading_without_an_ensemble_is_refused(options, message, interpreter_file, tmp_path, capsys):
    out = tmp_path / "run"
    options = [interpreter_file if option == "FILE" else option for option in options]
    assert main(["train", *TINY_TRAIN[2:], *options, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("polco train: error: ") and message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_pessimistic_reading_of_an_ensemble_pre_trained_here_is_built(tmp_path):
    """The stand-in model built before Stage 1 reads the env's M_C: the reading of the ensemble to come is not its."""
    settings = TrainSettings(env="HazardWorld-Budgetary-v0", text_source="synthetic", pretrain_members=2,
                             policy_kwargs={"ensemble_reading": "pessimistic"}, out=str(tmp_path / "run"))
    settings.check()
    _check_buildable(settings)


def test_interpreter_replaces_the_config_files_stage1_budget(interpreter_file, tmp_path):
    """--interpreter FILE replaces a config's pretrained:<kind>:<n>[:members=<K>], and its Stage-1 budget with it."""
    config = tmp_path / "pcpo.yml"
    config.write_text("HazardWorld-Budgetary-v0:\n  policy_kwargs:\n    interpreter: pretrained:budgetary:300:members=3\n")
    args = build_parser().parse_args(["train", "--config", str(config), "--interpreter", interpreter_file])
    settings = _train_settings(args)
    assert (settings.interpreter, settings.pretrain_trajectories, settings.pretrain_members) == (
        interpreter_file, 5000, 1)
    settings.check()
    pretraining = _train_settings(build_parser().parse_args(["train", "--config", str(config)]))
    assert (pretraining.pretrain_trajectories, pretraining.pretrain_members) == (300, 3)


def test_bench_lists_the_kinds_by_name(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "env", "--kind", "foo"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert "argument --kind: invalid choice: 'foo' (choose from 'budgetary', 'relational', 'sequential', 'lavawall')" \
        in err and "Kind." not in err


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
