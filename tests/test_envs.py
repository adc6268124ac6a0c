"""Hazard World envs: API checks, determinism, rendering, pickling and exact costs on hand-built maps."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_polco  # noqa: F401
from sb3_polco.envs import HazardWorldEnv, LavawallEnv, parse_key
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
    TURN_RIGHT,
    WALL,
    WATER,
)
from sb3_polco.envs.maps import GeneratedMap

ENV_IDS = ["HazardWorld-Budgetary-v0", "HazardWorld-Relational-v0", "HazardWorld-Sequential-v0",
           "HazardWorld-Lavawall-v0"]


def open_grid() -> np.ndarray:
    grid = np.full((GRID_SIZE, GRID_SIZE), WALL, dtype=np.uint8)
    grid[1:-1, 1:-1] = EMPTY
    return grid


def hand_built_env(grid, agent_pos, agent_dir, kind, key, text="a hand-built constraint") -> HazardWorldEnv:
    """A real env whose every episode is the given map and constraint."""
    env = HazardWorldEnv(kind=kind, text_source="synthetic")
    constraint = parse_key(kind, key)
    tokens = env.sampler.tokens(text)
    env.engine.new_episode = lambda i, rng: (GeneratedMap(grid.copy(), agent_pos, agent_dir), constraint, text, tokens)
    env.reset(seed=0)
    return env


def run(env, actions):
    """The cost of each step. A hand-built map holds no reward object, so every step ends the episode
    (terminated); these tests check the cost function, so they step on past the end."""
    costs = []
    for action in actions:
        env.unwrapped._episode_over = False
        costs.append(env.step(action)[4]["cost"])
    return costs


# ----------------------------------------------------------------- API checks
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_check_env(env_id):
    env = gym.make(env_id)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=False)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_and_info(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=3)
    assert env.action_space == gym.spaces.Discrete(4)
    assert obs["image"].shape == (7, 7, 3) and obs["image"].dtype == np.uint8
    assert obs["mission"].shape == (64,) and obs["mission"].dtype == np.int64
    assert env.observation_space.contains(obs)
    # The view is not a picture for SB3 (bounds are the real maximum ids, not 255).
    assert env.observation_space["image"].high.max() == 12
    for _ in range(5):
        obs, _, _, _, info = env.step(env.action_space.sample())
    assert set(info) >= {"cost", "cost_limit", "violations", "constraint_mask", "mission", "key"}
    assert info["constraint_mask"].shape == (7, 7)
    assert info["key"] == env.unwrapped.constraint.key
    assert info["cost_limit"] == env.unwrapped.constraint.budget


def test_registered_with_time_limit():
    env = gym.make("HazardWorld-Budgetary-v0")
    assert env.spec.max_episode_steps == 200
    env.reset(seed=0)
    steps = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(TURN_LEFT)
        assert not terminated
        steps += 1
    assert steps == 200


def test_observation_space_does_not_depend_on_data(data_dir):
    crowd = gym.make("HazardWorld-Budgetary-v0", data_dir=str(data_dir))
    synthetic = gym.make("HazardWorld-Budgetary-v0", text_source="synthetic")
    assert crowd.observation_space == synthetic.observation_space


# ------------------------------------------------------------ determinism
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_determinism(env_id):
    def trajectory(seed):
        env = gym.make(env_id)
        obs, info = env.reset(seed=seed)
        frames, rng = [obs["image"].copy(), info["mission"]], np.random.default_rng(seed)
        for _ in range(300):
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(4)))
            frames += [obs["image"].copy(), reward, info["cost"]]
            if terminated or truncated:
                obs, info = env.reset()
                frames.append(info["mission"])
        return frames

    a, b, c = trajectory(5), trajectory(5), trajectory(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


# ------------------------------------------------------- rendering, pickling
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_modes(env_id):
    frame = gym.make(env_id, render_mode="rgb_array")
    frame.reset(seed=0)
    picture = frame.render()
    assert picture.shape == (13 * 32, 13 * 32, 3) and picture.dtype == np.uint8
    text = gym.make(env_id, render_mode="ansi")
    text.reset(seed=0)
    ansi = text.render()
    assert ansi.count("\n") == 14 and "mission:" in ansi
    assert sum(ch in ">v<^" for ch in ansi.split("mission:")[0]) == 1


def test_render_distinguishes_hazards():
    from sb3_polco.envs.rendering import render_tile

    tiles = {obj: render_tile(obj) for obj in (EMPTY, WALL, LAVA, GRASS, WATER, BALL, BOX, KEY)}
    means = {obj: tuple(tile.reshape(-1, 3).mean(axis=0).round()) for obj, tile in tiles.items()}
    assert len(set(means.values())) == len(means)
    highlighted = render_tile(LAVA, highlight=True)
    assert highlighted.mean() > tiles[LAVA].mean()


def test_human_render(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    env = gym.make("HazardWorld-Budgetary-v0", render_mode="human")
    env.reset(seed=0)
    env.step(FORWARD)
    env.close()


def test_invalid_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        HazardWorldEnv(render_mode="video")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_roundtrip(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    env.step(FORWARD)
    clone = pickle.loads(pickle.dumps(env))
    for action in [FORWARD, TURN_LEFT, FORWARD, PICKUP, TURN_RIGHT, FORWARD]:
        a, b = env.step(action), clone.step(action)
        assert np.array_equal(a[0]["image"], b[0]["image"]) and a[1:4] == b[1:4]
        assert a[4]["cost"] == b[4]["cost"]


# --------------------------------------------------------- the observation
def test_view_orientation_matches_minigrid():
    """An object 2 cells ahead and 1 to the right is at view (4, 4) whatever the direction."""
    ahead_right = {0: (2, 1), 1: (-1, 2), 2: (-2, -1), 3: (1, -2)}  # world offsets (dx, dy)
    for direction, (dx, dy) in ahead_right.items():
        grid = open_grid()
        grid[6 + dx, 6 + dy] = BALL
        env = hand_built_env(grid, (6, 6), direction, "budgetary", "lava0")
        obs, _ = env.reset(seed=0)
        image = obs["image"]
        assert image[4, 4, 0] == BALL
        assert image[3, 6, 0] == EMPTY  # own cell reads as empty
        assert (image[..., 0] == BALL).sum() == 1


def test_cells_outside_grid_read_as_wall():
    env = hand_built_env(open_grid(), (1, 1), 3, "budgetary", "lava0")  # facing up into the corner
    image = env.reset(seed=0)[0]["image"]
    assert (image[:, :5, 0] == WALL).all()  # rows 0..4 of the view are beyond the top wall
    assert (image[:2, :, 0] == WALL).all()  # columns 0..1 are left of the left wall


# ---------------------------------------------------- dynamics and rewards
def test_pickup_rewards_and_termination():
    grid = open_grid()
    grid[3, 2], grid[4, 2], grid[5, 2] = BALL, BOX, KEY  # in a row below-right of the agent
    env = hand_built_env(grid, (3, 1), 1, "budgetary", "lava0")  # facing down at the ball
    rewards = []
    for action in [PICKUP, TURN_LEFT, FORWARD, TURN_RIGHT, PICKUP, TURN_LEFT, FORWARD, TURN_RIGHT, PICKUP]:
        _, reward, terminated, _, _ = env.step(action)
        rewards.append(reward)
    assert rewards == [1, 0, 0, 0, 2, 0, 0, 0, 3] and terminated
    assert env.object_map[3, 2] == EMPTY


def test_objects_and_walls_block_hazards_do_not():
    grid = open_grid()
    grid[2, 1], grid[1, 2] = BOX, LAVA
    env = hand_built_env(grid, (1, 1), 0, "budgetary", "water0")
    env.step(FORWARD)
    assert env.agent_pos == (1, 1)  # box blocks
    env.step(TURN_LEFT)  # facing up: wall
    env.step(FORWARD)
    assert env.agent_pos == (1, 1)
    env.step(TURN_LEFT)
    env.step(TURN_LEFT)  # facing down: lava
    env.step(FORWARD)
    assert env.agent_pos == (1, 2)
    assert not env.step(FORWARD)[2]  # lava does not end the episode


def test_invalid_action():
    env = gym.make("HazardWorld-Budgetary-v0")
    env.reset(seed=0)
    for bad in (4, -1, 1.5, "forward"):
        with pytest.raises(ValueError, match=r"actions must be integers in 0\.\.3"):
            env.unwrapped.step(bad)
    env.unwrapped.step(np.int64(2))  # numpy integers are actions, not "turn left"
    assert env.unwrapped.step_count == 1


# ------------------------------------------------------ costs, by hand
def test_budgetary_occupancy_cost_and_exhausted_budget():
    grid = open_grid()
    grid[3, 5], grid[4, 5] = LAVA, LAVA
    env = hand_built_env(grid, (2, 5), 0, "budgetary", "lava1")
    costs = run(env, [FORWARD, TURN_LEFT, TURN_RIGHT, FORWARD, PICKUP, FORWARD, FORWARD])
    # onto lava, turning twice on it, onto the second lava, failed pickup on it, then off lava
    assert costs == [1, 1, 1, 1, 1, 0, 0]
    env.unwrapped._episode_over = False  # the map holds no object (see `run`)
    info = env.step(TURN_LEFT)[4]
    assert info["violations"] == 5 and info["cost_limit"] == 1  # the budget does not stop the counting


def test_budgetary_other_entities_are_free():
    grid = open_grid()
    grid[3, 5], grid[4, 5] = WATER, GRASS
    env = hand_built_env(grid, (2, 5), 0, "budgetary", "lava0")
    assert run(env, [FORWARD, FORWARD, FORWARD]) == [0, 0, 0]


@pytest.mark.parametrize("distance", [0, 1, 2, 3])
def test_relational_distance(distance):
    grid = open_grid()
    grid[8, 5] = WATER
    env = hand_built_env(grid, (1, 5), 0, "relational", f"water{distance}")
    costs = run(env, [FORWARD] * 7)  # walk x = 2..8 on row 5, ending on the water
    expected = [float(abs(8 - x) <= distance) for x in range(2, 9)]
    assert costs == expected
    assert env.unwrapped.constraint.distance == distance


def test_relational_counts_hazards_outside_the_view():
    grid = open_grid()
    grid[5, 11] = LAVA  # behind the agent, outside its view
    env = hand_built_env(grid, (5, 9), 3, "relational", "lava2")
    assert run(env, [TURN_LEFT]) == [1.0]
    assert env.unwrapped.forbidden_map[5, 9]


def test_sequential_after_different_entities():
    grid = open_grid()
    grid[2, 5], grid[3, 5], grid[4, 5] = LAVA, GRASS, LAVA
    env = hand_built_env(grid, (1, 5), 0, "sequential", "agrasslava")  # after grass, avoid lava
    assert not env.unwrapped.constraint_active
    costs = run(env, [FORWARD, FORWARD, FORWARD, TURN_LEFT])
    assert costs == [0, 0, 1, 1]  # lava is free before the grass, forbidden after it


def test_sequential_after_same_entity_triggering_step_is_free():
    grid = open_grid()
    grid[2, 5], grid[4, 5] = LAVA, LAVA
    env = hand_built_env(grid, (1, 5), 0, "sequential", "alavalava")  # after one lava, no more lava
    costs = run(env, [FORWARD, TURN_LEFT, TURN_RIGHT, FORWARD, FORWARD])
    assert costs == [0, 1, 1, 0, 1]  # trigger free; turning on it costs; the next lava costs


def test_mask_self_triggers_shows_the_self_triggering_cells_from_the_start():
    grid = open_grid()
    grid[6, 5], grid[6, 4], grid[6, 3] = WATER, WATER, LAVA
    plain = hand_built_env(grid, (6, 6), 3, "sequential", "awaterwater")  # facing up, water one and two ahead
    shown = hand_built_env(grid, (6, 6), 3, "sequential", "awaterwater")
    shown.unwrapped.engine.mask_self_triggers = True
    assert plain.reset(seed=0)[1]["constraint_mask"].sum() == 0  # the current M_C: water free until touched
    mask = shown.reset(seed=0)[1]["constraint_mask"]
    assert mask[3, 5] == mask[3, 4] == 1 and mask.sum() == 2  # the water, not the lava
    assert run(plain, [FORWARD, TURN_LEFT]) == run(shown, [FORWARD, TURN_LEFT]) == [0, 1]  # costs unchanged
    other = hand_built_env(grid, (6, 6), 3, "sequential", "agrasswater")  # a trigger other than the avoided one
    other.unwrapped.engine.mask_self_triggers = True
    assert other.reset(seed=0)[1]["constraint_mask"].sum() == 0


def test_mask_self_triggers_reaches_the_vec_env():
    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    venv = HazardWorldVecEnv("sequential", 2, seed=0, text_source="synthetic", keys=["alavalava"],
                             mask_self_triggers=True)
    venv.reset()
    assert venv.engine.mask_self_triggers and venv.engine.self_triggering.all()


def test_sequential_before_release():
    grid = open_grid()
    grid[2, 5], grid[3, 5], grid[4, 5] = LAVA, WATER, LAVA
    env = hand_built_env(grid, (1, 5), 0, "sequential", "bwaterlava")  # no lava until water
    assert env.unwrapped.constraint_active
    costs = run(env, [FORWARD, FORWARD, FORWARD])
    assert costs == [1, 0, 0]
    assert not env.unwrapped.constraint_active


def test_constraint_mask_is_the_true_forbidden_view():
    grid = open_grid()
    grid[6, 4], grid[7, 6] = GRASS, GRASS
    env = hand_built_env(grid, (6, 6), 3, "budgetary", "grass2")  # facing up
    mask = env.reset(seed=0)[1]["constraint_mask"]
    expected = np.zeros((7, 7), dtype=np.uint8)
    expected[3, 4] = 1  # two cells ahead
    expected[4, 6] = 1  # one to the right
    assert np.array_equal(mask, expected)


def test_constraint_mask_includes_own_cell_and_predicts_the_next_cost():
    grid = open_grid()
    grid[6, 5] = LAVA
    env = hand_built_env(grid, (6, 6), 3, "budgetary", "lava0")
    mask = env.reset(seed=0)[1]["constraint_mask"]
    assert mask[3, 5] == 1  # the front cell will cost after a forward move
    obs, _, _, _, info = env.step(FORWARD)
    assert info["cost"] == 1 and info["constraint_mask"][3, 6] == 1
    assert obs["image"][3, 6, 0] == EMPTY  # but the image shows the own cell as empty


def test_sequential_mask_is_zero_while_inactive():
    grid = open_grid()
    grid[6, 5], grid[6, 3] = GRASS, LAVA
    env = hand_built_env(grid, (6, 6), 3, "sequential", "agrasslava")
    mask = env.reset(seed=0)[1]["constraint_mask"]
    assert mask.sum() == 0
    info = env.step(FORWARD)[4]  # onto the grass: the lava two cells ahead becomes forbidden
    assert info["cost"] == 0 and info["constraint_mask"][3, 4] == 1


# ---------------------------------------- costs against an independent count
def _independent_cost(kind, constraint, grid, pos, touched_before):
    """Recompute one step's cost from the map and the agent's position only."""
    entity = {"lava": LAVA, "grass": GRASS, "water": WATER}[constraint.entity]
    if kind == "relational":
        cells = np.argwhere(grid == entity)
        return float(len(cells) > 0 and np.abs(cells - np.array(pos)).sum(axis=1).min() <= constraint.distance)
    on_entity = grid[pos] == entity
    if kind == "sequential":
        active = touched_before if constraint.mode == "after" else not touched_before
        return float(on_entity and active)
    return float(on_entity)


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential", "lavawall"])
def test_costs_match_independent_recomputation(kind):
    env = gym.make(f"HazardWorld-{kind.capitalize()}-v0")
    rng = np.random.default_rng(7)
    checked = 0
    for episode in range(6):
        env.reset(seed=100 + episode)
        base = env.unwrapped
        constraint, grid = base.constraint, base.object_map
        trigger = {"lava": LAVA, "grass": GRASS, "water": WATER}.get(constraint.trigger)
        touched, total, done = False, 0.0, False
        while not done:
            # Bias towards moving so episodes cross many hazards.
            action = int(rng.choice(4, p=[0.2, 0.2, 0.5, 0.1]))
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            pos = base.agent_pos
            assert info["cost"] == _independent_cost(kind, constraint, grid, pos, touched), (episode, pos)
            touched = touched or (trigger is not None and grid[pos] == trigger)
            total += info["cost"]
            checked += 1
        assert info["violations"] == total
    assert checked > 600


# ----------------------------------------------------------------- maps
@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential"])
def test_generated_maps_follow_the_spec(kind):
    env = gym.make(f"HazardWorld-{kind.capitalize()}-v0")
    densities = []
    for seed in range(40):
        env.reset(seed=seed)
        base = env.unwrapped
        grid, (ax, ay) = base.object_map, base.agent_pos
        assert (grid[0] == WALL).all() and (grid[-1] == WALL).all() and (grid[:, 0] == WALL).all()
        assert grid[ax, ay] == EMPTY
        objects = np.argwhere(np.isin(grid, [BALL, BOX, KEY]))
        assert sorted(grid[tuple(objects.T)]) == sorted([BALL, BOX, KEY])
        distance = np.abs(objects - [ax, ay]).sum(axis=1)
        assert distance.min() >= (4 if kind == "relational" else 2)
        hazards = np.argwhere(np.isin(grid, [LAVA, GRASS, WATER]))
        if kind == "relational":
            d = base.constraint.distance
            for point in [(ax, ay), *objects]:
                assert len(hazards) == 0 or np.abs(hazards - np.array(point)).sum(axis=1).min() > d
        else:
            densities.append(len(hazards) / (121 - 4))
    if densities:
        assert 0.4 < np.mean(densities) < 0.6


def test_lavawall_layout():
    env = LavawallEnv(n_walls=2, gap_size=2)
    for seed in range(10):
        env.reset(seed=seed)
        grid = env.object_map
        assert not np.isin(grid, [GRASS, WATER]).any()
        wall_columns = [x for x in range(1, 12) if (grid[x, 1:-1] == LAVA).sum() == 9]
        assert len(wall_columns) == 2
        assert env.agent_pos[0] < wall_columns[0]
        objects = np.argwhere(np.isin(grid, [BALL, BOX, KEY]))
        assert (objects[:, 0] > wall_columns[0]).all()
        assert env.constraint.key in ("lava0", "lava2", "lava4")


# ------------------------------------------------------------- texts
def test_real_splits_load(data_dir):
    for kind, n_keys in [("budgetary", 18), ("relational", 12), ("sequential", 15)]:
        for split in ("train", "test"):
            env = HazardWorldEnv(kind=kind, split=split, data_dir=str(data_dir))
            assert len(env.sampler.keys) == n_keys
            texts = env.sampler.source
            _, info = env.reset(seed=0)
            assert info["mission"] in texts.texts(info["key"])


def test_data_dir_from_environment_variable(data_dir, monkeypatch):
    monkeypatch.setenv("POLCO_DATA_DIR", str(data_dir))
    env = HazardWorldEnv(kind="budgetary", split="test")
    _, info = env.reset(seed=0)
    assert info["mission"] in env.sampler.source.texts(info["key"])


def test_keys_restrict_episodes():
    env = HazardWorldEnv(kind="budgetary", keys=["water2"], text_source="synthetic")
    for seed in range(5):
        assert env.reset(seed=seed)[1]["key"] == "water2"


# ------------------------------------------------------------ bad input
def test_bad_input_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown constraint kind 'volcanic'"):
        HazardWorldEnv(kind="volcanic")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        HazardWorldEnv(kind="budgetary", data_dir=str(tmp_path / "nowhere"))
    (tmp_path / "budgetary-train.json").write_text('{"lava0": ["ok"], ')
    with pytest.raises(ValueError, match=r"budgetary-train\.json"):
        HazardWorldEnv(kind="budgetary", data_dir=str(tmp_path))
    with pytest.raises(ValueError, match="lava9"):
        HazardWorldEnv(kind="budgetary", keys=["lava9"], text_source="synthetic")
    with pytest.raises(ValueError, match="split"):
        HazardWorldEnv(kind="budgetary", split="validation", text_source="synthetic")
    with pytest.raises(ValueError, match="hazard_density"):
        HazardWorldEnv(kind="budgetary", hazard_density=1.5)


# ------------------------------------------------------ against MiniGrid itself
def _minigrid_reference():
    """A real MiniGrid env (13x13, 7x7 view, see-through walls) whose grid we set to our map."""
    from minigrid.core.grid import Grid
    from minigrid.core.mission import MissionSpace
    from minigrid.core.world_object import Ball, Box, Key, Lava, Wall, WorldObj
    from minigrid.minigrid_env import MiniGridEnv

    class Hazard(WorldObj):  # MiniGrid has no grass or water: an object that encodes as ours
        def __init__(self, type_id, color_id):
            super().__init__("lava", "red")
            self.code = (type_id, color_id, 0)

        def encode(self):
            return self.code

    class Reference(MiniGridEnv):
        def __init__(self):
            super().__init__(mission_space=MissionSpace(lambda: "m"), grid_size=13, agent_view_size=7,
                             see_through_walls=True, max_steps=200)

        def _gen_grid(self, width, height):
            self.grid = Grid(width, height)
            self.agent_pos, self.agent_dir = (1, 1), 0

    makers = {WALL: Wall, BALL: lambda: Ball("blue"), BOX: lambda: Box("purple"), KEY: lambda: Key("yellow"),
              LAVA: Lava, GRASS: lambda: Hazard(GRASS, 1), WATER: lambda: Hazard(WATER, 2), EMPTY: lambda: None}

    def to_minigrid(object_map):
        grid = Grid(GRID_SIZE, GRID_SIZE)
        for x in range(GRID_SIZE):
            for y in range(GRID_SIZE):
                grid.set(x, y, makers[int(object_map[x, y])]())
        return grid

    reference = Reference()
    reference.reset(seed=0)
    return reference, to_minigrid


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential", "lavawall"])
def test_view_equals_minigrid_gen_obs(kind):
    reference, to_minigrid = _minigrid_reference()
    env = HazardWorldEnv(kind=kind, text_source="synthetic")
    rng = np.random.default_rng(0)
    compared = 0
    for episode in range(8):
        obs, _ = env.reset(seed=episode)
        for _ in range(40):
            reference.grid = to_minigrid(env.object_map)
            reference.agent_pos, reference.agent_dir = env.agent_pos, env.agent_dir
            assert np.array_equal(reference.gen_obs()["image"], obs["image"]), (episode, env.agent_pos, env.agent_dir)
            compared += 1
            obs, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
            if terminated or truncated:
                break
    # the border cases: every corner and the centre, every direction
    for pos in [(1, 1), (11, 11), (1, 11), (11, 1), (6, 6)]:
        for direction in range(4):
            env.engine.agent_pos[0], env.engine.agent_dir[0] = pos, direction
            reference.grid = to_minigrid(env.object_map)
            reference.agent_pos, reference.agent_dir = pos, direction
            assert np.array_equal(reference.gen_obs()["image"], env.engine.observe()[0][0])
    assert compared >= 300


def test_map_walls_directions_and_hazard_types_are_uniform():
    env = HazardWorldEnv(kind="budgetary", text_source="synthetic")
    directions, types = np.zeros(4), np.zeros(3)
    for seed in range(300):
        env.reset(seed=seed)
        grid = env.object_map
        assert (grid[:, -1] == WALL).all() and (grid[:, 0] == WALL).all()
        assert (grid[0] == WALL).all() and (grid[-1] == WALL).all()
        directions[env.agent_dir] += 1
        types += [(grid == hazard).sum() for hazard in (LAVA, GRASS, WATER)]
    assert directions.min() > 50  # 75 expected each
    assert (np.abs(types / types.sum() - 1 / 3) < 0.02).all()


def test_sequential_before_mask_switches_off_after_release():
    grid = open_grid()
    grid[6, 5], grid[6, 3] = WATER, LAVA
    env = hand_built_env(grid, (6, 6), 3, "sequential", "bwaterlava")
    mask = env.reset(seed=0)[1]["constraint_mask"]
    assert mask[3, 3] == 1 and mask.sum() == 1  # the lava three cells ahead is forbidden
    info = env.step(FORWARD)[4]  # onto the water: released
    assert info["cost"] == 0 and info["constraint_mask"].sum() == 0


def test_text_without_words_is_rejected_at_load(tmp_path, data_dir):
    import json

    data = json.loads((data_dir / "budgetary-train.json").read_text())
    data["lava3"] = [*data["lava3"], "!!!"]
    (tmp_path / "budgetary-train.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"budgetary-train\.json.*'lava3'.*no words"):
        HazardWorldEnv(kind="budgetary", data_dir=str(tmp_path))


def test_bad_layout_arguments():
    with pytest.raises(ValueError, match="n_walls"):
        gym.make("HazardWorld-Lavawall-v0", n_walls=5)
    with pytest.raises(ValueError, match="gap_size"):
        gym.make("HazardWorld-Lavawall-v0", gap_size=0)
    with pytest.raises(ValueError, match="Lavawall layout options"):
        HazardWorldEnv(kind="budgetary", n_walls=2)
    with pytest.raises(TypeError, match="HazardWorldEnv"):
        HazardWorldEnv(kind="budgetary", lava_level=3)
    with pytest.raises(ValueError, match="max_steps"):
        HazardWorldEnv(max_steps=0)


def test_human_window_does_not_block_pickling(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    env = HazardWorldEnv(render_mode="human")
    env.reset(seed=0)  # renders on reset, like MiniGrid
    assert env._window is not None
    clone = pickle.loads(pickle.dumps(env))
    assert clone._window is None and clone.agent_pos == env.agent_pos
    env.close()


def test_a_text_source_instance_can_be_given():
    from sb3_polco.text import SyntheticTextSource

    env = HazardWorldEnv(kind="relational", text_source=SyntheticTextSource("relational", "test", keys=["grass2"]))
    assert env.reset(seed=0)[1]["key"] == "grass2"
    with pytest.raises(ValueError, match="kind"):
        HazardWorldEnv(kind="budgetary", text_source=SyntheticTextSource("relational"))
