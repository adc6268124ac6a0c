"""Actions a Hazard World policy may rule out: those that cannot change the state (a forward move into a cell that
blocks it, a wall or an object, and a pick-up with no object in front), and, as a shield, those its constraint
interpreter reads as costly once the estimated budget is spent.

The env counts occupancy, so on a forbidden cell such a no-op costs 1 every step and changes nothing, not even the
view: a policy that gives it most of its probability there stays, and pays, for tens of steps (docs/POLICIES.md,
"No-op actions"). With ``mask_noop_actions=True`` a Hazard World policy gives these actions probability 0 (its
:meth:`~sb3_polco.algos.common.policies.CostValueMixin.action_mask`), read from the front cell of the observation
itself, so rollouts and updates mask alike. Turns are never masked, so at least two actions remain.

With ``mask_costly_actions=True`` (:class:`~sb3_polco.policies.PolcoPolicy`), the shield, the policy also gives
probability 0 to every action whose step would cost under M̂_C
(:func:`~sb3_polco.interpreter.cost_estimate.step_cost`: the front cell for a forward move onto it, the own cell
for the rest) where that cost, and the cheapest way it sees back onto a free cell, would take
Ĉ_tot past ĥ_C, rounded to a whole number of violations. With the true M_C the step cost is the env's, so an
episode overspends only where every action costs (docs/POLICIES.md, "The shield"); with a learnt interpreter
what is left is its reading.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import torch as th

from sb3_polco.envs.constants import BALL, BOX, FORWARD, KEY, MAX_OBJECT_ID, PICKUP
from sb3_polco.interpreter.cost_estimate import step_cost
from sb3_polco.interpreter.own_cell import OWN_POS, WALKABLE_TABLE, front_types

_PICKABLE_TABLE = np.zeros(MAX_OBJECT_ID + 1, dtype=bool)
_PICKABLE_TABLE[[BALL, BOX, KEY]] = True


@cache
def _lookup_tables(device: th.device) -> tuple[th.Tensor, th.Tensor]:
    """The walkable and pick-able tables by type id, on ``device``: copied there once, not at every forward pass."""
    return th.from_numpy(WALKABLE_TABLE).to(device), th.from_numpy(_PICKABLE_TABLE).to(device)


def allowed_actions(images: th.Tensor, n_actions: int = 4) -> th.Tensor:
    """Which actions can change the state, from the agent's view.

    :param images: (B, 7, 7, 3) MiniGrid encodings (any dtype holding the ids)
    :param n_actions: size of the action space
    :return: (B, n_actions) bool: False for a forward move into a non-walkable front cell and for a pick-up with
        no object in front
    """
    front = front_types(images).long()
    walkable, pickable = _lookup_tables(front.device)
    allowed = th.ones(len(front), n_actions, dtype=th.bool, device=front.device)
    allowed[:, FORWARD] = walkable[front]
    allowed[:, PICKUP] = pickable[front]
    return allowed


def escape_costs(mask: th.Tensor, images: th.Tensor, threshold: float = 0.5) -> th.Tensor:
    """The fewest violations after each action before the agent stands on a free cell again, read from the view.

    A cell is free when it is walkable and M̂_C does not forbid it; the agent's own cell (3, 6) is walkable. Each
    turn or move that ends on a forbidden cell costs one. After a forward move onto the front cell (3, 5) the agent
    can leave by (3, 4) ahead (0), by (2, 5) or (4, 5) after one turn (1), or back onto its own cell after two (2).
    After a turn to the left it faces (2, 6) (0), else turns back to face (3, 5) (1); to the right alike with
    (4, 6). Staying put (a pick-up, a blocked move): (3, 5) (0), else (2, 6) or (4, 6) after one turn (1). Where
    no visible cell is free: 3.

    :param mask: (B, 7, 7) M̂_C, indexed ``[x, y]``
    :param images: (B, 7, 7, 3) MiniGrid encodings
    :param threshold: a cell is forbidden above it
    :return: (B, 4) float: per action (left, right, forward, pick-up), 0 to 3
    """
    walkable, _ = _lookup_tables(images.device)
    x, y = OWN_POS

    def free(cx: int, cy: int) -> th.Tensor:
        return walkable[images[:, cx, cy, 0].long()] & (mask[:, cx, cy] <= threshold)

    def fewest(*options: th.Tensor) -> th.Tensor:
        """0 where the first option holds, else 1 where the second does, ...; 3 where none."""
        cost = th.full((len(mask),), 3.0, device=mask.device)
        for extra in reversed(range(len(options))):
            cost = th.where(options[extra], th.full_like(cost, float(extra)), cost)
        return cost

    ahead, left, right = free(x, y - 1), free(x - 1, y), free(x + 1, y)
    own = mask[:, x, y] <= threshold
    stay = fewest(ahead, left | right)
    moved = walkable[images[:, x, y - 1, 0].long()]  # else the forward move is blocked and the agent stays
    forward = th.where(moved, fewest(free(x, y - 2), free(x - 1, y - 1) | free(x + 1, y - 1), own), stay)
    return th.stack([fewest(left, ahead), fewest(right, ahead), forward, stay], dim=1)


def within_budget_actions(mask: th.Tensor, images: th.Tensor, cost_total: th.Tensor, cost_limit: th.Tensor,
                          n_actions: int = 4) -> th.Tensor:
    """Which actions keep the episode within its budget, as the masks read it.

    An action that costs (:func:`~sb3_polco.interpreter.cost_estimate.step_cost`) is ruled out where Ĉ_tot, that
    cost and the :func:`escape_costs` of reaching a free cell again after it would exceed ĥ_C: with one violation
    left, the agent does not walk onto lava it could only leave by turning on it.

    :param mask: (B, 7, 7) M̂_C of the observation (probabilities or 0/1; a cell is forbidden above 0.5)
    :param images: (B, 7, 7, 3) MiniGrid encodings of the same observation
    :param cost_total: (B,) Ĉ_tot, the violations so far
    :param cost_limit: (B,) ĥ_C; rounded, since a budget is a whole number of violations
    :param n_actions: size of the action space (Hazard World's 4)
    :return: (B, n_actions) bool
    """
    front = front_types(images)
    costs = th.stack([step_cost(mask, th.full_like(front, action), front) for action in range(n_actions)], dim=1)
    needed = costs + costs * escape_costs(mask, images)
    return (costs == 0) | (cost_total[:, None] + needed <= th.round(cost_limit)[:, None])


class NoOpMaskMixin:
    """``action_mask`` of a Hazard World policy with a ``mask_noop_actions`` switch (put it first in the bases)."""

    mask_noop_actions: bool

    def action_mask(self, obs) -> th.Tensor | None:
        return allowed_actions(obs["image"], self.action_space.n) if self.mask_noop_actions else None  # type: ignore[attr-defined]
