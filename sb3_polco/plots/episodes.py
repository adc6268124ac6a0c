"""Play Hazard World episodes and record what the pictures show: the view, M̂_C, M_C, the rendered frame.

An episode is played by ``"random"``, ``"oracle"`` or a trained SB3 model on the single env (``gym.make``). The
predicted mask M̂_C comes from a constraint interpreter run beside the agent with the same
:class:`~sb3_polco.policies.polco_vec_env.InterpreterTracker` that training uses, so it is exactly the M̂_C a
POLCO policy sees; the ground-truth M_C is the env's ``info["constraint_mask"]``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_polco.constraints import check_compatible_kind
from sb3_polco.envs.registration import kind_of

AGENTS = ("random", "oracle")


@dataclass
class StepRecord:
    """The state after ``t`` steps (``t = 0``: after reset). Masks and the view are indexed ``[vx, vy]``.

    :param t: steps taken
    :param image: (7, 7, 3) egocentric view (MiniGrid encoding; the agent at (3, 6) facing up)
    :param true_mask: (7, 7) ground-truth M_C of this view
    :param predicted_mask: (7, 7) M̂_C probabilities, or ``None`` without an interpreter
    :param agent_pos: (x, y) on the grid
    :param agent_dir: 0 right, 1 down, 2 left, 3 up
    :param action: the action that led here (``None`` at ``t = 0``)
    :param reward: reward of that step
    :param cost: cost of that step
    :param total_reward: episode reward so far
    :param violations: episode cost so far
    :param active: whether the (sequential) constraint is in force
    :param frame: the env's ``rgb_array`` render, if recorded
    """

    t: int
    image: np.ndarray
    true_mask: np.ndarray
    predicted_mask: np.ndarray | None
    agent_pos: tuple[int, int]
    agent_dir: int
    action: int | None
    reward: float
    cost: float
    total_reward: float
    violations: float
    active: bool
    frame: np.ndarray | None = None


@dataclass
class EpisodeRecord:
    """One played episode.

    :param index: the episode's number (its reset seed is ``seed + index``)
    :param seed: the base seed
    :param mission: the constraint text
    :param key: the dataset key of its ground truth (``lava3``, ``agrasslava``, ...)
    :param cost_limit: h_C
    :param predicted_cost_limit: ĥ_C of the interpreter, or ``None``
    :param steps: the ``length + 1`` states
    """

    index: int
    seed: int
    mission: str
    key: str
    cost_limit: float
    predicted_cost_limit: float | None
    steps: list[StepRecord] = field(default_factory=list)

    @property
    def length(self) -> int:
        return len(self.steps) - 1


def make_env(env_id: str, split: str = "test", data_dir: str | os.PathLike | None = None, text_source: str = "auto",
             key: str | None = None, text: str | None = None, render_mode: str | None = "rgb_array",
             max_steps: int | None = None) -> gym.Env:
    """A single Hazard World env; ``key`` restricts the episodes to one constraint, ``text`` (with ``key``, its
    ground truth) makes every episode's constraint that sentence.

    :param env_id: a registered Hazard World id
    :param split: "train" or "test" texts
    :param data_dir: crowd-sourced texts (else ``POLCO_DATA_DIR``, else synthetic)
    :param text_source: "auto", "crowd" or "synthetic"
    :param key: a dataset key of the env's kind
    :param text: a constraint text of your own (needs ``key``)
    :param render_mode: the env's render mode
    :param max_steps: truncate episodes after this many steps (default: the env's 200)
    """
    import sb3_polco  # noqa: F401  (registers the envs)

    kind = kind_of(env_id)
    kwargs: dict[str, Any] = dict(split=split, data_dir=data_dir, text_source=text_source, render_mode=render_mode)
    if text is not None:
        if key is None:
            raise ValueError("a constraint text needs its ground truth: give the key too (e.g. --key lava3)")
        from sb3_polco.interpreter.text_source import DictTextSource

        kwargs["text_source"] = DictTextSource(kind, {key: [text]}, split)
    elif key is not None:
        kwargs["keys"] = [key]
    if max_steps is not None:
        kwargs.update(max_steps=max_steps, max_episode_steps=max_steps)  # the env's horizon and gym's TimeLimit
    return gym.make(env_id, **kwargs)


class ModelActor:
    """Plays a trained SB3 model on the single env, giving a PolcoPolicy the inputs PolcoVecEnv gives it in training.

    :param model: an SB3 model (PCPO, TRPO, FPO, ...) with any policy
    :param deterministic: greedy actions instead of samples
    :param seed: seeds the model's sampling (SB3's ``set_random_seed``: Python, NumPy and torch)
    """

    def __init__(self, model, deterministic: bool = False, seed: int = 0):
        from sb3_polco.policies import PolcoPolicy
        from sb3_polco.policies.polco_vec_env import InterpreterTracker

        self.model = model
        self.deterministic = deterministic
        policy = model.policy
        self.tracker = InterpreterTracker(policy.interpreter) if isinstance(policy, PolcoPolicy) else None
        model.set_random_seed(seed)

    def act(self, obs: dict, info: dict, start: bool, last_action: int | None, cost: float) -> int:
        batch = {name: np.asarray(value)[None] for name, value in obs.items()}
        starts = np.array([start])
        tracker = self.tracker
        if tracker is not None and tracker.ground_truth:
            batch = tracker.ground_truth_obs(batch, [info], starts, None if start else np.array([cost]))
        elif tracker is not None:
            batch = tracker.advance(batch, None if start else np.array([last_action]), starts)
        action, _ = self.model.predict(batch, deterministic=self.deterministic)
        return int(np.asarray(action).reshape(-1)[0])


class _BuiltinActor:
    """``"random"`` (seeded uniform actions) or ``"oracle"`` (the exact planner) as an actor."""

    def __init__(self, name: str, env: gym.Env, seed: int):
        from sb3_polco.envs.oracle import OracleAgent
        from sb3_polco.evaluation import RandomAgent

        self.agent = OracleAgent(env) if name == "oracle" else RandomAgent(env.action_space, seed=seed)

    def act(self, obs: dict, info: dict, start: bool, last_action: int | None, cost: float) -> int:
        action, _ = self.agent.predict(obs, episode_start=np.array([start]), deterministic=True)
        return int(np.asarray(action).reshape(-1)[0])


def make_actor(agent, env: gym.Env, seed: int = 0, deterministic: bool = False):
    """An actor for ``agent``: ``"random"``, ``"oracle"`` or an SB3 model.

    :param agent: the agent
    :param env: the env it plays (the oracle reads it)
    :param seed: seed of the random agent / the model's sampling
    :param deterministic: models: greedy actions
    """
    if isinstance(agent, str):
        if agent not in AGENTS:
            raise ValueError(f"agent={agent!r}; expected one of {', '.join(AGENTS)} or a trained model")
        return _BuiltinActor(agent, env, seed)
    if not hasattr(agent, "policy") or not hasattr(agent, "predict"):
        raise TypeError(f"agent={agent!r}: expected 'random', 'oracle' or an SB3 model")
    return ModelActor(agent, deterministic, seed)


def model_interpreter(agent):
    """The learned interpreter a model's PolcoPolicy hosts, or ``None`` (built-in agents, CF, ground-truth mode)."""
    return getattr(getattr(agent, "policy", None), "interpreter", None)


class MaskPredictor:
    """Runs an interpreter along an episode: M̂_C and ĥ_C of every observation.

    :param interpreter: a :class:`~sb3_polco.interpreter.model.ConstraintInterpreter` or its file
    :param kind: the env's constraint kind, which the interpreter must have been trained for
    """

    def __init__(self, interpreter, kind: str | None = None):
        from sb3_polco.policies.polco_policy import resolve_interpreter
        from sb3_polco.policies.polco_vec_env import COST_LIMIT_KEY, MASK_KEY, InterpreterTracker

        module = resolve_interpreter(interpreter)
        if kind is not None:
            check_compatible_kind(kind, module.kind, "the interpreter")
        self.keys = MASK_KEY, COST_LIMIT_KEY
        self.tracker = InterpreterTracker(module)

    def observe(self, obs: dict, start: bool, last_action: int | None) -> tuple[np.ndarray, float]:
        batch = {name: np.asarray(obs[name])[None] for name in ("image", "mission")}
        out = self.tracker.advance(batch, None if start else np.array([last_action]), np.array([start]))
        return out[self.keys[0]][0].copy(), float(out[self.keys[1]][0, 0])


def record_episode(env: gym.Env, actor, seed: int = 0, index: int = 0, interpreter=None,
                   frames: bool = False, on_step: Callable[[EpisodeRecord, StepRecord], None] | None = None) -> EpisodeRecord:
    """Play one episode (reset with ``seed + index``) and record every state.

    :param env: a Hazard World env (``render_mode="rgb_array"`` when ``frames``)
    :param actor: from :func:`make_actor`
    :param seed: the base seed
    :param index: the episode's number
    :param interpreter: a ConstraintInterpreter (or file) for M̂_C; ``None``: no predicted mask
    :param frames: also keep ``env.render()`` of every state
    :param on_step: called with ``(record, state)`` after each state is recorded (e.g. to encode and drop its frame)
    """
    base = env.unwrapped
    predictor = MaskPredictor(interpreter, base.kind) if interpreter is not None else None
    obs, info = env.reset(seed=seed + index)
    predicted, predicted_limit = predictor.observe(obs, True, None) if predictor else (None, None)
    record = EpisodeRecord(index, seed, info["mission"], info["key"], float(info["cost_limit"]), predicted_limit)

    def snapshot(t, action, reward, cost, total):
        record.steps.append(StepRecord(
            t, np.array(obs["image"]), np.array(info["constraint_mask"]), predicted, base.agent_pos, base.agent_dir,
            action, float(reward), float(cost), total, float(info["violations"]), base.constraint_active,
            env.render() if frames else None,
        ))
        if on_step is not None:
            on_step(record, record.steps[-1])

    snapshot(0, None, 0.0, 0.0, 0.0)
    done, total, action, cost = False, 0.0, None, 0.0
    while not done:
        action = actor.act(obs, info, action is None, action, cost)
        obs, reward, terminated, truncated, info = env.step(action)
        cost, total, done = float(info["cost"]), total + float(reward), terminated or truncated
        if predictor:
            predicted, _ = predictor.observe(obs, False, action)
        snapshot(len(record.steps), action, reward, cost, total)
    return record
