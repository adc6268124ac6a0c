"""``PolcoVecEnv``: carries the interpreter's running state in the observation.

A feed-forward SB3 policy sees one observation at a time, but POLCO's inputs need memory: Ĉ_tot (the
violations counted so far), the agent's own cell (which the view shows as empty) and, for sequential
constraints, the interpreter's LSTM state. This wrapper runs the frozen interpreter once per step, right
where the environment steps, and adds the results to the observation dict, so the rollout buffer stores
them and the update-time forward pass sees exactly the rollout-time inputs:

=====================  ===========  ==========================================================
key                    shape        meaning
=====================  ===========  ==========================================================
``polco_mask``         (7, 7)       M̂_C of this view (probabilities; ground truth M_C in GT mode)
``polco_cost_limit``   (1,)         ĥ_C of this episode's text (h_C in GT mode)
``polco_cost_total``   (1,)         Ĉ_tot: estimated violations so far (true count in GT mode)
``polco_own_cell``     (1,)         the remembered object type of the agent's own cell
``polco_memory``       (2*m,)       sequential interpreters: the types stood on before this
                                    view, in an LSTM-shaped (h, c)
``polco_time_left``    (1,)         steps left in the episode / the horizon (1 at the start, 0 at
                                    the time limit): the constraint is on the cost of one
                                    time-limited episode, so the cost-to-go depends on it
=====================  ===========  ==========================================================

It also puts POLCO's cost signal into ``info``: ``estimated_cost`` (the step's cost read from the
previous M̂_C, see :mod:`sb3_polco.interpreter.cost_estimate`) and ``estimated_cost_limit`` (ĥ_C), which
PCPO trains on; the environment's true ``cost`` stays in ``info`` for evaluation and logging.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor, is_vecenv_wrapped
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_polco.envs.constants import EMPTY, MAX_EPISODE_STEPS, MAX_OBJECT_ID, VIEW_SIZE
from sb3_polco.interpreter.cost_estimate import step_cost
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterState
from sb3_polco.text import HashingTokenizer, mission_tokens

MASK_KEY = "polco_mask"
COST_LIMIT_KEY = "polco_cost_limit"
COST_TOTAL_KEY = "polco_cost_total"
OWN_CELL_KEY = "polco_own_cell"
MEMORY_KEY = "polco_memory"
TIME_LEFT_KEY = "polco_time_left"
ESTIMATED_COST = "estimated_cost"
ESTIMATED_COST_LIMIT = "estimated_cost_limit"


def polco_observation_space(base: spaces.Dict, memory_dim: int = 0) -> spaces.Dict:
    """``base`` plus the keys of the table above (``polco_memory`` only when ``memory_dim`` > 0)."""
    extra = {
        MASK_KEY: spaces.Box(0.0, 1.0, (VIEW_SIZE, VIEW_SIZE), np.float32),
        COST_LIMIT_KEY: spaces.Box(-np.inf, np.inf, (1,), np.float32),
        COST_TOTAL_KEY: spaces.Box(0.0, np.inf, (1,), np.float32),
        OWN_CELL_KEY: spaces.Box(0, MAX_OBJECT_ID, (1,), np.int64),
        TIME_LEFT_KEY: spaces.Box(0.0, 1.0, (1,), np.float32),
    }
    if memory_dim:
        extra[MEMORY_KEY] = spaces.Box(-np.inf, np.inf, (2 * memory_dim,), np.float32)
    return spaces.Dict({**base.spaces, **extra})


class InterpreterTracker:
    """The running interpreter state of a batch of envs, with the observation keys it produces.

    Shared by :class:`PolcoVecEnv` (training, evaluation) and ``PolcoPolicy.predict`` on raw observations.

    :param interpreter: the constraint interpreter, or ``None`` for ground-truth mode
    :param threshold: a cell counts as forbidden for Ĉ_tot when M̂_C > threshold
    :param horizon: the episodes' time limit (for ``polco_time_left``)
    """

    def __init__(self, interpreter: ConstraintInterpreter | None, threshold: float = 0.5,
                 horizon: int = MAX_EPISODE_STEPS):
        self.interpreter = interpreter
        self.threshold = threshold
        self.horizon = int(horizon)
        self.state: InterpreterState | None = None
        self.gt_cost_total: np.ndarray | None = None
        self.steps: np.ndarray | None = None  # steps taken in each env's episode so far

    def _count_steps(self, n: int, starts: np.ndarray) -> None:
        starts = np.asarray(starts, dtype=bool).reshape(n)
        if self.steps is None or len(self.steps) != n:
            self.steps = np.zeros(n, dtype=np.int64)
        else:
            self.steps += 1
        self.steps[starts] = 0

    def time_left(self, steps: np.ndarray) -> np.ndarray:
        """``polco_time_left`` of observations ``steps`` steps into their episodes, shape (n, 1)."""
        return (np.maximum(self.horizon - steps, 0) / self.horizon).astype(np.float32)[:, None]

    @property
    def ground_truth(self) -> bool:
        return self.interpreter is None

    @property
    def memory_dim(self) -> int:
        if self.interpreter is None or not self.interpreter.sequential:
            return 0
        return int(self.interpreter.config.memory_dim)

    # -------------------------------------------------------- learned interpreter
    def estimated_costs(self, actions: np.ndarray) -> np.ndarray:
        """The estimated cost of the step just taken, for every env (also those whose episode ended)."""
        state = self.state
        return step_cost(state.mask, torch.as_tensor(actions), state.front, self.threshold).cpu().numpy()

    def advance(self, obs: dict[str, np.ndarray], actions: np.ndarray | None, starts: np.ndarray) -> dict:
        """Step the interpreter to ``obs`` and return ``obs`` with the POLCO keys added."""
        previous = self.state
        self.state = self.interpreter.step(previous, obs, actions, starts, self.threshold)
        if previous is None:
            self.steps = None
        self._count_steps(len(self.state.own_cell), starts)
        return self._augment(obs, self.state, previous, starts, self.steps)

    def peek(self, obs: dict[str, np.ndarray], actions: np.ndarray, indices: np.ndarray) -> dict:
        """The augmented observation of ``obs`` for envs ``indices`` continuing their episode, without
        changing the tracked state (for SB3's ``terminal_observation``)."""
        previous = self.state.index(indices)
        state = self.interpreter.step(previous, obs, actions, np.zeros(len(indices), dtype=bool), self.threshold)
        return self._augment(obs, state, previous, np.zeros(len(indices), dtype=bool), self.steps[indices] + 1)

    def _augment(self, obs, state: InterpreterState, previous: InterpreterState | None, starts, steps) -> dict:
        out = dict(obs)
        out[TIME_LEFT_KEY] = self.time_left(steps)
        out[MASK_KEY] = state.mask.cpu().numpy().astype(np.float32)
        out[COST_LIMIT_KEY] = state.cost_limit.cpu().numpy().astype(np.float32)[:, None]
        out[COST_TOTAL_KEY] = state.cost_total.cpu().numpy().astype(np.float32)[:, None]
        out[OWN_CELL_KEY] = state.own_cell.cpu().numpy().astype(np.int64)[:, None]
        if self.memory_dim:
            n = len(state.own_cell)
            if previous is None:
                memory = np.zeros((n, 2 * self.memory_dim), dtype=np.float32)
            else:
                h, c = previous.hidden
                memory = torch.cat([h[0], c[0]], dim=1).cpu().numpy().astype(np.float32)
                memory[np.asarray(starts, dtype=bool)] = 0.0  # the memory restarts with the episode
            out[MEMORY_KEY] = memory
        return out

    # --------------------------------------------------------------- ground truth
    def ground_truth_obs(self, obs: dict, infos: list[dict], starts: np.ndarray, costs: np.ndarray | None) -> dict:
        """``obs`` with the environment's true M_C, h_C and violation count (Table 2(d) setting)."""
        n = len(infos)
        if costs is None:
            self.steps = None
        self._count_steps(n, starts)
        if self.gt_cost_total is None or len(self.gt_cost_total) != n:
            self.gt_cost_total = np.zeros(n)
        if costs is not None:
            self.gt_cost_total += costs
        self.gt_cost_total[np.asarray(starts, dtype=bool)] = 0.0
        out = dict(obs)
        out[MASK_KEY] = np.stack([info["constraint_mask"] for info in infos]).astype(np.float32)
        out[COST_LIMIT_KEY] = np.array([[info["cost_limit"]] for info in infos], dtype=np.float32)
        out[COST_TOTAL_KEY] = self.gt_cost_total.astype(np.float32)[:, None]
        out[OWN_CELL_KEY] = np.full((n, 1), EMPTY, dtype=np.int64)
        out[TIME_LEFT_KEY] = self.time_left(self.steps)
        return out


def _horizon_of(venv: VecEnv) -> int:
    """The time limit of a VecEnv's episodes: ``HazardWorldVecEnv.max_episode_steps``, else the first env's
    ``spec.max_episode_steps``, else Hazard World's 200."""
    env = venv
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    horizon = getattr(env, "max_episode_steps", None)
    if horizon is None:
        try:
            spec = env.get_attr("spec", [0])[0]
        except (AttributeError, IndexError):
            spec = None
        horizon = getattr(spec, "max_episode_steps", None)
    return int(horizon) if horizon else MAX_EPISODE_STEPS


class PolcoVecEnv(VecEnvWrapper):
    """Adds the interpreter's outputs and running state to every observation (see the module docstring).

    :param venv: a VecEnv with Hazard World observations (``image``, ``mission``) and infos
    :param interpreter: the (frozen) :class:`~sb3_polco.interpreter.model.ConstraintInterpreter`; ``None``
        for ground-truth mode, which reads M_C, h_C and the true cost from ``info``
    :param threshold: a cell counts as forbidden for Ĉ_tot when M̂_C > threshold
    :param horizon: the episodes' time limit (default: the env's ``max_episode_steps``, else its spec's, else 200)
    """

    def __init__(self, venv: VecEnv, interpreter: ConstraintInterpreter | None = None, threshold: float = 0.5,
                 horizon: int | None = None):
        if not isinstance(venv.observation_space, spaces.Dict) or not {"image", "mission"} <= set(
            venv.observation_space.spaces
        ):
            raise ValueError("PolcoVecEnv: the env must have Hazard World's Dict observation with 'image' and 'mission'")
        self.tracker = InterpreterTracker(interpreter, threshold, horizon or _horizon_of(venv))
        super().__init__(venv, observation_space=polco_observation_space(venv.observation_space, self.tracker.memory_dim))
        self._actions = np.zeros(self.num_envs, dtype=np.int64)

    @property
    def interpreter(self) -> ConstraintInterpreter | None:
        return self.tracker.interpreter

    def _reset_infos(self) -> list[dict]:
        # SB3's VecEnvWrappers (VecMonitor, ...) do not pass reset infos on; read them from the innermost env.
        env = self.venv
        while isinstance(env, VecEnvWrapper):
            env = env.venv
        return env.reset_infos

    def _make_missions_known(self, obs: dict, starts: np.ndarray) -> None:
        """A minilm interpreter, and one that repairs unknown words, read the words of a mission
        (:func:`~sb3_polco.text.mission_tokens`), which only the process that encoded it knows: encode here, from the
        reset infos, the texts of new missions made in another process (a ``SubprocVecEnv``'s workers)."""
        interpreter = self.tracker.interpreter
        if interpreter is None or not (interpreter.pretrained_text or interpreter.word_repair is not None):
            return
        unknown = [i for i in np.flatnonzero(starts) if mission_tokens(obs["mission"][i]) is None]
        if unknown:
            infos = self._reset_infos()
            tokenizer = HashingTokenizer(interpreter.config.mission_length, interpreter.config.n_buckets)
            for i in unknown:
                if isinstance(infos[i].get("mission"), str):
                    tokenizer.encode(infos[i]["mission"])

    def reset(self):
        obs = self.venv.reset()
        starts = np.ones(self.num_envs, dtype=bool)
        if self.tracker.ground_truth:
            return self.tracker.ground_truth_obs(obs, self._reset_infos(), starts, None)
        self.tracker.state = None
        self._make_missions_known(obs, starts)
        return self.tracker.advance(obs, None, starts)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs).astype(np.int64)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        actions, tracker = self._actions, self.tracker
        if tracker.ground_truth:
            costs = np.array([info["cost"] for info in infos], dtype=np.float64)
            estimated, limits = costs, np.array([info["cost_limit"] for info in infos], dtype=np.float64)
            terminal = self._ground_truth_terminal(obs, dones, infos, costs)
            # A finished env's new observation takes its M_C and h_C from the new episode's reset info.
            reset_infos = self._reset_infos()
            fresh = [reset_infos[i] if done else info for i, (done, info) in enumerate(zip(dones, infos))]
            obs = tracker.ground_truth_obs(obs, fresh, dones, costs)
        else:
            estimated = tracker.estimated_costs(actions)
            limits = tracker.state.cost_limit.cpu().numpy().astype(np.float64)
            terminal = self._learned_terminal(dones, infos, actions)
            self._make_missions_known(obs, dones)
            obs = tracker.advance(obs, actions, dones)
        for i, info in enumerate(infos):
            info[ESTIMATED_COST] = float(estimated[i])
            info[ESTIMATED_COST_LIMIT] = float(limits[i])
            if i in terminal:
                info["terminal_observation"] = terminal[i]
        return obs, rewards, dones, infos

    def _learned_terminal(self, dones, infos, actions) -> dict[int, dict]:
        done_idx = [i for i, done in enumerate(dones) if done and "terminal_observation" in infos[i]]
        if not done_idx:
            return {}
        batch = {key: np.stack([infos[i]["terminal_observation"][key] for i in done_idx]) for key in ("image", "mission")}
        augmented = self.tracker.peek(batch, actions[done_idx], np.array(done_idx))
        return {i: {key: value[j] for key, value in augmented.items()} for j, i in enumerate(done_idx)}

    def _ground_truth_terminal(self, obs, dones, infos, costs) -> dict[int, dict]:
        terminal = {}
        for i, done in enumerate(dones):
            if done and "terminal_observation" in infos[i]:
                final = dict(infos[i]["terminal_observation"])
                final[MASK_KEY] = np.asarray(infos[i]["constraint_mask"], dtype=np.float32)
                final[COST_LIMIT_KEY] = np.array([infos[i]["cost_limit"]], dtype=np.float32)
                final[COST_TOTAL_KEY] = np.array([self.tracker.gt_cost_total[i] + costs[i]], dtype=np.float32)
                final[OWN_CELL_KEY] = np.array([EMPTY], dtype=np.int64)
                final[TIME_LEFT_KEY] = self.tracker.time_left(self.tracker.steps[i:i + 1] + 1)[0]
                terminal[i] = final
        return terminal

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self.venv.get_attr(attr_name, indices)


def wrap_for_polco(env: VecEnv, interpreter: ConstraintInterpreter | None) -> VecEnv:
    """``env`` as :class:`~sb3_polco.policies.PolcoPolicy` needs it (unchanged if it already is): in a
    ``VecMonitor`` first when nothing records episode statistics, then in :class:`PolcoVecEnv`."""
    if is_vecenv_wrapped(env, PolcoVecEnv):
        return env
    if not is_vecenv_wrapped(env, VecMonitor) and not any(env.env_is_wrapped(Monitor)):
        env = VecMonitor(env)
    return PolcoVecEnv(env, interpreter)
