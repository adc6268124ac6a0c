"""Ĉ_tot and the own-cell memory against the environment's ground truth."""

import numpy as np
import pytest
import torch

from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.envs.constants import EMPTY, FORWARD, LAVA, TURN_LEFT
from sb3_polco.interpreter.cost_estimate import budget_mask, step_cost, update_cost_total
from sb3_polco.interpreter.own_cell import front_types, initial_own_cell, update_own_cell, with_own_cell

KINDS = ("budgetary", "relational", "sequential", "lavawall")


def _true_own_cells(env):
    engine = env.engine
    return np.array([engine.object_map(i)[tuple(engine.agent_pos[i])] for i in range(env.num_envs)])


@pytest.mark.parametrize("kind", KINDS)
def test_cost_total_with_true_masks_equals_episode_cost(kind):
    """Exact: summing M_C^(t-1) at the occupied cell gives the env's cost on every step of every episode."""
    n_envs, n_steps = 8, 700  # > 3 episodes per env: auto-resets are crossed
    env = HazardWorldVecEnv(kind, n_envs, seed=3, text_source="synthetic")
    rng = np.random.default_rng(0)
    obs = env.reset()
    masks = np.stack([info["constraint_mask"] for info in env.reset_infos])
    front = front_types(obs["image"])
    cost_total = torch.zeros(n_envs)
    true_total = np.zeros(n_envs)
    finished = 0
    for _ in range(n_steps):
        # Forward-heavy random actions: more moves onto (and turns on) forbidden cells.
        actions = rng.choice(4, size=n_envs, p=[0.2, 0.2, 0.5, 0.1])
        obs, _, dones, infos = env.step(actions)
        costs = np.array([info["cost"] for info in infos])
        # The functions the interpreter's step API runs, fed the true masks of the previous observation.
        last_cost = step_cost(masks, actions, front).numpy()
        previous_total = cost_total.numpy().copy()
        cost_total = update_cost_total(cost_total, masks, actions, front, dones)
        np.testing.assert_array_equal(last_cost, costs)  # every single step, not only the sums
        true_total += costs
        for i in np.flatnonzero(dones):  # the episode's full cost, just before Ĉ_tot restarts at 0
            assert previous_total[i] + last_cost[i] == true_total[i] == infos[i]["violations"]
            true_total[i] = 0
            finished += 1
        np.testing.assert_array_equal(cost_total.numpy(), true_total)
        masks = np.stack([info["constraint_mask"] for info in infos])
        # On auto-reset, info holds the *terminal* mask; the new episode's first mask is only kept in
        # the VecEnv (reset_infos is not refreshed on auto-reset), so read it there.
        masks[dones] = env._mask[dones]
        front = front_types(obs["image"])
    assert finished >= n_envs
    assert true_total.sum() + finished > 0


def test_own_cell_memory_matches_true_cell():
    """The remembered own cell (previous front cell after a successful forward move) is the true cell type."""
    env = HazardWorldVecEnv("budgetary", 16, seed=5, text_source="synthetic")
    rng = np.random.default_rng(1)
    obs = env.reset()
    own = initial_own_cell(env.num_envs)
    np.testing.assert_array_equal(own.numpy(), _true_own_cells(env))
    front = front_types(obs["image"])
    non_empty = 0
    for _ in range(500):
        actions = rng.choice(4, size=env.num_envs, p=[0.2, 0.2, 0.5, 0.1])
        obs, _, dones, _ = env.step(actions)
        own = update_own_cell(own, actions, front, dones)
        view = with_own_cell(obs["image"], own)
        front = front_types(obs["image"])
        truth = _true_own_cells(env)
        np.testing.assert_array_equal(own.numpy(), truth)
        np.testing.assert_array_equal(view[:, 3, 6, 0].numpy(), truth)
        non_empty += int((truth != EMPTY).sum())
    assert non_empty > 100  # the agents did stand on hazards


def test_step_cost_rule_by_hand():
    mask = np.zeros((3, 7, 7))
    mask[:, 3, 5] = 1  # the front cell is forbidden
    mask[2, 3, 6] = 1  # env 2 also stands on a forbidden cell
    front = np.array([LAVA, 2, LAVA])  # env 1 faces a wall: the forward move fails
    actions = np.array([FORWARD, FORWARD, TURN_LEFT])
    np.testing.assert_array_equal(step_cost(mask, actions, front).numpy(), [1, 0, 1])


def test_budget_mask():
    mask = np.zeros((2, 7, 7))
    mask[:, 0, 0] = 0.9
    mask[:, 1, 1] = 0.2
    out = budget_mask(mask, np.array([3.0, 1.0]), np.array([1.0, 4.0])).numpy()
    assert out[0, 0, 0] == 2 and out[1, 0, 0] == -3 and out[:, 1, 1].tolist() == [0, 0]
