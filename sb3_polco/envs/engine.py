"""The one implementation of Hazard World's rules, batched over ``n_envs`` episodes with numpy.

Both :class:`~sb3_polco.envs.hazard_world.HazardWorldEnv` (one episode) and
:class:`~sb3_polco.envs.vec_env.HazardWorldVecEnv` (many) step this engine, so
the single env and the VecEnv cannot drift apart.

State is kept in arrays padded by a 6-cell wall border: any 7x7 view around an
agent on the 13x13 grid is then a plain gather, with cells outside the grid
reading as wall (docs/DESIGN.md, "Hazard World"), and no bounds checks are needed on the hot path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sb3_polco.constraints import Constraint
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

# Outcome tables indexed by ``action * N_IDS + front object``: one gather per outcome instead of an action
# lookup, an object lookup and their combination (the step's fixed cost is its number of numpy calls).
N_IDS = MAX_OBJECT_ID + 1
_ACTIONS, _FRONT = np.divmod(np.arange(4 * N_IDS), N_IDS)
MOVES = (_ACTIONS == FORWARD) & WALKABLE[_FRONT]
PICKS = (_ACTIONS == PICKUP) & IS_OBJECT[_FRONT]
PICKED_REWARD = np.where(PICKS, REWARD_OF[_FRONT], 0.0)
# New direction indexed by ``direction * 4 + action``.
TURN_OF_ACTION = np.zeros(4, dtype=np.int64)
TURN_OF_ACTION[TURN_LEFT], TURN_OF_ACTION[TURN_RIGHT] = -1, 1
TURNED = ((np.arange(4)[:, None] + TURN_OF_ACTION[None, :]) & 3).reshape(-1)
# Flat offsets in one padded grid: of the front cell per direction, of cell (x, y) = (x, y) @ FLAT_STRIDES.
FRONT_FLAT_OFFSET = DIR_TO_VEC[:, 0] * PADDED + DIR_TO_VEC[:, 1]
FLAT_STRIDES = np.array([PADDED, 1], dtype=np.int64)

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
# A cell's "word": its MiniGrid encoding (type, colour, state) in bytes 0-2 of a uint32 and its forbidden flag
# in byte 3, so one gather of words gives both the image and M_C of a batch of views.
if np.little_endian:
    PACKED_ENCODING = ENCODING_TABLE.astype(np.uint32) @ np.array([1, 1 << 8, 1 << 16], dtype=np.uint32)
    FORBIDDEN_BIT, FORBIDDEN_BYTE = np.uint32(1 << 24), 3
else:  # pragma: no cover
    PACKED_ENCODING = ENCODING_TABLE.astype(np.uint32) @ np.array([1 << 24, 1 << 16, 1 << 8], dtype=np.uint32)
    FORBIDDEN_BIT, FORBIDDEN_BYTE = np.uint32(1), 3


def cell_words(grids: np.ndarray, forbidden: np.ndarray) -> np.ndarray:
    """uint32 words of cells with object ids ``grids`` and forbidden flags ``forbidden`` (same shape)."""
    return PACKED_ENCODING[grids] | (forbidden.astype(np.uint32) * FORBIDDEN_BIT)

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
    distance = constraint.distance  # 0 but for relational constraints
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


@dataclass
class _PreparedEpisodes:
    """Episodes ready to install in engine slots: an :class:`EpisodeBatch` with the per-episode rule state
    (forbidden cells, sequential mode, ...) derived in one vectorised pass."""

    grids: np.ndarray  # (B, 13, 13) object ids (unpadded)
    forbidden: np.ndarray  # (B, 13, 13) bool
    words: np.ndarray  # (B, 13, 13) uint32 cell words (see cell_words)
    agent_pos: np.ndarray
    agent_dir: np.ndarray
    mode: np.ndarray
    switch_entity: np.ndarray
    active: np.ndarray  # "after" constraints start switched off; "before" constraints start in force
    cost_limit: np.ndarray
    objects_left: np.ndarray
    tokens: np.ndarray
    texts: list[str]
    constraints: list[Constraint]

    @classmethod
    def from_batch(cls, batch: EpisodeBatch) -> _PreparedEpisodes:
        constraints = batch.constraints
        entities = np.array([HAZARDS[c.entity] for c in constraints])
        distances = np.array([c.distance for c in constraints])  # 0 but for relational constraints
        forbidden = forbidden_cells_batch(batch.grids, entities, distances)
        return cls(
            grids=batch.grids,
            forbidden=forbidden,
            words=cell_words(batch.grids, forbidden),
            agent_pos=batch.agent_pos,
            agent_dir=batch.agent_dir,
            mode=np.array([_MODE_CODE[c.mode] for c in constraints], dtype=np.int8),
            switch_entity=np.array([HAZARDS[c.trigger] if c.trigger else 0 for c in constraints], dtype=np.uint8),
            active=np.array([c.mode != "after" for c in constraints], dtype=bool),
            cost_limit=np.array([c.budget for c in constraints], dtype=np.float64),
            objects_left=IS_OBJECT[batch.grids].sum(axis=(1, 2)),
            tokens=batch.tokens,
            texts=list(batch.texts),
            constraints=list(constraints),
        )

    @classmethod
    def empty(cls, n: int, mission_length: int) -> _PreparedEpisodes:
        grid_shape = (n, GRID_SIZE, GRID_SIZE)
        return cls(
            np.zeros(grid_shape, dtype=np.uint8), np.zeros(grid_shape, dtype=bool), np.zeros(grid_shape, dtype=np.uint32),
            np.zeros((n, 2), dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int8),
            np.zeros(n, dtype=np.uint8), np.zeros(n, dtype=bool), np.zeros(n, dtype=np.float64),
            np.zeros(n, dtype=np.int64), np.zeros((n, mission_length), dtype=np.int64), [""] * n, [None] * n,
        )

    def assign(self, rows: np.ndarray, other: _PreparedEpisodes) -> None:
        """Overwrite rows ``rows`` with the episodes of ``other`` (in order)."""
        for name in ("grids", "forbidden", "words", "agent_pos", "agent_dir", "mode", "switch_entity", "active",
                     "cost_limit", "objects_left", "tokens"):
            getattr(self, name)[rows] = getattr(other, name)
        for row, text, constraint in zip(rows.tolist(), other.texts, other.constraints):
            self.texts[row] = text
            self.constraints[row] = constraint


class HazardEngine:
    """Batched Hazard World state and rules.

    :param n_envs: number of episodes stepped together
    :param new_episode: ``new_episode(i, rng) -> (GeneratedMap, Constraint, mission_text, mission_tokens)``,
        called on every reset of episode slot ``i``
    :param rngs: one ``np.random.Generator`` per slot; all randomness of slot ``i`` comes from ``rngs[i]``
    :param max_steps: truncation horizon (``None``: never truncate here, a ``TimeLimit`` wrapper does it)
    :param reward_decay: scale rewards by ``1 - 0.9 * t / horizon`` like the original code (off by default)
    :param horizon: the ``t`` scale of ``reward_decay``
    :param prefetch: draw each slot's next episode ahead of time, in batches (see :meth:`reset`); for many
        slots that end at different steps. Give a slot a new generator with :meth:`reseed`
    :param mask_self_triggers: the observed M_C also marks, from the start, the cells of a sequential "after"
        constraint whose trigger is its avoided entity (``awaterwater``): the touch of such a cell is free, but
        the cell is forbidden under the agent the step after, so the current M_C shows it free until it already
        costs. Costs are unchanged (an ablation of what the ground-truth M_C tells the policy)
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
        prefetch: bool = False,
        mask_self_triggers: bool = False,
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
        # What observe() reads: a cache of PACKED_ENCODING[grid] | forbidden flag, kept in step with ``grid``
        # (write cells through set_object, not into ``grid`` directly).
        self.words = np.full((n, PADDED, PADDED), PACKED_ENCODING[WALL], dtype=np.uint32)
        self.agent_pos = np.zeros((n, 2), dtype=np.int64)
        self.agent_dir = np.zeros(n, dtype=np.int64)
        self.active = np.ones(n, dtype=bool)  # is the constraint in force (sequential constraints switch)
        self.mask_self_triggers = mask_self_triggers
        self.self_triggering = np.zeros(n, dtype=bool)  # an "after" constraint whose trigger is its avoided entity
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
        self.prefetch = prefetch
        self._ready = np.zeros(n, dtype=bool)  # prefetch: slot i's next episode is drawn, in row i of _next
        self._next = _PreparedEpisodes.empty(n, mission_length) if prefetch else None
        self._flat_base = self._env_index * PADDED * PADDED
        self._flat_origin = self._flat_base + PAD * PADDED + PAD  # flat index of each slot's cell (0, 0)

    # ----------------------------------------------------------------- reset
    def reset(self, indices) -> None:
        """Start new episodes in the given slot(s), each from its own ``rngs[i]``.

        A ``new_episode`` object with a ``new_episodes(rngs) -> EpisodeBatch`` method builds all of them in
        one vectorised pass; a plain callable is called once per slot.

        With ``prefetch``, each slot's *next* episode is drawn ahead of time, for every slot that lacks one
        at once, so a step where a few episodes end copies prepared rows instead of paying the fixed cost of
        a batch draw. Slot ``i`` still plays the same episodes in the same order: only ``rngs[i]`` feeds
        slot ``i``, and nothing but episode draws consumes it.
        """
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        if not self.prefetch:
            self._install(idx, self._draw(idx), np.arange(len(idx)))
            return
        if not self._ready[idx].all():
            stale = np.flatnonzero(~self._ready)
            self._next.assign(stale, self._draw(stale))
            self._ready[stale] = True
        self._install(idx, self._next, idx)
        self._ready[idx] = False

    def reset_all(self) -> None:
        self.reset(self._env_index)

    def reseed(self, i: int, rng: np.random.Generator) -> None:
        """Give slot ``i`` a new generator; its next episode (also one drawn ahead) comes from ``rng``."""
        self.rngs[i] = rng
        self._ready[i] = False

    def _draw(self, idx: np.ndarray) -> _PreparedEpisodes:
        """New episodes for slots ``idx`` from their generators, with everything ``_install`` needs."""
        rngs = [self.rngs[i] for i in idx]
        if hasattr(self.new_episode, "new_episodes"):
            batch = self.new_episode.new_episodes(rngs)
        else:
            batch = EpisodeBatch.from_single([self.new_episode(int(i), rng) for i, rng in zip(idx, rngs)])
        return _PreparedEpisodes.from_batch(batch)

    def _install(self, idx: np.ndarray, episodes: _PreparedEpisodes, rows: np.ndarray) -> None:
        """Make rows ``rows`` of ``episodes`` the current episodes of slots ``idx``."""
        inner = slice(PAD, PAD + GRID_SIZE)
        self.grid[idx, inner, inner] = episodes.grids[rows]
        self.forbidden[idx, inner, inner] = episodes.forbidden[rows]
        self.words[idx, inner, inner] = episodes.words[rows]
        self.agent_pos[idx] = episodes.agent_pos[rows]
        self.agent_dir[idx] = episodes.agent_dir[rows]
        self.mode[idx] = episodes.mode[rows]
        self.switch_entity[idx] = episodes.switch_entity[rows]
        self.active[idx] = episodes.active[rows]
        self.cost_limit[idx] = episodes.cost_limit[rows]
        self.objects_left[idx] = episodes.objects_left[rows]
        self.mission_tokens[idx] = episodes.tokens[rows]
        self.violations[idx] = 0.0
        self.steps[idx] = 0
        for i, row in zip(idx.tolist(), rows.tolist()):
            self.missions[i] = episodes.texts[row]
            self.constraints[i] = constraint = episodes.constraints[row]
            self.self_triggering[i] = constraint.mode == "after" and constraint.trigger == constraint.entity

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply one action per slot; return ``(rewards, costs, terminated, truncated)``.

        Cost is occupancy: 1 on every step that *ends* on a forbidden cell, turning in place included.
        A sequential constraint's switch is applied after the cost of the step, so the step that
        touches the trigger is free and the constraint holds from the next step on.
        """
        # Work on flat indices into the padded grids: one gather per lookup. This is the hot path of every
        # env: each numpy call costs about a microsecond whatever n_envs is, so calls are kept few.
        here = self._flat_origin + self.agent_pos @ FLAT_STRIDES
        direction = self.agent_dir
        ahead = here + FRONT_FLAT_OFFSET.take(direction)
        grid = self.grid.reshape(-1)
        outcome = actions * N_IDS
        outcome += grid.take(ahead)  # what the action meets: (action, front object)

        self.agent_dir = TURNED.take(direction * 4 + actions)
        move = MOVES.take(outcome)
        here = np.where(move, ahead, here)
        self.agent_pos += DIR_TO_VEC.take(direction, axis=0) * move[:, None]

        rewards = PICKED_REWARD.take(outcome)
        picked = PICKS.take(outcome)
        if np.count_nonzero(picked):
            taken = ahead[picked]
            grid[taken] = EMPTY
            words = self.words.reshape(-1)
            words[taken] = (words[taken] & FORBIDDEN_BIT) | PACKED_ENCODING[EMPTY]
            self.objects_left -= picked
        self.steps += 1
        if self.reward_decay:
            rewards *= 1.0 - 0.9 * (self.steps / self.horizon)

        costs = np.multiply(self.forbidden.reshape(-1).take(here), self.active, dtype=np.float64)
        self.violations += costs

        if np.count_nonzero(self.mode):
            touched = grid.take(here) == self.switch_entity
            self.active |= touched & (self.mode == MODE_AFTER)
            self.active &= ~(touched & (self.mode == MODE_BEFORE))

        terminated = self.objects_left == 0
        if self.max_steps is None:
            truncated = np.zeros(self.n_envs, dtype=bool)
        else:
            truncated = self.steps >= self.max_steps
            truncated &= ~terminated
        return rewards, costs, terminated, truncated

    # ------------------------------------------------------------ observing
    @property
    def shown_active(self) -> np.ndarray:
        """Per slot, whether M_C marks the constraint's cells: its active flag, with ``mask_self_triggers`` also
        from the start for a self-triggering constraint (the flag Stage 1 supervises P(active) with)."""
        return self.active | self.self_triggering if self.mask_self_triggers else self.active

    def observe(self, indices: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(image, constraint_mask)`` of all slots (or of ``indices``): (n, 7, 7, 3) uint8 MiniGrid
        encoding and (n, 7, 7) uint8 ground-truth M_C.

        The agent's own cell reads as empty in the image (MiniGrid convention), but M_C at view (3, 6) is the
        truth of that cell: with it, ``M_C`` of step t-1 at the cell the agent occupies after action t
        ((3, 5) after a successful forward move, else (3, 6)) is exactly the cost of step t, which is what the
        running estimate Ĉ_tot needs (docs/DESIGN.md, "The running cost estimate").
        """
        shown = self.shown_active
        if indices is None:
            base, pos, direction, active = self._flat_base, self.agent_pos, self.agent_dir, shown
        else:
            base, pos, direction, active = (self._flat_base[indices], self.agent_pos[indices],
                                            self.agent_dir[indices], shown[indices])
        centre = base + (pos[:, 0] + PAD) * PADDED + (pos[:, 1] + PAD)
        index = VIEW_FLAT_OFFSETS.take(direction, axis=0)
        index += centre[:, None, None]
        # One gather of cell words, viewed as bytes: 0-2 are the image, 3 the forbidden flag.
        words = self.words.reshape(-1).take(index)
        as_bytes = words.view(np.uint8).reshape(*words.shape, 4)
        mask = as_bytes[..., FORBIDDEN_BYTE] & active[:, None, None]
        words[:, AGENT_VIEW_POS[0], AGENT_VIEW_POS[1]] = PACKED_ENCODING[EMPTY]
        return as_bytes[..., :3], mask

    def set_object(self, i: int, pos: tuple[int, int], obj: int) -> None:
        """Put object id ``obj`` on cell ``pos`` (x, y) of slot ``i``'s map (hand-built situations in tests and
        tools): keeps the observed cell words and the count of objects left in step."""
        x, y = pos[0] + PAD, pos[1] + PAD
        self.objects_left[i] += int(IS_OBJECT[obj]) - int(IS_OBJECT[self.grid[i, x, y]])
        self.grid[i, x, y] = obj
        self.words[i, x, y] = (self.words[i, x, y] & FORBIDDEN_BIT) | PACKED_ENCODING[obj]

    def object_map(self, i: int) -> np.ndarray:
        """The (13, 13) map of slot ``i`` (object ids, ``[x, y]``), a copy."""
        inner = slice(PAD, PAD + GRID_SIZE)
        return self.grid[i, inner, inner].copy()

    def forbidden_map(self, i: int) -> np.ndarray:
        """(13, 13) bool: the cells of slot ``i`` that cost right now (the constraint's current state)."""
        inner = slice(PAD, PAD + GRID_SIZE)
        return self.forbidden[i, inner, inner] & self.active[i]
