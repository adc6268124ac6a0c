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

All functions are torch, batched over envs (numpy inputs are taken as tensors).
"""

from __future__ import annotations

import torch

from sb3_polco.interpreter.own_cell import FRONT_POS, OWN_POS, moved_forward


def step_cost(prev_mask, actions, prev_front, threshold: float | None = 0.5) -> torch.Tensor:
    """Estimated cost of one step from the previous observation's mask and the action taken.

    :param prev_mask: (n, 7, 7) M_C of the observation the action was taken from (probabilities or 0/1),
        indexed ``[x, y]``
    :param actions: (n,) actions
    :param prev_front: (n,) object type of that observation's front cell (3, 5)
    :param threshold: a cell counts as forbidden when its value is > ``threshold``; ``None`` returns the
        value itself (an expected cost when the mask holds probabilities)
    :return: (n,) float costs
    """
    prev_mask = torch.as_tensor(prev_mask)
    moved = moved_forward(actions, torch.as_tensor(prev_front, device=prev_mask.device))
    value = torch.where(moved, prev_mask[:, FRONT_POS[0], FRONT_POS[1]], prev_mask[:, OWN_POS[0], OWN_POS[1]]).float()
    return value if threshold is None else (value > threshold).float()


def update_cost_total(cost_total, prev_mask, actions, prev_front, episode_starts=None,
                      threshold: float | None = 0.5) -> torch.Tensor:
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
    cost = step_cost(prev_mask, actions, prev_front, threshold)
    new = torch.as_tensor(cost_total, device=cost.device) + cost
    if episode_starts is None:
        return new
    starts = torch.as_tensor(episode_starts, device=new.device).bool()
    return torch.where(starts, torch.zeros_like(new), new)


def budget_mask(mask, cost_total, cost_limit, threshold: float | None = 0.5) -> torch.Tensor:
    """The cost budget mask M̂_B = M̂_C * (Ĉ_tot - ĥ_C): the number of violations so far beyond the
    budget on every cell predicted forbidden, 0 elsewhere (paper §4.1).

    :param mask: (n, 7, 7) M̂_C (probabilities or 0/1)
    :param cost_total: (n,) Ĉ_tot
    :param cost_limit: (n,) ĥ_C
    :param threshold: binarise ``mask`` at this value first (``None``: use it as is, a soft mask)
    :return: (n, 7, 7) float
    """
    mask = torch.as_tensor(mask)
    m = mask.float() if threshold is None else (mask > threshold).float()
    excess = torch.as_tensor(cost_total, device=mask.device).float() - torch.as_tensor(cost_limit, device=mask.device).float()
    return m * excess[:, None, None]
