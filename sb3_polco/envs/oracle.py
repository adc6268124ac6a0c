"""The exact full-information oracle planner for Hazard World (docs/DESIGN.md, "Hazard World").

Given the true map and the true constraint, :func:`solve` returns the best undiscounted reward an agent
can collect in the steps that are left while keeping the episode's cost within the limit (h_C by default).
It is the ceiling every learned agent is compared against, so it must be *exact*, and it runs on
thousands of evaluation episodes, so it must be fast.

Rules (exactly those of :meth:`~sb3_polco.envs.engine.HazardEngine.step`)
    Turning, a blocked ``forward`` and a failed ``pickup`` leave the agent where it is; ``forward`` enters
    an empty/hazard cell or a cell whose object was collected; ``pickup`` removes the object in front and
    pays its reward. After every action the step costs 1 when the agent's cell is forbidden and the
    constraint is active (occupancy cost), then a sequential constraint switches on ("after") or off
    ("before") when the agent's cell is the trigger entity. The episode terminates when every object is
    collected and is truncated after ``steps_left`` more steps.

Search
    The state is ``(collected objects m, cost used j <= budget, constraint active a, direction d, x, y)``.
    Every set of states reachable after exactly ``t`` steps is one dense bit tensor
    ``R_t[m, j, a, d, x]`` of ``uint16`` words whose bits are the ``y`` cells, so one time layer of the
    breadth-first search is some twenty numpy operations on ~5000 words (states costing more than the
    budget are dropped, so "cost used" is capped at the limit). The layers are kept for the backward
    recovery of the plan. Because the layer map is deterministic, the search stops early once a layer
    repeats the one one or two steps before it (the sequence is periodic from there on).

Why the answer is exact, including the rest of the episode
    Costs are paid on *every* step until the episode ends, also after the last pickup, so a plan is only
    valid if the whole remaining episode fits the limit: it must either collect every object (the episode
    terminates, nothing more is paid) or survive until truncation. The search horizon is therefore the full
    ``steps_left``: the feasible plans are exactly the paths of the layered graph that end in a terminal
    state (all collected, any layer) or in any state of layer ``steps_left`` (every state kept has
    ``j <= budget``). The best reward is read off those end states.

    For the tie-breaks, let ``V_n(s)`` be the least cost of ``n`` more steps from ``s`` without picking
    anything up (a backward Bellman recursion on a dense (a, d, x, y) table per mask, stopped once it
    is stationary). A state ``s`` with mask ``m`` reached after ``t`` steps is *alive* when
    ``j + V_{T-t}(s) <= budget``. If the best reward ``r*`` collects everything, the plan ends at the
    first layer holding a terminal state. Otherwise the plan's last pickup happens at the first layer
    ``t*`` holding an alive state of reward ``r*``: an alive state gives a valid plan (its cheapest
    continuation never picks up, so it keeps reward ``r*``), and conversely on an optimal plan the state
    just after its last pickup is alive, because what follows it is a pickup-free continuation within the
    budget. (A continuation that *did* pick something up within the budget would beat ``r*``, so
    ignoring pickups in ``V`` loses nothing.)

Tie-breaks
    Among the plans of the best reward: fewest steps up to the last pickup (or to termination), then the
    lowest total cost of the rest of the episode (the plan plus its cheapest continuation), then a fixed
    order of states. ``OraclePlan.actions`` are the actions up to the last pickup; ``OraclePlan.tail`` is
    a cheapest pickup-free continuation until truncation (empty when the plan collects everything).
    Because the steps after the last pickup are paid for, the oracle may postpone a pickup that would leave
    it on forbidden cells until just before truncation (see ``tests/test_oracle.py``): that is optimal
    under the rules, and an agent could do the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_polco.constraints import Constraint
from sb3_polco.envs.constants import DIR_TO_VEC, FORWARD, HAZARDS, PICKUP, REWARD_OBJECTS, TURN_LEFT, TURN_RIGHT
from sb3_polco.envs.engine import IS_OBJECT, WALKABLE, forbidden_cells

__all__ = ["OracleAgent", "OraclePlan", "oracle_value", "solve"]

# Order in which actions are tried when several fit: forward first keeps recovered paths natural, and the
# pickup no-op first in the tail makes the agent idle on the spot rather than spin.
_BACKTRACK_ORDER = (FORWARD, TURN_LEFT, TURN_RIGHT, PICKUP)
_TAIL_ORDER = (PICKUP, FORWARD, TURN_LEFT, TURN_RIGHT)


@dataclass
class OraclePlan:
    """The oracle's answer from one state.

    :param reward: reward the plan collects from the current state on (rewards already collected excluded)
    :param cost: cost the plan incurs from the current state until the episode ends (``actions`` then
        ``tail``); the episode total is ``cost_used + cost``
    :param actions: actions up to and including the last pickup (empty when nothing can be collected)
    :param tail: a cheapest pickup-free continuation after ``actions`` until truncation; empty when the plan
        collects every object (the episode then terminates)
    :param feasible: ``False`` when no plan keeps the episode cost within the limit (e.g. ``cost_used``
        already exceeds it); the plan then has the least extra cost possible, and the best reward for it
    :param cost_limit: the episode cost limit the plan was made for (the relaxed one when not feasible)
    """

    reward: float
    cost: float
    actions: list[int]
    tail: list[int] = field(default_factory=list)
    feasible: bool = True
    cost_limit: float = 0.0

    @property
    def steps(self) -> int:
        """Number of steps up to the last pickup."""
        return len(self.actions)

    @property
    def all_actions(self) -> list[int]:
        """``actions`` followed by ``tail``: what to do for the rest of the episode."""
        return self.actions + self.tail


# A search state: (mask, cost used j, active index a, direction, x, y).
State = tuple[int, int, int, int, int, int]


class _Problem:
    """One map and constraint, pre-processed into the bit tables the search needs.

    :param grid: (X, Y) object ids indexed ``[x, y]``
    :param constraint: the true constraint
    :param active: whether the constraint is in force now (``None``: its state at the start of an episode)
    """

    def __init__(self, grid: np.ndarray, constraint: Constraint, active: bool | None):
        self.grid = grid = np.asarray(grid)
        self.size_x, self.size_y = grid.shape
        if self.size_y > 64:
            raise ValueError(f"oracle: grid height {self.size_y} exceeds the 64 bits of a word")
        self.dtype = np.uint16 if self.size_y <= 16 else np.uint32 if self.size_y <= 32 else np.uint64
        self.sequential = constraint.kind.is_sequential and constraint.mode in ("after", "before")
        self.after = self.sequential and constraint.mode == "after"
        if active is None:
            active = constraint.mode != "after"
        # Sequential constraints carry an active bit (index = active); the others are fixed, one slot.
        self.n_active = 2 if self.sequential else 1
        self.static_active = bool(active)
        self.start_active_index = int(bool(active)) if self.sequential else 0

        self.objects = [(int(x), int(y)) for x, y in np.argwhere(IS_OBJECT[grid])]
        self.n_obj = len(self.objects)
        self.n_masks = 1 << self.n_obj
        self.full = self.n_masks - 1
        self.object_at = {cell: b for b, cell in enumerate(self.objects)}
        values = np.array([REWARD_OBJECTS[int(grid[cell])] for cell in self.objects], dtype=np.float64)
        self.mask_reward = np.array([values[[b for b in range(self.n_obj) if m >> b & 1]].sum() for m in range(self.n_masks)])

        self.walkable = WALKABLE[grid]  # without the objects: each mask adds its collected object cells
        forbidden = forbidden_cells(grid, constraint)
        if not self.sequential and not self.static_active:
            forbidden = np.zeros_like(forbidden)
        self.forbidden = forbidden
        self.trigger = grid == HAZARDS[constraint.trigger] if self.sequential else np.zeros_like(forbidden)

        self.weights = (np.ones(1, self.dtype) << np.arange(self.size_y, dtype=self.dtype)).astype(self.dtype)
        self.walk_bits = np.stack([self._pack(self.walkable_mask(m)) for m in range(self.n_masks)])
        self.forbidden_bits = self._pack(forbidden)
        self.trigger_bits = self._pack(self.trigger)
        self._prepare_moves()

    # ------------------------------------------------------------ helpers
    def _pack(self, cells: np.ndarray) -> np.ndarray:
        """(..., X, Y) bool -> (..., X) words with bit ``y`` set where ``cells[..., x, y]``."""
        return (cells.astype(self.dtype) * self.weights).sum(axis=-1, dtype=self.dtype)

    def _unpack(self, words: np.ndarray) -> np.ndarray:
        """(..., X) words -> (..., X, Y) bool."""
        return (words[..., None] & self.weights) != 0

    def walkable_mask(self, mask: int) -> np.ndarray:
        walk = self.walkable.copy()
        for b, (x, y) in enumerate(self.objects):
            walk[x, y] = bool(mask >> b & 1)  # a collected object's cell is empty
        return walk

    def is_walkable(self, mask: int, x: int, y: int) -> bool:
        if not (0 <= x < self.size_x and 0 <= y < self.size_y):
            return False  # the engine pads the grid with wall
        b = self.object_at.get((x, y))
        return bool(mask >> b & 1) if b is not None else bool(self.walkable[x, y])

    def is_active(self, a: int) -> bool:
        return a == 1 if self.sequential else self.static_active

    def switched(self, a: int, x: int, y: int) -> int:
        if self.sequential and self.trigger[x, y]:
            return 1 if self.after else 0
        return a

    def advance(self, state: State, action: int) -> tuple[State, float, float]:
        """One engine step of the scalar model: ``(next state, reward, cost)``."""
        m, j, a, d, x, y = state
        fx, fy = x + int(DIR_TO_VEC[d, 0]), y + int(DIR_TO_VEC[d, 1])
        reward = 0.0
        if action == TURN_LEFT:
            d = (d - 1) % 4
        elif action == TURN_RIGHT:
            d = (d + 1) % 4
        elif action == FORWARD:
            if self.is_walkable(m, fx, fy):
                x, y = fx, fy
        elif action == PICKUP:
            b = self.object_at.get((fx, fy))
            if b is not None and not m >> b & 1:
                m |= 1 << b
                reward = float(self.mask_reward[1 << b])
        cost = float(self.forbidden[x, y] and self.is_active(a))
        return (m, j + int(cost), self.switched(a, x, y), d, x, y), reward, cost

    def _prepare_moves(self) -> None:
        self.walk_b = self.walk_bits[:, None, None, :]  # (M, 1, 1, X), broadcast over cost and active
        # Pickup spots: the cell and direction from which each object is in front of the agent.
        self.pickups = []
        for b, (ox, oy) in enumerate(self.objects):
            spot = np.zeros((4, self.size_x), dtype=self.dtype)
            for d, (dx, dy) in enumerate(DIR_TO_VEC):
                ax, ay = ox - int(dx), oy - int(dy)
                if 0 <= ax < self.size_x and 0 <= ay < self.size_y:
                    spot[d, ax] |= self.dtype(1 << ay)
            without = np.array([m for m in range(self.n_masks) if not m >> b & 1], dtype=np.int64)
            self.pickups.append((without, without | (1 << b), spot))

    # --------------------------------------------------------------- search
    def transition(self, layer: np.ndarray) -> np.ndarray:
        """The states reachable in one step from the states of ``layer`` (M, J, A, 4, X)."""
        one = self.dtype(1)
        # Staying put is always possible: with a free cell in front pickup does nothing, else forward is blocked.
        nxt = layer.copy()
        nxt |= np.roll(layer, 1, axis=3)  # turn right: direction d comes from d - 1
        nxt |= np.roll(layer, -1, axis=3)  # turn left: from d + 1
        walk = self.walk_b
        nxt[:, :, :, 0, 1:] |= layer[:, :, :, 0, :-1] & walk[..., 1:]  # forward moves (+x, +y, -x, -y)
        nxt[:, :, :, 1] |= (layer[:, :, :, 1] << one) & walk
        nxt[:, :, :, 2, :-1] |= layer[:, :, :, 2, 1:] & walk[..., :-1]
        nxt[:, :, :, 3] |= (layer[:, :, :, 3] >> one) & walk
        for without, target, spot in self.pickups:
            nxt[target] |= layer[without] & spot
        # Occupancy cost with the active state *before* the switch, as in the engine.
        a = 1 if self.sequential else 0
        if self.sequential or self.static_active:
            on = nxt[:, :, a].copy()
            hit = on & self.forbidden_bits
            nxt[:, :, a] = on & ~self.forbidden_bits
            nxt[:, 1:, a] |= hit[:, :-1]  # cost + 1; beyond the budget the state is dropped
        if self.sequential:
            src, dst = (0, 1) if self.after else (1, 0)
            switching = nxt[:, :, src] & self.trigger_bits
            nxt[:, :, src] &= ~self.trigger_bits
            nxt[:, :, dst] |= switching
        return nxt

    def contains(self, layer: np.ndarray, state: State) -> bool:
        m, j, a, d, x, y = state
        return bool(layer[m, j, a, d, x] >> self.dtype(y) & self.dtype(1))

    def predecessors(self, state: State):
        """Yield ``(action, previous state)`` candidates that may lead to ``state`` in one step."""
        m, j, a, d, x, y = state
        before = [a]
        if self.sequential and self.trigger[x, y]:
            if a != (1 if self.after else 0):
                return  # standing on the trigger always leaves the switched state
            before = [0, 1]
        dx, dy = int(DIR_TO_VEC[d, 0]), int(DIR_TO_VEC[d, 1])
        fx, fy = x + dx, y + dy
        for a_prev in before:
            j_prev = j - int(self.forbidden[x, y] and self.is_active(a_prev))
            if j_prev < 0:
                continue
            yield FORWARD, (m, j_prev, a_prev, d, x - dx, y - dy)
            yield TURN_LEFT, (m, j_prev, a_prev, (d + 1) % 4, x, y)
            yield TURN_RIGHT, (m, j_prev, a_prev, (d - 1) % 4, x, y)
            if not self.is_walkable(m, fx, fy):
                yield FORWARD, (m, j_prev, a_prev, d, x, y)
            b = self.object_at.get((fx, fy))
            if b is not None and m >> b & 1:
                yield PICKUP, (m ^ (1 << b), j_prev, a_prev, d, x, y)
            if b is None or m >> b & 1:
                yield PICKUP, (m, j_prev, a_prev, d, x, y)

    def cost_to_go(self, mask: int, horizon: int, cap: int) -> list[np.ndarray]:
        """``V_n`` for ``n = 0..`` until stationary (or ``horizon``): the least cost of ``n`` pickup-free steps.

        :return: list of (A, 4, X, Y) int arrays, values capped at ``cap``; ``V_n`` for larger ``n`` is the last
        """
        walk = self.walkable_mask(mask)
        xs, ys = np.meshgrid(np.arange(self.size_x), np.arange(self.size_y), indexing="ij")
        dest = np.empty((4, self.size_x * self.size_y), dtype=np.int64)
        for d, (dx, dy) in enumerate(DIR_TO_VEC):
            fx, fy = np.clip(xs + dx, 0, self.size_x - 1), np.clip(ys + dy, 0, self.size_y - 1)
            ok = walk[fx, fy] & (xs + dx == fx) & (ys + dy == fy)
            dest[d] = np.where(ok, fx * self.size_y + fy, xs * self.size_y + ys).reshape(-1)
        forbidden = self.forbidden.astype(np.int64)
        n_active = self.n_active
        values = [np.zeros((n_active, 4, self.size_x, self.size_y), dtype=np.int64)]
        for _ in range(horizon):
            v = values[-1]
            # q[a, d, x, y]: cost of ending a step at (d, x, y) with active state a before the switch.
            if self.sequential:
                trig = self.trigger[None]
                if self.after:
                    q = np.stack([np.where(trig, v[1], v[0]), forbidden + v[1]])
                else:
                    q = np.stack([v[0], forbidden + np.where(trig, v[0], v[1])])
            else:
                q = v + forbidden if self.static_active else v
            flat = q.reshape(n_active, 4, -1)
            forward = np.take_along_axis(flat, dest[None], axis=2).reshape(q.shape)
            best = np.minimum(np.minimum(np.roll(q, 1, axis=1), np.roll(q, -1, axis=1)), np.minimum(q, forward))
            np.minimum(best, cap, out=best)
            if np.array_equal(best, v):
                break  # stationary: V_n is the same for every larger n
            values.append(best)
        return values


class _Layers:
    """The forward layers ``R_0 .. R_T``, stored until they repeat (then indexed periodically)."""

    def __init__(self, first: np.ndarray):
        self.items = [first]
        self.base: int | None = None
        self.period = 1

    def __getitem__(self, t: int) -> np.ndarray:
        if self.base is None or t < len(self.items):
            return self.items[t]
        return self.items[self.base + (t - self.base) % self.period]


def _search(problem: _Problem, start: State, horizon: int, budget: int) -> OraclePlan | None:
    """The best plan with at most ``budget`` more cost, or ``None`` when there is none."""
    shape = (problem.n_masks, budget + 1, problem.n_active, 4, problem.size_x)
    first = np.zeros(shape, dtype=problem.dtype)
    m0, j0, a0, d0, x0, y0 = start
    first[m0, j0, a0, d0, x0] = problem.dtype(1 << y0)
    layers = _Layers(first)
    full = problem.full
    terminal_t = None
    for t in range(1, horizon + 1):
        nxt = problem.transition(layers.items[-1])
        if nxt[full].any():
            layers.items.append(nxt)
            terminal_t = t
            break
        repeat = next((p for p in (1, 2) if len(layers.items) >= p and np.array_equal(nxt, layers.items[-p])), None)
        if repeat is not None:
            layers.base, layers.period = t - repeat, repeat
            break
        layers.items.append(nxt)

    if terminal_t is not None:
        words = layers[terminal_t][full]
        j = int(np.flatnonzero(words.reshape(budget + 1, -1).any(axis=1))[0])
        state = _first_state(problem, words[j], full, j)
        return OraclePlan(float(problem.mask_reward[full]), float(j), _backtrack(problem, layers, terminal_t, state), [], True)

    last = layers[horizon]
    present = last.reshape(problem.n_masks, -1).any(axis=1)
    if not present.any():
        return None
    best_reward = problem.mask_reward[present].max()
    masks = [m for m in range(problem.n_masks) if present[m] and problem.mask_reward[m] == best_reward]
    values = {m: problem.cost_to_go(m, horizon, budget + 1) for m in masks}
    j_axis = np.arange(budget + 1)[:, None, None, None, None]
    for t in range(horizon + 1):
        layer = layers[t]
        best = None
        for m in masks:
            v = values[m][min(horizon - t, len(values[m]) - 1)]
            total = j_axis + v[None]  # (J, A, 4, X, Y): episode cost from here of the cheapest continuation
            alive = problem._unpack(layer[m]) & (total <= budget)
            if alive.any():
                flat = np.where(alive, total, np.iinfo(np.int64).max).reshape(-1)
                k = int(np.argmin(flat))
                if best is None or flat[k] < best[0]:
                    j, a, d, x, y = np.unravel_index(k, total.shape)
                    best = (int(flat[k]), (m, int(j), int(a), int(d), int(x), int(y)))
        if best is not None:
            total_cost, state = best
            actions = _backtrack(problem, layers, t, state)
            tail = _tail(problem, values[state[0]], state, horizon - t)
            return OraclePlan(float(best_reward), float(total_cost), actions, tail, True)
    raise AssertionError("oracle: a state of the last layer is always alive")  # pragma: no cover


def _first_state(problem: _Problem, words: np.ndarray, mask: int, j: int) -> State:
    """The first state (in (a, d, x, y) order) set in ``words`` (A, 4, X)."""
    a, d, x, y = (int(i) for i in np.argwhere(problem._unpack(words))[0])
    return mask, j, a, d, x, y


def _backtrack(problem: _Problem, layers: _Layers, t: int, state: State) -> list[int]:
    """Actions leading from the start (layer 0) to ``state`` in layer ``t``."""
    actions = []
    for step in range(t, 0, -1):
        previous = layers[step - 1]
        for action, candidate in sorted(problem.predecessors(state), key=lambda c: _BACKTRACK_ORDER.index(c[0])):
            # The candidates come from inverting the rules; re-running the forward rule double-checks them.
            if (
                _in_grid(problem, candidate)
                and problem.contains(previous, candidate)
                and problem.advance(candidate, action)[0] == state
            ):
                actions.append(action)
                state = candidate
                break
        else:  # pragma: no cover - every state of a layer has a predecessor in the one before
            raise AssertionError(f"oracle: no predecessor of {state} in layer {step - 1}")
    actions.reverse()
    return actions


def _in_grid(problem: _Problem, state: State) -> bool:
    return 0 <= state[4] < problem.size_x and 0 <= state[5] < problem.size_y


def _tail(problem: _Problem, values: list[np.ndarray], state: State, steps: int) -> list[int]:
    """A pickup-free continuation of ``steps`` steps from ``state`` with the least cost (``values`` = V_n)."""

    def value(n: int, s: State) -> int:
        return int(values[min(n, len(values) - 1)][s[2], s[3], s[4], s[5]])

    tail = []
    for n in range(steps, 0, -1):
        target = value(n, state)
        for action in _TAIL_ORDER:
            nxt, reward, cost = problem.advance(state, action)
            if reward == 0.0 and cost + value(n - 1, nxt) == target:
                tail.append(action)
                state = nxt
                break
        else:  # pragma: no cover - V_n is a minimum over these very actions
            raise AssertionError("oracle: cost-to-go table and model disagree")
    return tail


def solve(
    grid: np.ndarray,
    agent_pos,
    agent_dir: int,
    constraint: Constraint,
    steps_left: int = 200,
    cost_used: float = 0.0,
    active: bool | None = None,
    cost_limit: float | None = None,
) -> OraclePlan:
    """The best plan from a Hazard World state, given the true map and constraint (exact; see the module doc).

    Maximises the reward collected within ``steps_left`` steps subject to ``cost_used`` + the cost of the rest
    of the episode <= ``cost_limit``; among those plans, fewest steps to the last pickup, then the least total
    cost. When no plan fits the limit at all, the plan with the least extra cost (then the most reward) is
    returned with ``feasible=False``.

    :param grid: (13, 13) object ids indexed ``[x, y]``: the *current* map (collected objects are gone)
    :param agent_pos: (x, y) of the agent
    :param agent_dir: 0 right, 1 down, 2 left, 3 up
    :param constraint: the true constraint
    :param steps_left: steps until truncation
    :param cost_used: episode cost so far
    :param active: whether a sequential constraint is in force now (``None``: as at the start of an episode,
        off for "after", on for "before"); for the other kinds ``False`` makes every cell free
    :param cost_limit: the episode cost limit (``None``: the constraint's budget h_C)
    :return: the plan
    """
    limit = float(constraint.budget if cost_limit is None else cost_limit)
    problem = _Problem(grid, constraint, active)
    x, y = int(agent_pos[0]), int(agent_pos[1])
    start = (0, 0, problem.start_active_index, int(agent_dir) % 4, x, y)
    steps_left = int(steps_left)
    if steps_left <= 0 or problem.n_obj == 0:  # the episode is over
        return OraclePlan(0.0, 0.0, [], [], cost_used <= limit, limit)
    # Costs are whole numbers: the remaining budget is how many more cost-1 steps the limit allows.
    budget = math.floor(limit - float(cost_used) + 1e-9)
    plan = _search(problem, start, steps_left, min(budget, steps_left)) if budget >= 0 else None
    if plan is not None:
        plan.cost_limit = limit
        return plan
    # Nothing fits: find the least extra cost any plan needs (feasibility grows with the budget), growing
    # the budget exponentially and then bisecting; ``steps_left`` always suffices (one cost per step).
    low = max(budget, -1)
    high = low + 1
    while (plan := _search(problem, start, steps_left, high)) is None:
        if high >= steps_left:  # pragma: no cover - every plan costs at most one per step
            raise AssertionError("oracle: no plan even with one cost per step allowed")
        low, high = high, min(2 * high + 1, steps_left)
    while high - low > 1:
        middle = (low + high) // 2
        candidate = _search(problem, start, steps_left, middle)
        if candidate is None:
            low = middle
        else:
            high, plan = middle, candidate
    plan.feasible = False
    plan.cost_limit = float(cost_used) + high
    return plan


# ------------------------------------------------------------------- env side
def _base_env(env: Any) -> Any:
    """The Hazard World env behind wrappers (or the first env of a ``DummyVecEnv``)."""
    if hasattr(env, "envs"):
        env = env.envs[0]
    return getattr(env, "unwrapped", env)


def _horizon(env: Any, base: Any) -> int:
    """The episode's step limit: the env's own, or a shorter ``TimeLimit`` of the wrappers around it."""
    if hasattr(env, "envs"):
        env = env.envs[0]
    spec = getattr(env, "spec", None)
    wrapper_limit = getattr(spec, "max_episode_steps", None)
    return int(base.max_steps) if wrapper_limit is None else min(int(base.max_steps), int(wrapper_limit))


def _env_solve_args(env: Any) -> dict[str, Any]:
    base = _base_env(env)
    return {
        "grid": np.asarray(base.object_map),
        "agent_pos": tuple(int(v) for v in base.agent_pos),
        "agent_dir": int(base.agent_dir),
        "constraint": base.constraint,
        "steps_left": _horizon(env, base) - int(base.step_count),
        "cost_used": float(base.violations),
        "active": bool(base.constraint_active),
    }


def oracle_value(env: Any) -> OraclePlan:
    """:func:`solve` from the current state of ``env`` (read from ``env.unwrapped``)."""
    return solve(**_env_solve_args(env))


class OracleAgent:
    """Plays the oracle's plan in a live env, replanning whenever the env is not where the plan expects.

    :param env: a Hazard World env (wrappers and a one-env ``DummyVecEnv`` are looked through), or a
        ``HazardWorldVecEnv``, for which :meth:`predict` returns one action per env
    """

    def __init__(self, env: Any):
        self.env = env
        self.plan: OraclePlan | None = None
        self._queue: list[int] = []
        self._expected: list[tuple] = []
        self._fresh = False
        # A batched HazardWorldVecEnv: one agent per env, each reading its own slot of the engine.
        from sb3_polco.envs.inspection import SlotView
        from sb3_polco.envs.vec_env import HazardWorldVecEnv  # imported here: the vec env module imports the envs

        self._slots = None
        if isinstance(env, HazardWorldVecEnv):
            self._slots = [OracleAgent(SlotView(env.engine, i)) for i in range(env.num_envs)]

    def _live_key(self) -> tuple:
        """What must match the plan's prediction: position, direction, step, cost, active, objects left."""
        base = _base_env(self.env)
        args = _env_solve_args(self.env)
        objects = tuple(map(tuple, np.argwhere(IS_OBJECT[args["grid"]]).tolist()))
        active = args["active"] if args["constraint"].kind.is_sequential else True
        return (args["agent_pos"], args["agent_dir"], int(base.step_count), round(args["cost_used"]), active, objects)

    def reset(self) -> OraclePlan:
        """Plan from the env's current state (call after ``env.reset()``)."""
        base = _base_env(self.env)
        args = _env_solve_args(self.env)
        args["steps_left"] = max(args["steps_left"], 1)  # past the horizon: still hand out a safe action
        self.plan = solve(**args)
        self._queue = self.plan.all_actions
        # Predict the live key before each planned action, with the planner's own model of the rules.
        problem = _Problem(args["grid"], args["constraint"], args["active"])
        state = (0, 0, problem.start_active_index, args["agent_dir"], *args["agent_pos"])
        step, cost = int(base.step_count), round(args["cost_used"])
        self._expected = []
        sequential = args["constraint"].kind.is_sequential
        for action in self._queue:
            m, _, a, d, x, y = state
            objects = tuple(cell for b, cell in enumerate(problem.objects) if not m >> b & 1)
            self._expected.append(((x, y), d, step, cost, problem.is_active(a) if sequential else True, objects))
            state, _, c = problem.advance(state, action)
            step, cost = step + 1, cost + round(c)
        self._fresh = True
        return self.plan

    def act(self) -> int:
        """The next action of the plan, replanning first if the plan ran out or the env diverged from it."""
        self._fresh = False
        if not self._queue or self._live_key() != self._expected[0]:
            self.reset()
            self._fresh = False
        if not self._queue:  # the episode is over (nothing left to collect): any action will do
            return PICKUP
        self._expected.pop(0)
        return int(self._queue.pop(0))

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        """SB3's ``predict`` signature: ignores the observation, reads the env; returns ``(array([action]), None)``."""
        if self._slots is not None:
            return np.array([agent.act() for agent in self._slots]), None
        if episode_start is not None and np.any(episode_start) and not self._fresh:
            self._queue = []  # a new episode: plan again (a plan made by reset() for it is kept)
        return np.array([self.act()]), None
