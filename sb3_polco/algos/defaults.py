"""The hyperparameters PCPO, TRPO and FPO get on Hazard World: ``polco train``'s, the zoo configs', and the SB3 API's
through :func:`default_hyperparameters`. The figures behind each choice are in docs/RESULTS.md and docs/BENCHMARKS.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sb3_polco.constraints import Kind

#: the algorithms by their command-line names
ALGOS = ("pcpo", "trpo", "fpo")

#: Defaults from the paper's Table 4 where they fit a short budget: γ 0.99, γ_C 1.0, GAE λ 0.95, λ_C 0.9,
#: 10,000-step batches. δ is 0.02 rather than the paper's 1e-3, which needs 25M steps (at 1M steps, POLCO on
#: Budgetary, 3 seeds: J_R 4.72 with δ = 0.01, 5.23 with 0.02, Δ_C −1.29 and −1.42; docs/RESULTS.md). The policy
#: gradients use the whole batch; the Fisher-vector products every 20th state, 10 conjugate-gradient iterations
#: (Schulman et al.'s TRPO) and 5 critic epochs: the products and the critic fit were most of the update time, and
#: these learnt as well per env step as 10 / 15 / 10 (docs/BENCHMARKS.md, "Training throughput").
DEFAULT_ALGO_KWARGS = {"gamma": 0.99, "gae_lambda": 0.95, "target_kl": 0.02, "batch_size": 1000,
                       "sub_sampling_factor": 1, "fisher_sub_sampling_factor": 20, "n_critic_updates": 5,
                       "cg_max_steps": 10}
COST_ALGO_KWARGS = {"cost_gamma": 1.0, "cost_gae_lambda": 0.9}


#: PCPO on Budgetary keeps the mean of (C − h_C) / (h_C + 1) at or below −0.6 (``constraint="relative"``,
#: ``cost_limit_margin=0.6``; not in the paper, whose constraint is the mean of C − h_C <= 0). In the paper's mean a
#: large budget's slack pays for a small budget's overspending; measured in units of each episode's budget + 1 it
#: pays far less, and the margin keeps the noisy, linearised constraint value below its target rather than around
#: it. At 1M steps over 3 seeds, against the mean with margin 2: Δ_C at h_C = 0 +1.03 -> +0.29, violating episodes
#: 17% -> 8%, Δ_C −1.17 -> −1.62, J_R 5.20 -> 4.95; the same on train-split texts (docs/RESULTS.md). Budgetary
#: only: where every h_C is 0 (relational, sequential) the two constraints are one, and a margin leaves no policy
#: feasible.
PCPO_CONSTRAINT_KWARGS = {Kind.BUDGETARY: {"constraint": "relative", "cost_limit_margin": 0.6}}

#: Env steps per update: the paper's 10,000 (Table 4), but 5,000 for PCPO on Budgetary, which then updates twice
#: as often per env step. At 1M steps over 3 seeds (docs/RESULTS.md, "Learning check"), against 10,000: J_R
#: 4.95 -> 5.28 (0.83 -> 0.88 of the oracle's), Δ_C −1.62 -> −1.83, Δ_C at h_C = 0 +0.29 -> +0.31, at h_C = 1
#: +2.03 -> +1.55; on train-split texts J_R 4.93 -> 5.22 with h_C = 0 at +0.20..+0.54 (10,000: +0.20..+0.36).
#: Measured on Budgetary only; the other kinds and algorithms keep the paper's batch.
BATCH_STEPS = 10_000
PCPO_BATCH_STEPS = {Kind.BUDGETARY: 5_000}


def default_hyperparameters(algo: str = "pcpo", n_envs: int = 50, kind: Kind | str = Kind.BUDGETARY) -> dict[str, Any]:
    """The hyperparameters ``polco train`` (and the rl-zoo configs) give ``algo`` ("pcpo", "trpo" or "fpo") on a
    Hazard World VecEnv of ``n_envs`` envs of constraint ``kind``: :data:`DEFAULT_ALGO_KWARGS`, the cost ones but
    for TRPO, PCPO's constraint on Budgetary (:data:`PCPO_CONSTRAINT_KWARGS`), and batches of :data:`BATCH_STEPS`
    env steps (:data:`PCPO_BATCH_STEPS` for PCPO; ``n_steps = batch // n_envs``). For the SB3 API::

        PCPO("PolcoPolicy", env, **default_hyperparameters("pcpo", env.num_envs, env.kind))
    """
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r}; expected one of {', '.join(ALGOS)}")
    kind = Kind(kind)
    batch = PCPO_BATCH_STEPS.get(kind, BATCH_STEPS) if algo == "pcpo" else BATCH_STEPS
    kwargs = {**DEFAULT_ALGO_KWARGS, "n_steps": max(1, batch // n_envs)}
    if algo != "trpo":
        kwargs.update(COST_ALGO_KWARGS)
    if algo == "pcpo":
        kwargs.update(PCPO_CONSTRAINT_KWARGS.get(kind, {}))
    return kwargs


def _positive_int(value: Any) -> bool:
    return isinstance(value, int) and value >= 1


#: The ranges of the numeric hyperparameters, name -> (expected form, test of a finite number). A value outside its
#: range is no type error, and fails only inside training (a NaN gradient, a math domain error), after the run
#: folder was written, or not at all (a γ of 2 trains on exploding returns). ``cost_limit``: :func:`cost_limit_range`.
HYPERPARAMETER_RANGES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "learning_rate": ("a number > 0, or lin_<value> with a value > 0", lambda v: v > 0),
    "gamma": ("a number in (0, 1]", lambda v: 0 < v <= 1),
    "cost_gamma": ("a number in (0, 1]", lambda v: 0 < v <= 1),
    "gae_lambda": ("a number in [0, 1]", lambda v: 0 <= v <= 1),
    "cost_gae_lambda": ("a number in [0, 1]", lambda v: 0 <= v <= 1),
    "target_kl": ("a number > 0", lambda v: v > 0),
    "cg_damping": ("a number >= 0", lambda v: v >= 0),
    "line_search_shrinking_factor": ("a number in (0, 1)", lambda v: 0 < v < 1),
    "recovery_kl_factor": ("a number >= 1, or null", lambda v: v >= 1),
    "cost_limit_margin": ("a number >= 0", lambda v: v >= 0),
    "penalty": ("a number >= 0", lambda v: v >= 0),
    **dict.fromkeys(("n_steps", "batch_size", "cg_max_steps", "line_search_max_iter", "n_critic_updates",
                     "sub_sampling_factor", "fisher_sub_sampling_factor", "stats_window_size"),
                    ("a positive integer", _positive_int)),
}


def cost_limit_range(constraint: str) -> tuple[str, Callable[[Any], bool]]:
    """(expected form, test) of a fixed ``cost_limit`` under PCPO's ``constraint``. ``"relative"`` divides each
    episode's cost by ``cost_limit + 1``, which must be positive (at −1 it divides by zero, below it turns the
    constraint around). ``"mean"`` and ``"excess"`` take any number: a negative limit leaves no policy feasible on
    Hazard World, whose costs are counts, but it is well defined (every update a recovery step that lowers the cost)
    and, on an env whose costs can be negative, meaningful."""
    if constraint == "relative":
        return "a number > -1, or null (constraint 'relative' divides by cost_limit + 1)", lambda v: v > -1
    return "a number, or null", lambda v: True


def out_of_range(algo: str, kind: Kind | str, algo_kwargs: dict[str, Any],
                 defaults: bool = True) -> tuple[str, Any, str] | None:
    """The first hyperparameter of ``algo_kwargs`` outside its range, as (name, value, expected form); ``None`` if
    there is none. Only numbers are checked (their types are the config checks'); a ``learning_rate`` schedule by
    its value at the start. ``defaults``: the constraint ``cost_limit`` is checked against is ``algo_kwargs``' or
    else :func:`default_hyperparameters`' (``polco train``'s); with ``False``, the algorithm's own (``"mean"``).

    :param algo: "pcpo", "trpo" or "fpo"
    :param kind: the env's constraint kind
    :param algo_kwargs: the hyperparameters
    :param defaults: whether :func:`default_hyperparameters` fill in what ``algo_kwargs`` leave out
    """
    constraint = {**(default_hyperparameters(algo, 1, kind) if defaults else {}), **algo_kwargs}.get("constraint")
    ranges = {**HYPERPARAMETER_RANGES, "cost_limit": cost_limit_range(constraint)}
    for name, value in algo_kwargs.items():
        number = value(1.0) if name == "learning_rate" and callable(value) else value
        if name not in ranges or value is None or isinstance(number, bool) or not isinstance(number, (int, float)):
            continue
        expected, test = ranges[name]
        if not (math.isfinite(number) and test(number)):
            return name, value, expected
    return None


def algorithm_class(name: str):
    """The algorithm class of a name: "pcpo", "trpo" or "fpo"."""
    from sb3_polco import FPO, PCPO, TRPO

    return {"pcpo": PCPO, "trpo": TRPO, "fpo": FPO}[name]
