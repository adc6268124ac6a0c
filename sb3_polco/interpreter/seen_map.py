"""A memory of every cell the agent has seen this episode, kept in its own egocentric frame.

A relational constraint forbids every cell within distance d <= 3 of a hazard, and the hazard may lie outside
the 7x7 view: behind the agent or beside the view. The agent saw most of those cells earlier in the episode. It
can keep them without knowing where it is, because it knows how it moved: a turn rotates the world around it by
90 degrees, a forward move that succeeded (onto a walkable front cell, :func:`~.own_cell.moved_forward`) shifts it
by one cell, and every other action leaves it in place. So the map is carried in the agent's frame, ``[x, y]`` as
the view (x to the right, y down, the agent facing up), centred on the agent::

    map_0 = UNSEEN everywhere, then the first view pasted in
    map_t = paste(view_t, transform(map_{t-1}, a_{t-1}))

Nothing in Hazard World changes unseen: hazards are static, and objects vanish only when picked up from the front
cell, which is in view. Every remembered cell is therefore the true current type of its cell (tested against the
env's map in tests/test_seen_map.py).

The relational mask module reads the :data:`WINDOW` x :data:`WINDOW` window that holds the view and every cell
within distance 3 of it (:func:`window`); the view is the window's ``[3:10, 3:10]``. Torch, batched over envs,
the same code for Stage 1's data, the interpreter's step API and the policy.
"""

from __future__ import annotations

import torch

from sb3_polco.envs.constants import AGENT_VIEW_POS, TURN_LEFT, TURN_RIGHT, UNSEEN, VIEW_SIZE
from sb3_polco.interpreter.own_cell import front_types, moved_forward

#: cells the window reaches beyond the view on every side: the largest relational distance
REACH = 3
#: side of the window the relational mask module reads: the view and ``REACH`` cells around it
WINDOW = VIEW_SIZE + 2 * REACH
#: the map's half side: a square of side ``2 * RADIUS + 1`` around the agent holds the window in any heading
RADIUS = AGENT_VIEW_POS[1] + REACH
SIZE = 2 * RADIUS + 1

# The view's cells in the map: the agent (view (3, 6)) sits at the centre (RADIUS, RADIUS).
_VIEW_X = slice(RADIUS - AGENT_VIEW_POS[0], RADIUS - AGENT_VIEW_POS[0] + VIEW_SIZE)
_VIEW_Y = slice(RADIUS - AGENT_VIEW_POS[1], RADIUS - AGENT_VIEW_POS[1] + VIEW_SIZE)
# The window in the map: the view's cells and REACH more on each side.
_WINDOW_X = slice(_VIEW_X.start - REACH, _VIEW_X.stop + REACH)
_WINDOW_Y = slice(_VIEW_Y.start - REACH, _VIEW_Y.stop + REACH)
#: where the view lies in the window
VIEW_IN_WINDOW = (slice(REACH, REACH + VIEW_SIZE), slice(REACH, REACH + VIEW_SIZE))


def empty_map(n_envs: int, device: torch.device | str | None = None) -> torch.Tensor:
    """(n, SIZE, SIZE) maps with nothing seen."""
    return torch.full((n_envs, SIZE, SIZE), UNSEEN, dtype=torch.long, device=device)


def paste_view(seen: torch.Tensor, types: torch.Tensor) -> torch.Tensor:
    """``seen`` with the current view's types written over its cells.

    :param seen: (n, SIZE, SIZE) map
    :param types: (n, 7, 7) object types of the view, own cell filled in, ``[x, y]``
    """
    seen = seen.clone()
    seen[:, _VIEW_X, _VIEW_Y] = torch.as_tensor(types, device=seen.device).long()
    return seen


def transform(seen: torch.Tensor, actions, moved: torch.Tensor) -> torch.Tensor:
    """The map in the agent's frame after one action: rotated by a turn, shifted by a successful forward move.

    A cell at offset (dx, dy) from the agent is at (−dy, dx) after a left turn (what was to the left is now
    ahead), at (dy, −dx) after a right turn, and at (dx, dy + 1) after a step forward; cells that leave the
    map are forgotten, cells that enter it are unseen.

    :param seen: (n, SIZE, SIZE) map before the action
    :param actions: (n,) the actions taken
    :param moved: (n,) bool, whether each action was a forward move that succeeded
    """
    actions = torch.as_tensor(actions, device=seen.device).long()
    left = torch.flip(seen.transpose(1, 2), dims=[1])  # new[x, y] = old[y, 2R − x]
    right = torch.flip(seen, dims=[1]).transpose(1, 2)  # new[x, y] = old[2R − y, x]
    forward = torch.full_like(seen, UNSEEN)
    forward[:, :, 1:] = seen[:, :, :-1]  # new[x, y] = old[x, y − 1]
    out = torch.where(moved.to(seen.device)[:, None, None], forward, seen)
    out = torch.where((actions == TURN_LEFT)[:, None, None], left, out)
    return torch.where((actions == TURN_RIGHT)[:, None, None], right, out)


def update_seen_map(seen: torch.Tensor, types: torch.Tensor, actions, prev_front: torch.Tensor,
                    episode_starts=None) -> torch.Tensor:
    """The map after one env step: moved by the action, emptied where an episode starts, the new view pasted in.

    :param seen: (n, SIZE, SIZE) map of the previous observation
    :param types: (n, 7, 7) types of the new view (own cell filled in)
    :param actions: (n,) actions that led to the new view
    :param prev_front: (n,) type of the previous view's front cell (:func:`~.own_cell.front_types`: whether a
        forward move succeeded)
    :param episode_starts: (n,) bool, True where the new view starts an episode; ``None`` for none
    """
    moved = moved_forward(actions, torch.as_tensor(prev_front, device=seen.device))
    seen = transform(seen, actions, moved)
    if episode_starts is not None:
        starts = torch.as_tensor(episode_starts, device=seen.device).bool()
        seen = torch.where(starts[:, None, None], torch.full_like(seen, UNSEEN), seen)
    return paste_view(seen, types)


def window(seen: torch.Tensor) -> torch.Tensor:
    """(n, WINDOW, WINDOW) the part of the map the relational mask module reads (the view at :data:`VIEW_IN_WINDOW`)."""
    return seen[:, _WINDOW_X, _WINDOW_Y]


def view_window(types: torch.Tensor) -> torch.Tensor:
    """The window of a single view with nothing remembered: (n, WINDOW, WINDOW), unseen around the view."""
    return window(paste_view(empty_map(len(types), types.device), types))


def seen_windows(types: torch.Tensor, actions: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """The windows of whole trajectories, each starting an episode at t = 0 (Stage 1's data).

    :param types: (N, T, 7, 7) views, own cell filled in
    :param actions: (N, T) the action taken at each observation (the last one is never taken)
    :param valid: (N, T) bool, unused steps after an episode ended are left as they come (``None``: all valid)
    :return: (N, T, WINDOW, WINDOW) uint8 types
    """
    types = torch.as_tensor(types).long()
    actions = torch.as_tensor(actions).long()
    n, steps = types.shape[:2]
    out = torch.empty((n, steps, WINDOW, WINDOW), dtype=torch.uint8)
    seen = paste_view(empty_map(n, types.device), types[:, 0])
    out[:, 0] = window(seen)
    for t in range(1, steps):
        seen = update_seen_map(seen, types[:, t], actions[:, t - 1].clamp(min=0), front_types(types[:, t - 1]))
        out[:, t] = window(seen)
    return out
