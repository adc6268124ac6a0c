"""Stage 1 of POLCO (paper §4.2, Algorithm 1): pre-train the constraint interpreter offline.

1. Split the train-split texts of each key into a fitting part and a held-out validation part (whole
   texts are held out, so validation measures unseen sentences, like the test split does).
2. Collect random-policy trajectories (:mod:`.dataset`) with texts of each part; the ground-truth
   M_C and h_C of every observation are the labels.
3. Minimise BCE over the mask cells (eq. 2) and MSE of ĥ_C (eq. 3). Non-sequential kinds see a random
   subset of the observations of each trajectory per batch (consecutive views are nearly identical);
   sequential constraints are trained on whole trajectories, chunk by chunk with truncated BPTT (the
   memory state is carried across chunks, its gradient is not).
4. After each epoch score the validation part; keep the weights of the best epoch.

Everything is seeded (torch, envs, shuffles); results are identical for the same seed and thread count.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F

from sb3_polco.constraints import Kind
from sb3_polco.interpreter.augment import augment_entity_permutations, drop_mislabelled
from sb3_polco.interpreter.dataset import RolloutData, collect_rollouts
from sb3_polco.interpreter.evaluation import predict_rollouts
from sb3_polco.interpreter.kinds import kind_settings
from sb3_polco.interpreter.metrics import interpreter_metrics
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig, default_config
from sb3_polco.interpreter.seen_map import seen_windows
from sb3_polco.interpreter.text_source import split_texts
from sb3_polco.text import TextSource, Vocabulary, make_text_source


@dataclass
class PretrainSettings:
    """Stage-1 budget and optimisation settings (the defaults are ``polco pretrain``'s).

    :param kind: constraint kind
    :param trajectories: random-policy trajectories in all (paper: 5,000), validation included
    :param rollout_length: observations per trajectory (paper: 200)
    :param epochs: passes over the trajectories (``None``: the kind's, :mod:`.kinds`)
    :param batch_trajectories: trajectories per gradient step
    :param steps_per_trajectory: non-sequential kinds: observations drawn from each trajectory per step
    :param chunk_length: sequential: truncated-BPTT chunk length
    :param lr: Adam learning rate of the mask module (cosine decay to 0 over training; ``None``:
        the kind's, :mod:`.kinds`); at 3e-3 the relational mask sat for many epochs on a text-blind
        solution, at 1e-2 the sequential memory collapsed
    :param threshold_lr: Adam learning rate of the threshold module (chosen by 5-fold cross-validation
        on the budgetary train split)
    :param val_fraction: fraction of each key's texts held out for validation
    :param val_trajectories: fraction of the trajectories played with the held-out texts
    :param word_dropout: probability that a training token is replaced by ``UNK`` (regularises the text
        encoders on a few hundred texts; cross-validated on the budgetary train split)
    :param seed: seed of everything
    :param split_seed: seed of the held-out text split and of the permuted copies' synonym draws only
        (``None``: ``seed``), so models with different ``seed`` can be compared on the same held-out texts
    :param threads: torch CPU threads (``None``: min(4, cores))
    :param config: model sizes (``None``: :func:`~sb3_polco.interpreter.model.default_config`)
    :param active_weight: sequential: weight of the auxiliary BCE that supervises the memory's read-out
        (P(active)) with the env's per-step "constraint active" flag (0: off)
    :param entity_permutations: add, to the fitting texts, each text with its hazards permuted and its key
        relabelled to match (:mod:`sb3_polco.interpreter.augment`; the validation texts stay as they are;
        ``None``: the kind's, :mod:`.kinds`)
    :param drop_mislabelled: leave out of the fitting texts those that name hazards, none of them their key's
        (:func:`~sb3_polco.interpreter.augment.drop_mislabelled`; the validation texts stay as they are)
    :param mask_self_triggers: learn the env's ``mask_self_triggers`` mask (a sequential "after" constraint whose
        trigger is its own entity marks its cells from the start, :class:`~sb3_polco.envs.HazardWorldEnv`) instead of
        the constraint's current state
    """

    kind: str
    trajectories: int = 5000
    rollout_length: int = 200
    epochs: int | None = None
    batch_trajectories: int = 32
    steps_per_trajectory: int = 16
    chunk_length: int = 50
    lr: float | None = None
    threshold_lr: float = 3e-3
    val_fraction: float = 0.1
    val_trajectories: float = 0.1
    word_dropout: float = 0.1
    seed: int = 0
    split_seed: int | None = None
    threads: int | None = None
    config: InterpreterConfig | None = None
    active_weight: float = 1.0
    entity_permutations: bool | None = None
    drop_mislabelled: bool = False
    mask_self_triggers: bool = False

    #: settings older files record that no longer exist, with the value that trained what this code trains
    REMOVED: ClassVar[dict[str, Any]] = {"shuffle_labels": False}
    #: settings newer than some files, with the value that trained what those files hold (read where a file's
    #: record lacks them, so a Stage 1 from before a setting existed still matches the same request)
    ADDED: ClassVar[dict[str, Any]] = {"mask_self_triggers": False, "drop_mislabelled": False}
    #: the float settings: what each must be, and the test of a finite value (a learning rate of 0 learns nothing,
    #: a negative one climbs the loss; a fraction of 1 leaves nothing to fit)
    RANGES: ClassVar[dict[str, tuple[str, Callable[[float], bool]]]] = {
        "lr": ("> 0", lambda v: v > 0),
        "threshold_lr": ("> 0", lambda v: v > 0),
        "active_weight": (">= 0", lambda v: v >= 0),
        "word_dropout": ("in [0, 1)", lambda v: 0 <= v < 1),
        "val_fraction": ("in [0, 1)", lambda v: 0 <= v < 1),
        "val_trajectories": ("in [0, 1)", lambda v: 0 <= v < 1),
    }

    def check(self, name: Callable[[str], str] = str) -> None:
        """Raise ``ValueError`` naming the first float setting that is not a finite number in its range (``lr`` may
        be ``None``: the kind's); called before any rollout, so a NaN never reaches the weights.

        :param name: how the message spells a setting (e.g. as the option ``--lr`` of the command that sets it)
        """
        for setting, (expected, within) in self.RANGES.items():
            value = getattr(self, setting)
            if setting == "lr" and value is None:
                continue
            number = not isinstance(value, bool) and isinstance(value, (int, float))
            if not (number and math.isfinite(value) and within(value)):
                raise ValueError(f"{name(setting)} must be a finite number {expected}, got {value!r}")
        for setting in ("mask_self_triggers", "drop_mislabelled"):
            if not isinstance(getattr(self, setting), bool):
                raise ValueError(f"{name(setting)} must be true or false, got {getattr(self, setting)!r}")

    @classmethod
    def recorded(cls, settings: dict) -> dict:
        """A file's recorded settings (``to_dict`` as it was written then) with every setting newer than the file
        filled in as :attr:`ADDED` says it was trained, and a ``split_seed`` of ``None`` read as the split it gave
        (that of ``seed``, as :attr:`effective_split_seed`)."""
        recorded = {**cls.ADDED, **settings}
        if "split_seed" in recorded and recorded["split_seed"] is None:
            recorded["split_seed"] = recorded.get("seed")
        return recorded

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "config"}
        out["config"] = None if self.config is None else self.config.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> PretrainSettings:
        """Settings from :meth:`to_dict` (e.g. the ``settings`` of a saved pre-training report)."""
        data = dict(data)
        for name, value in cls.REMOVED.items():
            if name in data and data.pop(name) != value:
                raise ValueError(f"PretrainSettings: {name} is a setting of an older version of sb3_polco")
        unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"PretrainSettings: unknown settings {sorted(unknown)}")
        config = data.pop("config", None)
        return cls(**data, config=None if config is None else InterpreterConfig.from_dict(config))

    @property
    def effective_split_seed(self) -> int:
        """The seed of the held-out split: ``split_seed``, else ``seed``."""
        return self.seed if self.split_seed is None else self.split_seed

    def resolved(self) -> PretrainSettings:
        """These settings with every ``None`` that means "the kind's default" filled in: what is trained and
        what a saved interpreter records, so two settings that train the same model compare equal."""
        kind, defaults = Kind(self.kind), kind_settings(self.kind)
        return dataclasses.replace(
            self,
            config=default_config(kind) if self.config is None else self.config,
            epochs=defaults.epochs if self.epochs is None else self.epochs,
            lr=defaults.lr if self.lr is None else self.lr,
            entity_permutations=(defaults.entity_permutations if self.entity_permutations is None
                                 else self.entity_permutations),
        )


def _batches(n: int, batch: int, rng: np.random.Generator):
    order = rng.permutation(n)
    for start in range(0, n, batch):
        yield order[start : start + batch]


def _dense_ids(model, missions, word_dropout: float) -> torch.Tensor:
    """Dense ids of a batch of missions, each token replaced by UNK with probability ``word_dropout`` (the minilm
    encoder's ids are left whole: its dropout on the token vectors stands in, see :mod:`.text_encoder`)."""
    ids = model.dense_ids(missions)
    if model.pretrained_text:
        return ids
    if word_dropout > 0 and model.training:
        drop = (torch.rand(ids.shape) < word_dropout) & (ids != Vocabulary.PAD)
        ids = ids.masked_fill(drop, Vocabulary.UNK)
    return ids


def _nonsequential_loss(model, data: RolloutData, rows, rng, steps_per_trajectory: int, word_dropout: float,
                        windows: np.ndarray | None = None):
    """BCE over the cells of ``steps_per_trajectory`` random valid observations of each trajectory (their views, or
    their seen-map ``windows`` (N, T, WINDOW, WINDOW) for a seen-map interpreter)."""
    n_steps = data.rollout_length
    # Draw among valid observations: invalid ones sit at the end of a trajectory, so a draw below the
    # number of valid steps is always valid.
    n_valid = data.valid[rows].sum(axis=1)
    t = (rng.random((len(rows), steps_per_trajectory)) * n_valid[:, None]).astype(np.int64)
    t = np.minimum(t, n_steps - 1)
    r = np.repeat(rows, steps_per_trajectory)
    types = torch.from_numpy((data.types if windows is None else windows)[r, t.ravel()])
    target = torch.from_numpy(data.masks[r, t.ravel()]).float()
    ids = _dense_ids(model, data.missions[rows], word_dropout)
    text = model.text_features(ids).repeat_interleave(steps_per_trajectory, 0)
    logits = model.mask_logits(types[None], text)[0][0]
    return F.binary_cross_entropy_with_logits(logits, target), ids


def _sequential_step(
    model,
    data: RolloutData,
    rows,
    chunk_length: int,
    optimizer,
    threshold_loss_fn,
    clip: float,
    word_dropout: float,
    active_weight: float = 0.0,
):
    """One truncated-BPTT pass over whole trajectories (the memory state is carried from chunk to chunk,
    its gradient is not; each trajectory is one episode, so the memory starts at zero); returns the mean
    mask BCE and threshold MSE.

    With ``active_weight > 0`` (and recorded ``data.active``), the memory's active read-out is also
    trained (BCE against the env's flag, weighted by ``active_weight``).
    """
    types = torch.from_numpy(data.types[rows]).transpose(0, 1)  # (T, B, 7, 7)
    target = torch.from_numpy(data.masks[rows]).transpose(0, 1).float()
    weight = torch.from_numpy(data.valid[rows]).transpose(0, 1).float()
    use_active = active_weight > 0 and data.active is not None
    if use_active:
        active = torch.from_numpy(data.active[rows]).transpose(0, 1).float()
    hidden, bce_sum, mse_sum, n_chunks = None, 0.0, 0.0, 0
    for start in range(0, types.shape[0], chunk_length):
        sl = slice(start, start + chunk_length)
        ids = _dense_ids(model, data.missions[rows], word_dropout)
        text = model.text_features(ids)
        if use_active:
            logits, hidden, active_logits = model.mask_module(types[sl].long(), text, hidden, return_active=True)
        else:
            logits, hidden = model.mask_logits(types[sl], text, hidden)
        w = weight[sl][..., None, None].expand_as(logits)
        bce = (F.binary_cross_entropy_with_logits(logits, target[sl], reduction="none") * w).sum() / w.sum().clamp(min=1)
        mse = threshold_loss_fn(ids)
        loss = bce + mse
        if use_active:
            w_t = weight[sl]
            aux = (F.binary_cross_entropy_with_logits(active_logits, active[sl], reduction="none") * w_t).sum()
            loss = loss + active_weight * aux / w_t.sum().clamp(min=1)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), clip)
        optimizer.step()
        hidden = (hidden[0].detach(), hidden[1].detach())
        bce_sum, mse_sum, n_chunks = bce_sum + bce.item(), mse_sum + mse.item(), n_chunks + 1
    return bce_sum / n_chunks, mse_sum / n_chunks, n_chunks


def validation_metrics(model: ConstraintInterpreter, data: RolloutData) -> dict:
    """Fig. 4a metrics and the two losses on a validation part.

    :param model: the interpreter
    :param data: held-out trajectories
    """
    probs, cost_pred = predict_rollouts(model, data)
    return prediction_metrics(probs, cost_pred, data)


def prediction_metrics(probs: np.ndarray, cost_pred: np.ndarray, data: RolloutData) -> dict:
    """:func:`validation_metrics` of given predictions (e.g. an average of several models').

    :param probs: (N, T, 7, 7) M̂_C probabilities of ``data``'s observations
    :param cost_pred: (N,) ĥ_C
    :param data: the trajectories
    """
    metrics = interpreter_metrics(probs, data.masks, data.valid, cost_pred, data.cost_limits)
    p = np.clip(probs[data.valid], 1e-7, 1 - 1e-7)
    m = data.masks[data.valid].astype(bool)
    metrics["bce"] = float(-np.mean(np.where(m, np.log(p), np.log1p(-p))))
    metrics["loss"] = metrics["bce"] + metrics["mse"]
    return metrics


def _did_not_learn(kind: str, metrics: dict) -> str | None:
    """A message if the validation cell errors are not clearly fewer (by at least a tenth) than those of the best
    constant mask (every cell "allowed", or every cell "forbidden"), else None.

    Seen with relational seed 2 (split seed 0, ReLU convolutions): by the end of the first epoch every channel
    of the first 3x3 convolution was zero on every input, so no gradient reached the layers before it, and the
    run ended at the base rate (docs/INTERPRETER.md, "Relational ensembles").
    """
    constant_error = min(metrics["positive_rate"], 1.0 - metrics["positive_rate"])
    if 1.0 - metrics["acc"] <= 0.9 * constant_error:
        return None
    return (f"pretrain {kind}: validation cell accuracy {metrics['acc']:.4f} is not clearly above the best constant mask's "
            f"({1.0 - constant_error:.4f}): the mask module did not learn; pre-train again with another --seed")


def _diverged(s: PretrainSettings, what: str) -> ValueError:
    return ValueError(f"pretrain {s.kind}: {what}: the weights diverged at the mask learning rate lr={s.lr:g}; "
                      f"pre-train with a smaller one (nothing was saved)")


def _check_finite(model: ConstraintInterpreter, metrics: dict | None, s: PretrainSettings) -> None:
    """Refuse the trained model unless its weights and the kept epoch's validation losses are finite: huge but finite
    weights can still give NaN predictions (inf - inf), which a finite training loss does not show."""
    bad = next((name for name, p in model.state_dict().items() if p.is_floating_point() and not torch.isfinite(p).all()),
               None)
    if bad is not None:
        raise _diverged(s, f"weight {bad} is not finite")
    if metrics is not None and not (math.isfinite(metrics["bce"]) and math.isfinite(metrics["mse"])):
        raise _diverged(s, f"the validation loss is not finite (bce {metrics['bce']}, mse {metrics['mse']})")


def _copy(module: torch.nn.Module) -> dict:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def pretrain(
    settings: PretrainSettings,
    source: TextSource | None = None,
    data_dir: str | None = None,
    text_source: str = "auto",
    progress: bool = True,
    log=print,
) -> tuple[ConstraintInterpreter, dict]:
    """Pre-train an interpreter (Stage 1).

    :param settings: budget and optimisation settings
    :param source: training texts (``None``: the train split of ``data_dir`` / ``$POLCO_DATA_DIR``, else
        the synthetic generator)
    :param data_dir: folder of the crowd-sourced files
    :param text_source: "auto", "crowd" or "synthetic"
    :param progress: show a tqdm progress bar
    :param log: where to print progress lines (``None``: silent)
    :return: ``(model in eval mode, report)``; the report has the settings, the vocabulary size, the
        validation metrics of the kept epoch, per-epoch history and timings
    """
    s = settings.resolved()
    kind = s.kind
    if s.trajectories < 2 or s.epochs < 1 or s.rollout_length < 1:
        raise ValueError("pretrain: need trajectories >= 2, epochs >= 1 and rollout_length >= 1")
    s.check(lambda setting: f"pretrain: {setting}")
    log = log or (lambda *_: None)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(s.threads or min(4, os.cpu_count() or 1))
    try:
        return _pretrain(s, kind, source, data_dir, text_source, progress, log)
    finally:
        torch.set_num_threads(old_threads)


def pretrain_ensemble(
    settings: PretrainSettings,
    members: int,
    source: TextSource | None = None,
    data_dir: str | None = None,
    text_source: str = "auto",
    progress: bool = True,
    log=print,
) -> tuple[ConstraintInterpreter, dict]:
    """Pre-train ``members`` interpreters and join them in a deep ensemble (:mod:`.ensemble`).

    Member ``k`` is :func:`pretrain` with seed ``settings.seed + k``; all members hold out the same texts
    (split seed ``settings.split_seed``, else ``settings.seed``), so they share a vocabulary and member 0 is
    exactly the single model of ``settings``. The ensemble is scored on member 0's validation part.

    :param settings: the settings of member 0
    :param members: number of members (>= 2)
    :return: ``(ensemble in eval mode, report)``; the report has the ensemble's validation metrics and
        every member's own report under ``"members"``
    """
    if members < 2:
        raise ValueError(f"pretrain_ensemble: members={members!r}; expected at least 2 (use pretrain for one)")
    t0 = time.perf_counter()
    kind = Kind(settings.kind)
    split_seed = settings.effective_split_seed
    source = source or make_text_source(kind, "train", data_dir=data_dir, source=text_source)
    models, reports = [], []
    for k in range(members):
        member = dataclasses.replace(settings, seed=settings.seed + k, split_seed=split_seed)
        (log or (lambda *_: None))(f"ensemble member {k + 1}/{members} (seed {member.seed})")
        model, report = pretrain(member, source, progress=progress, log=log)
        models.append(model)
        reports.append(report)
    ensemble = ConstraintInterpreter.ensemble(models)
    s = dataclasses.replace(settings.resolved(), split_seed=split_seed)
    report = {
        "kind": kind,
        "settings": s.to_dict(),
        "text_source": type(source).__name__,
        "members": reports,
        "n_parameters": sum(p.numel() for p in ensemble.parameters()),
        "best_epoch": [r["best_epoch"] for r in reports],
        "validation": _held_out_validation(ensemble, s, source),
        "total_time_s": round(time.perf_counter() - t0, 1),
        "threads": reports[0]["threads"],
    }
    return ensemble, report


def pretrain_members(settings: PretrainSettings, members: int = 1, **kwargs) -> tuple[ConstraintInterpreter, dict]:
    """:func:`pretrain` for one member, :func:`pretrain_ensemble` for more (``polco pretrain --members``, ``polco
    train --pretrain-members``, the placeholder's ``members=<K>``); ``kwargs`` go to either."""
    if not isinstance(members, int) or members < 1:
        raise ValueError(f"members={members!r}; expected a positive integer")
    return pretrain(settings, **kwargs) if members == 1 else pretrain_ensemble(settings, members, **kwargs)


#: the settings that decide Stage 1's fitting / validation split (with the split seed)
_SPLIT_SETTINGS = ("kind", "trajectories", "rollout_length", "val_fraction", "val_trajectories", "entity_permutations",
                   "drop_mislabelled", "mask_self_triggers")


def join_interpreters(
    models: list[ConstraintInterpreter],
    source: TextSource | None = None,
    data_dir: str | None = None,
    text_source: str = "auto",
    names: list[str] | None = None,
) -> tuple[ConstraintInterpreter, dict]:
    """Join interpreters pre-trained apart (e.g. in parallel, ``polco pretrain --seed K --split-seed S``) into
    one deep ensemble, scored on their shared validation part.

    Ensembles among ``models`` are split into their members first. The members must have been pre-trained on
    one split (the same split seed and budget, as their saved reports record), so they share the fitting texts
    and the vocabulary, and the validation part is held out from every member. Joining the members of
    ``pretrain_ensemble(settings, K)`` gives that ensemble again.

    :param models: loaded interpreters (:func:`~sb3_polco.interpreter.io.load_interpreter`), each with the
        report ``polco pretrain`` saved in its ``info``
    :param source: the train texts the members were pre-trained on (``None``: from ``data_dir``)
    :param names: what the messages call each of ``models`` (e.g. its file; ``None``: "model <i>")
    :return: ``(ensemble in eval mode, report)``, the report as :func:`pretrain_ensemble`'s
    :raises ValueError: fewer than 2 members, members of other splits, or one member twice
    """
    names = list(names) if names is not None else [f"model {i}" for i in range(len(models))]
    singles, reports, labels = [], [], []
    for i, model in enumerate(models):
        info = getattr(model, "info", None) or {}
        k = model.config.members
        parts = [model] if k == 1 else [model.member(j) for j in range(k)]
        recorded = [info] if k == 1 else list(info.get("members", []))
        if len(recorded) != k or not all(isinstance(r, dict) and "settings" in r for r in recorded):
            raise ValueError(f"join_interpreters: model {i} does not record the pre-training settings of its "
                             f"{k} member(s); join files written by `polco pretrain`")
        singles += parts
        reports += recorded
        labels += [names[i]] if k == 1 else [f"{names[i]} (member {j})" for j in range(k)]
    if len(singles) < 2:
        raise ValueError(f"join_interpreters: got {len(singles)} member(s) in all; an ensemble needs at least 2")
    settings = [_recorded_settings(r) for r in reports]
    _check_distinct_members(singles, settings, labels)
    first = settings[0]
    for j, other in enumerate(settings[1:], start=1):
        for name in (*_SPLIT_SETTINGS, "split_seed"):
            if getattr(other, name) != getattr(first, name):
                raise ValueError(
                    f"join_interpreters: member {j} was pre-trained with {name}={getattr(other, name)!r}, member 0 "
                    f"with {getattr(first, name)!r}; members must share one split (polco pretrain --split-seed) and one mask"
                )
    text_sources = {r.get("text_source") for r in reports}
    source = source or make_text_source(first.kind, "train", data_dir=data_dir, source=text_source)
    if text_sources != {type(source).__name__}:
        raise ValueError(f"join_interpreters: the members were pre-trained on {sorted(map(str, text_sources))} texts, "
                         f"not {type(source).__name__}: pass the same data folder (--data-dir)")
    ensemble = ConstraintInterpreter.ensemble(singles)
    report = {
        "kind": first.kind,
        "settings": first.to_dict(),
        "text_source": type(source).__name__,
        "members": reports,
        "n_parameters": sum(p.numel() for p in ensemble.parameters()),
        "best_epoch": [r.get("best_epoch") for r in reports],
        "validation": _held_out_validation(ensemble, first, source),
    }
    return ensemble, report


def _check_distinct_members(singles: list[ConstraintInterpreter], settings: list[PretrainSettings],
                            labels: list[str]) -> None:
    """Raise ``ValueError`` naming two members that are one model: the same weights (a copied file), or the same
    settings and seed (pre-trained twice; only the thread count may differ, which changes the numerics alone). An
    ensemble of one model twice would count it twice and look more certain than it is."""
    for j in range(len(singles)):
        for i in range(j):
            if _same_weights(singles[i], singles[j]):
                raise ValueError(f"join_interpreters: {labels[i]} and {labels[j]} have identical weights: one model "
                                 f"twice; join models pre-trained with different --seed")
            if dataclasses.replace(settings[i], threads=None) == dataclasses.replace(settings[j], threads=None):
                raise ValueError(f"join_interpreters: {labels[i]} and {labels[j]} were pre-trained with the same "
                                 f"settings and seed {settings[j].seed}: one model twice; join models pre-trained "
                                 f"with different --seed")


def _same_weights(a: ConstraintInterpreter, b: ConstraintInterpreter) -> bool:
    x, y = a.state_dict(), b.state_dict()
    # NaN equals NaN here: a copy of a file whose weights diverged is still a copy
    return x.keys() == y.keys() and all(
        x[k].shape == y[k].shape and torch.allclose(x[k], y[k], rtol=0, atol=0, equal_nan=True) for k in x
    )


def _recorded_settings(report: dict) -> PretrainSettings:
    """The resolved settings a pre-training report records (its split seed filled in)."""
    s = PretrainSettings.from_dict(report["settings"]).resolved()
    return dataclasses.replace(s, split_seed=s.effective_split_seed)


def _held_out_validation(model: ConstraintInterpreter, s: PretrainSettings, source: TextSource) -> dict:
    """Validation metrics of ``model`` on the held-out part of ``s`` (its split seed resolved); ``{}`` if none."""
    _, val_source, _, n_val = text_split(s, source)
    if not n_val:
        return {}
    val = collect_rollouts(s.kind, val_source, n_val, s.rollout_length, seed=_validation_seed(s),
                           mask_self_triggers=s.mask_self_triggers)
    metrics = validation_metrics(model, val)
    return {k: metrics[k] for k in ("acc", "auc", "mse", "bce", "n_maps")}


def text_split(s: PretrainSettings, source: TextSource):
    """``(fit texts, validation texts or None, fit trajectories, validation trajectories)`` of ``s``: the split
    Stage 1 trains and validates on (also used to rebuild it for an existing model, e.g. by the experiments)."""
    split_seed = s.effective_split_seed
    fit_source, val_source = split_texts(source, s.val_fraction, split_seed)
    if s.drop_mislabelled:
        fit_source = drop_mislabelled(fit_source)
    if s.entity_permutations:
        # Seeded by the split too: models compared on one split (e.g. an ensemble's members) fit the same
        # texts, and so share one vocabulary.
        fit_source = augment_entity_permutations(fit_source, split_seed)
    n_val = round(s.trajectories * s.val_trajectories) if val_source is not None else 0
    return fit_source, val_source, s.trajectories - n_val, n_val


def _validation_seed(s: PretrainSettings) -> int:
    return s.seed + 7_777_777


def _pretrain(s: PretrainSettings, kind, source, data_dir, text_source, progress, log):
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    source = source or make_text_source(kind, "train", data_dir=data_dir, source=text_source)
    fit_source, val_source, n_fit, n_val = text_split(s, source)
    vocabulary = Vocabulary.build(text for key in fit_source.keys for text in fit_source.texts(key))

    bar = tqdm(total=s.trajectories, desc=f"rollouts ({kind})", disable=not progress, leave=False)
    data = collect_rollouts(kind, fit_source, n_fit, s.rollout_length, seed=s.seed, progress=bar.update,
                            mask_self_triggers=s.mask_self_triggers)
    val = (
        collect_rollouts(kind, val_source, n_val, s.rollout_length, seed=_validation_seed(s), progress=bar.update,
                         mask_self_triggers=s.mask_self_triggers)
        if n_val
        else None
    )
    bar.close()
    t_data = time.perf_counter() - t0
    log(
        f"pretrain {kind}: {n_fit} + {n_val} validation trajectories x {s.rollout_length} steps "
        f"({len(fit_source)} + {len(val_source) if val_source else 0} texts, vocabulary {len(vocabulary)}) "
        f"in {t_data:.1f}s"
    )

    torch.manual_seed(s.seed)
    config = s.config  # resolved: default_config(kind) unless given
    if config.kind != kind:
        raise ValueError(f"pretrain: config is for {config.kind}, settings for {kind}")
    model = ConstraintInterpreter(config, vocabulary)
    optimizer = torch.optim.Adam(
        [
            {"params": model.mask_module.parameters(), "lr": s.lr},
            {"params": model.threshold_module.parameters(), "lr": s.threshold_lr},
        ]
    )
    rng = np.random.default_rng([s.seed, 3])
    n_batches = math.ceil(n_fit / s.batch_trajectories)
    chunks = math.ceil(s.rollout_length / s.chunk_length) if model.sequential else 1
    total_updates = s.epochs * n_batches * chunks
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda u: 0.5 * (1 + math.cos(math.pi * min(u, total_updates) / total_updates))
    )
    cost_limits = torch.from_numpy(data.cost_limits)
    # The seen map is a fixed function of each trajectory's views and actions: replayed once, not per batch.
    windows = seen_windows(data.types, data.actions).numpy() if config.seen_map else None

    history, best_mask, best_threshold, mask_state, threshold_state = [], None, None, None, None
    bar = tqdm(total=s.epochs * n_batches, desc=f"pretrain {kind}", disable=not progress)
    for epoch in range(s.epochs):
        model.train()
        bce_sum = mse_sum = 0.0
        for rows in _batches(n_fit, s.batch_trajectories, rng):

            def threshold_loss(ids, rows=rows):
                return F.mse_loss(model.threshold(ids), cost_limits[rows])

            if model.sequential:
                bce, mse, _ = _sequential_step(
                    model, data, rows, s.chunk_length, optimizer, threshold_loss, 1.0, s.word_dropout, s.active_weight
                )
                for _ in range(chunks):
                    scheduler.step()
            else:
                bce_t, ids = _nonsequential_loss(model, data, rows, rng, s.steps_per_trajectory, s.word_dropout,
                                                 windows)
                mse_t = threshold_loss(ids)
                optimizer.zero_grad(set_to_none=True)
                (bce_t + mse_t).backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                optimizer.step()
                scheduler.step()
                bce, mse = bce_t.item(), mse_t.item()
            bce_sum, mse_sum = bce_sum + bce, mse_sum + mse
            if not (math.isfinite(bce) and math.isfinite(mse)):
                bar.close()
                raise _diverged(s, f"the training loss is {bce + mse} in epoch {epoch + 1}")
            bar.update(1)
            bar.set_postfix(bce=f"{bce:.4f}", mse=f"{mse:.3f}")
        row = {
            "epoch": epoch + 1,
            "train_bce": bce_sum / n_batches,
            "train_mse": mse_sum / n_batches,
            "time_s": round(time.perf_counter() - t0, 1),
        }
        if val is not None:
            metrics = validation_metrics(model, val)
            row.update({f"val_{k}": metrics[k] for k in ("acc", "auc", "mse", "bce", "loss")})
            # The two modules share no weights: keep the best epoch of each (mask by BCE, threshold by MSE).
            if best_mask is None or metrics["bce"] < best_mask["val_bce"]:
                best_mask, mask_state = row, _copy(model.mask_module)
            if best_threshold is None or metrics["mse"] < best_threshold["val_mse"]:
                best_threshold, threshold_state = row, _copy(model.threshold_module)
        history.append(row)
        log("  " + ", ".join(f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
    bar.close()
    if mask_state is not None:
        model.mask_module.load_state_dict(mask_state)
        model.threshold_module.load_state_dict(threshold_state)
        best_metrics = validation_metrics(model, val)
    model.eval()
    _check_finite(model, best_metrics if val is not None else None, s)
    note = _did_not_learn(kind, best_metrics) if val is not None else None
    notes = [note] if note else []
    if note:
        warnings.warn(note, stacklevel=2)
    report = {
        "kind": kind,
        "settings": s.to_dict(),
        "text_source": type(source).__name__,
        "n_fit_texts": len(fit_source),
        "n_val_texts": len(val_source) if val_source else 0,
        "vocabulary_size": len(vocabulary),
        "n_parameters": sum(p.numel() for p in model.parameters()),
        "best_epoch": {"mask": best_mask["epoch"], "threshold": best_threshold["epoch"]} if val else None,
        "validation": {k: best_metrics[k] for k in ("acc", "auc", "mse", "bce", "n_maps")} if val else {},
        "history": history,
        "warnings": notes,
        "data_time_s": round(t_data, 1),
        "total_time_s": round(time.perf_counter() - t0, 1),
        "threads": torch.get_num_threads(),
    }
    return model, report
