"""The seen-cells memory of the relational interpreter: every remembered cell is the true current type of its cell
(checked against the env's own map while a random policy walks), and Stage 1's batched windows are the step API's."""

import numpy as np
import torch

from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.envs.constants import DIR_TO_VEC, UNSEEN, WALL
from sb3_polco.interpreter.own_cell import front_types, initial_own_cell, update_own_cell, with_own_cell
from sb3_polco.interpreter.seen_map import (
    RADIUS,
    SIZE,
    VIEW_IN_WINDOW,
    WINDOW,
    empty_map,
    paste_view,
    seen_windows,
    update_seen_map,
    window,
)


def _walk(n_envs=12, steps=120, seed=0):
    """(views, actions, maps of the truth, positions, directions) of a random walk in the real engine."""
    env = HazardWorldVecEnv("relational", n_envs, seed=seed, text_source="synthetic")
    engine = env.engine
    engine.reset_all()
    rng = np.random.default_rng(seed)
    own = initial_own_cell(n_envs)
    views, actions, truths, positions, directions = [], [], [], [], []
    for _ in range(steps):
        image, _ = engine.observe()
        view = with_own_cell(image[..., 0], own)
        views.append(view)
        truths.append(np.stack([engine.object_map(i) for i in range(n_envs)]))
        positions.append(engine.agent_pos.copy())
        directions.append(engine.agent_dir.copy())
        act = rng.integers(0, 4, n_envs)
        actions.append(act)
        engine.step(act)
        own = update_own_cell(own, act, front_types(view))
    return views, actions, truths, positions, directions


def _true_types(truth, pos, direction):
    """(SIZE, SIZE) the true types around the agent in its frame (outside the grid: wall, as the view shows)."""
    forward = DIR_TO_VEC[direction]
    right = np.array([-forward[1], forward[0]])
    out = np.full((SIZE, SIZE), WALL)
    for x in range(SIZE):
        for y in range(SIZE):
            wx, wy = pos + right * (x - RADIUS) - forward * (y - RADIUS)
            if 0 <= wx < truth.shape[0] and 0 <= wy < truth.shape[1]:
                out[x, y] = truth[wx, wy]
    return out


def test_every_remembered_cell_is_true():
    views, actions, truths, positions, directions = _walk()
    seen = paste_view(empty_map(len(views[0])), views[0])
    known_counts = []
    for t in range(len(views)):
        if t:
            seen = update_seen_map(seen, views[t], actions[t - 1], front_types(views[t - 1]))
        for i in range(len(seen)):
            true = _true_types(truths[t][i], positions[t][i], directions[t][i])
            known = seen[i].numpy() != UNSEEN
            assert np.array_equal(seen[i].numpy()[known], true[known]), (t, i)
        known_counts.append(int((window(seen) != UNSEEN).sum(dim=(1, 2)).float().mean()))
    assert known_counts[0] == 49  # the first view only
    assert known_counts[-1] > 120  # most of the 169-cell window is remembered after a walk


def test_the_windows_of_stage_1_are_the_step_apis():
    views, actions, *_ = _walk(n_envs=6, steps=60, seed=1)
    batched = seen_windows(torch.stack(views, dim=1), torch.as_tensor(np.stack(actions, axis=1)))
    seen = paste_view(empty_map(6), views[0])
    for t in range(60):
        if t:
            seen = update_seen_map(seen, views[t], actions[t - 1], front_types(views[t - 1]))
        assert torch.equal(batched[:, t].long(), window(seen))
        assert torch.equal(batched[:, t, VIEW_IN_WINDOW[0], VIEW_IN_WINDOW[1]].long(), views[t].long())
    assert batched.shape == (6, 60, WINDOW, WINDOW)


def test_an_episode_start_forgets_the_map():
    views, actions, *_ = _walk(n_envs=2, steps=20, seed=2)
    seen = paste_view(empty_map(2), views[0])
    for t in range(1, 20):
        seen = update_seen_map(seen, views[t], actions[t - 1], front_types(views[t - 1]))
    restarted = update_seen_map(seen, views[0], [0, 0], front_types(views[19]), episode_starts=[True, False])
    assert int((restarted[0] != UNSEEN).sum()) == 49
    assert int((restarted[1] != UNSEEN).sum()) > 49
