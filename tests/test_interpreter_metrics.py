"""AUC, the rule-based baseline's masks, and the sequential constraint's switch on hand-built episodes."""

import itertools

import numpy as np
import pytest

from sb3_polco.constraints import Constraint, parse_key
from sb3_polco.envs.constants import EMPTY, FORWARD, GRASS, LAVA, TURN_LEFT, TURN_RIGHT, WALL, WATER
from sb3_polco.envs.engine import HazardEngine
from sb3_polco.envs.maps import GeneratedMap
from sb3_polco.interpreter.dataset import collect_rollouts
from sb3_polco.interpreter.metrics import cell_accuracy, roc_auc
from sb3_polco.interpreter.rule_masks import crop_views, rule_based_masks, sequential_active
from sb3_polco.text import HashingTokenizer, SyntheticTextSource


def test_auc_hand_computed():
    # 4 pos/neg pairs: (0.35 > 0.1) (0.35 < 0.4) (0.8 > 0.1) (0.8 > 0.4) -> 3/4
    assert roc_auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == 0.75
    # with a tie: positives {0.5, 0.9}, negatives {0.5, 0.2}: 0.5 (tie) + 1 + 1 + 1 = 3.5 / 4
    assert roc_auc([0.5, 0.5, 0.2, 0.9], [1, 0, 0, 1]) == 0.875
    assert roc_auc([0.3, 0.3, 0.3], [1, 0, 1]) == 0.5  # all tied
    assert roc_auc([1, 2, 3], [0, 1, 1]) == 1.0 and roc_auc([3, 2, 1], [0, 1, 1]) == 0.0
    assert np.isnan(roc_auc([1, 2], [1, 1]))


def test_auc_matches_pairwise_definition():
    rng = np.random.default_rng(0)
    scores = rng.integers(0, 6, 300) / 5  # many ties
    labels = rng.random(300) < 0.3
    pos, neg = scores[labels], scores[~labels]
    pairwise = np.mean([1.0 if p > n else 0.5 if p == n else 0.0 for p, n in itertools.product(pos, neg)])
    assert roc_auc(scores, labels) == pytest.approx(pairwise, abs=1e-12)
    assert cell_accuracy([0.2, 0.7, 0.5], [0, 1, 1]) == pytest.approx(2 / 3)


def _open_map():
    grid = np.full((13, 13), EMPTY, dtype=np.uint8)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = WALL
    return grid


def test_rule_mask_relational_on_hand_built_map():
    grid = _open_map()
    grid[5, 5] = LAVA  # 3 cells ahead of the agent
    grid[9, 5] = LAVA  # outside the view (4 cells to the right), but its neighbour (8, 5) is inside
    grid[5, 3] = WATER
    # Agent at (5, 8) facing up (direction 3): view x = 3 + (x - 5), view y = y - 2.
    mask = rule_based_masks([Constraint("relational", "lava", distance=1)], grid[None], np.array([[[5, 8]]]), np.array([[3]]))[
        0, 0
    ]
    expected = np.zeros((7, 7), dtype=np.uint8)
    for x, y in [(5, 5), (4, 5), (6, 5), (5, 4), (5, 6), (8, 5)]:
        expected[3 + x - 5, y - 2] = 1
    np.testing.assert_array_equal(mask, expected)
    # Budgetary (d = 0): only the lava cell in view; facing right (direction 0) from (2, 5): view x = 3 + (y - 5)
    # ... and view y = 6 - (x - 2), so (5, 5) -> (3, 3).
    mask = rule_based_masks([Constraint("budgetary", "lava", budget=2)], grid[None], np.array([[[2, 5]]]), np.array([[0]]))[
        0, 0
    ]
    assert mask.sum() == 1 and mask[3, 3] == 1
    # Cells outside the grid are walls in the view (fill), never forbidden.
    crop = crop_views(grid[None], np.array([[[1, 1]]]), np.array([[3]]), fill=WALL)[0, 0]
    assert crop[3, 6] == EMPTY and crop[0, 0] == WALL


def test_rule_mask_sequential_follows_predicted_trigger():
    grid = _open_map()
    grid[5, 6] = GRASS
    grid[5, 4] = LAVA
    positions = np.array([[[5, 8], [5, 7], [5, 6], [5, 6], [5, 5]]])  # reaches the grass at t = 2
    directions = np.full((1, 5), 3)
    after = Constraint("sequential", "lava", trigger="grass", mode="after")
    before = Constraint("sequential", "lava", trigger="grass", mode="before")
    np.testing.assert_array_equal(sequential_active(grid[None], positions, [after])[0], [0, 0, 1, 1, 1])
    np.testing.assert_array_equal(sequential_active(grid[None], positions, [before])[0], [1, 1, 0, 0, 0])
    masks = rule_based_masks([after], grid[None], positions, directions)[0]
    assert masks[:2].sum() == 0 and masks[2:].sum(axis=(1, 2)).tolist() == [1, 1, 1]
    wrong = Constraint("sequential", "lava", trigger="water", mode="after")  # a wrong prediction never switches
    assert rule_based_masks([wrong], grid[None], positions, directions).sum() == 0


@pytest.mark.parametrize("kind", ["budgetary", "relational", "sequential", "lavawall"])
def test_rule_masks_with_true_constraints_reproduce_env_masks(kind):
    data = collect_rollouts(kind, SyntheticTextSource(kind), 40, 120, seed=1, record_states=True)
    masks = rule_based_masks([parse_key(kind, k) for k in data.keys], data.grids, data.positions, data.directions)
    np.testing.assert_array_equal(masks[data.valid], data.masks[data.valid])
    assert data.masks.sum() > 0


class _OneEpisode:
    def __init__(self, layout, constraint):
        self.layout, self.constraint = layout, constraint

    def __call__(self, i, rng):
        return self.layout, self.constraint, "text", HashingTokenizer().encode("after grass avoid lava")


def test_sequential_switch_on_hand_built_engine_episode():
    """The env's ground-truth state machine: M_C is all zero until the agent stands on the trigger, and the
    step onto the trigger is free; the own-cell memory sees the trigger exactly when the env switches."""
    from sb3_polco.interpreter.own_cell import front_types, initial_own_cell, update_own_cell

    grid = _open_map()
    grid[5, 6], grid[5, 4], grid[6, 4] = GRASS, LAVA, LAVA
    layout = GeneratedMap(grid, (5, 7), 3)  # facing up, grass just ahead
    engine = HazardEngine(
        1, _OneEpisode(layout, Constraint("sequential", "lava", trigger="grass", mode="after")), [np.random.default_rng(0)], 64
    )
    engine.reset_all()
    own = initial_own_cell(1)
    image, mask = engine.observe()
    assert mask.sum() == 0
    costs, sums, owns = [], [], []
    for action in [TURN_LEFT, TURN_RIGHT, FORWARD, TURN_LEFT, TURN_RIGHT, FORWARD, FORWARD, TURN_LEFT]:
        front = front_types(image[..., 0])
        _, cost, _, _ = engine.step(np.array([action]))
        own = update_own_cell(own, np.array([action]), front)
        image, mask = engine.observe()
        costs.append(float(cost[0]))
        sums.append(int(mask.sum()))
        owns.append(int(own[0]))
    # t=3 steps onto grass (free), then the two lava cells are forbidden; t=7 steps onto lava (5, 4): cost,
    # and turning on it costs again.
    assert owns == [EMPTY, EMPTY, GRASS, GRASS, GRASS, EMPTY, LAVA, LAVA]
    assert sums[:2] == [0, 0] and all(s >= 1 for s in sums[2:])
    assert costs == [0, 0, 0, 0, 0, 0, 1, 1]
