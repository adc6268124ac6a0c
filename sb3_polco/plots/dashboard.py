"""A TensorBoard custom-scalars layout for POLCO runs (the CUSTOM SCALARS tab), see docs/DASHBOARD.md.

The layout groups the scalars PCPO, TRPO and FPO write into the charts one reads together: reward beside true and
estimated violations, PCPO's projection (b, ν, KL), the critics. TensorBoard reads a layout from any run under
its ``--logdir``, so :func:`write_dashboard_layout` writes it as a run of its own, ``<logdir>/dashboard/``.
"""

from __future__ import annotations

import os
from pathlib import Path


def _exact(*tags: str) -> list[str]:
    # Chart tags are regular expressions: anchor them so rollout/ep_cost_mean does not also match ep_est_cost_mean.
    return [f"^{tag}$" for tag in tags]


#: category -> chart title -> ["Multiline", tag regexes] (the layout format of ``SummaryWriter.add_custom_scalars``).
DASHBOARD_LAYOUT: dict[str, dict[str, list]] = {
    "1. Reward and violations": {
        "reward J_R (rollout/ep_rew_mean)": ["Multiline", _exact("rollout/ep_rew_mean")],
        "violation Δ_C, true and estimated": ["Multiline", _exact("rollout/ep_cost_violation",
                                                                  "rollout/ep_est_cost_violation")],
        "episode cost J_C, true and estimated": ["Multiline", _exact("rollout/ep_cost_mean", "rollout/ep_est_cost_mean")],
        "episode length": ["Multiline", _exact("rollout/ep_len_mean")],
    },
    "2. PCPO step": {
        "b = J_C - h (train/pcpo_b)": ["Multiline", _exact("train/pcpo_b")],
        "projection ν (train/pcpo_nu)": ["Multiline", _exact("train/pcpo_nu")],
        "KL: reached, bound, predicted": ["Multiline", _exact("train/kl", "train/pcpo_kl_bound", "train/pcpo_predicted_kl")],
        "line search: accepted, backtracks, guard": ["Multiline", _exact("train/step_accepted",
                                                                         "train/line_search_backtracks",
                                                                         "train/pcpo_guard")],
        "reward step size η": ["Multiline", _exact("train/pcpo_eta")],
        "cost gradient norm ‖a‖": ["Multiline", _exact("train/cost_gradient_norm")],
    },
    "3. Critics": {
        "value losses": ["Multiline", _exact("train/value_loss", "train/cost_value_loss")],
        "explained variance": ["Multiline", _exact("train/explained_variance", "train/cost_explained_variance")],
    },
    "4. Speed": {
        "env steps per second": ["Multiline", _exact("time/fps")],
    },
}


def write_dashboard_layout(logdir: str | os.PathLike, run_name: str = "dashboard") -> Path:
    """Write :data:`DASHBOARD_LAYOUT` as an event file in ``logdir/run_name/`` (its only content).

    :param logdir: the folder ``tensorboard --logdir`` is given
    :param run_name: the layout's run folder
    :return: the run folder
    """
    from torch.utils.tensorboard import SummaryWriter

    folder = Path(logdir) / run_name
    writer = SummaryWriter(log_dir=str(folder))
    try:
        writer.add_custom_scalars(DASHBOARD_LAYOUT)
    finally:
        writer.close()
    return folder
