"""rl-zoo style hyperparameter files (``sb3_polco/zoo_configs/*.yml``): read, check, and turn into ``polco train`` settings.

A file maps env ids to entries, as rl-zoo's ``hyperparams/<algo>.yml`` does::

    HazardWorld-Budgetary-v0:
      n_envs: 50
      n_timesteps: 1000000
      policy: PolcoPolicy
      policy_kwargs:
        interpreter: pretrained:budgetary
      n_steps: 200
      target_kl: 0.01

rl-zoo reads ``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs``, ``env_kwargs`` and ``callback`` itself and
passes every other key to the algorithm's constructor. :func:`load_train_kwargs` does the same for
:class:`~sb3_polco.cli.training.TrainSettings` (``n_timesteps`` -> ``timesteps``, the rest -> ``algo_kwargs``). Every
value is checked before anything runs: a bad one raises :class:`ZooConfigError` (a ``ValueError``) naming the
file, the entry, the key, the value and the expected form.

The interpreter of ``PolcoPolicy`` is ``policy_kwargs.interpreter``, one of

- ``pretrained:<kind>`` or ``pretrained:<kind>:<trajectories>`` (:class:`PretrainedInterpreter`): a Stage-1
  interpreter of the env's constraint kind pre-trained on random-policy rollouts (paper: 5,000 trajectories); a last
  ``:minilm`` gives it the pre-trained sentence encoder (the ``lm`` extra), and a last ``:members=<K>`` makes it a
  deep ensemble of K (each member pre-trained with its own seed).
  ``polco train`` pre-trains it in the run folder, as it does without ``--interpreter``; the rl-zoo launcher
  (:mod:`sb3_polco.zoo`) pre-trains it once into a cache and hands rl-zoo the file;
- a file from ``polco pretrain`` (a relative path is relative to the working directory);
- nothing, with ``ground_truth: true``: the env's true M_C and h_C (Table 2(d)).

Supported rl-zoo string forms: ``policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]))"`` (literal values only;
it is parsed, never evaluated) and ``learning_rate: lin_<value>`` (linear decay to 0). Anything that needs Python
objects (``activation_fn: nn.ReLU``, buffer classes, env wrappers) is rejected with a message saying so.
"""

from __future__ import annotations

import ast
import inspect
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

from sb3_polco.algos.defaults import ALGOS, out_of_range
from sb3_polco.cli.training import POLICIES
from sb3_polco.envs.registration import kind_of
from sb3_polco.interpreter.cache import PretrainedInterpreter

#: config file name (without ``.yml``) -> algorithm. The names are also the rl-zoo ``--algo`` names that
#: :mod:`sb3_polco.zoo` registers, so that each method's runs land in their own ``logs/<name>/`` folder.
FILE_ALGOS = {"pcpo": "pcpo", "trpo": "trpo", "fpo": "fpo", "pcpo_cf": "pcpo", "trpo_cf": "trpo"}

#: the env an entry is for when ``polco train --config`` gets no ``--env`` and the file has several
DEFAULT_ENV = "HazardWorld-Budgetary-v0"

#: the keys rl-zoo reads itself; every other key is an algorithm argument
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "policy_kwargs", "env_kwargs", "callback")

#: rl-zoo keys that only rl-zoo itself implements (``python -m sb3_polco.zoo train`` passes them on)
ZOO_ONLY_KEYS = ("normalize", "env_wrapper", "vec_env_wrapper", "frame_stack", "monitor_kwargs", "noise_type",
                 "noise_std", "replay_buffer_class", "replay_buffer_kwargs")

#: rl-zoo keys that cannot work with Hazard World observations, and why (refused before rl-zoo runs)
_REFUSED_FOR_HAZARD_WORLD = {
    "normalize": "Hazard World observations are an image of object ids and the text's token ids, which must not be "
                 "normalised, and a reward-only VecNormalize breaks rl-zoo's evaluation (its eval env is not wrapped "
                 "the same way); the rewards are already in [0, 1] per object",
    "frame_stack": "the policies carry their memory in the observation (PolcoVecEnv: Ĉ_tot, the own cell, the "
                   "sequential memory, the time left); stacking frames would stack those too",
}

#: rl-zoo keys of off-policy algorithms only
_OFF_POLICY_KEYS = ("noise_type", "noise_std", "replay_buffer_class", "replay_buffer_kwargs")


def _is_off(key: str, value: Any) -> bool:
    """Whether an rl-zoo ``normalize`` / ``frame_stack`` value asks for nothing (false, or a stack of 1 frame)."""
    if value is None or value is False:
        return True
    return key == "frame_stack" and not isinstance(value, bool) and value == 1


#: algorithm arguments a launcher sets itself (from its own command line), never a config file
_SET_BY_LAUNCHER = {"env": "the launcher", "seed": "--seed", "tensorboard_log": "the launcher (-tb for rl-zoo)",
                    "verbose": "--verbose", "device": "--device", "_init_setup_model": "the launcher"}

#: arguments that take Python classes, which a YAML value cannot be
_PYTHON_OBJECTS = ("rollout_buffer_class", "activation_fn", "optimizer_class", "features_extractor_class",
                   "features_extractor_kwargs")

#: ``policy_kwargs`` that may be a torch class written as in rl-zoo (``"dict(activation_fn=nn.ReLU)"``) -> its base
_CLASS_KWARGS = {"activation_fn": lambda: __import__("torch").nn.Module,
                 "optimizer_class": lambda: __import__("torch").optim.Optimizer}

#: ``policy_kwargs`` names of ``PolcoPolicy`` only
_POLCO_ONLY = ("interpreter", "ground_truth", "use_mask", "use_budget_mask",
               "use_threshold_embedding", "ensemble_reading")


def _is_positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


#: env arguments (gym.make / HazardWorldVecEnv) -> (expected form, test); ``split`` is handled by each launcher
_ENV_ARGS: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "data_dir": ("a folder path (str)", lambda v: isinstance(v, str)),
    "text_source": ("one of auto, crowd, synthetic", lambda v: v in ("auto", "crowd", "synthetic")),
    "keys": ("a list of constraint keys (str)", lambda v: isinstance(v, list) and all(isinstance(k, str) for k in v)),
    "hazard_density": ("a number in [0, 1]", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
                       and 0 <= v <= 1),
    "reward_decay": ("true or false", lambda v: isinstance(v, bool)),
    "max_steps": ("a positive integer", _is_positive_int),
    "n_walls": ("a positive integer", _is_positive_int),
    "gap_size": ("a positive integer", _is_positive_int),
    "mask_self_triggers": ("true or false", lambda v: isinstance(v, bool)),
}


class ZooConfigError(ValueError):
    """A config file (or ``--hyperparams`` value) that cannot be used; the message names file, key, value and form."""


class LinearSchedule:
    """rl-zoo's ``lin_<value>``: ``value · progress_remaining`` (from ``value`` at the start to 0 at the end).

    :param initial_value: the value at the start of training
    """

    def __init__(self, initial_value: float):
        self.initial_value = float(initial_value)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial_value

    def __repr__(self) -> str:
        # What run.json shows: the form it was written in.
        return f"lin_{self.initial_value!r}"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LinearSchedule) and other.initial_value == self.initial_value


# --------------------------------------------------------------------------------------------------------------------
# Reading a file
# --------------------------------------------------------------------------------------------------------------------
def read_config_file(path: str | Path) -> dict[str, Any]:
    """All entries of a config file.

    :param path: a ``.yml`` / ``.yaml`` file
    :raises FileNotFoundError: no such file
    :raises ZooConfigError: not YAML, or not a mapping of env ids to entries
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {str(path)!r} not found")
    if path.suffix not in (".yml", ".yaml"):
        raise ZooConfigError(f"{path}: expected a .yml or .yaml file of rl-zoo hyperparameters")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise ZooConfigError(f"{path}: not valid YAML: {err}") from err
    if not isinstance(data, dict) or not data:
        raise ZooConfigError(f"{path}: expected a mapping of env ids to hyperparameters (rl-zoo format), "
                             f"got {type(data).__name__}")
    return data


def entry_name(data: dict[str, Any], env_id: str) -> str:
    """The key of ``env_id``'s entry: the env id, else rl-zoo's fallback ``default``; ``KeyError`` if neither."""
    if env_id in data:
        return env_id
    if "default" in data:
        return "default"
    raise KeyError(env_id)


def config_entry(path: str | Path, env_id: str) -> dict[str, Any]:
    """A copy of the entry of ``env_id`` in a config file (rl-zoo's fallback ``default`` if it has none).

    :param path: the config file
    :param env_id: the env id
    :raises ZooConfigError: no entry for ``env_id``, or an entry that is not a mapping
    """
    data = read_config_file(path)
    try:
        name = entry_name(data, env_id)
    except KeyError:
        raise ZooConfigError(f"{path}: no entry for {env_id!r}; the file has entries for "
                             f"{', '.join(map(str, data))}") from None
    entry = data[name]
    if not isinstance(entry, dict):
        raise ZooConfigError(f"{path}: {name}: expected a mapping of hyperparameters, got {entry!r}")
    return dict(entry)


def default_env(path: str | Path) -> str:
    """The env of ``polco train --config FILE`` without ``--env``: the file's only entry, else :data:`DEFAULT_ENV`."""
    names = list(read_config_file(path))
    return str(names[0]) if len(names) == 1 and names[0] != "default" else DEFAULT_ENV


def algo_of_file(path: str | Path) -> str:
    """The algorithm a config file is for, from its name (``pcpo_cf.yml`` -> ``"pcpo"``; see :data:`FILE_ALGOS`)."""
    stem = Path(path).stem
    if stem in FILE_ALGOS:
        return FILE_ALGOS[stem]
    head = stem.split("_")[0]
    if head in ALGOS:
        return head
    raise ZooConfigError(f"{path}: cannot tell the algorithm from the file name {Path(path).name!r}; name it "
                         f"<algo>.yml or <algo>_<anything>.yml with <algo> one of {', '.join(ALGOS)}, or pass --algo")


def parse_dict_string(text: str) -> dict[str, Any]:
    """rl-zoo's ``"dict(net_arch=dict(pi=[64], vf=[64]), ortho_init=False)"``, with literal values only.

    rl-zoo evaluates such strings as Python; here they are parsed, so only ``dict(...)``, ``{...}``, lists, tuples
    and constants are allowed. ``ValueError`` otherwise.

    :param text: the string
    """
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as err:
        raise ValueError(f"not a Python expression ({err.msg})") from None
    value = _literal(node)
    if not isinstance(value, dict):
        raise ValueError("expected dict(...) or {...}")
    return value


def _literal(node: ast.AST) -> Any:
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(keyword.arg is None for keyword in node.keywords):
            raise ValueError("dict(...) must have keyword arguments only")
        return {keyword.arg: _literal(keyword.value) for keyword in node.keywords}
    if isinstance(node, ast.Dict):
        if any(key is None for key in node.keys):
            raise ValueError("** is not supported")
        return {_literal(key): _literal(value) for key, value in zip(node.keys, node.values)}
    if isinstance(node, ast.List):
        return [_literal(element) for element in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_literal(element) for element in node.elts)
    if isinstance(node, ast.Attribute):
        return _torch_class(ast.unparse(node))
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise ValueError(f"{ast.unparse(node)} is not a literal, nor a torch activation or optimizer class "
                         "(nn.ReLU, th.optim.Adam, ...)") from None


#: the prefixes rl-zoo's configs write torch's modules with (rl-zoo evaluates them with ``nn`` and ``th`` imported)
_TORCH_PREFIXES = {"nn": "torch.nn", "th.nn": "torch.nn", "torch.nn": "torch.nn", "th.optim": "torch.optim",
                   "torch.optim": "torch.optim"}


def _torch_class(name: str) -> type:
    """The class a dotted name such as ``nn.ReLU`` or ``th.optim.Adam`` stands for: looked up, never evaluated, and
    only among torch's activation and optimizer classes."""
    import importlib

    import torch

    prefix, _, attribute = name.rpartition(".")
    module = _TORCH_PREFIXES.get(prefix)
    value = getattr(importlib.import_module(module), attribute, None) if module else None
    base = torch.nn.Module if module == "torch.nn" else torch.optim.Optimizer
    if not (isinstance(value, type) and issubclass(value, base)) or (
            base is torch.nn.Module and value.__module__ != "torch.nn.modules.activation"):
        raise ValueError(f"{name} is not a torch activation or optimizer class (nn.ReLU, th.optim.Adam, ...)")
    return value


# --------------------------------------------------------------------------------------------------------------------
# Checking an entry
# --------------------------------------------------------------------------------------------------------------------
class _Checker:
    """Raises :class:`ZooConfigError` with the place a key came from (the file's entry, or ``--hyperparams``)."""

    def __init__(self, where: Callable[[str], str]):
        self.where = where

    def fail(self, key: str, value: Any, expected: str) -> ZooConfigError:
        return ZooConfigError(f"{self.where(key.split('.')[0])}: {key}={value!r}; expected {expected}")

    def positive_int(self, key: str, value: Any, positive: bool = True) -> int:
        # YAML reads "2e5" as a string and "!!float 2e5" as 200000.0: accept integral floats.
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int) or (positive and value < 1):
            hint = ""
            if isinstance(value, str) and _is_float(value):
                hint = f" (write {int(float(value))} or !!float {value}; YAML reads {value} as a string)"
            raise self.fail(key, value, ("a positive integer" if positive else "an integer") + hint)
        return value

    def number(self, key: str, value: Any, or_null: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            hint = ""
            if isinstance(value, str) and _is_float(value):
                hint = f" (write {float(value)!r} or !!float {value}; YAML reads {value} as a string)"
            raise self.fail(key, value, ("a number or null" if or_null else "a number") + hint)
        return value


def _is_float(text: str) -> bool:
    """Whether ``text`` is a finite number written as a string (YAML's ``1e-3``)."""
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _form(param: inspect.Parameter) -> tuple[str, Any]:
    """(form, choices) of an algorithm argument, from its default and annotation."""
    default, annotation = param.default, param.annotation
    if get_origin(annotation) is Literal:
        return "choice", get_args(annotation)
    if isinstance(default, bool):
        return "bool", None
    if isinstance(default, int):
        return ("positive_int" if default >= 1 else "int"), None
    if isinstance(default, float):
        return "number", None
    if isinstance(default, str):
        return "str", None
    args = get_args(annotation)
    if float in args or int in args:
        return "number_or_null", None
    if str in args:
        return "str_or_null", None
    if dict in args or any(get_origin(arg) is dict for arg in args):
        return "mapping_or_null", None
    return "any", None


def _check_algo_value(check: _Checker, key: str, value: Any, param: inspect.Parameter) -> Any:
    form, choices = _form(param)
    if key == "learning_rate" and isinstance(value, str):
        head, _, tail = value.partition("_")
        if head != "lin" or not _is_float(tail) or float(tail) <= 0:
            raise check.fail(key, value, "a number or lin_<value> (linear decay, e.g. lin_1e-3)")
        return LinearSchedule(float(tail))
    if value is None and (form.endswith("_or_null") or param.default is None or type(None) in get_args(param.annotation)):
        return None  # the last: recovery_kl_factor, a number by its default, None by its annotation
    if form == "choice":
        if value not in choices:
            raise check.fail(key, value, f"one of {', '.join(map(str, choices))}")
    elif form == "bool":
        if not isinstance(value, bool):
            raise check.fail(key, value, "true or false")
    elif form == "positive_int":
        return check.positive_int(key, value)
    elif form == "int":
        return check.positive_int(key, value, positive=False)
    elif form in ("number", "number_or_null"):
        return check.number(key, value, or_null=form == "number_or_null")
    elif form in ("str", "str_or_null"):
        if not isinstance(value, str):
            raise check.fail(key, value, "a string")
    elif form == "mapping_or_null" and not isinstance(value, dict):
        raise check.fail(key, value, "a mapping")
    return value


def algo_parameters(algo: str) -> dict[str, inspect.Parameter]:
    """The constructor arguments of an algorithm that a config file may set (its hyperparameters)."""
    from sb3_polco.algos.defaults import algorithm_class

    params = inspect.signature(algorithm_class(algo).__init__).parameters
    return {name: p for name, p in params.items()
            if name not in ("self", "policy", "policy_kwargs") and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}


def policy_parameters(policy: str) -> set[str]:
    """The ``policy_kwargs`` names a policy takes (its own and SB3's ``ActorCriticPolicy``'s)."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    from sb3_polco.algos import policy_aliases

    cls = policy_aliases.get(policy, ActorCriticPolicy)
    names = set(inspect.signature(cls.__init__).parameters) | set(inspect.signature(ActorCriticPolicy.__init__).parameters)
    return names - {"self", "observation_space", "action_space", "lr_schedule", "kwargs"}


def _zoo_policies() -> tuple[str, ...]:
    """The policy names sb3_polco's algorithms take (rl-zoo passes the name on unchanged)."""
    from sb3_polco.algos import policy_aliases

    return (*POLICIES, *sorted(set(policy_aliases) - set(POLICIES)))


def _is_layer_sizes(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and all(_is_positive_int(size) for size in value)


def _is_net_arch(value: Any) -> bool:
    """Whether ``value`` is an SB3 ``net_arch``: layer sizes (positive integers) shared by actor and critic, or a
    mapping of ``pi`` and ``vf`` to their own."""
    if isinstance(value, dict):
        return bool(value) and set(value) <= {"pi", "vf"} and all(map(_is_layer_sizes, value.values()))
    return _is_layer_sizes(value)


def _check_policy_kwarg(check: _Checker, key: str, item: Any, policy: str) -> Any:
    """One ``policy_kwargs`` entry, checked against the policy's arguments."""
    name = f"policy_kwargs.{key}"
    if key == "net_arch" and not _is_net_arch(item):
        # Caught here, not as torch's "negative dimension" while the model is built.
        raise check.fail(name, item, "a list of layer sizes (positive integers), or a mapping of pi and vf to such "
                                     "lists, e.g. [64, 64] or {pi: [64], vf: [64]}")
    if key in _CLASS_KWARGS and isinstance(item, type) and issubclass(item, _CLASS_KWARGS[key]()):
        return item  # from a dict(...) string: nn.ReLU, th.optim.Adam (rl-zoo's forms)
    if key in _PYTHON_OBJECTS:
        raise check.fail(name, item, "nothing: it needs a Python class, which a config file cannot give (in a "
                                     "dict(...) string: activation_fn=nn.ReLU, optimizer_class=th.optim.Adam)")
    if key in _POLCO_ONLY and policy != "PolcoPolicy":
        raise check.fail(name, item, f"nothing: {key} is a PolcoPolicy argument and the policy is {policy}")
    known = policy_parameters(policy)
    if key not in known:
        raise check.fail(name, item, f"one of the {policy} arguments {', '.join(sorted(known - set(_PYTHON_OBJECTS)))}")
    return item


def _check_policy_kwargs(check: _Checker, value: Any, policy: str, kind: str, for_zoo: bool) -> tuple[dict, dict]:
    """(policy kwargs for the policy, TrainSettings fields: interpreter, ground_truth, pretrain_trajectories)."""
    if isinstance(value, str):
        try:
            value = parse_dict_string(value)
        except ValueError as err:
            raise check.fail("policy_kwargs", value, f"a mapping or a dict(...) string of literals: {err}") from None
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise check.fail("policy_kwargs", value, "a mapping or a dict(...) string")
    kwargs, fields = {key: _check_policy_kwarg(check, key, item, policy) for key, item in value.items()}, {}
    if policy != "PolcoPolicy":
        return kwargs, fields
    ground_truth = kwargs.pop("ground_truth", False)
    if not isinstance(ground_truth, bool):
        raise check.fail("policy_kwargs.ground_truth", ground_truth, "true or false")
    interpreter = kwargs.pop("interpreter", None)
    if ground_truth and interpreter is not None:
        raise check.fail("policy_kwargs.interpreter", interpreter, "nothing when ground_truth is true (the env's "
                                                                   "M_C and h_C are used)")
    if ground_truth:
        fields["ground_truth"] = True
    elif interpreter is not None:
        fields["interpreter"] = _check_interpreter(check, interpreter, kind)
    elif for_zoo:
        raise check.fail("policy_kwargs.interpreter", None, f"{PretrainedInterpreter.FORM}, a file path, or "
                                                            "ground_truth: true (PolcoPolicy needs one)")
    return kwargs, fields


def _check_interpreter(check: _Checker, interpreter: Any, kind: str) -> str | PretrainedInterpreter:
    key = "policy_kwargs.interpreter"
    if not isinstance(interpreter, str) or not interpreter:
        raise check.fail(key, interpreter, f"{PretrainedInterpreter.FORM}, or a file path")
    try:
        placeholder = PretrainedInterpreter.parse(interpreter)
    except ValueError as err:
        raise check.fail(key, interpreter, str(err).removeprefix("expected ")) from None
    if placeholder is None:
        if not Path(interpreter).is_file():
            raise check.fail(key, interpreter, f"an existing file (from `polco pretrain`; relative to {Path.cwd()}) "
                                               f"or {PretrainedInterpreter.FORM}")
        return interpreter
    if placeholder.kind != kind:
        raise check.fail(key, interpreter, f"pretrained:{kind}[:<trajectories>]: the interpreter's kind must be the env's")
    return placeholder


def _check_env_kwargs(check: _Checker, value: Any, for_zoo: bool) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise check.fail("env_kwargs", value, "a mapping of env arguments")
    for key, item in value.items():
        name = f"env_kwargs.{key}"
        if key == "split":
            if not for_zoo:
                raise check.fail(name, item, "nothing: polco train trains on the train split and evaluates on the "
                                             "test split")
            if item not in ("train", "test"):
                raise check.fail(name, item, "train or test")
        elif key not in _ENV_ARGS:
            raise check.fail(name, item, f"one of the env arguments {', '.join(_ENV_ARGS)}")
        elif not _ENV_ARGS[key][1](item):
            raise check.fail(name, item, _ENV_ARGS[key][0])
    return dict(value)


def _check_key(check: _Checker, key: str, value: Any, params: dict, out: dict, for_zoo: bool) -> None:
    """Check one top-level key (not ``policy`` / ``policy_kwargs``) into ``out``."""
    if key == "n_envs":
        out["n_envs"] = check.positive_int(key, value)
    elif key == "n_timesteps":
        out["timesteps"] = check.positive_int(key, value)
    elif key == "env_kwargs":
        out["env_kwargs"] = _check_env_kwargs(check, value, for_zoo)
    elif key in _OFF_POLICY_KEYS:
        raise check.fail(key, value, "nothing: an off-policy key, and PCPO, TRPO and FPO are on-policy")
    elif key in _REFUSED_FOR_HAZARD_WORLD and not _is_off(key, value):
        raise check.fail(key, value, f"false or nothing: {_REFUSED_FOR_HAZARD_WORLD[key]}")
    elif key == "callback" or key in ZOO_ONLY_KEYS:
        # sb3_polco's PCPO, TRPO and FPO log rollout/ep_cost_* themselves; no callback is needed for costs.
        if not for_zoo and value is not None:
            raise check.fail(key, value, "nothing: rl-zoo's own key; run this file with "
                                         "`python -m sb3_polco.zoo train` instead")
    elif key in _SET_BY_LAUNCHER:
        raise check.fail(key, value, f"nothing: it is set by {_SET_BY_LAUNCHER[key]}")
    elif key in _PYTHON_OBJECTS:
        raise check.fail(key, value, "nothing: it needs a Python class, which a config file cannot give")
    elif key in params:
        out["algo_kwargs"][key] = _check_algo_value(check, key, value, params[key])
    elif owners := [name for name in ALGOS if key in algo_parameters(name)]:
        raise check.fail(key, value, f"nothing: an argument of {' and '.join(owners)} only, not of the algorithm "
                                     "chosen (pick the config file of that algorithm)")
    else:
        allowed = [*ZOO_KEYS, *(name for name in params if name not in _SET_BY_LAUNCHER and name not in _PYTHON_OBJECTS)]
        raise check.fail(key, value, f"a known key: {', '.join(allowed)}")


def check_entry(
    entry: dict[str, Any], env_id: str, algo: str, where: Callable[[str], str], for_zoo: bool = False
) -> dict[str, Any]:
    """Check one entry and return the :class:`~sb3_polco.cli.training.TrainSettings` arguments it sets.

    The result has ``env``, ``algo``, ``algo_kwargs``, ``policy_kwargs`` and ``env_kwargs``, and those of
    ``policy``, ``n_envs``, ``timesteps``, ``interpreter`` (a path or a :class:`PretrainedInterpreter`),
    ``ground_truth``, ``data_dir`` and ``text_source`` that the entry sets.

    :param entry: the entry (env id -> this mapping in the file)
    :param env_id: the env it is for
    :param algo: "pcpo", "trpo" or "fpo"
    :param where: key -> the place to name in errors (file and entry, or ``--hyperparams``)
    :param for_zoo: check for rl-zoo instead of ``polco train``: rl-zoo's own keys (``normalize``, wrappers,
        ``callback``) and ``env_kwargs.split`` are allowed, and PolcoPolicy must name its interpreter
    """
    check = _Checker(where)
    kind = kind_of(env_id)
    if algo not in ALGOS:
        raise ZooConfigError(f"algo={algo!r}; expected one of {', '.join(ALGOS)}")
    params = algo_parameters(algo)
    out: dict[str, Any] = {"env": env_id, "algo": algo, "algo_kwargs": {}, "policy_kwargs": {}, "env_kwargs": {}}
    for key in entry:
        if not isinstance(key, str):
            raise ZooConfigError(f"{where(str(key))}: key {key!r} is not a string; expected hyperparameter names")
    if for_zoo and "policy" not in entry:
        raise check.fail("policy", None, "a policy name (rl-zoo needs one): PolcoPolicy or CFPolicy")
    policy = entry.get("policy", "PolcoPolicy")
    policies = _zoo_policies() if for_zoo else POLICIES
    if policy not in policies:
        raise check.fail("policy", policy, f"one of {', '.join(policies)}")
    if "policy" in entry:
        out["policy"] = policy
    for key, value in entry.items():
        if key not in ("policy", "policy_kwargs"):
            _check_key(check, key, value, params, out, for_zoo)
    # Ranges after types, and once every key is read: cost_limit's depends on the constraint.
    if bad := out_of_range(algo, kind, out["algo_kwargs"], defaults=not for_zoo):
        raise check.fail(*bad)
    kwargs, fields = _check_policy_kwargs(check, entry.get("policy_kwargs"), policy, kind, for_zoo)
    out["policy_kwargs"] = kwargs
    out.update(fields)
    for key in ("data_dir", "text_source"):
        if key in out["env_kwargs"] and not for_zoo:
            # TrainSettings keeps these two apart: they also choose the test texts of the final evaluation.
            out[key] = out["env_kwargs"].pop(key)
    return out


def load_train_kwargs(
    path: str | Path, env_id: str, algo: str | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The :class:`~sb3_polco.cli.training.TrainSettings` arguments of one entry of a config file.

    A ``pretrained:<kind>[:<n>][:minilm][:members=<K>]`` interpreter becomes ``interpreter=None`` (``polco train``
    pre-trains one in the run folder) and, with ``<n>``, ``pretrain_trajectories=n``; with ``minilm``,
    ``pretrain_text_encoder``; with ``members=<K>``, ``pretrain_members=K``.

    :param path: the config file
    :param env_id: the env whose entry to read
    :param algo: the algorithm (``None``: from the file name, see :func:`algo_of_file`)
    :param overrides: keys that replace the entry's (``polco train --hyperparams``, like rl-zoo's ``-params``)
    :raises FileNotFoundError: no such file
    :raises ZooConfigError: naming the file, the entry, the key, the value and the expected form
    """
    overrides = dict(overrides or {})
    kind_of(env_id)  # an unknown id raises here, naming the known ones
    entry = config_entry(path, env_id)
    entry.update(overrides)
    algo = algo or algo_of_file(path)

    def where(key: str) -> str:
        return "--hyperparams" if key in overrides else f"{path} [{env_id}]"

    return to_train_kwargs(check_entry(entry, env_id, algo, where))


def to_train_kwargs(checked: dict[str, Any]) -> dict[str, Any]:
    """:func:`check_entry`'s result as TrainSettings arguments (the placeholder becomes a pre-training budget)."""
    out = dict(checked)
    placeholder = out.get("interpreter")
    if isinstance(placeholder, PretrainedInterpreter):
        out["interpreter"] = None
        if placeholder.trajectories is not None:
            out["pretrain_trajectories"] = placeholder.trajectories
        if placeholder.text_encoder != "default":
            out["pretrain_text_encoder"] = placeholder.text_encoder
        if placeholder.members != 1:
            out["pretrain_members"] = placeholder.members
    return out


def parse_hyperparams(items: list[str]) -> dict[str, Any]:
    """``KEY:VALUE`` strings (``polco train --hyperparams``) as a dict; values are read as YAML (``0.01``, ``true``,
    ``lin_1e-3``, ``{pi: [64]}``), never evaluated as Python.

    :param items: the strings
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition(":")
        if not sep or not key.isidentifier():
            raise ZooConfigError(f"--hyperparams {item!r}: expected KEY:VALUE, e.g. n_steps:200 or target_kl:0.01")
        try:
            out[key] = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ZooConfigError(f"--hyperparams {item!r}: the value is not YAML: {err}") from None
    return out
