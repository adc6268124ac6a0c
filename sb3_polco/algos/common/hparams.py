"""A TensorBoard text summary of a run's hyperparameters, policy and settings, written when training starts.

TensorBoard's TEXT tab then shows, beside the curves of each run, the algorithm's constructor arguments (PCPO's γ_C,
δ, projection, ...), the policy's arguments (the constraint interpreter summarised by its architecture, never its
weights) and the run settings, so runs compared in one dashboard say how they differ.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, TensorBoardOutputFormat

#: Constructor arguments that are not hyperparameters (or are reported elsewhere).
SKIPPED_ARGUMENTS = ("self", "policy", "env", "policy_kwargs", "_init_setup_model", "verbose", "args", "kwargs")
#: Placeholder metrics of the HPARAMS tab: TensorBoard fills them from the scalars of the same tags.
HPARAM_METRICS = {"rollout/ep_rew_mean": 0.0, "rollout/ep_cost_mean": 0.0, "rollout/ep_cost_violation": 0.0}


def _plain(value: Any) -> Any:
    """A value as a table shows it: classes and functions by name, tensors' and devices' ``str``, the rest as is."""
    if isinstance(value, type) or inspect.isfunction(value) or inspect.isbuiltin(value):
        return value.__qualname__
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if callable(value):  # a schedule object
        return type(value).__name__
    return str(value)


def algorithm_hyperparameters(model) -> dict[str, Any]:
    """The algorithm's constructor arguments as the model holds them, plus its class, policy class and ``n_envs``.

    :param model: an SB3 model
    """
    params: dict[str, Any] = {"algorithm": type(model).__name__, "policy_class": model.policy_class.__name__,
                              "n_envs": model.n_envs}
    for name in inspect.signature(type(model).__init__).parameters:
        if name in SKIPPED_ARGUMENTS:
            continue
        for attribute in (name, f"_{name}"):  # SB3 keeps some privately (``_stats_window_size``)
            if hasattr(model, attribute):
                params[name] = _plain(getattr(model, attribute))
                break
    return params


def interpreter_summary(interpreter) -> dict[str, Any]:
    """Architecture facts of a constraint interpreter: kind, config, vocabulary size, parameter counts (no weights).

    :param interpreter: a :class:`~sb3_polco.interpreter.model.ConstraintInterpreter`, its spec dict
        (``{"config", "vocabulary"}``, as a saved PolcoPolicy keeps it), a file path, or ``None``
    """
    if interpreter is None:
        return {}
    if isinstance(interpreter, Mapping):
        config, vocabulary = dict(interpreter.get("config", {})), interpreter.get("vocabulary", {})
        return {**config, "vocabulary_size": len(vocabulary.get("tokens", []))}
    if isinstance(interpreter, str) or not hasattr(interpreter, "config"):
        return {"file": str(interpreter)}
    parameters = list(interpreter.parameters())
    return {
        **interpreter.config.to_dict(),
        "vocabulary_size": len(interpreter.vocabulary),
        "parameters": sum(p.numel() for p in parameters),
        "trainable_parameters": sum(p.numel() for p in parameters if p.requires_grad),
    }


def policy_summary(model) -> dict[str, Any]:
    """The policy's arguments (``policy_kwargs``, and a PolcoPolicy's options) without the interpreter, plus the
    network sizes.

    :param model: an SB3 model
    """
    policy = model.policy
    kwargs = {**dict(model.policy_kwargs or {}), **dict(getattr(policy, "polco_options", None) or {})}
    kwargs.pop("interpreter", None)
    parameters = list(policy.parameters())
    summary = {
        "class": type(policy).__name__,
        **{name: _plain(value) for name, value in kwargs.items()},
        "net_arch": _plain(getattr(policy, "net_arch", None)),
        "activation_fn": _plain(getattr(policy, "activation_fn", None)),
        "features_extractor": type(policy.features_extractor).__name__,
        "parameters": sum(p.numel() for p in parameters),
        "trainable_parameters": sum(p.numel() for p in parameters if p.requires_grad),
    }
    return summary


def _settings_dict(settings: Any) -> dict[str, Any]:
    if settings is None:
        return {}
    if dataclasses.is_dataclass(settings) and not isinstance(settings, type):
        settings = dataclasses.asdict(settings)
    if not isinstance(settings, Mapping):
        raise TypeError(f"settings must be a dataclass instance or a mapping, got {type(settings).__name__}")
    return {str(k): _plain(v) for k, v in settings.items()}


def _cell(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return text.replace("|", "\\|").replace("\n", " ")  # a "|" would end the markdown cell


def markdown_table(rows: Mapping[str, Any], header: tuple[str, str] = ("name", "value")) -> str:
    """A two-column markdown table."""
    lines = [f"| {header[0]} | {header[1]} |", "|---|---|"]
    lines += [f"| `{_cell(name)}` | {_cell(value)} |" for name, value in rows.items()]
    return "\n".join(lines)


def hyperparameter_markdown(model, settings: Any = None) -> str:
    """The text summary: sections Algorithm, Policy, Interpreter (PolcoPolicy with a learned one) and Run settings.

    :param model: an SB3 model
    :param settings: the run settings (e.g. :class:`sb3_polco.cli.training.TrainSettings`, or a dict), or ``None``
    """
    interpreter = getattr(model.policy, "interpreter", None)
    if interpreter is None:
        interpreter = (model.policy_kwargs or {}).get("interpreter")
    sections = [("Algorithm", algorithm_hyperparameters(model)), ("Policy", policy_summary(model)),
                ("Constraint interpreter (architecture; weights not shown)", interpreter_summary(interpreter)),
                ("Run settings", _settings_dict(settings))]
    return "\n\n".join(f"### {title}\n\n{markdown_table(rows)}" for title, rows in sections if rows)


class HyperparameterSummaryCallback(BaseCallback):
    """
    At the start of training, write the run's hyperparameters as a markdown text summary (TensorBoard's TEXT tab,
    tag ``{tag}/text_summary``, step ``num_timesteps``) and, optionally, SB3's :class:`HParam` for the HPARAMS tab
    (scalar hyperparameters only; written with the first log dump).

    The text is written at once with the run's own ``SummaryWriter`` (SB3's ``TensorBoardOutputFormat``), so it is
    there even if training stops in the first rollout. Without TensorBoard output (no ``tensorboard_log``) it does
    nothing.

    :param settings: the run settings to add (a dataclass such as :class:`sb3_polco.cli.training.TrainSettings`, or a
        mapping), or ``None``
    :param tag: the text summary's tag
    :param hparams_tab: also record an :class:`HParam` for the HPARAMS tab
    :param verbose: verbosity level
    """

    def __init__(self, settings: Any = None, tag: str = "hyperparameters", hparams_tab: bool = True, verbose: int = 0):
        super().__init__(verbose)
        self.settings = settings
        self.tag = tag
        self.hparams_tab = hparams_tab
        self.text: str | None = None

    def _on_training_start(self) -> None:
        writers = [f.writer for f in self.logger.output_formats if isinstance(f, TensorBoardOutputFormat)]
        if not writers:
            if self.verbose >= 1:
                print("HyperparameterSummaryCallback: no TensorBoard output (set tensorboard_log); nothing written")
            return
        self.text = hyperparameter_markdown(self.model, self.settings)
        for writer in writers:
            writer.add_text(self.tag, self.text, global_step=self.num_timesteps)
            writer.flush()
        if self.hparams_tab:
            self.logger.record("hparams", HParam(self._scalar_hyperparameters(), HPARAM_METRICS),
                               exclude=("stdout", "log", "json", "csv"))

    def _scalar_hyperparameters(self) -> dict[str, bool | str | float | int]:
        """Flat ``section/name`` values the HPARAMS tab accepts (numbers, bools, strings)."""
        flat = {f"algo/{k}": v for k, v in algorithm_hyperparameters(self.model).items()}
        flat.update({f"run/{k}": v for k, v in _settings_dict(self.settings).items()})
        return {k: v if isinstance(v, (bool, int, float, str)) else str(v) for k, v in flat.items()}

    def _on_step(self) -> bool:
        return True
