"""The agent's own cell, reconstructed from its own memory (not from the ground truth).

MiniGrid draws the agent's own cell as empty (view position (3, 6)), but the ground-truth constraint
mask M_C includes that cell's true forbidden status, and sequential constraints switch on what the
agent *stands on*. The agent can nevertheless know its cell: it saw it one step earlier as the front
cell (3, 5) of the previous view, and it knows whether its forward move succeeded (the front cell was
walkable). So the type of the own cell evolves as

    own_0 = EMPTY                                     (episodes start on an empty cell)
    own_t = front_{t-1}   if a_{t-1} = forward and front_{t-1} is walkable
            own_{t-1}     otherwise                    (turns, pickups and blocked moves stay put)

where ``front_{t-1}`` is the type at view (3, 5) of observation t-1. Hazards are never picked up or
changed, so the remembered type stays true while the agent stays on the cell.

Everything here is torch, vectorised over a batch of envs (numpy inputs are taken as tensors): the same code
for Stage 1's data, the interpreter's step API and the policy.
"""

from __future__ import annotations

import numpy as np
import torch

from sb3_polco.envs.constants import AGENT_VIEW_POS, EMPTY, ENCODING_TABLE, FORWARD, GRASS, LAVA, MAX_OBJECT_ID, WATER

#: view position (x, y) of the agent's own cell and of the cell in front of it
OWN_POS = AGENT_VIEW_POS
FRONT_POS = (AGENT_VIEW_POS[0], AGENT_VIEW_POS[1] - 1)

#: object id -> can the agent move onto it (the engine's rule: empty floor and the three hazards)
WALKABLE_TABLE = np.zeros(MAX_OBJECT_ID + 1, dtype=bool)
WALKABLE_TABLE[[EMPTY, LAVA, GRASS, WATER]] = True
_WALKABLE_TORCH = torch.from_numpy(WALKABLE_TABLE)
_ENCODING_TORCH = torch.from_numpy(ENCODING_TABLE.astype(np.int64))


def front_types(images: torch.Tensor) -> torch.Tensor:
    """Object type of the cell in front of the agent, view (3, 5).

    :param images: (n, 7, 7, 3) MiniGrid encodings or (n, 7, 7) type ids, indexed ``[x, y]``
    :return: (n,) type ids
    """
    cells = torch.as_tensor(images)[:, FRONT_POS[0], FRONT_POS[1]]
    return cells[:, 0] if cells.ndim == 2 else cells


def moved_forward(actions, prev_front: torch.Tensor) -> torch.Tensor:
    """Whether each action was a successful forward move (forward onto a walkable front cell).

    :param actions: (n,) actions taken from the previous observation
    :param prev_front: (n,) type of the previous observation's front cell (:func:`front_types`)
    :return: (n,) bool
    """
    prev_front = torch.as_tensor(prev_front)
    walkable = _WALKABLE_TORCH.to(prev_front.device)[prev_front.long()]
    return (torch.as_tensor(actions, device=prev_front.device).long() == FORWARD) & walkable


def update_own_cell(own: torch.Tensor, actions, prev_front, episode_starts=None) -> torch.Tensor:
    """The own-cell type after one step, from the previous own cell, the action and the previous front cell.

    :param own: (n,) remembered type of the cell the agent stood on before the action
    :param actions: (n,) actions taken
    :param prev_front: (n,) type of the previous observation's front cell
    :param episode_starts: (n,) bool, True where the new observation starts a new episode (the own cell
        is then EMPTY whatever the action); ``None`` for no episode start
    :return: (n,) new own-cell types (int64)
    """
    own = torch.as_tensor(own)
    prev_front = torch.as_tensor(prev_front, device=own.device).long()
    new = torch.where(moved_forward(actions, prev_front), prev_front, own.long())
    if episode_starts is not None:
        starts = torch.as_tensor(episode_starts, device=own.device).bool()
        new = torch.where(starts, torch.full_like(new, EMPTY), new)
    return new


def initial_own_cell(n_envs: int, device: torch.device | str | None = None) -> torch.Tensor:
    """Own-cell types at reset: all EMPTY.

    :param n_envs: batch size
    :param device: where to put them
    """
    return torch.full((n_envs,), EMPTY, dtype=torch.long, device=device)


def with_own_cell(images, own) -> torch.Tensor:
    """A copy of the views with the agent's own cell (3, 6) replaced by the remembered type.

    :param images: (n, 7, 7, 3) MiniGrid encodings (the colour/state of the type are filled in from the
        env's encoding table) or (n, 7, 7) type ids
    :param own: (n,) own-cell types
    :return: a tensor of the shape and dtype of ``images``
    """
    out = torch.as_tensor(images).clone()
    own = torch.as_tensor(own, device=out.device).long()
    if out.ndim == 4:
        out[:, OWN_POS[0], OWN_POS[1]] = _ENCODING_TORCH.to(out.device)[own].to(out.dtype)
    else:
        out[:, OWN_POS[0], OWN_POS[1]] = own.to(out.dtype)
    return out
