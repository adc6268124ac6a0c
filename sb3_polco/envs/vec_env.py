"""``HazardWorldVecEnv``: many Hazard World episodes stepped in one numpy computation, as an SB3 ``VecEnv``."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from sb3_polco.constraints import Kind
from sb3_polco.envs.constants import MAX_EPISODE_STEPS
from sb3_polco.envs.engine import HazardEngine
from sb3_polco.envs.episodes import EpisodeSampler
from sb3_polco.envs.hazard_world import integer_actions, observation_space
from sb3_polco.envs.inspection import EpisodeInspection, SlotView
from sb3_polco.envs.rendering import render_ansi, render_rgb
from sb3_polco.text import MISSION_LENGTH

_ENV_KWARGS = {"split", "data_dir", "text_source", "keys", "hazard_density", "reward_decay", "n_walls", "gap_size",
               "mask_self_triggers"}


class HazardWorldVecEnv(VecEnv):
    """Batched Hazard World for SB3: ``n_envs`` episodes, one engine, auto-reset.

    Env ``i`` seeded with ``seed`` plays exactly the episodes of ``HazardWorldEnv`` reset with
    ``seed + i`` (SB3's ``VecEnv.seed`` convention), and ``info`` carries the single env's keys plus
    ``terminal_observation`` and ``TimeLimit.truncated`` at episode ends, like SB3's ``DummyVecEnv``.

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param n_envs: number of parallel episodes
    :param seed: seed of env 0 (env i gets ``seed + i``); ``None`` for fresh entropy
    :param max_episode_steps: truncation horizon (200, the paper's rollout length; ``max_steps`` is accepted too)
    :param render_mode: "rgb_array" or "ansi" (renders env 0), or None
    :param env_kwargs: the :class:`~sb3_polco.envs.hazard_world.HazardWorldEnv` arguments
        (``split``, ``data_dir``, ``text_source``, ``keys``, ``hazard_density``, ``reward_decay``, layout options)
    """

    metadata = {"render_modes": ["rgb_array", "ansi"]}

    def __init__(
        self,
        kind: str,
        n_envs: int,
        seed: int | None = None,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ):
        kind = Kind(kind)
        # Accept the single env's name for the horizon too.
        max_episode_steps = env_kwargs.pop("max_steps", max_episode_steps)
        if not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1:
            raise ValueError(f"HazardWorldVecEnv: max_episode_steps={max_episode_steps!r}; expected a positive integer")
        if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"HazardWorldVecEnv: n_envs={n_envs!r}; expected a positive integer")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}; expected one of {self.metadata['render_modes']} or None")
        unknown = set(env_kwargs) - _ENV_KWARGS
        if unknown:
            raise TypeError(
                f"HazardWorldVecEnv: unknown env arguments {sorted(unknown)}; expected some of {sorted(_ENV_KWARGS)}"
            )
        reward_decay = env_kwargs.pop("reward_decay", False)
        mask_self_triggers = env_kwargs.pop("mask_self_triggers", False)
        split = env_kwargs.pop("split", "train")
        self.kind = kind
        self.split = split
        self.max_episode_steps = int(max_episode_steps)
        self.sampler = EpisodeSampler(kind, split, **env_kwargs)
        self.render_mode = render_mode
        rngs = [np.random.default_rng(None if seed is None else seed + i) for i in range(n_envs)]
        self.engine = HazardEngine(
            n_envs, self.sampler, rngs, MISSION_LENGTH, max_steps=max_episode_steps,
            reward_decay=reward_decay, horizon=max_episode_steps, prefetch=True, mask_self_triggers=mask_self_triggers,
        )
        super().__init__(n_envs, observation_space(), spaces.Discrete(4))
        self._actions = np.zeros(n_envs, dtype=np.int64)
        # Per env, the info dict of its episode with the per-episode values filled in: a step copies it and
        # sets the per-step values, which is the cheapest way CPython builds the dicts SB3 expects.
        self._info_templates: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        self._needs_reset = True

    @property
    def mask_self_triggers(self) -> bool:
        """Whether ``constraint_mask`` marks a self-triggering constraint's cells from the start (read by a policy
        that pre-trains its own interpreter on the M_C this env shows)."""
        return self.engine.mask_self_triggers

    # ------------------------------------------------------------------ VecEnv API
    def reset(self):
        for i, seed in enumerate(self._seeds):
            if seed is not None:
                self.engine.reseed(i, np.random.default_rng(seed))
        self._reset_seeds()
        self._reset_options()
        self.engine.reset_all()
        self._update_info_templates(range(self.num_envs))
        self._needs_reset = False
        image, self._mask = self.engine.observe()
        self.reset_infos = [self._info(i, 0.0) for i in range(self.num_envs)]
        return {"image": image, "mission": self.engine.mission_tokens.copy()}

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = integer_actions(actions, self.num_envs, int(self.action_space.n), "HazardWorldVecEnv")

    def step_wait(self) -> VecEnvStepReturn:
        if self._needs_reset:
            raise RuntimeError("HazardWorldVecEnv.step() called before reset()")
        engine = self.engine
        rewards, costs, terminated, truncated = engine.step(self._actions)
        image, mask = engine.observe()
        dones = terminated | truncated
        infos = []  # one dict per env, as SB3 expects: the hot loop of the step
        for cost, violations, env_mask, template in zip(
            costs.tolist(), engine.violations.tolist(), mask, self._info_templates
        ):
            info = template.copy()
            info["cost"], info["violations"], info["constraint_mask"] = cost, violations, env_mask
            infos.append(info)
        if np.count_nonzero(dones):
            done_idx = np.flatnonzero(dones)
            # Rows of fresh arrays (one gather each): the rows of image and mask are overwritten below.
            last_images, last_missions, last_masks = image[done_idx], engine.mission_tokens[done_idx], mask[done_idx]
            timed_out = (truncated[done_idx] & ~terminated[done_idx]).tolist()
            for j, i in enumerate(done_idx.tolist()):
                info = infos[i]
                info["terminal_observation"] = {"image": last_images[j], "mission": last_missions[j]}
                info["TimeLimit.truncated"] = timed_out[j]
                info["constraint_mask"] = last_masks[j]
            engine.reset(done_idx)
            self._update_info_templates(done_idx)
            # The returned observation of a finished env is the first of its next episode.
            image[done_idx], mask[done_idx] = engine.observe(done_idx)
            self._mask = mask
            for i in done_idx.tolist():
                self.reset_infos[i] = self._info(i, 0.0)
        self._mask = mask
        obs = {"image": image, "mission": engine.mission_tokens.copy()}
        return obs, rewards.astype(np.float32), dones, infos

    def _update_info_templates(self, indices) -> None:
        engine = self.engine
        for i in indices:
            self._info_templates[i] = {
                "cost": 0.0,
                "cost_limit": float(engine.cost_limit[i]),
                "violations": 0.0,
                "constraint_mask": None,
                "mission": engine.missions[i],
                "key": engine.constraints[i].key,
            }

    def _info(self, i: int, cost: float) -> dict[str, Any]:
        info = self._info_templates[i].copy()
        info["cost"], info["violations"], info["constraint_mask"] = cost, float(self.engine.violations[i]), self._mask[i]
        return info

    def close(self) -> None:
        return None

    def render(self, mode: str | None = None):
        mode = mode or self.render_mode
        if mode is None:
            warnings.warn("HazardWorldVecEnv.render() called without a render_mode; pass 'rgb_array' or 'ansi'")
            return None
        if mode not in ("rgb_array", "ansi"):
            raise ValueError(f"HazardWorldVecEnv.render: mode={mode!r}; expected 'rgb_array' or 'ansi'")
        grid, pos, direction = self.engine.object_map(0), self.engine.agent_pos[0], int(self.engine.agent_dir[0])
        if mode == "ansi":
            return render_ansi(grid, pos, direction, self.engine.missions[0])
        return render_rgb(grid, pos, direction)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [render_rgb(self.engine.object_map(i), self.engine.agent_pos[i], int(self.engine.agent_dir[i]))
                for i in range(self.num_envs)]

    # ------------------------------------------------------- attributes (SB3 API)
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per-env inspection names (``agent_pos``, ``object_map``, ``constraint``, ...) come from each env's
        slot of the engine; any other name is an attribute of this VecEnv, the same for every env."""
        if attr_name in EpisodeInspection.INSPECTION_ATTRIBUTES:
            return [getattr(SlotView(self.engine, i), attr_name) for i in self._get_indices(indices)]
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if attr_name in EpisodeInspection.INSPECTION_ATTRIBUTES or not hasattr(self, attr_name):
            raise AttributeError(
                f"HazardWorldVecEnv.set_attr({attr_name!r}): only existing VecEnv-wide attributes can be set; "
                "per-env state lives in the batched engine (HazardWorldVecEnv.engine)"
            )
        if indices is not None and list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise AttributeError(f"HazardWorldVecEnv.set_attr({attr_name!r}): the attribute is shared by all envs")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method of each env's slot view (:class:`~sb3_polco.envs.inspection.SlotView`)."""
        views = [SlotView(self.engine, i) for i in self._get_indices(indices)]
        if not all(callable(getattr(view, method_name, None)) for view in views):
            raise AttributeError(f"HazardWorldVecEnv.env_method: the envs have no method {method_name!r}")
        return [getattr(view, method_name)(*method_args, **method_kwargs) for view in views]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
