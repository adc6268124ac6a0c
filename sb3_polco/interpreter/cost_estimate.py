"""The running cost estimate Ĉ_tot and the cost budget mask M̂_B (paper appendix A.2; docs/DESIGN.md, "The running
cost estimate").

The environment's cost is *occupancy*: step t costs 1 when the cell the agent occupies after action t
is forbidden under the constraint state before step t's sequential switch. The mask of observation
t-1, M_C^(t-1), covers exactly that state, including the agent's own cell (3, 6). Hence, exactly,

    cost_t = M_C^(t-1)[(3, 5)]   if action t was forward and the front cell (3, 5) was walkable
             M_C^(t-1)[(3, 6)]   otherwise (turns, pickups, blocked moves: the agent stays put)

and Ĉ_tot is the running sum of these since the episode start. Given the ground-truth masks this is the
environment's episode cost to the unit (``tests/test_cost_estimate.py``); given the interpreter's M̂_C
(thresholded at 0.5) it is the agent's own estimate. The paper's heuristic ("if the agent moves forward
and the square in front contains a cost entity, increment") counts entries only and so misses the
repeated cost of turning in place on a forbidden cell; the rule above does not.

All functions are batched over envs and take numpy arrays or torch tensors.
"""

from __future__ import annotations

import numpy as np
import torch

from sb3_polco.interpreter.own_cell import FRONT_POS, OWN_POS, front_types, moved_forward


def step_cost(prev_mask, actions, prev_front, threshold: float | None = 0.5):
    """Estimated cost of one step from the previous observation's mask and the action taken.

    :param prev_mask: (n, 7, 7) M_C of the observation the action was taken from (probabilities or 0/1),
        indexed ``[x, y]``
    :param actions: (n,) actions
    :param prev_front: (n,) object type of that observation's front cell (3, 5)
    :param threshold: a cell counts as forbidden when its value is > ``threshold``; ``None`` returns the
        value itself (an expected cost when the mask holds probabilities)
    :return: (n,) float costs
    """
    moved = moved_forward(actions, prev_front)
    if isinstance(prev_mask, torch.Tensor):
        value = torch.where(
            moved.to(prev_mask.device), prev_mask[:, FRONT_POS[0], FRONT_POS[1]], prev_mask[:, OWN_POS[0], OWN_POS[1]]
        ).float()
        return value if threshold is None else (value > threshold).float()
    prev_mask = np.asarray(prev_mask)
    value = np.where(moved, prev_mask[:, FRONT_POS[0], FRONT_POS[1]], prev_mask[:, OWN_POS[0], OWN_POS[1]])
    value = value.astype(np.float64)
    return value if threshold is None else (value > threshold).astype(np.float64)


def update_cost_total(cost_total, prev_mask, actions, prev_front, episode_starts=None, threshold: float | None = 0.5):
    """Ĉ_tot after one step: add :func:`step_cost`, restart at 0 where a new episode begins.

    :param cost_total: (n,) Ĉ_tot before the step
    :param prev_mask: (n, 7, 7) mask of the previous observation
    :param actions: (n,) actions taken
    :param prev_front: (n,) front-cell types of the previous observation
    :param episode_starts: (n,) bool: the new observation is the first of a new episode (its Ĉ_tot is 0;
        the cost of the old episode's last step is not carried over); ``None`` for none
    :param threshold: see :func:`step_cost`
    :return: (n,) new Ĉ_tot
    """
    new = cost_total + step_cost(prev_mask, actions, prev_front, threshold)
    if episode_starts is None:
        return new
    if isinstance(new, torch.Tensor):
        starts = torch.as_tensor(episode_starts, device=new.device).bool()
        return torch.where(starts, torch.zeros_like(new), new)
    return np.where(np.asarray(episode_starts, dtype=bool), 0.0, new)


def budget_mask(mask, cost_total, cost_limit, threshold: float | None = 0.5):
    """The cost budget mask M̂_B = M̂_C * (Ĉ_tot - ĥ_C): the number of violations so far beyond the
    budget on every cell predicted forbidden, 0 elsewhere (paper §4.1).

    :param mask: (n, 7, 7) M̂_C (probabilities or 0/1)
    :param cost_total: (n,) Ĉ_tot
    :param cost_limit: (n,) ĥ_C
    :param threshold: binarise ``mask`` at this value first (``None``: use it as is, a soft mask)
    :return: (n, 7, 7) float
    """
    if isinstance(mask, torch.Tensor):
        m = mask.float() if threshold is None else (mask > threshold).float()
        return (
            m
            * (
                torch.as_tensor(cost_total, device=mask.device).float()
                - torch.as_tensor(cost_limit, device=mask.device).float()
            )[:, None, None]
        )
    m = np.asarray(mask, dtype=np.float64) if threshold is None else (np.asarray(mask) > threshold).astype(np.float64)
    return m * (np.asarray(cost_total, dtype=np.float64) - np.asarray(cost_limit, dtype=np.float64))[:, None, None]


class RunningCostEstimate:
    """Ĉ_tot for a batch of envs stepped through an SB3-style VecEnv (numpy).

    Usage::

        est = RunningCostEstimate(n_envs)
        est.reset(mask0, images0)                      # masks and views of the reset observation
        est.step(actions, mask1, images1, dones)       # after each env.step; est.cost_total is Ĉ_tot

    :param n_envs: number of envs
    :param threshold: see :func:`step_cost`
    """

    def __init__(self, n_envs: int, threshold: float | None = 0.5) -> None:
        self.threshold = threshold
        self.cost_total = np.zeros(n_envs, dtype=np.float64)
        self.last_cost = np.zeros(n_envs, dtype=np.float64)
        self._mask = np.zeros((n_envs, 7, 7), dtype=np.float64)
        self._front = np.zeros(n_envs, dtype=np.int64)

    def reset(self, masks, images) -> np.ndarray:
        """Start all episodes.

        :param masks: (n, 7, 7) masks of the first observations
        :param images: (n, 7, 7, 3) first views (only the front cell is read)
        """
        self.cost_total[:] = 0.0
        self.last_cost[:] = 0.0
        self._remember(masks, images)
        return self.cost_total

    def step(self, actions, masks, images, episode_starts=None) -> np.ndarray:
        """Count the step just taken and remember the new observation's mask.

        :param actions: (n,) actions taken
        :param masks: (n, 7, 7) masks of the new observations
        :param images: (n, 7, 7, 3) new views
        :param episode_starts: (n,) bool, e.g. the VecEnv's ``dones``
        :return: Ĉ_tot, (n,)
        """
        self.last_cost = step_cost(self._mask, actions, self._front, self.threshold)
        self.cost_total = update_cost_total(self.cost_total, self._mask, actions, self._front, episode_starts, self.threshold)
        self._remember(masks, images)
        return self.cost_total

    def _remember(self, masks, images) -> None:
        self._mask = np.asarray(masks, dtype=np.float64).copy()
        self._front = np.asarray(front_types(np.asarray(images)), dtype=np.int64).copy()
