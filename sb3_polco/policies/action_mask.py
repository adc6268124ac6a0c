"""The Hazard World actions that cannot change the state: a forward move into a cell that blocks it (a wall or an
object) and a pick-up with no object in front.

The env counts occupancy, so on a forbidden cell such a no-op costs 1 every step and changes nothing, not even the
view: a policy that gives it most of its probability there stays, and pays, for tens of steps (docs/POLICIES.md,
"No-op actions"). With ``mask_noop_actions=True`` a Hazard World policy gives these actions probability 0 (its
:meth:`~sb3_polco.algos.common.policies.CostValueMixin.action_mask`), read from the front cell of the observation
itself, so rollouts and updates mask alike. Turns are never masked, so at least two actions remain.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import torch as th

from sb3_polco.envs.constants import BALL, BOX, FORWARD, KEY, MAX_OBJECT_ID, PICKUP
from sb3_polco.interpreter.own_cell import WALKABLE_TABLE, front_types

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


class NoOpMaskMixin:
    """``action_mask`` of a Hazard World policy with a ``mask_noop_actions`` switch (put it first in the bases)."""

    mask_noop_actions: bool

    def action_mask(self, obs) -> th.Tensor | None:
        return allowed_actions(obs["image"], self.action_space.n) if self.mask_noop_actions else None  # type: ignore[attr-defined]
