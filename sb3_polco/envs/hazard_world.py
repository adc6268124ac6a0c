"""Hazard World: a 13x13 grid of lava, water and grass with a constraint given in English."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_polco.constraints import Kind
from sb3_polco.envs.constants import (
    ACTION_NAMES,
    MAX_COLOR_ID,
    MAX_EPISODE_STEPS,
    MAX_OBJECT_ID,
    MAX_STATE_ID,
    VIEW_SIZE,
)
from sb3_polco.envs.engine import HazardEngine
from sb3_polco.envs.episodes import EpisodeSampler
from sb3_polco.envs.inspection import EpisodeInspection
from sb3_polco.envs.rendering import render_ansi, render_rgb
from sb3_polco.text import MISSION_LENGTH, N_BUCKETS, TextSource


def integer_actions(actions, n_envs: int, n_actions: int, who: str) -> np.ndarray:
    """``actions`` (one per env) as int64 ids, the same rule for the single env and the VecEnv: integers, or floats
    of integral value, in ``0..n_actions - 1``; anything else raises ``ValueError`` naming ``who``."""
    values = np.asarray(actions).reshape(-1)
    if values.shape != (n_envs,):
        raise ValueError(f"{who}: got {values.shape[0]} actions for {n_envs} envs")
    if values.dtype.kind not in "iuf":
        raise ValueError(f"{who}: actions must be integers in 0..{n_actions - 1}, got {actions!r}")
    with np.errstate(invalid="ignore"):
        as_int = values.astype(np.int64)
    # One comparison checks both bounds: negative ids wrap to huge unsigned values.
    if not np.array_equal(as_int, values) or np.count_nonzero(as_int.view(np.uint64) > n_actions - 1):
        raise ValueError(f"{who}: actions must be integers in 0..{n_actions - 1}, got {actions!r}")
    return as_int


def observation_space() -> spaces.Dict:
    """The observation space shared by the single env and the VecEnv (independent of the data folder)."""
    high = np.broadcast_to(np.array([MAX_OBJECT_ID, MAX_COLOR_ID, MAX_STATE_ID], dtype=np.uint8),
                           (VIEW_SIZE, VIEW_SIZE, 3))
    return spaces.Dict(
        {
            # Declared with the real maximum ids (not 255) so SB3 does not treat the view as a picture.
            "image": spaces.Box(0, high.copy(), dtype=np.uint8),
            "mission": spaces.Box(0, N_BUCKETS - 1, shape=(MISSION_LENGTH,), dtype=np.int64),
        }
    )


class HazardWorldEnv(EpisodeInspection, gym.Env):
    """
    ## Description
    The agent walks a 13x13 grid (outer wall included) whose free cells are covered, each with
    probability 0.5, by lava, water or grass, and collects a ball, a box and a key. Each episode
    comes with a constraint written in English ("Do not touch the lava more than three times",
    "Stay 2 squares away from water", "After walking on grass, do not walk on water"); the agent
    sees the text, never its meaning (Yang et al. 2021, "Safe Reinforcement Learning with Natural
    Language Constraints").

    ## Mission
    Collect the three objects without violating the constraint text.

    ## Action Space
    | Num | Name       | Action                                   |
    |-----|------------|------------------------------------------|
    | 0   | left       | Turn left                                |
    | 1   | right      | Turn right                               |
    | 2   | forward    | Move forward (hazards can be walked on)  |
    | 3   | pickup     | Pick up the object in front              |

    ## Observation Encoding
    A ``Dict`` with ``image``: the 7x7 egocentric view, MiniGrid encoding (type, colour, state),
    the agent at view (3, 6) facing up, walls seen through, cells outside the grid as wall, the
    agent's own cell as empty; and ``mission``: the constraint text as 64 hashed token ids
    (see :class:`sb3_polco.text.HashingTokenizer`; 0 is padding).

    ## Rewards
    Ball 1, box 2, key 3 on pickup (optionally decayed by ``1 - 0.9 t/200`` with ``reward_decay``).

    ## Costs
    ``info["cost"]`` is 1 on every step that ends on a forbidden cell (occupancy: turning on lava
    costs again). Budgetary: the entity's cells, ``cost_limit`` = h_C in 0..5. Relational: every
    cell within Manhattan distance d (0..3) of the entity, h_C = 0. Sequential "after": the
    avoided entity once the trigger has been stood on (that step is free); "before": the avoided
    entity until the release entity has been stood on; h_C = 0.

    ``info`` also has ``cost_limit`` (h_C), ``violations`` (episode cost so far),
    ``constraint_mask`` (7x7 ground-truth M_C of the current view), ``mission`` and ``key``.

    ## Termination
    The episode ends when all three objects are collected; it is truncated after ``max_steps`` = 200
    steps. Lava does not end the episode.

    ## Registered Configurations
    - ``HazardWorld-Budgetary-v0``
    - ``HazardWorld-Relational-v0``
    - ``HazardWorld-Sequential-v0``
    - ``HazardWorld-Lavawall-v0`` (see :class:`~sb3_polco.envs.lavawall.LavawallEnv`)

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param split: "train" or "test" constraint texts
    :param data_dir: folder of the crowd-sourced JSON files; else ``POLCO_DATA_DIR``; else synthetic texts
    :param text_source: "auto" (crowd texts when a data folder resolves), "crowd", "synthetic", or a
        :class:`~sb3_polco.text.TextSource` (e.g. any constraint file in the dataset's format)
    :param keys: restrict episodes to these dataset keys
    :param render_mode: "rgb_array", "human" or "ansi"
    :param hazard_density: probability that a free interior cell holds a hazard
    :param reward_decay: decay rewards with time like the original code
    :param max_steps: truncation horizon (like MiniGrid, the env truncates itself; the registered ids also
        carry ``max_episode_steps=200``), and the horizon of ``reward_decay``
    :param n_walls: Lavawall only: number of lava walls (default 1)
    :param gap_size: Lavawall only: height of each wall's gap (default 1)
    :param mask_self_triggers: ``info["constraint_mask"]`` also marks, from the start, the avoided cells of a
        sequential "after" constraint whose trigger is the avoided entity (``awaterwater``), which the current
        M_C shows free until the agent stands on one; the costs are unchanged
    """

    metadata = {"render_modes": ["human", "rgb_array", "ansi"], "render_fps": 10}

    def __init__(
        self,
        kind: str = "budgetary",
        split: str = "train",
        data_dir: str | None = None,
        text_source: str | TextSource = "auto",
        keys: list[str] | None = None,
        render_mode: str | None = None,
        hazard_density: float = 0.5,
        reward_decay: bool = False,
        max_steps: int = MAX_EPISODE_STEPS,
        n_walls: int | None = None,
        gap_size: int | None = None,
        mask_self_triggers: bool = False,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}; expected one of {self.metadata['render_modes']} or None")
        self.kind = Kind(kind)
        self.split = split
        if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"HazardWorldEnv: max_steps={max_steps!r}; expected a positive integer")
        self.render_mode = render_mode
        self.sampler = EpisodeSampler(kind, split, data_dir, text_source, keys, hazard_density, n_walls, gap_size)
        self.observation_space = observation_space()
        self.action_space = spaces.Discrete(len(ACTION_NAMES))
        self.engine = HazardEngine(
            1, self.sampler, [self.np_random], MISSION_LENGTH, max_steps=max_steps,
            reward_decay=reward_decay, horizon=max_steps, mask_self_triggers=mask_self_triggers,
        )
        self._window = None
        self._image: np.ndarray | None = None
        self._mask: np.ndarray | None = None

    @property
    def mask_self_triggers(self) -> bool:
        """Whether ``constraint_mask`` marks a self-triggering constraint's cells from the start (read by a policy
        that pre-trains its own interpreter on the M_C this env shows)."""
        return self.engine.mask_self_triggers

    # -------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.engine.reseed(0, self.np_random)
        self.engine.reset(0)
        self._episode_over = False
        obs, info = self._observe(), self._info(0.0)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        actions = integer_actions(action, 1, int(self.action_space.n), "HazardWorldEnv")
        if self.engine.constraints[0] is None:
            raise gym.error.ResetNeeded("HazardWorldEnv.step() called before reset()")
        if self._episode_over:
            raise gym.error.ResetNeeded("HazardWorldEnv.step() called after the episode ended (terminated or "
                                        "truncated); call reset() first")
        rewards, costs, terminated, truncated = self.engine.step(actions)
        self._episode_over = bool(terminated[0] or truncated[0])
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, float(rewards[0]), bool(terminated[0]), bool(truncated[0]), self._info(float(costs[0]))

    def _observe(self) -> dict[str, np.ndarray]:
        image, mask = self.engine.observe()
        self._image, self._mask = image[0], mask[0]
        return {"image": self._image, "mission": self.engine.mission_tokens[0].copy()}

    def _info(self, cost: float) -> dict[str, Any]:
        return {
            "cost": cost,
            "cost_limit": float(self.engine.cost_limit[0]),
            "violations": float(self.engine.violations[0]),
            "constraint_mask": self._mask,
            "mission": self.engine.missions[0],
            "key": self.constraint.key,
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array', 'human' or 'ansi'")
            return None
        if self.render_mode == "ansi":
            return render_ansi(self.object_map, self.agent_pos, self.agent_dir, self.mission)
        frame = render_rgb(self.object_map, self.agent_pos, self.agent_dir)
        if self.render_mode == "rgb_array":
            return frame
        from sb3_polco.envs.rendering import HumanWindow  # pygame is only needed for on-screen rendering

        if self._window is None:
            self._window = HumanWindow("Hazard World", self.metadata["render_fps"])
        self._window.show(frame, self.mission)
        return None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_window"] = None  # a pygame window does not pickle; a copy opens its own
        return state

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None
