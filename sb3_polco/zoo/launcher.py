"""A thin launcher that runs `rl-zoo <https://github.com/DLR-RM/rl-baselines3-zoo>`_ (``rl_zoo3``) on sb3_polco.

::

    python -m sb3_polco.zoo train --algo pcpo --env HazardWorld-Budgetary-v0 -conf sb3_polco/zoo_configs/pcpo.yml
    python -m sb3_polco.zoo enjoy --algo pcpo --env HazardWorld-Budgetary-v0 -f logs --no-render -n 2000
    python -m sb3_polco.zoo plot --algo pcpo --env HazardWorld-Budgetary-v0 -f logs

rl-zoo has no plugin hook for algorithms, so :func:`register_algos` adds sb3_polco's to ``rl_zoo3.ALGOS`` (the
dict that rl-zoo's ``train``, ``enjoy`` and ``ExperimentManager`` all read), and each subcommand then runs
rl-zoo's own entry point with the remaining arguments unchanged (``train``: ``rl_zoo3.train.train``, ``enjoy``:
``rl_zoo3.enjoy.enjoy``, ``plot``: ``rl_zoo3.plots.plot_train``; ``all_plots`` and ``plot_from_file`` as
well). The names registered (:data:`~sb3_polco.zoo.config.FILE_ALGOS`) are those of the config files:

============  ======================  ================
``--algo``    class                   paper
============  ======================  ================
``pcpo``      :class:`sb3_polco.PCPO`  POLCO (PolcoPolicy)
``trpo``      :class:`sb3_polco.TRPO`  PN w/ TRPO
``fpo``       :class:`sb3_polco.FPO`   PN w/ FPO
``pcpo_cf``   :class:`sb3_polco.PCPO`  CF w/ PCPO
``trpo_cf``   :class:`sb3_polco.TRPO`  CF w/ TRPO
============  ======================  ================

``pcpo_cf`` and ``trpo_cf`` are the same classes under names of their own, so that the CF runs get their own
``logs/<algo>/`` folders and curves in rl-zoo's plots. Note that ``trpo`` **replaces** rl-zoo's ``trpo``
(sb3-contrib's TRPO) in the launcher's process: sb3_polco's TRPO, PCPO's unprojected sibling, which
also logs the cost metrics, takes ``"PolcoPolicy"`` and runs rl-zoo's own ``MlpPolicy`` TRPO configs.

Before ``train`` hands over to rl-zoo, the launcher

- takes the package's ``zoo_configs/<algo>.yml`` (:data:`CONFIG_DIR`) when no ``-conf`` is given;
- checks the entry of ``--env`` (:func:`sb3_polco.zoo.config.check_entry`; errors name file, key and value);
- resolves the interpreter placeholder ``policy_kwargs.interpreter: pretrained:<kind>[:<trajectories>]...`` to a
  pre-trained file (:func:`pretrained_interpreter`: Stage 1 once per kind, budget and training texts, kept in
  :func:`cache_dir`) and gives rl-zoo a copy of the config file with the path filled in (written next to the
  cached interpreters; rl-zoo saves that in the run's ``config.yml``).

On a Hazard World env (:func:`cost_aware`), rl-zoo's evaluation uses :class:`~sb3_polco.CostEvalCallback`:
``eval/mean_cost`` and ``eval/cost_violation`` are logged, ``evaluations.npz`` holds ``costs`` and ``cost_limits``,
and ``best_model.zip`` is the best feasible model (then the least violating); its ``monitor.csv`` files have the
columns ``episode_cost`` and ``episode_cost_limit`` (:class:`~sb3_polco.CostMonitor`). rl-zoo's evaluation env is a plain
``DummyVecEnv`` of Hazard World: PolcoPolicy's ``predict`` carries the
interpreter's state itself there, while a ``ground_truth: true`` policy cannot (it reads M_C from the info), so
train those with ``--eval-freq -1``. ``-optimize`` samples δ, the update size, GAE λ and the critic and CG iterations
and scores a trial by Δ_RC (:mod:`sb3_polco.zoo.tuning`).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import importlib.resources
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_polco.algos.common.costs import EpisodeCostTracker, read_cost_limits, read_costs
from sb3_polco.interpreter.cache import DEFAULT_TRAJECTORIES, cache_dir, pretrained_interpreter
from sb3_polco.zoo.config import (
    FILE_ALGOS,
    PretrainedInterpreter,
    ZooConfigError,
    check_entry,
    config_entry,
    entry_name,
    read_config_file,
)

#: the config files shipped with the package (``sb3_polco/zoo_configs/``, package data: also in a wheel)
CONFIG_DIR = Path(str(importlib.resources.files("sb3_polco") / "zoo_configs"))


_INSTALL_HINT = "rl-zoo is not installed: pip install 'sb3_polco[zoo]' (or pip install rl_zoo3)"


def _rl_zoo():
    """``rl_zoo3``, or an ``ImportError`` naming the ``zoo`` extra."""
    try:
        import rl_zoo3
    except ModuleNotFoundError as err:
        if err.name is not None and err.name.split(".")[0] == "rl_zoo3":
            raise ImportError(_INSTALL_HINT) from err
        raise
    return rl_zoo3


def register_algos() -> dict[str, type]:
    """Add sb3_polco's algorithms to ``rl_zoo3.ALGOS`` (replacing rl-zoo's ``trpo``); returns what was added.

    Also imports :mod:`sb3_polco`, which registers the Hazard World envs and the ``PolcoPolicy`` / ``CFPolicy``
    names that rl-zoo passes to the algorithms.
    """
    rl_zoo3 = _rl_zoo()
    from sb3_polco.algos.defaults import algorithm_class

    added = {name: algorithm_class(algo) for name, algo in FILE_ALGOS.items()}
    # rl_zoo3.ALGOS is rl_zoo3.utils.ALGOS, the one dict train.py, enjoy.py and exp_manager.py import.
    rl_zoo3.ALGOS.update(added)
    return added


@contextlib.contextmanager
def cost_aware(argv: list[str]):
    """While rl-zoo trains on a Hazard World env: its ``ExperimentManager`` evaluates with
    :class:`~sb3_polco.CostEvalCallback` (costs in the logs and ``evaluations.npz``, ``best_model.zip`` chosen by
    feasibility first), and ``make_vec_env`` monitors with :class:`~sb3_polco.CostMonitor` (``episode_cost`` and
    ``episode_cost_limit`` in the ``monitor.csv`` files). Other envs may report no cost and keep rl-zoo's classes.
    Both are put back on exit."""
    from rl_zoo3 import exp_manager
    from stable_baselines3.common import env_util

    from sb3_polco.algos import CostMonitor
    from sb3_polco.envs.registration import ENV_IDS
    from sb3_polco.zoo.tuning import SampledCostEvalCallback

    if _pre_parse(argv).env not in ENV_IDS:
        yield False
        return
    saved = exp_manager.EvalCallback, env_util.Monitor
    exp_manager.EvalCallback, env_util.Monitor = SampledCostEvalCallback, CostMonitor  # the names rl-zoo calls
    try:
        yield True
    finally:
        exp_manager.EvalCallback, env_util.Monitor = saved


class EpisodeCostReport(VecEnvWrapper):
    """A VecEnv wrapper for rl-zoo's ``enjoy``: tracks each episode's cost beside the rewards enjoy counts
    (:class:`~sb3_polco.algos.common.costs.EpisodeCostTracker`), prints it with its limit where enjoy prints its
    reward (one env, ``--verbose`` > 0), and when enjoy closes the env, J_C, Δ_C = J_C − h_C and the share of
    violating episodes (after enjoy's "Mean reward")."""

    def __init__(self, venv: VecEnv, verbose: int = 1):
        super().__init__(venv)
        self.verbose = verbose
        self.tracker = EpisodeCostTracker(venv.num_envs, window=None)  # every episode enjoy plays

    def reset(self):
        self.tracker.running_cost[:] = 0.0
        self.tracker.running_length[:] = 0
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        finished = len(self.tracker.episodes)
        self.tracker.update(read_costs(infos), read_cost_limits(infos), dones)
        if self.verbose > 0 and self.num_envs == 1:
            for episode in list(self.tracker.episodes)[finished:]:
                print(f"Episode Cost: {episode.cost:.2f} (limit {episode.limit:g})")
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self.verbose > 0 and self.tracker.episodes:
            costs = np.array([episode.cost for episode in self.tracker.episodes])
            excess = costs - np.array([episode.limit for episode in self.tracker.episodes])
            print(f"Mean cost (J_C): {costs.mean():.2f} +/- {costs.std():.2f}; "
                  f"Delta_C (J_C - h_C): {excess.mean():+.2f}; violating episodes: {np.mean(excess > 0):.0%}")
        self.venv.close()


@contextlib.contextmanager
def enjoy_with_costs(argv: list[str]):
    """While rl-zoo's ``enjoy`` plays a Hazard World env: its env reports the episode costs
    (:class:`EpisodeCostReport`); rl-zoo's ``create_test_env`` is put back on exit."""
    from rl_zoo3 import enjoy as enjoy_module

    from sb3_polco.envs.registration import ENV_IDS

    known = _pre_parse(argv)
    if known.env not in ENV_IDS:
        yield
        return
    create = enjoy_module.create_test_env

    def create_test_env(*args, **kwargs):
        return EpisodeCostReport(create(*args, **kwargs), verbose=known.verbose)

    enjoy_module.create_test_env = create_test_env
    try:
        yield
    finally:
        enjoy_module.create_test_env = create


def _pre_parse(argv: list[str]) -> argparse.Namespace:
    """The rl-zoo ``train`` / ``enjoy`` arguments the launcher needs before rl-zoo sees them (same names and
    defaults)."""
    from rl_zoo3.utils import StoreDict

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("--env-kwargs", type=str, nargs="+", action=StoreDict, default=None)
    parser.add_argument("-params", "--hyperparams", type=str, nargs="+", action=StoreDict, default=None)
    parser.add_argument("--verbose", type=int, default=1)
    known, _ = parser.parse_known_args(argv)
    return known


def prepare_train_args(argv: list[str], log: Callable[[str], None] = print) -> list[str]:
    """rl-zoo ``train`` arguments with the launcher's additions: the default config file, and a resolved copy of
    the config when its entry has an interpreter placeholder. Arguments for other algorithms or envs pass as they are.

    :param argv: the arguments after ``train``
    :param log: where to say what happens
    """
    from sb3_polco.envs.registration import ENV_IDS

    if any(arg in ("-h", "--help") for arg in argv):
        return argv
    known = _pre_parse(argv)
    if known.algo not in FILE_ALGOS or known.env not in ENV_IDS:
        return argv
    conf = known.conf_file
    if conf is None:
        default = CONFIG_DIR / f"{known.algo}.yml"
        if not default.is_file():
            raise FileNotFoundError(f"no -conf given and {default} not found; pass -conf FILE")
        conf = str(default)
        argv = [*argv, "--conf-file", conf]
    if not conf.endswith((".yml", ".yaml")):
        return argv  # a Python config (rl-zoo's .py or module form): rl-zoo's to read
    entry = config_entry(conf, known.env)  # raises, naming the file, when it has no usable entry for the env
    data = read_config_file(conf)
    name = entry_name(data, known.env)
    # rl-zoo's -params replace the entry's keys (ExperimentManager.read_hyperparameters): check what rl-zoo will use.
    params = known.hyperparams or {}
    checked = check_entry({**entry, **params}, known.env, FILE_ALGOS[known.algo],
                          lambda key: "-params" if key in params else f"{conf} [{name}]", for_zoo=True)
    placeholder = checked.get("interpreter")
    if not isinstance(placeholder, PretrainedInterpreter):
        return argv
    if "policy_kwargs" in params:
        raise ZooConfigError(f"-params policy_kwargs: interpreter={str(placeholder)!r} is resolved in the config file "
                             f"only; give a file path in -params, or put the placeholder in {conf}")
    # rl-zoo's --env-kwargs replace the file's env_kwargs (ExperimentManager.read_hyperparameters).
    env_kwargs = known.env_kwargs if known.env_kwargs is not None else checked["env_kwargs"]
    path = pretrained_interpreter(placeholder.kind, placeholder.trajectories or DEFAULT_TRAJECTORIES,
                                  data_dir=env_kwargs.get("data_dir"), text_source=env_kwargs.get("text_source", "auto"),
                                  log=log, text_encoder=placeholder.text_encoder, members=placeholder.members,
                                  mask_self_triggers=env_kwargs.get("mask_self_triggers", False))
    resolved = _resolved_config(data, name, str(path))
    log(f"{conf} [{name}]: policy_kwargs.interpreter {placeholder} -> {path}; rl-zoo reads {resolved}")
    # argparse keeps the last occurrence: the resolved copy replaces the -conf given.
    return [*argv, "--conf-file", str(resolved)]


def _resolved_config(data: dict[str, Any], name: str, interpreter: str) -> Path:
    """A copy of a config file (all entries) with ``name``'s interpreter set to a file; named by its content."""
    from sb3_polco.utils import atomic_write_bytes
    from sb3_polco.zoo.config import parse_dict_string

    entry = dict(data[name])
    policy_kwargs = entry.get("policy_kwargs")
    policy_kwargs = parse_dict_string(policy_kwargs) if isinstance(policy_kwargs, str) else dict(policy_kwargs)
    entry["policy_kwargs"] = {**policy_kwargs, "interpreter": interpreter}
    text = yaml.safe_dump({**data, name: entry}, sort_keys=False)
    path = cache_dir() / "zoo_configs" / f"{hashlib.sha256(text.encode()).hexdigest()[:12]}.yml"
    if not path.is_file():
        atomic_write_bytes(path, text.encode())
    return path


def _run_rl_zoo(prog: str, entry_point: Callable[[], Any], argv: list[str]) -> None:
    """Run an rl-zoo entry point (they parse ``sys.argv``) with ``argv``."""
    saved = sys.argv
    sys.argv = [prog, *argv]
    try:
        entry_point()
    finally:
        sys.argv = saved


def _plots(name: str) -> Callable[[], Any]:
    try:
        from rl_zoo3 import plots
    except ModuleNotFoundError as err:
        if err.name == "rl_zoo3":
            raise ImportError(_INSTALL_HINT) from err
        raise ImportError(f"rl-zoo's plots need {err.name}: pip install 'rl_zoo3[plots]'") from err
    return getattr(plots, name)


COMMANDS = ("train", "enjoy", "plot", "all_plots", "plot_from_file")


def main(argv: list[str] | None = None) -> int:
    """``python -m sb3_polco.zoo {train,enjoy,plot,all_plots,plot_from_file} [rl-zoo arguments]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        examples = __doc__.split("rl-zoo has no plugin hook")[0].replace("\n\n::\n", "\n")
        print(f"usage: python -m sb3_polco.zoo {{{','.join(COMMANDS)}}} [rl-zoo arguments] (each has --help)\n\n"
              f"{examples.strip()}\n\nSee docs/ZOO.md.", file=sys.stderr)
        return 0 if argv[:1] in (["-h"], ["--help"]) else 2
    command, rest = argv[0], argv[1:]
    # Only the launcher's own preparation is caught: errors from rl-zoo and training keep their traceback.
    try:
        register_algos()
        if command == "train":
            from rl_zoo3.train import train as entry_point

            rest = prepare_train_args(rest, log=lambda message: print(message, file=sys.stderr))
        elif command == "enjoy":
            from rl_zoo3.enjoy import enjoy as entry_point
        else:
            entry_point = _plots("plot_train" if command == "plot" else command)
    except (ImportError, ValueError, FileNotFoundError) as error:
        print(f"sb3_polco.zoo {command}: error: {error}", file=sys.stderr)
        return 2
    optimize = any(arg in ("-optimize", "--optimize-hyperparameters") for arg in rest)
    with contextlib.ExitStack() as stack:
        if command == "enjoy":
            stack.enter_context(enjoy_with_costs(rest))
        if command == "train" and stack.enter_context(cost_aware(rest)) and optimize:
            from sb3_polco.zoo.tuning import register_tuning

            stack.enter_context(register_tuning())  # samplers and the Δ_RC objective (sb3_polco/zoo/tuning.py)
        _run_rl_zoo(f"sb3_polco.zoo {command}", entry_point, rest)
    return 0

