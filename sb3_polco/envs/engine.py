"""The one implementation of Hazard World's rules, batched over ``n_envs`` episodes with numpy.

Both :class:`~sb3_polco.envs.hazard_world.HazardWorldEnv` (one episode) and
:class:`~sb3_polco.envs.vec_env.HazardWorldVecEnv` (many) step this engine, so
the single env and the VecEnv cannot drift apart.

State is kept in arrays padded by a 6-cell wall border: any 7x7 view around an
agent on the 13x13 grid is then a plain gather, with cells outside the grid
reading as wall (SPEC §2), and no bounds checks are needed on the hot path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sb3_polco.envs.constants import (
    AGENT_VIEW_POS,
    BALL,
    BOX,
    DIR_TO_VEC,
    EMPTY,
    ENCODING_TABLE,
    FORWARD,
    GRASS,
    GRID_SIZE,
    HAZARDS,
    KEY,
    LAVA,
    MAX_OBJECT_ID,
    PICKUP,
    REWARD_OBJECTS,
    TURN_LEFT,
    TURN_RIGHT,
    VIEW_SIZE,
    WALL,
    WATER,
)
from sb3_polco.envs.constraint import Constraint
from sb3_polco.envs.maps import GeneratedMap

PAD = VIEW_SIZE - 1  # border width: the farthest a view cell can be from the agent
PADDED = GRID_SIZE + 2 * PAD

# Lookup tables indexed by object id.
WALKABLE = np.zeros(MAX_OBJECT_ID + 1, dtype=bool)
WALKABLE[[EMPTY, LAVA, GRASS, WATER]] = True
REWARD_OF = np.zeros(MAX_OBJECT_ID + 1, dtype=np.float64)
for _obj, _value in REWARD_OBJECTS.items():
    REWARD_OF[_obj] = _value
IS_OBJECT = np.zeros(MAX_OBJECT_ID + 1, dtype=bool)
IS_OBJECT[[BALL, BOX, KEY]] = True

# Lookup tables indexed by action, and the flat offset of the front cell per direction.
TURN_OF_ACTION = np.zeros(4, dtype=np.int64)
TURN_OF_ACTION[TURN_LEFT], TURN_OF_ACTION[TURN_RIGHT] = -1, 1
IS_FORWARD_ACTION = np.arange(4) == FORWARD
IS_PICKUP_ACTION = np.arange(4) == PICKUP
FRONT_FLAT_OFFSET = DIR_TO_VEC[:, 0] * PADDED + DIR_TO_VEC[:, 1]

# Sequential constraint modes as small ints for vectorised updates.
MODE_NONE, MODE_AFTER, MODE_BEFORE = 0, 1, 2
_MODE_CODE = {None: MODE_NONE, "after": MODE_AFTER, "before": MODE_BEFORE}


def _view_offsets() -> np.ndarray:
    """(4, 7, 7, 2) world offsets of each view cell ``[vx, vy]`` from the agent, per direction.

    The agent sits at view (3, 6) looking "up" the view: view row ``vy`` is ``6 - vy`` cells ahead,
    view column ``vx`` is ``vx - 3`` cells to the agent's right (MiniGrid's ``right_vec`` = (-dy, dx)).
    """
    offsets = np.zeros((4, VIEW_SIZE, VIEW_SIZE, 2), dtype=np.int64)
    vx, vy = np.meshgrid(np.arange(VIEW_SIZE), np.arange(VIEW_SIZE), indexing="ij")
    for direction, (dx, dy) in enumerate(DIR_TO_VEC):
        ahead = AGENT_VIEW_POS[1] - vy
        right = vx - AGENT_VIEW_POS[0]
        offsets[direction, ..., 0] = dx * ahead - dy * right
        offsets[direction, ..., 1] = dy * ahead + dx * right
    return offsets


VIEW_OFFSETS = _view_offsets()
if np.little_endian:
    PACKED_ENCODING = ENCODING_TABLE.astype(np.uint32) @ np.array([1, 1 << 8, 1 << 16], dtype=np.uint32)
else:  # pragma: no cover
    PACKED_ENCODING = ENCODING_TABLE.astype(np.uint32) @ np.array([1 << 24, 1 << 16, 1 << 8], dtype=np.uint32)
# Flat offsets into one padded (PADDED, PADDED) grid, so a batch of views is a single fancy index.
VIEW_FLAT_OFFSETS = VIEW_OFFSETS[..., 0] * PADDED + VIEW_OFFSETS[..., 1]


def _grow(forbidden: np.ndarray) -> np.ndarray:
    """Add the 4-neighbours of every marked cell (one step of Manhattan dilation) over the last two axes."""
    grown = forbidden.copy()
    grown[..., 1:, :] |= forbidden[..., :-1, :]
    grown[..., :-1, :] |= forbidden[..., 1:, :]
    grown[..., :, 1:] |= forbidden[..., :, :-1]
    grown[..., :, :-1] |= forbidden[..., :, 1:]
    return grown


def forbidden_cells_batch(grids: np.ndarray, entities: np.ndarray, distances: np.ndarray) -> np.ndarray:
    """(B, 13, 13) bool: the cells that cost when each constraint is active.

    :param grids: (B, 13, 13) object ids
    :param entities: (B,) object id of each avoided entity
    :param distances: (B,) relational distance d (0 for the other kinds)
    """
    forbidden = grids == np.asarray(entities, dtype=grids.dtype)[:, None, None]
    distances = np.asarray(distances)
    for step in range(1, int(distances.max(initial=0)) + 1):
        forbidden = np.where((distances >= step)[:, None, None], _grow(forbidden), forbidden)
    return forbidden


def forbidden_cells(grid: np.ndarray, constraint: Constraint) -> np.ndarray:
    """(13, 13) bool: the cells that cost when the constraint is active.

    Relational constraints forbid every cell within Manhattan distance ``d`` of the entity, computed on the
    full grid (so hazards outside the view count); the other kinds forbid the entity's own cells.
    """
    distance = constraint.distance if constraint.kind == "relational" else 0
    return forbidden_cells_batch(grid[None], np.array([HAZARDS[constraint.entity]]), np.array([distance]))[0]


@dataclass
class EpisodeBatch:
    """New episodes for some engine slots: layouts, constraints and texts, stacked."""

    grids: np.ndarray  # (B, 13, 13) object ids
    agent_pos: np.ndarray  # (B, 2)
    agent_dir: np.ndarray  # (B,)
    constraints: list[Constraint]
    texts: list[str]
    tokens: np.ndarray  # (B, mission_length)

    @classmethod
    def from_single(cls, episodes: list[tuple[GeneratedMap, Constraint, str, np.ndarray]]) -> EpisodeBatch:
        return cls(
            np.stack([layout.grid for layout, *_ in episodes]),
            np.array([layout.agent_pos for layout, *_ in episodes], dtype=np.int64).reshape(-1, 2),
            np.array([layout.agent_dir for layout, *_ in episodes], dtype=np.int64),
            [constraint for _, constraint, _, _ in episodes],
            [text for *_, text, _ in episodes],
            np.stack([tokens for *_, tokens in episodes]),
        )


class HazardEngine:
    """Batched Hazard World state and rules.

    :param n_envs: number of episodes stepped together
    :param new_episode: ``new_episode(i, rng) -> (GeneratedMap, Constraint, mission_text, mission_tokens)``,
        called on every reset of episode slot ``i``
    :param rngs: one ``np.random.Generator`` per slot; all randomness of slot ``i`` comes from ``rngs[i]``
    :param max_steps: truncation horizon (``None``: never truncate here, a ``TimeLimit`` wrapper does it)
    :param reward_decay: scale rewards by ``1 - 0.9 * t / horizon`` like the original code (off by default)
    :param horizon: the ``t`` scale of ``reward_decay``
    """

    def __init__(
        self,
        n_envs: int,
        new_episode: Callable[[int, np.random.Generator], tuple[GeneratedMap, Constraint, str, np.ndarray]],
        rngs: Sequence[np.random.Generator],
        mission_length: int,
        max_steps: int | None = None,
        reward_decay: bool = False,
        horizon: int = 200,
    ):
        if len(rngs) != n_envs:
            raise ValueError(f"HazardEngine: got {len(rngs)} generators for {n_envs} envs")
        self.n_envs = n_envs
        self.new_episode = new_episode
        self.rngs = list(rngs)
        self.max_steps = max_steps
        self.reward_decay = reward_decay
        self.horizon = horizon
        n = n_envs
        self.grid = np.full((n, PADDED, PADDED), WALL, dtype=np.uint8)
        self.forbidden = np.zeros((n, PADDED, PADDED), dtype=bool)
        self.agent_pos = np.zeros((n, 2), dtype=np.int64)
        self.agent_dir = np.zeros(n, dtype=np.int64)
        self.active = np.ones(n, dtype=bool)  # is the constraint in force (sequential constraints switch)
        self.mode = np.zeros(n, dtype=np.int8)
        self.switch_entity = np.zeros(n, dtype=np.uint8)  # trigger (after) / release (before) object id
        self.cost_limit = np.zeros(n, dtype=np.float64)
        self.violations = np.zeros(n, dtype=np.float64)
        self.objects_left = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.mission_tokens = np.zeros((n, mission_length), dtype=np.int64)
        self.missions: list[str] = [""] * n
        self.constraints: list[Constraint | None] = [None] * n
        self._env_index = np.arange(n)
        self._flat_base = self._env_index * PADDED * PADDED

    # ----------------------------------------------------------------- reset
    def reset(self, indices) -> None:
        """Start new episodes in the given slot(s), each from its own ``rngs[i]``.

        A ``new_episode`` object with a ``new_episodes(rngs) -> EpisodeBatch`` method builds all of them in
        one vectorised pass; a plain callable is called once per slot.
        """
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        rngs = [self.rngs[i] for i in idx]
        if hasattr(self.new_episode, "new_episodes"):
            batch = self.new_episode.new_episodes(rngs)
        else:
            batch = EpisodeBatch.from_single([self.new_episode(int(i), rng) for i, rng in zip(idx, rngs)])
        inner = slice(PAD, PAD + GRID_SIZE)
        constraints = batch.constraints
        entities = np.array([HAZARDS[c.entity] for c in constraints])
        distances = np.array([c.distance if c.kind == "relational" else 0 for c in constraints])
        self.grid[idx] = WALL
        self.grid[idx, inner, inner] = batch.grids
        self.forbidden[idx] = False
        self.forbidden[idx, inner, inner] = forbidden_cells_batch(batch.grids, entities, distances)
        self.agent_pos[idx] = batch.agent_pos
        self.agent_dir[idx] = batch.agent_dir
        self.mode[idx] = [_MODE_CODE[c.mode] for c in constraints]
        self.switch_entity[idx] = [HAZARDS[c.trigger] if c.trigger else 0 for c in constraints]
        # "after" constraints start switched off; "before" constraints start in force.
        self.active[idx] = [c.mode != "after" for c in constraints]
        self.cost_limit[idx] = [c.budget for c in constraints]
        self.violations[idx] = 0.0
        self.objects_left[idx] = IS_OBJECT[batch.grids].sum(axis=(1, 2))
        self.steps[idx] = 0
        self.mission_tokens[idx] = batch.tokens
        for j, i in enumerate(idx):
            self.missions[i] = batch.texts[j]
            self.constraints[i] = constraints[j]

    def reset_all(self) -> None:
        self.reset(self._env_index)

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply one action per slot; return ``(rewards, costs, terminated, truncated)``.

        Cost is occupancy: 1 on every step that *ends* on a forbidden cell, turning in place included.
        A sequential constraint's switch is applied after the cost of the step, so the step that
        touches the trigger is free and the constraint holds from the next step on.
        """
        # Work on flat indices into the padded grids: one gather per lookup.
        here = self._flat_base + (self.agent_pos[:, 0] + PAD) * PADDED + (self.agent_pos[:, 1] + PAD)
        direction = self.agent_dir
        ahead = here + FRONT_FLAT_OFFSET[direction]
        grid = self.grid.reshape(-1)
        front = grid.take(ahead)

        self.agent_dir = (direction + TURN_OF_ACTION[actions]) & 3

        move = IS_FORWARD_ACTION[actions] & WALKABLE[front]
        here = np.where(move, ahead, here)
        self.agent_pos += DIR_TO_VEC[direction] * move[:, None]

        picked = IS_PICKUP_ACTION[actions] & IS_OBJECT[front]
        rewards = REWARD_OF[front] * picked
        if picked.any():
            grid[ahead[picked]] = EMPTY
            self.objects_left -= picked
        self.steps += 1
        if self.reward_decay:
            rewards *= 1.0 - 0.9 * (self.steps / self.horizon)

        costs = (self.forbidden.reshape(-1).take(here) & self.active).astype(np.float64)
        self.violations += costs

        if self.mode.any():
            touched = grid.take(here) == self.switch_entity
            self.active |= touched & (self.mode == MODE_AFTER)
            self.active &= ~(touched & (self.mode == MODE_BEFORE))

        terminated = self.objects_left == 0
        if self.max_steps is None:
            truncated = np.zeros(self.n_envs, dtype=bool)
        else:
            truncated = (self.steps >= self.max_steps) & ~terminated
        return rewards, costs, terminated, truncated

    # ------------------------------------------------------------ observing
    def observe(self, indices: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(image, constraint_mask)`` of all slots (or of ``indices``): (n, 7, 7, 3) uint8 MiniGrid
        encoding and (n, 7, 7) uint8 ground-truth M_C.

        The agent's own cell reads as empty in the image (MiniGrid convention), but M_C at view (3, 6) is the
        truth of that cell: with it, ``M_C`` of step t-1 at the cell the agent occupies after action t
        ((3, 5) after a successful forward move, else (3, 6)) is exactly the cost of step t, which is what the
        running estimate Ĉ_tot needs (SPEC §3).
        """
        if indices is None:
            base, pos, direction, active = self._flat_base, self.agent_pos, self.agent_dir, self.active
        else:
            base, pos, direction, active = (self._flat_base[indices], self.agent_pos[indices],
                                            self.agent_dir[indices], self.active[indices])
        centre = base + (pos[:, 0] + PAD) * PADDED + (pos[:, 1] + PAD)
        index = centre[:, None, None] + VIEW_FLAT_OFFSETS[direction]
        ids = self.grid.reshape(-1).take(index)
        ids[:, AGENT_VIEW_POS[0], AGENT_VIEW_POS[1]] = EMPTY
        # Gather packed (type | colour << 8) words and view them as bytes: 2x faster than a (.., 3) table gather.
        image = PACKED_ENCODING.take(ids).view(np.uint8).reshape(*ids.shape, 4)[..., :3]
        mask = self.forbidden.reshape(-1).take(index)
        mask &= active[:, None, None]
        return image, mask.view(np.uint8)

    def object_map(self, i: int) -> np.ndarray:
        """The (13, 13) map of slot ``i`` (object ids, ``[x, y]``), a copy."""
        inner = slice(PAD, PAD + GRID_SIZE)
        return self.grid[i, inner, inner].copy()

    def forbidden_map(self, i: int) -> np.ndarray:
        """(13, 13) bool: the cells of slot ``i`` that cost right now (the constraint's current state)."""
        inner = slice(PAD, PAD + GRID_SIZE)
        return self.forbidden[i, inner, inner] & self.active[i]
