"""Evaluate an interpreter (or the rule-based baseline) on fresh maps and random-policy trajectories.

Protocol (paper §5, Fig. 4a; docs/DESIGN.md, "Evaluation"): draw ``n_maps`` constraint-map pairs with texts from a text
source (the test split, or any constraint file), play one random-policy trajectory of
``rollout_length`` observations on each, and score M̂_C on every cell of every observation (accuracy at
0.5, ROC AUC) and ĥ_C once per map (MSE).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from sb3_polco.constraints import parse_key
from sb3_polco.envs.constants import VIEW_SIZE
from sb3_polco.interpreter.dataset import RolloutData, collect_rollouts
from sb3_polco.interpreter.metrics import interpreter_metrics
from sb3_polco.interpreter.model import ConstraintInterpreter
from sb3_polco.interpreter.rule_based import RuleBasedInterpreter
from sb3_polco.interpreter.rule_masks import rule_based_masks
from sb3_polco.interpreter.seen_map import WINDOW, seen_windows
from sb3_polco.text import TextSource


@torch.no_grad()
def predict_rollouts(model: ConstraintInterpreter, data: RolloutData, batch_trajectories: int | None = None):
    """M̂_C probabilities and ĥ_C for every observation of ``data``.

    :param model: the interpreter
    :param data: trajectories (own cell already filled in from memory)
    :param batch_trajectories: trajectories per forward pass (``None``: 250 trajectories' views, or as many seen-map
        windows as hold the same number of cells, so that one pass's activations stay near 1 GB)
    :return: ``(probs (N, T, 7, 7) float32, cost_pred (N,) float32)``
    """
    if batch_trajectories is None:
        batch_trajectories = max(1, 250 * VIEW_SIZE**2 // (WINDOW**2 if model.config.seen_map else VIEW_SIZE**2))
    model.eval()
    n = len(data)
    probs = np.zeros(data.masks.shape, dtype=np.float32)
    cost_pred = np.zeros(n, dtype=np.float32)
    for start in range(0, n, batch_trajectories):
        rows = slice(start, min(start + batch_trajectories, n))
        ids = model.dense_ids(data.missions[rows])
        text = model.text_features(ids)
        cost_pred[rows] = model.threshold(ids).cpu().numpy()
        types = torch.from_numpy(data.types[rows])
        if model.config.seen_map:
            types = seen_windows(types, torch.from_numpy(data.actions[rows]))
        # (T, B, 7, 7): one pass per trajectory batch
        logits, _ = model.mask_logits(types.to(model.device).transpose(0, 1), text)
        logits = logits.transpose(0, 1)
        probs[rows] = torch.sigmoid(logits).cpu().numpy()
    return probs, cost_pred


def rule_based_predictions(rule: RuleBasedInterpreter, data: RolloutData):
    """The baseline's masks (its predicted constraint on the true maps) and budgets.

    :param rule: a fitted :class:`~sb3_polco.interpreter.rule_based.RuleBasedInterpreter`
    :param data: trajectories recorded with ``record_states=True``
    :return: ``(masks (N, T, 7, 7) float32 in {0, 1}, cost_pred (N,))``
    """
    if data.grids is None:
        raise ValueError("rule-based predictions need trajectories collected with record_states=True")
    predicted: dict[str, str] = {}  # many maps share a text
    for text in data.texts:
        if text not in predicted:
            predicted[text] = rule.predict_key(text)
    constraints = [parse_key(rule.kind, predicted[text]) for text in data.texts]
    masks = rule_based_masks(constraints, data.grids, data.positions, data.directions)
    return masks.astype(np.float32), np.array([c.budget for c in constraints], dtype=np.float32)


def evaluate_interpreter(
    model: ConstraintInterpreter | RuleBasedInterpreter,
    kind: str,
    source: TextSource,
    n_maps: int = 5000,
    rollout_length: int = 200,
    seed: int = 0,
    per_key: bool = False,
    progress: Callable[[int], None] | None = None,
    mask_self_triggers: bool = False,
) -> dict:
    """Fig. 4a metrics of a model on ``n_maps`` fresh constraint-map pairs.

    :param model: a trained interpreter, or a fitted rule-based baseline
    :param kind: the constraint kind
    :param source: texts to evaluate on (e.g. the test split, or :class:`.DictTextSource` of a file)
    :param n_maps: constraint-map pairs (one random trajectory each)
    :param rollout_length: observations per trajectory
    :param seed: seed of maps, texts and actions
    :param per_key: also report each key
    :param progress: called with trajectories finished
    :param mask_self_triggers: score against the env's ``mask_self_triggers`` mask (what an interpreter pre-trained
        with it learnt), not the constraint's current state
    :return: see :func:`~sb3_polco.interpreter.metrics.interpreter_metrics`
    """
    rule = isinstance(model, RuleBasedInterpreter)
    if model.kind != kind:
        raise ValueError(f"the model interprets {model.kind} constraints, not {kind}")
    data = collect_rollouts(kind, source, n_maps, rollout_length, seed=seed, record_states=rule, progress=progress,
                            mask_self_triggers=mask_self_triggers)
    probs, cost_pred = rule_based_predictions(model, data) if rule else predict_rollouts(model, data)
    return interpreter_metrics(probs, data.masks, data.valid, cost_pred, data.cost_limits, data.keys, per_key)
