"""Metrics of the interpreter (paper Fig. 4a): cell accuracy and ROC AUC of M̂_C, MSE of ĥ_C."""

from __future__ import annotations

import numpy as np


def roc_auc(scores, labels) -> float:
    """Area under the ROC curve, rank-based (the Mann-Whitney U statistic), ties counted as one half.

    AUC = (sum of the ranks of the positives - n_pos (n_pos + 1) / 2) / (n_pos n_neg), with tied scores
    given their average rank. It is the probability that a random positive scores above a random
    negative (a tie counts 1/2).

    :param scores: (n,) predicted scores (any monotone score: probabilities or logits)
    :param labels: (n,) 0/1 or bool ground truth
    :return: the AUC; ``nan`` when only one class is present
    """
    scores = np.asarray(scores).ravel()
    labels = np.asarray(labels).ravel().astype(bool)
    if scores.shape != labels.shape:
        raise ValueError(f"roc_auc: {scores.shape[0]} scores but {labels.shape[0]} labels")
    n_pos = int(labels.sum())
    n_neg = labels.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="stable")
    sorted_scores = scores[order]
    # Average rank of each run of tied scores: ranks are 1-based positions in sorted order.
    starts = np.flatnonzero(np.r_[True, sorted_scores[1:] != sorted_scores[:-1]])
    ends = np.r_[starts[1:], scores.size]
    run_rank = (starts + 1 + ends) / 2.0  # mean of positions starts+1 .. ends
    pos_per_run = np.add.reduceat(labels[order].astype(np.int64), starts)
    rank_sum = float(np.dot(pos_per_run, run_rank))
    return (rank_sum - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)


def cell_accuracy(probs, labels, threshold: float = 0.5) -> float:
    """Fraction of cells where ``probs > threshold`` equals the label.

    :param probs: predicted probabilities
    :param labels: 0/1 ground truth of the same shape
    :param threshold: decision threshold
    """
    probs, labels = np.asarray(probs), np.asarray(labels).astype(bool)
    return float(np.mean((probs > threshold) == labels))


def mean_squared_error(pred, target) -> float:
    """Mean of ``(pred - target)^2``.

    :param pred: predictions
    :param target: targets of the same shape
    """
    pred, target = np.asarray(pred, dtype=np.float64), np.asarray(target, dtype=np.float64)
    return float(np.mean((pred - target) ** 2))


def interpreter_metrics(probs, masks, valid, cost_pred, cost_limits, keys=None, per_key: bool = False) -> dict:
    """Fig. 4a metrics over a set of trajectories.

    :param probs: (N, T, 7, 7) predicted M̂_C probabilities
    :param masks: (N, T, 7, 7) ground-truth M_C
    :param valid: (N, T) bool: which observations count
    :param cost_pred: (N,) ĥ_C per trajectory
    :param cost_limits: (N,) true h_C
    :param keys: (N,) constraint keys (for ``per_key``)
    :param per_key: also report the metrics of each key
    :return: ``{"acc", "auc", "mse", "n_maps", "n_cells"}`` (+ ``"per_key": {key: {...}}``)
    """
    valid = np.asarray(valid, dtype=bool)
    p, m = np.asarray(probs)[valid], np.asarray(masks)[valid]
    out = {
        "acc": cell_accuracy(p, m),
        "auc": roc_auc(p, m),
        "mse": mean_squared_error(cost_pred, cost_limits),
        "n_maps": len(valid),
        "n_cells": int(m.size),
        "positive_rate": float(np.mean(m)) if m.size else float("nan"),
    }
    if per_key:
        keys = np.asarray(keys)
        out["per_key"] = {
            str(key): interpreter_metrics(
                np.asarray(probs)[keys == key],
                np.asarray(masks)[keys == key],
                valid[keys == key],
                np.asarray(cost_pred)[keys == key],
                np.asarray(cost_limits)[keys == key],
            )
            for key in sorted(set(keys.tolist()))
        }
    return out
