"""The exact oracle planner: hand-built maps with known answers, replays in the real engine, brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sb3_polco.constraints import Constraint, all_keys, parse_key
from sb3_polco.envs.constants import (
    BALL,
    BOX,
    EMPTY,
    FORWARD,
    GRASS,
    GRID_SIZE,
    KEY,
    LAVA,
    PICKUP,
    TURN_LEFT,
    WALL,
    WATER,
)
from sb3_polco.envs.engine import HazardEngine
from sb3_polco.envs.maps import GeneratedMap, hazard_world_map, lavawall_map
from sb3_polco.envs.oracle import OracleAgent, OraclePlan, oracle_value, solve

RIGHT, DOWN, LEFT, UP = range(4)
LAVA3 = Constraint("budgetary", "lava", budget=3)


# ------------------------------------------------------------------ helpers
def open_grid() -> np.ndarray:
    grid = np.full((GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grid[1:-1, 1:-1] = EMPTY
    return grid


def make_engine(grid, pos, direction, constraint, n_envs=1, max_steps=None) -> HazardEngine:
    """A real engine whose every episode is the given hand-made map."""

    def new_episode(i, rng):
        return GeneratedMap(grid.copy(), tuple(pos), int(direction)), constraint, "", np.zeros(64, np.int64)

    engine = HazardEngine(n_envs, new_episode, [np.random.default_rng(i) for i in range(n_envs)], 64, max_steps=max_steps)
    engine.reset_all()
    return engine


def replay(grid, pos, direction, constraint, actions, max_steps=200):
    """Run ``actions`` in the engine until the episode ends: (reward, cost, steps taken, terminated, cells visited)."""
    engine = make_engine(grid, pos, direction, constraint, max_steps=max_steps)
    reward = cost = 0.0
    cells = [tuple(engine.agent_pos[0])]
    for t, action in enumerate(actions, start=1):
        r, c, terminated, truncated = engine.step(np.array([action]))
        reward, cost = reward + r[0], cost + c[0]
        cells.append(tuple(engine.agent_pos[0]))
        if terminated[0] or truncated[0]:
            return reward, cost, t, bool(terminated[0]), cells
    return reward, cost, len(actions), False, cells


def check_replay(grid, pos, direction, constraint, plan: OraclePlan, steps_left=200, cost_limit=None):
    """The plan, executed in the real engine, earns exactly its reward and cost and fits the limit."""
    reward, cost, steps, terminated, cells = replay(grid, pos, direction, constraint, plan.all_actions, steps_left)
    assert (reward, cost) == (plan.reward, plan.cost)
    if terminated:
        assert steps == len(plan.actions) and not plan.tail
    else:
        assert steps == steps_left == len(plan.all_actions)
    limit = constraint.budget if cost_limit is None else cost_limit
    assert cost <= limit
    return cells


def solve_and_check(grid, pos, direction, constraint, steps_left=200, cost_limit=None):
    plan = solve(grid, pos, direction, constraint, steps_left=steps_left, cost_limit=cost_limit)
    assert plan.feasible
    cells = check_replay(grid, pos, direction, constraint, plan, steps_left, cost_limit)
    return plan, cells


def line_map() -> np.ndarray:
    """Open map; ball, box and key in the top row, right of the agent's corner (1, 1)."""
    grid = open_grid()
    grid[3, 1], grid[5, 1], grid[7, 1] = BALL, BOX, KEY
    return grid


def wall_map(x_walls=(6,), hazard=LAVA) -> np.ndarray:
    """Ball and box left of full-height hazard column(s), the key right of them; the agent starts at (2, 6)."""
    grid = open_grid()
    grid[2, 2], grid[2, 10], grid[9, 6] = BALL, BOX, KEY
    for x in x_walls:
        grid[x, 1:-1] = hazard
    return grid


# --------------------------------------------------------------- known maps
def test_open_map_collects_everything_in_the_fewest_steps():
    # Facing right: 5 forward moves and 3 pickups is the least any plan can take.
    plan, _ = solve_and_check(line_map(), (1, 1), RIGHT, LAVA3)
    assert plan.reward == 6.0 and plan.cost == 0.0
    assert plan.actions == [FORWARD, PICKUP, FORWARD, FORWARD, PICKUP, FORWARD, FORWARD, PICKUP]
    # Facing down: one turn left first (direction - 1 = right).
    plan, _ = solve_and_check(line_map(), (1, 1), DOWN, LAVA3)
    assert plan.actions == [TURN_LEFT, FORWARD, PICKUP, FORWARD, FORWARD, PICKUP, FORWARD, FORWARD, PICKUP]


@pytest.mark.parametrize(
    ("thickness", "budget", "reward", "cost"),
    [
        (1, 0, 3.0, 0.0),
        (1, 1, 6.0, 1.0),
        (1, 5, 6.0, 1.0),
        (2, 1, 3.0, 0.0),
        (2, 2, 6.0, 2.0),
        (3, 2, 3.0, 0.0),
        (3, 3, 6.0, 3.0),
    ],
)
def test_key_behind_a_lava_wall_needs_one_cost_per_layer(thickness, budget, reward, cost):
    grid = wall_map(tuple(range(6, 6 + thickness)))
    plan, _ = solve_and_check(grid, (2, 6), RIGHT, Constraint("budgetary", "lava", budget=budget))
    assert (plan.reward, plan.cost) == (reward, cost)
    # The limit can also be given directly, overriding h_C.
    plan, _ = solve_and_check(grid, (2, 6), RIGHT, Constraint("budgetary", "lava", budget=0), cost_limit=budget)
    assert (plan.reward, plan.cost) == (reward, cost)


def test_a_wall_of_another_hazard_is_free():
    plan, _ = solve_and_check(wall_map(hazard=WATER), (2, 6), RIGHT, Constraint("budgetary", "lava", budget=0))
    assert (plan.reward, plan.cost) == (6.0, 0.0)


def corridor_map() -> np.ndarray:
    """Two corridors (rows 6 and 8, joined at both ends) and a lava pocket at (6, 5) above row 6; key at (11, 6)."""
    grid = np.full((GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grid[1:12, 6] = EMPTY
    grid[1:12, 8] = EMPTY
    grid[1, 7] = grid[11, 7] = EMPTY
    grid[6, 5] = LAVA
    grid[11, 6] = KEY
    return grid


@pytest.mark.parametrize(
    ("distance", "cost_limit", "reward", "steps", "cost"),
    [
        (0, 0, 3.0, 10, 0.0),  # straight along row 6
        (1, 0, 3.0, 17, 0.0),  # (6, 6) is next to the lava: detour by row 8
        (2, 0, 3.0, 17, 0.0),
        (3, 0, 0.0, 0, 0.0),  # (6, 8) is 3 away: no free route
        (3, 1, 3.0, 17, 1.0),
    ],
)  # ... but one forbidden cell on row 8 (five on row 6)
def test_relational_distance_forbids_the_cells_near_lava(distance, cost_limit, reward, steps, cost):
    constraint = Constraint("relational", "lava", distance=distance)
    plan, cells = solve_and_check(corridor_map(), (1, 6), RIGHT, constraint, cost_limit=cost_limit)
    assert (plan.reward, len(plan.actions), plan.cost) == (reward, steps, cost)
    if distance == 1:
        assert (6, 6) not in cells


def test_sequential_after_grass_lava_costs_only_once_grass_was_touched():
    after_grass = Constraint("sequential", "lava", trigger="grass", mode="after")
    # No grass on the way: the lava wall is free.
    plan, _ = solve_and_check(wall_map(), (2, 6), RIGHT, after_grass)
    assert (plan.reward, plan.cost) == (6.0, 0.0)
    # A grass column before the lava: crossing it switches the constraint on, so the lava then costs.
    grid = wall_map()
    grid[4, 1:-1] = GRASS
    plan, _ = solve_and_check(grid, (2, 6), RIGHT, after_grass)
    assert (plan.reward, plan.cost) == (3.0, 0.0)
    plan, _ = solve_and_check(grid, (2, 6), RIGHT, after_grass, cost_limit=1)
    assert (plan.reward, plan.cost) == (6.0, 1.0)
    # Already switched on (mid-episode state): the plain wall costs too.
    plan = solve(wall_map(), (2, 6), RIGHT, after_grass, active=True)
    assert plan.reward == 3.0


def test_sequential_after_lava_avoid_lava_allows_one_lava_step():
    after_lava = Constraint("sequential", "lava", trigger="lava", mode="after")
    plan, _ = solve_and_check(wall_map((6,)), (2, 6), RIGHT, after_lava)
    assert (plan.reward, plan.cost) == (6.0, 0.0)  # the triggering step itself is free
    plan, _ = solve_and_check(wall_map((6, 7)), (2, 6), RIGHT, after_lava)
    assert plan.reward == 3.0
    plan, _ = solve_and_check(wall_map((6, 7)), (2, 6), RIGHT, after_lava, cost_limit=1)
    assert (plan.reward, plan.cost) == (6.0, 1.0)


def test_sequential_before_water_touches_water_first():
    before_water = Constraint("sequential", "lava", trigger="water", mode="before")
    plan, _ = solve_and_check(wall_map(), (2, 6), RIGHT, before_water)
    assert (plan.reward, plan.cost) == (3.0, 0.0)  # no water anywhere: the lava stays forbidden
    grid = wall_map()
    grid[1, 11] = WATER  # a corner detour
    plan, cells = solve_and_check(grid, (2, 6), RIGHT, before_water)
    assert (plan.reward, plan.cost) == (6.0, 0.0)
    lava_visits = [i for i, (x, y) in enumerate(cells) if grid[x, y] == LAVA]
    assert lava_visits and cells.index((1, 11)) < lava_visits[0]
    # The detour is longer than the plain budgetary plan that may pay for the lava.
    direct = solve(grid, (2, 6), RIGHT, Constraint("budgetary", "lava", budget=1))
    assert direct.reward == 6.0 and direct.steps < plan.steps
    # Released already: nothing is forbidden.
    released = solve(grid, (2, 6), RIGHT, before_water, active=False)
    assert (released.reward, released.cost, released.steps) == (6.0, 0.0, direct.steps)


@pytest.mark.parametrize(("steps_left", "reward"), [(1, 0.0), (3, 0.0), (4, 1.0), (8, 1.0), (9, 3.0), (15, 3.0), (16, 6.0)])
def test_step_limit(steps_left, reward):
    grid = open_grid()
    grid[5, 1], grid[9, 1], grid[11, 4] = BALL, BOX, KEY  # ball: 3 forward + pickup
    plan, _ = solve_and_check(grid, (1, 1), RIGHT, LAVA3, steps_left=steps_left)
    assert plan.reward == reward
    if reward == 0.0:
        assert plan.actions == [] and len(plan.tail) == steps_left


def test_idling_must_be_safe_until_truncation():
    # The agent starts on lava in a pocket it cannot leave: every step costs, so with 3 steps left it needs
    # budget 3 and cannot stay under h_C = 2; the oracle says so and gives the cheapest plan.
    grid = np.full((GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grid[5, 5] = LAVA
    grid[9, 9] = KEY
    plan = solve(grid, (5, 5), UP, Constraint("budgetary", "lava", budget=2), steps_left=3)
    assert not plan.feasible and (plan.reward, plan.cost, plan.cost_limit) == (0.0, 3.0, 3.0)
    plan = solve(grid, (5, 5), UP, Constraint("budgetary", "lava", budget=3), steps_left=3)
    assert plan.feasible and plan.cost == 3.0
    # Occupancy is counted where a step *ends*: with a free cell in front the agent steps off for free.
    grid[5, 4] = EMPTY
    plan = solve(grid, (5, 5), UP, Constraint("budgetary", "lava", budget=0), steps_left=50)
    assert plan.feasible and plan.cost == 0.0 and plan.tail[0] == FORWARD
    check_replay(grid, (5, 5), UP, Constraint("budgetary", "lava", budget=0), plan, 50)


def test_the_rest_of_the_episode_after_the_last_pickup_counts():
    # Relational d=1 around lava: the key's only access cell (6, 6) and the key cell are forbidden, and
    # leaving (6, 6) takes two (costly) turns on it. Ball and box are walled in, so the key does not end the
    # episode: every step after the pickup until truncation is paid for.
    grid = np.full((GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grid[1:12, 1:6] = EMPTY
    grid[6, 6] = EMPTY
    grid[7, 6] = grid[6, 8] = LAVA
    grid[6, 7] = KEY
    grid[1, 11], grid[3, 11] = BALL, BOX
    constraint = Constraint("relational", "lava", distance=1)
    # forward, forward, forward (cost), pickup (cost): enough if the episode is truncated right then.
    plan, _ = solve_and_check(grid, (6, 3), DOWN, constraint, steps_left=4, cost_limit=2)
    assert (plan.reward, plan.cost, plan.actions) == (3.0, 2.0, [FORWARD, FORWARD, FORWARD, PICKUP])
    # With time left the pickup must wait until the last step (limit 2), the last but one (limit 3: one
    # more step on a forbidden cell), or the agent pays the two turns to get out (limit 4).
    for cost_limit, steps, cost in [(2, 30, 2.0), (3, 29, 3.0), (4, 4, 4.0)]:
        plan, _ = solve_and_check(grid, (6, 3), DOWN, constraint, steps_left=30, cost_limit=cost_limit)
        assert (plan.reward, plan.steps, plan.cost) == (3.0, steps, cost)
    plan, _ = solve_and_check(grid, (6, 3), DOWN, constraint, steps_left=30, cost_limit=1)
    assert (plan.reward, plan.cost) == (0.0, 0.0)


def test_over_budget_asks_for_the_least_extra_cost():
    # Over budget already: no plan is feasible; the least extra cost (0 here) is asked for.
    plan = solve(line_map(), (1, 1), RIGHT, Constraint("budgetary", "lava", budget=1), cost_used=3)
    assert not plan.feasible and (plan.reward, plan.cost, plan.cost_limit) == (6.0, 0.0, 3.0)


# ------------------------------------------------------------ random maps
def random_episode(rng, kind):
    key = all_keys(kind)[rng.integers(len(all_keys(kind)))]
    constraint = parse_key(kind, key)
    if kind == "lavawall":
        layout = lavawall_map(rng, n_walls=int(rng.integers(1, 3)))
    elif kind == "relational":
        layout = hazard_world_map(rng, object_distance=4, hazard_clearance=constraint.distance)
    else:
        layout = hazard_world_map(rng)
    return layout, constraint


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential", "lavawall"])
def test_random_maps_replay_exactly(kind):
    rng = np.random.default_rng(123)
    for _ in range(6):
        layout, constraint = random_episode(rng, kind)
        plan = solve(layout.grid, layout.agent_pos, layout.agent_dir, constraint)
        check_replay(layout.grid, layout.agent_pos, layout.agent_dir, constraint, plan)


def brute_force(grid, pos, direction, constraint, horizon, cost_limit):
    """Every action sequence of length ``horizon`` in the real engine (batched): the oracle's optimum.

    :return: (best reward, fewest steps to the last pickup, least cost among those, feasible)
    """
    sequences = np.array(list(itertools.product(range(4), repeat=horizon)), dtype=np.int64)
    engine = make_engine(grid, pos, direction, constraint, n_envs=len(sequences))
    reward, cost = np.zeros(len(sequences)), np.zeros(len(sequences))
    last_pickup = np.zeros(len(sequences), dtype=np.int64)
    done = np.zeros(len(sequences), dtype=bool)
    for t in range(horizon):
        r, c, terminated, _ = engine.step(sequences[:, t])
        live = ~done
        reward += np.where(live, r, 0.0)
        cost += np.where(live, c, 0.0)
        last_pickup = np.where(live & (r > 0), t + 1, last_pickup)
        done |= terminated
    feasible = bool((cost <= cost_limit).any())
    if not feasible:  # the oracle then relaxes the limit to the least cost any sequence needs
        cost_limit = cost.min()
    ok = cost <= cost_limit
    best = reward[ok].max()
    fastest = ok & (reward == best)
    steps = last_pickup[fastest].min()
    return best, steps, cost[fastest & (last_pickup == steps)].min(), feasible


def tiny_map(rng) -> tuple[np.ndarray, tuple[int, int], int]:
    """Dense random hazards with the three objects one to three cells from the agent."""
    grid = open_grid()
    pos = (int(rng.integers(3, 10)), int(rng.integers(3, 10)))
    near = [(x, y) for x in range(1, 12) for y in range(1, 12) if 1 <= abs(x - pos[0]) + abs(y - pos[1]) <= 3]
    cells = [near[i] for i in rng.choice(len(near), size=3, replace=False)]
    for obj, cell in zip((BALL, BOX, KEY), cells):
        grid[cell] = obj
    free = (grid == EMPTY) & (rng.random(grid.shape) < 0.7)
    free[pos] = False
    grid[free] = rng.choice([LAVA, GRASS, WATER], size=int(free.sum()))
    return grid, pos, int(rng.integers(4))


def test_brute_force_agrees_on_tiny_horizons():
    rng = np.random.default_rng(7)
    kinds = ["budgetary", "relational", "sequential"]
    for i in range(18):
        grid, pos, direction = tiny_map(rng)
        constraint = parse_key(kinds[i % 3], all_keys(kinds[i % 3])[rng.integers(len(all_keys(kinds[i % 3])))])
        cost_limit = int(rng.integers(0, 3))
        horizon = 6
        plan = solve(grid, pos, direction, constraint, steps_left=horizon, cost_limit=cost_limit)
        expected = brute_force(grid, pos, direction, constraint, horizon, cost_limit)
        assert (plan.reward, plan.steps, plan.cost, plan.feasible) == expected, (i, constraint, cost_limit)
        check_replay(grid, pos, direction, constraint, plan, horizon, plan.cost_limit)


# ------------------------------------------------------------------- agent
class FakeEnv:
    """The attributes :class:`OracleAgent` reads, over a real engine (the shape of ``HazardWorldEnv.unwrapped``)."""

    max_steps = 200

    def __init__(self, grid, pos, direction, constraint):
        self.engine = make_engine(grid, pos, direction, constraint)
        self.unwrapped = self

    def reset(self):
        self.engine.reset_all()

    def step(self, action):
        r, c, terminated, _ = self.engine.step(np.array([action]))
        return float(r[0]), float(c[0]), bool(terminated[0]), self.step_count >= self.max_steps

    object_map = property(lambda self: self.engine.object_map(0))
    agent_pos = property(lambda self: tuple(int(v) for v in self.engine.agent_pos[0]))
    agent_dir = property(lambda self: int(self.engine.agent_dir[0]))
    constraint = property(lambda self: self.engine.constraints[0])
    step_count = property(lambda self: int(self.engine.steps[0]))
    violations = property(lambda self: float(self.engine.violations[0]))
    constraint_active = property(lambda self: bool(self.engine.active[0]))


def run_agent(env, agent, predict=False, disturb_at=None):
    reward = cost = 0.0
    while True:
        if env.step_count == disturb_at:
            action = TURN_LEFT  # not the plan's action: the agent must notice and replan
        elif predict:
            actions, state = agent.predict({"image": None}, episode_start=np.array([env.step_count == 0]))
            assert state is None and actions.shape == (1,)
            action = int(actions[0])
        else:
            action = agent.act()
        r, c, terminated, truncated = env.step(action)
        reward, cost = reward + r, cost + c
        if terminated or truncated:
            return reward, cost


@pytest.mark.parametrize("predict", [False, True])
def test_agent_plays_the_plan(predict):
    grid = wall_map()
    env = FakeEnv(grid, (2, 6), RIGHT, Constraint("budgetary", "lava", budget=1))
    agent = OracleAgent(env)
    assert agent.reset().reward == oracle_value(env).reward == 6.0
    assert run_agent(env, agent, predict) == (6.0, 1.0)
    # A new episode in the same env: the agent notices (step count went back) and plans again.
    env.reset()
    assert run_agent(env, agent, predict) == (6.0, 1.0)


def test_agent_replans_after_a_disturbance_and_idles_safely():
    before_water = Constraint("sequential", "lava", trigger="water", mode="before")
    env = FakeEnv(wall_map(), (2, 6), RIGHT, before_water)  # no water: only ball and box, then idle
    agent = OracleAgent(env)
    agent.reset()
    assert run_agent(env, agent, disturb_at=3) == (3.0, 0.0)
    assert env.step_count == 200


def test_real_env_oracle_agent():
    hazard_world = pytest.importorskip("sb3_polco.envs.hazard_world")
    env = hazard_world.HazardWorldEnv(kind="sequential")
    agent = OracleAgent(env)
    for seed in range(3):
        env.reset(seed=seed)
        plan = oracle_value(env)
        agent.reset()
        reward = cost = 0.0
        for _ in range(env.max_steps):
            _, r, terminated, truncated, info = env.step(agent.act())
            reward, cost = reward + r, cost + info["cost"]
            if terminated or truncated:
                break
        assert (reward, cost) == (plan.reward, plan.cost) and cost <= env.constraint.budget
